"""DATA_COLLECTION: gather F filtered poses' ADRs while keeping station."""

from __future__ import annotations

from dataclasses import dataclass

from ..control import DiverFollower
from ..fields import Float, param
from .base import State


class DataCollectionState(State):
    """Keeps the preset distance with the APPROACH controller and gathers the
    45 ADRs of ``parameters.F`` filtered poses from perception.

    Outcomes:
        collected: F poses gathered and models are ready: identify now.
        next_diver: online, before training: this diver's F poses are stored
            under the robot's name for it (diver_A, ...); more divers to go.
        all_collected: online, before training: F poses of every one of the
            ``parameters.divers`` divers are stored: train now.
        lost: the DRP went stale (the partial collection is dropped).

    When the state's ``timeout`` fires first (the diver gave fewer than F
    usable poses in time), the diver tracked is marked checked without an
    identity (:meth:`MissionContext.record_unusable`), so SEARCH goes on to
    another diver instead of straight back to this one. ``lost`` counts as a
    failed attempt at the diver (``parameters.max_attempts``, see APPROACH).

    A sequential decision: after training (or offline), when the models find
    the first F frames too close to call (``Identification.decisive`` is
    False: the open-set distance near its radius, or a low confidence), the
    state keeps collecting, F more frames at a time, up to the models'
    ``max_frames`` (:attr:`perception.params.IdentifyParams.max_frames`),
    while the next F frames, at the rate they have come so far, arrive
    before ``extend_until`` seconds in the state (keep it below the state's
    ``timeout``: a timeout drops the collection), and IDENTIFICATION decides
    on them all. A decision still too close to call then is "nobody known".
    Each extension is noted in the log.

    Every batch is written to the mission's samples file as it arrives
    (:mod:`mission.collected`: nothing taken is lost to an interrupt or a
    crash), and each completed collection is logged (``collected``); a
    resumed mission's first collection takes up the interrupted one's
    partial collection when it is of the same diver
    (:meth:`MissionContext.continue_partial`).

    Frames come only from the tracked diver (the perception port queues one
    track's poses). When the tracker's track changes mid-collection
    (``DRP.track_id``: the diver was lost and someone — maybe someone else —
    is tracked now), the evidence gathered so far is dropped and the
    collection starts again on the new track, so a decision never mixes two
    people; each switch is noted in the log.
    """

    outcomes = ("collected", "next_diver", "all_collected", "lost")

    @dataclass(frozen=True)
    class Params:
        extend_until: float = param(Float(minimum=0, maximum=86_400, unit="s"), 50.0,
                                    "Time in the state by which an extended collection (an undecided "
                                    "identification) must end; below the state's timeout (0: always "
                                    "decide on F).")

    @classmethod
    def outcomes_for(cls, framework: str) -> tuple[str, ...]:
        if framework == "offline":
            return ("collected", "lost")
        return cls.outcomes

    def __init__(self, name, params=None):
        super().__init__(name, params)
        self._follower: DiverFollower | None = None
        self._track: int | None = None

    def enter(self, ctx) -> None:
        self._follower = DiverFollower(ctx.spec.control, ctx.clock.now)
        self._track = ctx.drp.track_id if ctx.drp is not None else None
        ctx.perception.clear_features()
        ctx.reset_collection()
        ctx.continue_partial()

    def timed_out(self, ctx) -> None:
        ctx.record_unusable(f"fewer than {ctx.params.F} usable poses in {self.name} "
                            f"after {ctx.time_in_state:g} s")
        ctx.reset_collection()

    def step(self, ctx, dt: float) -> str | None:
        from drivers.vehicle import Setpoint  # the vehicle port, when the state runs
        drp = ctx.drp
        if drp is None:
            ctx.setpoint = Setpoint()
            ctx.attempt_failed(f"the diver was lost in {self.name}")
            return "lost"
        ctx.setpoint = self._follower.setpoint(drp, ctx.params.approach_distance, dt)
        if drp.track_id != self._track and drp.track_id is not None:
            dropped = ctx.collected_count()
            ctx.track_switches += 1
            ctx.note(f"track switched from {self._track} to {drp.track_id} during {self.name}: "
                     f"{dropped} poses dropped, collection restarted on the new track",
                     dropped=dropped, track=drp.track)
            self._track = drp.track_id
            ctx.perception.clear_features()
            ctx.reset_collection()
        ctx.follow_diver(drp)
        batch, poses, image_size = ctx.take_samples()
        if len(batch):
            ctx.collect(batch, poses, image_size)
        frames = ctx.params.F
        if ctx.collected_count() < ctx.frames_to_decide():
            return None
        if not ctx.training_phase and self._needs_more_frames(ctx):
            return None
        name = ctx.collection_subject()
        ctx.collection_complete(name)
        if not ctx.training_phase:
            return "collected"
        ctx.features_by_diver[name] = ctx.collected_features()[:frames]
        ctx.record_checked(name, label=name)
        ctx.note(f"collected {frames} poses of {name}", diver=name,
                 track=drp.track)
        return "all_collected" if len(ctx.features_by_diver) >= ctx.params.divers else "next_diver"

    def _needs_more_frames(self, ctx) -> bool:
        """At a decision point: extend the collection if the models are undecided
        and the frame and time budgets allow (see the class docstring)."""
        limit = ctx.frames_to_decide()
        most = getattr(ctx.models, "max_frames", limit)
        if ctx.evidence is None or limit >= most:
            return False
        elapsed = ctx.time_in_state
        more = min(limit + ctx.params.F, most)
        rate = ctx.collected_count() / elapsed if elapsed > 0 else float("inf")
        if elapsed + (more - ctx.collected_count()) / rate > self.params.extend_until:
            return False
        result = ctx.evidence.identify()
        if result.decisive:
            return False
        ctx.note(f"undecided after {limit} poses (novelty {_fmt(result.novelty)}, confidence "
                 f"{result.confidence:.2f}): collecting up to {more}", frames=limit, extend_to=more,
                 novelty=result.novelty, confidence=result.confidence)
        ctx.extend_decision(more)
        return True  # the next step decides again at the new limit


def _fmt(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}"
