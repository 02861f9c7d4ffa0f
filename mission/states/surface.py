"""SURFACE: rise to the surface — where a guard (battery, leak, a depth
limit, mission time) or the end of a dive sends the vehicle."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..fields import Float, ModeName, Nullable, param
from .base import State


class SurfaceState(State):
    """Rises with ``heave`` (normalised, up) until the vehicle's depth is at
    most ``surfaced_depth``, then stops and raises ``surfaced``. With
    ``mode: SURFACE`` ArduSub's own surface mode does the ascent (set on
    entry). Without depth telemetry it keeps rising: give it a timeout.
    """

    outcomes = ("surfaced",)

    @dataclass(frozen=True)
    class Params:
        heave: float = param(Float(exclusive_minimum=0, maximum=1), 0.5,
                             "Normalised upward thrust demand while rising.")
        surfaced_depth: float = param(Float(minimum=0, maximum=100, unit="m"), 0.3,
                                      "Surfaced once the depth is at most this.")
        mode: str | None = param(Nullable(ModeName()), None,
                                 "Flight mode to set on entry (SURFACE: ArduSub rises by "
                                 "itself); null keeps the current one.")

    def enter(self, ctx) -> None:
        mode = self.params.mode
        if mode is not None and ctx.vehicle.telemetry.mode != mode:
            ctx.vehicle.set_mode(mode, timeout=ctx.spec.vehicle.ready_timeout)

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        tel = ctx.telemetry
        depth = tel.depth if tel is not None else math.nan
        if math.isfinite(depth) and depth <= self.params.surfaced_depth:
            ctx.setpoint = Setpoint()
            return "surfaced"
        ctx.setpoint = Setpoint(heave=self.params.heave)
        return None
