"""What a mission may name: states, vehicle drivers, perception backends and checks.

The loader (:mod:`mission.loader`) takes a :class:`Catalog` as an argument
and asks it whether a ``class:``, ``vehicle.driver`` or ``perception.backend``
exists; :mod:`mission.wiring` asks it for the builders. Nothing registers
itself when imported: :func:`mission.builtins.register_builtins` adds the
built-in parts to a catalog, and a user adds their own the same way::

    from mission.builtins import default_catalog
    catalog = default_catalog().copy()
    catalog.add_state("Hover", "mypkg.states:HoverState")
    catalog.add_vehicle("myrov", "mypkg.rov:build_vehicle",
                        config="mypkg.rov:RovSettings",            # its keys under vehicle:
                        sections={"tether": "mypkg.rov:Tether"})  # its own section, tether:
    spec = load_mission("dive.yaml", catalog=catalog)

Each part is given as the object itself or as ``"package.module:attribute"``
(the form of Python entry points), imported only when the part is used: a
catalog naming the MAVLink driver or the simulator imports neither until a
mission is built with them.
"""

from __future__ import annotations

import contextlib
import contextvars
import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

#: A part: the object, or ``"package.module:attribute"`` imported when first used.
Ref = Any

#: The models-directory check a perception backend gets unless it names its own.
MANIFEST_MODEL_CHECK = "mission.declarations:manifest_model_check"
#: What goes with a backend that finds people in images: the pre-trained models
#: (offline), the online trainer on their embeddings, the models-directory check.
IMAGE_MODELS = "mission.integration.sim:build_pretrained_models"
IMAGE_TRAINER = "mission.integration.sim:build_online_trainer"
IMAGE_MODEL_CHECK = "mission.model_files:model_check"
#: The builder of a backend that runs a pose backend on ``perception.camera``.
POSE_PERCEPTION = "mission.integration.camera:build_pose_perception"

#: The kinds of names a catalog holds, as the loader's messages say them.
KINDS = ("states", "vehicle drivers", "perception backends")


def resolve(ref: Ref) -> Any:
    """The object a reference stands for (imports its module the first time)."""
    if not isinstance(ref, str):
        return ref
    module, _, attribute = ref.partition(":")
    return getattr(importlib.import_module(module), attribute)


@dataclass(frozen=True)
class VehicleDriver:
    """``vehicle.driver: NAME``: ``build(spec, clock, shared) -> Vehicle``.

    ``clock`` is the clock ``parameters.clock: auto`` gives with this driver
    (``simulated`` for a world that runs as fast as the CPU allows).
    """

    name: str
    build: Ref
    clock: str = "real"
    doc: str = ""
    #: The driver's own keys under ``vehicle:``: a frozen dataclass of
    #: :func:`mission.fields.param` fields (None: only the common ones).
    config: Ref | None = None
    #: The flight modes the driver flies (their names: a table's keys), which a
    #: state's ``mode:`` is checked against; None: the driver names none.
    modes: Ref | None = None
    #: The top-level sections of the mission file the driver reads, ``(key,
    #: dataclass of param() fields)`` (:meth:`Catalog.mission_sections`).
    sections: tuple[tuple[str, Ref], ...] = ()


@dataclass(frozen=True)
class PerceptionBackend:
    """``perception.backend: NAME``: ``build(spec, clock, shared) -> PerceptionPort``,
    with the offline identity models and the online trainer that go with it
    (None: the framework is not available with this backend) and its
    models-directory check (None: it needs no models files)."""

    name: str
    build: Ref
    models: Ref | None = None
    trainer: Ref | None = None
    model_check: Ref | None = MANIFEST_MODEL_CHECK
    doc: str = ""
    #: A pose backend (:class:`perception.pose.PoseBackend`) the builder runs on
    #: ``perception.camera`` (:meth:`Catalog.add_pose_backend`).
    pose: Ref | None = None
    #: The Python package the pose backend needs (checked before anything is built).
    library: str | None = None
    #: ``options(spec) -> dict``: the pose backend's options from the mission.
    pose_options: Ref | None = None
    #: The top-level sections of the mission file the backend reads (as a driver's).
    sections: tuple[tuple[str, Ref], ...] = ()


class Catalog:
    """The states, vehicle drivers and perception backends a mission may name,
    and the checks loading runs on a valid mission (``check(spec, catalog) ->
    [InputError, ...]``: what building the parts would refuse, said before
    anything is built)."""

    def __init__(self) -> None:
        self.states: dict[str, Ref] = {}
        self.vehicles: dict[str, VehicleDriver] = {}
        self.backends: dict[str, PerceptionBackend] = {}
        self.checks: list[Ref] = []

    def add_state(self, name: str, cls: Ref) -> None:
        """``class: NAME`` in a mission file is the state class ``cls``."""
        self.states[name] = cls

    def add_vehicle(self, name: str, build: Ref, *, clock: str = "real", config: Ref | None = None,
                    modes: Ref | None = None, sections: Mapping[str, Ref] | None = None,
                    doc: str = "") -> None:
        """``vehicle.driver: NAME``; ``config``: the driver's own keys under ``vehicle:``
        (a dataclass of :func:`mission.fields.param` fields); ``modes``: the flight
        modes it flies (a table whose keys are their names, e.g.
        ``"drivers.ardusub:ARDUSUB_MODES"``), imported only when a mission names a mode;
        ``sections``: the top-level sections of the mission file it reads, by key
        (``{"simulator": "mission.simulator_settings:SimulatorSpec"}``: a dataclass
        of ``param()`` fields, each with a default; read as ``spec.simulator``)."""
        self.vehicles[name] = VehicleDriver(name, build, clock, doc, config, modes,
                                            _sections(sections))

    def add_perception(self, name: str, build: Ref, *, models: Ref | None = None,
                       trainer: Ref | None = None, model_check: Ref | None = MANIFEST_MODEL_CHECK,
                       sections: Mapping[str, Ref] | None = None, doc: str = "") -> None:
        """``perception.backend: NAME``; ``sections`` as :meth:`add_vehicle`'s."""
        self.backends[name] = PerceptionBackend(name, build, models, trainer, model_check, doc,
                                                sections=_sections(sections))

    def add_pose_backend(self, name: str, pose: Ref, *, library: str | None = None,
                         options: Ref | None = None, sections: Mapping[str, Ref] | None = None,
                         doc: str = "") -> None:
        """``perception.backend: NAME``: the frames of ``perception.camera`` (a video,
        a folder of images or a camera) through the pose backend ``pose`` (a
        :class:`perception.pose.PoseBackend` class or factory, or its import
        path), with the DRP, pose filter and ADRs of the image backends and
        their pre-trained models and online trainer. ``library``: the package
        it needs, which loading checks is installed; ``options(spec) -> dict``:
        its options from the mission (none by default); ``sections`` as
        :meth:`add_vehicle`'s."""
        self.backends[name] = PerceptionBackend(name, POSE_PERCEPTION, IMAGE_MODELS,
                                                IMAGE_TRAINER, IMAGE_MODEL_CHECK, doc, pose,
                                                library, options, _sections(sections))

    def add_check(self, check: Ref) -> None:
        self.checks.append(check)

    def names(self, kind: str) -> tuple[str, ...]:
        """The names of one of :data:`KINDS`, in registration order."""
        table = {"states": self.states, "vehicle drivers": self.vehicles,
                 "perception backends": self.backends}[kind]
        return tuple(table)

    def vehicle_configs(self) -> tuple[type, ...]:
        """The vehicle drivers' own settings, in registration order (the loader
        accepts their keys under ``vehicle:``)."""
        return tuple(dict.fromkeys(resolve(d.config) for d in self.vehicles.values()
                                   if d.config is not None))

    def mission_sections(self) -> tuple[tuple[str, type], ...]:
        """The top-level sections of the mission file the parts declare, ``(key,
        dataclass)``: the vehicle drivers' then the perception backends', in
        registration order (the loader accepts these keys; a part's section
        whose part is not in the catalog is an unknown key).

        Raises:
            ValueError: two parts declare one key with different dataclasses.
        """
        found: dict[str, tuple[type, str]] = {}
        parts = [("vehicle driver", d) for d in self.vehicles.values()] + \
            [("perception backend", b) for b in self.backends.values()]
        for kind, part in parts:
            for key, ref in part.sections:
                cls = resolve(ref)
                first = found.setdefault(key, (cls, f"the {kind} {part.name!r}"))
                if first[0] is not cls:
                    raise ValueError(f"the mission section {key!r} is {first[0].__qualname__} "
                                     f"for {first[1]} and {cls.__qualname__} for the {kind} "
                                     f"{part.name!r}: parts reading one section share its "
                                     "declaration")
        return tuple((key, cls) for key, (cls, _) in found.items())

    def vehicle_modes(self) -> tuple[str, ...] | None:
        """The flight modes the registered vehicle drivers fly, in registration order
        (None when none names any): what a state's ``mode:`` may be."""
        tables = [resolve(d.modes) for d in self.vehicles.values() if d.modes is not None]
        return tuple(dict.fromkeys(m for table in tables for m in table)) if tables else None

    def state_class(self, name: str) -> Any:
        """The class registered as ``name`` (KeyError when there is none)."""
        return resolve(self.states[name])

    def copy(self) -> "Catalog":
        """Another catalog with the same parts (to add or remove some without
        changing this one)."""
        other = Catalog()
        other.states = dict(self.states)
        other.vehicles = dict(self.vehicles)
        other.backends = dict(self.backends)
        other.checks = list(self.checks)
        return other


def _sections(sections: Mapping[str, Ref] | None) -> tuple[tuple[str, Ref], ...]:
    return tuple((sections or {}).items())


_ACTIVE: contextvars.ContextVar[Catalog | None] = contextvars.ContextVar("mission_catalog",
                                                                        default=None)


@contextlib.contextmanager
def using(catalog: Catalog) -> Iterator[Catalog]:
    """Make ``catalog`` the one the mission format's fields ask while loading
    (or writing the JSON Schema)."""
    token = _ACTIVE.set(catalog)
    try:
        yield catalog
    finally:
        _ACTIVE.reset(token)


def active() -> Catalog:
    """The catalog of the load in progress.

    Raises:
        RuntimeError: nothing is being loaded (a programming error: load with
            :func:`mission.spec.load_mission` or :func:`mission.loader.load_mission`).
    """
    catalog = _ACTIVE.get()
    if catalog is None:
        raise RuntimeError("no mission catalog in use: load missions with mission.spec."
                           "load_mission, or wrap the call in mission.catalog.using(catalog)")
    return catalog


def registered_modes() -> tuple[str, ...] | None:
    """The flight modes of the catalog in use's vehicle drivers (for the JSON
    Schema of a state's ``mode:``; :func:`mission.preflight.check_vehicle_modes`
    checks a mission's against its own driver's)."""
    return active().vehicle_modes()


def registered_names(kind: str) -> Callable[[], tuple[str, ...]]:
    """The choices of a field that names a registered part (``vehicle.driver``):
    asked of the catalog in use when a value is checked."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}, expected one of {KINDS}")
    return lambda: active().names(kind)
