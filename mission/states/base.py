"""The state lifecycle every mission state follows.

A state is entered, stepped once per engine tick with the time since the
previous tick, and exited::

    enter(ctx)            # once, when the machine moves into the state
    step(ctx, dt) -> str | None   # every tick: an outcome ends the state
    timed_out(ctx)        # the YAML's timeout fired instead (its outcome follows)
    exit(ctx)             # once, when the machine leaves it

It reads and writes the mission context (:class:`mission.context.MissionContext`):
the latest DRP, telemetry, collected features, models, target, and
``ctx.setpoint`` — the thrust demand the engine sends after the step (reset
to neutral whenever a state is entered).

A subclass declares ``outcomes`` (every outcome it may raise) and, in a
nested frozen dataclass ``Params`` built with :func:`mission.fields.param`,
its YAML parameters; the engine constructs it with the validated params.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:
    from ..context import MissionContext
    from ..declarations import StateSpec


class State(abc.ABC):
    """Base of mission states.

    Attributes:
        outcomes: every outcome the state may raise.
        terminal: True for states that end the mission; their outcome is
            the mission's outcome and they have no transitions.
        name: the state's name in the mission file.
        params: the validated ``Params`` instance.
    """

    outcomes: ClassVar[tuple[str, ...]] = ()
    terminal: ClassVar[bool] = False

    @dataclass(frozen=True)
    class Params:
        """No parameters."""

    def __init__(self, name: str, params: Any = None):
        self.name = name
        self.params = params if params is not None else self.Params()
        #: The state's validated declaration (timeout, transitions), set by the engine.
        self.spec: "StateSpec | None" = None

    @classmethod
    def outcomes_for(cls, framework: str) -> tuple[str, ...]:
        """The outcomes the state can raise in a framework; each must be mapped
        in the YAML. Default: all of :attr:`outcomes`."""
        return cls.outcomes

    def enter(self, ctx: "MissionContext") -> None:
        """Called once when the state becomes active."""

    @abc.abstractmethod
    def step(self, ctx: "MissionContext", dt: float) -> str | None:
        """One tick: update ``ctx.setpoint``; return an outcome to leave the state."""

    def timed_out(self, ctx: "MissionContext") -> None:
        """Called when the state's ``timeout`` fires, before its outcome is
        raised (and before :meth:`exit`)."""

    def exit(self, ctx: "MissionContext") -> None:
        """Called once when the state is left."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"
