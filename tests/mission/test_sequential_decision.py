"""A sequential decision: DATA_COLLECTION keeps collecting while the models
find the first F frames too close to call, and IDENTIFICATION decides on them all."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission
from mission.wiring import build_parts

OFFLINE = Path(__file__).resolve().parents[2] / "mission" / "missions" / "offline_scripted.yaml"


class UndecidedUntil:
    """Wraps the scripted world's models: undecided until ``frames`` frames, extending up to ``max_frames``."""

    def __init__(self, models, frames: int, max_frames: int):
        self.models, self.frames, self.max_frames = models, frames, max_frames
        self.labels = models.labels

    def identify(self, adrs):
        result = self.models.identify(adrs)
        return dataclasses.replace(result, decisive=len(adrs) >= self.frames)

    def evidence(self):
        return _Evidence(self)


class _Evidence:
    def __init__(self, owner):
        self.owner, self.parts = owner, []

    def __len__(self):
        return sum(len(p) for p in self.parts)

    def add(self, adrs):
        self.parts.append(np.asarray(adrs))

    def identify(self):
        return self.owner.identify(np.concatenate(self.parts))


def fly(tmp_path, *overrides, frames=100, max_frames=150):
    spec = load_mission(OFFLINE, ["parameters.target=diver_A", *overrides])
    parts = build_parts(spec)
    models = UndecidedUntil(parts.models, frames, max_frames)
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=models, trainer=parts.trainer, log=MissionLog(tmp_path / "m.jsonl"))
    result = engine.run()
    parts.close()
    return engine, result


def test_an_undecided_window_is_extended_by_f_frames_until_decisive(tmp_path):
    engine, result = fly(tmp_path)
    assert engine.state_sequence()[:5] == ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION"]
    notes = [r for r in engine.log.of("note") if "undecided" in r["message"]]
    assert [(n["frames"], n["extend_to"]) for n in notes] == [(50, 100)]
    identity = engine.log.of("identity")[0]
    assert identity["frames"] == 100 and identity["label"] == "diver_A"
    assert result.outcome == "success"


def test_the_extension_stops_at_max_frames(tmp_path):
    engine, _ = fly(tmp_path, frames=10_000, max_frames=120)
    notes = [r for r in engine.log.of("note") if "undecided" in r["message"]]
    assert [(n["frames"], n["extend_to"]) for n in notes] == [(50, 100), (100, 120)]
    assert engine.log.of("identity")[0]["frames"] == 120


def test_the_extension_stops_when_the_next_frames_would_come_after_extend_until(tmp_path):
    engine, _ = fly(tmp_path, "states.FIND_DIVER.params.extend_until=0", frames=10_000, max_frames=500)
    assert not [r for r in engine.log.of("note") if "undecided" in r["message"]]
    assert engine.log.of("identity")[0]["frames"] == 50


@pytest.mark.parametrize("max_frames", [50])
def test_max_frames_equal_to_f_is_the_papers_fixed_window(tmp_path, max_frames):
    engine, _ = fly(tmp_path, frames=10_000, max_frames=max_frames)
    assert engine.log.of("identity")[0]["frames"] == 50
