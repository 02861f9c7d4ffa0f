"""What every perception port of a mission does with the tracked diver's poses.

The simulated camera and real cameras both hand the mission the ADRs of the
poses of the diver the DRP tracks, filtered by the same anthropometric rules
the models were trained with (with the mission's pixel thresholds).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..ports import ADR_DIM
from ..declarations import MissionSpec


def mission_pose_filter(spec: MissionSpec):
    """The models' pose filter with ``perception.filter``'s pixel thresholds."""
    from perception.filtering import PoseFilter

    from .models import load_model_set

    thresholds = spec.perception.filter
    return PoseFilter(dataclasses.replace(
        load_model_set(spec.models_path).params.filter,
        hw_min=thresholds.hw_min, k_th=thresholds.k_th, sw_min=thresholds.sw_min))


class TrackedPoses:
    """Keypoints of the tracked diver, turned into filtered ADRs on demand.

    Filtering waits until the features are asked for (a batch at a time; outside
    DATA_COLLECTION the poses are simply dropped by :meth:`clear`).

    Only one track's poses are queued: poses of a new track (another
    ``track`` number than the queued ones') replace the queue, so a batch
    never mixes two people.

    Attributes:
        pose_filter: the :class:`perception.filtering.PoseFilter` applied.
        kept: poses that passed the filter so far.
        track: the tracker's number of the track queued (None: untracked).
    """

    def __init__(self, pose_filter):
        self.pose_filter = pose_filter
        self.kept = 0
        self.track: int | None = None
        self._poses: list[np.ndarray] = []
        #: The ``(k, 17, 3)`` poses behind the ADRs :meth:`take_features` last returned.
        self.taken = np.empty((0, 17, 3))

    def add(self, keypoints, track: int | None = None) -> None:
        """Queue one ``(17, 3)`` pose or a ``(k, 17, 3)`` batch of track ``track``."""
        if track is not None and track != self.track:
            self._poses.clear()
            self.track = track
        keypoints = np.asarray(keypoints, dtype=float)
        self._poses.append(keypoints.reshape(-1, *keypoints.shape[-2:]))

    def take_features(self) -> np.ndarray:
        """``(k, 45)`` ADRs of the queued poses that pass the filter; empties the queue."""
        if not self._poses:
            self.taken = np.empty((0, 17, 3))
            return np.empty((0, ADR_DIM))
        from perception.features import adr

        keypoints = np.concatenate(self._poses, axis=0)
        self._poses.clear()
        kept = self.taken = keypoints[self.pose_filter.mask(keypoints)]
        self.kept += len(kept)
        return adr(kept) if len(kept) else np.empty((0, ADR_DIM))

    def clear(self) -> None:
        self._poses.clear()


class TrackedPosesFeatures:
    """The feature half of :class:`mission.ports.PerceptionPort` for ports that
    keep the tracked diver's poses in ``self.tracked`` (a :class:`TrackedPoses`)."""

    tracked: TrackedPoses
    #: ``(width, height)`` in pixels of the frames the poses come from (None: unknown yet).
    image_size: tuple[float, float] | None = None

    @property
    def poses_kept(self) -> int:
        return self.tracked.kept

    def take_features(self) -> np.ndarray:
        """ADRs of the tracked diver's poses that pass the filter, since the last call."""
        return self.tracked.take_features()

    def take_samples(self) -> tuple[np.ndarray, np.ndarray, tuple[float, float] | None]:
        """:meth:`take_features` with the poses they come from and the image size
        (what the mission's samples file keeps: :mod:`mission.collected`)."""
        adrs = self.tracked.take_features()
        return adrs, self.tracked.taken, self.image_size

    def clear_features(self) -> None:
        self.tracked.clear()
