"""The mission context: the typed blackboard the states read and write."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from perception.errors import InputError

from .collected import (CHECKED_RECORD, COLLECTED_RECORD, IDENTIFICATION, MODELS_RECORD,
                        TRAINING, Partial, SampleStore, file_sha256)
from .control import angle_difference, wrap_angle
from .log import MissionLog
from .ports import ADR_DIM, DRP, IdentityModels, ModelTrainer, PerceptionPort
from .declarations import MissionSpec, Parameters, online_diver_names

if TYPE_CHECKING:  # the vehicle port's types, imported when a mission runs, not when it loads
    from drivers.clock import Clock
    from drivers.vehicle import Setpoint, Telemetry, Vehicle


def _neutral() -> "Setpoint":
    from drivers.vehicle import NEUTRAL

    return NEUTRAL


@dataclass
class CheckedDiver:
    """A diver the robot has dealt with, so SEARCH does not pick it again.

    Attributes:
        name: ``#1``, ``#2``... in identification, the robot's online name
            (``diver_A``...) in online data collection.
        time: mission time it was checked.
        heading: world bearing of the diver from the vehicle then, radians
            clockwise from north (NaN without a heading).
        position: estimated (north, east) of the diver in metres, when the
            vehicle reports its position.
        label: the identity decided, if any.
        unusable: no identity could be decided (e.g. DATA_COLLECTION timed
            out without F usable poses); the diver still counts as checked.
    """

    name: str
    time: float
    heading: float
    position: tuple[float, float] | None = None
    label: str | None = None
    unusable: bool = False
    tracks: tuple[int, ...] = ()


#: Two sightings are the same diver when their estimated positions are this
#: close (vehicle position known) or, without positions, their world headings
#: (SEARCH's ``ignore_within_m`` / ``ignore_within_deg`` defaults; the
#: attempt count uses these).
SAME_DIVER_WITHIN_M = 1.5
SAME_DIVER_WITHIN_DEG = 25.0


@dataclass
class DiverAttempts:
    """The tries at one diver not yet checked (APPROACH entered for it).

    Attributes:
        number: 1, 2... in the order the divers were first tried.
        heading, position: the latest estimate of where it is (as
            :class:`CheckedDiver`'s).
        attempts: how many times APPROACH was entered for it.
        tracks: the perception tracks it was seen as (``DRP.track_id``).
        truth: ``DRP.track`` when last seen (logs only).
    """

    number: int
    heading: float
    position: tuple[float, float] | None
    attempts: int = 0
    tracks: list[int] = field(default_factory=list)
    truth: str | None = None


@dataclass
class IdentityDecision:
    """One IDENTIFICATION verdict."""

    time: float
    diver: str
    label: str | None
    confidence: float
    target: str | None
    is_target: bool
    probabilities: dict[str, float] = field(default_factory=dict)
    track: str | None = None
    novelty: float | None = None


@dataclass
class TransitionRecord:
    time: float
    source: str
    dest: str
    outcome: str


@dataclass
class MissionResult:
    """How the mission ended.

    Attributes:
        outcome: the terminal state's outcome (``success`` / ``failure``) or
            ``aborted`` (failsafe: exception, link loss, interrupt, max duration).
        reason: a sentence saying why.
        identified: the decision that found the target, if any.
        interrupted: the user interrupted the mission.
    """

    outcome: str
    reason: str
    final_state: str
    time: float
    target: str | None = None
    identified: IdentityDecision | None = None
    interrupted: bool = False

    @property
    def success(self) -> bool:
        return self.outcome == "success"


@dataclass
class MissionContext:
    """Everything the states share. The engine owns it; states read and write it."""

    spec: MissionSpec
    clock: Clock
    vehicle: Vehicle
    perception: PerceptionPort
    log: MissionLog
    params: Parameters
    rng: np.random.Generator
    models: IdentityModels | None = None
    trainer: ModelTrainer | None = None
    start_time: float = 0.0
    now: float = 0.0
    state: str = ""
    state_entered: float = 0.0
    telemetry: Telemetry | None = None
    #: The vehicle's first reported (north, east): where the mission started.
    start_position: tuple[float, float] | None = None
    drp: DRP | None = None
    setpoint: Setpoint = field(default_factory=_neutral)
    #: ADR batches of the diver being collected, in arrival order.
    collecting: list[np.ndarray] = field(default_factory=list)
    #: Frames of the current collection the decision takes (F; more when a
    #: sequential decision asks for more, see DATA_COLLECTION); 0: F.
    decision_frames: int = 0
    #: The models' accumulator of those ADRs (the frames the decision takes), when they offer one.
    evidence: Any = None
    #: Completed collections (online training), by the robot's name for the diver.
    features_by_diver: dict[str, np.ndarray] = field(default_factory=dict)
    target: str | None = None
    #: Online, before training: the target to assign ('random' or a robot name).
    target_request: str | None = None
    divers_checked: list[CheckedDiver] = field(default_factory=list)
    #: Divers tried and not (yet) checked, and the one being tried now.
    attempts: list[DiverAttempts] = field(default_factory=list)
    current_diver: DiverAttempts | None = None
    #: Track switches noticed during collections (the evidence was dropped each time).
    track_switches: int = 0
    decisions: list[IdentityDecision] = field(default_factory=list)
    identified: IdentityDecision | None = None
    history: list[TransitionRecord] = field(default_factory=list)
    result: MissionResult | None = None
    #: Where collected poses are kept as they arrive (:mod:`mission.collected`;
    #: None: nowhere, e.g. a test's engine).
    store: SampleStore | None = None
    #: Number of the collection under way (each DATA_COLLECTION start or restart).
    collection_number: int = 0
    #: Rounds of identification (each forgetting of the divers checked starts one).
    check_round: int = 0
    #: A resumed mission's carried-over checks (applied by the first INIT) and
    #: partial collection (offered to the first DATA_COLLECTION).
    carried_checks: list[CheckedDiver] | None = None
    carried_partial: Partial | None = None

    # ------------------------------------------------------------- time and pose
    @property
    def elapsed(self) -> float:
        """Mission seconds."""
        return self.now - self.start_time

    @property
    def time_in_state(self) -> float:
        return self.now - self.state_entered

    @property
    def framework(self) -> str:
        return self.spec.framework

    @property
    def heading(self) -> float:
        """Vehicle heading (rad, clockwise from north), NaN when unknown."""
        tel = self.telemetry or self.vehicle.telemetry
        return tel.yaw if tel is not None else math.nan

    @property
    def position(self) -> tuple[float, float] | None:
        """Vehicle (north, east) in metres, when reported."""
        tel = self.telemetry or self.vehicle.telemetry
        if tel is None or tel.position is None:
            return None
        north, east = tel.position[0], tel.position[1]
        return (north, east) if math.isfinite(north) and math.isfinite(east) else None

    @property
    def training_phase(self) -> bool:
        """Online and not trained yet: collections feed MODEL_TRAINING."""
        return self.framework == "online" and self.models is None

    def diver_estimate(self, drp: DRP) -> tuple[float, tuple[float, float] | None]:
        """World bearing and (north, east) estimate of the diver a DRP sees."""
        heading = wrap_angle(self.heading + drp.bearing)
        position = self.position
        if position is None or not math.isfinite(heading):
            return heading, None
        horizontal = drp.distance * math.cos(drp.elevation)
        return heading, (position[0] + horizontal * math.cos(heading),
                         position[1] + horizontal * math.sin(heading))

    # ------------------------------------------------------------- divers checked
    @staticmethod
    def _same(heading: float, position, track_id: int | None, other_heading: float,
              other_position, other_tracks, within_rad: float, within_m: float) -> bool:
        """Same diver: one of its tracks, else the same estimated position (when
        both are known) or, without positions, the same world heading."""
        if track_id is not None and track_id in other_tracks:
            return True
        if position is not None and other_position is not None:
            return math.dist(position, other_position) < within_m
        if math.isfinite(heading) and math.isfinite(other_heading):
            return abs(angle_difference(heading, other_heading)) < within_rad
        return False

    def is_checked(self, drp: DRP, within_rad: float, within_m: float) -> bool:
        """Whether the diver a DRP sees is one already checked: a track it was
        seen as (``DRP.track_id``), the same estimated position (when both are
        known) or, without positions, the same world heading."""
        heading, position = self.diver_estimate(drp)
        return any(self._same(heading, position, drp.track_id, c.heading, c.position, c.tracks,
                              within_rad, within_m) for c in self.divers_checked)

    def _where(self) -> tuple[float, tuple[float, float] | None, tuple[int, ...]]:
        """Where the diver being dealt with is: from the DRP, else the last
        estimate of the diver being tried; and the tracks it was seen as."""
        current = self.current_diver
        tracks = tuple(current.tracks) if current is not None else ()
        if self.drp is not None:
            heading, position = self.diver_estimate(self.drp)
            if self.drp.track_id is not None and self.drp.track_id not in tracks:
                tracks += (self.drp.track_id,)
            return heading, position, tracks
        if current is not None:
            return current.heading, current.position, tracks
        return math.nan, None, tracks

    def record_checked(self, name: str, label: str | None = None,
                       unusable: bool = False) -> CheckedDiver:
        """Mark the diver currently tracked (or being tried) as checked."""
        heading, position, tracks = self._where()
        checked = CheckedDiver(name, self.elapsed, heading, position, label, unusable, tracks)
        self.divers_checked.append(checked)
        if self.current_diver is not None:
            if self.current_diver in self.attempts:
                self.attempts.remove(self.current_diver)
            self.current_diver = None
        self._log_checked(checked)
        return checked

    def checked_from_record(self, record: dict) -> CheckedDiver:
        """A diver checked, as a ``checked`` record of an interrupted mission's
        log gives it (without its tracks: the old tracker's numbers)."""
        heading = record.get("heading")
        position = record.get("position")
        return CheckedDiver(str(record.get("name")), self.elapsed,
                            float(heading) if heading is not None else math.nan,
                            (float(position[0]), float(position[1])) if position else None,
                            record.get("label"), bool(record.get("unusable")))

    def _log_checked(self, checked: CheckedDiver, carried: bool = False) -> None:
        """The ``checked`` record a resumed mission reads back (:mod:`mission.collected`)."""
        self.log.record(CHECKED_RECORD, self.elapsed, name=checked.name, label=checked.label,
                        heading=checked.heading, position=checked.position,
                        unusable=checked.unusable, tracks=list(checked.tracks),
                        round=self.check_round, state=self.state,
                        **({"carried": True} if carried else {}))

    def record_unusable(self, why: str) -> CheckedDiver:
        """Mark the diver currently tracked as checked without an identity,
        so SEARCH moves on; it counts toward ``parameters.divers`` like any
        diver checked (IDENTIFICATION's ``all_checked``)."""
        truth = (self.drp.track if self.drp is not None else
                 self.current_diver.truth if self.current_diver is not None else None)
        checked = self.record_checked(f"#{len(self.divers_checked) + 1}", unusable=True)
        self.note(f"diver {checked.name} marked checked without an identity: {why}",
                  checked=checked.name, track=truth)
        return checked

    # ------------------------------------------------------------- attempts per diver
    def begin_attempt(self, drp: DRP | None) -> DiverAttempts | None:
        """APPROACH starts on the diver ``drp`` sees: count one more attempt at it
        (the same diver as before by its track or its estimated position,
        :data:`SAME_DIVER_WITHIN_M` / :data:`SAME_DIVER_WITHIN_DEG`)."""
        if drp is None:
            self.current_diver = None
            return None
        heading, position = self.diver_estimate(drp)
        within = math.radians(SAME_DIVER_WITHIN_DEG)
        diver = next((a for a in self.attempts if self._same(
            heading, position, drp.track_id, a.heading, a.position, a.tracks, within,
            SAME_DIVER_WITHIN_M)), None)
        if diver is None:
            diver = DiverAttempts(len(self.attempts) + len(self.divers_checked) + 1,
                                  heading, position)
            self.attempts.append(diver)
        diver.attempts += 1
        self.current_diver = diver
        self.follow_diver(drp)
        return diver

    def follow_diver(self, drp: DRP | None) -> None:
        """Keep the estimate of the diver being tried up to date."""
        diver = self.current_diver
        if diver is None or drp is None:
            return
        diver.heading, diver.position = self.diver_estimate(drp)
        if drp.track_id is not None and drp.track_id not in diver.tracks:
            diver.tracks.append(drp.track_id)
        diver.truth = drp.track

    def attempt_failed(self, why: str) -> bool:
        """The attempt at the diver being tried failed (lost, not held in time,
        collection lost). Once ``parameters.max_attempts`` attempts at it have
        failed, it is marked checked without an identity (SEARCH moves on);
        returns whether it was."""
        diver = self.current_diver
        if diver is None or diver.attempts < self.params.max_attempts:
            return False
        self.record_unusable(f"{diver.attempts} attempts failed (parameters.max_attempts "
                             f"{self.params.max_attempts}; the last: {why})")
        return True

    def reset_checks(self) -> None:
        """Forget the divers checked and tried (a new round of identification starts)."""
        self.divers_checked.clear()
        self.attempts.clear()
        self.current_diver = None
        self.check_round += 1

    def begin_round(self) -> None:
        """INIT: a round begins. Identification forgets the divers checked
        (after MODEL_TRAINING every diver is checked against the new models);
        on-line data collection keeps them (the divers collected must not be
        collected again); a resumed mission takes up the checks of the round
        it was interrupted in, once."""
        carried, self.carried_checks = self.carried_checks, None
        if carried is not None:
            self.reset_checks()
            for checked in carried:
                self.divers_checked.append(checked)
                self._log_checked(checked, carried=True)
        elif not self.training_phase:
            self.reset_checks()
        self.reset_collection()

    # ------------------------------------------------------------- features
    def collected_count(self) -> int:
        return sum(len(batch) for batch in self.collecting)

    @property
    def collection_phase(self) -> str:
        return TRAINING if self.training_phase else IDENTIFICATION

    def collection_subject(self) -> str:
        """The name the diver being collected goes by: the robot's name for it
        while collecting for on-line training (``diver_A``...), else the
        number IDENTIFICATION will give it (``#1``...)."""
        if self.training_phase:
            return online_diver_names(len(self.features_by_diver) + 1)[-1]
        return f"#{len(self.divers_checked) + 1}"

    def take_samples(self) -> tuple[np.ndarray, np.ndarray | None, tuple[float, float] | None]:
        """The perception's ADRs since the last call, with their poses and image
        size when the port offers them (``take_samples``, optional)."""
        take = getattr(self.perception, "take_samples", None)
        if callable(take):
            return take()
        return self.perception.take_features(), None, None

    def collect(self, batch: np.ndarray, poses: np.ndarray | None = None,
                image_size: tuple[float, float] | None = None) -> None:
        """Store a batch of ADRs — on disk first, when the mission keeps its
        samples (:attr:`store`) — and give the models' evidence the part
        within :meth:`frames_to_decide`."""
        if self.store is not None and len(batch):
            drp = self.drp
            estimate = self.diver_estimate(drp) if drp is not None else (math.nan, None)
            self.store.write(self.elapsed, self.collection_phase, self.collection_number,
                             self.collection_subject(), drp.track_id if drp is not None else None,
                             estimate, batch, poses, image_size)
        self._gather(batch)

    def _gather(self, batch: np.ndarray) -> None:
        room = self.frames_to_decide() - self.collected_count()
        self.collecting.append(batch)
        if self.evidence is not None and room > 0:
            self.evidence.add(batch[:room])

    def collection_complete(self, diver: str) -> None:
        """Log the collection under way as complete (its first :meth:`frames_to_decide`
        poses are the diver's: F, or more after a sequential decision's extensions)."""
        self.log.record(COLLECTED_RECORD, self.elapsed, collection=self.collection_number,
                        diver=diver, phase=self.collection_phase, frames=self.frames_to_decide(),
                        state=self.state)

    def continue_partial(self) -> None:
        """The first collection of a resumed mission takes up the interrupted
        one's partial collection when it is of the same diver (same estimated
        position, or world heading without positions) in the same phase; else
        that partial collection stays in the samples file, unused (noted)."""
        partial, self.carried_partial = self.carried_partial, None
        if partial is None:
            return
        same = False
        if partial.phase == self.collection_phase and self.drp is not None:
            heading, position = self.diver_estimate(self.drp)
            same = self._same(heading, position, None, partial.heading, partial.position, (),
                              math.radians(SAME_DIVER_WITHIN_DEG), SAME_DIVER_WITHIN_M)
        if not same:
            self.note(f"the interrupted mission's partial collection {partial.collection} "
                      f"({len(partial.adrs)} poses, {partial.phase}) is not continued: this "
                      "is not the diver it was of", collection=partial.collection)
            return
        self.collection_number = partial.collection
        self._gather(partial.adrs)
        self.note(f"continuing the interrupted mission's collection {partial.collection}: "
                  f"{len(partial.adrs)} poses carried over", collection=partial.collection,
                  carried=len(partial.adrs))

    def save_models(self) -> None:
        """MODEL_TRAINING: save the on-line models beside the log (when the
        mission keeps its samples and the trainer can save: ``save(models,
        directory) -> directory``, optional) and log the ``models`` record a
        resumed mission reads back. A failed save is noted, never fatal."""
        directory = digest = None
        save = getattr(self.trainer, "save", None)
        if self.store is not None and callable(save):
            try:
                directory = Path(save(self.models, self.store.models_dir))
                digest = file_sha256(directory / "manifest.json")
                self.store.models_saved = directory
            except (InputError, OSError) as exc:
                self.note(f"the on-line models could not be saved ({exc}); a resumed mission "
                          "trains them again from the samples")
                directory = None
        relative = os.path.relpath(directory, self.store.log_path.parent) \
            if directory is not None else None
        self.log.record(MODELS_RECORD, self.elapsed, directory=relative, manifest_sha256=digest,
                        model=self.params.model, labels=list(self.models.labels),
                        state=self.state)

    def collected_features(self) -> np.ndarray:
        """``(n, 45)`` ADRs of the diver being collected."""
        if not self.collecting:
            return np.empty((0, ADR_DIM))
        return np.concatenate(self.collecting, axis=0)

    def frames_to_decide(self) -> int:
        """How many of the collected frames the identity decision takes."""
        return self.decision_frames or self.params.F

    def extend_decision(self, frames: int) -> None:
        """Let the decision take the first ``frames`` collected frames (feeding
        the evidence those already collected beyond the previous limit)."""
        before = self.frames_to_decide()
        self.decision_frames = int(frames)
        if self.evidence is not None:
            extra = self.collected_features()[before:self.decision_frames]
            if len(extra):
                self.evidence.add(extra)

    def reset_collection(self) -> None:
        """Drop the collection under way; the next poses start collection number + 1."""
        self.collection_number += 1
        self.collecting.clear()
        self.decision_frames = 0
        make = getattr(self.models, "evidence", None)
        self.evidence = make() if make is not None else None

    # ------------------------------------------------------------- target and params
    def set_target(self, label: str, source: str) -> None:
        """Assign or change the target.

        With models: ``random`` draws one of the models' labels with the
        mission's generator; a label must be one of them. A change clears
        the divers checked so every diver is checked against the new target.
        Online before training the request is kept for MODEL_TRAINING.

        Raises:
            ValueError: the label is not one the models know.
        """
        if self.models is None:
            self.target_request = label
            self.note(f"target {label} will be assigned after training", source=source)
            return
        labels = sorted(self.models.labels)
        if label == "random":
            label = labels[int(self.rng.integers(len(labels)))]
        elif label not in labels:
            raise ValueError(f"target {label!r} is not one of the models' divers "
                             f"({', '.join(labels)})")
        previous, self.target = self.target, label
        self.params = dataclasses.replace(self.params, target=label)
        if previous is not None and previous != label and self.divers_checked:
            self.reset_checks()
        self.log.record("target", self.elapsed, target=label, previous=previous, source=source,
                        state=self.state)

    def change_parameters(self, changes: dict[str, Any], source: str) -> None:
        """Apply a mid-mission change of parameters (``target`` via :meth:`set_target`)."""
        changes = dict(changes)
        target = changes.pop("target", None)
        if changes:
            self.params = dataclasses.replace(self.params, **changes)
            self.log.record("parameters", self.elapsed, changes=changes, source=source,
                            state=self.state)
        if target is not None:
            self.set_target(target, source)

    def note(self, message: str, **fields: Any) -> None:
        """A free-form log line from a state."""
        self.log.record("note", self.elapsed, state=self.state, message=message, **fields)
