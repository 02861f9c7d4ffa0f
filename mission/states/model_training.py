"""MODEL_TRAINING (online framework): train on the divers met, assign the target."""

from __future__ import annotations

from .base import State


class ModelTrainingState(State):
    """Trains the online models on the F·X × 45 ADRs collected from the X
    divers (``ctx.features_by_diver``) with ``ctx.trainer``, then assigns the
    target — ``random`` (drawn with the mission seed) or the configured
    robot name — and raises ``trained``. The vehicle holds neutral meanwhile.
    The models are saved beside the mission log (a models directory,
    :meth:`MissionContext.save_models`) so a resumed mission reuses them.
    """

    outcomes = ("trained",)

    def step(self, ctx, dt: float) -> str | None:
        if ctx.trainer is None:
            raise RuntimeError(f"{self.name} has no model trainer (the mission's perception "
                               "backend provides none)")
        if not ctx.features_by_diver:
            raise RuntimeError(f"{self.name} was reached without any collected diver")
        sizes = {name: len(f) for name, f in ctx.features_by_diver.items()}
        ctx.models = ctx.trainer.train_online(dict(ctx.features_by_diver))
        ctx.note("trained online models", model=ctx.params.model, samples=sizes,
                 labels=list(ctx.models.labels))
        ctx.save_models()
        request = ctx.target_request or ctx.params.target or "random"
        ctx.target_request = None
        ctx.set_target(request, source="assigned after training")
        return "trained"
