"""The vehicle as the mission sees it: setpoints out, telemetry in.

:class:`drivers.mavlink.MavlinkVehicle` implements this over MAVLink for
ArduSub (a real BlueROV2-class vehicle or our simulator); tests use fakes
with the same methods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol


class LinkLostError(RuntimeError):
    """No heartbeat from the vehicle for longer than the configured timeout."""


@dataclass(frozen=True)
class Setpoint:
    """Normalised thrust demands in [-1, 1] (body frame: surge forward, sway
    right, heave up, yaw clockwise seen from above)."""

    surge: float = 0.0
    sway: float = 0.0
    heave: float = 0.0
    yaw: float = 0.0

    @property
    def finite(self) -> bool:
        """Every axis is a finite number."""
        try:
            return all(math.isfinite(v) for v in (self.surge, self.sway, self.heave, self.yaw))
        except TypeError:
            return False

    def clipped(self) -> "Setpoint":
        """Each axis clipped to [-1, 1]; :data:`NEUTRAL` as a whole when any axis
        is not a finite number (a NaN from a controller is a fault, and zeroing
        only that axis would keep the others pushing)."""
        if not self.finite:
            return NEUTRAL
        c = lambda v: max(-1.0, min(1.0, float(v)))
        return Setpoint(c(self.surge), c(self.sway), c(self.heave), c(self.yaw))


NEUTRAL = Setpoint()


@dataclass
class Telemetry:
    """Latest vehicle state.

    Each quantity has exactly one source (``sources`` names the message it
    comes from, e.g. ``depth`` ← ``GLOBAL_POSITION_INT``), and ``updated``
    maps each field name to the clock time it was last received, so a state
    can tell a fresh value from a stale one: :meth:`age`, :meth:`ages`,
    :meth:`fresh`.
    """

    roll: float = math.nan  #: rad
    pitch: float = math.nan  #: rad
    yaw: float = math.nan  #: rad, heading from north, clockwise
    depth: float = math.nan  #: m, positive down
    position: tuple[float, float, float] | None = None  #: NED m, when available
    velocity: tuple[float, float, float] | None = None  #: NED m/s
    armed: bool = False
    mode: str = "UNKNOWN"
    battery_voltage: float = math.nan  #: V, when the vehicle has a battery monitor
    battery_remaining: float = math.nan  #: %, when the vehicle estimates it
    leak: bool | None = None  #: True once the vehicle reported a leak; None: never reported
    statustext: list[str] = field(default_factory=list)
    updated: dict[str, float] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    def age(self, name: str, now: float) -> float:
        """Seconds since ``name`` was last received (inf if never)."""
        t = self.updated.get(name)
        return math.inf if t is None else now - t

    def ages(self, now: float) -> dict[str, float]:
        """Every field received so far → its age in seconds."""
        return {name: now - t for name, t in self.updated.items()}

    def fresh(self, name: str, now: float, max_age: float) -> bool:
        """``name`` was received no more than ``max_age`` seconds ago."""
        return self.age(name, now) <= max_age


class Vehicle(Protocol):
    """What the mission engine needs from a vehicle."""

    def connect(self, timeout: float = 10.0) -> None:
        """Wait for the vehicle's heartbeat; raise LinkLostError on timeout."""

    def arm(self, timeout: float = 5.0) -> None: ...

    def disarm(self, timeout: float = 5.0) -> None: ...

    def set_mode(self, name: str, timeout: float = 5.0) -> None: ...

    def send_setpoint(self, setpoint: Setpoint) -> None:
        """Set the demand streamed to the vehicle at the control rate."""

    def neutral(self) -> bool:
        """Command zero thrust now; True when the command went out whole on
        the link (written to the socket or device), False when it could not."""

    def update(self) -> Telemetry:
        """Process incoming messages and keep streams alive; raise
        LinkLostError if the vehicle went silent."""

    @property
    def telemetry(self) -> Telemetry: ...

    def close(self) -> None: ...

    # Optional: ``take_notices() -> list[str]`` hands over what the driver
    # wants recorded (a non-finite setpoint replaced by neutral, a quiet
    # link); the engine writes each into the mission log.
