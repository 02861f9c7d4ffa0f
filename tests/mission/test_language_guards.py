"""Guards (monitors) declared once for a mission or a sub-mission preempt
whatever state is active — a state, a sub-mission, parallel regions — with
the outcome the YAML maps; the built-in SURFACE state takes the vehicle up."""

from __future__ import annotations

import textwrap

import pytest
from language_missions import run, write

from mission.spec import load_mission
from perception.errors import InputErrors

#: Each guard kind with a world that makes it fire at about 2 s of mission time.
GUARDS = {
    "battery_low": ("{below: 15.0, outcome: low}", ["world.battery_voltage=16.0",
                                                     "world.battery_drain=0.5"]),
    "battery_remaining": ("{below: 80, outcome: low}", ["world.battery_voltage=16.8",
                                                         "world.battery_drain=0.32"]),
    "leak": ("{outcome: low}", ["world.leak_at=2.0"]),
    "link_quiet": ("{after: 1.0, outcome: low}", ["world.heartbeat_gap={start: 1.0, end: 9.0}"]),
    "mission_time": ("{after: 2.0, outcome: low}", []),
    "max_depth": ("{above: 0.5, outcome: low}", []),   # WORK heaves down at 0.25 m/s
    "min_depth": ("{below: 9.5, outcome: low}", ["world.start_depth=10"]),
}

#: The kinds of state a guard preempts: WORK is a state, a sub-mission, parallel regions.
WORK = {
    "state": """\
        WORK: {class: lang_states.py:Wait, params: {seconds: 30, heave: HEAVE},
               transitions: {done: CONCLUSION}}
        """,
    "submission": """\
        WORK:
          outcomes: [finished]
          states:
            FIRST: {class: lang_states.py:Wait, params: {seconds: 0.5, heave: HEAVE},
                    transitions: {done: SECOND}}
            SECOND: {class: lang_states.py:Wait, params: {seconds: 30, heave: HEAVE},
                     transitions: {done: finished}}
          transitions: {finished: CONCLUSION}
        """,
    "parallel": """\
        WORK:
          parallel:
            LEFT:
              outcomes: [finished]
              states:
                A: {class: lang_states.py:Wait, params: {seconds: 30, heave: HEAVE},
                    transitions: {done: finished}}
            RIGHT:
              outcomes: [finished]
              states:
                B: {class: lang_states.py:Wait, params: {seconds: 30, heave: HEAVE},
                    transitions: {done: finished}}
          policy: first
          transitions: {finished: CONCLUSION}
        """,
}
LAST = {"state": "WORK", "submission": "SECOND", "parallel": "A + B"}


def mission(tmp_path, kind: str, guard: str, condition: str):
    heave = "0.5" if guard == "min_depth" else "-0.5"
    states = "INIT: {class: Init, transitions: {ready: WORK}}\n" + textwrap.dedent(
        WORK[kind].replace("HEAVE", heave)) + (
        "SURFACE: {class: Surface, timeout: {after: 60, outcome: surfaced}, "
        "transitions: {surfaced: CONCLUSION}}\n"
        "CONCLUSION: {class: Conclusion, params: {outcome: success}}\n")
    extra = f"guards:\n  {guard}: {condition}\ntransitions: {{low: SURFACE}}\n"
    return write(tmp_path, states, extra=extra)


@pytest.mark.parametrize("kind", list(WORK))
@pytest.mark.parametrize("guard", list(GUARDS))
def test_each_guard_preempts_each_kind_of_state(tmp_path, kind, guard):
    condition, world = GUARDS[guard]
    ran = run(mission(tmp_path, kind, guard, condition), *world)
    assert ran.states[-2:] == ["SURFACE", "CONCLUSION"]
    assert ran.states[ran.states.index("SURFACE") - 1] == LAST[kind]
    fired, = ran.log.of("guard")
    assert (fired["guard"], fired["kind"], fired["outcome"]) == (guard, guard, "low")
    assert fired["state"] == LAST[kind]
    assert 1.0 <= fired["t"] <= 2.6
    preempted = [r for r in ran.log.of("transition") if r.get("guard")][0]
    assert (preempted["from"], preempted["to"], preempted["outcome"]) == (LAST[kind],
                                                                          "SURFACE", "low")
    assert ran.result.outcome == "success"
    if kind == "parallel":
        assert sorted(ran.engine.ctx.exited[-2:]) == ["A", "B"]  # both regions stopped


def test_a_sub_mission_guard_raises_one_of_its_outcomes(tmp_path):
    ran = run(write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK:
          outcomes: [finished, too_long]
          guards: {mission_time: {after: 1.5, outcome: too_long}}
          states:
            FIRST: {class: lang_states.py:Wait, params: {seconds: 30}, transitions: {done: finished}}
          transitions: {finished: CONCLUSION, too_long: LATE}
        LATE: {class: Conclusion, params: {outcome: failure}}
        CONCLUSION: {class: Conclusion, params: {outcome: success}}
        """))
    assert ran.states == ["INIT", "FIRST", "LATE"]
    assert ran.outcomes[-2:] == ["too_long", "failure"]
    assert ran.log.of("guard")[0]["t"] == pytest.approx(1.5, abs=0.06)


def test_a_guard_fires_once_and_ends_a_pause(tmp_path):
    holder = {}

    def on_tick(ctx):
        engine = holder["engine"]
        if ctx.state == "WORK" and not engine.paused and not engine.log.of("pause"):
            engine.pause("operator")

    condition, world = GUARDS["battery_low"]
    ran = run(mission(tmp_path, "state", "battery_low", condition), *world, on_tick=on_tick,
              engine_hook=lambda e: holder.update(engine=e))
    assert ran.states == ["INIT", "WORK", "SURFACE", "CONCLUSION"]
    resume, = ran.log.of("resume")
    assert resume["by"] == "guard battery_low"
    assert len(ran.log.of("guard")) == 1  # the battery stays low in SURFACE: fired once


def test_a_guard_without_its_reading_is_noted_once(tmp_path):
    ran = run(mission(tmp_path, "state", "leak", "{outcome: low}"),
              "states.WORK.params.seconds=12")  # the scripted vehicle reports no leak sensor
    assert not ran.log.of("guard")
    notes = [r["message"] for r in ran.log.of("note") if "guard" in r["message"]]
    assert notes == ["guard leak: no leak detector from the vehicle after 10 s; it cannot fire "
                     "until there is one"]


def test_surface_rises_until_shallow(tmp_path):
    ran = run(write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: SURFACE}}
        SURFACE: {class: Surface, params: {heave: 0.5, surfaced_depth: 0.3},
                  timeout: {after: 60, outcome: surfaced}, transitions: {surfaced: CONCLUSION}}
        CONCLUSION: {class: Conclusion, params: {outcome: success}}
        """), "world.start_depth=3")
    # 2.7 m at half of max_heave (0.5 m/s): 10.8 s
    assert ran.when("SURFACE") == pytest.approx(10.8, abs=0.15)
    assert ran.engine.ctx.telemetry.depth <= 0.3


def load_errors(path) -> list[str]:
    with pytest.raises(InputErrors) as info:
        load_mission(path)
    return [str(e).split(": ", 1)[1] for e in info.value.errors]


def test_guard_mistakes_are_located(tmp_path):
    base = mission(tmp_path, "state", "battery_low", "{below: 15.0, outcome: low}")
    text = base.read_text()
    base.write_text(text.replace("battery_low:", "battery_lwo:"))
    assert load_errors(base) == [
        "guards.battery_lwo: found the guard kind 'battery_lwo', expected one of max_depth, "
        "min_depth, battery_low, battery_remaining, leak, link_quiet, mission_time (or kind: "
        "one of them) (did you mean battery_low?)"]
    base.write_text(text.replace("transitions: {low: SURFACE}", "transitions: {lwo: SURFACE}"))
    assert load_errors(base) == [
        "transitions.low: found no transition for the outcome 'low' of the guard battery_low, "
        "expected low: STATE in the mission's transitions",
        "transitions.lwo: found the outcome 'lwo', which no guard of the mission raises, "
        "expected one of low"]
    base.write_text(text.replace("battery_low: {below: 15.0, outcome: low}",
                                 "battery_warn: {kind: battery_low, outcome: low}"))
    assert load_errors(base) == ["guards.battery_warn.below: found no such key, expected "
                                 "below: a number > 0 and <= 1000 (V)"]


def test_battery_and_leak_readings_come_over_mavlink():
    """The driver reads SYS_STATUS's battery and ArduSub's leak STATUSTEXT from the
    simulated ArduSub over 127.0.0.1 — what the battery and leak guards read."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from drivers.sim.lockstep import Lockstep

    with Lockstep.on_loopback(dt=0.05) as ls:
        vehicle = ls.vehicle
        vehicle.connect()
        for _ in range(60):
            ls.tick()
            vehicle.update()
        tel, now = vehicle.telemetry, ls.clock.now()
        assert 13.6 < tel.battery_voltage <= 16.8 and tel.fresh("battery_voltage", now, 1.5)
        assert 90 < tel.battery_remaining <= 100
        assert tel.sources["battery_voltage"] == "SYS_STATUS" and tel.leak is None
        ls.autopilot._statustext(mavlink.MAV_SEVERITY_CRITICAL, "Leak Detected")
        for _ in range(5):
            ls.tick()
            vehicle.update()
        assert vehicle.telemetry.leak is True


def test_the_schema_checks_guards_like_the_loader():
    jsonschema = pytest.importorskip("jsonschema")
    from mission.schema import mission_schema

    schema = mission_schema()
    doc = {"mission": "x", "framework": "offline", "transitions": {"surface": "S"},
           "guards": {"battery_low": {"below": 14.0, "outcome": "surface"}},
           "states": {"S": {"class": "Surface", "params": {"heave": 0.4}}}}
    jsonschema.validate(doc, schema)
    doc["guards"]["battery_low"]["belwo"] = 13.0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)
