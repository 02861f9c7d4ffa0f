"""Builds a mission's parts from its file: clock, vehicle, perception, models.

Each part comes from the catalog the mission was loaded with
(:mod:`mission.catalog`), keyed by the name in the YAML (``vehicle.driver``,
``perception.backend``), so the mission runtime never hard-codes hardware:
:func:`mission.builtins.register_builtins` names the built-in builders
(``scripted``, ``mavlink``, ``sim``, ``mediapipe``, ``onnx``), which import
their heavy dependencies only when called.

Builders receive ``(spec, clock, shared)``; ``shared`` is one dict per
mission, for parts that must see the same world (the scripted vehicle and
camera, or a simulator's vehicle and camera).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .catalog import Catalog, resolve
from .declarations import MissionSpec
from .preflight import _catalog_of
from .preflight import (  # noqa: F401 (re-exported: the loader's checks lived here)
    check_vehicle, clock_choice, load_checked_models, model_check_for, preflight, unavailable)

if TYPE_CHECKING:
    from drivers.clock import Clock
    from drivers.vehicle import Vehicle

    from .ports import IdentityModels, ModelTrainer, PerceptionPort

VehicleBuilder = Callable[[MissionSpec, "Clock", dict], "Vehicle"]
PerceptionBuilder = Callable[[MissionSpec, "Clock", dict], "PerceptionPort"]
ModelsBuilder = Callable[[MissionSpec, "Clock", dict], "IdentityModels"]
TrainerBuilder = Callable[[MissionSpec, "Clock", dict], "ModelTrainer"]


def catalog_of(spec: MissionSpec) -> Catalog:
    """The catalog the mission was loaded with (the installation's by default)."""
    return _catalog_of(spec)


def build_clock(spec: MissionSpec) -> Clock:
    from drivers.clock import RealClock, SimClock

    simulated = clock_choice(spec, catalog_of(spec)) == "simulated"
    return SimClock() if simulated else RealClock()


def build_vehicle(spec: MissionSpec, clock: Clock, shared: dict | None = None) -> Vehicle:
    vehicles = catalog_of(spec).vehicles
    driver = vehicles.get(spec.vehicle.driver)
    if driver is None:
        raise unavailable(spec, "vehicle.driver", spec.vehicle.driver, vehicles)
    check_vehicle(spec, catalog_of(spec))  # a mode it does not fly: refused before it is built
    return resolve(driver.build)(spec, clock, shared if shared is not None else {})


def _backend(spec: MissionSpec, part: str):
    """The perception backend's builder of ``part`` (build, models, trainer)."""
    backends = catalog_of(spec).backends
    backend = backends.get(spec.perception.backend)
    ref = getattr(backend, part) if backend is not None else None
    if ref is None:
        raise unavailable(spec, "perception.backend", spec.perception.backend, {
            name: b for name, b in backends.items() if getattr(b, part) is not None})
    return resolve(ref)


def build_perception(spec: MissionSpec, clock: Clock,
                     shared: dict | None = None) -> PerceptionPort:
    return _backend(spec, "build")(spec, clock, shared if shared is not None else {})


def build_models(spec: MissionSpec, clock: Clock,
                 shared: dict | None = None) -> IdentityModels | None:
    """Offline: the pre-trained models; online: None (MODEL_TRAINING makes them)."""
    if spec.framework == "online":
        return None
    return _backend(spec, "models")(spec, clock, shared if shared is not None else {})


def build_trainer(spec: MissionSpec, clock: Clock,
                  shared: dict | None = None) -> ModelTrainer | None:
    """Online: the trainer of the online models; offline: None."""
    if spec.framework == "offline":
        return None
    return _backend(spec, "trainer")(spec, clock, shared if shared is not None else {})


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
