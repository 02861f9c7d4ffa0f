"""INIT waits for a just-booted vehicle (issue 11): the simulated ArduSub starts in
its boot state at the same instant as the mission (``simulator.boot: true``, the
in-process twin of ``diverid sim --boot``); INIT's mode and arming
requests are refused as not ready, retried within vehicle.ready_timeout, and the
mission succeeds — or, with a readiness timeout too short, fails with the reason."""

from __future__ import annotations

import integration_helpers as helpers
from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission
from mission.wiring import build_parts


def fly_just_booted(*overrides: str):
    spec = load_mission(helpers.OFFLINE, [helpers.PLACED, "parameters.target=diver_1", "simulator.boot=true",
                                          *overrides])
    parts = build_parts(spec)
    assert parts.vehicle.autopilot.booting  # booted at the mission's first instant
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=parts.models, trainer=parts.trainer, log=MissionLog())
    try:
        return engine, engine.run()
    finally:
        parts.close()


def test_a_mission_started_with_the_autopilot_booting_waits_arms_and_succeeds():
    engine, result = fly_just_booted()
    assert result.outcome == "success", result.reason
    notes = [r["message"] for r in engine.log.of("vehicle")]
    assert any("not ready for mode ALT_HOLD: MAV_RESULT_FAILED (Mode change failed: ALT_HOLD need alt "
               "estimate)" in n for n in notes)
    assert engine.log.of("transition")[0]["t"] >= 3.0  # INIT left once the vehicle was ready


def test_a_readiness_timeout_too_short_fails_naming_what_was_missing():
    engine, result = fly_just_booted("vehicle.ready_timeout=1")
    assert result.outcome == "aborted" and result.final_state == "INIT"
    assert result.reason == ("CommandError in state INIT: vehicle refused mode ALT_HOLD: "
                             "MAV_RESULT_FAILED (Mode change failed: ALT_HOLD need alt estimate), "
                             "still after 1 s")
    assert engine.log.of("abort")[0]["neutral"] == "confirmed"


def test_without_boot_the_simulated_vehicle_is_ready_at_once():
    spec = load_mission(helpers.OFFLINE, [helpers.PLACED, "parameters.target=diver_1"])
    parts = build_parts(spec)
    try:
        assert not parts.vehicle.autopilot.booting
    finally:
        parts.close()
