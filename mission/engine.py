"""The mission engine: a ``transitions`` state machine ticked from a clock.

One machine state per YAML state; the triggers are the outcomes and the
YAML's ``transitions`` are the machine's transitions, so the machine is
exactly the mission file. Each tick (at ``parameters.tick_rate`` on the
injected clock)::

    scheduled events and API requests → vehicle.update() → perception.update(now)
    → ctx.drp → (paused: neutral, nothing stepped, see :meth:`Engine.pause`)
    → state.step(ctx, dt) (or its timeout: state.timed_out(ctx))
    → vehicle.send_setpoint(ctx.setpoint)
    → the outcome, if any, fires the machine (exit → log → enter)

There are no threads and no timers: on a :class:`~drivers.clock.SimClock` a
whole mission runs as fast as the CPU allows and is a pure function of the
YAML and the seed. Failsafe: an exception in a state, a lost vehicle link,
a user interrupt (SIGINT, or SIGTERM under ``diverid run``), an abort request
or ``parameters.max_duration`` end the mission through one safe stop
(:meth:`Engine._abort`): neutral is commanded and its going out on the link
checked, then — with ``vehicle.disarm_on_abort`` (default) and a vehicle
that was reached — disarm is requested and its outcome recorded, in the
``abort`` record and the summary's ``safe_stop``. The outcome is ``aborted``,
unless the target had already been identified: an identification made is
never reported as aborted (the outcome stays ``success``, the reason says
what cut the end short). Anything the vehicle driver wants on record (a
non-finite setpoint replaced by neutral, a quiet link) is written as
``vehicle`` records.

A perception port that knows the truth (a simulator:
:meth:`~mission.ports.PerceptionPort.ground_truth`) has it recorded once,
right after the ``start`` record, as the log's ``world`` record — what
``diverid plot`` draws and ``diverid trials`` scores against; no state
reads it.
"""

from __future__ import annotations

import math
import threading
import traceback
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from transitions import Machine

from drivers.clock import Clock
from drivers.vehicle import NEUTRAL, LinkLostError, Vehicle
from perception.errors import InputError

from .context import (SAME_DIVER_WITHIN_DEG, SAME_DIVER_WITHIN_M, MissionContext, MissionResult,
                      TransitionRecord)
from .log import MissionLog
from .ports import GROUND_TRUTH_RECORD, IdentityModels, ModelTrainer, PerceptionPort
from .spec import MissionSpec
from .states.base import State


def check_parts(spec: MissionSpec, models: IdentityModels | None,
                trainer: ModelTrainer | None) -> None:
    """Check before anything moves that the parts can run the mission.

    Raises:
        InputError: offline without models or with a target (or a scheduled
            target) the models do not know; online without a trainer.
    """
    p = spec.parameters
    if spec.framework == "offline":
        if models is None:
            raise InputError("found no identity models, expected the offline models of "
                             f"{p.model}", spec.where("parameters.model"))
        labels = sorted(models.labels)
        for where, target in [("parameters.target", p.target)] + [
                (f"events[{i}].set.target", e.set.target)
                for i, e in enumerate(spec.events) if e.set.target]:
            if target not in labels:
                raise InputError(f"found {target!r}, expected one of the divers the models "
                                 f"know: {', '.join(labels)}", spec.where(where))
    elif trainer is None:
        raise InputError("found no model trainer, expected one for an online mission",
                         spec.where("perception.backend"))


class _MachineModel:
    """The object ``transitions`` drives; kept apart from the engine so that
    outcome names never collide with engine attributes."""


class Engine:
    """Runs a validated mission.

    Args:
        spec: from :func:`mission.spec.load_mission`.
        vehicle, perception, clock: the ports (see :mod:`mission.wiring`).
        models: identity models (offline: required; online: None until
            MODEL_TRAINING).
        trainer: trains the online models (online framework).
        log: where the mission log goes (default: in memory only).
        on_tick: called after every tick with the context (status line,
            test probes, a simulator in lock-step).
        initial_state: the state to begin in instead of the mission's
            initial one (``diverid run --resume``: MODEL_TRAINING when every
            collection was saved but not the models trained on them).
        on_start: called once with the context after the ``start`` record
            and the target set up, before the first state is entered (a
            resumed mission restores what it carried over there).

    Raises:
        InputError: the mission cannot run with these parts (offline without
            models, a target the models do not know) — before anything moves.
    """

    def __init__(self, spec: MissionSpec, *, vehicle: Vehicle, perception: PerceptionPort,
                 clock: Clock, models: IdentityModels | None = None,
                 trainer: ModelTrainer | None = None, log: MissionLog | None = None,
                 on_tick: Callable[[MissionContext], None] | None = None,
                 initial_state: str | None = None,
                 on_start: Callable[[MissionContext], None] | None = None):
        self.spec = spec
        self.clock = clock
        self.on_tick = on_tick
        self.on_start = on_start
        if initial_state is not None and initial_state not in spec.states:
            raise ValueError(f"no state {initial_state!r} in mission {spec.name}")
        self.initial = initial_state or spec.initial
        self.log = log or MissionLog()
        params = spec.parameters
        self.ctx = MissionContext(spec=spec, clock=clock, vehicle=vehicle, perception=perception,
                                  log=self.log, params=params,
                                  rng=np.random.default_rng(params.seed), models=models,
                                  trainer=trainer)
        check_parts(spec, models, trainer)
        self.states: dict[str, State] = {name: s.cls(name, s.params)
                                         for name, s in spec.states.items()}
        self._model = _MachineModel()
        self.machine = Machine(
            model=self._model,
            states=[{"name": name, "on_enter": [self._enter_callback(name)],
                     "on_exit": [self._exit_callback(name)]} for name in spec.states],
            transitions=[{"trigger": outcome, "source": name, "dest": dest}
                         for name, s in spec.states.items()
                         for outcome, dest in s.transitions.items()],
            initial=self.initial, auto_transitions=False, ignore_invalid_triggers=False)
        self.period = 1.0 / params.tick_rate
        self._events = sorted(spec.events, key=lambda e: e.at)
        self._requests: deque[tuple[str, Any]] = deque()
        self._lock = threading.Lock()
        self._time_in_state: dict[str, float] = {}
        self._last_tick: float | None = None
        self._next_sample = 0.0
        self._started = False
        self._connected = False
        self._finished = False
        self._paused_since: float | None = None
        self._pause_reason: str | None = None
        self._time_paused = 0.0
        self.safe_stop: dict | None = None
        """How the last abort stopped the vehicle: ``neutral`` (``confirmed``: written
        whole to the link, ``not confirmed``, ``unknown`` for a vehicle that does not
        say, ``failed``) and ``disarm`` (``disarmed``, ``already disarmed``, ``not
        confirmed (why)``, ``not requested (why)``); None without an abort."""

    # ------------------------------------------------------------------ API
    @property
    def state(self) -> str:
        """The current state's name."""
        return self._model.state

    @property
    def result(self) -> MissionResult | None:
        return self.ctx.result

    @property
    def finished(self) -> bool:
        return self._finished

    def set_target(self, label: str) -> None:
        """Change the target (thread-safe); applied at the next tick.

        Raises:
            ValueError: trained models exist and do not know ``label``.
        """
        models = self.ctx.models
        if models is not None and label != "random" and label not in models.labels:
            raise ValueError(f"target {label!r} is not one of the models' divers "
                             f"({', '.join(sorted(models.labels))})")
        with self._lock:
            self._requests.append(("target", label))

    def abort(self, reason: str) -> None:
        """Ask the mission to stop at the next tick with a safe outcome (thread-safe)."""
        with self._lock:
            self._requests.append(("abort", reason))

    def pause(self, reason: str) -> None:
        """Hold the mission at the next tick (thread-safe): the active state
        is no longer stepped, the vehicle is sent the neutral setpoint (hold
        station: ArduSub's depth/position hold keeps it there), the state's
        timers stop and the poses seen meanwhile are not collected.
        :meth:`resume` carries on in the same state, where it was. The
        failsafes keep running while paused: abort requests, link loss and
        ``parameters.max_duration`` (mission time does not stop). A ``pause``
        record is logged; pausing a paused mission only logs a note."""
        with self._lock:
            self._requests.append(("pause", reason))

    def resume(self) -> None:
        """Carry on after :meth:`pause`, at the next tick (thread-safe); the
        ``resume`` record gives the seconds held. Resuming a mission that is
        not paused only logs a note."""
        with self._lock:
            self._requests.append(("resume", None))

    @property
    def paused(self) -> bool:
        """The mission is held (a pause request has been applied and not resumed)."""
        return self._paused_since is not None

    @property
    def time_paused(self) -> float:
        """Mission seconds spent paused so far (the current pause included)."""
        held = self.ctx.now - self._paused_since if self._paused_since is not None else 0.0
        return self._time_paused + held

    def skip_diver(self, reason: str) -> str | None:
        """Give up the diver being dealt with, at the next tick (thread-safe): it is
        marked checked without an identity and the active state leaves by its
        ``lost`` outcome (APPROACH, DATA_COLLECTION); elsewhere a diver in view
        not yet checked is marked checked, so SEARCH does not pick it. Returns
        None when queued, else why there is nothing to skip now."""
        ctx = self.ctx
        if self._finished or self.paused:
            return "the mission has ended" if self._finished else "paused: resume first"
        if "lost" not in self.spec.states[self.state].transitions and (
                ctx.drp is None or ctx.is_checked(ctx.drp, math.radians(SAME_DIVER_WITHIN_DEG),
                                                  SAME_DIVER_WITHIN_M)):
            return f"no diver to skip in {self.state}"
        with self._lock:
            self._requests.append(("skip", reason))
        return None

    def add_listener(self, listener: Callable[[dict], None]) -> None:
        """Call ``listener(record)`` with every log record as it is written —
        transitions, decisions, pause/resume, abort, the summary — on the
        engine's thread, between its steps (keep it short; hand work to your
        own thread). A listener that raises is removed and a ``listener``
        record says why; it never stops the mission."""
        self.log.add_listener(listener)

    def remove_listener(self, listener: Callable[[dict], None]) -> None:
        """Stop calling ``listener``."""
        self.log.remove_listener(listener)

    def run(self) -> MissionResult:
        """Run the mission to its end; always returns a result (never raises
        for failures of the mission itself)."""
        try:
            self.start()
            next_tick = self.clock.now()
            while self.tick():
                next_tick += self.period
                now = self.clock.now()
                if next_tick < now - self.period:
                    next_tick = now  # fell behind (slow step on a real clock): no burst
                self.clock.sleep_until(next_tick)
        except KeyboardInterrupt:
            self._abort("interrupted by the user", interrupted=True)
        except LinkLostError as exc:
            self._abort(f"vehicle link lost: {exc}" if str(exc) else "vehicle link lost")
        except Exception as exc:  # the failsafe: any failure of a state or port
            self._abort(f"{type(exc).__name__} in state {self.state}: {exc}", exc=exc)
        finally:
            self._close()
        return self.ctx.result

    def start(self) -> None:
        """Log the start (and the perception's ground truth, if it offers
        one), connect the vehicle and enter the initial state."""
        ctx = self.ctx
        ctx.start_time = ctx.now = self.clock.now()
        ctx.state = self.initial
        p = ctx.params
        self.log.record("start", 0.0, mission=self.spec.name, framework=self.spec.framework,
                        source=self.spec.source, seed=p.seed, target=p.target, F=p.F,
                        divers=p.divers, model=p.model, initial=self.initial)
        self._started = True
        ground_truth = getattr(ctx.perception, "ground_truth", None)  # optional (simulators)
        if callable(ground_truth):
            self.log.record(GROUND_TRUTH_RECORD, 0.0, **ground_truth())
        ctx.vehicle.connect(timeout=self.spec.vehicle.connect_timeout)
        self._connected = True
        if self.spec.framework == "offline":
            ctx.set_target(p.target, source="mission file")
        elif p.target not in (None, "random"):
            ctx.target_request = p.target
        if self.on_start is not None:
            self.on_start(ctx)
        self._enter(self.initial)

    def tick(self) -> bool:
        """One engine tick; False once the mission has ended."""
        if self._finished:
            return False
        ctx = self.ctx
        now = self.clock.now()
        dt = self.period if self._last_tick is None else max(now - self._last_tick, 1e-9)
        self._last_tick = ctx.now = now
        if self._apply_requests():
            return False
        if ctx.elapsed >= ctx.params.max_duration:
            self._abort(f"the mission exceeded parameters.max_duration "
                        f"({ctx.params.max_duration:g} s) in state {self.state}")
            return False
        try:
            ctx.telemetry = ctx.vehicle.update()
        finally:
            self._record_vehicle_notices()
        ctx.perception.update(now)
        ctx.drp = ctx.perception.drp(now)
        if self._paused_since is not None:
            self._hold()
            return not self._finished
        name = self.state
        state = self.states[name]
        outcome = state.step(ctx, dt)
        timeout = self.spec.states[name].timeout
        if outcome is None and timeout is not None and ctx.time_in_state >= timeout.after:
            state.timed_out(ctx)
            outcome = timeout.outcome
        ctx.vehicle.send_setpoint(ctx.setpoint)
        self._record_vehicle_notices()
        self._sample()
        if outcome is not None:
            self._outcome(name, outcome)
        if self.on_tick is not None:
            self.on_tick(ctx)
        return not self._finished

    # ------------------------------------------------------------------ internals
    def _hold(self) -> None:
        """One paused tick: station held, nothing stepped, nothing collected."""
        ctx = self.ctx
        ctx.perception.clear_features()  # the robot is not keeping its distance: not evidence
        ctx.setpoint = NEUTRAL
        ctx.vehicle.send_setpoint(ctx.setpoint)
        self._record_vehicle_notices()
        self._sample()
        if self.on_tick is not None:
            self.on_tick(ctx)

    def _apply_pause(self, reason: str) -> None:
        ctx = self.ctx
        if self._paused_since is not None:
            ctx.note(f"pause requested ({reason}) while already paused ({self._pause_reason})")
            return
        self._paused_since, self._pause_reason = ctx.now, reason
        self.log.record("pause", ctx.elapsed, state=self.state, reason=reason)

    def _apply_resume(self) -> None:
        ctx = self.ctx
        if self._paused_since is None:
            ctx.note("resume requested while not paused")
            return
        held = ctx.now - self._paused_since
        ctx.state_entered += held  # the state's timers (its timeout) did not run while held
        self._time_paused += held
        self._paused_since = None
        self.log.record("resume", ctx.elapsed, state=self.state, reason=self._pause_reason,
                        paused=held)
        self._pause_reason = None

    def _enter_callback(self, name: str) -> Callable:
        return lambda *_: self._enter(name)

    def _exit_callback(self, name: str) -> Callable:
        return lambda *_: self.states[name].exit(self.ctx)

    def _enter(self, name: str) -> None:
        ctx = self.ctx
        ctx.state = name
        ctx.state_entered = ctx.now
        ctx.setpoint = NEUTRAL
        self.states[name].enter(ctx)

    def _outcome(self, name: str, outcome: str) -> None:
        spec = self.spec.states[name]
        if outcome not in spec.outcomes(self.spec.framework) and outcome not in spec.transitions:
            raise RuntimeError(f"state {name} raised the outcome {outcome!r}, which its class "
                               f"{spec.class_name} does not declare "
                               f"({', '.join(spec.cls.outcomes)})")
        ctx = self.ctx
        # The identity decided in this visit of the state, if any.
        decision = ctx.decisions[-1] if ctx.decisions and \
            ctx.decisions[-1].time >= ctx.state_entered - ctx.start_time else None
        self._account(name)
        if spec.terminal:
            self._conclude(name, outcome)
            return
        dest = spec.transitions[outcome]
        ctx.history.append(TransitionRecord(ctx.elapsed, name, dest, outcome))
        drp = ctx.drp
        self.log.record("transition", ctx.elapsed, **{"from": name, "to": dest},
                        outcome=outcome,
                        distance=drp.distance if drp is not None else None,
                        identity=decision.label if decision else None,
                        confidence=decision.confidence if decision else None,
                        target=ctx.target, checked=len(ctx.divers_checked),
                        track=drp.track if drp is not None else None)
        getattr(self._model, "trigger")(outcome)

    def _account(self, name: str) -> None:
        ctx = self.ctx
        held = ctx.now - self._paused_since if self._paused_since is not None else 0.0
        self._time_in_state[name] = (self._time_in_state.get(name, 0.0)
                                     + ctx.time_in_state - held)
        ctx.state_entered = ctx.now  # counted once, even if leaving the state then fails

    def _conclude(self, name: str, outcome: str) -> None:
        ctx = self.ctx
        ctx.history.append(TransitionRecord(ctx.elapsed, name, "", outcome))
        if ctx.identified is not None and outcome == "success":
            d = ctx.identified
            reason = f"target {d.label} identified (confidence {d.confidence:.2f})"
        elif ctx.history[:-1]:
            last = ctx.history[-2]
            reason = f"concluded after {last.source}: {last.outcome}"
            if last.outcome == "all_checked":
                unusable = sum(c.unusable for c in ctx.divers_checked)
                without = f" ({unusable} without an identity)" if unusable else ""
                reason += (f" ({len(ctx.divers_checked)} of {ctx.params.divers} divers checked"
                           f"{without}, none was {ctx.target})")
        else:
            reason = f"concluded in {name}"
        ctx.result = MissionResult(outcome, reason, name, ctx.elapsed, ctx.target, ctx.identified)
        self.log.record("conclusion", ctx.elapsed, state=name, outcome=outcome, reason=reason,
                        target=ctx.target)
        self._finished = True

    def _apply_requests(self) -> bool:
        """Due scheduled events and API requests; True when one aborted the mission."""
        ctx = self.ctx
        while self._events and self._events[0].at <= ctx.elapsed:
            event = self._events.pop(0)
            self.log.record("event", ctx.elapsed, at=event.at, set=event.set.changes(),
                            state=self.state)
            ctx.change_parameters(event.set.changes(), source=f"event at {event.at:g} s")
        while True:
            with self._lock:
                if not self._requests:
                    return False
                kind, value = self._requests.popleft()
            if kind == "target":
                ctx.set_target(value, source="api")
            elif kind == "pause":
                self._apply_pause(value)
            elif kind == "resume":
                self._apply_resume()
            elif kind == "skip":
                ctx.record_unusable(value)
                if "lost" in self.spec.states[self.state].transitions:
                    self._outcome(self.state, "lost")
            else:
                self._abort(f"aborted on request: {value}")
                return True

    def _sample(self) -> None:
        ctx = self.ctx
        rate = ctx.params.log_rate
        if rate <= 0 or ctx.elapsed + 1e-9 < self._next_sample:
            return
        self._next_sample = ctx.elapsed + 1.0 / rate
        tel, drp, sp = ctx.telemetry, ctx.drp, ctx.setpoint
        self.log.record(
            "sample", ctx.elapsed, state=self.state,
            heading=tel.yaw if tel else None,
            position=list(tel.position) if tel and tel.position is not None else None,
            depth=tel.depth if tel else None,
            distance=drp.distance if drp else None, bearing=drp.bearing if drp else None,
            elevation=drp.elevation if drp else None, track=drp.track if drp else None,
            setpoint=[sp.surge, sp.sway, sp.heave, sp.yaw])

    def _abort(self, reason: str, exc: BaseException | None = None,
               interrupted: bool = False) -> None:
        """End the mission safely (see the module docstring): neutral, then disarm, recorded."""
        ctx = self.ctx
        if self._finished and ctx.result is not None:
            return
        ctx.setpoint = NEUTRAL
        stop = self.safe_stop = self._stop_vehicle()
        state = self._model.state if hasattr(self._model, "state") else ""
        if self._started and state:
            self._account(state)
        outcome, result_reason = "aborted", reason
        if ctx.identified is not None:  # the mission did its job; only its end was cut short
            d = ctx.identified
            outcome = "success"
            result_reason = (f"target {d.label} identified (confidence {d.confidence:.2f}); "
                             f"then ended in {state or 'the start'}: {reason}")
        ctx.result = MissionResult(outcome, result_reason, state, ctx.elapsed, ctx.target,
                                   ctx.identified, interrupted)
        self.log.record("abort", ctx.elapsed, state=state, reason=reason, outcome=outcome,
                        neutral=stop["neutral"], neutral_failed=stop["neutral_error"],
                        disarm=stop["disarm"],
                        traceback="".join(traceback.format_exception(exc)) if exc else None)
        self._finished = True

    def _stop_vehicle(self) -> dict:
        """Neutral first, checked on the link; then disarm if configured and reachable.

        Never raises: a dead link, a second Ctrl-C or a failing driver is
        recorded, and the mission still ends.
        """
        vehicle = self.ctx.vehicle
        stop: dict = {"neutral": None, "neutral_error": None, "disarm": None}
        try:
            sent = vehicle.neutral()
            stop["neutral"] = {True: "confirmed", False: "not confirmed"}.get(sent, "unknown")
            if sent is False:
                stop["neutral_error"] = getattr(vehicle, "last_write_error", None) or \
                    "the vehicle could not take the command"
        except (Exception, KeyboardInterrupt) as error:
            stop["neutral"] = "failed"
            stop["neutral_error"] = f"{type(error).__name__}: {error}"
        if not self.spec.vehicle.disarm_on_abort:
            stop["disarm"] = "not requested (vehicle.disarm_on_abort is false)"
        elif not self._connected:
            stop["disarm"] = "not requested (the vehicle was never reached)"
        else:
            try:
                telemetry = vehicle.telemetry
                was_armed = telemetry.armed if telemetry is not None else True
                vehicle.disarm()
                stop["disarm"] = "disarmed" if was_armed else "already disarmed"
            except (Exception, KeyboardInterrupt) as error:
                stop["disarm"] = f"not confirmed ({type(error).__name__}: {error})"
        self._record_vehicle_notices()
        return stop

    def _record_vehicle_notices(self) -> None:
        """The vehicle's and the perception port's one-off notices, as log records of their kind."""
        for kind, part in (("vehicle", self.ctx.vehicle), ("perception", getattr(self.ctx, "perception", None))):
            take = getattr(part, "take_notices", None)  # optional (drivers/vehicle.py, mission/ports.py)
            if callable(take):
                for text in take():
                    self.log.record(kind, self.ctx.elapsed, state=self.ctx.state, message=text)

    def _close(self) -> None:
        """Write the summary and close the log (also after an abort)."""
        if self.ctx.result is None:
            self._abort("the mission stopped before a conclusion")
        self.log.record("summary", self.ctx.elapsed, **self.summary())
        self.log.close()

    def summary(self) -> dict:
        """Outcome, time in each state, divers checked, identity decisions."""
        ctx = self.ctx
        result = ctx.result
        return {
            "mission": self.spec.name, "framework": self.spec.framework,
            "outcome": result.outcome if result else None,
            "reason": result.reason if result else None,
            "target": ctx.target, "identified": ctx.identified.label if ctx.identified else None,
            "duration": ctx.elapsed,
            "safe_stop": dict(self.safe_stop) if self.safe_stop is not None else None,
            "time_in_state": dict(self._time_in_state),
            "time_paused": self.time_paused,
            "states": [self.initial] + [h.dest for h in ctx.history if h.dest],
            "divers_checked": len(ctx.divers_checked),
            "checked": [{"name": c.name, "time": c.time, "heading_deg": math.degrees(c.heading),
                         "position": c.position, "label": c.label, "unusable": c.unusable}
                        for c in ctx.divers_checked],
            "decisions": [{"time": d.time, "diver": d.diver, "label": d.label,
                           "confidence": d.confidence, "novelty": d.novelty, "target": d.target,
                           "is_target": d.is_target, "track": d.track}
                          for d in ctx.decisions],
        }

    def state_sequence(self) -> list[str]:
        """The states visited, in order (the initial state first)."""
        return [self.initial] + [h.dest for h in self.ctx.history if h.dest]
