"""The whole online mission over the simulator: meet three strangers, train, identify."""

from __future__ import annotations

import json

import pytest

import integration_helpers as _helpers

MEET = ["SEARCH", "APPROACH", "DATA_COLLECTION"]


@pytest.mark.slow
def test_online_mission_meets_trains_and_identifies_a_random_target(diverid_run):
    run = diverid_run(_helpers.ONLINE)
    assert run.code == 0, run.err
    states = run.states
    training = (["INIT"] + MEET + ["ANGLE_YAW"] + MEET + ["ANGLE_YAW"] + MEET
                + ["MODEL_TRAINING", "INIT"])
    assert states[:len(training)] == training
    rest = states[len(training):]
    assert rest[0] == "SEARCH" and rest[-2:] == ["IDENTIFICATION", "CONCLUSION"]
    assert rest.count("IDENTIFICATION") == len(run.summary["decisions"]) <= 3
    # The robot named the divers in meeting order and trained on F poses each.
    met = {n["diver"]: n["track"] for n in run.of("note") if n.get("diver")}
    assert list(met) == ["diver_A", "diver_B", "diver_C"]
    trained = next(n for n in run.of("note") if n["message"] == "trained online models")
    assert trained["samples"] == {"diver_A": 50, "diver_B": 50, "diver_C": 50}
    assert trained["model"] == "All_NN_SVM"
    # The random target was found, and it really was the diver of that name.
    target = run.of("target")[0]["target"]
    assert target in met and run.summary["identified"] == target
    assert run.summary["decisions"][-1]["track"] == met[target]
    # Strangers: ANSUR II people outside the training set.
    subjects = json.loads((_helpers.MODELS / "subjects.json").read_text())["subjects"]
    training_people = {e["ansur_subject_id"] for e in subjects.values()}
    world = run.of("world")[0]
    assert world["bodies"] == "ansur" and len(world["divers"]) == 3
    assert not {d["subject"] for d in world["divers"]} & training_people
    assert set(met.values()) == {d["label"] for d in world["divers"]}
