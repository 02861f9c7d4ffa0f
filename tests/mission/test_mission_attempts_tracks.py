"""Issue 10: a diver who cannot be approached does not trap the robot (attempts
per diver, ``parameters.max_attempts``), and a track switch during
DATA_COLLECTION drops the evidence and restarts the collection.

The real engine runs the shipped scripted mission (mission/missions/
offline_scripted.yaml) against the scripted world."""

from __future__ import annotations

import dataclasses

UNHOLDABLE = ("parameters.hold_time=30", "states.FIND_DIVER.params.approach_timeout=4")


def test_unreachable_divers_are_given_up_after_max_attempts_and_the_mission_concludes(run_mission):
    # The distance must be held 30 s but APPROACH times out after 4 s: no diver can be held.
    run = run_mission("offline", "parameters.target=diver_B", "parameters.max_attempts=2",
                      *UNHOLDABLE)
    # Two attempts at each of the three divers (an approach begun at the edge of
    # the view may be lost at once: a failed attempt too), then nobody is left:
    # SEARCH concludes at once.
    states = run.states
    assert states[0] == "INIT" and states[-2:] == ["SEARCH", "CONCLUSION"]
    assert states[1:-2] == ["SEARCH", "APPROACH"] * ((len(states) - 3) // 2)
    assert 6 <= states.count("APPROACH") <= 8
    assert set(run.outcomes[2:-2:2]) <= {"timeout", "lost"}
    assert run.outcomes[-2:] == ["timeout", "failure"]
    ctx = run.engine.ctx
    assert [c.unusable for c in ctx.divers_checked] == [True, True, True]
    given_up = [r for r in run.log.of("note") if "attempts failed" in r["message"]]
    # Each diver is tried twice in a row and then the robot moves on to the next one.
    assert len({r["track"] for r in given_up}) == 3
    assert all("parameters.max_attempts 2" in r["message"] for r in given_up)
    assert run.result.outcome == "failure"
    assert run.result.time < 120  # concluded, well before SEARCH's own timeout or max_duration


def test_an_unholdable_diver_is_tried_max_attempts_times_then_the_next_one_is_found(run_mission):
    # Only diver_A (first seen) cannot be held: it is hidden from 3 s on for
    # 2 s in each attempt window, so every APPROACH at it is lost.
    hidden = "[{start: 3, end: 5}, {start: 9, end: 11}, {start: 15, end: 17}]"
    run = run_mission("offline", "parameters.target=diver_B", "parameters.max_attempts=1",
                      f"world.divers[0].hidden={hidden}")
    ctx = run.engine.ctx
    assert run.result.outcome == "success"
    assert ctx.identified.track == "diver_B"
    assert ctx.divers_checked[0].unusable            # diver_A given up after one failed attempt
    assert "APPROACH" in run.states and run.states.count("DATA_COLLECTION") >= 1


class SwitchingTrack:
    """The scripted perception whose tracker starts a new track at ``switch_at``
    (as a real tracker does when it loses a diver and picks someone up again)."""

    def __init__(self, inner, switch_at: float):
        self.inner, self.switch_at = inner, switch_at
        self.clock = inner.clock

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def drp(self, now):
        drp = self.inner.drp(now)
        if drp is None:
            return None
        return dataclasses.replace(drp, track_id=1 if now < self.switch_at else 2)


def test_a_track_switch_during_collection_drops_the_evidence_and_restarts(run_mission):
    plain = run_mission("offline", "parameters.target=diver_A")
    start = next(h.time for h in plain.engine.ctx.history if h.dest == "DATA_COLLECTION")
    end = next(h.time for h in plain.engine.ctx.history if h.dest == "IDENTIFICATION")
    switch = (start + end) / 2   # half-way through the collection

    def hook(engine):
        engine.ctx.perception = SwitchingTrack(engine.ctx.perception, switch)

    run = run_mission("offline", "parameters.target=diver_A", engine_hook=hook)
    ctx = run.engine.ctx
    assert run.states == ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION",
                          "CONCLUSION"]
    assert ctx.track_switches == 1
    note = next(r for r in run.log.of("note") if "track switched" in r["message"])
    assert note["dropped"] > 0 and "from 1 to 2" in note["message"]
    # The decision uses F poses of the new track only: the collection took longer.
    collected = next(h.time for h in ctx.history if h.dest == "IDENTIFICATION")
    assert collected - switch >= (end - start) * 0.8
    assert run.result.outcome == "success"
