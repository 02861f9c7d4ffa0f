"""Issue 10 over the simulator: the difficulty presets in whole missions (the
real engine, MAVLink to the in-process ArduSub in lock-step, the shipped
models)."""

from __future__ import annotations

import integration_helpers as helpers
from mission.engine import Engine
from mission.integration.world import build_world, water_conditions
from mission.log import MissionLog
from mission.spec import load_mission
from mission.trials import run_trials
from mission.wiring import build_parts

OFFLINE = helpers.OFFLINE
#: An ANSUR II person the models never saw (the stranger of `diverid trials
#: --preset pool` trial 5, seed 0).
STRANGER = 17258


def alone(who: str) -> str:
    return f"world.divers=[{{{who}, bearing_deg: 0, distance: 4.0}}]"


def test_a_strangers_window_is_rejected_and_a_known_divers_is_not(diverid_run):
    common = ("simulator.preset=pool", "parameters.divers=1", "parameters.target=diver_2")
    stranger = diverid_run(OFFLINE, *common, alone(f"label: stranger_1, subject: {STRANGER}"))
    [decision] = stranger.of("identity")
    assert decision["label"] is None and not decision["is_target"]   # nobody known
    assert decision["track"] == "stranger_1" and stranger.code == 1
    known = diverid_run(OFFLINE, *common, alone("label: diver_2"))
    [decision] = known.of("identity")
    assert decision["label"] == "diver_2" and decision["is_target"] and known.code == 0


def test_a_pool_mission_has_strangers_several_in_view_latency_and_drops():
    spec = load_mission(OFFLINE, ["simulator.preset=pool", "parameters.target=diver_3"])
    water = water_conditions(spec)
    assert water.strangers == 1 and water.latency_s > 0 and water.frame_drop_rate > 0
    world, subjects = build_world(spec)
    assert sorted(subjects) == ["diver_1", "diver_2", "diver_3", "stranger_1"]
    parts = build_parts(spec)
    try:
        ages = []

        def on_tick(ctx):
            if ctx.drp is not None:
                ages.append(ctx.drp.age)

        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, log=MissionLog(), on_tick=on_tick)
        result = engine.run()
        perception = parts.perception
        assert perception.frames_dropped > 0
        assert 0.01 < perception.frames_dropped / perception.frames < 0.1
    finally:
        parts.close()
    [truth] = engine.log.of("world")
    assert {d["label"]: d["role"] for d in truth["divers"]}["stranger_1"] == "stranger"
    assert truth["water"]["preset"] == "pool"
    # The DRP lags the frames by the camera's latency.
    assert ages and min(ages) >= water.latency_s - 1e-6
    assert result.outcome in ("success", "failure")


def test_trials_report_the_open_set_and_the_missions():
    report = run_trials(1, seed=0, framework="offline", preset="pool")
    assert report["preset"] == "pool"
    assert set(report["open_set"]) == {"strangers_checked", "rejected", "named",
                                       "taken_for_target"}
    assert report["trials"][0]["divers"].count("stranger_1") == 1
    assert {"aborted", "successes", "time_to_conclude", "given_up"} <= set(report)
