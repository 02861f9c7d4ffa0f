"""Retries and error outcomes: ``retries: {max: N, then: OUTCOME}`` and
``on_error: OUTCOME`` (an exception becomes a transition, its traceback in
the log; abort stays the default where nothing is mapped)."""

from __future__ import annotations

import textwrap

import pytest
from language_missions import run, write

from mission.cli import main
from mission.spec import load_mission
from perception.errors import InputErrors

END = """\
DONE: {class: Conclusion, params: {outcome: success}}
GAVE_UP: {class: Conclusion, params: {outcome: failure}}
"""


def block(states: str) -> str:
    """The states given, then the two ends every test maps to."""
    return textwrap.dedent(states) + END


def test_retries_then_fall_back(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: TRY}}
        TRY:
          class: lang_states.py:Fails
          retries: {max: 2, then: give_up}
          transitions: {failed: TRY, ok: DONE, give_up: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "TRY", "TRY", "TRY", "GAVE_UP"]
    assert ran.outcomes == ["ready", "failed", "failed", "give_up", "failure"]
    assert ran.engine.ctx.tries == {"TRY": 3}  # entered once, retried twice
    note, = [r for r in ran.log.of("note") if "retries" in r["message"]]
    assert note["message"] == "TRY: 2 retries used up, give_up instead of failed"


def test_a_retry_that_succeeds_goes_on(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: TRY}}
        TRY:
          class: lang_states.py:Fails
          params: {succeed_on: 3}
          retries: {max: 2, then: give_up}
          transitions: {failed: TRY, ok: DONE, give_up: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "TRY", "TRY", "TRY", "DONE"]
    assert ran.result.outcome == "success"


def test_retries_count_in_a_row_only(tmp_path):
    # TRY fails twice, leaves through REST, and has its two retries again
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: TRY}}
        TRY:
          class: lang_states.py:Fails
          params: {succeed_on: 6}
          on_error: never
          retries: {max: 1, then: rest}
          transitions: {failed: TRY, ok: DONE, rest: REST, never: NEVER}
        REST: {class: lang_states.py:Wait, params: {seconds: 0.1}, transitions: {done: TRY}}
        NEVER: {class: lang_states.py:Fails, transitions: {failed: GAVE_UP, ok: DONE}}
        """)))
    assert ran.states == ["INIT", "TRY", "TRY", "REST", "TRY", "TRY", "REST", "TRY", "TRY",
                          "DONE"]


def test_on_error_turns_an_exception_into_a_transition(tmp_path, capsys):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK:
          class: lang_states.py:Boom
          on_error: broke
          transitions: {done: DONE, broke: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "WORK", "GAVE_UP"]
    assert ran.outcomes == ["ready", "broke", "failure"]
    assert ran.result.outcome == "failure"  # concluded, not aborted
    error, = ran.log.of("error")
    assert (error["state"], error["during"], error["outcome"]) == ("WORK", "step", "broke")
    assert error["error"] == "RuntimeError: WORK broke in step"
    assert "Traceback (most recent call last)" in error["traceback"]
    assert 'raise RuntimeError(f"{self.name} broke in {where}")' in error["traceback"]
    assert not ran.log.of("abort")
    assert ran.engine.ctx.vehicle.last_setpoint.finite


@pytest.mark.parametrize("during", ["enter", "step"])
def test_on_error_with_retries_recovers(tmp_path, during):
    ran = run(write(tmp_path, block(f"""\
        INIT: {{class: Init, transitions: {{ready: WORK}}}}
        WORK:
          class: lang_states.py:Boom
          params: {{during: {during}, times: 2}}
          on_error: retry
          retries: {{max: 3, then: give_up}}
          transitions: {{done: DONE, retry: WORK, give_up: GAVE_UP}}
        """)))
    assert ran.states == ["INIT", "WORK", "WORK", "WORK", "DONE"]
    assert ran.outcomes == ["ready", "retry", "retry", "done", "success"]
    assert [e["during"] for e in ran.log.of("error")] == [during, during]


def test_on_error_of_a_sub_mission_catches_its_states_errors(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: JOB}}
        JOB:
          outcomes: [finished]
          on_error: failed
          states:
            FIRST: {class: lang_states.py:Wait, params: {seconds: 0.5}, transitions: {done: WORK}}
            WORK: {class: lang_states.py:Boom, transitions: {done: finished}}
          transitions: {finished: DONE, failed: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "FIRST", "WORK", "GAVE_UP"]
    assert ran.outcomes[-2:] == ["failed", "failure"]
    error, = ran.log.of("error")
    assert (error["state"], error["handled_by"], error["outcome"]) == ("WORK", "JOB", "failed")


def test_without_on_error_an_exception_still_aborts(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK: {class: lang_states.py:Boom, transitions: {done: SPARE}}
        SPARE: {class: lang_states.py:Fails, transitions: {failed: GAVE_UP, ok: DONE}}
        """)))
    assert ran.result.outcome == "aborted"
    abort, = ran.log.of("abort")
    assert "RuntimeError in state WORK: WORK broke in step" in abort["reason"]
    assert ran.engine.safe_stop["disarm"] == "disarmed"


def test_an_error_in_exit_goes_to_the_states_on_error(tmp_path):
    """An exception while a state is left after its own outcome is routed like
    one in its body: its on_error outcome is raised instead of that outcome."""
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK:
          class: lang_states.py:Boom
          params: {during: exit}
          on_error: broke
          transitions: {done: DONE, broke: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "WORK", "GAVE_UP"]
    assert ran.outcomes == ["ready", "broke", "failure"]
    error, = ran.log.of("error")
    assert (error["during"], error["state"], error["outcome"]) == ("exit", "WORK", "broke")
    assert "WORK broke in exit" in error["traceback"]


def test_an_error_in_exit_retried_then_left(tmp_path):
    # exit fails once: on_error leads back to WORK (a retry), whose next exit succeeds
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK:
          class: lang_states.py:Boom
          params: {during: exit, times: 1}
          on_error: broke
          retries: {max: 2, then: give_up}
          transitions: {done: DONE, broke: WORK, give_up: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "WORK", "WORK", "DONE"]
    assert ran.outcomes == ["ready", "broke", "done", "success"]


def test_an_error_in_exit_goes_to_the_sub_missions_on_error(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: JOB}}
        JOB:
          outcomes: [finished]
          on_error: failed
          states:
            WORK: {class: lang_states.py:Boom, params: {during: exit},
                   transitions: {done: NEXT}}
            NEXT: {class: lang_states.py:Wait, params: {seconds: 0.2}, transitions: {done: finished}}
          transitions: {finished: DONE, failed: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "WORK", "GAVE_UP"]  # NEXT never entered
    error, = ran.log.of("error")
    assert (error["during"], error["handled_by"], error["outcome"]) == ("exit", "JOB", "failed")


def test_an_error_in_exit_without_on_error_aborts(tmp_path):
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK: {class: lang_states.py:Boom, params: {during: exit}, transitions: {done: SPARE}}
        SPARE: {class: lang_states.py:Fails, transitions: {failed: GAVE_UP, ok: DONE}}
        """)))
    assert ran.result.outcome == "aborted"
    assert ran.states == ["INIT", "WORK"]
    abort, = ran.log.of("abort")
    assert "WORK broke in exit" in abort["reason"]


def test_an_error_in_exit_of_a_preempted_state_is_logged_only(tmp_path):
    """Left because its sub-mission's guard fired, the state's exit error is
    logged; the guard's outcome decides where the mission goes."""
    ran = run(write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: JOB}}
        JOB:
          outcomes: [finished, late]
          on_error: failed
          guards: {mission_time: {after: 1.0, outcome: late}}
          states:
            WORK: {class: lang_states.py:Lingers, params: {during: exit},
                   transitions: {done: finished}}
          transitions: {finished: DONE, late: DONE, failed: GAVE_UP}
        """)))
    assert ran.states == ["INIT", "WORK", "DONE"]
    assert [(e["during"], e["outcome"]) for e in ran.log.of("error")] == [("exit", "failed")]


def test_run_prints_one_line_per_error_and_transition(tmp_path, capsys):
    path = write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: WORK}}
        WORK:
          class: lang_states.py:Boom
          on_error: broke
          transitions: {done: DONE, broke: GAVE_UP}
        """))
    assert main(["run", str(path), "--log", str(tmp_path / "run.jsonl")]) == 1
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert "[    0.0 s] INIT -> WORK (ready)" in lines
    assert "[    0.1 s] error in WORK (step): RuntimeError: WORK broke in step -> broke" in lines
    assert "Traceback" not in out


def test_retries_need_a_retry_and_a_way_out(tmp_path):
    path = write(tmp_path, block("""\
        INIT: {class: Init, transitions: {ready: TRY}}
        TRY:
          class: lang_states.py:Fails
          retries: {max: 2, then: failed}
          transitions: {failed: TRY, ok: DONE}
        OTHER:
          class: lang_states.py:Fails
          retries: {max: 2, then: give_up}
          transitions: {failed: DONE, ok: DONE, give_up: GAVE_UP}
        """))
    with pytest.raises(InputErrors) as info:
        load_mission(path)
    messages = [str(e).split(": ", 1)[1] for e in info.value.errors]
    assert ("states.TRY.transitions.failed: found retries.then 'failed' leading back to TRY, "
            "expected the outcome after the last retry to lead to another state") in messages
    assert ("states.OTHER.retries: found retries on a state none of whose outcomes leads back "
            "to it, expected an outcome mapped to OTHER (a retry), or no retries") in messages
