"""The simulated divers of a mission: who is in the water, where, and where they look.

:func:`build_world` turns a mission's ``simulator:`` and ``world.divers``
sections into a :class:`drivers.sim.world.World` of real ANSUR II bodies:

- ``bodies: models`` — the people the pre-trained models were trained on,
  by label (``subjects.json`` of the models directory), so the offline
  framework meets the divers it knows;
- ``bodies: ansur`` — other ANSUR II people (never one of the training set),
  drawn from the mission seed; online missions meet strangers.

Without ``world.divers`` they are placed around the vehicle's start by
:meth:`World.generate` (seeded bearings spread around the circle and
distances, each facing the start). :class:`AttentiveWorld` adds what divers
working with a robot do: they turn to face it as it comes near.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from drivers.sim.world import Diver, DiverMotion, World
from perception.errors import InputError

from ..spec import MissionSpec
from .models import SUBJECTS_FILE, load_subjects

#: Offset of the random stream that draws ANSUR II people (placement and
#: motion use the World's own streams of the mission seed).
PEOPLE_STREAM = 3

VehiclePose = tuple[float, float, float, float]


class AttentiveWorld(World):
    """A :class:`~drivers.sim.world.World` whose divers turn to face the vehicle.

    Once :meth:`attend` gave it the vehicle's pose, a diver whose torso is
    within ``attention_range_m`` of the vehicle turns toward it at up to
    ``turn_rate_rad`` per second, and keeps its last heading when the vehicle
    is farther; the world's natural heading wander stays on top. Headings
    advance with the times asked for (the camera asks in order), so in
    lock-step the world is a pure function of time and the vehicle's path.
    """

    def attend(self, vehicle_pose: Callable[[], VehiclePose | None], turn_rate_rad: float,
               attention_range_m: float) -> None:
        """Make the divers turn to the vehicle whose ``(north, east, down, yaw)``
        ``vehicle_pose()`` returns (None while unknown)."""
        self._vehicle_pose = vehicle_pose
        self._turn_rate = float(turn_rate_rad)
        self._attention_range = float(attention_range_m)
        self._facing = np.array([d.heading for d in self.divers], float)
        self._facing_time: float | None = None

    def centres(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        position, heading = super().centres(t)
        if getattr(self, "_vehicle_pose", None) is None or not self.divers:
            return position, heading
        wander = heading - np.array([d.heading for d in self.divers], float)
        t = float(t)
        if self._facing_time is None:
            self._facing_time = t
        elif t > self._facing_time:
            pose = self._vehicle_pose()
            if pose is not None:
                offset = np.asarray(pose[:2], float) - position[:, :2]
                near = np.hypot(offset[:, 0], offset[:, 1]) <= self._attention_range
                turn = np.remainder(np.arctan2(offset[:, 1], offset[:, 0]) - self._facing + np.pi,
                                    2 * np.pi) - np.pi
                step = self._turn_rate * (t - self._facing_time)
                self._facing = np.where(near, self._facing + np.clip(turn, -step, step),
                                        self._facing)
            self._facing_time = t
        return position, self._facing + wander


@functools.lru_cache(maxsize=1)
def _ansur():
    """The ANSUR II table and a subject id → row index map (read once)."""
    from perception.body import load_ansur

    table = load_ansur()
    return table, {int(s): i for i, s in enumerate(table["subject_id"])}


def body_of(subject_id: int, where: str):
    """The :class:`perception.body.Body` of ANSUR II subject ``subject_id``."""
    from perception.body import Body

    table, rows = _ansur()
    if int(subject_id) not in rows:
        raise InputError(f"found ANSUR II subject {subject_id}, expected a subject id of the "
                         f"bundled table (e.g. {int(table['subject_id'][0])})", where)
    return Body.from_ansur(table[rows[int(subject_id)]])


def draw_people(count: int, rng: np.random.Generator, exclude: set[int]) -> list[int]:
    """``count`` different ANSUR II subject ids, none of ``exclude``."""
    table, _ = _ansur()
    ids = np.asarray(table["subject_id"], dtype=int)
    pool = ids[~np.isin(ids, sorted(exclude))]
    return [int(i) for i in rng.choice(pool, size=count, replace=False)]


def body_source(spec: MissionSpec) -> str:
    """``'models'`` or ``'ansur'``: who the simulated divers are."""
    return spec.simulator.bodies or ("models" if spec.framework == "offline" else "ansur")


def build_world(spec: MissionSpec) -> tuple[AttentiveWorld, dict[str, int]]:
    """The divers of a mission: ``(world, {label: ANSUR II subject id})``.

    Raises:
        InputError: a label the models' ``subjects.json`` does not know (with
            ``bodies: models``), more divers than the models know, an unknown
            subject id, a diver too shallow to stand in the water.
    """
    sim, p = spec.simulator, spec.parameters
    source = body_source(spec)
    has_subjects = (spec.models_path / SUBJECTS_FILE).is_file()
    known = load_subjects(spec.models_path) if source == "models" or has_subjects else {}
    training = {e["ansur_subject_id"] for e in known.values()}
    if source != "models":
        known = {}
    rng = np.random.default_rng([p.seed, PEOPLE_STREAM])
    motion = DiverMotion() if sim.motion == "natural" else DiverMotion.still()

    def known_subject(label: str, where: str) -> int:
        if label not in known:
            raise InputError(f"found {label!r}, expected one of the people the models were "
                             f"trained on: {', '.join(sorted(known))} (simulator.bodies: models)",
                             spec.where(where))
        return known[label]["ansur_subject_id"]

    if spec.world.divers is not None:
        placed = spec.world.divers
        chosen: list[int | None] = []
        for i, d in enumerate(placed):
            if d.subject is not None:
                chosen.append(d.subject)
            elif source == "models":
                key = "appears_as" if d.appears_as else "label"
                chosen.append(known_subject(d.appears_as or d.label, f"world.divers[{i}].{key}"))
            else:
                chosen.append(None)
        fresh = iter(draw_people(chosen.count(None), rng, training | {s for s in chosen if s}))
        subjects = [s if s is not None else next(fresh) for s in chosen]
        divers = []
        for i, (d, subject) in enumerate(zip(placed, subjects)):
            bearing = math.radians(d.bearing_deg)
            divers.append(Diver(d.label, body_of(subject, spec.where(f"world.divers[{i}]")),
                                (d.distance * math.cos(bearing), d.distance * math.sin(bearing),
                                 sim.depth + d.depth),
                                math.remainder(bearing + math.pi, math.tau)))  # facing the start
        return AttentiveWorld(divers, motion=motion, seed=p.seed), \
            {d.label: s for d, s in zip(placed, subjects)}

    if source == "models":
        if sim.divers is not None:
            labels = list(sim.divers)
            subjects = [known_subject(label, f"simulator.divers[{i}]")
                        for i, label in enumerate(labels)]
        else:
            pool = sorted(label for label, e in known.items() if e["role"] == "diver")
            if len(pool) < p.divers:
                raise InputError(f"found {p.divers} divers, expected at most the {len(pool)} "
                                 f"divers the models know ({', '.join(pool)}), or list them in "
                                 "simulator.divers", spec.where("parameters.divers"))
            labels = pool[:p.divers]
            subjects = [known[label]["ansur_subject_id"] for label in labels]
    else:
        count = len(sim.divers) if sim.divers is not None else p.divers
        subjects = draw_people(count, rng, training)
        labels = list(sim.divers) if sim.divers is not None else [f"ansur_{s}" for s in subjects]
    if len(set(labels)) != len(labels):
        raise InputError(f"found {labels}, expected each diver once",
                         spec.where("simulator.divers"))
    world = AttentiveWorld.generate(
        subjects=[body_of(s, "simulator.divers") for s in subjects], labels=labels, seed=p.seed,
        vehicle_start=(0.0, 0.0, sim.depth, 0.0), distance_range=(sim.distance_min, sim.distance_max),
        depth=sim.depth, depth_jitter_m=sim.depth_jitter, facing_jitter_deg=sim.facing_jitter_deg,
        motion=motion)
    return world, dict(zip(labels, subjects))
