"""Pause / resume and the engine's listeners, on the real engine against the
scripted world: the held state is not stepped, its timers stop, the vehicle
gets neutral, and the mission carries on where it was."""

from __future__ import annotations

import threading

from drivers.vehicle import NEUTRAL


def _pause_between(start: float, end: float, reason: str = "operator"):
    """An on_tick probe pausing at ``start`` and resuming at ``end`` mission seconds;
    it records (elapsed, state, paused, setpoint) every tick."""
    seen: list[tuple[float, str, bool, object]] = []
    holder: dict = {}

    def hook(engine):
        holder["engine"] = engine

    def on_tick(ctx):
        engine = holder["engine"]
        seen.append((ctx.elapsed, ctx.state, engine.paused, ctx.vehicle.last_setpoint))
        if start <= ctx.elapsed < start + engine.period and not engine.paused:
            engine.pause(reason)
        if end <= ctx.elapsed < end + engine.period and engine.paused:
            engine.resume()

    return hook, on_tick, seen


def test_pause_freezes_the_state_timeout_and_holds_station(run_mission):
    # SEARCH sees nobody (max_range 1 m) and times out after 10 s of SEARCH —
    # 20 s held in the middle do not count.
    hook, on_tick, seen = _pause_between(3.0, 23.0)
    run = run_mission("offline", "world.max_range=1.0", "states.FIND_DIVER.params.search_timeout=10",
                      engine_hook=hook, on_tick=on_tick)
    assert run.states == ["INIT", "SEARCH", "CONCLUSION"]
    timeout = run.engine.ctx.history[1]
    assert timeout.outcome == "timeout"
    assert 30.0 - 2 * run.engine.period <= timeout.time <= 30.0 + 2 * run.engine.period
    held = [s for s in seen if s[2]]
    assert held and all(setpoint == NEUTRAL for *_, setpoint in held)
    assert all(state == "SEARCH" for _, state, _, _ in held)
    # SEARCH spins while searching: not while held
    assert any(s[3].yaw != 0.0 for s in seen if not s[2] and s[1] == "SEARCH")
    pause, = run.log.of("pause")
    resume, = run.log.of("resume")
    assert (pause["state"], pause["reason"]) == ("SEARCH", "operator")
    assert resume["state"] == "SEARCH" and 19.9 <= resume["paused"] <= 20.1
    summary = run.log.of("summary")[0]
    assert 19.9 <= summary["time_paused"] <= 20.1
    assert 9.9 <= summary["time_in_state"]["SEARCH"] <= 10.0 + 3 * run.engine.period


def test_pause_in_data_collection_resumes_the_same_collection(run_mission):
    counts: dict = {}
    holder: dict = {}

    def on_tick(ctx):
        engine = holder["engine"]
        if ctx.state == "DATA_COLLECTION" and not counts and ctx.collected_count() >= 10:
            engine.pause("diver signalled")
            counts["at_pause"] = ctx.collected_count()
            counts["paused_at"] = ctx.elapsed
        if engine.paused:
            counts.setdefault("while_held", set()).add(ctx.collected_count())
            if ctx.elapsed >= counts["paused_at"] + 15.0:
                engine.resume()

    run = run_mission("offline", "parameters.target=diver_A",
                      engine_hook=lambda e: holder.update(engine=e), on_tick=on_tick)
    assert run.states == ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION",
                          "CONCLUSION"]
    assert run.result.outcome == "success"
    # nothing collected while held: the count stayed where the pause found it
    assert counts["while_held"] == {counts["at_pause"]}
    pause, = run.log.of("pause")
    assert pause["state"] == "DATA_COLLECTION"
    # DATA_COLLECTION's own timeout (60 s) did not count the 15 s held
    assert run.log.of("summary")[0]["time_in_state"]["DATA_COLLECTION"] < 15.0


def test_pause_and_resume_requested_from_another_thread(run_mission):
    holder: dict = {}
    done: dict = {}

    def on_tick(ctx):
        engine = holder["engine"]
        if ctx.state == "SEARCH" and "paused" not in done:
            worker = threading.Thread(target=engine.pause, args=("from the operator thread",))
            worker.start()
            worker.join()
            done["paused"] = ctx.elapsed
            assert not engine.paused  # queued: applied at the next tick
        elif engine.paused and ctx.elapsed >= done["paused"] + 5.0 and "resumed" not in done:
            worker = threading.Thread(target=engine.resume)
            worker.start()
            worker.join()
            done["resumed"] = True

    run = run_mission("offline", "parameters.target=diver_A",
                      engine_hook=lambda e: holder.update(engine=e), on_tick=on_tick)
    assert run.result.outcome == "success"
    assert [r["event"] for r in run.log.records if r["event"] in ("pause", "resume")] == \
        ["pause", "resume"]
    assert not run.engine.paused


def test_abort_while_paused_still_stops_safely(run_mission):
    holder: dict = {}

    def on_tick(ctx):
        engine = holder["engine"]
        if ctx.state == "SEARCH" and not engine.paused and not engine.log.of("pause"):
            engine.pause("hold")
        elif engine.paused and ctx.elapsed > 8.0:
            engine.abort("operator gave up")

    run = run_mission("offline", engine_hook=lambda e: holder.update(engine=e),
                      on_tick=on_tick)
    assert run.result.outcome == "aborted"
    assert run.log.of("abort")[0]["state"] == "SEARCH"
    assert run.engine.safe_stop["disarm"] == "disarmed"


def test_resume_without_pause_and_double_pause_are_noted(run_mission):
    holder: dict = {}

    def on_tick(ctx):
        engine = holder["engine"]
        if ctx.state == "SEARCH" and not engine.log.of("pause") and "asked" not in holder:
            holder["asked"] = True
            engine.resume()
            engine.pause("first")
            engine.pause("second")
        elif engine.paused and ctx.elapsed > 6.0:
            engine.resume()

    run = run_mission("offline", "parameters.target=diver_A",
                      engine_hook=lambda e: holder.update(engine=e), on_tick=on_tick)
    notes = [r["message"] for r in run.log.of("note")]
    assert "resume requested while not paused" in notes
    assert "pause requested (second) while already paused (first)" in notes
    assert len(run.log.of("pause")) == 1 and run.result.outcome == "success"


def test_listener_receives_every_record_as_it_is_written(run_mission):
    received: list[dict] = []
    states_when_told: list[str] = []
    holder: dict = {}

    def listener(record):
        received.append(record)
        if record["event"] == "transition":
            states_when_told.append(holder["engine"].state)

    def hook(engine):
        holder["engine"] = engine
        engine.add_listener(listener)

    run = run_mission("offline", "parameters.target=diver_A", engine_hook=hook)
    assert received == run.log.records
    transitions = [r for r in received if r["event"] == "transition"]
    assert [r["to"] for r in transitions] == run.states[1:]
    # told as it happens: before the machine enters the destination
    assert states_when_told == [r["from"] for r in transitions]


def test_a_failing_listener_is_removed_and_the_mission_goes_on(run_mission):
    calls: list[str] = []

    def broken(record):
        calls.append(record["event"])
        raise ConnectionError("operator socket closed")

    run = run_mission("offline", "parameters.target=diver_A",
                      engine_hook=lambda e: e.add_listener(broken))
    assert run.result.outcome == "success"
    assert calls == ["start"]
    removed, = run.log.of("listener")
    assert "ConnectionError: operator socket closed" in removed["message"]
