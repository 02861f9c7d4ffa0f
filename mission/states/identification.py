"""IDENTIFICATION: is the diver just collected the target?"""

from __future__ import annotations

from ..context import IdentityDecision
from .base import State


class IdentificationState(State):
    """Runs the models on the F × 45 ADRs just collected.

    Outcomes:
        target_found: identified as the target with at least
            ``parameters.reject_threshold`` confidence.
        not_target: another diver (or rejected as unknown); more to check.
        all_checked: not the target, and every diver has now been checked
            without a match. Offline ``parameters.divers`` counts everyone in
            the water (known a priori), so that many checks end the round.
            Online it counts the divers the models were trained on, and other
            people may be in the water: a person rejected as nobody known is
            not one of them, so only checks that named a known diver count;
            when strangers are all that is left, SEARCH's timeout ends the round.
    """

    outcomes = ("target_found", "not_target", "all_checked")

    def step(self, ctx, dt: float) -> str | None:
        if ctx.models is None:
            raise RuntimeError(f"{self.name} has no trained models: in an online mission, "
                               "route DataCollection's all_collected to ModelTraining first")
        adrs = ctx.collected_features()[:ctx.frames_to_decide()]
        if ctx.evidence is not None and len(ctx.evidence) == len(adrs):
            result = ctx.evidence.identify()  # per-frame work already done during collection
        else:
            result = ctx.models.identify(adrs)
        is_target = (result.label is not None and result.label == ctx.target
                     and result.confidence >= ctx.params.reject_threshold)
        diver = f"#{len(ctx.divers_checked) + 1}"
        track = ctx.drp.track if ctx.drp is not None else None
        novelty = result.novelty
        decision = IdentityDecision(ctx.elapsed, diver, result.label, float(result.confidence),
                                    ctx.target, is_target, dict(result.probabilities), track, novelty)
        ctx.decisions.append(decision)
        ctx.record_checked(diver, label=result.label)
        ctx.log.record("identity", ctx.elapsed, diver=diver, label=result.label,
                       confidence=result.confidence, novelty=novelty, target=ctx.target,
                       is_target=is_target, frames=len(adrs), track=track)
        if is_target:
            ctx.identified = decision
            return "target_found"
        if self.checks_counted(ctx) >= ctx.params.divers:
            return "all_checked"
        return "not_target"

    @staticmethod
    def checks_counted(ctx) -> int:
        """Checks that count toward ``parameters.divers`` (see ``all_checked``)."""
        if ctx.framework == "online":
            return len({c.label for c in ctx.divers_checked if c.label is not None})
        return len(ctx.divers_checked)
