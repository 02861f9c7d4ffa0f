"""Helpers of the test_language_* tests: small missions on the scripted world,
written to a folder (so sub-mission files sit next to them) and run on the
real engine."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission

HEAD = """\
version: 1
mission: language
framework: offline
parameters: {target: diver_A, divers: 3, tick_rate: 20, seed: 7, max_duration: 120,
             log_rate: 0}
vehicle: {driver: scripted}
perception: {backend: scripted, camera_rate: 15}
world:
  divers:
    - {label: diver_A, bearing_deg: 30, distance: 6.0}
    - {label: diver_B, bearing_deg: 150, distance: 7.0}
    - {label: diver_C, bearing_deg: 260, distance: 6.5}
"""

#: Small states for the tests (a module written next to the missions).
STATES = '''
from dataclasses import dataclass

from drivers.vehicle import Setpoint
from mission.fields import Float, Int, Str, param
from mission.states.base import State


class Wait(State):
    """Raises its outcome after ``seconds``; meanwhile demands ``yaw``, ``heave`` and ``surge``."""
    outcomes = ("done",)

    @dataclass(frozen=True)
    class Params:
        seconds: float = param(Float(minimum=0), 1.0)
        yaw: float = param(Float(-1, 1), 0.0)
        heave: float = param(Float(-1, 1), 0.0)
        surge: float = param(Float(-1, 1), 0.0)

    def enter(self, ctx):
        ctx.__dict__.setdefault("entered", []).append(self.name)

    def step(self, ctx, dt):
        ctx.setpoint = Setpoint(surge=self.params.surge, yaw=self.params.yaw,
                                heave=self.params.heave)
        return self.outcomes[0] if ctx.time_in_state >= self.params.seconds else None

    def exit(self, ctx):
        ctx.__dict__.setdefault("exited", []).append(self.name)


class WaitA(Wait):
    outcomes = ("a_done",)


class WaitB(Wait):
    outcomes = ("b_done",)


class Fails(State):
    """Raises ``failed`` at once, ``ok`` once entered ``succeed_on`` times (0: never)."""
    outcomes = ("failed", "ok")

    @dataclass(frozen=True)
    class Params:
        succeed_on: int = param(Int(minimum=0), 0)

    def step(self, ctx, dt):
        count = ctx.__dict__.setdefault("tries", {})
        count[self.name] = count.get(self.name, 0) + 1
        return "ok" if count[self.name] == self.params.succeed_on else "failed"


class Boom(State):
    """Raises an exception in ``during`` (enter, step or exit), ``times`` times
    (0: always); otherwise raises ``done`` after a tick."""
    outcomes = ("done",)

    @dataclass(frozen=True)
    class Params:
        during: str = param(Str(choices=("enter", "step", "exit")), "step")
        times: int = param(Int(minimum=0), 0)

    def _maybe(self, ctx, where):
        if self.params.during != where:
            return
        count = ctx.__dict__.setdefault("booms", {})
        count[self.name] = count.get(self.name, 0) + 1
        if self.params.times == 0 or count[self.name] <= self.params.times:
            raise RuntimeError(f"{self.name} broke in {where}")

    def enter(self, ctx):
        self._maybe(ctx, "enter")

    def step(self, ctx, dt):
        self._maybe(ctx, "step")
        return "done"

    def exit(self, ctx):
        self._maybe(ctx, "exit")


class Lingers(Boom):
    """Boom that never raises an outcome of its own (left only when preempted)."""

    def step(self, ctx, dt):
        self._maybe(ctx, "step")
        return None
'''


@dataclass
class Ran:
    engine: Engine
    parts: object

    @property
    def states(self) -> list[str]:
        return self.engine.state_sequence()

    @property
    def outcomes(self) -> list[str]:
        return [h.outcome for h in self.engine.ctx.history]

    @property
    def log(self) -> MissionLog:
        return self.engine.log

    @property
    def result(self):
        return self.engine.result

    def when(self, source: str, outcome: str | None = None) -> float:
        """Mission time of the first transition out of ``source`` (with ``outcome``)."""
        return next(h.time for h in self.engine.ctx.history
                    if h.source == source and (outcome is None or h.outcome == outcome))


def write(folder: Path, states: str, *, head: str = HEAD, name: str = "m.yaml",
          extra: str = "", files: dict[str, str] | None = None) -> Path:
    """The mission ``HEAD + extra + states:`` in ``folder`` with the test states
    module (``lang_states.py``) and any sub-mission ``files`` beside it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "lang_states.py").write_text(STATES, encoding="utf-8")
    for file, text in (files or {}).items():
        (folder / file).write_text(textwrap.dedent(text), encoding="utf-8")
    path = folder / name
    path.write_text(head + textwrap.dedent(extra) + "states:\n"
                    + textwrap.indent(textwrap.dedent(states), "  "), encoding="utf-8")
    return path


def run(path: Path, *overrides: str, on_tick=None, engine_hook=None) -> Ran:
    from mission.wiring import build_parts

    spec = load_mission(path, overrides)
    parts = build_parts(spec)
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=parts.models, trainer=parts.trainer,
                    log=MissionLog(path.with_suffix(".jsonl")), on_tick=on_tick)
    if engine_hook is not None:
        engine_hook(engine)
    engine.run()
    parts.close()
    return Ran(engine, parts)
