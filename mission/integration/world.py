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
distances, each facing the start). With ``simulator.face_vehicle`` they do
what divers working with a robot do and turn to face it as it comes near
(:attr:`drivers.sim.world.DiverMotion.face_vehicle`; the sim perception
backend tells the world where the vehicle is).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from drivers.sim.water import DEFAULT_PRESET, WaterConditions, preset
from drivers.sim.world import Diver, DiverMotion, World
from perception.body import PostureParams
from perception.errors import InputError

from ..preflight import body_source  # noqa: F401 (re-exported)
from ..declarations import MissionSpec
from .models import SUBJECTS_FILE, load_subjects

#: Offset of the random stream that draws ANSUR II people (placement and
#: motion use the World's own streams of the mission seed).
PEOPLE_STREAM = 3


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


#: The ``simulator:`` knobs named as :class:`WaterConditions` fields, where the names differ.
_KNOB_FIELDS = {"visibility": "visibility_m", "pose_max_range": "pose_max_range_m"}
#: Offset of the random stream that draws the strangers and swimmers and mixes them in.
STRANGER_STREAM = 4


def preset_name(spec: MissionSpec) -> str:
    """``simulator.preset``, or the simulator's default preset when the mission names none."""
    return spec.simulator.preset or DEFAULT_PRESET


def water_conditions(spec: MissionSpec) -> WaterConditions:
    """``simulator.preset`` with every knob the mission sets on its own."""
    sim = spec.simulator
    knobs = {}
    for f in dataclasses.fields(WaterConditions):
        key = next((k for k, v in _KNOB_FIELDS.items() if v == f.name), f.name)
        knobs[f.name] = getattr(sim, key)
    try:
        return preset(preset_name(spec)).replace(**knobs)
    except InputError as exc:
        raise InputError(str(exc.args[0]) if exc.args else str(exc),
                         spec.where("simulator")) from None


def diver_motion(spec: MissionSpec) -> DiverMotion:
    """The divers' motion of ``simulator:``: natural or still, facing the vehicle or not."""
    sim = spec.simulator
    facing = {"face_vehicle": sim.face_vehicle, "turn_rate_rad": math.radians(sim.turn_rate_deg),
              "attention_range_m": sim.attention_range}
    return DiverMotion(**facing) if sim.motion == "natural" else DiverMotion.still(**facing)


def build_world(spec: MissionSpec) -> tuple[World, dict[str, int]]:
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
    motion = diver_motion(spec)
    water = water_conditions(spec)
    behaviour = water.behaviour()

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
        return World(divers, motion=motion, seed=p.seed, behaviour=behaviour), \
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
    diver_posture = PostureParams.for_role("diver")
    postures, gears = [diver_posture] * len(labels), [True] * len(labels)
    extra = water.strangers + water.swimmers
    if extra:
        # Strangers (in gear) and swimmers (no gear): people nobody trained on,
        # mixed in among the divers at random places of the arc.
        others = np.random.default_rng([p.seed, STRANGER_STREAM])
        strangers = draw_people(extra, others, training | set(subjects))
        labels = labels + [f"stranger_{i + 1}" for i in range(water.strangers)] \
            + [f"stranger_swimmer_{i + 1}" for i in range(water.swimmers)]
        subjects = subjects + strangers
        postures += [diver_posture] * water.strangers + \
            [PostureParams.for_role("swimmer")] * water.swimmers
        gears += [True] * water.strangers + [False] * water.swimmers
        order = others.permutation(len(labels))
        labels, subjects = [labels[i] for i in order], [subjects[i] for i in order]
        postures, gears = [postures[i] for i in order], [gears[i] for i in order]
    world = World.generate(
        subjects=[body_of(s, "simulator.divers") for s in subjects], labels=labels, seed=p.seed,
        vehicle_start=(0.0, 0.0, sim.depth, 0.0), distance_range=(sim.distance_min, sim.distance_max),
        depth=sim.depth, depth_jitter_m=sim.depth_jitter, facing_jitter_deg=sim.facing_jitter_deg,
        motion=motion, arc_deg=water.arc_deg, postures=postures if extra else None,
        gears=gears if extra else None, behaviour=behaviour)
    return world, dict(zip(labels, subjects))


def role_of(label: str) -> str:
    """``'stranger'`` for the people :func:`build_world` adds (nobody trained on
    them), else ``'diver'``."""
    return "stranger" if label.startswith("stranger_") else "diver"
