"""Nothing collected is lost (issue 12): DATA_COLLECTION writes every pose to
the samples file beside the log as it arrives, so a mission interrupted by
SIGINT or SIGTERM at any moment ends neutral and disarmed with its log
complete and every sample it took on disk — and ``diverid run --resume``
continues it without collecting anyone again.

The interrupted missions run ``python -m mission.cli run`` in a subprocess
that sends itself the signal at a tick drawn from a fixed seed (the real
handlers, the real exit code); the resumed ones run in-process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from perception.errors import InputError

from mission.cli import main
from mission.collected import ADR_COLUMNS, SampleStore, load_resume, samples_path
from mission.log import read_log
from mission.spec import load_mission
from perception.datasets import read_keypoint_csv

REPO = Path(__file__).resolve().parents[2]
ONLINE = REPO / "mission" / "missions" / "online_scripted.yaml"
OFFLINE = REPO / "mission" / "missions" / "offline_scripted.yaml"

#: Runs ``diverid run`` and sends itself SIGNAL at engine tick TICK; writes the
#: number of poses the context was handed (``collect``) to COUNT_FILE at exit.
INTERRUPTED = r"""
import atexit, os, signal, sys
from mission import engine
from mission.context import MissionContext

tick_at, signum, count_file = int(sys.argv[1]), getattr(signal, sys.argv[2]), sys.argv[3]
taken = [0]
real_collect = MissionContext.collect
def collect(self, batch, *args, **kwargs):
    real_collect(self, batch, *args, **kwargs)
    taken[0] += len(batch)
MissionContext.collect = collect
ticks = [0]
real_tick = engine.Engine.tick
def tick(self):
    ticks[0] += 1
    if ticks[0] == tick_at:
        os.kill(os.getpid(), signum)
    return real_tick(self)
engine.Engine.tick = tick
atexit.register(lambda: open(count_file, "w").write(str(taken[0])))
from mission.cli import main
sys.exit(main(sys.argv[4:]))
"""


def interrupted_run(tmp_path: Path, name: str, tick: int, signame: str, *args: str):
    log = tmp_path / f"{name}.jsonl"
    count = tmp_path / f"{name}.count"
    done = subprocess.run(
        [sys.executable, "-c", INTERRUPTED, str(tick), signame, str(count), "run", str(ONLINE),
         "--quiet", "--log", str(log), *args],
        cwd=REPO, capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    assert "Traceback" not in done.stderr, done.stderr
    return done.returncode, log, int(count.read_text())


def samples_rows(log: Path) -> int:
    path = samples_path(log)
    return len(read_keypoint_csv(path)) if path.exists() else 0


def test_a_batch_round_trips_exactly_and_reads_as_a_dataset(tmp_path):
    store = SampleStore(tmp_path / "m.jsonl")
    rng = np.random.default_rng(3)
    adrs = rng.random((7, 45)) * 3.0
    poses = rng.random((7, 17, 3)) * [1920, 1080, 1]
    store.write(1.25, "training", 4, "diver_A", 2, (0.5, (1.0, -2.0)), adrs, poses, (1920, 1080))
    store.write(1.5, "training", 4, "diver_A", None, (0.5, None), adrs[:2], None, None)
    data = read_keypoint_csv(store.path)  # what diverid train --data reads
    assert len(data) == store.rows == 9 and data.subjects == ["diver_A"]
    assert set(data.role) == {"diver"} and set(data.session) == {"m"}
    assert data.width[0] == 1920 and data.height[0] == 1080 and data.width[-1] == 1
    assert np.allclose(data.keypoints[:7], np.round(poses, 3))
    assert np.isnan(data.keypoints[7:, :, :2]).all()  # a port without poses: ADRs only
    back = np.stack([data.extra[c].astype(float) for c in ADR_COLUMNS], axis=1)
    assert np.array_equal(back, np.concatenate([adrs, adrs[:2]]))  # bit for bit
    assert list(data.extra["collection"]) == ["4"] * 9
    assert data.extra["diver_north"][0] == "1.0" and data.extra["diver_north"][8] == ""


def test_every_pose_collected_is_on_disk_and_in_the_models_of_a_finished_mission(tmp_path):
    log = tmp_path / "whole.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(log)]) == 0
    records = read_log(log)
    collected = [r for r in records if r["event"] == "collected"]
    assert [(r["diver"], r["phase"]) for r in collected] == [
        ("diver_A", "training"), ("diver_B", "training"), ("diver_C", "training"),
        ("#1", "identification")]
    data = read_keypoint_csv(samples_path(log))
    assert data.subjects == ["#1", "diver_A", "diver_B", "diver_C"]
    numbers = data.extra["collection"].astype(int)
    for record in collected:  # each completed collection holds at least its F poses
        assert (numbers == record["collection"]).sum() >= record["frames"] == 50
    (models,) = [r for r in records if r["event"] == "models"]
    assert models["directory"] is None  # the scripted trainer cannot save: retrained on resume


# 8 seeded moments over the whole mission (~1,600 ticks), half SIGINT, half SIGTERM.
MOMENTS = [(int(t), s) for t, s in zip(np.random.default_rng(12).integers(20, 1700, 8),
                                        ["SIGINT", "SIGTERM"] * 4)]


@pytest.mark.parametrize("tick, signame", MOMENTS)
def test_a_signal_at_any_moment_ends_safe_with_every_sample_saved_and_resumes(
        tmp_path, capsys, tick, signame):
    code, log, taken = interrupted_run(tmp_path, "first", tick, signame)
    lines = log.read_text().splitlines()
    records = [json.loads(line) for line in lines]  # every line parses
    assert records[-1]["event"] == "summary"
    assert samples_rows(log) == taken  # nothing collected is lost
    concluded = any(r["event"] == "conclusion" for r in records)
    if concluded:  # the signal came after the mission had ended
        assert code == 0
        return
    (abort,) = [r for r in records if r["event"] == "abort"]
    assert abort["reason"] == "interrupted by the user" and abort["neutral"] == "confirmed"
    assert abort["disarm"] in ("disarmed", "already disarmed")
    if abort["outcome"] == "success":  # identified, then interrupted: nothing to resume
        assert code == 0
        return
    assert code == 130
    before = {r["diver"] for r in records if r["event"] == "collected" and r["phase"] == "training"}

    resumed = tmp_path / "resumed.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(resumed), "--resume", str(log)]) == 0
    assert "Traceback" not in capsys.readouterr().err
    after = read_log(resumed)
    (carried,) = [r for r in after if r["event"] == "resumed_from"]
    assert set(carried["collections"]) == before
    new = [r["diver"] for r in after if r["event"] == "collected" and r["phase"] == "training"
           and not r.get("carried")]
    assert not set(new) & before and len(new) == 3 - len(before)  # nobody collected twice
    states = [after[0]["initial"]] + [r["to"] for r in after if r["event"] == "transition"]
    assert states[0] == ("MODEL_TRAINING" if len(before) == 3 else "INIT")
    assert after[-1]["outcome"] == "success"
    # the new samples file holds the old samples first, then the new ones
    if samples_path(log).exists():
        old = samples_path(log).read_bytes()
        assert samples_path(resumed).read_bytes()[:len(old)] == old


def test_a_partial_collection_continues_with_the_same_diver(tmp_path, capsys):
    log = tmp_path / "cut.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(log),
                 "--set", "parameters.max_duration=70"]) == 1  # cut in diver_C's collection
    spec = load_mission(ONLINE)
    carried = load_resume(log, spec, tmp_path / "next.jsonl")
    assert list(carried.features_by_diver) == ["diver_A", "diver_B"]
    assert carried.partial is not None and 0 < len(carried.partial.adrs) < 50
    data = read_keypoint_csv(samples_path(log))
    numbers = data.extra["collection"].astype(int)
    first = np.stack([data.extra[c][numbers == carried.collections["diver_A"]].astype(float)
                      for c in ADR_COLUMNS], axis=1)[:50]
    assert np.array_equal(carried.features_by_diver["diver_A"], first)
    resumed = tmp_path / "next.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(resumed), "--resume", str(log)]) == 0
    after = read_log(resumed)
    notes = [r["message"] for r in after if r["event"] == "note"]
    assert any(m.startswith(f"continuing the interrupted mission's collection "
                            f"{carried.partial.collection}: {len(carried.partial.adrs)} poses")
               for m in notes)
    (diver_c,) = [r for r in after if r.get("diver") == "diver_C" and r["event"] == "collected"]
    assert diver_c["collection"] == carried.partial.collection
    (trained,) = [r for r in after if r["event"] == "note" and r["message"] == "trained online models"]
    assert trained["samples"] == {"diver_A": 50, "diver_B": 50, "diver_C": 50}


def test_an_offline_mission_keeps_its_identification_samples(tmp_path):
    log = tmp_path / "offline.jsonl"
    assert main(["run", str(OFFLINE), "--quiet", "--log", str(log)]) == 0
    data = read_keypoint_csv(samples_path(log))
    assert set(data.extra["phase"]) == {"identification"}
    assert data.subjects[0].startswith("#")


def test_a_log_run_again_starts_its_samples_afresh_and_a_fifo_is_refused(tmp_path, capsys):
    log = tmp_path / "again.jsonl"
    for _ in range(2):
        assert main(["run", str(OFFLINE), "--quiet", "--log", str(log)]) == 0
    collected = [r for r in read_log(log) if r["event"] == "collected"]
    numbers = read_keypoint_csv(samples_path(log)).extra["collection"].astype(int)
    assert set(numbers) == {r["collection"] for r in collected}  # the second run's only
    fifo_log = tmp_path / "fifo.jsonl"
    os.mkfifo(samples_path(fifo_log))
    assert main(["run", str(OFFLINE), "--quiet", "--log", str(fifo_log)]) == 2
    err = capsys.readouterr().err
    assert f"{samples_path(fifo_log)}: is not a regular file" in err and not fifo_log.exists()


CRASHING = '''
from mission.states.data_collection import DataCollectionState

class CrashMidCollection(DataCollectionState):
    def step(self, ctx, dt):
        if len(ctx.features_by_diver) == 1 and ctx.collected_count() >= 20:
            raise RuntimeError("perception pipeline died")
        return super().step(ctx, dt)
'''


@pytest.mark.parametrize("ending", ["crash", "link loss"])
def test_a_crash_or_a_lost_link_mid_collection_loses_no_sample(tmp_path, monkeypatch, state_module,
                                                               ending):
    from mission.context import MissionContext
    taken = []
    real = MissionContext.collect
    monkeypatch.setattr(MissionContext, "collect",
                        lambda self, batch, *a, **k: (real(self, batch, *a, **k), taken.append(len(batch))))
    if ending == "crash":
        state_module("crash_collection", CRASHING)
        override = "states.FIND_DIVER.states.DATA_COLLECTION.class=crash_collection:CrashMidCollection"
    else:
        override = "world.link_lost_at=42"  # while diver_B is being collected (40.2-44.7 s)
    log = tmp_path / "cut.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(log), "--set", override]) == 1
    records = read_log(log)
    (abort,) = [r for r in records if r["event"] == "abort"]
    assert abort["state"] == "DATA_COLLECTION" and abort["neutral"] == "confirmed"
    data = read_keypoint_csv(samples_path(log))
    assert len(data) == sum(taken) > 50  # diver_A's and the part of diver_B taken
    numbers = data.extra["collection"].astype(int)
    (done,) = [r["collection"] for r in records if r["event"] == "collected"]
    assert 0 < (numbers != done).sum() < 50  # the partial collection, kept


def test_read_log_names_a_damaged_line(tmp_path):
    log = tmp_path / "damaged.jsonl"
    log.write_text('{"event": "start", "t": 0}\n{"event": "transition"\n')
    with pytest.raises(InputError, match="is not JSON") as err:
        read_log(log)
    assert f"{log}:2" in str(err.value)
    with pytest.raises(InputError, match="cannot be read"):
        read_log(tmp_path / "absent.jsonl")
