"""Whole offline missions in lock-step over real MAVLink: the exact states and exit codes."""

from __future__ import annotations

import json

import pytest

from mission.cli import main

import integration_helpers as _helpers
FIRST, NEXT, OFFLINE, PLACED, MODELS = (_helpers.FIRST, _helpers.NEXT, _helpers.OFFLINE,
                                        _helpers.PLACED, _helpers.MODELS)


def test_shipped_offline_mission_finds_its_target(diverid_run):
    run = diverid_run(OFFLINE, quiet=False)
    assert run.code == 0, run.err
    assert "mission offline-three-divers: success — target diver_3 identified" in run.out
    assert run.summary["outcome"] == "success"
    assert "ANGLE_YAW" in run.states and run.states[-1] == "CONCLUSION"
    # The divers in the water are the ANSUR II people the models were trained on.
    subjects = json.loads((MODELS / "subjects.json").read_text())["subjects"]
    world = run.of("world")[0]
    assert world["bodies"] == "models"
    assert {d["label"]: d["subject"] for d in world["divers"]} == \
        {label: subjects[label]["ansur_subject_id"] for label in ("diver_1", "diver_2", "diver_3")}


def test_target_is_the_first_diver(diverid_run):
    run = diverid_run(OFFLINE, PLACED, "parameters.target=diver_1")
    assert run.code == 0
    assert run.states == FIRST + ["CONCLUSION"]
    [decision] = run.summary["decisions"]
    assert decision["label"] == "diver_1" and decision["is_target"]
    assert decision["track"] == "diver_1"  # the simulator's truth: it was diver_1
    assert decision["confidence"] >= 0.5


def test_target_is_the_second_diver_after_one_angle_yaw(diverid_run):
    run = diverid_run(OFFLINE, PLACED, "parameters.target=diver_2")
    assert run.code == 0
    assert run.states == FIRST + NEXT + ["CONCLUSION"]
    decisions = run.summary["decisions"]
    assert [d["track"] for d in decisions] == ["diver_1", "diver_2"]
    assert [d["label"] for d in decisions] == ["diver_1", "diver_2"]
    assert [d["is_target"] for d in decisions] == [False, True]


def test_target_absent_checks_every_diver_then_fails(diverid_run):
    run = diverid_run(OFFLINE, PLACED, "parameters.target=diver_4")
    assert run.code == 1
    assert run.states == FIRST + NEXT + NEXT + ["CONCLUSION"]
    assert run.summary["outcome"] == "failure"
    assert "3 of 3 divers checked, none was diver_4" in run.summary["reason"]
    decisions = run.summary["decisions"]
    assert [d["track"] for d in decisions] == ["diver_1", "diver_2", "diver_3"]
    assert not any(d["is_target"] for d in decisions)
    # The vehicle really flew: it reported its position over MAVLink all along.
    positions = [s["position"] for s in run.of("sample")]
    assert all(p is not None for p in positions)
    assert max(abs(p[0]) + abs(p[1]) for p in positions) > 2.0


def test_same_seed_same_log_other_seed_other_log(diverid_run):
    first = diverid_run(OFFLINE, "parameters.target=diver_1")
    second = diverid_run(OFFLINE, "parameters.target=diver_1")
    assert first.log_path.read_text() == second.log_path.read_text()
    other = diverid_run(OFFLINE, "parameters.target=diver_1", "parameters.seed=8")
    assert other.log_path.read_text() != first.log_path.read_text()


def test_a_diver_the_models_do_not_know_is_bad_input(diverid_run):
    run = diverid_run(OFFLINE, "simulator.divers=[diver_9, diver_1]")
    assert run.code == 2
    assert ("--set simulator.divers=[diver_9, diver_1]: simulator.divers[0]: found 'diver_9', "
            "expected one of the people the models were trained on: diver_1, diver_2") in run.err
    assert "Traceback" not in run.err


@pytest.mark.parametrize("overrides, message", [
    (["perception.backend=scripted"],
     "parameters.clock: found the simulated clock with perception.backend 'scripted', expected "
     "perception.backend: sim"),
    (["vehicle.driver=scripted"],
     "perception.backend: found perception.backend sim with vehicle.driver 'scripted', expected "
     "vehicle.driver: mavlink"),
])
def test_simulator_parts_that_do_not_fit_exit_2(diverid_run, overrides, message):
    run = diverid_run(OFFLINE, *overrides)
    assert run.code == 2 and message in run.err


def test_shipped_missions_validate_with_the_sim_backend(capsys):
    for name in ("offline", "online"):
        assert main(["validate", str(OFFLINE.with_name(f"{name}.yaml"))]) == 0
    out = capsys.readouterr().out
    assert "OK — offline mission 'offline-three-divers'" in out
    assert "OK — online mission 'online-three-divers'" in out
