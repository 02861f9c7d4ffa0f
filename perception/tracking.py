"""Stable track ids for the people of a video, across frames.

:class:`PersonTracker` gives every :class:`~perception.pose.base.PersonDetection`
of a frame a ``track`` number (1, 2, …) that stays with the person:

1. **Assignment** — each frame's detections are matched to the tracks seen
   recently (within ``lost_after_s``) by minimum total cost
   (:func:`scipy.optimize.linear_sum_assignment`). The cost of a pair mixes
   the overlap of the detection's box with the track's box moved by its
   velocity (``1 - IoU``) and the distance between their shared keypoints
   relative to the person's size; pairs costing more than ``max_cost`` are
   never matched.
2. **Re-identification** — a person who left the view (or was hidden) and
   comes back is a new detection no recent track matches. Every track keeps
   the mean of its log-ADRs (:func:`perception.features.adr`, the
   anthropometric ratios the identifier itself uses, which do not change
   with distance or light); a new detection whose log-ADRs are within
   ``reid_max_distance`` (mean absolute difference) of a lost track's
   mean, with at least ``reid_min_poses`` poses behind it, takes that
   track's number back. Otherwise a new number is given.

A track forgotten after ``forget_after_s`` without a sighting cannot come
back. Numbers are never reused.

The tracker is independent of the pose backend (it reads boxes and
keypoints) and of the clock (``now`` is given with each frame).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from .boxes import box_iou
from .features import adr
from .keypoints import ID_INDICES
from .pose.base import PersonDetection


@dataclass
class Track:
    """One person followed across frames.

    Attributes:
        number: the track id (``PersonDetection.track``).
        box: the last box ``(x0, y0, x1, y1)``.
        keypoints: the last ``(17, 3)`` keypoints (or None: box only).
        last_seen: time of the last sighting.
        velocity: box centre motion, pixels per second.
        hits: frames the track was matched in.
        adr_sum, adr_count: sum and count of the log-ADRs of its complete poses.
        followed: the backend's ``extras["followed"]`` of its last detection
            (None: the backend does not follow people).
    """

    number: int
    box: np.ndarray
    keypoints: np.ndarray | None
    last_seen: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    hits: int = 1
    adr_sum: np.ndarray | None = None
    adr_count: int = 0
    followed: object = None

    def predicted_box(self, now: float) -> np.ndarray:
        shift = self.velocity * max(0.0, now - self.last_seen)
        return self.box + np.tile(shift, 2)

    @property
    def adr_mean(self) -> np.ndarray | None:
        return None if self.adr_count == 0 else self.adr_sum / self.adr_count


def log_adrs(detections: Sequence[PersonDetection]) -> np.ndarray:
    """``(N, 45)`` log-ADRs of each detection; rows of NaN where a pose lacks
    one of the 10 identification keypoints (or has none)."""
    out = np.full((len(detections), 45), np.nan)
    rows = [i for i, d in enumerate(detections) if d.keypoints is not None
            and np.isfinite(d.keypoints[ID_INDICES, :2]).all()]
    if rows:
        with np.errstate(divide="ignore", invalid="ignore"):
            values = np.log(adr(np.stack([detections[i].keypoints for i in rows])))
        out[rows] = np.where(np.isfinite(values), values, np.nan)
    return out


class PersonTracker:
    """Track numbers for each frame's detections (see the module docstring).

    Args:
        max_cost: pairs costing more than this (0 = same box and pose, 1 =
            no overlap and keypoints a person's size apart) are not matched.
        keypoint_weight: share of the keypoint distance in the cost (the
            rest is ``1 - IoU``).
        lost_after_s: a track unseen this long is lost: only
            re-identification can bring it back.
        forget_after_s: a track unseen this long is forgotten.
        reid_max_distance: a new detection takes a lost track's number when
            their log-ADRs differ by less than this (mean absolute difference;
            0.1 ≈ ratios 10 % apart).
        reid_min_poses: complete poses a lost track needs before it can be
            re-identified.
    """

    def __init__(self, *, max_cost: float = 0.75, keypoint_weight: float = 0.5, lost_after_s: float = 1.0,
                 forget_after_s: float = 120.0, reid_max_distance: float = 0.1, reid_min_poses: int = 3):
        if not 0.0 < max_cost <= 1.0:
            raise ValueError(f"max_cost must be in (0, 1], got {max_cost}")
        if not 0.0 <= keypoint_weight <= 1.0:
            raise ValueError(f"keypoint_weight must be in [0, 1], got {keypoint_weight}")
        if not 0.0 < lost_after_s <= forget_after_s:
            raise ValueError("expected 0 < lost_after_s <= forget_after_s")
        self.max_cost = max_cost
        self.keypoint_weight = keypoint_weight
        self.lost_after_s = lost_after_s
        self.forget_after_s = forget_after_s
        self.reid_max_distance = reid_max_distance
        self.reid_min_poses = reid_min_poses
        self.tracks: dict[int, Track] = {}
        self.reidentified = 0
        """How many times a lost track's number was given back."""
        self._next = 1

    def reset(self) -> None:
        """Forget every track (a new, unrelated video); numbers keep counting."""
        self.tracks.clear()

    def active(self, now: float) -> list[Track]:
        """Tracks seen within ``lost_after_s`` of ``now``."""
        return [t for t in self.tracks.values() if now - t.last_seen <= self.lost_after_s]

    def update(self, detections: Sequence[PersonDetection], now: float) -> list[PersonDetection]:
        """Give each detection its ``track`` number (in place); returns them."""
        now = float(now)
        for number in [n for n, t in self.tracks.items() if now - t.last_seen > self.forget_after_s]:
            del self.tracks[number]
        if not detections:
            return list(detections)
        boxes = np.array([d.box for d in detections], dtype=float)
        logs = log_adrs(detections)
        recent = [t for t in self.tracks.values() if now - t.last_seen <= self.lost_after_s]
        assigned: dict[int, Track] = {}
        if recent:
            cost = self._cost(recent, detections, boxes, now)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols):
                if cost[r, c] <= self.max_cost:
                    assigned[c] = recent[r]
        taken = {t.number for t in assigned.values()}
        lost = [t for t in self.tracks.values() if t.number not in taken and t not in recent
                and t.adr_count >= self.reid_min_poses]
        for i in range(len(detections)):
            if i in assigned:
                continue
            track = self._reidentify(logs[i], [t for t in lost if t.number not in taken])
            if track is not None:
                self.reidentified += 1
            else:
                track = Track(self._next, boxes[i], detections[i].keypoints, now, hits=0)
                self.tracks[track.number] = track
                self._next += 1
            assigned[i] = track
            taken.add(track.number)
        for i, track in assigned.items():
            self._observe(track, detections[i], boxes[i], logs[i], now)
            detections[i].track = track.number
        return list(detections)

    # -- internals
    def _cost(self, tracks: list[Track], detections, boxes: np.ndarray, now: float) -> np.ndarray:
        predicted = np.stack([t.predicted_box(now) for t in tracks])
        iou_cost = 1.0 - box_iou(predicted, boxes)
        kp_cost = np.ones_like(iou_cost)
        for r, track in enumerate(tracks):  # a few people: tracks x detections keypoint sets
            if track.keypoints is None:
                continue
            shift = track.velocity * max(0.0, now - track.last_seen)
            size = max(track.box[2] - track.box[0], track.box[3] - track.box[1], 1.0)
            for c, det in enumerate(detections):
                if det.keypoints is None:
                    continue
                a, b = track.keypoints[:, :2] + shift, det.keypoints[:, :2]
                both = np.isfinite(a[:, 0]) & np.isfinite(b[:, 0])
                if both.sum() >= 3:
                    kp_cost[r, c] = min(1.0, float(np.linalg.norm(a[both] - b[both], axis=1).mean()) / (0.5 * size))
        w = self.keypoint_weight
        cost = (1.0 - w) * iou_cost + w * kp_cost
        # The backend followed this person from the track's last detection
        # (its landmark network read them in the region their last pose
        # gave): the same person, however much a box cut by the frame's edge
        # jumps.
        followed = np.array([[t.followed is not None and d.extras.get("followed") == t.followed
                              for d in detections] for t in tracks], bool)
        return np.where(followed, 0.0, cost)

    def _reidentify(self, log_adr: np.ndarray, lost: list[Track]) -> Track | None:
        if not lost or not np.isfinite(log_adr).all():
            return None
        distances = [float(np.mean(np.abs(t.adr_mean - log_adr))) for t in lost]
        best = int(np.argmin(distances))
        return lost[best] if distances[best] < self.reid_max_distance else None

    @staticmethod
    def _observe(track: Track, detection: PersonDetection, box: np.ndarray, log_adr: np.ndarray,
                 now: float) -> None:
        dt = now - track.last_seen
        if track.hits > 0 and 0.0 < dt <= 1.0:
            centre_shift = 0.5 * ((box[:2] + box[2:]) - (track.box[:2] + track.box[2:]))
            track.velocity = 0.5 * track.velocity + 0.5 * centre_shift / dt
        elif dt > 1.0:
            track.velocity = np.zeros(2)
        track.box = box
        track.followed = detection.extras.get("followed")
        track.keypoints = None if detection.keypoints is None else np.asarray(detection.keypoints, float)
        track.last_seen = now
        track.hits += 1
        if np.isfinite(log_adr).all():
            track.adr_sum = log_adr.copy() if track.adr_sum is None else track.adr_sum + log_adr
            track.adr_count += 1
