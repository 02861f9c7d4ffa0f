"""RETURN_TO_START: head back to where the mission started."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control import angle_difference
from ..fields import Float, param
from .base import State


class ReturnToStartState(State):
    """Heads back to the vehicle's first reported position (where the mission
    started): turns towards it, surges while it lies ahead (slowing down over
    the last ``slow_within`` metres), and raises ``arrived`` within
    ``tolerance``. Without position telemetry it raises ``no_position`` at
    once. Map ``arrived`` (and ``no_position``) to a Surface state to come up
    there; give it a timeout for a vehicle that cannot make headway.
    """

    outcomes = ("arrived", "no_position")

    @dataclass(frozen=True)
    class Params:
        tolerance: float = param(Float(exclusive_minimum=0, maximum=100, unit="m"), 1.0,
                                 "Arrived within this horizontal distance of the start.")
        surge: float = param(Float(exclusive_minimum=0, maximum=1), 0.5,
                             "Normalised forward demand on the way back.")
        yaw_gain: float = param(Float(exclusive_minimum=0, maximum=10), 1.0,
                                "Normalised yaw demand per radian off the start's bearing.")
        heading_tolerance_deg: float = param(Float(exclusive_minimum=0, maximum=180,
                                                   unit="deg"), 30.0,
                                             "Surge only while the start is within this of "
                                             "the heading (turn on the spot otherwise).")
        slow_within: float = param(Float(exclusive_minimum=0, maximum=100, unit="m"), 2.0,
                                   "The surge demand falls linearly over this last stretch.")

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        here, start, heading = ctx.position, ctx.start_position, ctx.heading
        if here is None or start is None or not math.isfinite(heading):
            ctx.setpoint = Setpoint()
            return "no_position"
        north, east = start[0] - here[0], start[1] - here[1]
        distance = math.hypot(north, east)
        if distance <= self.params.tolerance:
            ctx.setpoint = Setpoint()
            return "arrived"
        off = angle_difference(math.atan2(east, north), heading)  # positive: turn clockwise
        yaw = max(-1.0, min(1.0, self.params.yaw_gain * off))
        ahead = abs(off) <= math.radians(self.params.heading_tolerance_deg)
        surge = (self.params.surge * math.cos(off) * min(1.0, distance / self.params.slow_within)
                 if ahead else 0.0)
        ctx.setpoint = Setpoint(surge=surge, yaw=yaw)
        return None
