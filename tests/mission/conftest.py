"""Fixtures for the mission tests: run the real engine on the real mission
files against the scripted world (mission.scripted), with overrides."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from mission.builtins import default_catalog
from mission.context import MissionResult
from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission
from mission.wiring import MissionParts, build_parts

MISSIONS = Path(__file__).resolve().parents[2] / "mission" / "missions"
# The shipped missions against the scripted world (offline.yaml / online.yaml
# fly the simulator: tests/integration/).
OFFLINE = MISSIONS / "offline_scripted.yaml"
ONLINE = MISSIONS / "online_scripted.yaml"


@dataclass
class Run:
    engine: Engine
    result: MissionResult
    parts: MissionParts
    log_path: Path

    @property
    def states(self) -> list[str]:
        return self.engine.state_sequence()

    @property
    def outcomes(self) -> list[str]:
        return [h.outcome for h in self.engine.ctx.history]

    @property
    def log(self) -> MissionLog:
        return self.engine.log


@pytest.fixture(autouse=True)
def installation_catalog_unchanged():
    """Every test sees the installation's catalog as registered (its parts in
    registration order, which messages list): what a test changes in it is put
    back afterwards, so no test depends on which ran before it."""
    catalog = default_catalog()
    saved = catalog.copy()
    yield
    for table in ("states", "vehicles", "backends", "checks"):
        now, then = getattr(catalog, table), getattr(saved, table)
        if _in_order(now) != _in_order(then):  # dicts compare equal in any order
            setattr(catalog, table, then)


def _in_order(table):
    return list(table.items()) if isinstance(table, dict) else list(table)


@pytest.fixture
def mission_files():
    return {"offline": OFFLINE, "online": ONLINE}


@pytest.fixture
def run_mission(tmp_path):
    """``run_mission("offline", "parameters.target=diver_A", on_tick=...)``."""
    counter = iter(range(1000))

    def run(name: str = "offline", *overrides: str, on_tick=None, engine_hook=None) -> Run:
        path = {"offline": OFFLINE, "online": ONLINE}.get(name, name)
        spec = load_mission(path, overrides)
        parts = build_parts(spec)
        log_path = tmp_path / f"mission-{next(counter)}.jsonl"
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, trainer=parts.trainer,
                        log=MissionLog(log_path), on_tick=on_tick)
        if engine_hook is not None:
            engine_hook(engine)
        result = engine.run()
        parts.close()
        return Run(engine, result, parts, log_path)

    return run


@pytest.fixture
def state_module(tmp_path, monkeypatch):
    """Write a module of custom states importable as ``name`` for this test."""
    monkeypatch.syspath_prepend(str(tmp_path))

    def write(name: str, source: str) -> str:
        (tmp_path / f"{name}.py").write_text(source, encoding="utf-8")
        return name

    return write
