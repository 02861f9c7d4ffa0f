"""Parallel states: regions (sub-missions) that run at once, and the three
policies that end them — all, first outcome wins, a named outcome map."""

from __future__ import annotations

import pytest
from language_missions import run, write

from mission.spec import load_mission
from perception.errors import InputErrors


def parallel(policy: str, a_seconds: float = 1.0, b_seconds: float = 3.0) -> str:
    return f"""\
        INIT: {{class: Init, transitions: {{ready: BOTH}}}}
        BOTH:
          parallel:
            LEFT:
              outcomes: [a_done]
              states:
                A: {{class: lang_states.py:WaitA, params: {{seconds: {a_seconds}, yaw: 0.2}},
                    transitions: {{a_done: a_done}}}}
            RIGHT:
              outcomes: [b_done, b_other]
              states:
                B: {{class: lang_states.py:WaitB, params: {{seconds: {b_seconds}, yaw: -0.4}},
                    transitions: {{b_done: b_done}}}}
          policy: {policy}
          transitions: {{done: CONCLUSION, a_done: CONCLUSION, b_done: CONCLUSION,
                        b_other: CONCLUSION, both: CONCLUSION, other: CONCLUSION,
                        right_first: CONCLUSION}}
        CONCLUSION: {{class: Conclusion, params: {{outcome: success}}}}
        """


def trimmed(text: str, keep: set[str]) -> str:
    """Only the parallel state's transitions its policy can raise (the rest would be errors)."""
    every = ("done", "a_done", "b_done", "b_other", "both", "other", "right_first")
    mapping = ", ".join(f"{o}: CONCLUSION" for o in every if o in keep)
    start = text.index("transitions: {done: CONCLUSION")
    end = text.index("}", text.rindex("right_first")) + 1
    return text[:start] + "transitions: {" + mapping + "}" + text[end:]


def test_both_regions_run_at_once_and_first_wins(tmp_path):
    ran = run(write(tmp_path, trimmed(parallel("first"), {"a_done", "b_done", "b_other"})))
    assert ran.states == ["INIT", "A + B", "CONCLUSION"]
    assert ran.outcomes == ["ready", "a_done", "success"]
    assert ran.when("A + B") == pytest.approx(1.05, abs=0.06)  # A's 1 s, not B's 3 s
    ctx = ran.engine.ctx
    assert ctx.entered == ["A", "B"] and ctx.exited == ["A", "B"]  # B was stopped
    region, = ran.log.of("region")
    assert (region["region"], region["outcome"]) == ("LEFT", "a_done")
    transitions = [(r["from"], r["to"], r["outcome"]) for r in ran.log.of("transition")]
    assert transitions[1:3] == [("A", None, "a_done"), ("A + B", "CONCLUSION", "a_done")]


def test_the_later_region_drives_the_vehicle(tmp_path):
    seen = []
    ran = run(write(tmp_path, trimmed(parallel("first"), {"a_done", "b_done", "b_other"})),
              on_tick=lambda ctx: seen.append((ctx.state, ctx.vehicle.last_setpoint.yaw)))
    assert ("A + B", -0.4) in seen and ("A + B", 0.2) not in seen
    assert ran.result.outcome == "success"


def test_all_waits_for_every_region_then_raises_done(tmp_path):
    ran = run(write(tmp_path, trimmed(parallel("all"), {"done"})))
    # A ending its region is logged (to: null) but moves the mission nowhere yet
    assert ran.states == ["INIT", "A + B", "CONCLUSION"]
    assert ran.outcomes == ["ready", "done", "success"]
    assert ran.when("B", "done") == pytest.approx(3.05, abs=0.06)
    ended = [(r["from"], r["to"], r["outcome"]) for r in ran.log.of("transition")][1:]
    assert ended == [("A", None, "a_done"), ("B", None, "b_done"), ("B", "CONCLUSION", "done")]
    assert [r["region"] for r in ran.log.of("region")] == ["LEFT", "RIGHT"]


def test_a_named_map_fires_once_its_regions_ended_as_named(tmp_path):
    policy = "{map: {both: {LEFT: a_done, RIGHT: b_done}}, default: other}"
    ran = run(write(tmp_path, trimmed(parallel(policy), {"both", "other"})))
    assert ran.outcomes[-2:] == ["both", "success"]
    assert ran.when("B", "both") == pytest.approx(3.05, abs=0.06)


def test_a_map_entry_on_one_region_fires_without_waiting_for_the_others(tmp_path):
    policy = "{map: {right_first: {RIGHT: b_done}}, default: other}"
    ran = run(write(tmp_path, trimmed(parallel(policy, a_seconds=5.0, b_seconds=1.0),
                                      {"right_first", "other"})))
    assert ran.outcomes[-2:] == ["right_first", "success"]
    assert ran.when("A + B", "right_first") == pytest.approx(1.05, abs=0.06)  # A stopped


def test_the_default_outcome_when_no_entry_matched(tmp_path):
    policy = "{map: {both: {LEFT: a_done, RIGHT: b_other}}, default: other}"
    ran = run(write(tmp_path, trimmed(parallel(policy), {"both", "other"})))
    assert ran.outcomes[-2:] == ["other", "success"]


def test_policy_outcomes_must_be_mapped_and_regions_named(tmp_path):
    text = trimmed(parallel("{map: {both: {LEFT: a_done, RIHGT: b_done}}, default: other}"),
                   {"both", "other"})
    with pytest.raises(InputErrors) as info:
        load_mission(write(tmp_path, text))
    (message,) = [str(e) for e in info.value.errors]
    assert message.endswith("states.BOTH.policy.map.both.RIHGT: found the region 'RIHGT', "
                            "expected one of the regions LEFT, RIGHT (did you mean RIGHT?)")
    text = trimmed(parallel("first"), {"a_done"})
    with pytest.raises(InputErrors) as info:
        load_mission(write(tmp_path, text))
    assert [str(e).split(": ", 1)[1] for e in info.value.errors] == [
        "states.BOTH.transitions.b_done: found no transition for the outcome 'b_done' of "
        "parallel, expected b_done: NEXT_STATE (the offline framework can raise it)"]


def test_a_parallel_state_needs_a_policy(tmp_path):
    text = "\n".join(line for line in parallel("first").splitlines()
                      if "policy: first" not in line) + "\n"
    with pytest.raises(InputErrors) as info:
        load_mission(write(tmp_path, text))
    assert any("states.BOTH.policy: found a parallel state without a policy, expected "
               "policy: all, first or {map: ..., default: ...}" in str(e)
               for e in info.value.errors)


def test_the_graph_draws_regions_side_by_side(tmp_path):
    """Mermaid: one box for the parallel state, its regions split by ``--``;
    DOT: a cluster for the state with one cluster per region inside it."""
    from mission.graph import to_dot, to_mermaid

    spec = load_mission(write(tmp_path, trimmed(parallel("first"), {"a_done", "b_done"})))
    mermaid = to_mermaid(spec).splitlines()
    box = next(i for i, line in enumerate(mermaid) if "BOTH (parallel, first" in line)
    inside = mermaid[box + 1:]
    left = next(i for i, line in enumerate(inside) if "LEFT" in line)
    split = next(i for i, line in enumerate(inside) if line.strip() == "--")
    right = next(i for i, line in enumerate(inside) if "RIGHT" in line)
    assert left < split < right  # the two regions, one beside the other
    dot = to_dot(spec)
    assert "subgraph cluster_BOTH {" in dot
    assert dot.index("subgraph cluster_BOTH {") < dot.index("subgraph cluster_BOTH__LEFT") \
        < dot.index("subgraph cluster_BOTH__RIGHT")
