"""The built-in parts of the mission runtime, registered by one explicit call.

:func:`register_builtins` adds to a :class:`~mission.catalog.Catalog`:

* the states of the paper's framework (§III-B) and SURFACE (:mod:`mission.states`);
* the vehicle drivers ``scripted`` (the kinematic test world of
  :mod:`mission.scripted`) and ``mavlink`` (ArduSub over MAVLink; with the
  simulated clock, the in-process simulator in lock-step:
  :mod:`mission.integration.sim`);
* the perception backends ``scripted``, ``sim`` (the simulated divers and
  camera) and ``mediapipe`` / ``onnx`` (real images:
  :mod:`mission.integration.camera`), each with its offline models, online
  trainer and models-directory check;
* the checks loading runs before anything is built (:mod:`mission.preflight`);
* with the parts that read them, the mission file's ``world:``
  (:mod:`mission.world_settings`) and ``simulator:``
  (:mod:`mission.simulator_settings`) sections.

Every part is named by its import path, so registering imports none of them:
loading a mission imports only the states it names, and no driver or
integration module until the mission's parts are built. Adding a part is one
module plus one line here (or one ``catalog.add_*`` call in your own code).
"""

from __future__ import annotations

import functools

from .catalog import IMAGE_MODEL_CHECK, IMAGE_MODELS, IMAGE_TRAINER, Catalog

#: ``class: NAME`` → the state class (one module per state).
BUILTIN_STATES = {
    "Init": "mission.states.init:InitState",
    "Search": "mission.states.search:SearchState",
    "Approach": "mission.states.approach:ApproachState",
    "DataCollection": "mission.states.data_collection:DataCollectionState",
    "AngleYaw": "mission.states.angle_yaw:AngleYawState",
    "ModelTraining": "mission.states.model_training:ModelTrainingState",
    "Identification": "mission.states.identification:IdentificationState",
    "Surface": "mission.states.surface:SurfaceState",
    "ReturnToStart": "mission.states.return_to_start:ReturnToStartState",
    "Conclusion": "mission.states.conclusion:ConclusionState",
}

_SIM = "mission.integration.sim"
#: ArduSub's flight modes (the one table, standard library only), which the
#: mavlink driver flies and the scripted vehicle stands in for.
ARDUSUB_MODES = "drivers.ardusub:ARDUSUB_MODES"
_CAMERA = "mission.integration.camera"
#: The top-level sections the built-in parts read, each declared by the parts
#: that read it: ``world:`` (the scripted test world; the simulator places its
#: divers and drops the link from it) and ``simulator:`` (the simulated water).
WORLD_SECTION = {"world": "mission.world_settings:WorldSpec"}
SIMULATOR_SECTION = {"simulator": "mission.simulator_settings:SimulatorSpec"}


def register_builtins(catalog: Catalog) -> Catalog:
    """Add the built-in states, drivers, backends and checks to ``catalog`` (returned)."""
    for name, cls in BUILTIN_STATES.items():
        catalog.add_state(name, cls)

    catalog.add_vehicle("mavlink", f"{_SIM}:build_mavlink_vehicle",
                        config="mission.mavlink_settings:MavlinkSettings", modes=ARDUSUB_MODES,
                        # in lock-step with the simulator (simulated clock): its start depth,
                        # boot and world.link_lost_at; on a real vehicle its depth before telemetry
                        sections={**WORLD_SECTION, **SIMULATOR_SECTION},
                        doc="ArduSub over MAVLink (a BlueROV2, or with the simulated clock the "
                            "in-process simulator in lock-step)")
    catalog.add_vehicle("scripted", "mission.scripted:build_vehicle", clock="simulated",
                        modes=ARDUSUB_MODES,  # it stands in for an ArduSub vehicle
                        sections=WORLD_SECTION,
                        doc="the kinematic test world")

    catalog.add_perception("sim", f"{_SIM}:build_sim_perception", models=IMAGE_MODELS,
                           trainer=IMAGE_TRAINER, model_check=IMAGE_MODEL_CHECK,
                           sections={**WORLD_SECTION, **SIMULATOR_SECTION},
                           doc="the simulated divers, camera and pose estimator")
    catalog.add_pose_backend("mediapipe", "perception.pose.mediapipe_backend:MediaPipePoseBackend",
                             library="mediapipe", options=f"{_CAMERA}:mediapipe_options",
                             doc="BlazePose on a video, a folder of images or a camera")
    catalog.add_pose_backend("onnx", "perception.pose.onnx_backend:OnnxPoseBackend",
                             library="onnxruntime", options=f"{_CAMERA}:onnx_options",
                             doc="your ONNX top-down pose model (perception.pose_model)")
    catalog.add_perception("scripted", "mission.scripted:build_perception",
                           models="mission.scripted:build_models",
                           trainer="mission.scripted:build_trainer", model_check=None,
                           sections=WORLD_SECTION,
                           doc="the scripted test world's ADRs")

    for check in ("available", "models", "camera", "signing_key", "simulator_divers", "subjects"):
        catalog.add_check(f"mission.preflight:check_{check}")
    return catalog


@functools.cache
def default_catalog() -> Catalog:
    """The catalog of this installation: the built-in parts (one per process;
    :meth:`~mission.catalog.Catalog.copy` it to add your own)."""
    return register_builtins(Catalog())
