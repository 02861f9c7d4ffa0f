"""The checks loading runs on a valid mission, before anything is built.

So that ``diverid validate`` rejects everything ``diverid run`` would, each
check mirrors a rule a builder enforces when the part is made: the parts are
available and go together, the models directory loads (hashes checked) and
knows the target, a camera backend has its frame source, pose model and
library, the simulator's divers are people the models know.
:func:`mission.builtins.register_builtins` registers them in the catalog;
each is ``check(spec, catalog) -> [InputError, ...]``.

They read files and import :mod:`perception` where they need it, never a
driver or integration module (except ``drivers.camera``'s device-name parser
for a camera backend and ``drivers.signing``'s key reader, plain text and
file checks without the MAVLink stack).
"""

from __future__ import annotations

import difflib
import importlib.util
import os
from pathlib import Path

from perception.errors import InputError, InputErrors

from .catalog import MANIFEST_MODEL_CHECK, Catalog, resolve
from .declarations import MissionSpec, ModelCheck
from .fields import abbreviate


def body_source(spec: MissionSpec) -> str:
    """``'models'`` or ``'ansur'``: who the simulated divers are."""
    return spec.simulator.bodies or ("models" if spec.framework == "offline" else "ansur")


def model_check_for(spec: MissionSpec, catalog: Catalog) -> ModelCheck | None:
    """The models-directory check of the mission's perception backend.

    A backend that uses a models directory needs one that exists, in both
    frameworks (online missions train on its embeddings): a mission never
    trains or writes models of its own accord, wherever its path points.
    """
    check = backend_model_check(spec, catalog)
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


def backend_model_check(spec: MissionSpec, catalog: Catalog) -> ModelCheck | None:
    """The perception backend's own models-directory check (None: it needs no files)."""
    backend = catalog.backends.get(spec.perception.backend)
    ref = backend.model_check if backend is not None else MANIFEST_MODEL_CHECK
    return None if ref is None else resolve(ref)


def preflight(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """Every problem the catalog's checks find in a loaded mission."""
    errors: list[InputError] = []
    for check in catalog.checks:
        errors.extend(resolve(check)(spec, catalog))
    return errors


def check_vehicle_modes(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """Each flight mode the mission names (a state's ``mode:``) is one its vehicle
    driver flies (the driver's ``modes`` in the catalog; a driver that declares
    none takes any name).

    It reads the driver's mode table (:mod:`drivers.ardusub` for the built-in
    drivers), so it runs when a mission is validated, run or built
    (:func:`check_vehicle`), not while the file is read: loading imports no
    driver module.
    """
    driver = catalog.vehicles.get(spec.vehicle.driver)
    if driver is None or driver.modes is None or not spec.named_modes:
        return []
    modes = tuple(resolve(driver.modes))
    errors = []
    for mode, where in spec.named_modes:
        if mode not in modes:
            close = difflib.get_close_matches(mode, modes, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            errors.append(InputError(f"found {mode!r}, expected one of {', '.join(modes)}{hint}",
                                     where))
    return errors


def check_vehicle(spec: MissionSpec, catalog: Catalog | None = None) -> None:
    """What the mission's vehicle driver refuses, said before anything is built
    or moves (``diverid validate``, ``run`` and ``graph``, and
    :func:`mission.wiring.build_vehicle`).

    Raises:
        InputErrors: one error per problem, each naming file:line:column.
    """
    errors = check_vehicle_modes(spec, catalog if catalog is not None else _catalog_of(spec))
    if errors:
        raise InputErrors(errors)


def _catalog_of(spec: MissionSpec) -> Catalog:
    if spec.catalog is not None:
        return spec.catalog
    from .builtins import default_catalog

    return default_catalog()


def clock_choice(spec: MissionSpec, catalog: Catalog) -> str:
    """``parameters.clock``, with ``auto`` decided by the vehicle driver."""
    choice = spec.parameters.clock
    if choice != "auto":
        return choice
    driver = catalog.vehicles.get(spec.vehicle.driver)
    return driver.clock if driver is not None else "real"


def check_available(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """The parts exist in this installation, and go together."""
    errors = []
    if spec.vehicle.driver not in catalog.vehicles:
        errors.append(unavailable(spec, "vehicle.driver", spec.vehicle.driver,
                                  catalog.vehicles))
    backend = spec.perception.backend
    entry = catalog.backends.get(backend)
    if entry is None:
        errors.append(unavailable(spec, "perception.backend", backend, catalog.backends))
    elif spec.framework == "offline" and entry.models is None:
        errors.append(unavailable(spec, "perception.backend", backend, {
            name: b for name, b in catalog.backends.items() if b.models is not None}))
    elif spec.framework == "online" and entry.trainer is None:
        errors.append(unavailable(spec, "perception.backend", backend, {
            name: b for name, b in catalog.backends.items() if b.trainer is not None}))
    # mission.integration.sim: the lock-step simulator flies only with the sim camera,
    # and the sim camera rides only on the (simulated) MAVLink vehicle.
    if spec.vehicle.driver == "mavlink" and clock_choice(spec, catalog) == "simulated" \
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
    from .model_files import load_model_set

    try:
        return load_model_set(spec.models_path), []
    except InputError as exc:
        return None, [InputError(f"found a models directory that does not load ({exc}), "
                                 "expected the trained models `diverid train` writes",
                                 spec.where("parameters.models_dir"))]


def _known_labels(spec: MissionSpec, catalog: Catalog
                  ) -> tuple[list[str] | None, list[InputError]]:
    """The labels the offline models of the mission know (None: not known before running)."""
    if spec.perception.backend == "scripted":
        from .scripted import default_divers
        world = spec.world
        divers = world.divers if world.divers is not None else \
            default_divers(spec.parameters.divers, spec.parameters.seed)
        return list(world.known or [d.label for d in divers]), []
    if backend_model_check(spec, catalog) is None:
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


def check_models(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """The models directory loads as building the parts would load it (hashes
    included), in both frameworks (online missions train on its embeddings
    and filter with its parameters); offline, the model is in it and the
    target (and every scheduled one) is someone it knows (what
    :func:`mission.engine.check_parts` asks of the built models)."""
    if not _models_dir_usable(spec, catalog):
        return []
    if spec.framework != "offline":
        if backend_model_check(spec, catalog) is None:
            return []
        return load_checked_models(spec)[1]
    labels, errors = _known_labels(spec, catalog)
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


def _models_dir_usable(spec: MissionSpec, catalog: Catalog) -> bool:
    """False when the models directory check failed (reported already)."""
    check = model_check_for(spec, catalog)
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


def check_camera(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """A pose backend on images (mediapipe, onnx or one added with
    :meth:`~mission.catalog.Catalog.add_pose_backend`): a frame source, onnx's
    pose model, and the library that runs it."""
    backend = spec.perception.backend
    entry = catalog.backends.get(backend)
    if entry is None or entry.pose is None:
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
    library = entry.library
    if library is not None and importlib.util.find_spec(library) is None:
        errors.append(InputError(f"found perception.backend {backend} without {library} "
                                 "installed, expected the pose extra (see the README: Real "
                                 "cameras and pose estimation)",
                                 spec.where("perception.backend")))
    return errors


def check_signing_key(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """``vehicle.signing_key`` (the mavlink driver's) gives a 32-byte key: 64 hex
    digits, or a key file (relative to the mission file) that holds one."""
    key = getattr(spec.vehicle, "signing_key", None)
    if key is None:
        return []
    from drivers.signing import read_signing_key

    try:
        read_signing_key(key, spec.base_dir)
    except ValueError as exc:
        found, _, expected = str(exc).rpartition(", expected ")
        return [InputError(f"found {found or exc}, expected {expected or 'a 32-byte key'}",
                           spec.where("vehicle.signing_key"))]
    return []


def check_simulator_divers(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """The sim backend with the models' people (mission.integration.world): each
    diver named is someone ``subjects.json`` knows, and there are enough."""
    if spec.perception.backend != "sim" or not _models_dir_usable(spec, catalog):
        return []
    from .model_files import load_subjects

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


def check_subjects(spec: MissionSpec, catalog: Catalog) -> list[InputError]:
    """``world.divers[i].subject`` is an ANSUR II subject of the bundled table."""
    given = [(i, d.subject) for i, d in enumerate(spec.world.divers or ()) if d.subject is not None]
    if spec.perception.backend != "sim" or not given:
        return []
    from perception.body import load_ansur

    ids = {int(s) for s in load_ansur()["subject_id"]}
    return [InputError(f"found ANSUR II subject {subject}, expected a subject id of the bundled "
                       f"table (e.g. {min(ids)})", spec.where(f"world.divers[{i}].subject"))
            for i, subject in given if subject not in ids]


def unavailable(spec: MissionSpec, key: str, name: str, available: dict) -> InputError:
    names = ", ".join(sorted(available)) or "none"
    return InputError(f"found {name!r}, which is not available in this installation, expected "
                      f"one of {names}", spec.where(key))
