"""Diver-relative position (DRP): distance, bearing and elevation of one diver.

The estimator runs in the background of a mission (paper §III-C, after
ADROC): every camera frame's detections go to :meth:`DRPEstimator.update`,
and the controller reads :meth:`DRPEstimator.latest`, which goes stale (None)
once the diver has not been seen for ``stale_after_s``.

Geometry (pinhole, no distortion). A pixel ``(u, v)`` is the camera ray
``((u - cx) / fx, (v - cy) / fy, 1)`` (x right, y down, z forward); the
camera's mounting pitch rotates it into the vehicle-aligned frame
(forward, right, down). Then

- bearing = ``atan2(right, forward)``, positive to the right;
- elevation = ``atan2(-down, hypot(forward, right))``, positive up;
- a body segment of known length ``L`` seen under the angle ``θ`` between the
  rays of its two ends lies at range ``d = L' / (2 tan(θ / 2))``, where
  ``L'`` is the part of ``L`` perpendicular to the line of sight: ``L`` for
  the shoulders of a diver facing the camera, ``L cos(elevation)`` for an
  upright (vertical) segment such as the torso or the whole body.

Two regimes, as in the paper: at close range the pose gives the distance
(shoulder width and torso length against anthropometric priors; either alone
is enough, so a missing shoulder does not lose the estimate); at long range,
or when a detection carries no usable keypoints, the bounding-box height
against the visible body height does (a box cut by the image's top or
bottom edge is shorter than the body, so its distance reads long; close
enough for that, the pose takes over).

``distance`` is the range from the camera to the diver's torso centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .errors import InputError
from .keypoints import KP
from .pose.base import PersonDetection

# Anthropometric priors: means over all 6,068 ANSUR II subjects (Gordon et al.
# 2014; perception/data/ansur2_subset.csv) of what a pose estimator sees on a
# diver in gear, computed with the keypoint generator's own joint-centre model
# (perception.body: JointCentreModel, PostureParams gear offsets, standing at
# rest). tests/perception/test_drp.py recomputes them from that model, so the
# two cannot drift apart.
#: Shoulder keypoint width (m): 0.86 × biacromial breadth (399 mm mean) =
#: 343 mm between the glenohumeral centres, plus 2 × 20 mm where an estimator
#: puts the shoulders on a BCD harness (SD over people 26 mm).
SHOULDER_WIDTH_PRIOR_M = 0.383
#: Shoulder-to-hip keypoint distance along one side of the torso (m; SD 39 mm).
TORSO_LENGTH_PRIOR_M = 0.503
#: Visible body height a person box spans for an upright diver (m): stature
#: (1714 mm mean, SD 90 mm), the box running from the top of the head to the
#: soles of the feet.
PERSON_HEIGHT_PRIOR_M = 1.714
#: Where the torso centre (mean of the shoulder and hip keypoints) sits in an
#: upright person's box, as a fraction of the box height from its top.
BBOX_AIM_FRACTION = 0.342

SOURCES = ("pose", "bbox")

_LS, _RS, _LH, _RH = KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]
_TORSO = np.array([_LS, _RS, _LH, _RH])


@dataclass(frozen=True)
class DRP:
    """Where the tracked diver is, relative to the vehicle's camera.

    Attributes:
        distance: range from the camera to the diver's torso centre, metres.
        bearing: horizontal angle from the vehicle's forward axis, radians,
            positive to the right.
        elevation: vertical angle above the vehicle's horizontal plane,
            radians, positive up.
        source: ``'pose'`` (keypoint geometry) or ``'bbox'`` (box height).
        timestamp: clock time of the frame the estimate comes from.
        age: ``now - timestamp`` when it was read.
        track: number of the diver track; it changes when the estimator
            switches to another diver. Detections tracked by
            :class:`perception.tracking.PersonTracker` give theirs (a diver
            re-identified after leaving the view keeps the number).
        world_bearing: ``vehicle_yaw + bearing`` at the time of the frame
            (equal to ``bearing`` when no yaw was given), radians in (-π, π].
        detection: the detection the estimate was last updated from.
    """

    distance: float
    bearing: float
    elevation: float
    source: str
    timestamp: float
    age: float
    track: int
    world_bearing: float
    detection: PersonDetection | None = None

    def offset(self) -> np.ndarray:
        """``(forward, right, down)`` metres from the camera to the diver."""
        horizontal = self.distance * math.cos(self.elevation)
        return np.array([horizontal * math.cos(self.bearing),
                         horizontal * math.sin(self.bearing),
                         -self.distance * math.sin(self.elevation)])


@dataclass(frozen=True)
class DRPMeasurements:
    """Per-detection estimates of one frame, aligned with its detection list.

    Attributes:
        distance, bearing, elevation: ``(M,)`` float (NaN where not usable).
        from_pose: ``(M,)`` bool, True where the pose gave the distance.
        usable: ``(M,)`` bool, a finite estimate from a confident detection.
    """

    distance: np.ndarray
    bearing: np.ndarray
    elevation: np.ndarray
    from_pose: np.ndarray
    usable: np.ndarray


def wrap_angle(angle):
    """Angle(s) wrapped to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2 * np.pi)


def _wrap_scalar(angle: float) -> float:
    """:func:`wrap_angle` of one float in plain float arithmetic (Python's ``%``
    is numpy's ``mod``, bit for bit), for the per-frame scalar updates."""
    return math.pi - (math.pi - angle) % (2 * math.pi)


class DRPEstimator:
    """Tracks one diver and estimates its distance, bearing and elevation.

    ``__init__`` only stores parameters; state lives in attributes ending in
    ``_`` and is cleared by :meth:`reset`.

    Args:
        fx, fy, cx, cy: pinhole intrinsics in pixels.
        width, height: image size in pixels.
        shoulder_width_prior_m: mean shoulder keypoint width (m).
        person_height_prior_m: visible body height a box spans (m).
        torso_length_prior_m: mean shoulder-to-hip keypoint distance (m).
        stale_after_s: :meth:`latest` returns None once the last estimate is
            older than this (seconds).
        smoothing: time constant (s) of the exponential smoothing of
            successive estimates of the same track; 0 disables it.
        mount_pitch_rad: camera pitch on the vehicle, positive up; turns
            camera angles into vehicle-frame bearing and elevation.
        min_detection_score: detections below this confidence are ignored.
        min_keypoint_score: keypoints below this score count as missing.
        pose_min_px: the pose gives the distance only when its shoulder width
            or torso length spans at least this many pixels; below, the box.
        foreshortening_tolerance: shoulder and torso estimates within this
            relative difference are averaged; beyond it the nearer one wins
            (the other cue is foreshortened: a turned diver narrows the
            shoulders, a leaning one shortens the torso).
        track_gate_bearing_rad: a detection continues the current track when
            its world bearing is within this of the track's...
        track_gate_distance_ratio: ...and its distance within this relative
            change of the track's.
        excluded_bearings: world bearings (rad; vehicle-relative when no yaw
            is passed to :meth:`update`) whose divers are ignored, e.g. divers
            already checked.
        exclusion_half_width_rad: half-width of each excluded sector.
    """

    def __init__(self, fx: float, fy: float, cx: float, cy: float, width: int, height: int, *,
                 shoulder_width_prior_m: float = SHOULDER_WIDTH_PRIOR_M,
                 person_height_prior_m: float = PERSON_HEIGHT_PRIOR_M,
                 torso_length_prior_m: float = TORSO_LENGTH_PRIOR_M,
                 stale_after_s: float = 1.0,
                 smoothing: float = 0.2,
                 mount_pitch_rad: float = 0.0,
                 min_detection_score: float = 0.3,
                 min_keypoint_score: float = 0.3,
                 pose_min_px: float = 20.0,
                 foreshortening_tolerance: float = 0.1,
                 track_gate_bearing_rad: float = 0.35,
                 track_gate_distance_ratio: float = 0.5,
                 excluded_bearings: Sequence[float] = (),
                 exclusion_half_width_rad: float = 0.35):
        self.fx, self.fy, self.cx, self.cy = fx, fy, cx, cy
        self.width, self.height = width, height
        self.shoulder_width_prior_m = shoulder_width_prior_m
        self.person_height_prior_m = person_height_prior_m
        self.torso_length_prior_m = torso_length_prior_m
        self.stale_after_s = stale_after_s
        self.smoothing = smoothing
        self.mount_pitch_rad = mount_pitch_rad
        self.min_detection_score = min_detection_score
        self.min_keypoint_score = min_keypoint_score
        self.pose_min_px = pose_min_px
        self.foreshortening_tolerance = foreshortening_tolerance
        self.track_gate_bearing_rad = track_gate_bearing_rad
        self.track_gate_distance_ratio = track_gate_distance_ratio
        self.excluded_bearings = excluded_bearings
        self.exclusion_half_width_rad = exclusion_half_width_rad
        self._check_params()
        self.reset()

    @classmethod
    def from_camera(cls, camera, **params) -> "DRPEstimator":
        """Build from any object with ``fx, fy, cx, cy, width, height``
        attributes (e.g. :class:`perception.camera.PinholeCamera`)."""
        return cls(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height,
                   **params)

    def _check_params(self) -> None:
        positive = ("fx", "fy", "width", "height", "shoulder_width_prior_m",
                    "person_height_prior_m", "torso_length_prior_m", "stale_after_s",
                    "track_gate_bearing_rad", "track_gate_distance_ratio")
        non_negative = ("smoothing", "pose_min_px", "foreshortening_tolerance",
                        "exclusion_half_width_rad", "min_detection_score", "min_keypoint_score")
        for name in positive + non_negative + ("cx", "cy", "mount_pitch_rad"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
                raise InputError(f"must be a finite number, got {value!r}", f"DRPEstimator.{name}")
        for name in positive:
            if getattr(self, name) <= 0:
                raise InputError(f"must be > 0, got {getattr(self, name)!r}", f"DRPEstimator.{name}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise InputError(f"must be >= 0, got {getattr(self, name)!r}", f"DRPEstimator.{name}")
        try:
            bearings = np.asarray(self.excluded_bearings, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            bearings = np.array([np.nan])
        if not np.all(np.isfinite(bearings)):
            raise InputError(f"must be a list of angles in radians, got {self.excluded_bearings!r}",
                             "DRPEstimator.excluded_bearings")

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the track and its history (exclusions are kept)."""
        self.track_: int = 0
        self.estimate_: DRP | None = None
        self.tracks_: dict[int, DRP] = {}
        self.excluded_tracks_: set[int] = set()
        self.exclusions_: list[float] = [float(b) for b in np.asarray(
            self.excluded_bearings, dtype=float).reshape(-1)]

    def exclude(self, world_bearing: float | None = None) -> None:
        """Ignore divers around ``world_bearing`` from now on.

        Without an argument the current track's world bearing is excluded and
        the track dropped: the mission is done with that diver (and, when the
        detections are tracked, with its track number wherever it goes).
        """
        if world_bearing is None:
            if self.estimate_ is None:
                return
            world_bearing = self.estimate_.world_bearing
            if self.estimate_.detection is not None and self.estimate_.detection.track is not None:
                self.excluded_tracks_.add(self.estimate_.detection.track)
            self.estimate_ = None
        self.exclusions_.append(float(wrap_angle(world_bearing)))

    def clear_exclusions(self) -> None:
        """Forget every excluded bearing, including ``excluded_bearings``, and excluded track."""
        self.exclusions_ = []
        self.excluded_tracks_ = set()

    def tracks(self, now: float) -> list[DRP]:
        """Every tracked person's latest position (not stale), by track
        number: the followed diver's smoothed estimate, the others' last
        measurement. Needs tracked detections (``PersonDetection.track``)."""
        out = []
        followed = self.latest(now)
        for number, est in sorted(self.tracks_.items()):
            if followed is not None and number == followed.track:
                out.append(followed)
                continue
            age = float(now) - est.timestamp
            if age <= self.stale_after_s:
                out.append(DRP(est.distance, est.bearing, est.elevation, est.source, est.timestamp,
                               max(age, 0.0), est.track, est.world_bearing, est.detection))
        return out

    def latest(self, now: float) -> DRP | None:
        """The current estimate with its age, or None when there is none or
        it is older than ``stale_after_s``."""
        est = self.estimate_
        if est is None:
            return None
        age = float(now) - est.timestamp
        if age > self.stale_after_s:
            return None
        return DRP(est.distance, est.bearing, est.elevation, est.source, est.timestamp,
                   max(age, 0.0), est.track, est.world_bearing, est.detection)

    # ------------------------------------------------------------- measuring

    def measure(self, detections: Sequence[PersonDetection]) -> DRPMeasurements:
        """Distance, bearing and elevation of every detection.

        A frame holds one or a few detections and each needs a few dozen
        scalar operations, so they are done in plain float arithmetic, one
        detection at a time: numpy's per-call overhead on arrays of 1–3
        elements cost ~15× more than the arithmetic itself.
        """
        rows = [self._measure_one(d) for d in detections]
        if not rows:
            empty = np.zeros(0)
            return DRPMeasurements(empty, empty, empty, np.zeros(0, bool), np.zeros(0, bool))
        distance, bearing, elevation, from_pose, usable = zip(*rows)
        return DRPMeasurements(np.array(distance, dtype=float), np.array(bearing, dtype=float),
                               np.array(elevation, dtype=float), np.array(from_pose, dtype=bool),
                               np.array(usable, dtype=bool))

    def _ray(self, u: float, v: float) -> tuple[float, float, float]:
        """Unit camera ray (x right, y down, z forward) of the pixel ``(u, v)``."""
        x, y = (u - self.cx) / self.fx, (v - self.cy) / self.fy
        norm = math.sqrt(x * x + y * y + 1.0)
        return x / norm, y / norm, 1.0 / norm

    @staticmethod
    def _angle(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
        """Angle between two rays: ``atan2(|a × b|, a · b)`` (accurate when small)."""
        cx, cy, cz = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
        return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz),
                          a[0] * b[0] + a[1] * b[1] + a[2] * b[2])

    @staticmethod
    def _range(length: float, angle: float) -> float:
        """Range of a segment ``length`` long, perpendicular to the line of
        sight, seen under ``angle`` (NaN where the angle is not positive)."""
        return length / (2.0 * math.tan(angle / 2.0)) if angle > 0 else math.nan

    def _measure_one(self, detection: PersonDetection) -> tuple[float, float, float, bool, bool]:
        """``(distance, bearing, elevation, from_pose, usable)`` of one detection."""
        x0, y0, x1, y1 = (float(b) for b in np.asarray(detection.box, dtype=float).reshape(4))
        # Shoulders and hips (left, right, left, right): pixel and whether seen.
        u, v, seen = [0.0] * 4, [0.0] * 4, [False] * 4
        kps = detection.keypoints
        if kps is not None:
            if not (isinstance(kps, np.ndarray) and kps.dtype == np.float64 and kps.shape == (17, 3)):
                kps = np.asarray(kps, dtype=float).reshape(17, 3)
            for j, (x, y, score) in enumerate(kps[_TORSO].tolist()):
                if math.isfinite(x) and math.isfinite(y) and \
                        (0.0 if math.isnan(score) else score) >= self.min_keypoint_score:
                    u[j], v[j], seen[j] = x, y, True
        # Aim point: the torso centre (mean of the seen shoulders and hips),
        # else the box point where an upright torso centre sits.
        n_seen = sum(seen)
        centre_u = (x0 + x1) / 2
        if n_seen:
            aim = self._ray(sum(u) / n_seen, sum(v) / n_seen)
        else:
            aim = self._ray(centre_u, y0 + BBOX_AIM_FRACTION * (y1 - y0))
        rays = [self._ray(u[j], v[j]) for j in range(4)]
        ls, rs, lh, rh = rays

        # Aim point as (forward, right, down) on the vehicle: the camera's
        # mounting pitch rotates the ray.
        sp, cp = math.sin(self.mount_pitch_rad), math.cos(self.mount_pitch_rad)
        forward, right, down = sp * aim[1] + cp * aim[2], aim[0], cp * aim[1] - sp * aim[2]
        bearing = math.atan2(right, forward)
        elevation = math.atan2(-down, math.hypot(forward, right))
        cos_elev = math.cos(elevation)
        min_px = self.pose_min_px

        # Pose cue 1: shoulder width (horizontal, facing the camera). That
        # gives the range to the shoulders' midpoint; the torso centre sits
        # half a torso below it (upright diver), which matters at close range.
        d_shoulder = math.nan
        if seen[0] and seen[1] and math.hypot(u[0] - u[1], v[0] - v[1]) >= min_px:
            d_mid = self._range(self.shoulder_width_prior_m, self._angle(ls, rs))
            mid = self._ray((u[0] + u[1]) / 2, (v[0] + v[1]) / 2)
            mid_f = d_mid * (sp * mid[1] + cp * mid[2])
            mid_r = d_mid * mid[0]
            mid_d = d_mid * (cp * mid[1] - sp * mid[2]) + self.torso_length_prior_m / 2
            d_shoulder = math.sqrt(mid_f * mid_f + mid_r * mid_r + mid_d * mid_d)

        # Pose cue 2: torso length (upright), per side; one side is enough.
        sides = [self._angle(top, bottom) for top, bottom, a, b in ((ls, lh, 0, 2), (rs, rh, 1, 3))
                 if seen[a] and seen[b] and math.hypot(u[a] - u[b], v[a] - v[b]) >= min_px]
        d_torso = (self._range(self.torso_length_prior_m * cos_elev, sum(sides) / len(sides))
                   if sides else math.nan)

        finite_s, finite_t = math.isfinite(d_shoulder), math.isfinite(d_torso)
        if finite_s and finite_t:
            nearer = min(d_shoulder, d_torso)
            agree = abs(d_shoulder - d_torso) <= self.foreshortening_tolerance * nearer
            d_pose = (d_shoulder + d_torso) / 2 if agree else nearer
        else:
            d_pose = d_shoulder if finite_s else d_torso

        # Box cue: box height against the visible body height (upright).
        from_pose = math.isfinite(d_pose)
        if from_pose:
            distance = d_pose
        else:
            box_angle = self._angle(self._ray(centre_u, y0), self._ray(centre_u, y1))
            distance = self._range(self.person_height_prior_m * cos_elev, box_angle)
        usable = (math.isfinite(distance) and math.isfinite(bearing) and math.isfinite(elevation)
                  and float(detection.score) >= self.min_detection_score)
        return distance, bearing, elevation, from_pose, usable

    # -------------------------------------------------------------- tracking

    def update(self, detections: Sequence[PersonDetection], now: float,
               vehicle_yaw: float | None = None) -> DRP | None:
        """Take one frame's detections; return :meth:`latest` after it.

        Args:
            detections: every person detection of the frame (may be empty).
            now: clock time of the call.
            vehicle_yaw: the vehicle's heading (rad) when the frame was taken;
                lets the track and the excluded bearings stay put in the world
                while the vehicle turns. Omit it to work in vehicle angles.
        """
        yaw = 0.0 if vehicle_yaw is None else float(vehicle_yaw)
        current = self.estimate_
        if current is not None and float(now) - current.timestamp > self.stale_after_s:
            current = self.estimate_ = None
        if current is not None and detections and \
                max(float(d.timestamp) for d in detections) < current.timestamp:
            return self.latest(now)             # an older frame than the estimate: ignore it
        # One frame's few detections: plain float arithmetic (see measure()).
        rows = [self._measure_one(d) for d in detections]
        world_bearing = [_wrap_scalar(row[1] + yaw) for row in rows]
        half_width = self.exclusion_half_width_rad
        candidates = [i for i, row in enumerate(rows) if row[4] and not any(
            abs(_wrap_scalar(world_bearing[i] - e)) <= half_width for e in self.exclusions_)
            and detections[i].track not in self.excluded_tracks_]
        self.tracks_ = {k: v for k, v in self.tracks_.items() if now - v.timestamp <= self.stale_after_s}
        for i in candidates:  # every tracked person, for tracks()
            number = detections[i].track
            if number is not None:
                distance, _, elevation, from_pose, _ = rows[i]
                self.tracks_[number] = DRP(distance, _wrap_scalar(world_bearing[i] - yaw), elevation,
                                           "pose" if from_pose else "bbox", float(detections[i].timestamp),
                                           0.0, number, world_bearing[i], detections[i])
        if not candidates:
            return self.latest(now)

        followed = current.detection.track if current is not None and current.detection is not None else None
        if followed is not None:
            # The tracker says who is who: follow the same track number, or nobody.
            same = [i for i in candidates if detections[i].track == followed]
            if not same:
                return self.latest(now)
            chosen = same[0]
        elif current is not None:
            # Continue the track with the detection closest to it, within gates.
            gate_log = math.log1p(self.track_gate_distance_ratio)
            best = None
            for i in candidates:
                bearing_cost = abs(_wrap_scalar(world_bearing[i] - current.world_bearing)) \
                    / self.track_gate_bearing_rad
                ratio = rows[i][0] / current.distance
                distance_cost = abs(math.log(ratio)) / gate_log if ratio > 0 else math.inf
                cost = bearing_cost + distance_cost
                if bearing_cost <= 1 and distance_cost <= 1 and (best is None or cost < best[0]):
                    best = (cost, i)
            if best is None:
                return self.latest(now)   # the tracked diver is not in this frame
            chosen = best[1]
        else:
            # New track: the nearest diver.
            chosen = min(candidates, key=lambda i: rows[i][0])
            self.track_ += 1
        number = detections[chosen].track if detections[chosen].track is not None else self.track_

        det = detections[chosen]
        stamp = float(det.timestamp)
        distance, _, elevation, from_pose, _ = rows[chosen]
        wb = world_bearing[chosen]
        if current is not None and self.smoothing > 0:
            # Weight of the new measurement for the time elapsed (rate-independent).
            gain = 1.0 - math.exp(-max(stamp - current.timestamp, 0.0) / self.smoothing)
            distance = current.distance + gain * (distance - current.distance)
            elevation = current.elevation + gain * (elevation - current.elevation)
            wb = _wrap_scalar(current.world_bearing + gain * _wrap_scalar(wb - current.world_bearing))
        source = "pose" if from_pose else "bbox"
        self.estimate_ = DRP(distance, _wrap_scalar(wb - yaw), elevation, source, stamp, 0.0,
                             number, wb, det)
        return self.latest(now)
