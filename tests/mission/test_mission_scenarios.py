"""Whole missions on the real engine and the real YAML files, against the
scripted world: the exact sequence of states and the final outcome."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.vehicle import LinkLostError
from mission.log import read_log

FIRST = ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION"]
NEXT = ["ANGLE_YAW", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION"]


def test_offline_target_is_the_first_diver(run_mission):
    run = run_mission("offline", "parameters.target=diver_A")
    assert run.states == FIRST + ["CONCLUSION"]
    assert run.outcomes == ["ready", "found", "held", "collected", "target_found", "success"]
    assert run.result.outcome == "success" and run.result.success
    assert run.result.identified.label == "diver_A"
    assert run.result.identified.track == "diver_A"  # the diver it approached is diver_A
    assert run.engine.ctx.collected_features().shape[1] == 45


def test_offline_target_is_the_second_diver_after_one_angle_yaw(run_mission):
    run = run_mission("offline")  # the file's target: diver_B
    assert run.states == FIRST + NEXT + ["CONCLUSION"]
    assert run.states.count("ANGLE_YAW") == 1
    assert run.result.outcome == "success"
    assert [d.label for d in run.engine.ctx.decisions] == ["diver_A", "diver_B"]
    assert [d.is_target for d in run.engine.ctx.decisions] == [False, True]


def test_offline_target_absent_checks_every_diver_then_fails(run_mission):
    run = run_mission("offline", "parameters.target=diver_D",
                      "world.known=[diver_A, diver_B, diver_C, diver_D]")
    assert run.states == FIRST + NEXT + NEXT + ["CONCLUSION"]
    assert run.outcomes[-2:] == ["all_checked", "failure"]
    assert run.result.outcome == "failure" and not run.result.success
    assert "3 of 3 divers checked" in run.result.reason
    tracks = [d.track for d in run.engine.ctx.decisions]
    assert sorted(tracks) == ["diver_A", "diver_B", "diver_C"]  # each diver checked once


def test_diver_lost_during_approach_goes_back_to_search(run_mission):
    run = run_mission("offline", "parameters.target=diver_A",
                      "world.divers[0].hidden=[{start: 3.0, end: 6.0}]")
    assert run.states == ["INIT", "SEARCH", "APPROACH", "SEARCH", "APPROACH",
                          "DATA_COLLECTION", "IDENTIFICATION", "CONCLUSION"]
    lost = run.engine.ctx.history[2]
    assert (lost.source, lost.outcome, lost.dest) == ("APPROACH", "lost", "SEARCH")
    # lost once the DRP went stale: hidden at 3 s + drp_stale_after 1 s
    assert 4.0 <= lost.time <= 4.2
    assert run.result.outcome == "success"


def test_state_timeout_raises_its_outcome(run_mission):
    run = run_mission("offline", "world.max_range=1.0", "states.FIND_DIVER.params.search_timeout=10")
    assert run.states == ["INIT", "SEARCH", "CONCLUSION"]
    assert run.outcomes == ["ready", "timeout", "failure"]
    timeout = run.engine.ctx.history[1]
    assert 10.0 <= timeout.time <= 10.0 + run.engine.period + 1e-9
    assert run.result.outcome == "failure"
    assert "SEARCH: timeout" in run.result.reason


def test_online_three_divers_train_assign_target_then_identify(run_mission):
    run = run_mission("online", "parameters.target=diver_B")
    collect = ["SEARCH", "APPROACH", "DATA_COLLECTION"]
    # Meet the three divers, train, then identify from INIT: the robot starts
    # with the diver in front of it (diver_C), then diver_A, then diver_B.
    assert run.states == (["INIT"] + collect + ["ANGLE_YAW"] + collect + ["ANGLE_YAW"] + collect
                          + ["MODEL_TRAINING"] + FIRST + NEXT + NEXT + ["CONCLUSION"])
    assert run.outcomes[:12] == ["ready", "found", "held", "next_diver", "done", "found", "held",
                                 "next_diver", "done", "found", "held", "all_collected"]
    assert [d.label for d in run.engine.ctx.decisions] == ["diver_C", "diver_A", "diver_B"]
    ctx = run.engine.ctx
    assert list(ctx.features_by_diver) == ["diver_A", "diver_B", "diver_C"]
    assert all(f.shape == (50, 45) for f in ctx.features_by_diver.values())
    assert sorted(ctx.models.labels) == ["diver_A", "diver_B", "diver_C"]
    assert ctx.target == "diver_B"
    assert run.result.outcome == "success"
    # diver_B is the second diver the robot met: the world's diver_2
    assert run.result.identified.track == "diver_2"
    assert [r["target"] for r in run.log.of("target")] == ["diver_B"]


def test_online_random_target_is_drawn_from_the_seed(run_mission):
    first = run_mission("online")
    second = run_mission("online")
    assert first.engine.ctx.target in ("diver_A", "diver_B", "diver_C")
    assert first.engine.ctx.target == second.engine.ctx.target
    assert first.result.outcome == "success"
    assert first.log_path.read_bytes() == second.log_path.read_bytes()


def test_random_target_depends_on_the_seed(mission_files):
    from drivers.clock import SimClock
    from mission.engine import Engine
    from mission.scripted import CentroidModels, CentroidTrainer
    from mission.spec import load_mission

    chosen = set()
    for seed in range(6):
        spec = load_mission(mission_files["online"], [f"parameters.seed={seed}"])
        engine = Engine(spec, vehicle=None, perception=None, clock=SimClock(),
                        trainer=CentroidTrainer())
        engine.ctx.models = CentroidModels(["diver_A", "diver_B", "diver_C"], np.zeros((3, 45)))
        engine.ctx.set_target("random", source="test")
        chosen.add(engine.ctx.target)
    assert len(chosen) > 1


def test_target_changed_by_a_scheduled_event(run_mission):
    run = run_mission("offline", "parameters.target=diver_C",
                      "events=[{at: 1.0, set: {target: diver_A}}]")
    assert run.states == FIRST + ["CONCLUSION"]
    assert run.result.identified.label == "diver_A"
    changes = run.log.of("target")
    assert [(c["previous"], c["target"]) for c in changes] == [(None, "diver_C"),
                                                               ("diver_C", "diver_A")]
    assert changes[1]["t"] == pytest.approx(1.0, abs=0.051)


def test_target_changed_through_the_api_after_a_check(run_mission):
    """Changing the target clears the divers checked: diver_A, checked against
    diver_C, is checked again against the new target."""
    def on_tick(ctx):
        if ctx.state == "ANGLE_YAW" and ctx.target == "diver_C":
            engine.set_target("diver_A")

    def keep(e):
        nonlocal engine
        engine = e

    engine = None
    run = run_mission("offline", "parameters.target=diver_C", on_tick=on_tick,
                      engine_hook=keep)
    decisions = run.engine.ctx.decisions
    assert decisions[0].label == "diver_A" and decisions[0].target == "diver_C"
    assert decisions[-1].label == "diver_A" and decisions[-1].is_target
    assert run.result.outcome == "success"
    with pytest.raises(ValueError, match="not one of the models' divers"):
        run.engine.set_target("nobody")


def test_exception_in_a_state_ends_in_the_safe_outcome(run_mission, state_module):
    state_module("boom_states", '''
from mission.states.identification import IdentificationState

class Exploding(IdentificationState):
    def step(self, ctx, dt):
        raise ZeroDivisionError("model crashed")
''')
    run = run_mission("offline", "states.IDENTIFICATION.class=boom_states:Exploding")
    assert run.states == FIRST
    assert run.result.outcome == "aborted" and not run.result.success
    assert "ZeroDivisionError in state IDENTIFICATION: model crashed" in run.result.reason
    vehicle = run.parts.vehicle
    assert vehicle.neutral_count >= 1
    assert [c for _, c in vehicle.commands[-2:]] == ["neutral", "disarm"]  # neutral first
    assert not vehicle.telemetry.armed
    records = read_log(run.log_path)
    assert records[-2]["event"] == "abort" and "ZeroDivisionError" in records[-2]["traceback"]
    assert records[-1]["event"] == "summary" and records[-1]["outcome"] == "aborted"


def test_link_lost_ends_in_the_safe_outcome(run_mission):
    run = run_mission("offline", "world.link_lost_at=5.0")
    assert run.states == ["INIT", "SEARCH", "APPROACH"]
    assert run.result.outcome == "aborted"
    assert run.result.reason.startswith("vehicle link lost")
    assert run.result.time == pytest.approx(5.0, abs=0.051)
    assert run.parts.vehicle.neutral_count >= 1
    assert run.parts.vehicle.world.setpoint.surge == 0.0


def test_link_lost_before_connecting_aborts_without_moving(run_mission):
    run = run_mission("offline", "world.link_lost_at=0")
    assert run.states == ["INIT"]
    assert run.result.outcome == "aborted"
    # there never was a link: the reason says no vehicle answered, not that a link was lost
    assert run.result.reason.startswith("no vehicle answered within vehicle.connect_timeout (")
    assert "link lost" not in run.result.reason.split(":")[0]
    assert [c for _, c in run.parts.vehicle.commands] == ["connect", "neutral"]


def test_user_interrupt_ends_in_the_safe_outcome(run_mission):
    def on_tick(ctx):
        if ctx.state == "DATA_COLLECTION":
            raise KeyboardInterrupt

    run = run_mission("offline", on_tick=on_tick)
    assert run.result.outcome == "aborted" and run.result.interrupted
    assert run.result.final_state == "DATA_COLLECTION"
    assert run.parts.vehicle.neutral_count >= 1
    assert read_log(run.log_path)[-1]["event"] == "summary"


def test_max_duration_is_a_failsafe(run_mission):
    run = run_mission("offline", "parameters.max_duration=8")
    assert run.result.outcome == "aborted"
    assert "max_duration" in run.result.reason
    assert run.result.time == pytest.approx(8.0, abs=0.051)


def test_abort_request_from_the_api(run_mission):
    def on_tick(ctx):
        if ctx.state == "APPROACH":
            engine.abort("operator pressed stop")

    def keep(e):
        nonlocal engine
        engine = e

    engine = None
    run = run_mission("offline", on_tick=on_tick, engine_hook=keep)
    assert run.states == ["INIT", "SEARCH", "APPROACH"]
    assert run.result.outcome == "aborted" and "operator pressed stop" in run.result.reason


def test_look_alike_diver_is_a_false_positive_decided_on_features_only(run_mission):
    run = run_mission("offline", "world.divers[0].appears_as=diver_B")
    assert run.states == FIRST + ["CONCLUSION"]
    assert run.result.identified.label == "diver_B"
    assert run.result.identified.track == "diver_A"  # truth: it was diver_A


def test_low_confidence_is_not_the_target(run_mission):
    # Noise so large the nearest-centroid votes split: below the threshold.
    run = run_mission("offline", "parameters.target=diver_A", "world.feature_noise=3.0",
                      "parameters.reject_threshold=0.9")
    first = run.engine.ctx.decisions[0]
    assert first.confidence < 0.9 and not first.is_target
    assert run.result.outcome == "failure"


def test_custom_state_class_by_import_path(run_mission, state_module):
    state_module("hover_states", '''
from dataclasses import dataclass
from drivers.vehicle import Setpoint
from mission.fields import Float, param
from mission.states.base import State

class Hover(State):
    """Hold still for a while before searching."""
    outcomes = ("rested",)

    @dataclass(frozen=True)
    class Params:
        seconds: float = param(Float(minimum=0), 1.0)

    def step(self, ctx, dt):
        ctx.setpoint = Setpoint()
        return "rested" if ctx.time_in_state >= self.params.seconds else None
''')
    run = run_mission("offline", "parameters.target=diver_A",
                      "states.INIT.transitions.ready=REST",
                      "states.REST={class: 'hover_states:Hover', params: {seconds: 2.5}, "
                      "transitions: {rested: FIND_DIVER}}")
    assert run.states == ["INIT", "REST"] + FIRST[1:] + ["CONCLUSION"]
    assert run.engine.ctx.history[1].time == pytest.approx(2.5, abs=0.051)


def test_sweep_search_pattern_finds_a_diver(run_mission):
    run = run_mission("offline", "parameters.target=diver_C", "control.search.pattern=sweep",
                      "control.search.sweep_deg=360")
    assert run.result.outcome == "success"


def test_approach_drives_towards_the_diver_and_holds_the_distance(run_mission):
    samples = []

    def on_tick(ctx):
        if ctx.time_in_state > 0:  # skip the tick a state was entered on
            samples.append((ctx.state, ctx.drp, ctx.setpoint))

    run = run_mission("offline", "parameters.target=diver_A", "parameters.approach_distance=3.0",
                      on_tick=on_tick)
    approach = [(d, s) for state, d, s in samples if state == "APPROACH" and d is not None]
    far = [s.surge for d, s in approach if d.distance > 4.0]
    assert far and min(far) > 0  # forward when too far
    collecting = [d.distance for state, d, _ in samples if state == "DATA_COLLECTION" and d]
    assert collecting and max(abs(d - 3.0) for d in collecting) < 0.4
    assert run.result.outcome == "success"


def test_angle_yaw_turns_by_the_configured_angle(run_mission):
    ticks = []
    run_mission("offline", "control.angle_yaw.angle_deg=90",
                on_tick=lambda ctx: ticks.append((ctx.state, ctx.heading)))
    states = [state for state, _ in ticks]
    start = states.index("ANGLE_YAW")
    end = states.index("SEARCH", start)
    turned = math.degrees(math.remainder(ticks[end][1] - ticks[start][1], math.tau))
    one_tick = 0.4 * 60.0 * 0.05  # yaw demand × max yaw rate × tick
    assert 90.0 <= turned <= 90.0 + 2 * one_tick


def test_every_transition_is_logged_and_flushed_as_it_happens(run_mission):
    seen_on_disk = []

    def on_tick(ctx):
        lines = ctx.log.path.read_text().splitlines()
        seen_on_disk.append((len(lines), len(ctx.log.records)))

    run = run_mission("offline", on_tick=on_tick)
    assert all(on_disk == in_memory for on_disk, in_memory in seen_on_disk)
    records = read_log(run.log_path)
    transitions = [r for r in records if r["event"] == "transition"]
    assert [r["to"] for r in transitions] == run.states[1:]
    for r in transitions:
        assert {"t", "from", "to", "outcome", "distance", "identity", "confidence"} <= set(r)
    identified = [r for r in transitions if r["from"] == "IDENTIFICATION"]
    assert identified[-1]["identity"] == "diver_B" and identified[-1]["confidence"] == 1.0
    summary = records[-1]
    assert summary["event"] == "summary" and summary["outcome"] == "success"
    assert summary["divers_checked"] == 2 and len(summary["decisions"]) == 2
    assert set(summary["time_in_state"]) == set(run.states)
    assert sum(summary["time_in_state"].values()) == pytest.approx(summary["duration"], abs=0.06)
    assert any(r["event"] == "sample" for r in records)


def test_same_seed_same_mission_log(run_mission):
    first = run_mission("offline", "parameters.target=diver_C")
    second = run_mission("offline", "parameters.target=diver_C")
    assert first.log_path.read_bytes() == second.log_path.read_bytes()
    other = run_mission("offline", "parameters.target=diver_C", "parameters.seed=8")
    assert other.log_path.read_bytes() != first.log_path.read_bytes()


def test_scripted_vehicle_raises_link_lost():
    from drivers.clock import SimClock
    from mission.scripted import ScriptedVehicle, ScriptedWorld
    from mission.spec import WorldSpec

    clock = SimClock()
    vehicle = ScriptedVehicle(ScriptedWorld(WorldSpec(link_lost_at=1.0), 3, 0), clock)
    vehicle.connect()
    vehicle.update()
    clock.advance(1.0)
    with pytest.raises(LinkLostError):
        vehicle.update()


def test_online_round_counts_only_checks_that_named_a_known_diver():
    """Online, people nobody trained on may be in the water: a check rejected as nobody known
    must not use up one of the known divers' slots (the target would go unchecked)."""
    from types import SimpleNamespace

    from mission.context import CheckedDiver
    from mission.states.identification import IdentificationState

    def ctx(framework, labels):
        return SimpleNamespace(framework=framework, divers_checked=[
            CheckedDiver(f"#{i}", 0.0, 0.0, None, label) for i, label in enumerate(labels, 1)])

    counted = IdentificationState.checks_counted
    assert counted(ctx("online", ["diver_A", None, "diver_C"])) == 2
    assert counted(ctx("online", ["diver_A", "diver_A"])) == 1  # the same diver met twice
    assert counted(ctx("offline", ["diver_A", None, "diver_C"])) == 3  # offline: everyone in the water counts
