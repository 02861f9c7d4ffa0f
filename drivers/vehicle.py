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

    def clipped(self) -> "Setpoint":
        c = lambda v: max(-1.0, min(1.0, float(v))) if math.isfinite(v) else 0.0
        return Setpoint(c(self.surge), c(self.sway), c(self.heave), c(self.yaw))


NEUTRAL = Setpoint()


@dataclass
class Telemetry:
    """Latest vehicle state; ``updated`` maps each field name to the clock
    time it was last received (its age is ``now - updated[name]``)."""

    roll: float = math.nan  #: rad
    pitch: float = math.nan  #: rad
    yaw: float = math.nan  #: rad, heading from north, clockwise
    depth: float = math.nan  #: m, positive down
    position: tuple[float, float, float] | None = None  #: NED m, when available
    velocity: tuple[float, float, float] | None = None  #: NED m/s
    armed: bool = False
    mode: str = "UNKNOWN"
    statustext: list[str] = field(default_factory=list)
    updated: dict[str, float] = field(default_factory=dict)

    def age(self, name: str, now: float) -> float:
        """Seconds since ``name`` was last received (inf if never)."""
        t = self.updated.get(name)
        return math.inf if t is None else now - t


class Vehicle(Protocol):
    """What the mission engine needs from a vehicle."""

    def connect(self, timeout: float = 10.0) -> None:
        """Wait for the vehicle's heartbeat; raise LinkLostError on timeout."""

    def arm(self, timeout: float = 5.0) -> None: ...

    def disarm(self, timeout: float = 5.0) -> None: ...

    def set_mode(self, name: str, timeout: float = 5.0) -> None: ...

    def send_setpoint(self, setpoint: Setpoint) -> None:
        """Set the demand streamed to the vehicle at the control rate."""

    def neutral(self) -> None:
        """Command zero thrust now."""

    def update(self) -> Telemetry:
        """Process incoming messages and keep streams alive; raise
        LinkLostError if the vehicle went silent."""

    @property
    def telemetry(self) -> Telemetry: ...

    def close(self) -> None: ...
