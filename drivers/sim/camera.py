"""The simulated camera on the vehicle and the simulated pose backend.

:class:`SimCamera` looks at a :class:`~drivers.sim.world.World` from a
camera fixed on the vehicle (pinhole, :data:`perception.camera.CAMERA_PRESETS`
``'1080p'`` by default, its mounting position and pitch configurable) and
returns :class:`~perception.pose.base.Frame` objects whose ``scene`` is the
projected ground truth of every diver (:class:`SimScene`) instead of pixels.

:class:`SimPoseBackend` is the :class:`~perception.pose.base.PoseBackend`
for those frames: it reports what a pose estimator would, with the perception
core's estimator error model (:class:`perception.observation.ObservationModel`,
the same one the synthetic training sets use):

- a diver in view, close and large enough, facing the camera well enough:
  17 COCO keypoints with realistic noise and failures; turned sideways, the
  far side of the body is self-occluded and its keypoints go missing;
- too far, too small, too turbid or seen from behind: a person box only
  (``keypoints is None``);
- out of view, behind the camera or beyond the visibility: nothing.

Camera frame: ``x`` right, ``y`` down, ``z`` forward (OpenCV). Vehicle frame:
forward, right, down; a vehicle pose is ``(north, east, down, yaw)`` in NED
(4 DOF: the vehicle stays level).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from perception.camera import CAMERA_PRESETS, PinholeCamera
from perception.drp import DRPEstimator
from perception.errors import InputError
from perception.keypoints import COCO_KEYPOINTS, NUM_KEYPOINTS
from perception.observation import ObservationModel, person_scale_px
from perception.pose.base import Frame, PersonDetection

from .world import World

_LEFT = np.array([n.startswith("left_") for n in COCO_KEYPOINTS])
_RIGHT = np.array([n.startswith("right_") for n in COCO_KEYPOINTS])
_FACE = np.array([n in ("nose", "left_eye", "right_eye") for n in COCO_KEYPOINTS])
#: What a diver's exhaled bubbles hide: the head and the shoulders.
_BUBBLE_HIDES = np.array([n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear",
                                "left_shoulder", "right_shoulder") for n in COCO_KEYPOINTS])


def _clip(value: float, low: float, high: float) -> float:
    """``np.clip`` of one float (NaN stays NaN)."""
    return low if value < low else high if value > high else value


def _divide(a: float, b: float) -> float:
    """``a / b`` of floats as numpy divides (±inf or NaN by zero, no error)."""
    if b != 0.0:
        return a / b
    if a != a or a == 0.0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the vehicle.

    Attributes:
        position: ``(forward, right, down)`` metres from the vehicle's origin
            (a BlueROV2's camera sits ≈ 0.2 m ahead of its centre).
        pitch_rad: tilt of the optical axis, positive up.
    """

    position: tuple[float, float, float] = (0.2, 0.0, 0.0)
    pitch_rad: float = 0.0

    def __post_init__(self):
        pos = np.asarray(self.position, dtype=float).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InputError(f"must be 3 numbers (forward, right, down), got {self.position!r}",
                             "camera mount position")
        if not math.isfinite(float(self.pitch_rad)):
            raise InputError(f"must be a finite angle in radians, got {self.pitch_rad!r}",
                             "camera mount pitch_rad")
        object.__setattr__(self, "position", tuple(float(v) for v in pos))


@dataclass(frozen=True)
class SimScene:
    """Projected ground truth of one frame, arrays aligned with ``labels``.

    Only divers whose body can reach into the camera's view cone are in the
    scene (the others cannot be seen); ``labels`` says which.

    Attributes:
        camera: the intrinsics.
        labels: ``(D,)`` diver labels.
        pixels: ``(D, 17, 2)`` true keypoint pixels, NaN where the keypoint
            is outside the image or behind the camera.
        box: ``(D, 4)`` true person box ``x0, y0, x1, y1`` (head top to soles,
            joint extents widened by the body's flesh), not clipped to the
            image; NaN when the diver is not in front of the camera.
        visible_fraction: ``(D,)`` share of the box inside the image.
        in_front: ``(D,)`` every point of the diver is ahead of the camera.
        range_m: ``(D,)`` camera to torso centre, metres.
        depth_m: ``(D,)`` torso centre's depth along the optical axis.
        bearing, elevation: ``(D,)`` true vehicle-frame angles of the torso
            centre from the camera (+ right, + up), radians.
        view_angle: ``(D,)`` direction to the camera seen from the diver,
            radians: 0 the diver faces the camera, ±π/2 side-on (+ the camera
            is on the diver's left), ±π from behind.
        stature_px: ``(D,)`` the diver's height in the image (pixels).
        scale_px: ``(D,)`` OKS person scale (see
            :func:`perception.observation.person_scale_px`).
        vehicle_pose: ``(north, east, down, yaw)`` at capture.
        camera_position: ``(3,)`` NED position of the camera.
        bubbles: ``(D,)`` the diver's exhaled bubbles hide its head and
            shoulders (None: the world has no bubbles).
    """

    camera: PinholeCamera
    labels: tuple[str, ...]
    pixels: np.ndarray
    box: np.ndarray
    visible_fraction: np.ndarray
    in_front: np.ndarray
    range_m: np.ndarray
    depth_m: np.ndarray
    bearing: np.ndarray
    elevation: np.ndarray
    view_angle: np.ndarray
    stature_px: np.ndarray
    scale_px: np.ndarray
    vehicle_pose: tuple[float, float, float, float]
    camera_position: np.ndarray
    bubbles: np.ndarray | None = None


def _vehicle_pose(pose) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in pose)
    except (TypeError, ValueError):
        values = ()
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise InputError(f"is {pose!r} (expected 4 finite numbers: north, east, down, yaw)",
                         "vehicle_pose")
    return values


class SimCamera:
    """A camera fixed on the simulated vehicle, looking at the world.

    Args:
        world: the divers.
        intrinsics: the pinhole camera (default the ``'1080p'`` preset).
        mount: position and pitch on the vehicle.
        rate_hz: frames per second (see :meth:`due`).
        near_clip_m: points closer than this along the optical axis count as
            behind the camera.
        flesh_margin_m: the person box extends this far beyond the outermost
            joint centres on each side (arms and shoulders have flesh).
        max_range_m: divers farther away are left out of the scene (the pose
            backend's visibility is the real limit; this only saves work).
    """

    def __init__(self, world: World, intrinsics: PinholeCamera | None = None, *,
                 mount: CameraMount = CameraMount(), rate_hz: float = 30.0,
                 near_clip_m: float = 0.1, flesh_margin_m: float = 0.06,
                 max_range_m: float = 50.0):
        self.world = world
        self.intrinsics = CAMERA_PRESETS["1080p"] if intrinsics is None else intrinsics
        self.mount = mount
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"must be a positive number of frames per second, got {rate_hz!r}",
                             "camera rate_hz")
        self.rate_hz = float(rate_hz)
        self.near_clip_m = float(near_clip_m)
        self.flesh_margin_m = float(flesh_margin_m)
        self.max_range_m = float(max_range_m)
        # Culling: the view cone's half-angle (image corner) and a radius
        # around the torso centre that holds any body.
        self._half_diagonal = math.atan(math.hypot(self.intrinsics.width / 2 / self.intrinsics.fx,
                                                   self.intrinsics.height / 2 / self.intrinsics.fy))
        self._body_radius = 0.75 * max((d.body.stature for d in world.divers), default=0.0) + 0.5
        self._image_limits = np.array([self.intrinsics.width, self.intrinsics.height] * 2, float)
        # Per-frame constants: image size, focal lengths and principal point
        # as (x, y) pairs.
        self._image_size = self._image_limits[:2].copy()
        self._focal = np.array([self.intrinsics.fx, self.intrinsics.fy], float)
        self._principal = np.array([self.intrinsics.cx, self.intrinsics.cy], float)
        self.frames_captured_ = 0
        self.last_capture_time_: float | None = None

    @property
    def period(self) -> float:
        """Seconds between frames."""
        return 1.0 / self.rate_hz

    def due(self, t: float) -> bool:
        """Whether a frame is due at ``t`` at the camera's rate."""
        last = self.last_capture_time_
        return last is None or t - last >= self.period - 1e-9

    def due_times(self, now: float, max_frames: int | None = None) -> np.ndarray:
        """Frame times on the camera's clock grid (``k / rate_hz``) after the
        last capture, up to ``now``: what a loop ticking slower than the camera
        should capture to keep its rate. Never captured yet: the latest grid
        time only. At most ``max_frames`` (default one second's worth), the
        most recent ones."""
        limit = int(math.ceil(self.rate_hz)) if max_frames is None else int(max_frames)
        newest = math.floor(float(now) * self.rate_hz + 1e-9)
        last = self.last_capture_time_
        oldest = newest if last is None else math.floor(last * self.rate_hz + 1e-9) + 1
        oldest = max(oldest, newest - limit + 1)
        return np.arange(oldest, newest + 1) / self.rate_hz

    def drp_estimator(self, **params) -> DRPEstimator:
        """A :class:`~perception.drp.DRPEstimator` for this camera's
        intrinsics and mounting pitch (``params`` override its defaults)."""
        params.setdefault("mount_pitch_rad", self.mount.pitch_rad)
        return DRPEstimator.from_camera(self.intrinsics, **params)

    def _axes(self, yaw: float) -> np.ndarray:
        """``(3, 3)``: rows are the camera's x (right), y (down), z (forward) in NED."""
        cp, sp = math.cos(self.mount.pitch_rad), math.sin(self.mount.pitch_rad)
        cy, sy = math.cos(yaw), math.sin(yaw)
        return np.array([[-sy, cy, 0.0],                  # right
                         [sp * cy, sp * sy, cp],          # down = forward × right
                         [cp * cy, cp * sy, -sp]])        # forward

    def _empty_scene(self, vehicle_pose, position: np.ndarray) -> SimScene:
        e = np.zeros(0)
        return SimScene(camera=self.intrinsics, labels=(), pixels=np.zeros((0, NUM_KEYPOINTS, 2)),
                        box=np.zeros((0, 4)), visible_fraction=e, in_front=np.zeros(0, bool),
                        range_m=e, depth_m=e, bearing=e, elevation=e, view_angle=e,
                        stature_px=e, scale_px=e, vehicle_pose=vehicle_pose,
                        camera_position=position)

    def scene(self, t: float, vehicle_pose) -> SimScene:
        """The projected ground truth at ``t`` from ``vehicle_pose``.

        Runs for every frame on one to a few divers: the culling and the
        per-diver angles are plain float arithmetic, the projection of the
        20 points of each diver in view is vectorised.
        """
        north, east, down, yaw = pose = _vehicle_pose(vehicle_pose)
        cam = self.intrinsics
        c, s = math.cos(yaw), math.sin(yaw)
        fwd, right, dn = self.mount.position
        cam_n, cam_e, cam_d = north + c * fwd - s * right, east + s * fwd + c * right, down + dn
        position = np.array([cam_n, cam_e, cam_d])
        axes = self._axes(yaw)

        # Cull: only divers whose body can reach into the view cone are projected.
        # The optical axis (forward row of ``axes``) as floats.
        ax_n, ax_e, ax_d = axes[2].tolist()
        centres, _ = self.world.centres(t)
        keep = []
        for i, (cn, ce, cd) in enumerate(centres.tolist()):
            rn, re_, rd = cn - cam_n, ce - cam_e, cd - cam_d
            dist = math.sqrt(rn * rn + re_ * re_ + rd * rd)
            if not (0.0 < dist <= self.max_range_m):
                continue                 # (no direction at all at dist 0)
            along = (rn * ax_n + re_ * ax_e + rd * ax_d) / dist
            off_axis = math.acos(min(max(along, -1.0), 1.0))
            reach = math.asin(min(self._body_radius / dist, 1.0))
            if off_axis <= self._half_diagonal + reach:
                keep.append(i)
        if not keep:
            return self._empty_scene(pose, position)
        state = self.world.state(t, keep)
        in_cam = (state.points - position) @ axes.T                     # (D, 20, 3)
        rel = state.position - position                                 # (D, 3) NED
        depth = rel @ axes[2]                                           # torso centre along the axis
        z = in_cam[..., 2]
        in_front = (z > self.near_clip_m).all(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            # Pinhole projection (as perception.camera.PinholeCamera.project),
            # written out: this runs for every frame.
            inv_z = np.where(in_front[:, None], 1.0 / z, np.nan)[..., None]
            uv = self._focal * in_cam[..., :2] * inv_z + self._principal  # (D, 20, 2)
            extent = np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1).tolist()
            pixels = uv[:, :NUM_KEYPOINTS]           # (a view: after the extent is taken)
            pixels[~((pixels >= 0) & (pixels < self._image_size)).all(axis=-1)] = np.nan
            axis_depth = depth.tolist()             # signed: the margin's sign follows it
            depth = np.where(depth > 0, depth, np.nan)
            scale = person_scale_px(state.stature, depth, cam.fx)

        # Per diver: the box widened by the flesh margin, the share of it in
        # the image, the diver's height in the image.
        width, height = float(cam.width), float(cam.height)
        boxes, visible, stature_px = [], [], []
        for (u0, v0, u1, v1), signed_depth, d, front, stature in zip(
                extent, axis_depth, depth.tolist(), in_front.tolist(), state.stature.tolist()):
            margin = _divide(cam.fx * self.flesh_margin_m, signed_depth)
            x0, x1 = u0 - margin, u1 + margin
            area = (x1 - x0) * (v1 - v0)
            shown = ((_clip(x1, 0.0, width) - _clip(x0, 0.0, width))
                     * (_clip(v1, 0.0, height) - _clip(v0, 0.0, height)))
            boxes.append((x0, v0, x1, v1))
            visible.append(shown / area if front and area > 0 else 0.0)
            stature_px.append(_divide(cam.fy * stature, d))
        box = np.array(boxes)
        visible = np.array(visible)
        stature_px = np.array(stature_px)

        # Vehicle-frame angles of the torso centres, seen from the camera, and
        # the camera seen from each diver in its body frame (x left, z forward).
        # (np.hypot, not math.hypot: the two round differently.)
        parts = []
        for (rn, re_, rd), heading in zip(rel.tolist(), state.heading.tolist()):
            hc, hs = math.cos(heading), math.sin(heading)
            parts.append((rn * c + re_ * s, re_ * c - rn * s, rd,
                          math.atan2(re_ * hc - rn * hs, -(rn * hc + re_ * hs))))
        forward, rightward, rel_down, view = np.array(parts).T
        horizontal = np.hypot(forward, rightward)
        bearing = np.arctan2(rightward, forward)
        elevation = np.arctan2(-rel_down, horizontal)
        range_m = np.hypot(horizontal, rel_down)
        behaviour = getattr(self.world, "behaviour", None)
        bubbles = (self.world.bubbles(t, keep)
                   if behaviour is not None and behaviour.bubble_rate else None)
        return SimScene(camera=cam, labels=state.labels, pixels=pixels, box=box,
                        visible_fraction=visible, in_front=in_front,
                        range_m=range_m, depth_m=depth, bearing=bearing, elevation=elevation,
                        view_angle=view, stature_px=stature_px, scale_px=scale,
                        vehicle_pose=pose, camera_position=position, bubbles=bubbles)

    def capture(self, t: float, vehicle_pose) -> Frame:
        """One frame at time ``t`` from ``vehicle_pose = (north, east, down, yaw)``."""
        scene = self.scene(t, vehicle_pose)
        frame = Frame(timestamp=float(t), width=self.intrinsics.width,
                      height=self.intrinsics.height, image=None, scene=scene,
                      index=self.frames_captured_)
        self.frames_captured_ += 1
        self.last_capture_time_ = float(t)
        return frame


class SimPoseBackend:
    """Pose backend for :class:`SimCamera` frames (``name = 'sim'``).

    Deterministic: a frame's detections depend only on ``seed``, the frame's
    index and timestamp, and its scene.

    Args:
        observation: the estimator error model (noise and failures).
        seed: random seed.
        visibility_m: underwater visibility; divers farther away are not seen.
        min_box_height_px: smaller people are not detected at all.
        min_visible_fraction: share of a person's box that must be in the
            image for a detection.
        min_pose_height_px: people shorter than this in the image give a box
            only (too small for a pose).
        pose_max_range_m: beyond this range turbidity blurs the limbs: box
            only (the paper's pose data were taken at 1–6 m).
        frontal_limit_deg: up to this view angle the pose is frontal; beyond,
            the far side of the body is increasingly self-occluded.
        back_view_deg: from this view angle on (seen from behind) box only.
        occlusion_miss_rate: chance a far-side keypoint is missed at
            ``back_view_deg`` (rising linearly from 0 at ``frontal_limit_deg``).
        min_pose_keypoints: a pose with fewer reported keypoints is dropped
            to a box.
        box_noise: SD of each box edge, as a fraction of the box height.
        reveal_labels: put the true diver label in ``track_id`` and the
            ground truth in ``extras['truth']`` (evaluation and logs only;
            decisions must not use them).
        turbidity: visibility varying with depth and time
            (:class:`drivers.sim.water.Turbidity`); None: ``visibility_m`` always.
        turbidity_noise: extra keypoint noise (OKS units) at the visibility
            range, growing with ``(range / visibility)²``.
        attenuation: detection confidence falls by ``exp(-attenuation ·
            range / visibility)`` (light absorbed and scattered on the way).
        mutual_occlusion: keypoints of a diver that fall on the silhouette of
            a nearer one are not reported.
        occluder_width: the silhouette of a nearer diver, as a share of its
            box width (arms stick out of the torso's outline).
    """

    name = "sim"

    def __init__(self, observation: ObservationModel | None = None, *, seed: int = 0,
                 visibility_m: float = 12.0, min_box_height_px: float = 20.0,
                 min_visible_fraction: float = 0.4, min_pose_height_px: float = 200.0,
                 pose_max_range_m: float = 6.0, frontal_limit_deg: float = 45.0,
                 back_view_deg: float = 110.0, occlusion_miss_rate: float = 0.9,
                 min_pose_keypoints: int = 8, box_noise: float = 0.02,
                 reveal_labels: bool = True, turbidity=None, turbidity_noise: float = 0.0,
                 attenuation: float = 0.0, mutual_occlusion: bool = False,
                 occluder_width: float = 0.6):
        self.observation = ObservationModel() if observation is None else observation
        self.seed = int(seed)
        self.visibility_m = visibility_m
        self.min_box_height_px = min_box_height_px
        self.min_visible_fraction = min_visible_fraction
        self.min_pose_height_px = min_pose_height_px
        self.pose_max_range_m = pose_max_range_m
        self.frontal_limit_deg = frontal_limit_deg
        self.back_view_deg = back_view_deg
        self.occlusion_miss_rate = occlusion_miss_rate
        self.min_pose_keypoints = min_pose_keypoints
        self.box_noise = box_noise
        self.reveal_labels = reveal_labels
        self.turbidity = turbidity if turbidity is not None and turbidity.varies else None
        self.turbidity_noise = float(turbidity_noise)
        self.attenuation = float(attenuation)
        self.mutual_occlusion = bool(mutual_occlusion)
        self.occluder_width = float(occluder_width)
        if not 0 <= frontal_limit_deg < back_view_deg <= 180:
            raise InputError(f"need 0 <= frontal_limit_deg < back_view_deg <= 180, got "
                             f"{frontal_limit_deg!r} and {back_view_deg!r}", "SimPoseBackend")

    def _rng(self, frame: Frame) -> np.random.Generator:
        stamp = struct.unpack("<Q", struct.pack("<d", float(frame.timestamp)))[0]
        words = [self.seed, int(frame.index) & 0xFFFFFFFF, stamp & 0xFFFFFFFF, stamp >> 32]
        if 0 <= self.seed <= 0xFFFFFFFF:
            # Same entropy words as the list (each value fits one uint32), and
            # 3x faster for SeedSequence to take in.
            return np.random.default_rng(np.random.SeedSequence(np.array(words, dtype=np.uint32)))
        return np.random.default_rng(words)

    def detect(self, frame: Frame) -> list[PersonDetection]:
        """Detections of the divers in ``frame`` (ordered left to right).

        A scene holds one to a few divers: the per-diver decisions and boxes
        are plain float arithmetic (numpy's per-call overhead would dominate);
        the keypoint error model runs vectorised over the posed divers.
        """
        scene = frame.scene
        if not isinstance(scene, SimScene):
            raise InputError("has no simulated scene (the 'sim' pose backend only reads frames "
                             "from drivers.sim.camera.SimCamera)", f"frame {frame.index}")
        cam = scene.camera
        n = len(scene.labels)
        if n == 0:
            return []
        width, height = cam.width, cam.height
        boxes = scene.box.tolist()
        range_m = scene.range_m.tolist()
        visible = scene.visible_fraction.tolist()
        view_angle = scene.view_angle.tolist()
        stature_px = scene.stature_px.tolist()
        in_front = scene.in_front.tolist()
        back_view = math.radians(self.back_view_deg)
        visibility = (self.visibility_m if self.turbidity is None else
                      self.turbidity.visibility(float(frame.timestamp),
                                                float(scene.camera_position[2])))
        seen, posed = [], []
        for i in range(n):
            box_h = _clip(boxes[i][3], 0.0, height) - _clip(boxes[i][1], 0.0, height)
            if (in_front[i] and range_m[i] <= visibility
                    and visible[i] >= self.min_visible_fraction and box_h >= self.min_box_height_px):
                seen.append(i)
                if (stature_px[i] >= self.min_pose_height_px and range_m[i] <= self.pose_max_range_m
                        and abs(view_angle[i]) < back_view):
                    posed.append(i)
        if not seen:
            return []
        rng = self._rng(frame)

        poses = {}
        if posed:
            rows = np.array(posed)
            kps = self.observation.observe(scene.pixels[rows], scene.scale_px[rows], rng)
            # Self-occlusion of the far side of a turned body (and the face
            # once it looks away).
            view = np.abs(scene.view_angle[rows])
            lo, hi = math.radians(self.frontal_limit_deg), back_view
            turn = np.clip((view - lo) / (hi - lo), 0.0, 1.0)
            far = np.where((scene.view_angle[rows] > 0)[:, None], _RIGHT, _LEFT)
            away = _FACE & (view > math.pi / 2)[:, None]
            hidden = (far | away) & (rng.random(far.shape) < (self.occlusion_miss_rate * turn)[:, None])
            hidden |= away
            if scene.bubbles is not None:
                hidden |= _BUBBLE_HIDES & scene.bubbles[rows][:, None]
            if self.mutual_occlusion and n > 1:
                hidden |= self._occluded(scene, rows, kps)
            if self.turbidity_noise > 0:
                ratio = scene.range_m[rows] / visibility
                from perception.keypoints import COCO_OKS_SIGMAS
                sd = (self.turbidity_noise * ratio * ratio * scene.scale_px[rows])[:, None] \
                    * 2.0 * COCO_OKS_SIGMAS
                kps[..., :2] += rng.normal(size=kps[..., :2].shape) * sd[..., None]
            kps[hidden] = (np.nan, np.nan, 0.0)
            reported = np.isfinite(kps[..., 0]).sum(axis=1).tolist()
            poses = {i: kps[j].copy() for j, i in enumerate(posed)
                     if reported[j] >= self.min_pose_keypoints}

        # Box edges jitter by box_noise of the box height (drawn for every diver in the scene).
        jitter = rng.normal(0.0, 1.0, (n, 4)).tolist()
        out = []
        for i in seen:
            x0, y0, x1, y1 = boxes[i]
            sd = self.box_noise * (y1 - y0)
            n0, n1, n2, n3 = (b + z * sd for b, z in zip(boxes[i], jitter[i]))
            noisy = (_clip(min(n0, n2), 0.0, width), _clip(min(n1, n3), 0.0, height),
                     _clip(max(n0, n2), 0.0, width), _clip(max(n1, n3), 0.0, height))
            # Confidence falls with range (turbidity) and with how much is cut off.
            ratio = range_m[i] / visibility
            score = _clip(0.95 - 0.5 * (ratio * ratio), 0.3, 0.95) * (0.5 + 0.5 * visible[i])
            if self.attenuation:
                score *= math.exp(-self.attenuation * ratio)
            extras = {}
            if self.reveal_labels:
                extras["truth"] = {"label": scene.labels[i], "range_m": range_m[i],
                                   "bearing": float(scene.bearing[i]),
                                   "elevation": float(scene.elevation[i]),
                                   "view_angle": view_angle[i]}
            out.append(PersonDetection(
                box=noisy, score=score, keypoints=poses.get(i),
                timestamp=float(frame.timestamp), image_size=(width, height),
                track_id=scene.labels[i] if self.reveal_labels else None, extras=extras))
        out.sort(key=lambda d: d.box[0])
        return out

    def _occluded(self, scene: SimScene, rows: np.ndarray, kps: np.ndarray) -> np.ndarray:
        """``(len(rows), 17)``: keypoints of the posed divers ``rows`` that fall on
        the silhouette (its box narrowed to ``occluder_width`` of its width) of
        a diver nearer along the optical axis."""
        out = np.zeros(kps.shape[:2], bool)
        box = scene.box
        depth = np.where(np.isfinite(scene.depth_m), scene.depth_m, np.inf)
        centre = (box[:, 0] + box[:, 2]) / 2
        half = self.occluder_width * (box[:, 2] - box[:, 0]) / 2
        x, y = scene.pixels[rows, :, 0], scene.pixels[rows, :, 1]   # true positions
        for j, i in enumerate(rows.tolist()):
            nearer = np.flatnonzero((depth < depth[i] - 0.2) & scene.in_front)
            for o in nearer.tolist():
                out[j] |= ((np.abs(x[j] - centre[o]) <= half[o])
                           & (y[j] >= box[o, 1]) & (y[j] <= box[o, 3]))
        return out

    def close(self) -> None:
        """Nothing to release."""


__all__ = ["CameraMount", "SimCamera", "SimPoseBackend", "SimScene"]
