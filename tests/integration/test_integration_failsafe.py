"""Link loss in the middle of a simulated mission: a safe, recorded outcome."""

from __future__ import annotations


from drivers.sim.autopilot import NEUTRAL_INPUT
from drivers.vehicle import NEUTRAL
from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission
from mission.wiring import build_parts

import integration_helpers as _helpers


def test_link_lost_during_approach_aborts_with_neutral_and_a_record(tmp_path):
    spec = load_mission(_helpers.OFFLINE, [_helpers.PLACED, "parameters.target=diver_2",
                                           "world.link_lost_at=4.0"])
    parts = build_parts(spec)
    try:
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, trainer=parts.trainer,
                        log=MissionLog(tmp_path / "lost.jsonl"))
        result = engine.run()
        driver = parts.vehicle.driver
        # The driver saw the silence after link_timeout and commanded neutral.
        assert driver.link_lost
        assert driver.demand == NEUTRAL and driver.last_control_sent == (0, 0, 500, 0)
        parts.vehicle.lockstep.tick()  # deliver what it sent: the autopilot got neutral sticks
        assert parts.vehicle.autopilot.pilot == NEUTRAL_INPUT
    finally:
        parts.close()
    assert result.outcome == "aborted" and not result.success
    assert "vehicle link lost" in result.reason and "no heartbeat from vehicle" in result.reason
    assert result.final_state == "APPROACH"
    # Lost at 4 s, detected once no heartbeat came for link_timeout (3 s, heartbeats at 1 Hz).
    assert 6.0 <= result.time <= 7.5
    abort = engine.log.of("abort")[0]
    assert abort["state"] == "APPROACH" and abort["neutral_failed"] is None
    assert engine.log.records[-1]["event"] == "summary"
    assert engine.log.records[-1]["outcome"] == "aborted"


def test_link_lost_exits_1(diverid_run):
    run = diverid_run(_helpers.OFFLINE, "world.link_lost_at=4.0")
    assert run.code == 1
    assert run.summary["outcome"] == "aborted"
    assert "vehicle link lost" in run.summary["reason"]


def test_no_vehicle_heartbeat_at_all_aborts_at_connect(diverid_run):
    run = diverid_run(_helpers.OFFLINE, "world.link_lost_at=0", "vehicle.connect_timeout=2")
    assert run.code == 1
    assert run.summary["outcome"] == "aborted"
    assert "no vehicle heartbeat" in run.summary["reason"] and "within 2 s" in run.summary["reason"]
    assert run.summary["states"] == ["INIT"] and run.summary["decisions"] == []
