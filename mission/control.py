"""The robot controller: PID loops on the DRP, heading bookkeeping.

Following the diver (APPROACH and DATA_COLLECTION) is three independent
simple-pid loops on the diver-relative position: surge on the distance
error, yaw on the bearing, heave on the elevation. Each is fed the tick's
``dt`` explicitly, so it runs identically on a simulated clock.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from simple_pid import PID

from .ports import DRP
from .declarations import ControlSpec, PidGains

if TYPE_CHECKING:
    from drivers.vehicle import Setpoint


def wrap_angle(angle: float) -> float:
    """Angle in (-π, π] (NaN stays NaN)."""
    if not math.isfinite(angle):
        return math.nan
    wrapped = math.remainder(angle, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


def angle_difference(a: float, b: float) -> float:
    """Signed smallest rotation from ``b`` to ``a``."""
    return wrap_angle(a - b)


class ErrorPid:
    """A simple-pid loop whose output is ``+kp * error`` (error = measured − wanted).

    simple-pid computes ``kp * (setpoint − input)``; feeding it ``-error``
    against a zero setpoint gives a demand that grows with the error, which
    reads naturally: too far → positive surge; diver to the right → yaw right.
    """

    def __init__(self, gains: PidGains, time_fn=None):
        self.gains = gains
        self._pid = PID(gains.kp, gains.ki, gains.kd, setpoint=0.0, sample_time=None,
                        output_limits=(-gains.limit, gains.limit),
                        time_fn=time_fn or (lambda: 0.0))

    def __call__(self, error: float, dt: float) -> float:
        if not math.isfinite(error):
            return 0.0
        return float(self._pid(-error, dt=max(dt, 1e-6)))

    def reset(self) -> None:
        self._pid.reset()


class DiverFollower:
    """Holds a distance from the tracked diver and keeps it centred."""

    def __init__(self, control: ControlSpec, time_fn=None):
        self.surge = ErrorPid(control.surge, time_fn)
        self.yaw = ErrorPid(control.yaw, time_fn)
        self.heave = ErrorPid(control.heave, time_fn)

    def reset(self) -> None:
        for pid in (self.surge, self.yaw, self.heave):
            pid.reset()

    def setpoint(self, drp: DRP, distance: float, dt: float) -> Setpoint:
        """The demand that brings the diver to ``distance`` straight ahead."""
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        return Setpoint(surge=self.surge(drp.distance - distance, dt),
                        yaw=self.yaw(drp.bearing, dt),
                        heave=self.heave(drp.elevation, dt))


class HeadingTracker:
    """Accumulates the signed rotation of the heading since :meth:`reset`
    (unwrapped, so turns past ±180° keep counting)."""

    def __init__(self):
        self.turned = 0.0
        self._last = math.nan

    def reset(self, heading: float) -> None:
        self.turned = 0.0
        self._last = heading

    def update(self, heading: float) -> float:
        if math.isfinite(heading):
            if math.isfinite(self._last):
                self.turned += angle_difference(heading, self._last)
            self._last = heading
        return self.turned
