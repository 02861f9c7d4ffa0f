"""The interfaces the mission states talk to.

Tests hand the engine fakes of these (see :mod:`mission.scripted`), a robot
hands it hardware; :mod:`mission.wiring` builds the right ones from the
mission file. The vehicle is :class:`drivers.vehicle.Vehicle` (not imported here: reading a
mission file imports no driver module).

Field names mirror :mod:`perception` (``perception.drp.DRP``) so adapting
the real implementations is a matter of copying attributes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from perception.identify import Identification as _PerceptionIdentification

__all__ = ["DRP", "Identification", "PerceptionPort", "IdentityModels", "ModelTrainer",
           "ADR_DIM", "GROUND_TRUTH_RECORD"]

#: Length of one ADR feature vector (paper §III-A-2).
ADR_DIM = 45

#: Mission-log event of :meth:`PerceptionPort.ground_truth` (read by
#: :mod:`mission.plots` and :mod:`mission.trials`).
GROUND_TRUTH_RECORD = "world"


@dataclass(frozen=True)
class DRP:
    """Diver-relative position of the diver currently tracked.

    Attributes:
        distance: range from the camera to the diver, metres.
        bearing: horizontal angle from the vehicle's forward axis, radians,
            positive to the right.
        elevation: vertical angle above the vehicle's horizontal plane,
            radians, positive up.
        age: seconds since the frame this estimate comes from.
        source: ``'pose'`` (from keypoints, close range) or ``'bbox'``
            (from the person box, long range).
        timestamp: clock time of that frame.
        track: identifier of the perception track; it changes when another
            diver is tracked. Simulators may put the true diver here, for
            evaluation only — the mission's decisions never use it.
        track_id: the perception tracker's own number for the track (it
            changes when the tracker starts a new track), for the mission's
            decisions (tell divers apart, notice a switch); None when the
            port has no tracker.
    """

    distance: float
    bearing: float
    elevation: float
    age: float = 0.0
    source: str = "pose"
    timestamp: float = math.nan
    track: str | None = None
    track_id: int | None = None


#: The models' answer for one batch of frames: the perception one, so the
#: mission sees the same decision (label, calibrated confidence, novelty,
#: ``decisive`` for the sequential decision) as ``diverid evaluate``.
Identification = _PerceptionIdentification


class PerceptionPort(Protocol):
    """Camera → pose → DRP and filtered ADRs, as the mission sees it.

    Optional: a port that knows the truth (a simulator) may also define
    ``ground_truth() -> dict``, a JSON-able description of the scene at the
    mission start. The engine calls it once, at the start, and records it as
    the mission log's ``world`` record (:data:`GROUND_TRUTH_RECORD`); no
    state reads it. ``diverid plot`` draws its ``divers``: a list of
    ``{"label": str, "position": [north, east, down] metres, "heading":
    NED yaw in radians}`` (other keys are kept, e.g. ``subject``,
    ``stature``, and ``bodies`` next to ``divers``). A port without it
    (a robot's camera) simply has no ``world`` record.
    """

    def update(self, now: float) -> None:
        """Pull the frames due by ``now``: detections, DRP, filtered poses' ADRs."""

    def drp(self, now: float) -> DRP | None:
        """The latest DRP of the tracked diver, with its age; None when stale or none."""

    def take_features(self) -> np.ndarray:
        """``(k, 45)`` ADRs of the filtered poses gathered since the last call."""

    def clear_features(self) -> None:
        """Drop the ADRs gathered so far."""

    # Optional: ``take_samples() -> (adrs (k, 45), poses (k, 17, 3), (width,
    # height) or None)``, :meth:`take_features` with the poses behind the ADRs,
    # for the mission's samples file (mission.collected).


class IdentityModels(Protocol):
    """Trained models that name a diver from a batch of ADRs."""

    labels: list[str]

    def identify(self, adrs: np.ndarray) -> Identification:
        """Identify the diver of an ``(F, 45)`` batch."""

    # Optional: ``evidence() -> Evidence``, an accumulator with ``add(adrs)``,
    # ``__len__()`` and ``identify() -> Identification``. When the models offer
    # it, DATA_COLLECTION feeds each batch as it arrives (the per-frame work
    # happens then) and IDENTIFICATION only combines it — the same decision as
    # ``identify`` on all the frames, in microseconds.


class ModelTrainer(Protocol):
    """Trains identity models during the mission (online framework)."""

    def train_online(self, features_by_diver: dict[str, np.ndarray]) -> IdentityModels:
        """Train on ``{robot's name for a diver: (F, 45) ADRs}``; the models'
        labels are those names."""

    # Optional: ``save(models, directory) -> directory`` and ``load(directory)
    # -> IdentityModels`` (raising InputError for a damaged or changed
    # directory). MODEL_TRAINING saves the models it trained beside the
    # mission log and ``diverid run --resume`` loads them back; a trainer
    # without them has its models trained again from the saved samples.
