"""Sub-missions: a state whose ``mission:`` is another YAML file (or an inline
``states:`` block), its outcomes mapped by the parent, its parameters passed
down and overridden — on the real engine (a transitions HierarchicalMachine)
against the scripted world."""

from __future__ import annotations

import pytest
from language_missions import run, write

from mission.spec import load_mission
from perception.errors import InputErrors

INLINE = """\
INIT: {class: Init, transitions: {ready: WORK}}
WORK:
  parameters: {first_s: 1.0}
  outcomes: [finished]
  states:
    FIRST:
      class: lang_states.py:Wait
      params: {seconds: "${first_s}"}
      transitions: {done: SECOND}
    SECOND: {class: lang_states.py:Wait, params: {seconds: 0.5}, transitions: {done: finished}}
  transitions: {finished: CONCLUSION}
CONCLUSION: {class: Conclusion, params: {outcome: success}}
"""


def test_inline_sub_mission_maps_its_outcome_and_takes_its_default(tmp_path):
    ran = run(write(tmp_path, INLINE))
    assert ran.states == ["INIT", "FIRST", "SECOND", "CONCLUSION"]
    assert ran.outcomes == ["ready", "done", "done", "success"]
    # SECOND's outcome 'done' leads to the sub-mission's outcome 'finished',
    # which WORK's transitions map to CONCLUSION: one transition in the log
    last = ran.log.of("transition")[-1]
    assert (last["from"], last["to"], last["outcome"]) == ("SECOND", "CONCLUSION", "done")
    assert ran.when("FIRST") == pytest.approx(1.05, abs=0.06)
    assert ran.result.outcome == "success"


def test_the_parent_overrides_a_sub_mission_parameter(tmp_path):
    ran = run(write(tmp_path, INLINE), "states.WORK.params={first_s: 2.5}")
    assert ran.states == ["INIT", "FIRST", "SECOND", "CONCLUSION"]
    assert ran.when("FIRST") == pytest.approx(2.55, abs=0.06)
    assert ran.when("SECOND") == pytest.approx(3.05, abs=0.11)


WAIT_TWICE = """\
version: 1
description: Wait, then wait again; ends with finished (or short when told to).
parameters: {first_s: 1.0, then: finished}
outcomes: [finished, short]
states:
  FIRST:
    class: lang_states.py:Wait
    params: {seconds: "${first_s}"}
    transitions: {done: SECOND}
  SECOND:
    class: lang_states.py:Wait
    params: {seconds: 0.5}
    transitions: {done: "${then}"}
"""


def test_one_sub_mission_file_serves_two_states_with_their_own_parameters(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A:
          mission: wait_twice.yaml
          params: {first_s: 2.0}
          transitions: {finished: B}
        B:
          mission: wait_twice.yaml
          params: {then: short}
          transitions: {finished: CONCLUSION, short: CONCLUSION}
        CONCLUSION: {class: Conclusion, params: {outcome: success}}
        """, files={"wait_twice.yaml": WAIT_TWICE})
    spec = load_mission(path)
    assert [s.path for s in spec.leaves().values()] == ["INIT", "A.FIRST", "A.SECOND",
                                                         "B.FIRST", "B.SECOND", "CONCLUSION"]
    assert spec.states["B"].machine.parameters == {"first_s": 1.0, "then": "short"}
    # B raises only 'short' now: 'finished' need not be mapped, but may be
    assert spec.states["B"].outcomes("offline") == ("short",)
    ran = run(path)
    # the same names in two sub-missions: the log names them by path
    assert ran.states == ["INIT", "A.FIRST", "A.SECOND", "B.FIRST", "B.SECOND", "CONCLUSION"]
    assert ran.outcomes[-2:] == ["done", "success"]
    assert ran.when("A.FIRST") == pytest.approx(2.05, abs=0.06)
    assert ran.when("B.FIRST") - ran.when("A.SECOND") == pytest.approx(1.0, abs=0.11)


def test_sub_missions_nest_and_map_outcomes_level_by_level(tmp_path):
    outer = """\
        version: 1
        parameters: {inner_s: 1.0}
        outcomes: [all_done]
        states:
          STEP:
            mission: wait_twice.yaml
            params: {first_s: "${inner_s}"}
            transitions: {finished: LAST}
          LAST: {class: lang_states.py:Wait, params: {seconds: 0.2}, transitions: {done: all_done}}
        """
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: OUTER}}
        OUTER:
          mission: outer.yaml
          params: {inner_s: 0.5}
          transitions: {all_done: CONCLUSION}
        CONCLUSION: {class: Conclusion, params: {outcome: success}}
        """, files={"outer.yaml": outer, "wait_twice.yaml": WAIT_TWICE})
    spec = load_mission(path)
    assert spec.state("FIRST").path == "OUTER.STEP.FIRST"
    assert spec.state("FIRST").params.seconds == 0.5  # passed down two levels
    ran = run(path)
    assert ran.states == ["INIT", "FIRST", "SECOND", "LAST", "CONCLUSION"]
    assert ran.when("FIRST") == pytest.approx(0.55, abs=0.06)
    sequence = [(r["from"], r["to"]) for r in ran.log.of("transition")]
    assert sequence[-2:] == [("SECOND", "LAST"), ("LAST", "CONCLUSION")]


def test_states_beside_mission_patch_the_sub_mission(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {mission: wait_twice.yaml, transitions: {finished: CONCLUSION}}
        CONCLUSION: {class: Conclusion, params: {outcome: success}}
        """, files={"wait_twice.yaml": WAIT_TWICE})
    ran = run(path, "states.A.states.SECOND.params.seconds=3")
    assert ran.when("SECOND") - ran.when("FIRST") == pytest.approx(3.0, abs=0.11)


def test_the_shipped_missions_share_one_sub_mission(mission_files):
    offline, online = (load_mission(mission_files[k]) for k in ("offline", "online"))
    for spec in (offline, online):
        find = spec.states["FIND_DIVER"]
        assert find.kind == "submission" and find.machine.source.endswith("find_diver.yaml")
        assert list(find.machine.states) == ["SEARCH", "APPROACH", "DATA_COLLECTION"]
    assert offline.states["FIND_DIVER"].outcomes("offline") == ("collected", "unusable",
                                                                 "not_found")
    assert online.states["FIND_DIVER"].outcomes("online") == (
        "collected", "next_diver", "all_collected", "unusable", "not_found")
    # the scripted twin overrides the collection timeout
    assert offline.state("DATA_COLLECTION").timeout.after == 60


def errors(path, *overrides) -> list[str]:
    with pytest.raises(InputErrors) as info:
        load_mission(path, overrides)
    return [str(e) for e in info.value.errors]


def test_an_unknown_parameter_override_is_named_with_a_hint(tmp_path):
    path = write(tmp_path, INLINE.replace("transitions: {finished: CONCLUSION}",
                                          "params: {frist_s: 2}\n  transitions: "
                                          "{finished: CONCLUSION}"))
    assert errors(path) == [f"{path}:24:14: states.WORK.params.frist_s: found the unknown "
                            "parameter 'frist_s', expected one of the sub-mission's parameters "
                            "first_s (did you mean first_s?)"]


def test_an_undeclared_reference_in_a_sub_mission_file_is_located_there(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {mission: wait_twice.yaml, transitions: {finished: CONCLUSION}}
        CONCLUSION: {class: Conclusion}
        """, files={"wait_twice.yaml": WAIT_TWICE.replace('"${first_s}"', '"${frist_s}"')})
    assert errors(path) == [f"{tmp_path / 'wait_twice.yaml'}:8:23: states.FIRST.params.seconds: "
                            "found '${frist_s}', expected ${name} of one of the sub-mission's "
                            "parameters first_s, then (did you mean ${first_s}?)"]


def test_a_sub_mission_outcome_the_parent_does_not_map(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {mission: wait_twice.yaml, params: {then: short}, transitions: {finished: CONCLUSION}}
        CONCLUSION: {class: Conclusion}
        """, files={"wait_twice.yaml": WAIT_TWICE})
    assert errors(path) == [f"{path}:15:69: states.A.transitions.short: found no transition for "
                            "the outcome 'short' of mission wait_twice.yaml, expected short: "
                            "NEXT_STATE (the offline framework can raise it)"]


def test_a_transition_inside_to_neither_a_state_nor_an_outcome(tmp_path):
    path = write(tmp_path, INLINE.replace("transitions: {done: finished}",
                                          "transitions: {done: finnished}"))
    (message,) = errors(path)
    assert message == (f"{path}:23:88: states.WORK.states.SECOND.transitions.done: found a "
                       "transition to 'finnished', a state that does not exist, expected one of "
                       "the states FIRST, SECOND or one of the sub-mission's outcomes finished "
                       "(did you mean finished?)")


def test_a_sub_mission_that_includes_itself_is_refused(tmp_path):
    loop = WAIT_TWICE.replace("""  SECOND:
    class: lang_states.py:Wait
    params: {seconds: 0.5}""", """  SECOND:
    mission: loop.yaml""").replace('transitions: {done: "${then}"}',
                                   "transitions: {finished: finished, short: short}")
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {mission: loop.yaml, transitions: {finished: CONCLUSION, short: CONCLUSION}}
        CONCLUSION: {class: Conclusion}
        """, files={"loop.yaml": loop})
    (message,) = errors(path)
    assert message == (f"{tmp_path / 'loop.yaml'}:11:14: states.SECOND.mission: found a "
                       "sub-mission that includes itself (loop.yaml -> loop.yaml), expected "
                       "sub-missions that do not include their own file")


def test_a_mission_file_is_not_a_sub_mission(tmp_path, mission_files):
    path = write(tmp_path, f"""\
        INIT: {{class: Init, transitions: {{ready: A}}}}
        A: {{mission: {mission_files['offline']}, transitions: {{finished: CONCLUSION}}}}
        CONCLUSION: {{class: Conclusion}}
        """)
    (message,) = errors(path)
    assert message.startswith(f"{mission_files['offline']}:18:1: mission: found mission: in a "
                              "sub-mission file, expected a sub-mission")


def test_a_missing_sub_mission_file(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {mission: nowhere.yaml, transitions: {finished: CONCLUSION}}
        CONCLUSION: {class: Conclusion}
        """)
    assert errors(path) == [f"{path}:15:16: states.A.mission: found nowhere.yaml: no such file, "
                            "expected a sub-mission YAML file"]


def test_a_state_is_one_kind_only(tmp_path):
    path = write(tmp_path, """\
        INIT: {class: Init, transitions: {ready: A}}
        A: {class: Init, mission: x.yaml, transitions: {ready: CONCLUSION}}
        CONCLUSION: {class: Conclusion}
        """)
    assert errors(path) == [f"{path}:15:6: states.A: found class and mission, expected one of "
                            "class (a state class), mission or states (a sub-mission), parallel "
                            "(regions)"]


def readme_commands() -> list[list[str]]:
    """The ``diverid run`` commands of mission/README.md's "Composing missions"."""
    import re
    import shlex
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "mission" / "README.md").read_text()
    section = text[text.index("## Composing missions"):text.index("## Overrides")]
    blocks = re.findall(r"```sh\n(.*?)```", section, re.S)
    return [shlex.split(block.replace("\\\n", " ")) for block in blocks]


@pytest.mark.parametrize("command", readme_commands(), ids=["submission", "guard"])
def test_the_readme_examples_run_as_written(command, tmp_path, capsys, monkeypatch):
    from pathlib import Path

    from mission.cli import main

    monkeypatch.chdir(Path(__file__).resolve().parents[2])
    assert command[:2] == ["diverid", "run"]
    code = main(command[1:] + ["--log", str(tmp_path / "run.jsonl")])
    out = capsys.readouterr().out
    assert code in (0, 1) and "Traceback" not in out
    if "guards=" in " ".join(command):
        assert "guard mission_time: mission time ≥ 20 s in" in out
        assert "-> SURFACE (time_up, guard mission_time)" in out


def test_the_readme_yaml_examples_validate(mission_files):
    watched = ("states.WATCHED={parallel: {TURN: {outcomes: [turned], states: {YAW: {class: "
               "AngleYaw, transitions: {done: turned}}}}, WATCH: {mission: find_diver.yaml}}, "
               "policy: first, transitions: {turned: FIND_DIVER, collected: IDENTIFICATION, "
               "unusable: ANGLE_YAW, not_found: CONCLUSION}}")
    spec = load_mission(mission_files["offline"], [
        watched, "states.ANGLE_YAW.transitions.done=WATCHED",
        "states.INIT={class: Init, on_error: retry, retries: {max: 2, then: give_up}, "
        "transitions: {ready: FIND_DIVER, retry: INIT, give_up: CONCLUSION}}"])
    assert spec.states["WATCHED"].kind == "parallel"
    assert spec.states["INIT"].outcomes("offline") == ("ready", "give_up", "retry")
