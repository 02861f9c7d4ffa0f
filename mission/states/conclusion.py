"""CONCLUSION: the end of the mission."""

from __future__ import annotations

from dataclasses import dataclass

from ..fields import Bool, Str, param
from .base import State


class ConclusionState(State):
    """Terminal: stops the vehicle and raises the mission's outcome —
    ``success`` when the target was identified, ``failure`` otherwise
    (``outcome`` may force one, e.g. for a dedicated failure state).
    """

    outcomes = ("success", "failure")
    terminal = True

    @dataclass(frozen=True)
    class Params:
        outcome: str = param(Str(choices=("auto", "success", "failure")), "auto",
                             "auto: success if the target was identified.")
        disarm: bool = param(Bool(), True, "Disarm the vehicle at the end.")

    def enter(self, ctx) -> None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        ctx.setpoint = Setpoint()
        ctx.vehicle.neutral()
        if self.params.disarm:
            try:
                ctx.vehicle.disarm()
            except Exception as exc:  # the mission is over either way; say so in the log
                ctx.note(f"disarm failed: {type(exc).__name__}: {exc}")

    def step(self, ctx, dt: float) -> str | None:
        if self.params.outcome != "auto":
            return self.params.outcome
        return "success" if ctx.identified is not None else "failure"
