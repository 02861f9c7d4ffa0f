"""INIT: get the vehicle ready and start a round of identification."""

from __future__ import annotations

from dataclasses import dataclass

from ..fields import Bool, ModeName, Nullable, param
from .base import State


class InitState(State):
    """Arms the vehicle and sets its flight mode, then raises ``ready``.

    Entering INIT also begins a round (:meth:`MissionContext.begin_round`):
    identification forgets the divers checked and any partial collection —
    in the online framework MODEL_TRAINING routes back here so that
    identification with the new models checks every diver again — while
    on-line data collection keeps the divers already collected (a resumed
    mission passes through INIT to arm again); a resumed mission takes up
    the checks of the round it was interrupted in.
    """

    outcomes = ("ready",)

    @dataclass(frozen=True)
    class Params:
        arm: bool = param(Bool(), True, "Arm the vehicle if it is not armed.")
        mode: str | None = param(Nullable(ModeName()), "ALT_HOLD",
                                 "Flight mode to set (ALT_HOLD keeps depth); null leaves it.")

    def enter(self, ctx) -> None:
        ctx.begin_round()
        telemetry = ctx.vehicle.telemetry
        ready = ctx.spec.vehicle.ready_timeout  # refusals of a vehicle not ready yet are retried
        if self.params.mode is not None and telemetry.mode != self.params.mode:
            ctx.vehicle.set_mode(self.params.mode, timeout=ready)
        if self.params.arm and not telemetry.armed:
            ctx.vehicle.arm(timeout=ready)

    def step(self, ctx, dt: float) -> str | None:
        return "ready"
