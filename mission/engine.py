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
from functools import partial
from typing import Any

import numpy as np
from transitions.extensions import HierarchicalMachine
from transitions.extensions.nesting import NestedState

from drivers.clock import Clock
from drivers.vehicle import NEUTRAL, LinkLostError, Vehicle
from perception.errors import InputError

from .context import (SAME_DIVER_WITHIN_DEG, SAME_DIVER_WITHIN_M, MissionContext, MissionResult,
                      TransitionRecord)
from .log import MissionLog
from .ports import GROUND_TRUTH_RECORD, IdentityModels, ModelTrainer, PerceptionPort
from .guards import NO_READING_NOTE_AFTER, GuardSpec
from .declarations import MachineSpec, MissionSpec, StateSpec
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


class _PathState(NestedState):
    """States are named by their path, ``FIND.SEARCH`` (state names may hold ``_``)."""

    separator = "."


class _Machine(HierarchicalMachine):
    state_cls = _PathState


#: Prefix of the final state a sub-mission enters for each of its outcomes (``FIND.@collected``);
#: no state name can start with it.
EXIT_PREFIX = "@"


class Engine:
    """Runs a validated mission.

    The mission's machine is a ``transitions`` HierarchicalMachine: a
    sub-mission is a nested state whose children are its states plus one
    final state per outcome (``@outcome``); reaching one (its ``on_final``)
    raises that outcome from the sub-mission state, whose transitions the
    parent maps. A parallel state is a parallel state of the library, one
    region per sub-mission; its policy decides when it raises which outcome.
    Every outcome is a trigger named ``PATH:outcome`` (a guard's:
    ``MACHINE!guard``), so regions never fire each other's transitions.

    Args:
        spec: from :func:`mission.spec.load_mission`.
        vehicle, perception, clock: the ports (see :mod:`mission.wiring`).
        models: identity models (offline: required; online: None until
            MODEL_TRAINING).
        trainer: trains the online models (online framework).
        log: where the mission log goes (default: in memory only).
        on_tick: called after every tick with the context (status line,
            test probes, a simulator in lock-step).
        initial_state: start in this state (its path, ``FIND.SEARCH``, or a
            unique name) instead of the mission's initial one (``diverid run
            --resume``: MODEL_TRAINING when every collection was saved but not
            the models trained on them).
        on_start: called once with the context after the ``start`` record
            and the target set up, before the first state is entered (a
            resumed mission restores what it carried over there).

    Raises:
        InputError: the mission cannot run with these parts (offline without
            models, a target the models do not know) — before anything moves.
        ValueError: ``initial_state`` is no state of the mission.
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
        self.log = log or MissionLog()
        params = spec.parameters
        self.ctx = MissionContext(spec=spec, clock=clock, vehicle=vehicle, perception=perception,
                                  log=self.log, params=params,
                                  rng=np.random.default_rng(params.seed), models=models,
                                  trainer=trainer)
        check_parts(spec, models, trainer)
        self._compile(spec)
        try:
            self.initial = spec.state(initial_state).path if initial_state else spec.initial
        except KeyError:
            raise ValueError(f"no state {initial_state!r} in mission {spec.name}") from None
        self._model = _MachineModel()
        self.machine = _Machine(model=self._model, states=self._hsm_states(spec.machine, ""),
                                transitions=self._hsm_transitions(), initial=self.initial,
                                auto_transitions=False, ignore_invalid_triggers=False,
                                queued=True)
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
        #: Active states that run a class: path → mission time entered (ctx.now).
        self._active: dict[str, float] = {}
        self._retries: dict[str, int] = {}
        self._fired_guards: dict[str, set[str]] = {"": set()}
        self._silent_guards: set[tuple[str, str]] = set()
        self._region_ends: dict[str, dict[str, str]] = {}
        self._exits: dict[str, str] = {}
        self._errors: list[tuple[str, str]] = []  # (path with on_error, outcome) to raise
        self._exited: set[str] = set()  # states whose exit ran before their outcome's move
        self._raised_by = ""  # the state whose outcome the machine is processing
        self.safe_stop: dict | None = None
        """How the last abort stopped the vehicle: ``neutral`` (``confirmed``: written
        whole to the link, ``not confirmed``, ``unknown`` for a vehicle that does not
        say, ``failed``) and ``disarm`` (``disarmed``, ``already disarmed``, ``not
        confirmed (why)``, ``not requested (why)``); None without an abort."""

    # ------------------------------------------------------------------ the machine
    def _compile(self, spec: MissionSpec) -> None:
        """Index the mission's states by path: the classes' instances, the
        machines, parents and the names the log uses."""
        self._specs: dict[str, StateSpec] = {}
        self._machines: dict[str, MachineSpec] = {"": spec.machine}
        self._parent: dict[str, str] = {}  # state path → path of the machine holding it
        self._order: dict[str, int] = {}

        def index(machine: MachineSpec, at: str) -> None:
            for state in machine.states.values():
                self._specs[state.path] = state
                self._parent[state.path] = at
                self._order[state.path] = len(self._order)
                if state.machine is not None:
                    self._machines[state.path] = state.machine
                    index(state.machine, state.path)
                for region, inner in (state.regions or {}).items():
                    region_path = f"{state.path}.{region}"
                    self._machines[region_path] = inner
                    self._parent[region_path] = state.path
                    index(inner, region_path)

        index(spec.machine, "")
        leaves = [p for p, s in self._specs.items() if s.cls is not None]
        names = [self._specs[p].name for p in leaves]
        #: How the log names a state: its name, or its path when the name is not unique.
        self._display = {p: (self._specs[p].name if names.count(self._specs[p].name) == 1
                             else p) for p in self._specs}
        self.states: dict[str, State] = {}
        self._instances: dict[str, State] = {}
        for path in leaves:
            state_spec = self._specs[path]
            instance = state_spec.cls(state_spec.name, state_spec.params)
            instance.spec = state_spec
            self._instances[path] = instance
            self.states[self._display[path]] = instance

    def _hsm_states(self, machine: MachineSpec, at: str) -> list[dict]:
        states: list[dict] = []
        for name, state in machine.states.items():
            path = state.path
            if state.cls is not None:
                states.append({"name": name, "on_enter": [partial(self._enter_leaf, path)],
                               "on_exit": [partial(self._exit_leaf, path)]})
            elif state.machine is not None:
                states.append({"name": name, "initial": state.machine.initial,
                               "children": self._hsm_states(state.machine, path)
                               + self._exit_states(state.machine, path),
                               "on_enter": [partial(self._enter_machine, path)],
                               "on_final": [partial(self._machine_final, path)]})
            else:
                regions = []
                for region, inner in state.regions.items():
                    region_path = f"{path}.{region}"
                    regions.append({"name": region, "initial": inner.initial,
                                    "children": self._hsm_states(inner, region_path)
                                    + self._exit_states(inner, region_path),
                                    "on_enter": [partial(self._enter_machine, region_path)],
                                    "on_final": [partial(self._region_final, path, region)]})
                states.append({"name": name, "parallel": regions,
                               "on_enter": [partial(self._enter_parallel, path)]})
        return states

    def _exit_states(self, machine: MachineSpec, at: str) -> list[dict]:
        return [{"name": EXIT_PREFIX + outcome, "final": True,
                 "on_enter": [partial(self._exit_reached, at, outcome)]}
                for outcome in machine.outcomes]

    def _target(self, machine_path: str, dest: str) -> str:
        """The machine path of a transition's destination: a sibling state, or
        the final state of one of the machine's outcomes."""
        machine = self._machines[machine_path]
        name = EXIT_PREFIX + dest if dest in machine.outcomes else dest
        return f"{machine_path}.{name}" if machine_path else name

    def _hsm_transitions(self) -> list[dict]:
        transitions = []
        for path, state in self._specs.items():
            at = self._parent[path]
            for outcome, dest in state.transitions.items():
                transitions.append({"trigger": f"{path}:{outcome}", "source": path,
                                    "dest": self._target(at, dest)})
        for machine_path, machine in self._machines.items():
            sources = [s.path for s in machine.states.values() if not s.terminal]
            for guard in machine.guards.values():
                dest = (self.spec.transitions[guard.outcome] if not machine_path
                        else self._target(machine_path, guard.outcome))
                transitions.append({"trigger": f"{machine_path}!{guard.name}",
                                    "source": sources, "dest": dest})
        return transitions

    def _destination(self, trigger: str, source: str) -> list[str]:
        """The states that run a class which ``trigger`` from ``source`` enters,
        following sub-missions' outcomes out and their initial states in
        (what the log records; the machine does the transition)."""
        event = self.machine.events[trigger]
        transition = event.transitions[source][0]
        return self._entered_by(transition.dest)

    def _entered_by(self, dest: str) -> list[str]:
        machine_path, _, name = dest.rpartition(".")
        if name.startswith(EXIT_PREFIX):
            outcome = name[len(EXIT_PREFIX):]
            owner = machine_path
            if owner in self._specs:  # a sub-mission state: its outcome is mapped above
                outcome = self._retried_outcome(owner, outcome, count=False)
                if outcome in self._specs[owner].transitions:
                    return self._destination(f"{owner}:{outcome}", owner)
                return []
            return []  # a region ended: the parallel state's policy decides
        state = self._specs[dest]
        if state.cls is not None:
            return [dest]
        if state.machine is not None:
            return self._entered_by(f"{dest}.{state.machine.initial}")
        return [leaf for region, inner in state.regions.items()
                for leaf in self._entered_by(f"{dest}.{region}.{inner.initial}")]

    # ------------------------------------------------------------------ API
    # ------------------------------------------------------------------ API
    @property
    def state(self) -> str:
        """The current state's name (as the log names it); the states of
        parallel regions joined by `` + ``."""
        if not self._active:
            initial = self._entered_by(self.initial) if hasattr(self, "_specs") else []
            return " + ".join(self._display[p] for p in initial)
        return " + ".join(self._display[p] for p in self._stepping_order())

    @property
    def active_states(self) -> list[str]:
        """The paths of the states running now (several in parallel regions)."""
        return self._stepping_order()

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
        if self._mapping("lost") is None and (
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
            if self._started and not self._connected:  # there never was a link to lose
                self.ctx.now = self.clock.now()  # the mission's time includes the wait for it
                timeout = self.spec.vehicle.connect_timeout
                self._abort(f"no vehicle answered within vehicle.connect_timeout ({timeout:g} s)"
                            + (f": {exc}" if str(exc) else ""))
            else:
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
        ctx.state = self.state
        p = ctx.params
        self.log.record("start", 0.0, mission=self.spec.name, framework=self.spec.framework,
                        source=self.spec.source, seed=p.seed, target=p.target, F=p.F,
                        divers=p.divers, model=p.model, initial=self.state)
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
        # The library puts the model in the initial state without its callbacks: enter it.
        leaves = self._entered_by(self.initial)
        composites: list[str] = []
        for leaf in leaves:
            at, chain = self._parent.get(leaf, ""), []
            while at:
                chain.append(at)
                at = self._parent.get(at, "")
            composites += [c for c in reversed(chain) if c not in composites]
        for path in composites:
            if path in self._specs and self._specs[path].kind == "parallel":
                self._enter_parallel(path)
            else:
                self._enter_machine(path)
        for leaf in leaves:
            self._enter_leaf(leaf)
        self._raise_errors()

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
        if ctx.start_position is None:
            ctx.start_position = ctx.position
        ctx.perception.update(now)
        ctx.drp = ctx.perception.drp(now)
        if self._check_guards():
            ctx.vehicle.send_setpoint(ctx.setpoint)
            self._record_vehicle_notices()
            self._sample()
            if self.on_tick is not None:
                self.on_tick(ctx)
            return not self._finished
        if self._paused_since is not None:
            self._hold()
            return not self._finished
        outcomes: list[tuple[str, str]] = []
        for path in self._stepping_order():
            outcome = self._step(path, dt)
            if outcome is not None:
                outcomes.append((path, outcome))
        self._bind_all()
        ctx.vehicle.send_setpoint(ctx.setpoint)
        self._record_vehicle_notices()
        self._sample()
        for path, outcome in outcomes:
            if path in self._active and not self._finished:
                self._bind(path)
                self._outcome(path, outcome)
        self._raise_errors()
        self._bind_all()
        if self.on_tick is not None:
            self.on_tick(ctx)
        return not self._finished

    # ------------------------------------------------------------------ internals
    def _mapping(self, outcome: str) -> str | None:
        """The first running state that maps ``outcome``, if any."""
        return next((p for p in self._stepping_order() if outcome in self._specs[p].transitions),
                    None)

    def _stepping_order(self) -> list[str]:
        return sorted(self._active, key=self._order.__getitem__)

    def _bind(self, path: str) -> None:
        """Point the context at one running state (its name and entry time)."""
        self.ctx.state = self._display[path]
        self.ctx.state_entered = self._active.get(path, self.ctx.now)

    def _bind_all(self) -> None:
        active = self._stepping_order()
        if active:
            self.ctx.state = " + ".join(self._display[p] for p in active)
            self.ctx.state_entered = self._active[active[0]]

    def _step(self, path: str, dt: float) -> str | None:
        """One state's step (or its timeout); an exception goes to its on_error."""
        if path not in self._active or self._finished:
            return None
        ctx = self.ctx
        self._bind(path)
        state, spec = self._instances[path], self._specs[path]
        try:
            outcome = state.step(ctx, dt)
            timeout = spec.timeout
            if outcome is None and timeout is not None and ctx.time_in_state >= timeout.after:
                state.timed_out(ctx)
                outcome = timeout.outcome
        except (LinkLostError, InputError):
            raise
        except Exception as exc:
            self._error(path, "step", exc)
            return None
        return outcome

    def _handler(self, path: str) -> str | None:
        """The nearest state (itself or a sub-mission holding it) with an ``on_error``."""
        while path:
            if path in self._specs and self._specs[path].on_error is not None:
                return path
            path = self._parent.get(path, "")
        return None

    def _error(self, path: str, where: str, exc: Exception, leaving: bool = False) -> None:
        """An exception in a state: its on_error outcome (logged with the
        traceback), or — where nothing is mapped — the failsafe abort. In
        ``exit`` (``leaving``) the state is being left anyway: logged only."""
        handler = self._handler(path)
        if handler is None:
            raise exc
        ctx = self.ctx
        ctx.setpoint = NEUTRAL  # whatever the state was computing is not to be trusted
        outcome = self._specs[handler].on_error
        self.log.record("error", ctx.elapsed, state=self._display[path], during=where,
                        error=f"{type(exc).__name__}: {exc}", outcome=outcome,
                        handled_by=self._display[handler],
                        traceback="".join(traceback.format_exception(exc)))
        if not leaving:
            self._errors.append((handler, outcome))

    def _raise_errors(self) -> None:
        """Raise the on_error outcomes of the exceptions caught since the last call."""
        while self._errors and not self._finished:
            handler, outcome = self._errors.pop(0)
            if handler in self._active:
                self._bind(handler)
                self._outcome(handler, outcome)
            elif handler in self._machines and self._is_active_machine(handler):
                self._fire(handler, outcome)

    def _is_active_machine(self, path: str) -> bool:
        return any(p.startswith(path + ".") for p in self._active)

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

    def _apply_resume(self, why: str | None = None) -> None:
        ctx = self.ctx
        if self._paused_since is None:
            ctx.note("resume requested while not paused")
            return
        held = ctx.now - self._paused_since
        for path in self._active:  # the states' timers (their timeouts) did not run while held
            self._active[path] += held
        self._time_paused += held
        self._paused_since = None
        self._bind_all()
        fields = {"by": why} if why else {}
        self.log.record("resume", ctx.elapsed, state=self.state, reason=self._pause_reason,
                        paused=held, **fields)
        self._pause_reason = None

    # --- the machine's callbacks (the library calls them during a transition)
    def _enter_leaf(self, path: str, *_: Any) -> None:
        ctx = self.ctx
        self._exited.discard(path)
        self._active[path] = ctx.now
        self._bind(path)
        ctx.setpoint = NEUTRAL
        try:
            self._instances[path].enter(ctx)
        except (LinkLostError, InputError):
            raise
        except Exception as exc:
            self._error(path, "enter", exc)

    def _leave(self, path: str, outcome: str) -> str | None:
        """The state's ``exit``, run before the move its outcome makes, so that an
        exception there is routed like one in its body: with the state's own
        ``on_error`` that outcome is raised instead; with an enclosing
        sub-mission's, nothing is raised here (the sub-mission raises its
        on_error next, None); with none, the failsafe abort."""
        self._bind(path)
        self._exited.add(path)
        try:
            self._instances[path].exit(self.ctx)
        except (LinkLostError, InputError):
            raise
        except Exception as exc:
            handler = self._handler(path)
            self._error(path, "exit", exc)
            if handler != path:
                return None
            self._errors.pop()  # raised now, instead of the outcome
            return self._specs[path].on_error
        return outcome

    def _exit_leaf(self, path: str, *_: Any) -> None:
        """A state is left: its ``exit`` unless it ran already (:meth:`_leave`).
        Left because something else ended it (a guard, a sub-mission's or
        parallel state's outcome), an exception in ``exit`` is logged only:
        what preempted it decides where the mission goes."""
        self._bind(path)
        try:
            if path not in self._exited:
                self._instances[path].exit(self.ctx)
        except (LinkLostError, InputError):
            raise
        except Exception as exc:
            self._error(path, "exit", exc, leaving=True)
        finally:
            self._exited.discard(path)
            self._active.pop(path, None)

    def _enter_machine(self, path: str, *_: Any) -> None:
        """A sub-mission or a region starts: its guards are armed again, its
        states' retries counted afresh."""
        self._fired_guards[path] = set()
        for inner in [p for p in self._retries if p.startswith(path + ".")]:
            del self._retries[inner]
        self._exits.pop(path, None)

    def _enter_parallel(self, path: str, *_: Any) -> None:
        self._region_ends[path] = {}
        for inner in [p for p in self._retries if p.startswith(path + ".")]:
            del self._retries[inner]

    def _exit_reached(self, machine_path: str, outcome: str, *_: Any) -> None:
        self._exits[machine_path] = outcome

    def _machine_final(self, path: str, *_: Any) -> None:
        """A sub-mission reached one of its outcomes: raise it from the sub-mission state."""
        outcome = self._exits.get(path)
        if outcome is not None and not self._finished:
            self._fire(path, outcome, record=False)

    def _region_final(self, path: str, region: str, *_: Any) -> None:
        """A region of a parallel state ended: its policy may end the state."""
        outcome = self._exits.get(f"{path}.{region}")
        ends = self._region_ends.setdefault(path, {})
        if outcome is None or region in ends or self._finished:
            return
        ends[region] = outcome
        spec = self._specs[path]
        policy = spec.policy
        self.log.record("region", self.ctx.elapsed, state=self._display[path], region=region,
                        outcome=outcome)
        result = None
        if policy.kind == "first":
            result = outcome
        elif policy.kind == "all":
            if len(ends) == len(spec.regions):
                result = "done"
        else:
            result = next((name for name, conditions in policy.map.items()
                           if all(ends.get(r) == o for r, o in conditions.items())), None)
            if result is None and len(ends) == len(spec.regions):
                result = policy.default
        if result is not None:
            self._fire(path, result)

    def _fire(self, path: str, outcome: str, record: bool = True) -> None:
        """Raise ``outcome`` from a sub-mission or parallel state (all its
        running states are left)."""
        ctx = self.ctx
        spec = self._specs[path]
        outcome = self._retried_outcome(path, outcome)
        inside = [p for p in self._stepping_order() if p.startswith(path + ".")]
        for leaf in inside:
            self._bind(leaf)
            self._account(leaf)
        if self._raised_by.startswith(path + ".") and self._raised_by not in inside:
            # the state whose outcome ended this (it has left already) is part of the move
            inside = sorted(inside + [self._raised_by], key=self._order.__getitem__)
        trigger = f"{path}:{outcome}"
        if record:
            self._record_transition(inside, self._destination(trigger, path), outcome)
        self._model.trigger(trigger)

    def _retried_outcome(self, path: str, outcome: str, count: bool = True) -> str:
        """``retries.then`` in place of a retry once they are used up."""
        spec = self._specs[path]
        if spec.retries is None:
            return outcome
        if spec.transitions.get(outcome) != spec.name:
            if count:
                self._retries.pop(path, None)
            return outcome
        used = self._retries.get(path, 0) + 1
        if used > spec.retries.max:
            if count:
                self._retries.pop(path, None)
                self.ctx.note(f"{self._display[path]}: {spec.retries.max} retries used up, "
                              f"{spec.retries.then} instead of {outcome}",
                              retries=spec.retries.max)
            return spec.retries.then
        if count:
            self._retries[path] = used
        return outcome

    def _outcome(self, path: str, outcome: str) -> None:
        spec = self._specs[path]
        name = self._display[path]
        if outcome not in spec.outcomes(self.spec.framework) and outcome not in spec.transitions:
            raise RuntimeError(f"state {name} raised the outcome {outcome!r}, which its class "
                               f"{spec.class_name} does not declare "
                               f"({', '.join(spec.cls.outcomes)})")
        if not spec.terminal:
            outcome = self._leave(path, outcome)
            if outcome is None:
                return
        ctx = self.ctx
        outcome = self._retried_outcome(path, outcome)
        # The identity decided in this visit of the state, if any.
        decision = ctx.decisions[-1] if ctx.decisions and \
            ctx.decisions[-1].time >= ctx.state_entered - ctx.start_time else None
        self._account(path)
        if spec.terminal:
            self._conclude(name, outcome)
            return
        trigger = f"{path}:{outcome}"
        self._record_transition([path], self._destination(trigger, path), outcome, decision)
        self._raised_by = path
        self._model.trigger(trigger)

    def _record_transition(self, sources: list[str], dests: list[str], outcome: str,
                           decision: Any = None, **extra: Any) -> None:
        ctx = self.ctx
        source = " + ".join(self._display[p] for p in sources)
        dest = " + ".join(self._display[p] for p in dests) or None  # None: a region ended
        if dest is not None:
            ctx.history.append(TransitionRecord(ctx.elapsed, source, dest, outcome))
        drp = ctx.drp
        self.log.record("transition", ctx.elapsed, **{"from": source, "to": dest},
                        outcome=outcome,
                        distance=drp.distance if drp is not None else None,
                        identity=decision.label if decision else None,
                        confidence=decision.confidence if decision else None,
                        target=ctx.target, checked=len(ctx.divers_checked),
                        track=drp.track if drp is not None else None, **extra)

    # --- guards
    def _check_guards(self) -> bool:
        """Fire the first guard whose condition holds, outermost machine first;
        True when one did."""
        ctx = self.ctx
        for machine_path in self._active_machines():
            machine = self._machines[machine_path]
            fired = self._fired_guards.setdefault(machine_path, set())
            for guard in machine.guards.values():
                if guard.name in fired:
                    continue
                value = guard.guard.reading(ctx)
                if value is None:
                    self._note_silent(machine_path, guard)
                    continue
                if not guard.guard.fires(value, guard.params):
                    continue
                fired.add(guard.name)
                if self._fire_guard(machine_path, guard, value):
                    return True
        return False

    def _active_machines(self) -> list[str]:
        """The machines holding a running state, outermost first."""
        found = [""]
        for path in self._stepping_order():
            at = self._parent.get(path, "")
            chain = []
            while at:
                chain.append(at)
                at = self._parent.get(at, "")
            found += [m for m in reversed(chain) if m not in found and m in self._machines]
        return found

    def _note_silent(self, machine_path: str, guard: GuardSpec) -> None:
        key = (machine_path, guard.name)
        if key in self._silent_guards or self.ctx.elapsed < NO_READING_NOTE_AFTER:
            return
        self._silent_guards.add(key)
        self.ctx.note(f"guard {guard.name}: no {guard.guard.reading_name} from the vehicle "
                      f"after {self.ctx.elapsed:.0f} s; it cannot fire until there is one",
                      guard=guard.name)

    def _fire_guard(self, machine_path: str, guard: GuardSpec, value: float) -> bool:
        ctx = self.ctx
        machine = self._machines[machine_path]
        active = self._stepping_order()
        inside = [p for p in active if not machine_path or p.startswith(machine_path + ".")]
        if not inside or all(self._specs[p].terminal for p in inside):
            return False
        trigger = f"{machine_path}!{guard.name}"
        source = next(p for p in [s.path for s in machine.states.values()]
                      if any(q == p or q.startswith(p + ".") for q in inside))
        if not machine_path and self.spec.transitions[guard.outcome] == source:
            ctx.note(f"guard {guard.name} ({guard.describe()}) while already in {source}")
            return False
        self._bind_all()
        self.log.record("guard", ctx.elapsed, guard=guard.name, kind=guard.kind,
                        condition=guard.describe(), value=value, state=self.state,
                        outcome=guard.outcome)
        if self._paused_since is not None:
            self._apply_resume(why=f"guard {guard.name}")
        for leaf in inside:
            self._bind(leaf)
            self._account(leaf)
        dests = self._entered_by(self.machine.events[trigger].transitions[source][0].dest)
        self._record_transition(inside, dests, guard.outcome, guard=guard.name)
        self._model.trigger(trigger)
        self._raise_errors()
        self._bind_all()
        return True

    def _account(self, path: str) -> None:
        ctx = self.ctx
        name = self._display[path]
        entered = self._active.get(path, ctx.now)
        held = ctx.now - self._paused_since if self._paused_since is not None else 0.0
        self._time_in_state[name] = (self._time_in_state.get(name, 0.0)
                                     + ctx.now - entered - held)
        if path in self._active:
            self._active[path] = ctx.now  # counted once, even if leaving the state then fails
        ctx.state_entered = ctx.now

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
                leaving = self._mapping("lost")
                if leaving is not None:
                    self._bind(leaving)
                    self._outcome(leaving, "lost")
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
        state = self.state if self._active else ""
        if self._started:
            for path in self._stepping_order():
                self._account(path)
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
            "states": self.state_sequence(),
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
        first = " + ".join(self._display[p] for p in self._entered_by(self.initial))
        return [first] + [h.dest for h in self.ctx.history if h.dest]
