"""APPROACH: close in on the diver and hold the preset distance."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control import DiverFollower
from ..fields import Float, param
from .base import State


class ApproachState(State):
    """PID control on the DRP (surge on distance, yaw on bearing, heave on
    elevation) towards ``parameters.approach_distance``.

    Raises ``held`` once the distance has stayed within
    ``parameters.approach_tolerance`` (and the diver within
    ``bearing_tolerance_deg`` of straight ahead) for ``parameters.hold_time``;
    ``lost`` when the DRP goes stale.

    Every entry is one attempt at the diver (told apart by its track or its
    estimated position, :meth:`MissionContext.begin_attempt`). When an attempt
    fails — ``lost``, or the state's YAML ``timeout`` (the distance could not
    be held: a current, a diver turning away) — and ``parameters.max_attempts``
    attempts at that diver have failed, the diver is marked checked without an
    identity, so SEARCH goes on to the next one instead of back to it.
    """

    outcomes = ("held", "lost")

    @dataclass(frozen=True)
    class Params:
        bearing_tolerance_deg: float = param(Float(exclusive_minimum=0, maximum=180, unit="deg"),
                                             15.0, "The diver counts as held only this close "
                                             "to straight ahead.")

    def __init__(self, name, params=None):
        super().__init__(name, params)
        self._follower: DiverFollower | None = None
        self._held_since: float | None = None

    def enter(self, ctx) -> None:
        self._follower = DiverFollower(ctx.spec.control, ctx.clock.now)
        self._held_since = None
        ctx.begin_attempt(ctx.drp)

    def timed_out(self, ctx) -> None:
        ctx.attempt_failed(f"not held within {ctx.time_in_state:g} s in {self.name}")

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        drp = ctx.drp
        if drp is None:
            ctx.setpoint = Setpoint()
            ctx.attempt_failed(f"the diver was lost in {self.name}")
            return "lost"
        ctx.follow_diver(drp)
        p = ctx.params
        ctx.setpoint = self._follower.setpoint(drp, p.approach_distance, dt)
        within = (abs(drp.distance - p.approach_distance) <= p.approach_tolerance
                  and abs(drp.bearing) <= math.radians(self.params.bearing_tolerance_deg))
        if not within:
            self._held_since = None
            return None
        if self._held_since is None:
            self._held_since = ctx.now
        return "held" if ctx.now - self._held_since >= p.hold_time else None
