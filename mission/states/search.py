"""SEARCH: turn until a diver not yet checked is in view."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..context import SAME_DIVER_WITHIN_DEG, SAME_DIVER_WITHIN_M
from ..control import HeadingTracker
from ..fields import Float, param
from .base import State


class SearchState(State):
    """Yaws with the ``control.search`` pattern until the DRP estimator sees a
    diver that is not one already checked; then raises ``found``.

    A diver is "already checked" when the DRP's track is one a checked diver
    was seen as, or its estimated position is within ``ignore_within_m`` of a
    checked diver's (vehicle position known) or, without positions, its world
    heading within ``ignore_within_deg``.

    Once ``parameters.divers`` divers are checked there is nobody left to find
    (e.g. the last diver was marked checked after ``parameters.max_attempts``
    failed attempts): SEARCH then ends at once with its YAML ``timeout``
    outcome, as if it had searched in vain, instead of spinning until then.
    """

    outcomes = ("found",)

    @dataclass(frozen=True)
    class Params:
        ignore_within_deg: float = param(Float(0, 180, unit="deg"), SAME_DIVER_WITHIN_DEG,
                                         "Same diver when within this world heading of a "
                                         "checked one (no position known).")
        ignore_within_m: float = param(Float(exclusive_minimum=0, unit="m"), SAME_DIVER_WITHIN_M,
                                       "Same diver when within this distance of a checked "
                                       "one's estimated position.")

    def __init__(self, name, params=None):
        super().__init__(name, params)
        self._tracker = HeadingTracker()
        self._direction = 1.0

    def enter(self, ctx) -> None:
        self._tracker.reset(ctx.heading)
        self._direction = 1.0

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        timeout = self.spec.timeout if self.spec is not None else None
        if timeout is not None and len(ctx.divers_checked) >= ctx.params.divers:
            ctx.setpoint = Setpoint()
            ctx.note(f"all {len(ctx.divers_checked)} divers checked: nobody left to search for")
            return timeout.outcome
        drp = ctx.drp
        if drp is not None and not ctx.is_checked(drp, math.radians(self.params.ignore_within_deg),
                                                  self.params.ignore_within_m):
            ctx.setpoint = Setpoint()
            return "found"
        search = ctx.spec.control.search
        if search.pattern == "sweep" and math.isfinite(ctx.heading):
            half = math.radians(search.sweep_deg) / 2.0
            turned = self._tracker.update(ctx.heading) * math.copysign(1.0, search.yaw_rate or 1.0)
            if self._direction > 0 and turned >= half:
                self._direction = -1.0
            elif self._direction < 0 and turned <= -half:
                self._direction = 1.0
        ctx.setpoint = Setpoint(yaw=search.yaw_rate * self._direction)
        return None
