"""Real images behind a mission: ``perception.backend: mediapipe`` and ``onnx``.

``perception.camera`` names the frame source (:func:`drivers.camera.open_source`):
a video file, a folder of images (relative paths are taken from the mission
file's folder) or a camera device (``camera:0``, ``/dev/video0``). Each frame
due goes through the pose backend (colour-corrected, on by default for
underwater footage), the DRP estimator for a pinhole camera of
``perception.camera_fov`` at the frames' size, and — for the diver the DRP
tracks — the pose filter the models were trained with and the 45 ADRs::

    update(now) ─▶ frames due by now at perception.camera_rate ─▶ pose backend (every person)
                ─▶ PersonTracker (a stable track number per person)
                ─▶ DRPEstimator (the followed diver's track) ─▶ keypoints kept ─▶ take_features():
                   PoseFilter ─▶ (k, 45) ADRs

The DRP's ``track`` is the tracker's number of the followed diver, so a
switch to another person is seen by DATA_COLLECTION (which restarts its
window), while a diver who left the view and is re-identified on return
keeps his number. :meth:`CameraPerception.tracks` lists every tracked person.

Time: a camera device stamps frames with the mission clock. A video file or
an image folder is *replayed*: its frame at source time ``t`` is due at
mission time ``start + t``, so a recording plays at its own pace on a real
clock and as fast as the CPU allows on a simulated one (the scripted vehicle).

A source that ends, or breaks for good, ends the stream: the DRP then goes
stale and the mission carries on (its states handle a lost diver). Frames
that cannot be read or processed are skipped and counted (:attr:`frames_skipped`).

No vehicle position is needed. The DRP is the diver relative to the camera:
range, bearing and elevation come from the image (and the camera's tilt on
the vehicle); the vehicle's heading (ATTITUDE) only keeps a diver's world
bearing while the vehicle turns, so divers already checked stay excluded.
On a vehicle that sends no LOCAL_POSITION_NED — ArduSub until its EKF has an
origin (10–40 s after boot), a sub without GPS or DVL for good — the port
works from attitude and depth alone (:class:`VehicleAttitude`) and says so
once: a log warning and a notice (:meth:`CameraPerception.take_notices`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path


import logging

from drivers.clock import Clock
from drivers.vehicle import Telemetry
from perception.errors import InputError
from perception.tracking import PersonTracker

from ..ports import DRP
from ..declarations import MissionSpec
from .poses import TrackedPoses, TrackedPosesFeatures, mission_pose_filter

#: Overlay of the annotated output: returns ``(state, identity, confidence)`` now.
MissionOverlay = Callable[[], tuple[str | None, str | None, float | None]]

_EPS = 1e-9
_log = logging.getLogger(__name__)

#: Said once when the vehicle reports a heading but no local position.
ATTITUDE_ONLY_NOTICE = ("no LOCAL_POSITION_NED from the vehicle (no EKF origin yet, or no GPS/DVL): "
                        "the camera's DRP works from attitude (ATTITUDE heading) and depth "
                        "(GLOBAL_POSITION_INT) alone")


class VehicleAttitude:
    """The vehicle's heading for the camera port, from its telemetry's attitude alone.

    Args:
        telemetry: returns the vehicle's latest :class:`~drivers.vehicle.Telemetry`.

    Calling it returns the heading (rad, None while unknown) whether or not a
    local position exists; the first time there is a heading and no position,
    :data:`ATTITUDE_ONLY_NOTICE` is logged and kept for :meth:`take_notices`.
    """

    def __init__(self, telemetry: Callable[[], Telemetry | None]):
        self.telemetry = telemetry
        self.attitude_only = False
        """The vehicle was seen with a heading and no local position."""
        self._notices: list[str] = []

    def __call__(self) -> float | None:
        t = self.telemetry()
        if t is None or not math.isfinite(t.yaw):
            return None
        if t.position is None and not self.attitude_only:
            self.attitude_only = True
            _log.warning("%s", ATTITUDE_ONLY_NOTICE)
            self._notices.append(ATTITUDE_ONLY_NOTICE)
        return float(t.yaw)

    def take_notices(self) -> list[str]:
        notices, self._notices = self._notices, []
        return notices


class CameraPerception(TrackedPosesFeatures):
    """Frames of a real source through a pose backend, as a :class:`mission.ports.PerceptionPort`.

    Args:
        source: a :class:`drivers.camera.FrameSource`.
        backend: a :class:`perception.pose.base.PoseBackend` reading pixels.
        pose_filter: :class:`perception.filtering.PoseFilter`.
        clock: the mission clock.
        rate_hz: frames processed per second (``perception.camera_rate``);
            faster sources are decimated.
        stale_after_s: the DRP is stale this long after the last sighting.
        horizontal_fov_deg: the camera's horizontal field of view, for the
            DRP estimator's intrinsics at the frames' size.
        mount_pitch_deg: the camera's tilt on the vehicle, positive up (the
            DRP's elevation is measured from the vehicle's horizontal).
        live: the source is a camera device (frames stamped with the clock);
            otherwise a recording replayed from ``start_time``.
        start_time: mission clock time at which a recording's time 0 plays.
        vehicle_yaw: returns the vehicle's heading now (None while unknown);
            keeps the track fixed in the world while the vehicle turns.
    """

    def __init__(self, source, backend, pose_filter, clock: Clock, *, rate_hz: float,
                 stale_after_s: float, horizontal_fov_deg: float, live: bool,
                 mount_pitch_deg: float = 0.0, start_time: float | None = None,
                 vehicle_yaw: Callable[[], float | None] | None = None):
        self.source = source
        self.backend = backend
        self.pose_filter = pose_filter
        self.clock = clock
        self.period = 1.0 / float(rate_hz)
        self.stale_after_s = float(stale_after_s)
        self.horizontal_fov_deg = float(horizontal_fov_deg)
        self.mount_pitch_rad = math.radians(float(mount_pitch_deg))
        self.live = live
        self.start_time = clock.now() if start_time is None else float(start_time)
        self.vehicle_yaw = vehicle_yaw
        self.estimator = None
        self.ended = False
        self.frames = 0            # frames processed
        self.frames_skipped = 0    # frames that failed in the pose backend
        self.tracked = TrackedPoses(pose_filter)
        self.tracker = PersonTracker()
        self.last_error: str | None = None
        self._frames = iter(source)
        self._pending = None       # next recorded frame, not yet due
        self._next_due = -math.inf  # mission time of the next frame to process
        self._size: tuple[int, int] | None = None
        self._annotate: tuple | None = None

    # -- annotated output
    def annotate_to(self, writer, overlay: MissionOverlay | None = None,
                    identities: Callable[[], dict[int, str]] | None = None) -> None:
        """Draw every processed frame (skeletons, filter verdicts, DRP, mission
        state and identity from ``overlay()``, and beside each person its
        track number and the identity ``identities()`` gives that track, "?"
        until decided) into ``writer`` (:class:`perception.annotate.AnnotatedWriter`)."""
        from perception.annotate import FrameAnnotator

        self._annotate = (FrameAnnotator(self.pose_filter, None), writer, overlay, identities)

    @property
    def frames_unreadable(self) -> int:
        """Frames the source itself skipped (broken or unreadable)."""
        return int(self.source.stats.skipped)

    # -- the PerceptionPort protocol
    def update(self, now: float) -> None:
        if self.ended:
            return
        if self.live:
            if now + _EPS >= self._next_due:
                frame = self._next_frame()
                if frame is not None:
                    self._next_due = now + self.period
                    self._process(frame, now)
            return
        while True:  # a recording: every frame due by now, decimated to the rate
            if self._pending is None:
                self._pending = self._next_frame()
                if self._pending is None:
                    return
            due = self.start_time + float(self._pending.timestamp)
            if due > now + _EPS:
                return
            frame, self._pending = self._pending, None
            if due + _EPS >= self._next_due:
                self._next_due = due + self.period
                self._process(frame, due)

    def drp(self, now: float) -> DRP | None:
        if self.estimator is None:
            return None
        estimate = self.estimator.latest(now)
        if estimate is None:
            return None
        yaw = self._yaw()
        bearing = estimate.bearing if yaw is None else math.remainder(
            estimate.world_bearing - yaw, math.tau)
        return DRP(distance=estimate.distance, bearing=bearing, elevation=estimate.elevation,
                   age=estimate.age, source=estimate.source, timestamp=estimate.timestamp,
                   track=str(estimate.track))

    def tracks(self, now: float) -> list:
        """Every tracked person's :class:`perception.drp.DRP` now (not stale)."""
        return [] if self.estimator is None else self.estimator.tracks(now)

    def close(self) -> None:
        try:
            self.backend.close()
        finally:
            self.source.close()
            if self._annotate is not None:
                self._annotate[1].close()

    def take_notices(self) -> list[str]:
        """What the mission log should record since the last call (the attitude-only notice)."""
        take = getattr(self.vehicle_yaw, "take_notices", None)
        return take() if callable(take) else []

    # -- internals
    def _yaw(self) -> float | None:
        yaw = self.vehicle_yaw() if self.vehicle_yaw is not None else None
        return float(yaw) if yaw is not None and math.isfinite(yaw) else None

    def _next_frame(self):
        try:
            return next(self._frames)
        except StopIteration:
            self.ended = True
        except Exception as exc:  # noqa: BLE001 - a broken source ends the stream, not the mission
            self.ended = True
            self.last_error = f"{type(exc).__name__}: {exc}"
        return None

    def _estimator_for(self, width: int, height: int):
        if self._size != (width, height):
            from perception.camera import PinholeCamera
            from perception.drp import DRPEstimator

            camera = PinholeCamera.from_fov(width, height, self.horizontal_fov_deg)
            previous = self.estimator
            self.estimator = DRPEstimator.from_camera(camera, stale_after_s=self.stale_after_s,
                                                      mount_pitch_rad=self.mount_pitch_rad)
            if previous is not None:  # a new frame size (mixed image folder): keep exclusions
                self.estimator.exclusions_ = list(previous.exclusions_)
            self._size = (width, height)
            self.image_size = (float(width), float(height))
        return self.estimator

    def _process(self, frame, t: float) -> None:
        frame = dataclasses.replace(frame, timestamp=t)  # on the mission clock
        try:
            detections = self.backend.detect(frame)
        except Exception as exc:  # noqa: BLE001 - one bad frame is skipped, not fatal
            self.frames_skipped += 1
            self.last_error = f"frame {frame.index}: {type(exc).__name__}: {exc}"
            return
        self.frames += 1
        detections = self.tracker.update(detections, t)
        estimator = self._estimator_for(frame.width, frame.height)
        estimate = estimator.update(detections, t, vehicle_yaw=self._yaw())
        if estimate is not None and estimate.timestamp == t and \
                estimate.detection is not None and estimate.detection.keypoints is not None:
            self.tracked.add(estimate.detection.keypoints, track=estimate.track)
        if self._annotate is not None:
            from perception.annotate import draw_drp

            annotator, writer, overlay, identities = self._annotate
            image = annotator.annotate(frame, detections,
                                       mission=overlay() if overlay is not None else None,
                                       identities=identities() if identities is not None else None)
            draw_drp(image, estimate)
            writer.write(image, frame.index)


# --------------------------------------------------------------------------- builders

def _source_spec(spec: MissionSpec) -> str | int:
    """``perception.camera`` as :func:`drivers.camera.open_source` takes it."""
    from drivers.camera import parse_device

    text = str(spec.perception.camera).strip()
    if text == "sim" or not text:
        raise InputError(f"found {text!r}, expected a video file, a folder of images or a camera "
                         f"device (camera:0, /dev/video0) for perception.backend "
                         f"{spec.perception.backend}", spec.where("perception.camera"))
    if parse_device(text) is not None:
        return text
    path = Path(text).expanduser()
    return str(path if path.is_absolute() else spec.base_dir / path)


def _vehicle_yaw(shared: dict) -> Callable[[], float | None] | None:
    from .sim import TelemetryPose

    pose = shared.get("vehicle_pose")
    if isinstance(pose, TelemetryPose):  # a MAVLink vehicle: its heading, position or not
        return VehicleAttitude(pose.telemetry)
    if pose is not None:
        return lambda: (p[3] if (p := pose()) is not None else None)
    world = shared.get("scripted_world")
    if world is not None and hasattr(world, "heading"):
        return lambda: world.heading
    return None


def build_camera_perception(spec: MissionSpec, clock: Clock, shared: dict, *,
                            backend_name: str, backend_options: dict | None = None) -> CameraPerception:
    """``perception.backend: mediapipe | onnx`` on the source ``perception.camera``."""
    from drivers.camera import CameraDeviceSource, open_source
    from perception.pose.registry import make_backend

    where = spec.where("perception.camera")
    try:
        source = open_source(_source_spec(spec), clock=clock)
    except InputError as exc:
        raise InputError(f"cannot open the frame source: {exc}", where) from None
    try:
        pose_filter = mission_pose_filter(spec)
        # Under water (the default) the frames with a colour cast are corrected.
        backend = make_backend(backend_name, color_correction="auto" if source.underwater else "off",
                               **(backend_options or {}))
    except BaseException:
        source.close()
        raise
    return CameraPerception(source, backend, pose_filter, clock,
                            rate_hz=spec.perception.camera_rate,
                            stale_after_s=spec.perception.drp_stale_after,
                            horizontal_fov_deg=spec.perception.camera_fov,
                            mount_pitch_deg=spec.perception.camera_pitch_deg,
                            live=isinstance(source, CameraDeviceSource),
                            vehicle_yaw=_vehicle_yaw(shared))


def mediapipe_options(spec: MissionSpec) -> dict:
    """BlazePose in tracking (video) mode."""
    return {"static_image_mode": False}


def onnx_options(spec: MissionSpec) -> dict:
    """The user's ONNX model: ``perception.pose_model`` (a ``.onnx`` file)."""
    model = spec.perception.pose_model
    if not model:
        raise InputError("found no pose model, expected perception.pose_model: the .onnx file of "
                         "your top-down pose model", spec.where("perception.pose_model"))
    path = Path(model).expanduser()
    path = path if path.is_absolute() else spec.base_dir / path
    if not path.is_file():
        raise InputError(f"found {model!r}, which is not a file, expected the .onnx file of your "
                         "pose model", spec.where("perception.pose_model"))
    return {"model": str(path)}


def build_pose_perception(spec: MissionSpec, clock: Clock, shared: dict) -> CameraPerception:
    """``perception.backend``: a pose backend of the mission's catalog
    (:meth:`mission.catalog.Catalog.add_pose_backend`) on ``perception.camera``."""
    from perception.pose.registry import available_backends, register_backend

    from ..catalog import resolve
    from ..wiring import catalog_of

    entry = catalog_of(spec).backends[spec.perception.backend]
    if entry.name not in available_backends():
        register_backend(entry.name, entry.pose, description=entry.doc)
    options = resolve(entry.pose_options)(spec) if entry.pose_options is not None else {}
    return build_camera_perception(spec, clock, shared, backend_name=entry.name,
                                   backend_options=options)


def build_mediapipe_perception(spec: MissionSpec, clock: Clock, shared: dict) -> CameraPerception:
    """BlazePose in tracking (video) mode."""
    return build_camera_perception(spec, clock, shared, backend_name="mediapipe",
                                   backend_options=mediapipe_options(spec))


def build_onnx_perception(spec: MissionSpec, clock: Clock, shared: dict) -> CameraPerception:
    """The user's ONNX model: ``perception.pose_model`` (a ``.onnx`` file)."""
    return build_camera_perception(spec, clock, shared, backend_name="onnx",
                                   backend_options=onnx_options(spec))
