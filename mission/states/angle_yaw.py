"""ANGLE_YAW: turn away from the diver just checked."""

from __future__ import annotations

import math

from ..control import HeadingTracker
from .base import State


class AngleYawState(State):
    """Turns by ``control.angle_yaw.angle_deg`` measured on the vehicle's
    heading (positive: clockwise), so SEARCH does not start on the same
    diver; then raises ``done``. Without heading telemetry it keeps turning:
    give the state a timeout in the YAML.
    """

    outcomes = ("done",)

    def __init__(self, name, params=None):
        super().__init__(name, params)
        self._tracker = HeadingTracker()

    def enter(self, ctx) -> None:
        self._tracker.reset(ctx.heading)

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        control = ctx.spec.control.angle_yaw
        angle = math.radians(control.angle_deg)
        turned = self._tracker.update(ctx.heading)
        if abs(turned) >= abs(angle):
            ctx.setpoint = Setpoint()
            return "done"
        ctx.setpoint = Setpoint(yaw=math.copysign(control.yaw_rate, angle or 1.0))
        return None
