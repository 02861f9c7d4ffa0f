"""A small deterministic world for running missions without a simulator.

``vehicle.driver: scripted`` and ``perception.backend: scripted`` use it: a
kinematic vehicle (the heading integrates the yaw demand, the position the
surge and sway demands, the depth the heave demand) among divers standing at
fixed positions (``world:`` in the mission file). The camera sees a diver
within its field of view and range — the one nearest the image centre is
tracked — and gives its DRP with a little noise; within ``pose_range`` the
filtered poses yield ADRs drawn around a per-diver centroid. The identity
models classify batches by their nearest centroid.

Everything random is drawn from the mission seed, so the same mission file
gives the same mission. Tests drive the real engine with these fakes; they
are also what ``diverid run`` uses until a simulator is wired in.
"""

from __future__ import annotations

import dataclasses
import math
import zlib

import numpy as np

from drivers.clock import Clock
from drivers.vehicle import NEUTRAL, LinkLostError, Setpoint, Telemetry

from .control import wrap_angle
from .ports import ADR_DIM, DRP, Identification
from .declarations import MissionSpec, online_diver_names
from .world_settings import DiverSpec, WorldSpec

#: Range of the synthetic ADR centroids (ratios of body segment lengths).
CENTROID_RANGE = (0.3, 1.5)
#: Default placement of generated divers: distance range from the start (m).
DEFAULT_DISTANCES = (5.0, 8.0)
#: Longest integration step of the kinematics (s).
MAX_STEP = 0.05


def diver_centroid(label: str, seed: int) -> np.ndarray:
    """The mean ADR vector of a diver: stable for a (label, seed)."""
    rng = np.random.default_rng([seed, zlib.crc32(label.encode())])
    return rng.uniform(*CENTROID_RANGE, size=ADR_DIM)


def default_divers(count: int, seed: int) -> tuple[DiverSpec, ...]:
    """``count`` divers spread around the start, placed from the seed."""
    rng = np.random.default_rng([seed, 2])
    offset = rng.uniform(0.0, 360.0)
    divers = []
    for i, label in enumerate(online_diver_names(count)):
        bearing = offset + 360.0 * i / count + rng.uniform(-10.0, 10.0)
        divers.append(DiverSpec(label=label, bearing_deg=float(bearing % 360.0),
                                distance=float(rng.uniform(*DEFAULT_DISTANCES))))
    return tuple(divers)


class ScriptedWorld:
    """Ground truth shared by the scripted vehicle and camera.

    Args:
        world: the ``world:`` section.
        divers_count: used when ``world.divers`` is not given.
        seed: the mission seed.
        start_time: clock time of the mission start (``hidden`` and
            ``link_lost_at`` are relative to it).
    """

    def __init__(self, world: WorldSpec, divers_count: int, seed: int, start_time: float = 0.0):
        self.spec = world
        self.divers = tuple(world.divers) if world.divers is not None \
            else default_divers(divers_count, seed)
        self.labels = [d.label for d in self.divers]
        self.known = list(world.known) if world.known is not None else list(self.labels)
        looks = {d.appears_as or d.label for d in self.divers}
        self.centroids = {label: diver_centroid(label, seed)
                          for label in dict.fromkeys([*self.known, *self.labels, *looks])}
        bearings = np.radians([d.bearing_deg for d in self.divers])
        distances = np.array([d.distance for d in self.divers], dtype=float)
        self.positions = np.stack([distances * np.cos(bearings), distances * np.sin(bearings)],
                                  axis=1) if self.divers else np.empty((0, 2))
        self.depths = world.start_depth + np.array([d.depth for d in self.divers], dtype=float)
        self._looks = [self.centroids[d.appears_as or d.label] for d in self.divers]
        self.rng = np.random.default_rng([seed, 1])
        self.start_time = self.time = float(start_time)
        self.position = np.zeros(2)
        self.depth = float(world.start_depth)
        self.heading = 0.0
        self.velocity = np.zeros(3)
        self.setpoint = NEUTRAL

    @classmethod
    def from_spec(cls, spec: MissionSpec, start_time: float = 0.0) -> "ScriptedWorld":
        p = spec.parameters
        return cls(spec.world, p.divers, p.seed, start_time)

    def advance(self, t: float) -> None:
        """Integrate the vehicle's kinematics under the current setpoint up to ``t``."""
        w, sp = self.spec, self.setpoint
        while self.time < t - 1e-12:
            dt = min(MAX_STEP, t - self.time)
            yaw_rate = math.radians(w.max_yaw_rate_deg) * sp.yaw
            mid = self.heading + 0.5 * yaw_rate * dt
            forward, right = w.max_speed * sp.surge, w.max_speed * sp.sway
            north = forward * math.cos(mid) - right * math.sin(mid)
            east = forward * math.sin(mid) + right * math.cos(mid)
            down = -w.max_heave * sp.heave
            self.position += (north * dt, east * dt)
            self.depth += down * dt
            self.heading = wrap_angle(self.heading + yaw_rate * dt)
            self.velocity = np.array([north, east, down])
            self.time += dt

    def _visible(self, index: int, elapsed: float) -> bool:
        return not any(span.start <= elapsed < span.end for span in self.divers[index].hidden)

    def observe(self) -> tuple[int, float, float, float] | None:
        """The diver the camera tracks now: (index, distance, bearing, elevation), or None."""
        if not self.divers:
            return None
        rel = self.positions - self.position
        horizontal = np.hypot(rel[:, 0], rel[:, 1])
        bearing = np.remainder(np.arctan2(rel[:, 1], rel[:, 0]) - self.heading + math.pi,
                               math.tau) - math.pi
        down = self.depths - self.depth
        distance = np.hypot(horizontal, down)
        elevation = np.arctan2(-down, horizontal)
        elapsed = self.time - self.start_time
        seen = ((np.abs(bearing) <= math.radians(self.spec.fov_deg) / 2)
                & (distance <= self.spec.max_range)
                & np.array([self._visible(i, elapsed) for i in range(len(self.divers))]))
        if not seen.any():
            return None
        candidates = np.flatnonzero(seen)
        i = int(candidates[np.argmin(np.abs(bearing[candidates]))])
        return i, float(distance[i]), float(bearing[i]), float(elevation[i])

    def features(self, index: int, count: int) -> np.ndarray:
        """``(count, 45)`` ADRs of filtered poses of a diver."""
        centroid = self._looks[index]
        return centroid + self.rng.normal(0.0, self.spec.feature_noise, size=(count, ADR_DIM))


class ScriptedVehicle:
    """A :class:`drivers.vehicle.Vehicle` moving in a :class:`ScriptedWorld`.

    Thrust only acts while armed, as on ArduSub. ``world.link_lost_at``
    makes :meth:`update` raise :class:`LinkLostError` from then on (after
    commanding neutral, as the real driver does).

    Attributes:
        neutral_count: how many times :meth:`neutral` was called.
        commands: ``(time, command)`` of connect/arm/disarm/mode/neutral calls.
    """

    def __init__(self, world: ScriptedWorld, clock: Clock):
        self.world = world
        self.clock = clock
        self._telemetry = Telemetry()
        self.neutral_count = 0
        self.commands: list[tuple[float, str]] = []
        self.last_setpoint: Setpoint = NEUTRAL
        self.connected = False

    def _command(self, name: str) -> None:
        self.commands.append((self.clock.now() - self.world.start_time, name))

    def _link_lost(self) -> bool:
        at = self.world.spec.link_lost_at
        return at is not None and self.clock.now() - self.world.start_time >= at

    def connect(self, timeout: float = 10.0) -> None:
        self._command("connect")
        if self._link_lost():
            raise LinkLostError(f"no heartbeat from the scripted vehicle within {timeout:g} s")
        self.connected = True
        self._refresh()

    def arm(self, timeout: float = 5.0) -> None:
        self._command("arm")
        self._require_link("arming")
        self._telemetry.armed = True

    def disarm(self, timeout: float = 5.0) -> None:
        self._command("disarm")
        self._require_link("disarming")
        self._telemetry.armed = False
        self.world.setpoint = NEUTRAL

    def _require_link(self, what: str) -> None:
        # As over MAVLink: a command is sent, but without a link nothing confirms it.
        if self._link_lost():
            raise LinkLostError(f"{what} not confirmed: no heartbeat from the scripted vehicle "
                                f"since {self.world.spec.link_lost_at:g} s")

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        self._command(f"mode {name}")
        self._telemetry.mode = name

    def send_setpoint(self, setpoint: Setpoint) -> None:
        self.last_setpoint = setpoint.clipped()  # neutral as a whole if any axis is NaN/inf
        self.world.setpoint = self.last_setpoint if self._telemetry.armed else NEUTRAL

    def neutral(self) -> bool:
        self._command("neutral")
        self.neutral_count += 1
        self.last_setpoint = NEUTRAL
        self.world.setpoint = NEUTRAL
        return True

    def update(self) -> Telemetry:
        if self._link_lost():
            self.world.setpoint = NEUTRAL
            raise LinkLostError("no heartbeat from the scripted vehicle "
                                f"since {self.world.spec.link_lost_at:g} s")
        self.world.advance(self.clock.now())
        self._refresh()
        return self._telemetry

    def _refresh(self) -> None:
        t, w, tel = self.clock.now(), self.world, self._telemetry
        tel.roll = tel.pitch = 0.0
        tel.yaw = w.heading
        tel.depth = w.depth
        tel.position = (float(w.position[0]), float(w.position[1]), w.depth)
        tel.velocity = tuple(float(v) for v in w.velocity)
        for name in ("attitude", "yaw", "depth", "position", "velocity"):
            tel.updated[name] = t
        elapsed = t - w.start_time
        gap = w.spec.heartbeat_gap
        if gap is None or not gap.start <= elapsed < gap.end:
            tel.updated["heartbeat"] = t
        if w.spec.battery_voltage is not None:
            tel.battery_voltage = w.spec.battery_voltage - w.spec.battery_drain * elapsed
            tel.battery_remaining = max(0.0, min(100.0, (tel.battery_voltage - 13.6) / 3.2 * 100))
            tel.updated["battery_voltage"] = tel.updated["battery_remaining"] = t
        if w.spec.leak_at is not None and elapsed >= w.spec.leak_at:
            tel.leak = True
            tel.updated["leak"] = t

    @property
    def telemetry(self) -> Telemetry:
        return self._telemetry

    def close(self) -> None:
        self.connected = False


class ScriptedPerception:
    """A :class:`mission.ports.PerceptionPort` looking at a :class:`ScriptedWorld`.

    Frames come at ``camera_rate``; each gives the tracked diver's DRP (from
    the pose within ``pose_range``, else from the box) and, for frames whose
    pose passes the filter, one ADR vector. ``DRP.track`` is the true diver
    (for evaluation; the mission does not decide on it).
    """

    def __init__(self, world: ScriptedWorld, clock: Clock, camera_rate: float,
                 stale_after: float):
        self.world = world
        self.clock = clock
        self.period = 1.0 / camera_rate
        self.stale_after = stale_after
        self._next_frame = clock.now()
        self._latest: DRP | None = None
        self._buffer: list[np.ndarray] = []
        self.frames = 0

    def update(self, now: float) -> None:
        if now + 1e-9 < self._next_frame:
            return
        frames = int((now - self._next_frame) // self.period) + 1
        self._next_frame += frames * self.period
        self.frames += frames
        self.world.advance(now)
        seen = self.world.observe()
        if seen is None:
            return
        index, distance, bearing, elevation = seen
        w, rng = self.world.spec, self.world.rng
        close = distance <= w.pose_range
        self._latest = DRP(distance=distance * (1.0 + rng.normal(0.0, w.drp_noise)),
                           bearing=bearing + rng.normal(0.0, math.radians(0.3)),
                           elevation=elevation, age=0.0, source="pose" if close else "bbox",
                           timestamp=now, track=self.world.labels[index])
        if close:
            passed = int(rng.binomial(frames, w.filter_pass))
            if passed:
                self._buffer.append(self.world.features(index, passed))

    def drp(self, now: float) -> DRP | None:
        latest = self._latest
        if latest is None or now - latest.timestamp > self.stale_after:
            return None
        return dataclasses.replace(latest, age=now - latest.timestamp)

    def take_features(self) -> np.ndarray:
        if not self._buffer:
            return np.empty((0, ADR_DIM))
        batch = np.concatenate(self._buffer, axis=0)
        self._buffer.clear()
        return batch

    def clear_features(self) -> None:
        self._buffer.clear()


class CentroidModels:
    """Identity models that classify each ADR vector by its nearest centroid
    and a batch by majority vote (confidence: the winning share of votes).

    Args:
        labels: the divers known.
        centroids: ``(len(labels), 45)``.
        reject_threshold: below this share of votes the batch is "unknown".
    """

    def __init__(self, labels: list[str], centroids: np.ndarray, reject_threshold: float = 0.5):
        self.labels = list(labels)
        self.centroids = np.asarray(centroids, dtype=float)
        self.reject_threshold = reject_threshold

    def identify(self, adrs: np.ndarray) -> Identification:
        adrs = np.asarray(adrs, dtype=float)
        if adrs.ndim != 2 or adrs.shape[1] != ADR_DIM:
            raise ValueError(f"expected (F, {ADR_DIM}) ADRs, got shape {adrs.shape}")
        if len(adrs) == 0:
            return Identification(None, 0.0, {})
        d2 = ((adrs[:, None, :] - self.centroids[None, :, :]) ** 2).sum(axis=2)
        votes = np.bincount(d2.argmin(axis=1), minlength=len(self.labels)) / len(adrs)
        best = int(votes.argmax())
        confidence = float(votes[best])
        label = self.labels[best] if confidence >= self.reject_threshold else None
        return Identification(label, confidence,
                              {lab: float(v) for lab, v in zip(self.labels, votes)})


class CentroidTrainer:
    """Online training for :class:`CentroidModels`: one centroid per diver met."""

    def __init__(self, reject_threshold: float = 0.5):
        self.reject_threshold = reject_threshold

    def train_online(self, features_by_diver: dict[str, np.ndarray]) -> CentroidModels:
        labels = list(features_by_diver)
        centroids = np.stack([np.asarray(features_by_diver[k], dtype=float).mean(axis=0)
                              for k in labels])
        return CentroidModels(labels, centroids, self.reject_threshold)


def offline_models(world: ScriptedWorld, reject_threshold: float) -> CentroidModels:
    """The "pre-trained" models of a scripted world: they know ``world.known``."""
    return CentroidModels(world.known, np.stack([world.centroids[k] for k in world.known]),
                          reject_threshold)


# --------------------------------------------------------------------------- builders
# ``vehicle.driver: scripted`` and ``perception.backend: scripted``
# (registered by mission.builtins): one world per mission, shared by both.

def _world_of(spec: MissionSpec, clock: Clock, shared: dict) -> "ScriptedWorld":
    if "scripted_world" not in shared:
        shared["scripted_world"] = ScriptedWorld.from_spec(spec, start_time=clock.now())
    return shared["scripted_world"]


def build_vehicle(spec: MissionSpec, clock: Clock, shared: dict) -> "ScriptedVehicle":
    return ScriptedVehicle(_world_of(spec, clock, shared), clock)


def build_perception(spec: MissionSpec, clock: Clock, shared: dict) -> "ScriptedPerception":
    return ScriptedPerception(_world_of(spec, clock, shared), clock,
                              spec.perception.camera_rate, spec.perception.drp_stale_after)


def build_models(spec: MissionSpec, clock: Clock, shared: dict):
    return offline_models(_world_of(spec, clock, shared), spec.parameters.reject_threshold)


def build_trainer(spec: MissionSpec, clock: Clock, shared: dict) -> "CentroidTrainer":
    return CentroidTrainer(spec.parameters.reject_threshold)
