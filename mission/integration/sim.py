"""The simulator behind a mission: ``vehicle.driver: mavlink`` and ``perception.backend: sim``.

With the simulated clock (``parameters.clock: simulated``) a mission flies an
in-process :class:`drivers.sim.autopilot.SimulatedAutopilot` over real
MAVLink on 127.0.0.1, in lock-step (:class:`drivers.sim.lockstep.Lockstep`):
the mission's :class:`~drivers.clock.SimClock` and the simulator's clock
meet at every engine tick, so a whole mission runs as fast as the CPU allows
and is a pure function of its YAML and seed::

    engine tick at t ── vehicle.update() ──▶ lock-step ticks up to t (driver ⇄ autopilot
                                             over UDP, physics, telemetry)
                     ── perception.update(t) ▶ SimCamera frames due by t from the true pose
                                             ─▶ SimPoseBackend ─▶ DRPEstimator (tracked diver)
                                             ─▶ PoseFilter ─▶ 45 ADRs of the tracked diver

With a real clock the driver is the plain :class:`drivers.mavlink.MavlinkVehicle`
on ``vehicle.connection`` (a BlueROV2, or ``diverid sim`` in another
process); the sim camera then rides on the pose the vehicle reports
(:class:`TelemetryPose`), the divers standing around where it started.

The divers are :class:`drivers.sim.world.World` people with real ANSUR II
bodies (``simulator:`` and ``world.divers`` in the mission file): offline,
the very people the pre-trained models were trained on (``subjects.json``
of the models directory), online anyone else. Their true labels travel in
``PersonDetection.track_id`` → ``DRP.track`` for logs and scoring only; no
mission decision reads them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from drivers.clock import Clock, SimClock
from drivers.vehicle import Setpoint, Telemetry
from perception.errors import InputError

from ..ports import DRP
from drivers.sim.water import PRESETS as WATER_PRESETS

from ..declarations import MissionSpec
from .poses import TrackedPoses, TrackedPosesFeatures, mission_pose_filter

_EPS = 1e-9

VehiclePose = tuple[float, float, float, float]


# --------------------------------------------------------------------------- vehicle

class LockstepVehicle:
    """The MAVLink driver flying an in-process simulated ArduSub, in lock-step.

    The driver and the autopilot share the simulator's own :class:`SimClock`
    (:class:`~drivers.sim.lockstep.Lockstep` advances it); :meth:`update`
    steps the simulation up to the mission clock's time, and after a blocking
    command (connect, arm, disarm, mode) the mission clock jumps to where the
    simulation got, so the two clocks agree whenever the mission looks.

    Args:
        lockstep: the autopilot and the driver on loopback.
        mission_clock: the engine's simulated clock.
        link_lost_at: mission time at which the autopilot stops transmitting
            (a cut downlink; the driver then detects the loss), or None.
        current: the water's current (:class:`drivers.sim.water.WaterCurrent`),
            or None for still water: before every simulation step the
            vehicle's dynamics get the water's velocity at that mission time.
    """

    def __init__(self, lockstep, mission_clock: SimClock, *, link_lost_at: float | None = None,
                 current=None):
        self.lockstep = lockstep
        self.current = current
        self.driver = lockstep.vehicle
        self.autopilot = lockstep.autopilot
        self.mission_clock = mission_clock
        self.start_time = mission_clock.now()
        self.link_lost_at = link_lost_at
        self.driver.pump = self._tick  # the driver's blocking waits step the simulation too

    # -- the Vehicle protocol
    def connect(self, timeout: float = 10.0) -> None:
        self._advance()
        self._blocking(self.driver.connect, timeout)

    def arm(self, timeout: float = 5.0) -> None:
        self._blocking(self.driver.arm, timeout)

    def disarm(self, timeout: float = 5.0) -> None:
        self._blocking(self.driver.disarm, timeout)

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        self._blocking(self.driver.set_mode, name, timeout)

    def send_setpoint(self, setpoint: Setpoint) -> None:
        self.driver.send_setpoint(setpoint)

    def neutral(self) -> bool:
        return self.driver.neutral()

    @property
    def last_write_error(self) -> str | None:
        return self.driver.last_write_error

    def take_notices(self) -> list[str]:
        return self.driver.take_notices()

    def update(self) -> Telemetry:
        self._advance()
        return self.driver.update()

    @property
    def telemetry(self) -> Telemetry:
        return self.driver.telemetry

    def close(self) -> None:
        self.lockstep.close()

    # -- the simulator
    def pose(self) -> VehiclePose:
        """The true ``(north, east, down, yaw)`` of the simulated vehicle."""
        s = self.autopilot.state
        return (s.x, s.y, s.z, s.yaw)

    def _blocking(self, command: Callable, *args) -> None:
        try:
            command(*args)
        finally:
            self.mission_clock.sleep_until(self.lockstep.clock.now())

    def _advance(self) -> None:
        target = self.mission_clock.now()
        sim_clock = self.lockstep.clock
        while sim_clock.now() < target - _EPS:
            self._tick(min(self.lockstep.dt, target - sim_clock.now()))

    def _tick(self, dt: float | None = None) -> None:
        if self.link_lost_at is not None and \
                self.lockstep.clock.now() - self.start_time >= self.link_lost_at - _EPS:
            self.autopilot.transmit_enabled = False  # the downlink is cut from now on
        if self.current is not None:
            self.autopilot.dynamics.water_velocity = self.current.velocity(
                self.lockstep.clock.now() - self.start_time)
        self.lockstep.tick(dt)


class TelemetryPose:
    """The pose a real (or separately running) vehicle reports, for the sim camera.

    The simulated divers stand around the vehicle's start at
    ``simulator.depth``, wherever the vehicle really starts: positions are
    taken relative to the first position reported and placed at
    ``(0, 0, start_depth)``; the heading is the reported one.

    Args:
        telemetry: returns the vehicle's latest :class:`Telemetry`.
        start_depth: depth of the mission's start in the simulated water.
    """

    def __init__(self, telemetry: Callable[[], Telemetry], start_depth: float):
        self.telemetry = telemetry
        self.start_depth = float(start_depth)
        self.origin: tuple[float, float, float] | None = None

    def __call__(self) -> VehiclePose | None:
        t = self.telemetry()
        if t.position is None or not math.isfinite(t.yaw) or \
                not all(math.isfinite(v) for v in t.position):
            return None
        if self.origin is None:
            self.origin = tuple(float(v) for v in t.position)
        north, east, down = (float(v) - o for v, o in zip(t.position, self.origin))
        return (north, east, down + self.start_depth, float(t.yaw))


# --------------------------------------------------------------------------- perception

class SimPerception(TrackedPosesFeatures):
    """The ``sim`` perception backend as a :class:`mission.ports.PerceptionPort`.

    Every camera frame due goes through the simulated pose backend and the
    DRP estimator; when the estimator's tracked diver came with keypoints,
    that pose is kept for :meth:`take_features`, which filters the poses with
    the paper's anthropometric rules and turns the ones kept into 45 ADRs.

    Args:
        world: the divers.
        camera: :class:`drivers.sim.camera.SimCamera` on ``world``.
        backend: :class:`drivers.sim.camera.SimPoseBackend`.
        estimator: :class:`perception.drp.DRPEstimator` for ``camera``.
        pose_filter: :class:`perception.filtering.PoseFilter`.
        pose: returns the vehicle's ``(north, east, down, yaw)`` now (None
            while unknown).
        subjects: ``{label: ANSUR II subject id}`` (ground truth, for logs).
        hidden: ``{label: [(start, end), ...]}`` mission times when a diver
            cannot be seen (simulated occlusion).
        start_time: clock time of the mission start.
        bodies: ``'models'`` or ``'ansur'``, who the divers are (for the log).
        latency: seconds from a frame's capture to its detections reaching
            the DRP estimator and the pose queue (the camera's latency).
        frame_drop_rate: share of the frames lost (seeded by ``seed``).
        seed: the frame-drop stream's seed.
        water: the :class:`drivers.sim.water.WaterConditions` (for the log's
            ``world`` record: preset figures, current, strangers).
        roles: ``{label: 'diver' | 'stranger'}`` (ground truth, for the log).
    """

    def __init__(self, world, camera, backend, estimator, pose_filter,
                 pose: Callable[[], VehiclePose | None], *, subjects: dict[str, int],
                 hidden: dict[str, list[tuple[float, float]]] | None = None,
                 start_time: float = 0.0, bodies: str = "models", latency: float = 0.0,
                 frame_drop_rate: float = 0.0, seed: int = 0, water=None,
                 roles: dict[str, str] | None = None, preset: str | None = None):
        self.world = world
        self.camera = camera
        self.backend = backend
        self.estimator = estimator
        self.pose_filter = pose_filter
        self.pose = pose
        self.subjects = dict(subjects)
        self.hidden = {k: list(v) for k, v in (hidden or {}).items() if v}
        self.start_time = float(start_time)
        self.bodies = bodies
        self.tracked = TrackedPoses(pose_filter)
        self.image_size = (float(camera.intrinsics.width), float(camera.intrinsics.height))
        self.frames = 0
        self.latency = float(latency)
        self.frame_drop_rate = float(frame_drop_rate)
        self.frames_dropped = 0
        self._drops = np.random.default_rng([int(seed), 9]) if frame_drop_rate > 0 else None
        self._pending: list[tuple[float, float, list, float]] = []
        self.water = water
        self.roles = dict(roles or {})
        self.preset = preset

    def update(self, now: float) -> None:
        pose = self.pose()
        if pose is not None:  # divers facing the vehicle turn toward where it is now
            self.world.tell_vehicle(now, pose)
        times = self.camera.due_times(now)
        if (len(times) == 0 or pose is None) and not self._pending:
            return
        tracked: list[tuple[int, np.ndarray]] = []
        if pose is not None:
            for t in times.tolist():  # frames are sequential: the tracker needs them in order
                frame = self.camera.capture(t, pose)
                self.frames += 1
                if self._drops is not None and self._drops.random() < self.frame_drop_rate:
                    self.frames_dropped += 1    # lost on the way: never reaches the estimator
                    continue
                detections = self.backend.detect(frame)
                if self.hidden:
                    detections = [d for d in detections if not self._hidden(d.track_id, t)]
                if self.latency > 0:
                    self._pending.append((t + self.latency, t, detections, pose[3]))
                else:
                    self._track(t, t, detections, pose[3], tracked)
        if self._pending:
            due = 0
            for arrival, t, detections, yaw in self._pending:
                if arrival > now + _EPS:
                    break
                self._track(arrival, t, detections, yaw, tracked)
                due += 1
            del self._pending[:due]
        for track in dict.fromkeys(k for k, _ in tracked):   # in order, one batch per track
            self.tracked.add(np.stack([kps for k, kps in tracked if k == track]), track=track)

    def _track(self, arrival: float, t: float, detections, yaw: float,
               tracked: list[tuple[int, np.ndarray]]) -> None:
        """One frame's detections (taken at ``t``, arriving at ``arrival``) to the
        DRP estimator; the tracked diver's pose, if any, to ``tracked``."""
        estimate = self.estimator.update(detections, arrival, vehicle_yaw=yaw)
        if estimate is not None and estimate.timestamp == t and \
                estimate.detection is not None and estimate.detection.keypoints is not None:
            tracked.append((estimate.track, estimate.detection.keypoints))

    def drp(self, now: float) -> DRP | None:
        estimate = self.estimator.latest(now)
        if estimate is None:
            return None
        pose = self.pose()
        # The diver stays put in the world while the vehicle turns: bearing from the current heading.
        bearing = estimate.bearing if pose is None else math.remainder(
            estimate.world_bearing - pose[3], math.tau)
        detection = estimate.detection
        return DRP(distance=estimate.distance, bearing=bearing, elevation=estimate.elevation,
                   age=estimate.age, source=estimate.source, timestamp=estimate.timestamp,
                   track=detection.track_id if detection is not None else None,
                   track_id=estimate.track)

    def ground_truth(self) -> dict:
        """Where the divers are at the start and who they are: the mission log's
        ``world`` record (:meth:`mission.ports.PerceptionPort.ground_truth`)."""
        position, heading = self.world.centres(self.start_time)
        truth = {"bodies": self.bodies, "divers": [
            {"label": d.label, "subject": self.subjects.get(d.label),
             "position": [float(v) for v in position[i]], "heading": float(heading[i]),
             "stature": float(d.body.stature),
             **({"role": self.roles[d.label]} if d.label in self.roles else {})}
            for i, d in enumerate(self.world.divers)]}
        if self.preset is not None and self.water is not None:   # not calm: what the water is like
            w = self.water
            current = getattr(self, "current", None)
            truth["water"] = {"preset": self.preset, "visibility": w.visibility_m,
                              "strangers": w.strangers + w.swimmers,
                              "current": list(current.velocity(0.0)) if current else [0.0, 0.0],
                              "current_speed": w.current_speed, "gust_speed": w.gust_speed}
        return truth

    def close(self) -> None:
        self.backend.close()

    def _hidden(self, label: str | None, t: float) -> bool:
        elapsed = t - self.start_time
        return any(start <= elapsed < end for start, end in self.hidden.get(label, ()))


# --------------------------------------------------------------------------- builders

def build_mavlink_vehicle(spec: MissionSpec, clock: Clock, shared: dict):
    """``vehicle.driver: mavlink``: lock-step simulator on a SimClock, else the link in the file."""
    from drivers.mavlink import MavlinkVehicle

    v = spec.vehicle
    options = {"gcs_system_id": v.gcs_system_id, "control_rate_hz": v.control_rate,
               "link_timeout_s": v.link_timeout}
    key = None
    if v.signing_key is not None:  # checked by the loader: a key, or a file holding one
        from drivers.signing import read_signing_key

        try:
            key = read_signing_key(v.signing_key, spec.base_dir)
        except ValueError as exc:
            raise InputError(f"found {exc}", spec.where("vehicle.signing_key")) from None
        options["signing_key"] = key
    if isinstance(clock, SimClock):
        if spec.perception.backend != "sim":
            raise InputError(f"found the simulated clock with perception.backend "
                             f"{spec.perception.backend!r}, expected perception.backend: sim (the "
                             "in-process simulator) or parameters.clock: real for a real vehicle",
                             spec.where("parameters.clock"))
        from drivers.sim.dynamics import VehicleState
        from drivers.sim.lockstep import Lockstep

        lockstep = Lockstep.on_loopback(
            SimClock(clock.now()), dt=1.0 / spec.parameters.tick_rate,
            autopilot_options={"initial_state": VehicleState(z=spec.simulator.depth), "signing_key": key,
                               "boot": spec.simulator.boot},
            **options)
        vehicle = LockstepVehicle(lockstep, clock, link_lost_at=spec.world.link_lost_at)
        shared["vehicle_pose"] = vehicle.pose
        return vehicle
    try:
        vehicle = MavlinkVehicle(v.connection, clock=clock, **options)
    except ValueError as exc:
        raise InputError(f"found {v.connection!r}, expected a MAVLink connection that opens "
                         f"({exc})", spec.where("vehicle.connection")) from None
    shared["vehicle_pose"] = TelemetryPose(lambda: vehicle.telemetry, spec.simulator.depth)
    return vehicle


def build_sim_perception(spec: MissionSpec, clock: Clock, shared: dict) -> SimPerception:
    """``perception.backend: sim``: the simulated divers seen by the vehicle's camera."""
    from drivers.sim.camera import CameraMount, SimCamera, SimPoseBackend
    from perception.camera import CAMERA_PRESETS
    from .world import body_source, build_world, preset_name, role_of, water_conditions

    pose = shared.get("vehicle_pose")
    if pose is None:
        raise InputError(f"found perception.backend sim with vehicle.driver "
                         f"{spec.vehicle.driver!r}, expected vehicle.driver: mavlink (the sim "
                         "camera rides on the simulated vehicle)", spec.where("perception.backend"))
    sim = spec.simulator
    world, subjects = build_world(spec)  # divers face the vehicle per simulator.face_vehicle
    camera = SimCamera(world, CAMERA_PRESETS[sim.camera],
                       mount=CameraMount(pitch_rad=math.radians(sim.camera_pitch_deg)),
                       rate_hz=spec.perception.camera_rate)
    water = water_conditions(spec)
    backend = SimPoseBackend(water.observation(), seed=spec.parameters.seed,
                             visibility_m=water.visibility_m,
                             pose_max_range_m=water.pose_max_range_m,
                             turbidity=water.turbidity(), turbidity_noise=water.turbidity_noise,
                             attenuation=water.attenuation,
                             mutual_occlusion=water.mutual_occlusion)
    estimator = camera.drp_estimator(stale_after_s=spec.perception.drp_stale_after)
    pose_filter = mission_pose_filter(spec)
    hidden = {d.label: [(s.start, s.end) for s in d.hidden] for d in spec.world.divers or ()}
    calm = preset_name(spec) == "calm" and water == WATER_PRESETS["calm"]
    perception = SimPerception(world, camera, backend, estimator, pose_filter, pose,
                               subjects=subjects, hidden=hidden, start_time=clock.now(),
                               bodies=body_source(spec), latency=water.latency_s,
                               frame_drop_rate=water.frame_drop_rate, seed=spec.parameters.seed,
                               water=water, preset=None if calm else preset_name(spec),
                               roles=None if calm else {label: role_of(label) for label in subjects})
    perception.current = shared.get("water_current")
    return perception


def build_pretrained_models(spec: MissionSpec, clock: Clock, shared: dict):
    """Offline identity models: ``parameters.model`` of ``parameters.models_dir``."""
    from .models import ModelSetIdentity, load_model_set

    models = load_model_set(spec.models_path)
    if spec.parameters.model not in models.models:
        raise InputError(f"found {spec.parameters.model!r}, expected one of the models in "
                         f"{spec.models_path}: {', '.join(models.models)}",
                         spec.where("parameters.model"))
    return ModelSetIdentity(models, spec.parameters.model, spec.parameters.reject_threshold,
                            reject_novelty=spec.parameters.reject_novelty)


def build_online_trainer(spec: MissionSpec, clock: Clock, shared: dict):
    """Online trainer of ``parameters.model`` on the pre-trained embeddings."""
    from .models import OnlineTrainer, load_model_set

    return OnlineTrainer(load_model_set(spec.models_path), spec.parameters.model,
                         spec.parameters.reject_threshold, seed=spec.parameters.seed,
                         reject_novelty=spec.parameters.reject_novelty)
