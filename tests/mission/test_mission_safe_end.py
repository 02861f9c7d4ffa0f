"""Every end is safe (issue 11): neutral confirmed on the link, then disarm, recorded.

The scripted world checks the engine's abort path and its records in
milliseconds; the simulator missions fly the real MAVLink driver against the
in-process ArduSub on 127.0.0.1 in lock-step and check the autopilot itself:
after SIGINT in any state, a state exception, link loss or a stalled autopilot
it ends disarmed, with neutral sticks.
"""

from __future__ import annotations

import signal

import pytest

import integration_helpers as helpers
from drivers.sim.autopilot import NEUTRAL_INPUT
from mission.cli import main
from mission.engine import Engine
from mission.log import MissionLog, read_log
from mission.spec import load_mission
from mission.wiring import build_parts


@pytest.fixture(autouse=True)
def ctrl_c_raises_keyboard_interrupt():
    """These tests press Ctrl-C with signal.raise_signal. A test run started in the
    background by a shell without job control inherits SIGINT ignored (Python then
    installs no handler), so give SIGINT Python's own handler for each test."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def abort_record(records: list[dict]) -> dict:
    (abort,) = [r for r in records if r["event"] == "abort"]
    return abort


# --------------------------------------------------------------------------- scripted world

def test_an_exception_ends_with_neutral_confirmed_then_disarmed(run_mission, state_module):
    state_module("crash_states", '''
from mission.states.approach import ApproachState

class Crashing(ApproachState):
    def step(self, ctx, dt):
        raise RuntimeError("controller diverged")
''')
    run = run_mission("offline", "states.FIND_DIVER.states.APPROACH.class=crash_states:Crashing")
    vehicle = run.parts.vehicle
    assert [c for _, c in vehicle.commands][-2:] == ["neutral", "disarm"]
    assert not vehicle.telemetry.armed and vehicle.world.setpoint.surge == 0.0
    records = read_log(run.log_path)
    abort = abort_record(records)
    assert (abort["neutral"], abort["neutral_failed"], abort["disarm"]) == ("confirmed", None, "disarmed")
    assert abort["outcome"] == "aborted"
    assert records[-1]["safe_stop"] == {"neutral": "confirmed", "neutral_error": None,
                                        "disarm": "disarmed"}


def test_disarm_on_abort_false_leaves_the_vehicle_armed_in_neutral(run_mission):
    run = run_mission("offline", "parameters.max_duration=6", "vehicle.disarm_on_abort=false")
    vehicle = run.parts.vehicle
    assert run.result.outcome == "aborted"
    assert "disarm" not in [c for _, c in vehicle.commands]
    assert vehicle.telemetry.armed and vehicle.commands[-1][1] == "neutral"
    assert run.engine.safe_stop["disarm"] == "not requested (vehicle.disarm_on_abort is false)"


def test_disarm_on_abort_is_a_validated_vehicle_field(mission_files):
    from perception.errors import InputError
    assert load_mission(mission_files["offline"]).vehicle.disarm_on_abort is True
    with pytest.raises(InputError) as error:
        load_mission(mission_files["offline"], ["vehicle.disarm_on_abort=3"])
    assert str(error.value) == ("--set vehicle.disarm_on_abort=3: vehicle.disarm_on_abort: "
                                "found 3 (an integer), expected true or false")


def test_link_loss_requests_disarm_and_records_it_unconfirmed(run_mission):
    run = run_mission("offline", "world.link_lost_at=5.0")
    assert [c for _, c in run.parts.vehicle.commands][-2:] == ["neutral", "disarm"]
    disarm = abort_record(read_log(run.log_path))["disarm"]
    assert disarm.startswith("not confirmed (LinkLostError: disarming not confirmed")


def test_a_vehicle_never_reached_is_not_sent_a_disarm(run_mission):
    run = run_mission("offline", "world.link_lost_at=0")
    assert [c for _, c in run.parts.vehicle.commands] == ["connect", "neutral"]
    assert run.engine.safe_stop["disarm"] == "not requested (the vehicle was never reached)"


def test_sigint_during_conclusions_disarm_is_not_an_abort_of_the_identification(run_mission):
    def hook(engine):
        vehicle = engine.ctx.vehicle
        real = vehicle.disarm
        calls = []

        def disarm(timeout=5.0):  # Ctrl-C lands while CONCLUSION waits for the disarm
            calls.append(engine.state)
            if len(calls) == 1:
                signal.raise_signal(signal.SIGINT)
            real(timeout)

        vehicle.disarm = disarm

    run = run_mission("offline", engine_hook=hook)
    assert run.result.outcome == "success" and run.result.success and run.result.interrupted
    assert run.result.identified is not None
    assert run.result.reason.startswith(f"target {run.result.identified.label} identified")
    assert "interrupted by the user" in run.result.reason
    records = read_log(run.log_path)
    assert abort_record(records)["outcome"] == "success" and records[-1]["outcome"] == "success"
    assert records[-1]["safe_stop"]["disarm"] == "disarmed"  # the abort disarmed it after all
    assert not run.parts.vehicle.telemetry.armed


TERM_STATES = '''
import signal
from mission.states.conclusion import ConclusionState
from mission.states.search import SearchState

class TermInSearch(SearchState):
    def step(self, ctx, dt):
        if ctx.time_in_state > 1.0:
            signal.raise_signal(signal.SIGTERM)
        return super().step(ctx, dt)

class TermDuringDisarm(ConclusionState):
    def enter(self, ctx):
        vehicle, real = ctx.vehicle, ctx.vehicle.disarm
        def disarm(timeout=5.0):
            vehicle.disarm = real
            signal.raise_signal(signal.SIGTERM)
            real(timeout)
        vehicle.disarm = disarm
        super().enter(ctx)
'''


@pytest.mark.parametrize("override, code, outcome", [
    ("states.FIND_DIVER.states.SEARCH.class=term_states:TermInSearch", 130, "aborted"),
    ("states.CONCLUSION.class=term_states:TermDuringDisarm", 0, "success"),
])
def test_sigterm_under_diverid_run(mission_files, state_module, tmp_path, override, code, outcome):
    state_module("term_states", TERM_STATES)
    log = tmp_path / "run.jsonl"
    assert main(["run", str(mission_files["offline"]), "--quiet", "--log", str(log),
                 "--set", override]) == code
    records = read_log(log)
    abort = abort_record(records)
    assert abort["reason"] == "interrupted by the user" and abort["outcome"] == outcome
    assert (abort["neutral"], abort["disarm"]) == ("confirmed", "disarmed")
    assert records[-1]["event"] == "summary" and records[-1]["outcome"] == outcome


# --------------------------------------------------------------------------- the simulator

def fly_simulator(*overrides: str, engine_hook=None, tmp_path=None):
    spec = load_mission(helpers.OFFLINE, [helpers.PLACED, "parameters.target=diver_2", *overrides])
    parts = build_parts(spec)
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=parts.models, trainer=parts.trainer, log=MissionLog())
    if engine_hook is not None:
        engine_hook(engine, parts)
    return engine, engine.run(), parts


def assert_stopped(engine, parts) -> None:
    """The autopilot itself is disarmed with neutral sticks, neutral went out whole."""
    abort = engine.log.of("abort")[0]
    assert abort["neutral"] == "confirmed" and abort["neutral_failed"] is None
    assert parts.vehicle.driver.last_control_sent == (0, 0, 500, 0)
    parts.vehicle.lockstep.tick()  # deliver the last packets
    autopilot = parts.vehicle.autopilot
    assert not autopilot.armed and autopilot.pilot == NEUTRAL_INPUT


@pytest.mark.parametrize("state", ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION",
                                   "IDENTIFICATION", "ANGLE_YAW", "CONCLUSION"])
def test_sigint_in_each_state_ends_disarmed_in_neutral(state):
    def hook(engine, parts):
        target = engine.states[state]
        real = target.step

        def step(ctx, dt):
            if ctx.time_in_state >= 0.5 or state in ("INIT", "IDENTIFICATION", "CONCLUSION"):
                target.step = real
                signal.raise_signal(signal.SIGINT)
            return real(ctx, dt)

        target.step = step

    engine, result, parts = fly_simulator(engine_hook=hook)
    try:
        assert result.interrupted and result.final_state == state
        assert result.outcome == ("success" if state == "CONCLUSION" else "aborted")
        # CONCLUSION disarmed on entering, before the signal landed in its step.
        expected = "already disarmed" if state == "CONCLUSION" else "disarmed"
        assert engine.log.of("abort")[0]["disarm"] == expected
        assert_stopped(engine, parts)
    finally:
        parts.close()


def test_link_loss_in_a_simulated_mission_still_disarms_over_the_uplink():
    engine, result, parts = fly_simulator("world.link_lost_at=6.0")
    try:
        assert result.outcome == "aborted" and "vehicle link lost" in result.reason
        # The downlink is cut, so nothing confirms the disarm — but it went out and arrived.
        assert engine.log.of("abort")[0]["disarm"].startswith("not confirmed (LinkLostError")
        assert_stopped(engine, parts)
        assert any("link lost" in r["message"] for r in engine.log.of("vehicle"))
    finally:
        parts.close()


def test_a_stalled_autopilot_resumes_into_neutral_and_disarm():
    frozen = {"from": 6.0, "resumed": False}
    inputs: list = []

    def hook(engine, parts):
        vehicle = parts.vehicle
        real_tick = vehicle._tick

        def tick(dt=None):  # the autopilot process freezes at 6 s: time goes on, nobody reads
            if vehicle.lockstep.clock.now() - vehicle.start_time >= frozen["from"] and \
                    not frozen["resumed"]:
                vehicle.lockstep.clock.advance(vehicle.lockstep.dt if dt is None else dt)
                return
            real_tick(dt)

        vehicle._tick = tick
        autopilot = vehicle.autopilot
        real_input = autopilot._pilot_input
        autopilot._pilot_input = lambda pilot: (inputs.append(pilot), real_input(pilot))

    engine, result, parts = fly_simulator(engine_hook=hook)
    try:
        assert result.outcome == "aborted" and "vehicle link lost" in result.reason
        assert 8.9 <= result.time <= 9.2  # last heartbeat before 6 s + link_timeout 3 s
        frozen["resumed"] = True
        inputs.clear()
        parts.vehicle.lockstep.tick()  # it resumes and reads its backlog, oldest first
        stale = [p for p in inputs if p != NEUTRAL_INPUT]
        assert len(stale) <= 11 and inputs[len(stale):] == [NEUTRAL_INPUT] * (len(inputs) - len(stale))
        assert len(inputs) - len(stale) >= 40  # the rest of the stall: neutral only
        autopilot = parts.vehicle.autopilot
        assert not autopilot.armed and autopilot.pilot == NEUTRAL_INPUT  # the disarm was queued too
    finally:
        parts.close()
