"""The perception's ground truth in the mission log, and a DATA_COLLECTION
timeout marking its diver checked (scripted world, real engine and YAML)."""

from __future__ import annotations

from mission.log import read_log
from mission.plots import plot_log

TRUTH = {"bodies": "scripted", "divers": [
    {"label": "diver_A", "position": [5.0, 3.0, 2.5], "heading": 3.7},
    {"label": "diver_B", "position": [-6.0, 3.5, 2.5], "heading": -0.5}]}


def test_the_engine_logs_the_perception_ground_truth_once_at_the_start(run_mission, tmp_path):
    calls = []

    def offer_truth(engine):
        engine.ctx.perception.ground_truth = lambda: calls.append(1) or TRUTH

    run = run_mission("offline", "parameters.target=diver_A", engine_hook=offer_truth)
    assert run.result.outcome == "success" and calls == [1]
    records = read_log(run.log_path)
    assert [r["event"] for r in records[:2]] == ["start", "world"]
    [world] = [r for r in records if r["event"] == "world"]
    assert world["t"] == 0.0 and world["divers"] == TRUTH["divers"]
    assert world["bodies"] == "scripted"
    files = plot_log(run.log_path, tmp_path / "plots")
    assert [f.name for f in files] == ["trajectory.png", "timeline.png"]
    assert all(f.stat().st_size > 0 for f in files)


def test_without_ground_truth_there_is_no_world_record(run_mission):
    run = run_mission("offline", "parameters.target=diver_A")
    assert run.log.of("world") == []


def test_a_collection_timeout_marks_the_diver_checked_so_search_moves_on(run_mission):
    # No pose passes the filter: every collection times out (the shipped
    # simulator missions route that timeout to ANGLE_YAW).
    run = run_mission("offline", "world.filter_pass=0", "parameters.max_duration=100",
                      "states.FIND_DIVER.params.collection_timeout=5",
                      "states.FIND_DIVER.transitions.unusable=ANGLE_YAW")
    timeouts = [r for r in run.log.of("transition")
                if r["from"] == "DATA_COLLECTION" and r["outcome"] == "timeout"]
    assert len(timeouts) >= 3 and all(r["to"] == "ANGLE_YAW" for r in timeouts)
    # Each timed-out diver is skipped: SEARCH goes on to the next one, not back to it.
    assert [r["track"] for r in timeouts[:3]] == ["diver_A", "diver_B", "diver_C"]
    checked = run.engine.ctx.divers_checked[:3]
    assert [c.name for c in checked] == ["#1", "#2", "#3"]
    assert all(c.unusable and c.label is None and c.position is not None for c in checked)
    notes = [r for r in run.log.of("note") if r.get("checked")]
    assert notes[0]["checked"] == "#1" and notes[0]["track"] == "diver_A"
    assert "fewer than 50 usable poses" in notes[0]["message"]
    summary = run.engine.summary()["checked"][0]
    assert summary["unusable"] is True and summary["label"] is None
    assert run.engine.ctx.decisions == []  # nothing was identified from them

