"""Guards: monitors declared once for a mission or a sub-mission that
preempt whatever state is active.

A guard watches one reading each engine tick (after the vehicle's update)
and, the first time its condition holds while its machine is active, raises
its ``outcome`` from that machine — the YAML maps it like any outcome::

    guards:
      battery_low: {below: 14.0, outcome: surface}     # V, SYS_STATUS
      max_depth:   {above: 30.0, outcome: surface}     # m
      leak:        {outcome: surface}                  # where the vehicle reports one
      mission_time: {after: 600, outcome: time_up}     # s
      battery_warn: {kind: battery_remaining, below: 30, outcome: go_home}

The key names the guard; its kind is the key itself or ``kind:``. A
guard fires once per visit of its machine (the mission: once per mission).
A reading the vehicle does not give (no battery monitor, no leak sensor)
never fires — the engine notes it in the log once, after
:data:`NO_READING_NOTE_AFTER` mission seconds, so a guard that cannot fire
is not a silent surprise.

Adding a kind is one class here plus its entry in :data:`GUARD_KINDS`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

from .fields import Float, Str, param

if TYPE_CHECKING:
    from .context import MissionContext

OUTCOME_PATTERN = r"[a-z][a-z0-9_]*"
GUARD_KIND_NAMES: tuple[str, ...]  # set below, from GUARD_KINDS

#: Mission seconds without any reading after which a guard's silence is noted.
NO_READING_NOTE_AFTER = 10.0


def _outcome_field() -> Any:
    return param(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                 doc="The outcome raised from the guard's machine (map it under transitions, "
                     "or list it in the sub-mission's outcomes).")


def _kind_field() -> Any:
    return param(Str(choices=lambda: GUARD_KIND_NAMES), None,
                 "The kind of guard; default: the guard's own name.")


class Guard:
    """One kind of guard: ``Params`` (its threshold and ``outcome``), what it
    reads and when it fires.

    Attributes:
        reading_name: what the reading is, for messages (``battery voltage``).
        unit: of the reading.
    """

    reading_name: ClassVar[str] = ""
    unit: ClassVar[str] = ""

    @dataclass(frozen=True)
    class Params:
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    @staticmethod
    def reading(ctx: "MissionContext") -> float | None:
        """The current reading, None when the vehicle does not give it."""
        raise NotImplementedError

    @staticmethod
    def fires(value: float, params: Any) -> bool:
        raise NotImplementedError

    @staticmethod
    def describe(params: Any) -> str:
        """The condition, for the log and the diagram."""
        raise NotImplementedError


def _telemetry(ctx: "MissionContext", name: str) -> float | None:
    tel = ctx.telemetry
    if tel is None or name not in tel.updated:
        return None
    value = getattr(tel, name, None)
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


class MaxDepth(Guard):
    """Deeper than ``above`` metres (``Telemetry.depth``)."""

    reading_name, unit = "depth", "m"

    @dataclass(frozen=True)
    class Params:
        above: float = param(Float(exclusive_minimum=0, maximum=11_000, unit="m"),
                             doc="Fires when the vehicle is deeper than this.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    reading = staticmethod(lambda ctx: _telemetry(ctx, "depth"))
    fires = staticmethod(lambda value, p: value > p.above)
    describe = staticmethod(lambda p: f"depth > {p.above:g} m")


class MinDepth(Guard):
    """Shallower than ``below`` metres (e.g. not to broach while working)."""

    reading_name, unit = "depth", "m"

    @dataclass(frozen=True)
    class Params:
        below: float = param(Float(-100, 11_000, unit="m"),
                             doc="Fires when the vehicle is shallower than this.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    reading = staticmethod(lambda ctx: _telemetry(ctx, "depth"))
    fires = staticmethod(lambda value, p: value < p.below)
    describe = staticmethod(lambda p: f"depth < {p.below:g} m")


class BatteryLow(Guard):
    """Battery voltage below ``below`` volts (MAVLink SYS_STATUS ``voltage_battery``)."""

    reading_name, unit = "battery voltage", "V"

    @dataclass(frozen=True)
    class Params:
        below: float = param(Float(exclusive_minimum=0, maximum=1000, unit="V"),
                             doc="Fires when the battery voltage is below this.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    reading = staticmethod(lambda ctx: _telemetry(ctx, "battery_voltage"))
    fires = staticmethod(lambda value, p: value < p.below)
    describe = staticmethod(lambda p: f"battery < {p.below:g} V")


class BatteryRemaining(Guard):
    """Battery charge below ``below`` percent (SYS_STATUS ``battery_remaining``)."""

    reading_name, unit = "battery remaining", "%"

    @dataclass(frozen=True)
    class Params:
        below: float = param(Float(0, 100, unit="%"),
                             doc="Fires when the remaining charge is below this.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    reading = staticmethod(lambda ctx: _telemetry(ctx, "battery_remaining"))
    fires = staticmethod(lambda value, p: value < p.below)
    describe = staticmethod(lambda p: f"battery < {p.below:g} %")


class Leak(Guard):
    """The vehicle reports a leak (ArduSub's leak detector)."""

    reading_name = "leak detector"

    reading = staticmethod(lambda ctx: _telemetry(ctx, "leak"))
    fires = staticmethod(lambda value, p: value > 0)
    describe = staticmethod(lambda p: "leak detected")


class LinkQuiet(Guard):
    """No heartbeat from the vehicle for ``after`` seconds: the link is poor
    (react before ``vehicle.link_timeout`` declares it lost)."""

    reading_name, unit = "seconds since the vehicle's last heartbeat", "s"

    @dataclass(frozen=True)
    class Params:
        after: float = param(Float(exclusive_minimum=0, maximum=3600, unit="s"),
                             doc="Fires when the last heartbeat is older than this.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    @staticmethod
    def reading(ctx: "MissionContext") -> float | None:
        tel = ctx.telemetry
        if tel is None or "heartbeat" not in tel.updated:
            return None
        return ctx.now - tel.updated["heartbeat"]

    fires = staticmethod(lambda value, p: value > p.after)
    describe = staticmethod(lambda p: f"no heartbeat for {p.after:g} s")


class MissionTime(Guard):
    """The mission has run ``after`` seconds (mission time, held pauses included)."""

    reading_name, unit = "mission time", "s"

    @dataclass(frozen=True)
    class Params:
        after: float = param(Float(exclusive_minimum=0, maximum=86_400, unit="s"),
                             doc="Fires once the mission has run this long.")
        outcome: str = _outcome_field()
        kind: str | None = _kind_field()

    reading = staticmethod(lambda ctx: ctx.elapsed)
    fires = staticmethod(lambda value, p: value >= p.after)
    describe = staticmethod(lambda p: f"mission time ≥ {p.after:g} s")


#: Guard kinds by their YAML name.
GUARD_KINDS: dict[str, type[Guard]] = {
    "max_depth": MaxDepth,
    "min_depth": MinDepth,
    "battery_low": BatteryLow,
    "battery_remaining": BatteryRemaining,
    "leak": Leak,
    "link_quiet": LinkQuiet,
    "mission_time": MissionTime,
}
GUARD_KIND_NAMES = tuple(GUARD_KINDS)


@dataclass(frozen=True)
class GuardSpec:
    """A validated guard: its name, kind, parameters (threshold, outcome)."""

    name: str
    kind: str
    params: Any

    @property
    def outcome(self) -> str:
        return self.params.outcome

    @property
    def guard(self) -> type[Guard]:
        return GUARD_KINDS[self.kind]

    def describe(self) -> str:
        return self.guard.describe(self.params)
