"""The mission context: the typed blackboard the states read and write."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.clock import Clock
from drivers.vehicle import NEUTRAL, Setpoint, Telemetry, Vehicle

from .control import angle_difference, wrap_angle
from .log import MissionLog
from .ports import ADR_DIM, DRP, IdentityModels, ModelTrainer, PerceptionPort
from .spec import MissionSpec, Parameters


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
    drp: DRP | None = None
    setpoint: Setpoint = NEUTRAL
    #: ADR batches of the diver being collected, in arrival order.
    collecting: list[np.ndarray] = field(default_factory=list)
    #: The models' accumulator of those ADRs (first F only), when they offer one.
    evidence: Any = None
    #: Completed collections (online training), by the robot's name for the diver.
    features_by_diver: dict[str, np.ndarray] = field(default_factory=dict)
    target: str | None = None
    #: Online, before training: the target to assign ('random' or a robot name).
    target_request: str | None = None
    divers_checked: list[CheckedDiver] = field(default_factory=list)
    decisions: list[IdentityDecision] = field(default_factory=list)
    identified: IdentityDecision | None = None
    history: list[TransitionRecord] = field(default_factory=list)
    result: MissionResult | None = None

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
    def is_checked(self, drp: DRP, within_rad: float, within_m: float) -> bool:
        """Whether the diver a DRP sees is one already checked: same estimated
        position (when both are known) or, without positions, same world heading."""
        heading, position = self.diver_estimate(drp)
        for checked in self.divers_checked:
            if position is not None and checked.position is not None:
                if math.dist(position, checked.position) < within_m:
                    return True
            elif math.isfinite(heading) and math.isfinite(checked.heading):
                if abs(angle_difference(heading, checked.heading)) < within_rad:
                    return True
        return False

    def record_checked(self, name: str, label: str | None = None) -> CheckedDiver:
        """Mark the diver currently tracked as checked."""
        heading, position = (self.diver_estimate(self.drp) if self.drp is not None
                             else (math.nan, None))
        checked = CheckedDiver(name, self.elapsed, heading, position, label)
        self.divers_checked.append(checked)
        return checked

    def record_unusable(self, why: str) -> CheckedDiver:
        """Mark the diver currently tracked as checked without an identity,
        so SEARCH moves on; it counts toward ``parameters.divers`` like any
        diver checked (IDENTIFICATION's ``all_checked``)."""
        checked = self.record_checked(f"#{len(self.divers_checked) + 1}")
        checked.unusable = True
        self.note(f"diver {checked.name} marked checked without an identity: {why}",
                  checked=checked.name, track=self.drp.track if self.drp is not None else None)
        return checked

    def reset_checks(self) -> None:
        """Forget the divers checked (a new round of identification starts)."""
        self.divers_checked.clear()

    # ------------------------------------------------------------- features
    def collected_count(self) -> int:
        return sum(len(batch) for batch in self.collecting)

    def collect(self, batch: np.ndarray) -> None:
        """Store a batch of ADRs; the models' evidence gets the part within the first F."""
        room = self.params.F - self.collected_count()
        self.collecting.append(batch)
        if self.evidence is not None and room > 0:
            self.evidence.add(batch[:room])

    def collected_features(self) -> np.ndarray:
        """``(n, 45)`` ADRs of the diver being collected."""
        if not self.collecting:
            return np.empty((0, ADR_DIM))
        return np.concatenate(self.collecting, axis=0)

    def reset_collection(self) -> None:
        self.collecting.clear()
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
