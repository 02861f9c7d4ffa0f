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
            switches to another diver.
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
        self.exclusions_: list[float] = [float(b) for b in np.asarray(
            self.excluded_bearings, dtype=float).reshape(-1)]

    def exclude(self, world_bearing: float | None = None) -> None:
        """Ignore divers around ``world_bearing`` from now on.

        Without an argument the current track's world bearing is excluded and
        the track dropped: the mission is done with that diver.
        """
        if world_bearing is None:
            if self.estimate_ is None:
                return
            world_bearing = self.estimate_.world_bearing
            self.estimate_ = None
        self.exclusions_.append(float(wrap_angle(world_bearing)))

    def clear_exclusions(self) -> None:
        """Forget every excluded bearing, including ``excluded_bearings``."""
        self.exclusions_ = []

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

    @staticmethod
    def _range(length: np.ndarray | float, angle: np.ndarray) -> np.ndarray:
        """Range of a segment ``length`` long, perpendicular to the line of
        sight, seen under ``angle`` (NaN where the angle is not positive).
        Call under ``np.errstate(divide="ignore", invalid="ignore")``."""
        return np.where(angle > 0, length / (2.0 * np.tan(angle / 2.0)), np.nan)

    def measure(self, detections: Sequence[PersonDetection]) -> DRPMeasurements:
        """Distance, bearing and elevation of every detection (vectorised).

        Runs for every camera frame on one or a few detections, so it works
        on a handful of ``(M, k)`` component arrays (numpy's per-call cost,
        not the arithmetic, is what a frame pays).
        """
        m = len(detections)
        if m == 0:
            empty = np.zeros(0)
            return DRPMeasurements(empty, empty, empty, np.zeros(0, bool), np.zeros(0, bool))
        boxes = np.array([d.box for d in detections], dtype=float).reshape(m, 4)
        scores = np.array([d.score for d in detections], dtype=float)
        torso = np.full((m, 4, 3), np.nan)
        for i, d in enumerate(detections):
            kps = d.keypoints
            if kps is not None:
                if not (isinstance(kps, np.ndarray) and kps.dtype == np.float64
                        and kps.shape == (17, 3)):
                    kps = np.asarray(kps, dtype=float).reshape(17, 3)
                torso[i] = kps[_TORSO]
        x0, y0, x1, y1 = boxes.T
        with np.errstate(invalid="ignore", divide="ignore"):
            kp_score = torso[..., 2]
            seen = np.isfinite(torso[..., 0]) & np.isfinite(torso[..., 1]) & (
                np.where(np.isnan(kp_score), 0.0, kp_score) >= self.min_keypoint_score)  # (M, 4)
            u = np.where(seen, torso[..., 0], 0.0)
            v = np.where(seen, torso[..., 1], 0.0)
            # Aim point: the torso centre (mean of the seen shoulders and hips),
            # else the box point where an upright torso centre sits.
            n_seen = seen.sum(axis=1)
            any_seen = n_seen > 0
            centre_u = (x0 + x1) / 2
            aim_u = np.where(any_seen, u.sum(axis=1) / n_seen, centre_u)
            aim_v = np.where(any_seen, v.sum(axis=1) / n_seen, y0 + BBOX_AIM_FRACTION * (y1 - y0))
            # Pixel columns: segment starts (shoulder, left shoulder, right
            # shoulder, box top), segment ends (right shoulder, left hip,
            # right hip, box bottom), the aim point, the shoulders' midpoint.
            px = np.empty((m, 10))
            py = np.empty((m, 10))
            px[:, 0:3], py[:, 0:3] = u[:, [0, 0, 1]], v[:, [0, 0, 1]]
            px[:, 4:7], py[:, 4:7] = u[:, [1, 2, 3]], v[:, [1, 2, 3]]
            px[:, 3] = px[:, 7] = centre_u
            py[:, 3], py[:, 7] = y0, y1
            px[:, 8], py[:, 8] = aim_u, aim_v
            px[:, 9], py[:, 9] = (u[:, 0] + u[:, 1]) / 2, (v[:, 0] + v[:, 1]) / 2

            # Unit camera rays (x right, y down, z forward).
            rx = (px - self.cx) / self.fx
            ry = (py - self.cy) / self.fy
            norm = np.sqrt(rx * rx + ry * ry + 1.0)
            rx /= norm
            ry /= norm
            rz = 1.0 / norm
            # Angle each segment subtends: atan2(|a × b|, a · b).
            ax, ay, az, bx, by, bz = rx[:, :4], ry[:, :4], rz[:, :4], rx[:, 4:8], ry[:, 4:8], rz[:, 4:8]
            cx_, cy_, cz_ = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
            angle = np.arctan2(np.sqrt(cx_ * cx_ + cy_ * cy_ + cz_ * cz_), ax * bx + ay * by + az * bz)
            big = np.hypot(px[:, :4] - px[:, 4:8], py[:, :4] - py[:, 4:8]) >= self.pose_min_px

            # Aim point and shoulder midpoint as (forward, right, down) on the
            # vehicle: the camera's mounting pitch rotates the rays.
            sp, cp = math.sin(self.mount_pitch_rad), math.cos(self.mount_pitch_rad)
            forward = sp * ry[:, 8:] + cp * rz[:, 8:]
            right = rx[:, 8:]
            down = cp * ry[:, 8:] - sp * rz[:, 8:]
            bearing = np.arctan2(right[:, 0], forward[:, 0])
            elevation = np.arctan2(-down[:, 0], np.hypot(forward[:, 0], right[:, 0]))
            cos_elev = np.cos(elevation)

            # Pose cue 1: shoulder width (horizontal, facing the camera). That
            # gives the range to the shoulders' midpoint; the torso centre sits
            # half a torso below it (upright diver), which matters at close range.
            d_shoulder = self._range(self.shoulder_width_prior_m, angle[:, 0])
            mid_f, mid_r = d_shoulder * forward[:, 1], d_shoulder * right[:, 1]
            mid_d = d_shoulder * down[:, 1] + self.torso_length_prior_m / 2
            d_shoulder = np.where(seen[:, 0] & seen[:, 1] & big[:, 0],
                                  np.sqrt(mid_f * mid_f + mid_r * mid_r + mid_d * mid_d), np.nan)

            # Pose cue 2: torso length (upright), per side; one side is enough.
            side_ok = seen[:, :2] & seen[:, 2:] & big[:, 1:3]
            torso_angle = np.where(side_ok, angle[:, 1:3], 0.0).sum(axis=1) / side_ok.sum(axis=1)
            d_torso = np.where(side_ok[:, 0] | side_ok[:, 1],
                               self._range(self.torso_length_prior_m * cos_elev, torso_angle), np.nan)

            nearer = np.fmin(d_shoulder, d_torso)
            agree = np.abs(d_shoulder - d_torso) <= self.foreshortening_tolerance * nearer
            # NaN on either side fails `agree`: the finite one (fmin) is kept.
            d_pose = np.where(agree, (d_shoulder + d_torso) / 2, nearer)

            # Box cue: box height against the visible body height (upright).
            d_box = self._range(self.person_height_prior_m * cos_elev, angle[:, 3])

        from_pose = np.isfinite(d_pose)
        distance = np.where(from_pose, d_pose, d_box)
        usable = (np.isfinite(distance) & np.isfinite(bearing) & np.isfinite(elevation)
                  & (scores >= self.min_detection_score))
        return DRPMeasurements(distance, bearing, elevation, from_pose, usable)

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
        current = self.latest(now)
        if current is None:
            self.estimate_ = None
        elif detections and max(float(d.timestamp) for d in detections) < current.timestamp:
            return current                      # an older frame than the estimate: ignore it
        meas = self.measure(detections)
        candidates = meas.usable.copy()
        world_bearing = wrap_angle(meas.bearing + yaw)
        if self.exclusions_ and candidates.any():
            gap = np.abs(wrap_angle(world_bearing[:, None] - np.array(self.exclusions_)[None]))
            candidates &= ~np.any(gap <= self.exclusion_half_width_rad, axis=1)
        if not candidates.any():
            return self.latest(now)

        if current is not None:
            # Continue the track with the detection closest to it, within gates.
            bearing_cost = np.abs(wrap_angle(world_bearing - current.world_bearing)) \
                / self.track_gate_bearing_rad
            with np.errstate(divide="ignore", invalid="ignore"):
                distance_cost = np.abs(np.log(meas.distance / current.distance)) \
                    / math.log1p(self.track_gate_distance_ratio)
            cost = np.where(candidates & (bearing_cost <= 1) & (distance_cost <= 1),
                            bearing_cost + distance_cost, np.inf)
            if not np.isfinite(cost).any():
                return self.latest(now)   # the tracked diver is not in this frame
            chosen = int(np.argmin(cost))
        else:
            # New track: the nearest diver.
            chosen = int(np.argmin(np.where(candidates, meas.distance, np.inf)))
            self.track_ += 1

        det = detections[chosen]
        stamp = float(det.timestamp)
        distance = float(meas.distance[chosen])
        elevation = float(meas.elevation[chosen])
        wb = float(world_bearing[chosen])
        if current is not None and self.smoothing > 0:
            # Weight of the new measurement for the time elapsed (rate-independent).
            gain = 1.0 - math.exp(-max(stamp - current.timestamp, 0.0) / self.smoothing)
            distance = current.distance + gain * (distance - current.distance)
            elevation = current.elevation + gain * (elevation - current.elevation)
            wb = float(wrap_angle(current.world_bearing
                                  + gain * wrap_angle(wb - current.world_bearing)))
        source = "pose" if meas.from_pose[chosen] else "bbox"
        self.estimate_ = DRP(distance, float(wrap_angle(wb - yaw)), elevation, source, stamp, 0.0,
                             self.track_, wb, det)
        return self.latest(now)
