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

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from drivers.clock import Clock, RealClock, SimClock
from drivers.vehicle import Vehicle
from perception.errors import InputError

from .ports import IdentityModels, ModelTrainer, PerceptionPort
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
    """The models-directory check of the mission's perception backend."""
    return MODEL_CHECKS.get(spec.perception.backend, manifest_model_check)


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
