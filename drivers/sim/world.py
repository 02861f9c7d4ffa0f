"""Divers in the water around the simulated vehicle.

Each diver is a :class:`perception.body.Body` built from one real ANSUR II
person (the same table and joint-centre model the synthetic training sets
use, so an offline model trained on those subjects knows these divers),
posed by the perception core's posture sampler, standing upright and facing
its own heading, with small natural motion: sway, bob, a slow heading wander
and arms that move from one natural posture to the next.

Frames
------
World coordinates are NED, metres: ``x`` north, ``y`` east, ``z`` down
(depth below the surface). A heading is a NED yaw: 0 faces north, +π/2 east.

A diver's ``position`` is its torso centre (the mean of the shoulder and
hip joint centres standing at rest): what a vehicle approaches and what the
DRP estimator aims at. Its body frame (:mod:`perception.body`: ``x`` the
diver's left, ``y`` up, ``z`` forward, origin between the feet) maps into
the world with ``forward = (cos h, sin h, 0)``, ``left = (sin h, -cos h, 0)``
and ``up = (0, 0, -1)``.

:meth:`World.state` is a pure function of time (motion is a sum of seeded
sinusoids and seeded posture key frames), so any camera rate, any query
order and lock-step or real-time runs see the same world.

Facing the vehicle
------------------
Divers working with a robot take a frontal-facing position toward it (the
paper's divers do). With ``DiverMotion(face_vehicle=True)`` a diver whose
torso is within ``attention_range_m`` of the vehicle turns toward it at up
to ``turn_rate_rad`` per second and keeps its heading while the vehicle is
farther; the heading wander stays on top. The world does not track the
vehicle itself: whoever flies it tells the world where it is
(:meth:`World.tell_vehicle`, in time order), and the divers turn toward the
last position told. The world is then a pure function of time, seed and
the vehicle positions told — not of which times are asked for, or in what
order.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from perception.body import (Body, PoseAngles, PostureParams, load_ansur, pose_keypoints,
                             sample_habits, sample_pose_angles, sample_subjects, stack_bodies)
from perception.errors import InputError
from perception.keypoints import KP

from .water import HORIZONTAL_PITCH_DEG, DiverBehaviour

#: Extent points of a person beyond the joint centres (for person boxes):
#: the top of the head and the soles under each ankle.
EXTENT_POINTS = ("head_top", "left_sole", "right_sole")

#: Behaviour slots drawn per diver (they repeat after that many slots:
#: 8 s slots, 18 hours).
BEHAVIOUR_SLOTS = 8192

#: Posture key frames computed together (per diver, one seeded draw each).
KNOT_BLOCK = 64

#: Vehicle positions a facing world remembers (for asking about past times;
#: 8 Hz for over half an hour). Times before the oldest one kept get its heading.
FACING_HISTORY = 16384

# Limb chains for re-stretching blended postures: first the segments from the
# shoulders and hips, then those from the elbows and knees (left arm, right
# arm, left leg, right leg).
_CHAIN_PARENT = (np.array([KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]]),
                 np.array([KP["left_elbow"], KP["right_elbow"], KP["left_knee"], KP["right_knee"]]))
_CHAIN_CHILD = (_CHAIN_PARENT[1],
                np.array([KP["left_wrist"], KP["right_wrist"], KP["left_ankle"], KP["right_ankle"]]))

_TORSO = [KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]]


def _diver_posture() -> PostureParams:
    return PostureParams.for_role("diver")


@dataclass(frozen=True)
class Diver:
    """One diver at rest.

    Attributes:
        label: its name in logs and evaluation (e.g. ``diver_1``).
        body: joint-centre geometry of a real ANSUR II person.
        position: ``(north, east, down)`` of the torso centre, metres.
        heading: NED yaw (rad) the diver faces.
        gear: wearing BCD and tank (the estimator sees wider shoulders).
        posture: distributions of its standing posture.
    """

    label: str
    body: Body
    position: tuple[float, float, float]
    heading: float
    gear: bool = True
    posture: PostureParams = field(default_factory=_diver_posture)

    def __post_init__(self):
        pos = np.asarray(self.position, dtype=float).reshape(-1)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InputError(f"position must be 3 finite numbers (north, east, down), got "
                             f"{self.position!r}", f"diver {self.label}")
        if not math.isfinite(float(self.heading)):
            raise InputError(f"heading must be a finite angle in radians, got {self.heading!r}",
                             f"diver {self.label}")
        object.__setattr__(self, "position", tuple(float(v) for v in pos))
        object.__setattr__(self, "heading", float(self.heading))

    @property
    def depth(self) -> float:
        """Depth of the torso centre (m)."""
        return self.position[2]

    @property
    def subject_id(self) -> int:
        """The ANSUR II subject the body comes from."""
        return self.body.subject_id


@dataclass(frozen=True)
class DiverMotion:
    """Small natural motion of a diver hovering in place.

    Each diver gets its own random phases and its periods scaled by a random
    factor in ``[1 / period_spread, period_spread]``.

    Attributes:
        sway_amplitude_m: horizontal drift amplitude, per axis.
        sway_period_s: its period.
        bob_amplitude_m: vertical amplitude (breathing changes buoyancy).
        bob_period_s: its period (a slow breath).
        heading_wander_rad: amplitude of the slow heading wander.
        heading_wander_period_s: its period.
        posture_period_s: time between the posture key frames the arms and
            legs move through (smoothly interpolated).
        period_spread: spread of the per-diver period factor (≥ 1).
        face_vehicle: divers turn to face the vehicle once it comes within
            ``attention_range_m`` (see :meth:`World.tell_vehicle`); off, they
            keep their own heading whatever the vehicle does.
        turn_rate_rad: how fast a diver turns to the vehicle, rad/s.
        attention_range_m: how close (horizontally, to the torso centre) the
            vehicle must be for a diver to turn to it.
    """

    sway_amplitude_m: float = 0.12
    sway_period_s: float = 9.0
    bob_amplitude_m: float = 0.06
    bob_period_s: float = 5.0
    heading_wander_rad: float = math.radians(8.0)
    heading_wander_period_s: float = 30.0
    posture_period_s: float = 0.8
    period_spread: float = 1.3
    face_vehicle: bool = False
    turn_rate_rad: float = math.radians(20.0)
    attention_range_m: float = 8.0

    def __post_init__(self):
        for name in ("sway_period_s", "bob_period_s", "heading_wander_period_s",
                     "posture_period_s", "turn_rate_rad", "attention_range_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"must be > 0, got {getattr(self, name)!r}", f"DiverMotion.{name}")
        for name in ("sway_amplitude_m", "bob_amplitude_m", "heading_wander_rad"):
            if not getattr(self, name) >= 0:
                raise InputError(f"must be >= 0, got {getattr(self, name)!r}", f"DiverMotion.{name}")
        if not self.period_spread >= 1:
            raise InputError(f"must be >= 1, got {self.period_spread!r}", "DiverMotion.period_spread")

    @classmethod
    def still(cls, **options) -> "DiverMotion":
        """No sway, bob or heading wander (postures still vary); ``options``
        set other fields (e.g. ``face_vehicle=True``)."""
        return cls(**{"sway_amplitude_m": 0.0, "bob_amplitude_m": 0.0, "heading_wander_rad": 0.0,
                      **options})


@dataclass(frozen=True)
class WorldState:
    """Every diver at one instant (arrays aligned with ``labels``).

    Attributes:
        time: the instant (s).
        labels: ``(D,)`` diver labels.
        points: ``(D, 20, 3)`` NED metres: the 17 joint centres (COCO order)
            then the :data:`EXTENT_POINTS` (head top, soles).
        position: ``(D, 3)`` NED torso centres (with motion).
        heading: ``(D,)`` NED yaw each diver faces (with motion).
        stature: ``(D,)`` metres.
    """

    time: float
    labels: tuple[str, ...]
    points: np.ndarray
    position: np.ndarray
    heading: np.ndarray
    stature: np.ndarray

    @property
    def keypoints(self) -> np.ndarray:
        """``(D, 17, 3)`` NED joint centres."""
        return self.points[:, :17]

    @property
    def extent(self) -> np.ndarray:
        """``(D, 3, 3)`` NED head top, left sole, right sole."""
        return self.points[:, 17:]


def body_for_subject(subject_id: int) -> Body:
    """The :class:`Body` of ANSUR II subject ``subject_id``."""
    table = load_ansur()
    rows = np.flatnonzero(table["subject_id"] == int(subject_id))
    if len(rows) == 0:
        raise InputError(f"is not in the ANSUR II table (expected one of its subject ids, "
                         f"e.g. {int(table['subject_id'][0])})", f"subject {subject_id}")
    return Body.from_ansur(table[rows[0]])


def _as_body(subject) -> Body:
    if isinstance(subject, Body):
        return subject
    if isinstance(getattr(subject, "body", None), Body):   # e.g. perception.synth.Subject
        return subject.body
    if isinstance(subject, (int, np.integer)) or (isinstance(subject, str) and subject.isdigit()):
        return body_for_subject(int(subject))
    raise InputError(f"is {subject!r} (expected an ANSUR II subject id or a Body)", "subjects")


class World:
    """Divers in the water, their motion and postures, as a function of time.

    Args:
        divers: the divers at rest.
        motion: their natural motion (and whether they turn to face the
            vehicle, :attr:`DiverMotion.face_vehicle`).
        seed: fixes motion phases, personal posture habits and postures.
        behaviour: divers tilting, swimming horizontally, turning away and
            their bubbles (:class:`drivers.sim.water.DiverBehaviour`); None:
            upright, facing, no bubbles.
    """

    def __init__(self, divers: Sequence[Diver], *, motion: DiverMotion = DiverMotion(),
                 seed: int = 0, behaviour: DiverBehaviour | None = None):
        self.divers = tuple(divers)
        labels = [d.label for d in self.divers]
        if len(set(labels)) != len(labels):
            raise InputError(f"diver labels must be unique, got {labels}", "divers")
        self.motion = motion
        self.seed = int(seed)
        n = len(self.divers)
        rng = np.random.default_rng([self.seed, 0])
        m = motion
        self._factor = np.exp(rng.uniform(-1, 1, (n, 4)) * math.log(m.period_spread))
        self._phase = rng.uniform(0, 2 * np.pi, (n, 4))
        self._omega = 2 * np.pi / (np.array([m.sway_period_s, m.sway_period_s, m.bob_period_s,
                                             m.heading_wander_period_s]) * self._factor)
        self._amplitude = np.array([m.sway_amplitude_m, m.sway_amplitude_m, m.bob_amplitude_m])
        self._habits = [sample_habits(1, rng, d.posture) for d in self.divers]
        self._dims = stack_bodies([d.body for d in self.divers]) if n else {}
        self._rest_position = np.array([d.position for d in self.divers], float).reshape(n, 3)
        self._rest_heading = np.array([d.heading for d in self.divers], float)
        self._gear = np.array([d.gear for d in self.divers], bool)
        # Height of each torso centre above its feet, standing at rest.
        self._centre_height = np.array(
            [d.body.rest_keypoints()[_TORSO, 1].mean() for d in self.divers]).reshape(n)
        self._stature = np.array([d.body.stature for d in self.divers]).reshape(n)
        self._head_above_ears = np.array([d.body.stature - d.body.ear_height
                                          for d in self.divers]).reshape(n)
        # (D, 2, 4): upper arm, upper arm, thigh, thigh; forearm, forearm, shank, shank.
        self._segment = np.array([[[b.upper_arm, b.upper_arm, b.thigh, b.thigh],
                                   [b.forearm, b.forearm, b.shank, b.shank]]
                                  for b in (d.body for d in self.divers)]).reshape(n, 2, 4)
        self._blocks: dict[int, np.ndarray] = {}
        # Facing the vehicle: at each time told, the divers' facing (before
        # the wander) and the vehicle's (north, east) from then on.
        self._told_times: list[float] = []
        self._told_facing: list[np.ndarray] = []
        self._told_vehicle: list[np.ndarray] = []
        self._facing_forgot = False
        # One-entry memo of the divers' motion at the last instant asked for:
        # a tick asks for the same instant several times (camera culling,
        # posing, telling the vehicle's position). Keyed by time and a count
        # of changes to the facing history, so a new tell invalidates it.
        self._history_version = 0
        self._motion_memo: tuple | None = None
        self.behaviour = behaviour if behaviour is not None and behaviour.active else None
        self._init_behaviour()
        head_clearance = self._rest_position[:, 2] - (self._stature - self._centre_height)
        for diver, clearance in zip(self.divers, head_clearance):
            if clearance < m.bob_amplitude_m:
                raise InputError(f"is too shallow: the head would break the surface (torso centre "
                                 f"at {diver.depth:.2f} m, expected deeper than "
                                 f"{diver.depth - clearance + m.bob_amplitude_m:.2f} m)",
                                 f"diver {diver.label} depth")

    # ------------------------------------------------------------ building

    @classmethod
    def generate(cls, n_divers: int = 3, *, seed: int = 0,
                 subjects: Sequence[int | Body] | None = None,
                 labels: Sequence[str] | None = None,
                 vehicle_start: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
                 distance_range: tuple[float, float] = (3.0, 8.0),
                 depth: float = 2.5, depth_jitter_m: float = 0.3,
                 bearing_jitter_deg: float = 20.0, facing_jitter_deg: float = 15.0,
                 sex: str | None = None, gear: bool = True,
                 motion: DiverMotion = DiverMotion(), arc_deg: float = 360.0,
                 postures: Sequence[PostureParams] | None = None,
                 gears: Sequence[bool] | None = None,
                 behaviour: DiverBehaviour | None = None) -> "World":
        """Place divers around the vehicle's start so it has to search for them.

        Bearings from the start are spread evenly around the circle (a random
        rotation, each jittered), so with three divers at most one can be in a
        ≤ 80° camera view at the start; distances are uniform in
        ``distance_range``; each diver faces the start position, give or take
        ``facing_jitter_deg``.

        Args:
            n_divers: how many (ignored when ``subjects`` is given).
            seed: fixes subjects, placement and motion.
            subjects: ANSUR II subject ids, :class:`Body` objects or objects
                with ``body`` and ``label`` attributes (the
                :class:`perception.synth.Subject` of a synthetic training
                set, so pre-trained models know these divers); default: drawn
                at random from the ANSUR table (``sex`` restricts the draw).
            labels: names; default the subjects' ``label`` attributes, else
                ``diver_1`` … ``diver_n``.
            vehicle_start: ``(north, east, down, yaw)`` of the vehicle.
            distance_range: horizontal distance from the start, metres.
            depth: torso-centre depth, metres, jittered by ``depth_jitter_m``.
            bearing_jitter_deg, facing_jitter_deg: placement randomness.
            gear: divers wear BCD and tank.
            motion: their natural motion.
            arc_deg: the people stand within this arc of bearings (360:
                evenly around the start; less: several in view at once).
            postures, gears: per person, instead of a diver's posture and ``gear``
                (e.g. swimmers: no gear, a swimmer's posture).
            behaviour: attitude and bubbles (see :class:`World`).
        """
        rng = np.random.default_rng([int(seed), 1])
        if subjects is None:
            if not isinstance(n_divers, (int, np.integer)) or n_divers < 0:
                raise InputError(f"is {n_divers!r} (expected a whole number >= 0)", "n_divers")
            bodies = [Body.from_ansur(row) for row in sample_subjects(int(n_divers), rng, sex)]
        else:
            bodies = [_as_body(s) for s in subjects]
        n = len(bodies)
        if labels is None and subjects is not None and all(
                isinstance(getattr(s, "label", None), str) for s in subjects):
            labels = [s.label for s in subjects]
        if labels is None:
            labels = [f"diver_{i + 1}" for i in range(n)]
        labels = [str(label) for label in labels]
        if len(labels) != n:
            raise InputError(f"has {len(labels)} labels for {n} divers (expected one each)", "labels")
        lo, hi = (float(v) for v in distance_range)
        if not 0 < lo <= hi:
            raise InputError(f"is {distance_range!r} (expected 0 < min <= max metres)",
                             "distance_range")
        start = np.asarray(vehicle_start, dtype=float).reshape(-1)
        if start.shape != (4,) or not np.all(np.isfinite(start)):
            raise InputError(f"is {vehicle_start!r} (expected north, east, down, yaw)",
                             "vehicle_start")
        spacing = (2 * np.pi / max(n, 1) if arc_deg >= 360
                   else math.radians(arc_deg) / max(n - 1, 1))
        jitter = min(math.radians(bearing_jitter_deg), 0.45 * spacing)
        bearing = (rng.uniform(0, 2 * np.pi) + spacing * np.arange(n)
                   + rng.uniform(-jitter, jitter, n))
        distance = rng.uniform(lo, hi, n)
        down = depth + rng.uniform(-depth_jitter_m, depth_jitter_m, n)
        north = start[0] + distance * np.cos(bearing)
        east = start[1] + distance * np.sin(bearing)
        facing = bearing + np.pi + np.radians(rng.uniform(-facing_jitter_deg, facing_jitter_deg, n))
        extra = {}
        divers = []
        for i in range(n):
            if postures is not None:
                extra["posture"] = postures[i]
            divers.append(Diver(labels[i], bodies[i], (north[i], east[i], down[i]),
                                float(np.mod(facing[i] + np.pi, 2 * np.pi) - np.pi),
                                gear=gear if gears is None else bool(gears[i]), **extra))
        return cls(divers, motion=motion, seed=seed, behaviour=behaviour)

    # ----------------------------------------------------------- behaviour

    def _init_behaviour(self) -> None:
        """Per-diver, per-slot attitude and bubble draws (own stream: the
        other draws are the same with or without behaviour)."""
        b, n = self.behaviour, len(self.divers)
        self._attitude_memo: tuple | None = None
        if b is None:
            return
        rng = np.random.default_rng([self.seed, 5])
        k = BEHAVIOUR_SLOTS
        away = rng.random((n, k)) < b.turn_away_rate
        away_angle = np.radians(rng.uniform(100.0, 180.0, (n, k))) * rng.choice([-1.0, 1.0], (n, k))
        horizontal = rng.random((n, k)) < b.horizontal_rate
        pitch = np.radians(rng.normal(0.0, b.tilt_deg, (n, k)))
        roll = np.radians(rng.normal(0.0, b.tilt_deg / 2, (n, k)))
        pitch = np.where(horizontal, math.radians(HORIZONTAL_PITCH_DEG), pitch)
        self._slot_turn = np.where(away, away_angle, 0.0)
        self._slot_pitch, self._slot_roll = pitch, roll
        self._slot_offset = rng.uniform(0.0, 1.0, n)   # slots start at a different time per diver
        self._bubble_slot = rng.random((n, k)) < b.bubble_rate
        self._breath_factor = np.exp(rng.uniform(-0.15, 0.15, n))
        self._breath_phase = rng.uniform(0.0, 1.0, n)

    def _attitude(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(turn, pitch, roll)`` ``(D,)`` radians at ``t``: each slot's values,
        moved to the next slot's with a smoothstep over the last 30 % of a slot."""
        memo = self._attitude_memo
        if memo is not None and memo[0] == t:
            return memo[1]
        b = self.behaviour
        phase = t / b.period_s + self._slot_offset
        k0 = np.floor(phase).astype(np.int64)
        w = np.clip((phase - k0 - 0.7) / 0.3, 0.0, 1.0)
        w = w * w * (3 - 2 * w)
        rows = np.arange(len(self.divers))
        i0, i1 = k0 % BEHAVIOUR_SLOTS, (k0 + 1) % BEHAVIOUR_SLOTS
        out = tuple((1 - w) * a[rows, i0] + w * a[rows, i1]
                    for a in (self._slot_turn, self._slot_pitch, self._slot_roll))
        self._attitude_memo = (t, out)   # a tick asks for the same instant several times
        return out

    def bubbles(self, t: float, index: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """``(D,)``: whether each diver's exhaled bubbles hide its head and
        shoulders from the camera at ``t`` (all False without bubbles)."""
        n = len(self.divers)
        b = self.behaviour
        if b is None or not b.bubble_rate:
            out = np.zeros(n, bool)
        else:
            breath = float(t) / (b.breath_period_s * self._breath_factor) + self._breath_phase
            k = np.floor(breath).astype(np.int64)
            active = (breath - k) * (b.breath_period_s * self._breath_factor) < b.bubble_duration_s
            out = active & self._bubble_slot[np.arange(n), k % BEHAVIOUR_SLOTS]
        return out if index is None else out[np.asarray(index, dtype=int).reshape(-1)]

    # ------------------------------------------------------------- queries

    def __len__(self) -> int:
        return len(self.divers)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(d.label for d in self.divers)

    def diver(self, label: str) -> Diver:
        """The diver called ``label``."""
        for d in self.divers:
            if d.label == label:
                return d
        raise InputError(f"is not in the world (expected one of {list(self.labels)})",
                         f"diver {label}")

    def _block(self, b: int) -> np.ndarray:
        """Body-frame keypoints ``(KNOT_BLOCK, D, 17, 3)`` of posture key
        frames ``b·KNOT_BLOCK …`` for every diver (seeded by diver and block,
        computed in one vectorised call, cached)."""
        if b not in self._blocks:
            if len(self._blocks) > 64:
                self._blocks.clear()
            n, k = len(self), KNOT_BLOCK
            out = np.empty((k, n, 17, 3))
            groups: dict[PostureParams, list[int]] = {}
            for i, d in enumerate(self.divers):
                groups.setdefault(d.posture, []).append(i)
            for posture, idx in groups.items():
                per_diver = [sample_pose_angles(
                    k, np.random.default_rng([self.seed, 2, i, b & 0xFFFFFFFF, (b >> 32) & 0xFFFFFFFF]),
                    posture, self._habits[i]) for i in idx]
                angles = PoseAngles(**{f: np.concatenate([getattr(a, f) for a in per_diver])
                                       for f in PoseAngles.__dataclass_fields__})
                sel = np.repeat(np.array(idx), k)
                kps = pose_keypoints({name: v[sel] for name, v in self._dims.items()}, angles,
                                     gear=self._gear[sel], posture=posture)
                out[:, idx] = kps.reshape(len(idx), k, 17, 3).transpose(1, 0, 2, 3)
            self._blocks[b] = out
        return self._blocks[b]

    def _knot(self, k: int) -> np.ndarray:
        """Body-frame keypoints ``(D, 17, 3)`` of posture key frame ``k``."""
        return self._block(k // KNOT_BLOCK)[k % KNOT_BLOCK]

    def body_keypoints(self, t: float) -> np.ndarray:
        """Every diver's body-frame joint centres ``(D, 17, 3)`` at ``t``.

        Postures are drawn by the perception core's sampler at key frames
        ``posture_period_s`` apart and blended with a smoothstep in between.
        Blending joint positions (a few array operations per frame, where
        re-posing from blended angles would cost far more) shortens limbs on
        the chord by up to ~2 %; every limb segment is therefore stretched
        back to the body's own length, joint by joint down each limb, so the
        anthropometry a camera sees is exactly the body's at every instant.
        """
        if not self.divers:
            return np.zeros((0, 17, 3))
        phase = t / self.motion.posture_period_s
        k0 = math.floor(phase)
        w = phase - k0
        w = w * w * (3 - 2 * w)
        kps = (1 - w) * self._knot(k0) + w * self._knot(k0 + 1)
        for parent, child, length in ((_CHAIN_PARENT[0], _CHAIN_CHILD[0], self._segment[:, 0]),
                                      (_CHAIN_PARENT[1], _CHAIN_CHILD[1], self._segment[:, 1])):
            bone = kps[:, child] - kps[:, parent]                        # (D, 4, 3)
            norm = np.sqrt(np.einsum("dsk,dsk->ds", bone, bone))
            kps[:, child] = kps[:, parent] + bone * (length / norm)[..., None]
        return kps

    def tell_vehicle(self, t: float, position: Sequence[float]) -> None:
        """The vehicle is at ``position`` from time ``t`` on.

        Only the horizontal ``(north, east)`` is used (a ``(north, east,
        down, yaw)`` pose is accepted as is). With
        :attr:`DiverMotion.face_vehicle` off this does nothing. Times must
        not go back; telling the same time again replaces the position.

        Raises:
            InputError: a position that is not finite numbers, or ``t``
                earlier than the last time told.
        """
        if not self.motion.face_vehicle or not self.divers:
            return
        t = float(t)
        where = np.asarray(position, dtype=float).reshape(-1)[:2]
        if where.shape != (2,) or not all(map(math.isfinite, (*where.tolist(), t))):
            raise InputError(f"is {position!r} at t={t!r} (expected finite north, east metres "
                             "at a finite time)", "World.tell_vehicle position")
        times = self._told_times
        if times and t < times[-1]:
            raise InputError(f"is {t:g} s (expected no earlier than the last time told, "
                             f"{times[-1]:g} s)", "World.tell_vehicle t")
        if times and t == times[-1]:
            self._told_vehicle[-1] = where
            self._history_changed(t)
            return
        _, _, facing = self._motion(t)  # where the turn so far got
        self._history_changed(t)
        times.append(t)
        self._told_facing.append(facing)
        self._told_vehicle.append(where)
        if len(times) > FACING_HISTORY:
            for history in (times, self._told_facing, self._told_vehicle):
                del history[:len(history) - FACING_HISTORY]
            self._facing_forgot = True

    def _history_changed(self, t: float) -> None:
        """A tell at ``t`` changed the facing history: the memo holds only for ``t``
        itself (a new turn starts there, so the headings at ``t`` are unchanged)."""
        self._history_version += 1
        memo = self._motion_memo
        if memo is not None and memo[0][0] == t:
            self._motion_memo = ((t, self._history_version), memo[1])

    def _sway(self, t: float) -> np.ndarray:
        return np.sin(self._omega * float(t) + self._phase)  # (D, 4): sway N, sway E, bob, heading

    def _facing(self, t: float, wave: np.ndarray) -> np.ndarray:
        """Headings ``(D,)`` before the wander: the rest headings, or turned
        toward the vehicle from the last time told before ``t``."""
        k = bisect.bisect_right(self._told_times, t) - 1
        if k < 0:  # before the vehicle was first told (or before the oldest time kept)
            return self._told_facing[0] if self._facing_forgot else self._rest_heading
        # Plain float arithmetic over the few divers: it runs every tick, and
        # numpy's per-call overhead on (D,) arrays cost 6x as much.
        vehicle_n, vehicle_e = self._told_vehicle[k].tolist()
        step = self.motion.turn_rate_rad * (t - self._told_times[k])
        reach = self.motion.attention_range_m
        amp_n, amp_e = self._amplitude[:2].tolist()
        out = []
        for heading, (rest_n, rest_e), (wave_n, wave_e) in zip(
                self._told_facing[k].tolist(), self._rest_position[:, :2].tolist(), wave[:, :2].tolist()):
            off_n, off_e = vehicle_n - (rest_n + wave_n * amp_n), vehicle_e - (rest_e + wave_e * amp_e)
            if math.hypot(off_n, off_e) <= reach:
                turn = (math.atan2(off_e, off_n) - heading + math.pi) % math.tau - math.pi
                heading += min(max(turn, -step), step)
            out.append(heading)
        return np.array(out)

    def _motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(wave, torso centres, facing before the wander)`` at ``t`` (memoised, read-only)."""
        key = (t, self._history_version)
        memo = self._motion_memo
        if memo is not None and memo[0] == key:
            return memo[1]
        wave = self._sway(t)
        position = self._rest_position + wave[:, :3] * self._amplitude
        facing = self._facing(t, wave) if self._told_times else self._rest_heading
        for a in (wave, position, facing):
            a.setflags(write=False)
        self._motion_memo = (key, (wave, position, facing))
        return wave, position, facing

    def centres(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Torso centres ``(D, 3)`` (NED) and headings ``(D,)`` at ``t``,
        cheaply (no postures): what a camera needs to cull divers out of view."""
        wave, position, facing = self._motion(float(t))
        heading = facing + self.motion.heading_wander_rad * wave[:, 3]
        if self.behaviour is not None and self.behaviour.turn_away_rate:
            heading = heading + self._attitude(float(t))[0]
        return position, heading

    def state(self, t: float, index: Sequence[int] | np.ndarray | None = None) -> WorldState:
        """The divers at time ``t`` (vectorised over divers).

        Args:
            t: the instant.
            index: which divers (positions in :attr:`divers`); default all.
        """
        t = float(t)
        position, heading = self.centres(t)
        body_kps = self.body_keypoints(t)
        labels, stature = self.labels, self._stature
        centre_height, head_above_ears = self._centre_height, self._head_above_ears
        if index is not None:
            index = np.asarray(index, dtype=int).reshape(-1)
            position, heading, body_kps = position[index], heading[index], body_kps[index]
            labels = tuple(labels[i] for i in index)
            stature, centre_height = stature[index], centre_height[index]
            head_above_ears = head_above_ears[index]
        n = len(labels)

        # Body-frame points: the 17 joint centres, then the head top and the
        # soles under the ankles.
        body = np.empty((n, 20, 3))
        body[:, :17] = body_kps
        # Head top: above the ears by the body's tragion-to-top height (moves with the head).
        body[:, 17] = (body_kps[:, KP["left_ear"]] + body_kps[:, KP["right_ear"]]) / 2
        body[:, 17, 1] += head_above_ears
        body[:, 18:] = body[:, [KP["left_ankle"], KP["right_ankle"]]]
        body[:, 18:, 1] = 0.0

        # Rows: where the body's x (left), y (up), z (forward) point in NED.
        c, s = np.cos(heading), np.sin(heading)
        axes = np.zeros((n, 3, 3))
        axes[:, 0, 0], axes[:, 0, 1] = s, -c
        axes[:, 1, 2] = -1.0
        axes[:, 2, 0], axes[:, 2, 1] = c, s
        if self.behaviour is not None and self.behaviour.attitude:
            # Pitch (lean forward, about the diver's left axis) then roll
            # (about its forward axis), around the torso centre.
            _, pitch, roll = self._attitude(t)
            if index is not None:
                pitch, roll = pitch[index], roll[index]
            left, up, fwd = axes[:, 0], axes[:, 1], axes[:, 2]
            cp, sp = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
            up, fwd = up * cp + fwd * sp, fwd * cp - up * sp
            cr, sr = np.cos(roll)[:, None], np.sin(roll)[:, None]
            left, up = left * cr - up * sr, up * cr + left * sr
            axes = np.stack([left, up, fwd], axis=1)
            origin = position - centre_height[:, None] * up
        else:
            origin = position.copy()
            origin[:, 2] += centre_height
        world = body @ axes + origin[:, None]
        return WorldState(t, labels, world, position, heading, stature)


__all__ = ["Diver", "DiverMotion", "EXTENT_POINTS", "FACING_HISTORY", "World", "WorldState",
           "body_for_subject"]
