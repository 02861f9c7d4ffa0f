"""Builds a mission's parts from its file: clock, vehicle, perception, models.

Each part comes from a registry keyed by the name in the YAML
(``vehicle.driver``, ``perception.backend``), so the mission runtime never
hard-codes hardware: this module registers the ``scripted`` entries (the
kinematic test world of :mod:`mission.scripted`); the simulator and robot
integrations add ``mavlink``, ``sim``, ``mediapipe``, ``onnx`` with
:func:`register_vehicle` / :func:`register_perception` (builders import
their heavy dependencies lazily).

Builders receive ``(spec, clock, shared)``; ``shared`` is one dict per
mission, for parts that must see the same world (the scripted vehicle and
camera, or a simulator's vehicle and camera).
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.clock import Clock, RealClock, SimClock
from drivers.vehicle import Vehicle
from perception.errors import InputError

from .ports import IdentityModels, ModelTrainer, PerceptionPort
from .fields import abbreviate
from .spec import MissionSpec, ModelCheck, manifest_model_check

VehicleBuilder = Callable[[MissionSpec, Clock, dict], Vehicle]
PerceptionBuilder = Callable[[MissionSpec, Clock, dict], PerceptionPort]
ModelsBuilder = Callable[[MissionSpec, Clock, dict], IdentityModels]
TrainerBuilder = Callable[[MissionSpec, Clock, dict], ModelTrainer]

#: Names the mission format accepts even before their builder is registered
#: (validation passes; running says the part is not available).
PLANNED_VEHICLE_DRIVERS = ("mavlink", "scripted")
PLANNED_PERCEPTION_BACKENDS = ("sim", "mediapipe", "onnx", "scripted")

VEHICLES: dict[str, VehicleBuilder] = {}
PERCEPTION: dict[str, PerceptionBuilder] = {}
#: Offline identity models and online trainers, keyed by perception backend.
MODELS: dict[str, ModelsBuilder] = {}
TRAINERS: dict[str, TrainerBuilder] = {}
#: Models-directory check per perception backend (None: no files needed);
#: backends not listed use :func:`mission.spec.manifest_model_check`.
MODEL_CHECKS: dict[str, ModelCheck | None] = {}
#: Clock of ``parameters.clock: auto`` per vehicle driver (default: real).
AUTO_CLOCKS: dict[str, str] = {"scripted": "simulated"}


def register_vehicle(name: str, builder: VehicleBuilder) -> None:
    VEHICLES[name] = builder


def register_perception(name: str, builder: PerceptionBuilder, *,
                        models: ModelsBuilder | None = None,
                        trainer: TrainerBuilder | None = None,
                        model_check: ModelCheck | None | object = manifest_model_check) -> None:
    """Register a perception backend with the models and trainer that go with it."""
    PERCEPTION[name] = builder
    if models is not None:
        MODELS[name] = models
    if trainer is not None:
        TRAINERS[name] = trainer
    MODEL_CHECKS[name] = model_check  # type: ignore[assignment]


def vehicle_driver_names() -> tuple[str, ...]:
    return tuple(dict.fromkeys([*PLANNED_VEHICLE_DRIVERS, *VEHICLES]))


def perception_backend_names() -> tuple[str, ...]:
    return tuple(dict.fromkeys([*PLANNED_PERCEPTION_BACKENDS, *PERCEPTION]))


def model_check_for(spec: MissionSpec) -> ModelCheck | None:
    """The models-directory check of the mission's perception backend.

    A backend that uses a models directory needs one that exists, in both
    frameworks (online missions train on its embeddings): a mission never
    trains or writes models of its own accord, wherever its path points.
    """
    check = MODEL_CHECKS.get(spec.perception.backend, manifest_model_check)
    if check is None:
        return None

    def existing_then(models_dir: Path, model: str, framework: str):
        try:
            exists = models_dir.is_dir() or models_dir.exists()
        except (OSError, ValueError) as exc:  # too long a name, a NUL byte
            return (f"{abbreviate(str(models_dir))!r}, which cannot be a path ({exc})",
                    "a directory of trained models")
        if not exists:
            return (f"{abbreviate(os.path.normpath(models_dir), 300)!r}, which does not exist",
                    "a directory of trained models: the repository's models/ (give its path), "
                    "or make one as models/README.md says (diverid synth --out synth; diverid "
                    "train --data synth/train.csv --out DIR; python -m "
                    "mission.integration.models subjects synth/train.csv DIR)")
        try:
            return check(models_dir, model, framework)
        except (OSError, ValueError) as exc:
            return (f"{abbreviate(str(models_dir))!r}, which cannot be read ({exc})",
                    "a readable directory of trained models")

    return existing_then


# --------------------------------------------------------------------------- preflight

#: Checks :func:`mission.spec.load_mission` runs on a valid mission (so that
#: ``diverid validate`` rejects everything ``diverid run`` would, before
#: anything is built): ``check(spec) -> [InputError, ...]``. Each mirrors a
#: rule a builder enforces when the part is made.
PREFLIGHT: list[Callable[[MissionSpec], list[InputError]]] = []


def register_preflight(check: Callable[[MissionSpec], list[InputError]]) -> None:
    PREFLIGHT.append(check)


def preflight(spec: MissionSpec) -> list[InputError]:
    """Every problem the registered checks find in a loaded mission."""
    errors: list[InputError] = []
    for check in PREFLIGHT:
        errors.extend(check(spec))
    return errors


def _clock_choice(spec: MissionSpec) -> str:
    choice = spec.parameters.clock
    return AUTO_CLOCKS.get(spec.vehicle.driver, "real") if choice == "auto" else choice


def _check_available(spec: MissionSpec) -> list[InputError]:
    """The parts exist in this installation, and go together."""
    errors = []
    if spec.vehicle.driver not in VEHICLES:
        errors.append(_unavailable(spec, "vehicle.driver", spec.vehicle.driver, VEHICLES))
    backend = spec.perception.backend
    if backend not in PERCEPTION:
        errors.append(_unavailable(spec, "perception.backend", backend, PERCEPTION))
    elif spec.framework == "offline" and backend not in MODELS:
        errors.append(_unavailable(spec, "perception.backend", backend, MODELS))
    elif spec.framework == "online" and backend not in TRAINERS:
        errors.append(_unavailable(spec, "perception.backend", backend, TRAINERS))
    # mission.integration.sim: the lock-step simulator flies only with the sim camera,
    # and the sim camera rides only on the (simulated) MAVLink vehicle.
    if spec.vehicle.driver == "mavlink" and _clock_choice(spec) == "simulated" \
            and backend != "sim":
        errors.append(InputError(
            f"found the simulated clock with perception.backend {backend!r}, expected "
            "perception.backend: sim (the in-process simulator) or parameters.clock: real for "
            "a real vehicle", spec.where("parameters.clock")))
    if backend == "sim" and spec.vehicle.driver != "mavlink":
        errors.append(InputError(
            f"found perception.backend sim with vehicle.driver {spec.vehicle.driver!r}, "
            "expected vehicle.driver: mavlink (the sim camera rides on the simulated vehicle)",
            spec.where("perception.backend")))
    return errors


def load_checked_models(spec: MissionSpec):
    """``(model set, [])``: the mission's models directory loaded exactly as
    building the parts loads it (:func:`perception.models.ModelSet.load`:
    every file's SHA-256, array types, sizes and values checked; memoised per
    process), or ``(None, [InputError])`` saying why it does not load."""
    from .integration.models import load_model_set

    try:
        return load_model_set(spec.models_path), []
    except InputError as exc:
        return None, [InputError(f"found a models directory that does not load ({exc}), "
                                 "expected the trained models `diverid train` writes",
                                 spec.where("parameters.models_dir"))]


def _known_labels(spec: MissionSpec) -> tuple[list[str] | None, list[InputError]]:
    """The labels the offline models of the mission know (None: not known before running)."""
    if spec.perception.backend == "scripted":
        from .scripted import default_divers
        world = spec.world
        divers = world.divers if world.divers is not None else \
            default_divers(spec.parameters.divers, spec.parameters.seed)
        return list(world.known or [d.label for d in divers]), []
    if MODEL_CHECKS.get(spec.perception.backend, manifest_model_check) is None:
        return None, []
    models, errors = load_checked_models(spec)
    if models is None:
        return None, errors
    model = spec.parameters.model
    if model not in models.models:
        from perception.models import MANIFEST
        return None, [InputError(f"found no model {model} in "
                                 f"{os.path.normpath(spec.models_path / MANIFEST)} (it has "
                                 f"{', '.join(models.models)}), expected the trained model "
                                 f"{model} (train it with `diverid train`)",
                                 spec.where("parameters.model"))]
    return [str(c) for c in models[model].classes_], []


def _check_models(spec: MissionSpec) -> list[InputError]:
    """The models directory loads as building the parts would load it (hashes
    included), in both frameworks (online missions train on its embeddings
    and filter with its parameters); offline, the model is in it and the
    target (and every scheduled one) is someone it knows (what
    :func:`mission.engine.check_parts` asks of the built models)."""
    if not _models_dir_usable(spec):
        return []
    if spec.framework != "offline":
        if MODEL_CHECKS.get(spec.perception.backend, manifest_model_check) is None:
            return []
        return load_checked_models(spec)[1]
    labels, errors = _known_labels(spec)
    if labels is None:
        return errors
    names = ", ".join(sorted(labels))
    for where, target in [("parameters.target", spec.parameters.target)] + [
            (f"events[{i}].set.target", e.set.target)
            for i, e in enumerate(spec.events) if e.set.target]:
        if target not in labels:
            errors.append(InputError(f"found {target!r}, expected one of the divers the models "
                                     f"know: {names}", spec.where(where)))
    return errors


def _models_dir_usable(spec: MissionSpec) -> bool:
    """False when the models directory check failed (reported already)."""
    check = model_check_for(spec)
    return check is None or check(spec.models_path, spec.parameters.model,
                                  spec.framework) is None


def _mission_path_is(spec: MissionSpec, text: str, test) -> bool:
    """``test(path)`` (``Path.exists``, ``Path.is_file``) for a path written in the mission,
    relative to its file; False where the path cannot even be asked about (too long, NUL)."""
    path = Path(text).expanduser()
    path = path if path.is_absolute() else spec.base_dir / path
    try:
        return test(path)
    except (OSError, ValueError):
        return False


def _check_camera(spec: MissionSpec) -> list[InputError]:
    """mediapipe and onnx (mission.integration.camera): a frame source, a pose
    model, and the library that runs it."""
    backend = spec.perception.backend
    if backend not in ("mediapipe", "onnx"):
        return []
    errors = []
    text = spec.perception.camera.strip()
    from drivers.camera import parse_device
    if text == "sim" or not text:
        errors.append(InputError(
            f"found {text!r}, expected a video file, a folder of images or a camera device "
            f"(camera:0, /dev/video0) for perception.backend {backend}",
            spec.where("perception.camera")))
    elif parse_device(text) is None:
        if not _mission_path_is(spec, text, Path.exists):
            errors.append(InputError(
                f"found {text!r}, which does not exist, expected a video file or a folder of "
                "images (relative to the mission file) or a camera device",
                spec.where("perception.camera")))
    if backend == "onnx":
        model = spec.perception.pose_model
        if not model:
            errors.append(InputError("found no pose model, expected perception.pose_model: the "
                                     ".onnx file of your top-down pose model",
                                     spec.where("perception.pose_model")))
        elif not _mission_path_is(spec, model, Path.is_file):
            errors.append(InputError(f"found {model!r}, which is not a file, expected the "
                                     ".onnx file of your pose model",
                                     spec.where("perception.pose_model")))
    library = {"mediapipe": "mediapipe", "onnx": "onnxruntime"}[backend]
    if importlib.util.find_spec(library) is None:
        errors.append(InputError(f"found perception.backend {backend} without {library} "
                                 "installed, expected the pose extra (see the README: Real "
                                 "cameras and pose estimation)",
                                 spec.where("perception.backend")))
    return errors


def _check_simulator_divers(spec: MissionSpec) -> list[InputError]:
    """The sim backend with the models' people (mission.integration.world): each
    diver named is someone ``subjects.json`` knows, and there are enough."""
    if spec.perception.backend != "sim" or not _models_dir_usable(spec):
        return []
    from .integration.models import load_subjects
    from .integration.world import body_source

    sim, p = spec.simulator, spec.parameters
    errors: list[InputError] = []
    if sim.divers is not None and len(set(sim.divers)) != len(sim.divers):
        errors.append(InputError(f"found {list(sim.divers)}, expected each diver once",
                                 spec.where("simulator.divers")))
    if body_source(spec) != "models":
        return errors
    try:
        known = load_subjects(spec.models_path)
    except InputError as exc:
        return errors + [InputError(f"found a models directory whose subjects file {exc}",
                                    spec.where("parameters.models_dir"))]
    names = ", ".join(sorted(known))

    def unknown(label: str, where: str) -> None:
        if label not in known:
            errors.append(InputError(f"found {label!r}, expected one of the people the models "
                                     f"were trained on: {names} (simulator.bodies: models)",
                                     spec.where(where)))

    if spec.world.divers is not None:
        for i, d in enumerate(spec.world.divers):
            if d.subject is None:
                key = "appears_as" if d.appears_as else "label"
                unknown(d.appears_as or d.label, f"world.divers[{i}].{key}")
    elif sim.divers is not None:
        for i, label in enumerate(sim.divers):
            unknown(label, f"simulator.divers[{i}]")
    else:
        pool = sorted(label for label, e in known.items() if e["role"] == "diver")
        if len(pool) < p.divers:
            errors.append(InputError(
                f"found {p.divers} divers, expected at most the {len(pool)} divers the models "
                f"know ({', '.join(pool)}), or list them in simulator.divers",
                spec.where("parameters.divers")))
    return errors


def _check_subjects(spec: MissionSpec) -> list[InputError]:
    """``world.divers[i].subject`` is an ANSUR II subject of the bundled table."""
    given = [(i, d.subject) for i, d in enumerate(spec.world.divers or ()) if d.subject is not None]
    if spec.perception.backend != "sim" or not given:
        return []
    from perception.body import load_ansur

    ids = {int(s) for s in load_ansur()["subject_id"]}
    return [InputError(f"found ANSUR II subject {subject}, expected a subject id of the bundled "
                       f"table (e.g. {min(ids)})", spec.where(f"world.divers[{i}].subject"))
            for i, subject in given if subject not in ids]


for _check in (_check_available, _check_models, _check_camera, _check_simulator_divers,
               _check_subjects):
    register_preflight(_check)


def _unavailable(spec: MissionSpec, key: str, name: str, available: dict) -> InputError:
    names = ", ".join(sorted(available)) or "none"
    return InputError(f"found {name!r}, which is not available in this installation, expected "
                      f"one of {names}", spec.where(key))


def build_clock(spec: MissionSpec) -> Clock:
    choice = spec.parameters.clock
    if choice == "auto":
        choice = AUTO_CLOCKS.get(spec.vehicle.driver, "real")
    return SimClock() if choice == "simulated" else RealClock()


def build_vehicle(spec: MissionSpec, clock: Clock, shared: dict | None = None) -> Vehicle:
    builder = VEHICLES.get(spec.vehicle.driver)
    if builder is None:
        raise _unavailable(spec, "vehicle.driver", spec.vehicle.driver, VEHICLES)
    return builder(spec, clock, shared if shared is not None else {})


def build_perception(spec: MissionSpec, clock: Clock,
                     shared: dict | None = None) -> PerceptionPort:
    builder = PERCEPTION.get(spec.perception.backend)
    if builder is None:
        raise _unavailable(spec, "perception.backend", spec.perception.backend, PERCEPTION)
    return builder(spec, clock, shared if shared is not None else {})


def build_models(spec: MissionSpec, clock: Clock,
                 shared: dict | None = None) -> IdentityModels | None:
    """Offline: the pre-trained models; online: None (MODEL_TRAINING makes them)."""
    if spec.framework == "online":
        return None
    builder = MODELS.get(spec.perception.backend)
    if builder is None:
        raise _unavailable(spec, "perception.backend", spec.perception.backend, MODELS)
    return builder(spec, clock, shared if shared is not None else {})


def build_trainer(spec: MissionSpec, clock: Clock,
                  shared: dict | None = None) -> ModelTrainer | None:
    """Online: the trainer of the online models; offline: None."""
    if spec.framework == "offline":
        return None
    builder = TRAINERS.get(spec.perception.backend)
    if builder is None:
        raise _unavailable(spec, "perception.backend", spec.perception.backend, TRAINERS)
    return builder(spec, clock, shared if shared is not None else {})


@dataclass
class MissionParts:
    """Everything :class:`mission.engine.Engine` needs besides the spec."""

    clock: Clock
    vehicle: Vehicle
    perception: PerceptionPort
    models: IdentityModels | None
    trainer: ModelTrainer | None
    shared: dict[str, Any] = field(default_factory=dict)

    def close(self) -> None:
        for part in (self.perception, self.vehicle):
            close = getattr(part, "close", None)
            if close is not None:
                close()


def build_parts(spec: MissionSpec, clock: Clock | None = None) -> MissionParts:
    """Build the mission's parts (raises InputError for unavailable ones)."""
    clock = clock or build_clock(spec)
    shared: dict[str, Any] = {}
    vehicle = build_vehicle(spec, clock, shared)
    try:
        perception = build_perception(spec, clock, shared)
        models = build_models(spec, clock, shared)
        trainer = build_trainer(spec, clock, shared)
    except BaseException:
        vehicle.close()
        raise
    return MissionParts(clock, vehicle, perception, models, trainer, shared)


# --------------------------------------------------------------------------- scripted

def _scripted_world(spec: MissionSpec, clock: Clock, shared: dict):
    from .scripted import ScriptedWorld
    if "scripted_world" not in shared:
        shared["scripted_world"] = ScriptedWorld.from_spec(spec, start_time=clock.now())
    return shared["scripted_world"]


def _scripted_vehicle(spec: MissionSpec, clock: Clock, shared: dict) -> Vehicle:
    from .scripted import ScriptedVehicle
    return ScriptedVehicle(_scripted_world(spec, clock, shared), clock)


def _scripted_perception(spec: MissionSpec, clock: Clock, shared: dict) -> PerceptionPort:
    from .scripted import ScriptedPerception
    return ScriptedPerception(_scripted_world(spec, clock, shared), clock,
                              spec.perception.camera_rate, spec.perception.drp_stale_after)


def _scripted_models(spec: MissionSpec, clock: Clock, shared: dict) -> IdentityModels:
    from .scripted import offline_models
    return offline_models(_scripted_world(spec, clock, shared), spec.parameters.reject_threshold)


def _scripted_trainer(spec: MissionSpec, clock: Clock, shared: dict) -> ModelTrainer:
    from .scripted import CentroidTrainer
    return CentroidTrainer(spec.parameters.reject_threshold)


register_vehicle("scripted", _scripted_vehicle)
register_perception("scripted", _scripted_perception, models=_scripted_models,
                    trainer=_scripted_trainer, model_check=None)


# --------------------------------------------------------------------------- integrations

# The MAVLink driver and the simulator (mission.integration.sim); their
# builders import pymavlink, torch and the simulator only when a mission uses them.
from .integration import register as _register_integrations  # noqa: E402

_register_integrations()

# Real images (mission.integration.camera): mediapipe and onnx on a frame source.
from .integration.camera import register as _register_camera  # noqa: E402

_register_camera()
