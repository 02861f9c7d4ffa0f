"""INIT: get the vehicle ready and start a round of identification."""

from __future__ import annotations

from dataclasses import dataclass

from ..fields import Bool, Nullable, Str, param
from ..spec import ARDUSUB_MODES
from .base import State


class InitState(State):
    """Arms the vehicle and sets its flight mode, then raises ``ready``.

    Entering INIT also forgets the divers checked and any partial
    collection: at the start of a mission there are none, and in the online
    framework MODEL_TRAINING routes back here so that identification with
    the new models checks every diver again.
    """

    outcomes = ("ready",)

    @dataclass(frozen=True)
    class Params:
        arm: bool = param(Bool(), True, "Arm the vehicle if it is not armed.")
        mode: str | None = param(Nullable(Str(choices=ARDUSUB_MODES)), "ALT_HOLD",
                                 "Flight mode to set (ALT_HOLD keeps depth); null leaves it.")

    def enter(self, ctx) -> None:
        ctx.reset_checks()
        ctx.reset_collection()
        telemetry = ctx.vehicle.telemetry
        ready = ctx.spec.vehicle.ready_timeout  # refusals of a vehicle not ready yet are retried
        if self.params.mode is not None and telemetry.mode != self.params.mode:
            ctx.vehicle.set_mode(self.params.mode, timeout=ready)
        if self.params.arm and not telemetry.armed:
            ctx.vehicle.arm(timeout=ready)

    def step(self, ctx, dt: float) -> str | None:
        return "ready"
