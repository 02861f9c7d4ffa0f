"""The mission file: its format, loading and validation.

A mission YAML names the mission and its framework, sets parameters, the
vehicle, perception and control sections, optional scheduled events, and
the states — each a class, its params, an optional timeout and where each
of its outcomes leads::

    mission: find-diver-B
    framework: offline
    parameters: {F: 50, approach_distance: 2.0, divers: 3, target: diver_B}
    states:
      INIT:   {class: Init, transitions: {ready: SEARCH}}
      SEARCH: {class: Search, timeout: {after: 120, outcome: timeout},
               transitions: {found: APPROACH, timeout: CONCLUSION}}
      ...
      CONCLUSION: {class: Conclusion}

:func:`load_mission` validates *everything* before anything moves and
raises one :class:`~perception.errors.InputErrors` listing every problem as
``file:line:column: key.path: found X, expected Y``. ``--set key=value``
overrides (:func:`apply_overrides`) are merged into the YAML tree first and
validated the same way; their errors are located at the ``--set``.

Every default here is the one place that parameter is defined (the paper's
numbers come from :mod:`perception.params`).
"""

from __future__ import annotations

import dataclasses
import difflib
import os
import re
import stat
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.error import Mark
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from drivers.sim.water import DEFAULT_PRESET as DEFAULT_WATER_PRESET
from drivers.sim.water import PRESETS as WATER_PRESETS
from perception.camera import CAMERA_PRESETS
from perception.errors import InputError, InputErrors
from perception.params import FilterParams, IdentifyParams

from .fields import (INVALID, MAX_DEPTH, MAX_FILE_CHARS, REPORTED_TAG, Bool, Checker, Float, Int, ListOf,
                     MapOf, Nullable, PathStr, RawNode, Section, Str, abbreviate, compose,
                     construct_scalar, describe_node, is_reported, join_path, mapping_items,
                     param)
from .guards import GUARD_KINDS, GuardSpec

FRAMEWORKS = ("offline", "online")

#: The paper's ten models (Table II): training set (All-class or Diver),
#: embedding (NN or none) and classifier.
MODEL_NAMES = ("All_KNN", "Diver_KNN", "All_SVM", "Diver_SVM", "All_NN_KNN", "Diver_NN_KNN",
               "All_NN_SVM", "Diver_NN_SVM", "All_NN", "Diver_NN")
#: The models that can be trained during a mission (Table II, "Online" column).
ONLINE_MODEL_NAMES = ("Diver_KNN", "Diver_SVM", "All_NN_KNN", "Diver_NN_KNN", "All_NN_SVM",
                      "Diver_NN_SVM")

#: ArduSub flight modes by name.
ARDUSUB_MODES = ("STABILIZE", "ACRO", "ALT_HOLD", "AUTO", "GUIDED", "CIRCLE", "SURFACE",
                 "POSHOLD", "MANUAL", "MOTOR_DETECT", "SURFTRAK")

LABEL_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.-]*"
STATE_NAME_PATTERN = r"[A-Za-z][A-Za-z0-9_]*"
OUTCOME_PATTERN = r"[a-z][a-z0-9_]*"
CLASS_PATTERN = (r"[A-Za-z_][A-Za-z0-9_]*|[A-Za-z_][\w.]*:[A-Za-z_]\w*"
                 r"|[\w./~-]*\.py:[A-Za-z_]\w*")
#: Outcome names the state machine library uses itself on its model.
RESERVED_OUTCOMES = ("state", "trigger")
RESERVED_OUTCOME_PREFIXES = ("may_", "is_", "to_")
#: Parameters a scheduled event or the engine API may change mid-mission.
CHANGEABLE_PARAMETERS = ("target", "approach_distance", "approach_tolerance", "hold_time",
                         "reject_threshold")


def online_diver_names(count: int) -> list[str]:
    """The robot's own names for the divers it meets online: diver_A, diver_B, ..."""
    return [f"diver_{chr(ord('A') + i)}" for i in range(count)]


def _vehicle_drivers() -> tuple[str, ...]:
    from . import wiring
    return wiring.vehicle_driver_names()


def _perception_backends() -> tuple[str, ...]:
    from . import wiring
    return wiring.perception_backend_names()


# --------------------------------------------------------------------------- sections

@dataclass(frozen=True)
class Parameters:
    """What the mission is about: how much data, how close, which diver, which models."""

    F: int = param(Int(minimum=1), IdentifyParams.frames,
                   "Filtered poses (45 ADRs each) collected per diver before deciding "
                   "(paper §III-B).")
    approach_distance: float = param(Float(exclusive_minimum=0, maximum=100, unit="m"), 2.0,
                                     "Distance to hold from the diver during data collection.")
    approach_tolerance: float = param(Float(exclusive_minimum=0, unit="m"), 0.3,
                                      "The distance is held while within this of approach_distance.")
    hold_time: float = param(Float(minimum=0, maximum=3600, unit="s"), 2.0,
                             "How long the distance must be held before collecting.")
    divers: int = param(Int(minimum=1, maximum=26), 3,
                        "Number of divers in the scene; the robot knows it a priori (paper §IV-C).")
    target: str | None = param(Nullable(Str(pattern=LABEL_PATTERN, what="a diver label")), None,
                               "Offline: the target's label in the models (required). Online: "
                               "'random' (default) or one of diver_A, diver_B, ... in the order "
                               "the robot meets them.")
    model: str = param(Str(choices=MODEL_NAMES), "All_NN_SVM",
                       "Which of the paper's models identifies the divers.")
    models_dir: str = param(PathStr(what="a directory path"), "models",
                            "Directory of trained models; relative paths are relative to the "
                            "mission file.")
    reject_threshold: float = param(Float(0, 1), IdentifyParams.reject_threshold,
                                    "A diver is the target only when identified with at least "
                                    "this confidence.")
    reject_novelty: float | None = param(Nullable(Float(exclusive_minimum=0)),
                                         IdentifyParams.reject_novelty,
                                         "A batch farther than this many calibration radii from "
                                         "every known diver is nobody the models know (open set, "
                                         "perception.novelty); null turns the distance rule off.")
    tick_rate: float = param(Float(1, 1000, unit="Hz"), 20.0,
                             "Rate of the engine's tick loop (states step, setpoints sent); "
                             "1 to 1000 Hz (the simulator steps 1/tick_rate s at a time).")
    seed: int = param(Int(minimum=0), 0, "Seed of every random choice (random target, simulated "
                      "world): same seed, same mission.")
    max_duration: float = param(Float(exclusive_minimum=0, maximum=86_400, unit="s"), 900.0,
                                "Failsafe: the mission aborts (neutral setpoint) after this long "
                                "(at most a day).")
    log_rate: float = param(Float(0, 1000, unit="Hz"), 2.0,
                            "Rate of vehicle/DRP samples in the mission log (0: transitions only; "
                            "at most 1000 Hz).")
    clock: str = param(Str(choices=("auto", "simulated", "real")), "auto",
                       "Time source: 'simulated' runs as fast as the CPU allows; 'auto' is "
                       "simulated for the scripted vehicle, real otherwise.")
    max_attempts: int = param(Int(1, 100), 3,
                              "Attempts at one diver (APPROACH entered for it): once this many "
                              "have failed (the diver lost, not held in time, or the collection "
                              "lost), the diver is marked checked as unidentified and SEARCH "
                              "moves on to the next one.")


@dataclass(frozen=True)
class VehicleSpec:
    """The vehicle driver and its link."""

    driver: str = param(Str(choices=_vehicle_drivers), "mavlink",
                        "mavlink (ArduSub over MAVLink) or scripted (the kinematic test world).")
    connection: str = param(Str(what="a pymavlink connection string"), "udpin:0.0.0.0:14550",
                            "Where the vehicle's MAVLink is: udpin:/udpout:/tcp:/serial device.")
    gcs_system_id: int = param(Int(1, 255), 255,
                               "Our MAVLink system id; ArduSub accepts pilot input only from "
                               "its GCS id.")
    control_rate: float = param(Float(1, 400, unit="Hz"), 20.0,
                                "Rate at which setpoints are streamed to the vehicle (1 to 400 Hz: "
                                "ArduSub holds a pilot input only 3 s).")
    link_timeout: float = param(Float(exclusive_minimum=0, maximum=60, unit="s"), 3.0,
                                "The link is lost after this long without a vehicle heartbeat (at most "
                                "60 s; ArduSub's own GCS failsafe disarms after 5 s).")
    connect_timeout: float = param(Float(exclusive_minimum=0, maximum=600, unit="s"), 10.0,
                                   "How long to wait for the vehicle's first heartbeat (at most 600 s).")
    ready_timeout: float = param(Float(exclusive_minimum=0, maximum=600, unit="s"), 30.0,
                                 "INIT retries a mode or arming request the vehicle refuses as "
                                 "not ready yet (ArduSub just after boot) for this long.")
    disarm_on_abort: bool = param(Bool(), True,
                                  "On an abort (failsafe, exception, link loss, Ctrl-C/SIGTERM) "
                                  "request disarm once neutral is on the wire; the outcome is "
                                  "recorded in the log's abort record and summary.")
    signing_key: str | None = param(
        Nullable(PathStr(what="a 32-byte MAVLink signing key: 64 hex digits or a key file's path")), None,
        "MAVLink 2 message signing: the vehicle's 32-byte key, as 64 hex digits or the path of a "
        "file holding them (or the 32 raw bytes; relative to this file). Every packet is then "
        "signed and only packets signed with it are read; the simulator signs and accepts only "
        "signed packets too, as ArduSub does once signing is set up. null (default): unsigned.")


def _check_signing_key(vehicle: VehicleSpec, root: Node, ck: Checker, base_dir: Path) -> None:
    """``vehicle.signing_key`` must give a 32-byte key (a key file must exist and hold one)."""
    if vehicle.signing_key is None:
        return
    from drivers.signing import read_signing_key  # no MAVLink stack: a plain file and hex check

    try:
        read_signing_key(vehicle.signing_key, base_dir)
    except ValueError as exc:
        found, _, expected = str(exc).rpartition(", expected ")
        ck.error(_find(root, "vehicle", "signing_key") or _find(root, "vehicle") or root,
                 "vehicle.signing_key", found or str(exc), expected or "a 32-byte key")


_FILTER = FilterParams()


@dataclass(frozen=True)
class PoseFilterSpec:
    """The paper's pixel thresholds of the anthropometric pose filter used in
    the water (defaults: :class:`perception.params.FilterParams`). The
    tolerances of its "similar"/"slightly" rules come from the models'
    manifest (what they were trained with)."""

    hw_min: float = param(Float(minimum=0, unit="px"), _FILTER.hw_min, "Minimum hip width.")
    k_th: float = param(Float(minimum=0, unit="px"), _FILTER.k_th,
                        "Minimum distance between the knees.")
    sw_min: float = param(Float(minimum=0, unit="px"), _FILTER.sw_min, "Minimum shoulder width.")


@dataclass(frozen=True)
class PerceptionSpec:
    """Camera, pose backend and the diver-relative position (DRP) estimator."""

    backend: str = param(Str(choices=_perception_backends), "sim",
                         "Pose backend: sim, mediapipe, onnx, or scripted (test world).")
    camera: str = param(PathStr(what="a camera device, video file or 'sim'"), "sim",
                        "Frame source: 'sim', or for mediapipe/onnx a video file, a folder "
                        "of images (relative to this file) or a camera (camera:0, /dev/video0).")
    camera_fov: float = param(Float(exclusive_minimum=0, maximum=179, unit="deg"),
                              CAMERA_PRESETS["1080p"].horizontal_fov_deg,
                              "Horizontal field of view of a real camera (mediapipe/onnx), "
                              "for the DRP; default: the 1080p robot camera underwater.")
    camera_pitch_deg: float = param(Float(-90, 90, unit="deg"), 0.0,
                                    "Tilt of a real camera on the vehicle, positive up (a "
                                    "BlueROV2's camera tilts on a servo), for the DRP's "
                                    "elevation; the simulator's is simulator.camera_pitch_deg.")
    pose_model: str | None = param(Nullable(PathStr(what="an .onnx file")), None,
                                   "The onnx backend's pose model (relative to this file).")
    camera_rate: float = param(Float(0.1, 240, unit="Hz"), 15.0,
                               "Frames per second processed (0.1 to 240).")
    drp_stale_after: float = param(Float(exclusive_minimum=0, maximum=3600, unit="s"), 1.0,
                                   "The DRP is stale (diver lost) this long after the last "
                                   "sighting.")
    filter: PoseFilterSpec = param(Section(PoseFilterSpec), PoseFilterSpec(),
                                   PoseFilterSpec.__doc__)


@dataclass(frozen=True)
class PidGains:
    """One PID loop (simple-pid); the output is a normalised thrust demand."""

    kp: float = param(Float(0, 1000), 0.5, "Proportional gain.")
    ki: float = param(Float(0, 1000), 0.0, "Integral gain.")
    kd: float = param(Float(0, 1000), 0.0, "Derivative gain (on measurement).")
    limit: float = param(Float(exclusive_minimum=0, maximum=1), 0.5,
                         "Output clamp: the demand stays in [-limit, limit].")


@dataclass(frozen=True)
class SearchControl:
    """The SEARCH yaw pattern."""

    pattern: str = param(Str(choices=("spin", "sweep")), "spin",
                         "spin: turn at a constant rate; sweep: turn back and forth.")
    yaw_rate: float = param(Float(-1, 1), 0.3,
                            "Normalised yaw demand while searching (positive: clockwise).")
    sweep_deg: float = param(Float(exclusive_minimum=0, maximum=360, unit="deg"), 120.0,
                             "Width of the sweep, centred on the heading SEARCH started at.")


@dataclass(frozen=True)
class AngleYawControl:
    """ANGLE_YAW: turning away from the diver just checked."""

    angle_deg: float = param(Float(-360, 360, unit="deg"), 60.0,
                             "Turn by this much (positive: clockwise), measured on the heading.")
    yaw_rate: float = param(Float(exclusive_minimum=0, maximum=1), 0.4,
                            "Normalised yaw demand while turning.")


@dataclass(frozen=True)
class ControlSpec:
    """Controller gains, limits and rates."""

    surge: PidGains = param(Section(PidGains), PidGains(kp=0.4, ki=0.0, kd=0.0, limit=0.5),
                            "Surge on the distance error (m): forward when too far.")
    yaw: PidGains = param(Section(PidGains), PidGains(kp=1.0, ki=0.0, kd=0.1, limit=0.5),
                          "Yaw on the diver's bearing (rad): turn towards the diver.")
    heave: PidGains = param(Section(PidGains), PidGains(kp=0.8, ki=0.0, kd=0.0, limit=0.4),
                            "Heave on the diver's elevation (rad): rise when the diver is above.")
    search: SearchControl = param(Section(SearchControl), SearchControl(), "SEARCH pattern.")
    angle_yaw: AngleYawControl = param(Section(AngleYawControl), AngleYawControl(),
                                       "ANGLE_YAW turn.")


@dataclass(frozen=True)
class Interval:
    """A span of mission time."""

    start: float = param(Float(minimum=0, unit="s"), doc="From this mission time.")
    end: float = param(Float(exclusive_minimum=0, unit="s"), doc="Until this mission time.")


@dataclass(frozen=True)
class DiverSpec:
    """A diver in the water (ground truth: the mission never reads it)."""

    label: str = param(Str(pattern=LABEL_PATTERN, what="a diver label"),
                       doc="The diver's true identity.")
    bearing_deg: float = param(Float(-360, 360, unit="deg"),
                               doc="Direction from the vehicle's start, clockwise from north.")
    distance: float = param(Float(exclusive_minimum=0, unit="m"),
                            doc="Distance from the vehicle's start.")
    depth: float = param(Float(unit="m"), 0.0,
                         doc="Depth relative to the vehicle's start (positive: deeper).")
    appears_as: str | None = param(Nullable(Str(pattern=LABEL_PATTERN, what="a diver label")),
                                   None, "Whose body measurements this diver shows (a "
                                   "look-alike); default: its own.")
    hidden: tuple[Interval, ...] = param(ListOf(Section(Interval)), (),
                                         "Times when the diver cannot be seen (turbidity, "
                                         "occlusion).")
    subject: int | None = param(Nullable(Int(minimum=1)), None,
                                "Simulator: the ANSUR II subject whose body the diver has; default: "
                                "the models' subject of its label (or of appears_as), else a "
                                "person drawn from the seed.")


@dataclass(frozen=True)
class WorldSpec:
    """The scripted test world (perception.backend: scripted, vehicle.driver: scripted);
    the simulator (perception.backend: sim) reads ``divers`` and ``link_lost_at``."""

    divers: tuple[DiverSpec, ...] | None = param(
        Nullable(ListOf(Section(DiverSpec))), None,
        "The divers; default: parameters.divers divers around the start, placed from the seed.")
    known: tuple[str, ...] | None = param(
        Nullable(ListOf(Str(pattern=LABEL_PATTERN, what="a diver label"), min_items=1)), None,
        "Labels the pre-trained (offline) models know; default: the divers'.")
    fov_deg: float = param(Float(exclusive_minimum=0, maximum=180, unit="deg"), 80.0,
                           "Horizontal field of view of the camera.")
    max_range: float = param(Float(exclusive_minimum=0, unit="m"), 12.0,
                             "Farther divers are not detected.")
    pose_range: float = param(Float(exclusive_minimum=0, unit="m"), 6.0,
                              "Closer divers give a pose (and ADRs); farther ones only a box.")
    feature_noise: float = param(Float(minimum=0), 0.02,
                                 "Standard deviation of the ADR noise around a diver's centroid.")
    filter_pass: float = param(Float(0, 1), 0.8,
                               "Fraction of the poses that pass the anthropometric filter.")
    drp_noise: float = param(Float(minimum=0), 0.02,
                             "Relative standard deviation of the DRP distance.")
    max_speed: float = param(Float(exclusive_minimum=0, maximum=20, unit="m/s"), 1.0,
                             "Speed at full surge (and sway) demand.")
    max_yaw_rate_deg: float = param(Float(exclusive_minimum=0, maximum=720, unit="deg/s"), 60.0,
                                    "Yaw rate at full yaw demand.")
    max_heave: float = param(Float(exclusive_minimum=0, maximum=20, unit="m/s"), 0.5,
                             "Vertical speed at full heave demand.")
    start_depth: float = param(Float(0, 1000, unit="m"), 0.0,
                               "Scripted vehicle: depth at the start (the divers' depths stay "
                               "relative to it).")
    link_lost_at: float | None = param(Nullable(Float(0, 86_400, unit="s")), None,
                                       "Mission time at which the vehicle link drops "
                                       "(failsafe tests).")
    battery_voltage: float | None = param(Nullable(Float(0, 100, unit="V")), 16.8,
                                          "Scripted vehicle: battery voltage at the start "
                                          "(null: no battery monitor reported).")
    battery_drain: float = param(Float(0, 10, unit="V/s"), 0.0,
                                 "Scripted vehicle: the battery voltage falls this much per "
                                 "second (guard tests).")
    leak_at: float | None = param(Nullable(Float(0, 86_400, unit="s")), None,
                                  "Scripted vehicle: mission time at which it reports a leak.")
    heartbeat_gap: Interval | None = param(Nullable(Section(Interval)), None,
                                           "Scripted vehicle: no heartbeat in this span of "
                                           "mission time (a poor link; guard tests).")


_PRESET = " Default: the preset's."


@dataclass(frozen=True)
class SimulatorSpec:
    """The simulated water behind vehicle.driver: mavlink and perception.backend: sim.

    Divers are real ANSUR II bodies: with ``bodies: models`` the people the
    offline models were trained on (``subjects.json`` in the models
    directory maps each label to its ANSUR II subject), with ``bodies: ansur``
    other people drawn from the seed. Unless ``world.divers`` places them,
    they stand around the vehicle's start at seeded bearings and distances,
    facing it, so the robot has to search for them.
    """

    bodies: str | None = param(Nullable(Str(choices=("models", "ansur"))), None,
                               "Who is in the water: 'models' (the divers the pre-trained models "
                               "know) or 'ansur' (other ANSUR II people); default: models offline, "
                               "ansur online.")
    divers: tuple[str, ...] | None = param(
        Nullable(ListOf(Str(pattern=LABEL_PATTERN, what="a diver label"), min_items=1)), None,
        "Labels of the divers in the water (bodies: models: the models' labels); default: "
        "parameters.divers of the models' divers, or ansur_<subject id> people.")
    distance_min: float = param(Float(exclusive_minimum=0, unit="m"), 3.0,
                                "Nearest a diver stands from the vehicle's start.")
    distance_max: float = param(Float(exclusive_minimum=0, unit="m"), 6.0,
                                "Farthest a diver stands from the vehicle's start.")
    depth: float = param(Float(minimum=0, maximum=100, unit="m"), 2.5,
                         "Depth of the vehicle at the start and of the divers' torso centres.")
    depth_jitter: float = param(Float(minimum=0, unit="m"), 0.3,
                                "The divers' depths vary by up to this much.")
    facing_jitter_deg: float = param(Float(0, 90, unit="deg"), 15.0,
                                     "Divers face the vehicle's start, give or take this much.")
    motion: str = param(Str(choices=("natural", "still")), "natural",
                        "natural: divers sway, bob and turn a little; still: postures only.")
    face_vehicle: bool = param(Bool(), True,
                               "Divers turn to face the vehicle once it comes within "
                               "attention_range, as divers working with a robot do.")
    attention_range: float = param(Float(exclusive_minimum=0, unit="m"), 8.0,
                                   "How close the vehicle must be for a diver to turn to it.")
    turn_rate_deg: float = param(Float(exclusive_minimum=0, maximum=360, unit="deg/s"), 20.0,
                                 "How fast a diver turns to face the vehicle.")
    camera: str = param(Str(choices=("1080p", "720p")), "1080p",
                        "Camera preset of the vehicle's camera (perception.camera presets).")
    camera_pitch_deg: float = param(Float(-90, 90, unit="deg"), 0.0,
                                    "Tilt of the camera on the vehicle, positive up.")
    boot: bool = param(Bool(), False,
                       "Start the simulated ArduSub just booted, at the mission's first instant "
                       "(as 'diverid sim --boot'): arming refused for ~2 s, depth modes refused "
                       "and status CRITICAL until an altitude estimate, LOCAL_POSITION_NED only "
                       "once an EKF origin exists; INIT waits up to vehicle.ready_timeout.")
    preset: str = param(Str(choices=tuple(WATER_PRESETS)), DEFAULT_WATER_PRESET,
                        "Difficulty of the simulated water: calm (clear, upright divers facing "
                        "the robot, the training set's estimator, no strangers, still water: the "
                        "simulator as it always was), pool (a pool test dive: another session's "
                        "estimator noise, tilts and turns, bubbles, a stranger, several people in "
                        "view, camera latency and drops) or open_water (murky and moving: less "
                        "visibility varying with depth and time, more failures, strangers and a "
                        "swimmer, a current with gusts). Every knob below overrides the preset's "
                        "value (drivers.sim.water.PRESETS).")
    visibility: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None,
                            'Turbidity: underwater visibility at the surface; divers farther away are not seen at all (calm 12 m).' + _PRESET)
    pose_max_range: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None,
                            'Beyond this range the pose estimator gives a person box only (calm 6 m).' + _PRESET)
    noise_scale: float | None = param(Nullable(Float(0, 5)), None,
                            "Pose estimator underwater: keypoint noise SD in COCO OKS units (the training set's: 0.1)." + _PRESET)
    pixel_noise: float | None = param(Nullable(Float(0, 100, unit="px")), None,
                            "Keypoint noise independent of the person's size (blur, heatmap stride)." + _PRESET)
    fast_arm_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per arm and frame: the arm moved fast and the wrist (and partly the elbow) is thrown off.' + _PRESET)
    swap_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per frame: the whole body labelled left-for-right.' + _PRESET)
    pair_swap_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per frame: one left/right pair of joints exchanged.' + _PRESET)
    miss_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Per keypoint and frame: the joint is not reported.' + _PRESET)
    garbage_rate: float | None = param(Nullable(Float(0, 1)), None,
                            "Per frame: the whole pose scattered over the person's box." + _PRESET)
    tilt_deg: float | None = param(Nullable(Float(0, 90, unit="deg")), None,
                            'Divers hover at a tilt: SD of their pitch (roll: half of it), drawn per behaviour slot.' + _PRESET)
    horizontal_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Share of behaviour slots a diver swims horizontally (pitched 80 deg).' + _PRESET)
    turn_away_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Share of behaviour slots a diver turns away (100-180 deg off its heading).' + _PRESET)
    behaviour_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=3600, unit="s")), None,
                            'Length of a behaviour slot (attitude changes smoothly between slots).' + _PRESET)
    bubble_rate: float | None = param(Nullable(Float(0, 1)), None,
                            "Share of breaths whose exhaled bubbles hide the diver's head and shoulders." + _PRESET)
    breath_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=60, unit="s")), None,
                            'Time between breaths.' + _PRESET)
    bubble_duration_s: float | None = param(Nullable(Float(0, 60, unit="s")), None,
                            "How long a breath's bubbles hide the joints." + _PRESET)
    visibility_depth_loss: float | None = param(Nullable(Float(0, 1)), None,
                            'Turbidity: share of the visibility lost per metre of depth.' + _PRESET)
    visibility_variation: float | None = param(Nullable(Float(0, 0.9)), None,
                            "Turbidity: relative amplitude of the visibility's variation over time." + _PRESET)
    visibility_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=86400, unit="s")), None,
                            'Period of that variation.' + _PRESET)
    turbidity_noise: float | None = param(Nullable(Float(0, 5)), None,
                            'Extra keypoint noise (OKS units) at the visibility range, growing with (range/visibility)^2.' + _PRESET)
    attenuation: float | None = param(Nullable(Float(0, 10)), None,
                            'Detection confidence falls by exp(-attenuation * range / visibility).' + _PRESET)
    mutual_occlusion: bool | None = param(Nullable(Bool()), None,
                            'Keypoints of a diver on the silhouette of a nearer one are not reported.' + _PRESET)
    strangers: int | None = param(Nullable(Int(0, 10)), None,
                            'ANSUR II people the models never saw, in dive gear, among the divers.' + _PRESET)
    swimmers: int | None = param(Nullable(Int(0, 10)), None,
                            'Never-seen people without gear (swimmer posture) among the divers.' + _PRESET)
    arc_deg: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=360, unit="deg")), None,
                            'Everyone stands within this arc of bearings from the start (360: evenly around it; less: several in view at once).' + _PRESET)
    current_speed: float | None = param(Nullable(Float(0, 2, unit="m/s")), None,
                            'Steady water current carrying the vehicle.' + _PRESET)
    current_direction_deg: float | None = param(Nullable(Float(0, 360, unit="deg")), None,
                            'Where the current flows to, clockwise from north (default: drawn from the seed).' + _PRESET)
    gust_speed: float | None = param(Nullable(Float(0, 2, unit="m/s")), None,
                            "Amplitude of the current's gusts (along and across it)." + _PRESET)
    gust_period_s: float | None = param(Nullable(Float(exclusive_minimum=0, maximum=3600, unit="s")), None,
                            'Period of the gusts.' + _PRESET)
    latency_s: float | None = param(Nullable(Float(0, 5, unit="s")), None,
                            'Camera: a frame reaches the pose estimator this long after capture.' + _PRESET)
    frame_drop_rate: float | None = param(Nullable(Float(0, 1)), None,
                            'Camera: share of frames lost.' + _PRESET)


@dataclass(frozen=True)
class EventChanges:
    """Parameters an event changes (only those given)."""

    target: str | None = param(Nullable(Str(pattern=LABEL_PATTERN, what="a diver label")), None,
                               "New target (a label, or 'random' online).")
    approach_distance: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None)
    approach_tolerance: float | None = param(Nullable(Float(exclusive_minimum=0, unit="m")), None)
    hold_time: float | None = param(Nullable(Float(minimum=0, unit="s")), None)
    reject_threshold: float | None = param(Nullable(Float(0, 1)), None)

    def changes(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) is not None}


@dataclass(frozen=True)
class EventSpec:
    """A scheduled change, e.g. a new target given to the robot mid-mission."""

    at: float = param(Float(minimum=0, unit="s"), doc="Mission time of the change.")
    set: EventChanges = param(Section(EventChanges), doc="Parameters to change.")


@dataclass(frozen=True)
class TimeoutSpec:
    """Raise ``outcome`` when the state has run for ``after`` seconds."""

    after: float = param(Float(exclusive_minimum=0, maximum=86_400, unit="s"),
                         doc="Seconds in the state (at most a day).")
    outcome: str = param(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                         doc="The outcome raised (map it under transitions).")


@dataclass(frozen=True)
class RetrySpec:
    """How often a state may be entered again through its own transitions."""

    max: int = param(Int(1, 10_000), doc="Times in a row the state may be entered again "
                     "through an outcome mapped to itself (a retry).")
    then: str = param(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                      doc="The outcome raised instead once the retries are used up (map it "
                          "under transitions, to another state).")


#: Parallel policies given by name (``policy: all`` / ``policy: first``).
PARALLEL_POLICIES = ("all", "first")
#: The outcome of a parallel state with ``policy: all``.
ALL_DONE_OUTCOME = "done"


@dataclass(frozen=True)
class PolicySpec:
    """When a parallel state ends, and with which outcome.

    ``all``: once every region has ended, with the outcome ``done``.
    ``first``: as soon as one region ends, with that region's outcome (the
    other regions are stopped). A map (``{map: {outcome: {REGION:
    region_outcome, ...}}, default: outcome}``): as soon as every region an
    entry names has ended with the outcome it gives, with the entry's
    outcome (first entry first); once every region has ended and no entry
    matched, with ``default``.
    """

    kind: str
    map: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    default: str | None = None


class _PolicyKind(RawNode):
    """``all``, ``first`` or ``{map: {...}, default: outcome}`` (checked with the regions)."""

    def __init__(self):
        super().__init__({"anyOf": [
            {"enum": list(PARALLEL_POLICIES)},
            {"type": "object", "properties": {
                "map": {"type": "object", "additionalProperties": {
                    "type": "object", "additionalProperties": {"type": "string"}}},
                "default": {"type": "string"}},
             "required": ["map", "default"], "additionalProperties": False}]},
            what="all, first, or a mapping {map: {outcome: {REGION: region_outcome}}, "
                 "default: outcome}")

    def check(self, node, path, ck):
        if isinstance(node, ScalarNode) and not is_reported(node):
            value = _plain_value(node)
            if value in PARALLEL_POLICIES:
                return node
            ck.error(node, path, describe_node(node, True), self.expected())
            return INVALID
        return super().check(node, path, ck)


_SUBMISSION_DOC = ("A sub-mission: ``mission: file.yaml`` (relative to this file) or an inline "
                   "``states:`` block, with its own ``outcomes`` (its exits, mapped by this "
                   "state's transitions), ``parameters`` (defaults, overridden by this state's "
                   "``params``; ``${name}`` in the sub-mission's values stands for them) and "
                   "``guards``.")


@dataclass(frozen=True)
class _StateSection:
    """One state of the machine: a class (``class``), a sub-mission
    (``mission`` or ``states``) or parallel regions (``parallel``)."""

    class_: str | None = param(
        Nullable(Str(pattern=CLASS_PATTERN, what="a built-in state class, package.module:Class "
                                                 "or file.py:Class")), None,
        "Built-in short name (Init, Search, Approach, DataCollection, AngleYaw, ModelTraining, "
        "Identification, Surface, Conclusion), an installed module's class "
        "package.module:Class, or a file next to the mission file, file.py:Class. A custom "
        "class is code: its module runs when the mission is loaded (validate too).")
    mission: str | None = param(Nullable(PathStr(what="a sub-mission YAML file")), None,
                                _SUBMISSION_DOC)
    states: Any = param(Nullable(RawNode(what="a mapping of state names to states")), None,
                        "An inline sub-mission's states (see mission); beside mission, "
                        "changes merged into the file's states (e.g. --set "
                        "states.FIND_DIVER.states.SEARCH.timeout.after=10).")
    outcomes: tuple[str, ...] | None = param(
        Nullable(ListOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"), min_items=1)),
        None, "An inline sub-mission's outcomes: the names its transitions may lead to "
              "instead of a state, each mapped by this state's transitions.")
    initial: str | None = param(Nullable(Str(pattern=STATE_NAME_PATTERN, what="a state name")),
                                None, "An inline sub-mission's first state; default: the first "
                                      "one listed.")
    parameters: Any = param(Nullable(RawNode(what="a mapping of parameter names to defaults")),
                            None, "An inline sub-mission's parameters and their defaults.")
    guards: Any = param(Nullable(RawNode(what="a mapping of guard names to guards")), None,
                        "An inline sub-mission's guards (mission.guards): each raises one of "
                        "its outcomes, whatever state of it is active.")
    parallel: dict[str, Any] | None = param(
        Nullable(MapOf(Str(pattern=STATE_NAME_PATTERN, what="a region name"),
                       RawNode(what="a region: a sub-mission {mission: file.yaml} or "
                                    "{states: ..., outcomes: [...]}"))), None,
        "Regions that run at the same time, each a sub-mission; they step in the order "
        "listed (a later region's setpoint wins). policy says when the state ends.")
    policy: Any = param(Nullable(_PolicyKind()), None,
                        "A parallel state's policy: all (every region ended: outcome done), "
                        "first (the first region's outcome wins), or {map: {outcome: {REGION: "
                        "region_outcome}}, default: outcome}. Required with parallel.")
    params: Any = param(Nullable(RawNode(what="a mapping of the class's parameters")), None,
                        "Parameters of the state class, or of the sub-mission.")
    timeout: TimeoutSpec | None = param(Nullable(Section(TimeoutSpec)), None,
                                        "Raise an outcome after some time in the state.")
    retries: RetrySpec | None = param(Nullable(Section(RetrySpec)), None,
                                      "Retry limit: outcomes mapped to the state itself re-enter "
                                      "it at most max times in a row, then the outcome then is "
                                      "raised instead.")
    on_error: str | None = param(Nullable(Str(pattern=OUTCOME_PATTERN, what="an outcome name")),
                                 None, "An exception in the state (or in a state of its "
                                       "sub-mission without its own on_error) raises this "
                                       "outcome instead of aborting the mission; the traceback "
                                       "goes to the log. Default: abort.")
    transitions: dict[str, str] | None = param(
        Nullable(MapOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                       Str(pattern=STATE_NAME_PATTERN, what="a state name"))), None,
        "outcome: NEXT_STATE for every outcome the state can raise (in a sub-mission: a "
        "state, or one of its outcomes).")
    description: str | None = param(Nullable(Str(max_length=10_000)), None,
                                    "What the state is for.")


@dataclass(frozen=True, kw_only=True)
class _SubMissionDocument:
    """A sub-mission file: states with their own outcomes, reusable by missions
    (``mission: file.yaml`` in a state) with parameters they may override."""

    version: int = param(Int(1, 1), 1, "Format version.")
    description: str | None = param(Nullable(Str(max_length=10_000)), None,
                                    "What the sub-mission does.")
    parameters: Any = param(Nullable(RawNode(what="a mapping of parameter names to defaults")),
                            None, "Parameters and their defaults; a mission's state overrides "
                                  "them with params; ``${name}`` in a value stands for one.")
    outcomes: tuple[str, ...] = param(
        ListOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"), min_items=1),
        doc="The sub-mission's exits: names its transitions may lead to instead of a state.")
    initial: str | None = param(Nullable(Str(pattern=STATE_NAME_PATTERN, what="a state name")),
                                None, "The first state; default: the first one listed.")
    guards: Any = param(Nullable(RawNode(what="a mapping of guard names to guards")), None,
                        "Guards (mission.guards) watching every state of the sub-mission.")
    states: Any = param(RawNode(what="a mapping of state names to states"),
                        doc="The states, by name.")


SUBMISSION_DOCUMENT = Section(_SubMissionDocument,
                              what="a sub-mission: a mapping with outcomes and states")


def _state_section() -> Section:
    # "class" is a Python keyword: the YAML key ``class`` is the attribute ``class_``.
    return Section(_StateSection, what="a state: {class (or mission, states, parallel), params, "
                   "timeout, transitions}", keys={"class": "class_"})


@dataclass(frozen=True, kw_only=True)
class _Document:
    """A diverid mission: its framework, parameters, sections and states."""

    version: int = param(Int(1, 1), 1, "Format version.")
    mission: str = param(Str(what="a mission name"), doc="Name of the mission.")
    framework: str = param(Str(choices=FRAMEWORKS),
                           doc="offline (pre-trained models) or online (trained during the "
                               "mission).")
    description: str | None = param(Nullable(Str(max_length=10_000)), None,
                                    "What the mission does.")
    parameters: Parameters = param(Section(Parameters), Parameters(), Parameters.__doc__)
    vehicle: VehicleSpec = param(Section(VehicleSpec), VehicleSpec(), VehicleSpec.__doc__)
    perception: PerceptionSpec = param(Section(PerceptionSpec), PerceptionSpec(),
                                       PerceptionSpec.__doc__)
    control: ControlSpec = param(Section(ControlSpec), ControlSpec(), ControlSpec.__doc__)
    world: WorldSpec = param(Section(WorldSpec), WorldSpec(), WorldSpec.__doc__)
    simulator: SimulatorSpec = param(Section(SimulatorSpec), SimulatorSpec(),
                                     SimulatorSpec.__doc__)
    events: tuple[EventSpec, ...] = param(ListOf(Section(EventSpec)), (),
                                          "Scheduled parameter changes.")
    initial: str | None = param(Nullable(Str(pattern=STATE_NAME_PATTERN, what="a state name")),
                                None, "The first state; default: the first one listed.")
    guards: Any = param(Nullable(RawNode(what="a mapping of guard names to guards")), None,
                        "Guards (mission.guards) watching the whole mission: each preempts "
                        "whatever state is active with its outcome, mapped under transitions.")
    transitions: dict[str, str] | None = param(
        Nullable(MapOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                       Str(pattern=STATE_NAME_PATTERN, what="a state name"))), None,
        "Where each outcome of the mission's guards leads: outcome: STATE.")
    states: dict[str, _StateSection] = param(
        MapOf(Str(pattern=STATE_NAME_PATTERN, what="a state name (letters, digits, _)"),
              _state_section()),
        doc="The states, by name.")


DOCUMENT = Section(_Document, what="a mission: a mapping with mission, framework and states")


# --------------------------------------------------------------------------- the result

@dataclass(frozen=True)
class StateSpec:
    """A validated state: a class (resolved) with its params, a sub-mission
    (``machine``) or parallel regions (``regions`` and ``policy``); its
    timeout, retries, on_error and transitions.

    Attributes:
        path: the state's place in the machine: ``FIND.SEARCH`` for SEARCH
            inside the sub-mission state FIND (its name at the top level).
    """

    name: str
    cls: type | None
    class_name: str
    params: Any
    timeout: TimeoutSpec | None
    transitions: dict[str, str]
    description: str | None = None
    retries: RetrySpec | None = None
    on_error: str | None = None
    machine: "MachineSpec | None" = None
    regions: "dict[str, MachineSpec] | None" = None
    policy: PolicySpec | None = None
    path: str = ""

    @property
    def kind(self) -> str:
        """``state`` (a class), ``submission`` or ``parallel``."""
        return "parallel" if self.regions is not None else (
            "submission" if self.machine is not None else "state")

    @property
    def terminal(self) -> bool:
        return bool(getattr(self.cls, "terminal", False))

    def own_outcomes(self, framework: str) -> tuple[str, ...]:
        """What the class, the sub-mission or the regions raise in this framework."""
        if self.cls is not None:
            return tuple(self.cls.outcomes_for(framework))
        if self.machine is not None:
            return self.machine.exits_for(framework)
        return self.policy_outcomes(framework)

    def declared_outcomes(self) -> tuple[str, ...]:
        """Every outcome the state could raise in any framework (for the YAML's transitions)."""
        if self.cls is not None:
            return tuple(self.cls.outcomes)
        if self.machine is not None:
            return self.machine.outcomes
        if self.policy is not None and self.policy.kind == "first" and self.regions:
            names: list[str] = []
            for region in self.regions.values():
                names += [o for o in region.outcomes if o not in names]
            return tuple(names)
        return self.policy_outcomes(FRAMEWORKS[0])

    def policy_outcomes(self, framework: str) -> tuple[str, ...]:
        policy = self.policy
        if policy is None or self.regions is None:
            return ()
        if policy.kind == "all":
            return (ALL_DONE_OUTCOME,)
        if policy.kind == "first":
            names: list[str] = []
            for region in self.regions.values():
                names += [o for o in region.exits_for(framework) if o not in names]
            return tuple(names)
        return tuple(list(policy.map) + ([policy.default] if policy.default not in policy.map
                                         else []))

    def outcomes(self, framework: str) -> tuple[str, ...]:
        """The outcomes the state can raise in this framework (with its timeout's,
        its retries' and its on_error's)."""
        names = list(self.own_outcomes(framework))
        extra = [self.timeout.outcome if self.timeout else None,
                 self.retries.then if self.retries else None, self.on_error]
        names += [o for o in extra if o is not None and o not in names]
        return tuple(names)


@dataclass(frozen=True)
class MachineSpec:
    """A validated machine: the mission's, a sub-mission's or a region's.

    Attributes:
        states: by name, in file order.
        initial: the first state.
        outcomes: the exits a sub-mission declares (empty for the mission).
        guards: watching every state of this machine.
        source: the file it comes from (a sub-mission file, or the mission's).
        parameters: the sub-mission's parameter values after overrides.
    """

    states: dict[str, StateSpec]
    initial: str
    outcomes: tuple[str, ...] = ()
    guards: dict[str, GuardSpec] = dataclasses.field(default_factory=dict)
    source: str = ""
    parameters: dict[str, Any] = dataclasses.field(default_factory=dict)
    description: str | None = None

    def exits_for(self, framework: str) -> tuple[str, ...]:
        """The declared outcomes this machine can end with in a framework (a
        transition or a guard leads to them), in declaration order."""
        reached = {g.outcome for g in self.guards.values()}
        for state in self.states.values():
            for outcome in state.outcomes(framework):
                dest = state.transitions.get(outcome)
                if dest in self.outcomes:
                    reached.add(dest)
        return tuple(o for o in self.outcomes if o in reached)

    def walk(self):
        """Every state of this machine and of the machines inside it, depth first."""
        for state in self.states.values():
            yield state
            for inner in ([state.machine] if state.machine else []) + list(
                    (state.regions or {}).values()):
                yield from inner.walk()


@dataclass(frozen=True)
class MissionSpec:
    """A validated mission file, ready for :class:`mission.engine.Engine`."""

    name: str
    framework: str
    description: str | None
    parameters: Parameters
    vehicle: VehicleSpec
    perception: PerceptionSpec
    control: ControlSpec
    world: WorldSpec
    events: tuple[EventSpec, ...]
    initial: str
    states: dict[str, StateSpec]
    source: str = "<mission>"
    base_dir: Path = Path(".")
    #: key path → ``file:line:column`` (or ``--set ...``) of its value.
    locations: dict[str, str] = dataclasses.field(default_factory=dict, repr=False,
                                                  compare=False)
    simulator: SimulatorSpec = SimulatorSpec()
    #: The mission's guards and where their outcomes lead (top-level ``transitions``).
    guards: dict[str, GuardSpec] = dataclasses.field(default_factory=dict)
    transitions: dict[str, str] = dataclasses.field(default_factory=dict)

    @property
    def machine(self) -> MachineSpec:
        """The mission's own machine (its states, initial state and guards)."""
        return MachineSpec(self.states, self.initial, (), self.guards, self.source)

    def leaves(self) -> dict[str, StateSpec]:
        """Every state that runs a class, at any depth, by path (``FIND.SEARCH``)."""
        return {s.path: s for s in self.machine.walk() if s.cls is not None}

    def state(self, name: str) -> StateSpec:
        """A state by its path (``FIND.SEARCH``) or, when only one state has it,
        its name (``SEARCH``).

        Raises:
            KeyError: no such state, or the name is not unique.
        """
        every = {s.path: s for s in self.machine.walk()}
        if name in every:
            return every[name]
        found = [s for s in every.values() if s.name == name]
        if len(found) != 1:
            raise KeyError(name)
        return found[0]

    def where(self, path: str) -> str:
        """``location: key.path`` for messages about a value after loading."""
        return f"{self.locations.get(path, self.source)}: {path}"

    @property
    def models_path(self) -> Path:
        """``parameters.models_dir`` resolved against the mission file's directory."""
        path = Path(self.parameters.models_dir).expanduser()
        return path if path.is_absolute() else self.base_dir / path

    @property
    def terminal_states(self) -> list[str]:
        return [name for name, s in self.states.items() if s.terminal]


# --------------------------------------------------------------------------- model check

#: ``(models_dir, model, framework) -> None`` when usable, else
#: ``(what was found, what was expected)``. Swappable: the model format is
#: owned by :mod:`perception`.
ModelCheck = Callable[[Path, str, str], "tuple[str, str] | None"]


def manifest_model_check(models_dir: Path, model: str, framework: str) -> tuple[str, str] | None:
    """Default check: the models directory exists and holds ``manifest.json``.

    Offline missions need every model there; online missions need it only
    for the pre-trained embedding of the ``*_NN_*`` models.
    """
    if framework == "online" and "_NN_" not in model:
        return None
    expected = (f"a directory of trained models with manifest.json (for {model}; train them "
                "with `diverid train`)")
    if not models_dir.is_dir():
        return f"{os.path.normpath(models_dir)!r}, which is not a directory", expected
    if not (models_dir / "manifest.json").is_file():
        return f"{os.path.normpath(models_dir)!r} without manifest.json", expected
    return None


_USE_WIRING = object()


# --------------------------------------------------------------------------- overrides

_OVERRIDE = re.compile(r"\s*([A-Za-z_][\w]*(?:\.[A-Za-z_][\w]*|\[\d+\])*)\s*=(.*)", re.S)
_PATH_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+)\]")


def _mark(origin: str) -> Mark:
    return Mark(origin, 0, 0, 0, None, None)


def _register(node: Node, origin: str, origins: dict[int, str]) -> None:
    """Locate every node of an override subtree at its ``--set``."""
    origins[id(node)] = origin
    if isinstance(node, MappingNode):
        for k, v in node.value:
            _register(k, origin, origins)
            _register(v, origin, origins)
    elif isinstance(node, SequenceNode):
        for v in node.value:
            _register(v, origin, origins)


def _is_null(node: Node) -> bool:
    return isinstance(node, ScalarNode) and node.tag == "tag:yaml.org,2002:null"


def _new_node(kind: type, origin: str, origins: dict[int, str], value: Any = None) -> Node:
    tag = "tag:yaml.org,2002:map" if kind is MappingNode else "tag:yaml.org,2002:str"
    node = kind(tag, [] if value is None else value, start_mark=_mark(origin))
    origins[id(node)] = origin
    return node


def _set_path(root: Node, tokens: list[str | int], value: Node, origin: str,
              origins: dict[int, str]) -> InputError | None:
    """Put ``value`` at ``tokens`` in the tree, creating missing mappings."""
    node, walked = root, ""
    for i, token in enumerate(tokens):
        last = i == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(node, SequenceNode) or token >= len(node.value):
                found = (f"a list of {len(node.value)}" if isinstance(node, SequenceNode)
                         else describe_node(node, True))
                return InputError(f"found {found}, expected a list with an item [{token}]",
                                  f"{origin}: {walked}")
            if last:
                node.value[token] = value
            node, walked = node.value[token], join_path(walked, token)
            continue
        if not isinstance(node, MappingNode):
            return InputError(f"found {describe_node(node, True)}, expected a mapping to set "
                              f"{token!r} in", f"{origin}: {walked}")
        walked = join_path(walked, token)
        entry = next((j for j, (k, _) in enumerate(node.value)
                      if isinstance(k, ScalarNode) and k.value == token), None)
        if entry is None:
            key = _new_node(ScalarNode, origin, origins, token)
            node.value.append((key, value if last else _new_node(MappingNode, origin, origins)))
            entry = len(node.value) - 1
        elif last:
            node.value[entry] = (node.value[entry][0], value)
        elif _is_null(node.value[entry][1]):  # ``world:`` left empty in the file
            node.value[entry] = (node.value[entry][0], _new_node(MappingNode, origin, origins))
        node = node.value[entry][1]
    return None


def apply_overrides(root: Node | None, overrides: Sequence[str],
                    origins: dict[int, str], errors: list[InputError]) -> Node | None:
    """Merge ``key.path=value`` overrides into a composed YAML tree.

    The value is read as YAML (``20`` is an int, ``[a, b]`` a list). Keys
    missing on the way are created, so ``--set world.fov_deg=60`` works
    without a ``world:`` section; the merged tree is then validated like
    the file.
    """
    for text in overrides:
        shown = text if text.isprintable() else text.encode("unicode_escape").decode("ascii")
        origin = f"--set {abbreviate(shown, 200)}"
        match = _OVERRIDE.fullmatch(text)
        if match is None:
            errors.append(InputError(f"found {text!r}, expected key.path=value "
                                     "(e.g. parameters.F=20)", origin))
            continue
        path_text, value_text = match.group(1), match.group(2)
        tokens = [int(i) if i else k for k, i in _PATH_TOKEN.findall(path_text)]
        if len(tokens) > MAX_DEPTH:
            errors.append(InputError(f"found a key path of {len(tokens)} parts, expected at "
                                     f"most {MAX_DEPTH}", origin))
            continue
        local = Checker(origin, location=origin)
        value = _compose(value_text, origin, local, path_text) if value_text.strip() else None
        if value is _FAILED or local.errors:
            errors.extend(local.errors)
            continue
        if value is None:
            value = ScalarNode("tag:yaml.org,2002:null", "", start_mark=_mark(origin))
        _register(value, origin, origins)
        if root is None or _is_null(root):
            root = _new_node(MappingNode, origin, origins)
        problem = _set_path(root, tokens, value, origin, origins)
        if problem is not None:
            errors.append(problem)
    return root


# --------------------------------------------------------------------------- loading

def _find(node: Node | None, *keys: str | int, key_node: bool = False) -> Node | None:
    """The node at ``keys`` (or, with ``key_node``, the key node of the last one)."""
    found_key = None
    for key in keys:
        if isinstance(key, int) and isinstance(node, SequenceNode) and key < len(node.value):
            node, found_key = node.value[key], None
        elif isinstance(key, str) and isinstance(node, MappingNode):
            hit = next(((k, v) for k, v in node.value
                        if isinstance(k, ScalarNode) and k.value == key), None)
            if hit is None:
                return None
            found_key, node = hit
        else:
            return None
    return found_key if key_node else node


def _locations(root: Node, ck: Checker) -> dict[str, str]:
    """Where every value of the tree is, by key path."""
    found: dict[str, str] = {}
    stack: list[tuple[str, Node]] = [("", root)]
    while stack:
        path, node = stack.pop()
        if path:
            found[path] = ck.where(node)
        if isinstance(node, MappingNode):
            stack.extend((join_path(path, k.value), v) for k, v in node.value
                         if isinstance(k, ScalarNode))
        elif isinstance(node, SequenceNode):
            stack.extend((join_path(path, i), v) for i, v in enumerate(node.value))
    return found


def resolve_state_class(name: str, search_dir: Path | None = None
                        ) -> tuple[type | None, str | None]:
    """``(class, None)`` for a built-in short name or an import path, else
    ``(None, what is wrong)``.

    A mission that names its own classes is code: the module it names runs
    when the mission is loaded (``diverid validate`` too). Only that module
    runs, and only once it is known to define the class:

    - ``file.py:Class`` (or ``dir/file.py:Class``) is a file relative to the
      mission file's directory (``search_dir``);
    - ``package.module:Class`` is an installed module (on ``sys.path``), or,
      when none is installed under that name, ``package/module.py`` next to
      the mission file. A name that is both is refused (write the file form).

    The module's source is read first, without running it: it must define
    (or import) ``Class`` at its top level, so ``os:system`` or ``this:x``
    import nothing. A file next to the mission is loaded under a private
    module name and the mission's folder is never put on ``sys.path``, so it
    can shadow no installed module.
    """
    from .states import BUILTIN_STATES

    if ":" not in name:
        path = BUILTIN_STATES.get(name)
        if path is None:
            close = difflib.get_close_matches(name, list(BUILTIN_STATES), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            return None, ("a built-in state class (" + ", ".join(BUILTIN_STATES)
                          + ") or package.module:Class" + hint)
        module_name, _, attr = path.partition(":")
        import importlib
        return _check_state_class(getattr(importlib.import_module(module_name), attr, None),
                                  name, module_name, attr)
    module_name, _, attr = name.rpartition(":")
    if module_name.endswith(".py") or "/" in module_name:
        file = Path(module_name).expanduser()
        if not file.is_absolute():
            file = (search_dir or Path(".")) / file
        try:
            found = file.is_file()
        except (OSError, ValueError):
            found = False
        if not found:
            return None, f"a Python file {module_name} (relative to the mission file's folder)"
        origin, installed = file, False
    else:
        installed_origin = _installed_module_file(module_name)
        sidecar = (search_dir or Path(".")) / (module_name.replace(".", "/") + ".py")
        try:
            sidecar_origin = sidecar if sidecar.is_file() else None
        except (OSError, ValueError):
            sidecar_origin = None
        if installed_origin is not None and sidecar_origin is not None \
                and _same_file(installed_origin, sidecar_origin) is False:
            return None, (f"one module {module_name}: both {sidecar.name} next to the mission "
                          f"file and the installed module {module_name} exist (write "
                          f"'{sidecar.name}:{attr}' for the file)")
        if installed_origin is None and sidecar_origin is None:
            return None, (f"an importable module: {module_name.replace('.', '/')}.py next to "
                          f"the mission file, or an installed module {module_name} (found "
                          "neither)")
        installed = installed_origin is not None
        origin = installed_origin if installed else sidecar_origin
    if origin == "built-in":
        return None, (f"a state class defined in a Python source file ({module_name} is built "
                      "into Python or compiled; it was not imported)")
    problem = _defines_class(Path(origin), attr)
    if problem is not None:
        return None, problem
    try:
        if installed:
            import importlib
            module = importlib.import_module(module_name)
        else:
            module = _load_file_module(Path(origin))
    except (Exception, SystemExit) as exc:  # the user's module failed: say how
        return None, (f"a module that imports ({module_name} failed: "
                      f"{type(exc).__name__}: {abbreviate(str(exc), 200)})")
    return _check_state_class(getattr(module, attr, None), name, module_name, attr)


def _installed_module_file(module_name: str) -> Path | str | None:
    """The source file of an installed module, found on ``sys.path`` without
    importing it or its packages (``"built-in"`` for a module without one)."""
    import importlib.machinery
    import importlib.util
    import sys

    parts = module_name.split(".")
    if any(not part.isidentifier() for part in parts):
        return None
    if module_name in sys.builtin_module_names:
        return "built-in"
    locations: list[str] | None = None
    spec = None
    for i, part in enumerate(parts):
        try:
            # The top level through every finder (editable installs have their
            # own), which imports nothing; submodules in their package's folders.
            spec = (importlib.util.find_spec(part) if i == 0 else
                    importlib.machinery.PathFinder.find_spec(".".join(parts[:i + 1]), locations))
        except (ImportError, ValueError, OSError):
            return None
        if spec is None:
            return None
        if i < len(parts) - 1:
            locations = list(spec.submodule_search_locations or [])
            if not locations:
                return None
    if spec is None or not spec.origin or spec.origin in ("built-in", "frozen"):
        return "built-in" if spec is not None else None
    if not spec.origin.endswith(".py"):
        return "built-in"  # an extension module: no source to read
    return Path(spec.origin)


def _same_file(a: Path | str, b: Path | str) -> bool | None:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, ValueError):
        return None


def _defines_class(path: Path, attr: str) -> str | None:
    """None when the module source at ``path`` defines or imports ``attr`` at
    its top level; else what was expected. Reads, never runs, the module."""
    import ast

    try:
        source = path.read_text(encoding="utf-8")
        tree = ast.parse(source, filename=str(path))
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError) as exc:
        return f"a readable Python module ({path.name}: {type(exc).__name__}: {exc})"
    for statement in tree.body:
        if isinstance(statement, ast.ClassDef) and statement.name == attr and statement.bases:
            return None
        if isinstance(statement, ast.ImportFrom) and any(
                (alias.asname or alias.name) == attr for alias in statement.names):
            return None
    return (f"a state class {attr} defined in {path.name} (class {attr}(State): ... at its top "
            "level); the module was not imported")


_FILE_MODULES: dict[str, tuple[tuple[int, int], Any]] = {}


def _load_file_module(path: Path):
    """Run the Python file ``path`` as a module of a private name (never one an
    installed module could have), once per version of the file."""
    import hashlib
    import importlib.util
    import sys

    path = path.resolve()
    info = path.stat()
    stamp = (info.st_mtime_ns, info.st_size)
    key = str(path)
    cached = _FILE_MODULES.get(key)
    if cached is not None and cached[0] == stamp:
        return cached[1]
    digest = hashlib.sha1(key.encode("utf-8", "surrogatepass")).hexdigest()[:12]
    stem = re.sub(r"\W", "_", path.stem)
    private = f"_diverid_mission_states_{digest}_{stem}"
    spec = importlib.util.spec_from_file_location(private, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[private] = module  # dataclasses look their module up while it runs
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(private, None)
        raise
    _FILE_MODULES[key] = (stamp, module)
    return module


def _check_state_class(cls: Any, name: str, module_name: str, attr: str
                       ) -> tuple[type | None, str | None]:
    """Is ``cls`` a state class the engine can construct and run?"""
    import inspect

    from .states.base import State

    if cls is None:
        return None, f"a class {attr} in module {module_name}"
    if not (isinstance(cls, type) and issubclass(cls, State)):
        return None, f"a subclass of mission.states.base.State ({name} is not)"
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        return None, f"a state class that defines {missing}() ({name} does not)"
    outcomes = getattr(cls, "outcomes", None)
    if not isinstance(outcomes, (tuple, list)) or not all(isinstance(o, str) for o in outcomes):
        return None, f"a state class whose outcomes are a tuple of names ({name}: {outcomes!r})"
    bad = [o for o in outcomes if not re.fullmatch(OUTCOME_PATTERN, o) or _reserved(o)]
    if bad:
        return None, f"a state class whose outcomes are valid names ({name} declares {bad})"
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        return None, f"a state class whose Params is a dataclass ({name}.Params is not)"
    undeclared = [f.name for f in dataclasses.fields(params)
                  if f.init and "kind" not in f.metadata]
    if undeclared:
        return None, (f"Params fields declared with mission.fields.param() ({name}.Params."
                      f"{undeclared[0]} is not)")
    for framework in FRAMEWORKS:
        try:
            raised = tuple(cls.outcomes_for(framework))
        except Exception as exc:  # the user's classmethod failed
            return None, (f"a state class whose outcomes_for({framework!r}) works ({name}: "
                          f"{type(exc).__name__}: {abbreviate(str(exc), 200)})")
        if not set(raised) <= set(outcomes) or not all(isinstance(o, str) for o in raised):
            return None, (f"outcomes_for({framework!r}) within the class's outcomes ({name} "
                          f"gives {list(raised)})")
    return cls, None


def _reserved(outcome: str) -> bool:
    return outcome in RESERVED_OUTCOMES or outcome.startswith(RESERVED_OUTCOME_PREFIXES)


_FAILED: Any = object()


def _compose(text: str, source: str, ck: Checker, path: str = "") -> Node | None:
    """The node tree of YAML text (:func:`mission.fields.compose`), or
    :data:`_FAILED` with the problems in ``ck`` (a YAML syntax error
    located at its line and column)."""
    try:
        root, ok = compose(text, ck, path)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        if ck.location is not None:
            where = ck.location
        else:
            where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        problem = " ".join((exc.problem or "unreadable YAML").split())
        if ck.location is not None:  # a --set value
            ck.errors.append(InputError(f"found a value that is not valid YAML ({problem}), "
                                        "expected a YAML scalar, list or mapping", where))
            return _FAILED
        if exc.context:
            problem = f"{exc.context}, {problem}"
        ck.errors.append(InputError(f"found invalid YAML ({problem}), expected well-formed "
                                    "YAML", where))
        return _FAILED
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow
        before = text[:exc.position]
        line, column = before.count("\n") + 1, exc.position - (before.rfind("\n") + 1) + 1
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        ck.errors.append(InputError(f"found the character {char!r} ({exc.reason}), expected "
                                    "printable text (YAML allows no control characters; write "
                                    "\\0, \\t ... inside double quotes)",
                                    ck.location or f"{source}:{line}:{column}"))
        return _FAILED
    except yaml.YAMLError as exc:
        problem = " ".join(str(exc).split())
        ck.errors.append(InputError(f"found invalid YAML ({problem}), expected well-formed YAML",
                                    ck.location or source))
        return _FAILED
    return root if ok else _FAILED


def _read_yaml_file(path: Path, what: str) -> str:
    """The text of a mission (or sub-mission) file.

    Raises:
        InputErrors: missing, a directory or special file, too big, not UTF-8, unreadable.
    """
    source = str(path)
    try:
        info = path.stat()
        if stat.S_ISDIR(info.st_mode):
            raise IsADirectoryError
        if not stat.S_ISREG(info.st_mode):  # a FIFO or a device would block or never end
            raise InputErrors([InputError(f"found a special file (a pipe or a device), expected "
                                          f"a regular {what} YAML file", source)])
        if info.st_size > 4 * MAX_FILE_CHARS:
            raise InputErrors([InputError(f"found a file of {info.st_size:,} bytes, expected a "
                                          f"{what} file of at most {MAX_FILE_CHARS:,} "
                                          "characters", source)])
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputErrors([InputError(f"found no such file, expected a {what} YAML file",
                                      source)]) from None
    except IsADirectoryError:
        raise InputErrors([InputError(f"found a directory, expected a {what} YAML file",
                                      source)]) from None
    except UnicodeDecodeError as exc:
        raise InputErrors([InputError(f"found bytes that are not UTF-8 text (at byte "
                                      f"{exc.start}), expected a YAML text file",
                                      source)]) from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        problem = getattr(exc, "strerror", None) or str(exc)
        raise InputErrors([InputError(f"found an unreadable file ({problem}), expected a "
                                      f"readable {what} YAML file", source)]) from None
    return text


def load_mission(path: str | Path, overrides: Sequence[str] = (), *,
                 model_check: ModelCheck | None | object = _USE_WIRING) -> MissionSpec:
    """Read, override and validate a mission file.

    Args:
        path: the YAML file.
        overrides: ``key.path=value`` strings (``--set``).
        model_check: checks the models directory of the mission; default:
            the one :mod:`mission.wiring` registers for the perception
            backend (none for ``scripted``). None skips the check.

    Raises:
        InputErrors: every problem found, each with file:line:column.
    """
    path = Path(path)
    text = _read_yaml_file(path, "mission")
    return load_mission_text(text, source=str(path), base_dir=path.parent, overrides=overrides,
                             model_check=model_check)


def load_mission_text(text: str, *, source: str = "<mission>", base_dir: Path | str = ".",
                      overrides: Sequence[str] = (),
                      model_check: ModelCheck | None | object = _USE_WIRING) -> MissionSpec:
    """:func:`load_mission` on YAML text (``source`` names it in errors)."""
    if len(text) > MAX_FILE_CHARS:
        raise InputErrors([InputError(f"found a text of {len(text):,} characters, expected a "
                                      f"mission file of at most {MAX_FILE_CHARS:,}", source)])
    ck = Checker(source)
    root = _compose(text, source, ck)
    if root is _FAILED:
        raise InputErrors(sorted(ck.errors, key=ck.sort_key))
    origins: dict[int, str] = {}
    errors: list[InputError] = []
    root = apply_overrides(root, overrides, origins, errors)
    composed = ck.errors
    ck = Checker(source, origins)
    ck.errors.extend(composed + errors)
    if root is None or _is_null(root):
        ck.error(None, "", "an empty document",
                 "a mission: a mapping with mission, framework and states")
        raise InputErrors(ck.errors)
    doc = DOCUMENT.check(root, "", ck)
    spec = _build(doc, root, ck, source, Path(base_dir), model_check) \
        if doc is not INVALID else _partial_checks(root, ck, Path(base_dir))
    if ck.errors:
        raise InputErrors(sorted(ck.errors, key=ck.sort_key))
    return spec


def _plain_value(node: Node | None) -> Any:
    """The value of a scalar node, or None (not a scalar, or unreadable)."""
    if not isinstance(node, ScalarNode):
        return None
    try:
        return construct_scalar(node)
    except yaml.YAMLError:
        return None


def _partial_checks(root: Node, ck: Checker, base_dir: Path) -> None:
    """When the document has errors, still check the states' classes and graph
    so that every error is reported in one run."""
    states = _find(root, "states")
    if not isinstance(states, MappingNode):
        return None
    framework_node = _find(root, "framework")
    framework = _plain_value(framework_node)
    if framework not in FRAMEWORKS:
        framework = "offline"
    sections: dict[str, _StateSection] = {}
    quiet = Checker(ck.source, ck.origins)  # the document check already reported these
    for key, _k, value in ((k.value, k, v) for k, v in states.value if isinstance(k, ScalarNode)):
        section = _state_section().check(value, join_path("states", key), quiet)
        if section is not INVALID:
            sections[key] = section
    names = [k.value for k, _ in states.value if isinstance(k, ScalarNode)]
    if sections:
        initial_node = _find(root, "initial")
        initial = _plain_value(initial_node) or names[0]
        _Machines(ck, framework).check(
            root, sections, initial if isinstance(initial, str) else None, path="",
            exits=(), base_dir=base_dir, all_names=names)
    return None


#: Deepest nesting of sub-missions (a sub-mission inside a sub-mission ...).
MAX_SUBMISSION_DEPTH = 16
_PARAMETER_REFERENCE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


class _Machines:
    """Checks a machine's states — classes, sub-missions, parallel regions —
    its outcomes, guards and graph, recursively; builds the specs."""

    def __init__(self, ck: Checker, framework: str):
        self.ck = ck
        self.framework = framework
        self.files: list[Path] = []  # the sub-mission files being read (cycle check)

    # -------------------------------------------------------------- one machine
    def check(self, node: Node, sections: dict[str, _StateSection], initial: str | None, *,
              path: str, exits: tuple[str, ...], base_dir: Path | None,
              all_names: list[str] | None = None, guards_node: Node | None = None,
              top_transitions: dict[str, str] | None = None, source: str = "",
              parameters: dict[str, Any] | None = None,
              description: str | None = None) -> MachineSpec | None:
        """``node`` holds ``states`` (and ``initial``, ``guards``); ``path`` is its key path."""
        ck = self.ck
        names = all_names or list(sections)
        clash = [o for o in exits if o in names]
        for outcome in clash:
            ck.error(_find(node, "states", outcome, key_node=True),
                     join_path(path, f"states.{outcome}"), f"a state named like the outcome "
                     f"{outcome!r}", "state names apart from the sub-mission's outcomes")
        resolved: dict[str, StateSpec] = {}
        for name, section in sections.items():
            spec = self.state(node, name, section, path=path, names=names, exits=exits,
                              base_dir=base_dir)
            if spec is not None:
                resolved[name] = spec
        guards = self.guards(node, guards_node, path, exits, top_transitions, names)
        if initial is not None and initial not in names:
            close = difflib.get_close_matches(initial, names, n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            ck.error(_find(node, "initial"), join_path(path, "initial"), repr(initial),
                     "one of the states " + ", ".join(names) + hint)
            return None
        if initial is None:
            return None
        # With unresolved classes, terminals are unknown: judge reachability only.
        # a guard of the mission can lead to a state from any other: reachable too
        guarded = set((top_transitions or {}).values())
        self.graph(resolved, sections, initial, node, path, exits,
                   complete=len(resolved) == len(names), also_reached=guarded)
        if len(resolved) != len(names):
            return None
        return MachineSpec(resolved, initial, exits, guards, source, dict(parameters or {}),
                           description)

    def state(self, node: Node, name: str, section: _StateSection, *, path: str,
              names: list[str], exits: tuple[str, ...], base_dir: Path | None
              ) -> StateSpec | None:
        ck = self.ck
        where = join_path(path, join_path("states", name))
        state_path = name  # placed under its sub-mission's path by _placed
        state_node = _find(node, "states", name)
        kinds = [key for key, value in (("class", section.class_), ("mission", section.mission),
                                        ("states", section.states),
                                        ("parallel", section.parallel)) if value is not None]
        if kinds == ["mission", "states"]:
            kinds = ["mission"]  # states beside mission patch the sub-mission file's states
        if len(kinds) != 1:
            found = ("none of them" if not kinds else " and ".join(kinds))
            ck.error(state_node, where, found, "one of class (a state class), mission or "
                     "states (a sub-mission), parallel (regions)")
            return None
        machine = regions = policy = None
        cls = params = None
        if section.class_ is not None:
            for key in ("outcomes", "initial", "parameters", "guards", "policy"):
                if getattr(section, key) is not None:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key} on a state with a class",
                             "it only on a sub-mission (mission or states) or a parallel state")
            cls, problem = resolve_state_class(section.class_, base_dir)
            if cls is None:
                ck.error(_find(node, "states", name, "class"), join_path(where, "class"),
                         repr(section.class_), problem)
                return None
            params_node = section.params
            if params_node is None:
                params_node = MappingNode("tag:yaml.org,2002:map", [],
                                          start_mark=state_node.start_mark if state_node else None)
                if state_node is not None and id(state_node) in ck.origins:
                    ck.origins[id(params_node)] = ck.origins[id(state_node)]
            params = Section(cls.Params, what=f"the parameters of {section.class_}").check(
                params_node, join_path(where, "params"), ck)
            class_name = section.class_
        elif section.parallel is not None:
            if section.policy is None:
                ck.error(state_node, join_path(where, "policy"), "a parallel state without "
                         "a policy", "policy: all, first or {map: ..., default: ...}")
            for key in ("outcomes", "initial", "parameters", "guards", "params"):
                if getattr(section, key) is not None:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key} on a parallel state",
                             "it on each region (under parallel)")
            regions = {}
            for region, region_node in section.parallel.items():
                region_where = join_path(join_path(where, "parallel"), region)
                region_section = _state_section().check(region_node, region_where, ck)
                if region_section is INVALID:
                    regions = None
                    continue
                extra = [k for k in ("class_", "parallel", "timeout", "retries", "on_error",
                                     "transitions", "policy")
                         if getattr(region_section, k) is not None]
                if extra or (region_section.mission is None and region_section.states is None):
                    ck.error(region_node, region_where, "a region with " + (
                        ", ".join(k.rstrip("_") for k in extra) if extra else "no states"),
                        "a sub-mission: {mission: file.yaml, params: ...} or {states: ..., "
                        "outcomes: [...]}")
                    regions = None
                    continue
                inner = self.submission(region_node, region_section, region_where,
                                        f"{state_path}.{region}", base_dir)
                if inner is None:
                    regions = None
                elif regions is not None:
                    regions[region] = inner
            if regions is None:
                return None
            if section.policy is not None:
                policy = self.policy(section.policy, join_path(where, "policy"), regions)
                if policy is None:
                    return None
            class_name = "parallel"
        else:
            if section.mission is not None:
                for key in ("outcomes", "initial", "parameters", "guards"):
                    if getattr(section, key) is not None:
                        ck.error(_find(node, "states", name, key, key_node=True),
                                 join_path(where, key), f"{key} beside mission",
                                 f"it in {section.mission} (the sub-mission file)")
            if section.policy is not None:
                ck.error(_find(node, "states", name, "policy", key_node=True),
                         join_path(where, "policy"), "policy on a sub-mission",
                         "policy only on a parallel state")
            machine = self.submission(state_node, section, where, state_path, base_dir)
            if machine is None:
                return None
            class_name = f"mission {section.mission}" if section.mission else "sub-mission"
        transitions = dict(section.transitions or {})
        timeout = section.timeout
        spec = StateSpec(name, cls, class_name, params, timeout, transitions,
                         section.description, section.retries, section.on_error, machine,
                         regions, policy, state_path)
        self.outcomes(node, spec, section, where, names, exits)
        return spec

    def outcomes(self, node: Node, spec: StateSpec, section: _StateSection, where: str,
                 names: list[str], exits: tuple[str, ...]) -> None:
        """Terminal states have no exits; every other state maps each outcome it
        can raise, to a state or (in a sub-mission) one of its outcomes."""
        ck, name = self.ck, spec.name
        transitions, timeout, framework = spec.transitions, spec.timeout, self.framework
        what = spec.class_name
        if spec.terminal:
            for key, value in (("transitions", transitions), ("timeout", timeout),
                               ("retries", spec.retries), ("on_error", spec.on_error)):
                if value:
                    ck.error(_find(node, "states", name, key, key_node=True),
                             join_path(where, key), f"{key.replace('_', ' ')} on a terminal "
                             "state" if key != "transitions" else "transitions on a terminal "
                             "state", f"none: the outcomes of {what} "
                             f"({', '.join(spec.cls.outcomes)}) end the mission"
                             if key == "transitions" else "none: a terminal state ends the "
                             "mission at once")
            return
        for key, outcome in (("timeout.outcome", timeout.outcome if timeout else None),
                             ("retries.then", spec.retries.then if spec.retries else None),
                             ("on_error", spec.on_error)):
            if outcome is not None and _reserved(outcome):
                ck.error(_find(node, "states", name, *key.split(".")), join_path(where, key),
                         repr(outcome), "an outcome name other than state, trigger, may_*, "
                         "is_*, to_*")
        allowed = set(spec.declared_outcomes()) | {o for o in (
            timeout.outcome if timeout else None, spec.retries.then if spec.retries else None,
            spec.on_error) if o}
        targets = names + [o for o in exits if o not in names]
        for outcome, dest in transitions.items():
            at = join_path(join_path(where, "transitions"), outcome)
            if outcome not in allowed:
                close = difflib.get_close_matches(outcome, sorted(allowed), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                ck.error(_find(node, "states", name, "transitions", outcome, key_node=True),
                         at, f"the outcome {outcome!r}, which {what} never raises",
                         "one of " + ", ".join(sorted(allowed)) + hint)
            if dest not in targets:
                close = difflib.get_close_matches(dest, targets, n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                also = (" or one of the sub-mission's outcomes " + ", ".join(exits)) \
                    if exits else ""
                ck.error(_find(node, "states", name, "transitions", outcome), at,
                         f"a transition to {dest!r}, a state that does not exist",
                         "one of the states " + ", ".join(names) + also + hint)
        for outcome in spec.outcomes(framework):
            if outcome not in transitions:
                found = (_find(node, "states", name, "transitions")
                         or _find(node, "states", name, key_node=True))
                ck.error(found, join_path(join_path(where, "transitions"), outcome),
                         f"no transition for the outcome {outcome!r} of {what}",
                         f"{outcome}: NEXT_STATE (the {framework} framework can raise it)")
        if spec.retries is not None:
            node_at = _find(node, "states", name, "retries", key_node=True)
            if name not in transitions.values():
                ck.error(node_at, join_path(where, "retries"), "retries on a state none of "
                         "whose outcomes leads back to it", f"an outcome mapped to {name} "
                         "(a retry), or no retries")
            elif transitions.get(spec.retries.then) == name:
                ck.error(_find(node, "states", name, "transitions", spec.retries.then),
                         join_path(join_path(where, "transitions"), spec.retries.then),
                         f"retries.then {spec.retries.then!r} leading back to {name}",
                         "the outcome after the last retry to lead to another state")

    # -------------------------------------------------------------- sub-missions
    def submission(self, state_node: Node | None, section: _StateSection, where: str,
                   state_path: str, base_dir: Path | None) -> MachineSpec | None:
        """The machine of a ``mission: file.yaml`` or inline ``states:`` sub-mission,
        with its parameters substituted."""
        ck = self.ck
        if len(self.files) >= MAX_SUBMISSION_DEPTH:
            ck.error(state_node, where, f"sub-missions nested more than "
                     f"{MAX_SUBMISSION_DEPTH} deep", "fewer levels of sub-missions")
            return None
        pushed = False
        if section.mission is not None:
            file = Path(section.mission).expanduser()
            if not file.is_absolute():
                file = (base_dir or Path(".")) / file
            resolved_file = file.resolve()
            if resolved_file in self.files:
                chain = " -> ".join(p.name for p in self.files + [resolved_file])
                ck.error(_find(state_node, "mission"), join_path(where, "mission"),
                         f"a sub-mission that includes itself ({chain})",
                         "sub-missions that do not include their own file")
                return None
            text = _read_submission(file, _find(state_node, "mission"),
                                    join_path(where, "mission"), ck)
            if text is None:
                return None
            source = str(file)
            file_ck = Checker(source)
            root = _compose(text, source, file_ck)
            ck.errors.extend(file_ck.errors)
            if root is _FAILED or root is None:
                if root is None:
                    ck.error(_find(state_node, "mission"), join_path(where, "mission"),
                             f"an empty file {section.mission}",
                             "a sub-mission: a mapping with outcomes and states")
                return None
            _locate_file(root, source, ck.origins)
            if isinstance(root, MappingNode):
                for key in ("mission", "framework"):
                    if _find(root, key) is not None:
                        ck.error(_find(root, key, key_node=True), key, f"{key}: in a sub-mission "
                                 "file", "a sub-mission (outcomes, parameters, guards, states); "
                                 "a mission file cannot be used as a sub-mission")
                        return None
            if section.states is not None:
                _patch(_find(root, "states"), section.states)
            doc = SUBMISSION_DOCUMENT.check(root, "", ck)
            if doc is INVALID:
                return None
            machine_node, prefix = root, ""
            outcomes, initial, parameters_node = doc.outcomes, doc.initial, doc.parameters
            guards_node, states_node, description = doc.guards, doc.states, doc.description
            inner_dir = file.parent
            self.files.append(resolved_file)
            pushed = True
        else:
            if section.outcomes is None:
                ck.error(state_node, join_path(where, "outcomes"), "an inline sub-mission "
                         "without outcomes", "outcomes: [...], the names its transitions may "
                         "lead to instead of a state")
                return None
            source = ck.source
            machine_node, prefix = state_node, where
            outcomes, initial, parameters_node = section.outcomes, section.initial, \
                section.parameters
            guards_node, states_node, description = section.guards, section.states, \
                section.description
            inner_dir = base_dir
        try:
            values = self.parameters(parameters_node, section.params, prefix, where)
            if values is None:
                return None
            _substitute(states_node, values, join_path(prefix, "states"), ck)
            if guards_node is not None:
                _substitute(guards_node, values, join_path(prefix, "guards"), ck)
            sections = MapOf(Str(pattern=STATE_NAME_PATTERN,
                                 what="a state name (letters, digits, _)"),
                             _state_section()).check(states_node, join_path(prefix, "states"),
                                                     ck)
            if sections is INVALID:
                return None
            if not sections:
                ck.error(states_node, join_path(prefix, "states"), "no states",
                         "at least the sub-mission's first state")
                return None
            machine = self.check(machine_node, sections, initial or next(iter(sections)),
                                 path=prefix, exits=tuple(outcomes), base_dir=inner_dir,
                                 guards_node=guards_node, source=source,
                                 parameters={k: _plain_value(v) for k, v in values.items()},
                                 description=description)
        finally:
            if pushed:
                self.files.pop()
        if machine is None:
            return None
        # Paths of the inner states are relative to the sub-mission: place them under it.
        return _placed(machine, state_path)

    def parameters(self, declared: Node | None, given: Node | None, prefix: str,
                   where: str) -> dict[str, Node] | None:
        """Parameter name → value node: the sub-mission's defaults, overridden by
        the state's ``params``."""
        ck = self.ck
        values: dict[str, Node] = {}
        if declared is not None:
            for key, _key_node, value in mapping_items(declared, join_path(prefix, "parameters"),
                                                        ck):
                if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
                    ck.error(_key_node, join_path(join_path(prefix, "parameters"), key),
                             repr(key), "a parameter name (letters, digits, _)")
                    return None
                values[key] = value
        ok = True
        if given is not None:
            for key, key_node, value in mapping_items(given, join_path(where, "params"), ck):
                if key not in values:
                    names = sorted(values)
                    close = difflib.get_close_matches(key, names, n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(key_node, join_path(join_path(where, "params"), key),
                             f"the unknown parameter {key!r}",
                             ("one of the sub-mission's parameters " + ", ".join(names)
                              if names else "none: the sub-mission declares no parameters")
                             + hint)
                    ok = False
                    continue
                values[key] = value
        return values if ok else None

    def policy(self, node: Node, where: str, regions: dict[str, MachineSpec]
               ) -> PolicySpec | None:
        ck = self.ck
        if isinstance(node, ScalarNode):
            return PolicySpec(_plain_value(node))
        keys = {k: (kn, v) for k, kn, v in mapping_items(node, where, ck)}
        ok = True
        for key, (key_node, _v) in keys.items():
            if key not in ("map", "default"):
                ck.error(key_node, join_path(where, key), f"the unknown key {key!r}",
                         "map and default")
                ok = False
        for key in ("map", "default"):
            if key not in keys:
                ck.error(node, join_path(where, key), "no such key",
                         "map: {outcome: {REGION: region_outcome}} and default: outcome")
                ok = False
        if not ok:
            return None
        default = Str(pattern=OUTCOME_PATTERN, what="an outcome name").check(
            keys["default"][1], join_path(where, "default"), ck)
        entries = MapOf(Str(pattern=OUTCOME_PATTERN, what="an outcome name"),
                        MapOf(Str(pattern=STATE_NAME_PATTERN, what="a region name"),
                              Str(pattern=OUTCOME_PATTERN, what="an outcome name"))).check(
            keys["map"][1], join_path(where, "map"), ck)
        if default is INVALID or entries is INVALID:
            return None
        map_node = keys["map"][1]
        for outcome, conditions in entries.items():
            if not conditions:
                ck.error(_find(map_node, outcome), join_path(join_path(where, "map"), outcome),
                         "no condition", "{REGION: region_outcome, ...}")
                ok = False
            for region, region_outcome in conditions.items():
                at = join_path(join_path(join_path(where, "map"), outcome), region)
                if region not in regions:
                    close = difflib.get_close_matches(region, list(regions), n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(map_node, outcome, region, key_node=True), at,
                             f"the region {region!r}", "one of the regions "
                             + ", ".join(regions) + hint)
                    ok = False
                elif region_outcome not in regions[region].outcomes:
                    exits = regions[region].outcomes
                    close = difflib.get_close_matches(region_outcome, list(exits), n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(map_node, outcome, region), at,
                             f"{region_outcome!r}, which region {region} never ends with",
                             "one of its outcomes " + ", ".join(exits) + hint)
                    ok = False
        return PolicySpec("map", entries, default) if ok else None

    # -------------------------------------------------------------- guards
    def guards(self, node: Node, guards_node: Node | None, path: str, exits: tuple[str, ...],
               top_transitions: dict[str, str] | None, names: list[str]
               ) -> dict[str, GuardSpec]:
        ck = self.ck
        where = join_path(path, "guards")
        if guards_node is None:
            if top_transitions:
                for outcome in top_transitions:
                    ck.error(_find(node, "transitions", outcome, key_node=True),
                             join_path("transitions", outcome), f"the outcome {outcome!r}, "
                             "which no guard of the mission raises",
                             "only the mission's guards' outcomes here")
            return {}
        found: dict[str, GuardSpec] = {}
        failed = False
        for name, key_node, value in mapping_items(guards_node, where, ck):
            at = join_path(where, name)
            kind_node = _find(value, "kind") if isinstance(value, MappingNode) else None
            kind = _plain_value(kind_node) if kind_node is not None else name
            if kind not in GUARD_KINDS:
                close = difflib.get_close_matches(str(kind), list(GUARD_KINDS), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                ck.error(kind_node or key_node, join_path(at, "kind") if kind_node else at,
                         f"the guard kind {kind!r}", "one of " + ", ".join(GUARD_KINDS)
                         + (" (or kind: one of them)" if kind_node is None else "") + hint)
                failed = True
                continue
            params = Section(GUARD_KINDS[kind].Params, what=f"a {kind} guard").check(
                value, at, ck)
            if params is INVALID:
                failed = True
                continue
            found[name] = GuardSpec(name, kind, params)
        if top_transitions is not None:  # the mission's: outcomes mapped at the top level
            raised = {g.outcome for g in found.values()}
            for guard in found.values():
                if guard.outcome not in top_transitions:
                    ck.error(_find(node, "transitions") or _find(node, "guards", key_node=True),
                             join_path("transitions", guard.outcome),
                             f"no transition for the outcome {guard.outcome!r} of the guard "
                             f"{guard.name}", f"{guard.outcome}: STATE in the mission's "
                             "transitions")
            for outcome, dest in top_transitions.items():
                if outcome not in raised and not failed:  # else: reported with its guard
                    ck.error(_find(node, "transitions", outcome, key_node=True),
                             join_path("transitions", outcome), f"the outcome {outcome!r}, "
                             "which no guard of the mission raises",
                             "one of " + ", ".join(sorted(raised)))
                if dest not in names:
                    close = difflib.get_close_matches(dest, names, n=1)
                    hint = f" (did you mean {close[0]}?)" if close else ""
                    ck.error(_find(node, "transitions", outcome),
                             join_path("transitions", outcome),
                             f"a transition to {dest!r}, a state that does not exist",
                             "one of the states " + ", ".join(names) + hint)
        else:
            for guard in found.values():
                if guard.outcome not in exits:
                    ck.error(_find(guards_node, guard.name, "outcome"),
                             join_path(join_path(where, guard.name), "outcome"),
                             repr(guard.outcome), "one of the sub-mission's outcomes "
                             + ", ".join(exits) if exits else "an outcome of the machine")
        return found

    # -------------------------------------------------------------- graph
    def graph(self, states: dict[str, StateSpec], sections: dict[str, _StateSection],
              initial: str, node: Node, path: str, exits: tuple[str, ...],
              complete: bool, also_reached: set[str] = frozenset()) -> None:
        ck = self.ck
        ends_here = {n for n, s in states.items()
                     if s.terminal or any(inner.terminal for inner in _inner(s))}
        edges = {n: {d for d in (s.transitions or {}).values() if d in sections}
                 for n, s in sections.items()}
        exiting = {n for n, s in sections.items()
                   if any(d in exits for d in (s.transitions or {}).values())}
        if initial not in edges:
            return
        targets = set(sections) | set(exits)
        if any(d not in targets for s in sections.values() for d in (s.transitions or {}).values()):
            return  # a transition to a missing state is reported; the rest would only cascade
        every_terminal = [s for s in states.values() if s.terminal] + [
            inner for s in states.values() for inner in _inner(s) if inner.terminal]
        if complete and not exits and not every_terminal:
            ck.error(_find(node, "states", key_node=True), "states", "no terminal state",
                     "a state of class Conclusion (or another terminal class) to end the mission")
            return
        starts = {initial} | {n for n in also_reached if n in edges}
        reachable, queue = set(starts), deque(starts)
        while queue:
            for dest in edges[queue.popleft()]:
                if dest not in reachable:
                    reachable.add(dest)
                    queue.append(dest)
        for name in sections:
            if name not in reachable:
                ck.error(_find(node, "states", name, key_node=True),
                         join_path(path, join_path("states", name)),
                         f"a state that no transition from {initial} leads to",
                         f"every state reachable from the initial state {initial}")
        if not complete or not (ends_here | exiting):
            if complete and exits and not (ends_here | exiting):
                ck.error(_find(node, "states", key_node=True), join_path(path, "states"),
                         "no state leading to one of the sub-mission's outcomes",
                         "a transition to one of " + ", ".join(exits))
            return
        reverse: dict[str, set[str]] = {n: set() for n in states}
        for src, dests in edges.items():
            for dest in dests:
                if dest in reverse:
                    reverse[dest].add(src)
        ends = ends_here | exiting
        queue = deque(ends)
        while queue:
            for src in reverse.get(queue.popleft(), ()):
                if src not in ends:
                    ends.add(src)
                    queue.append(src)
        goal = ("a terminal state or one of the sub-mission's outcomes" if exits else
                " or ".join(sorted(n for n in ends_here)) or "a terminal state")
        for name in states:
            if name in reachable and name not in ends:
                ck.error(_find(node, "states", name, key_node=True),
                         join_path(path, join_path("states", name)),
                         "no path from this state to a terminal state"
                         if not exits else "no path from this state out of the sub-mission",
                         "every state to lead to " + goal)


def _inner(state: StateSpec):
    """The states inside a sub-mission or parallel state, at any depth."""
    for machine in ([state.machine] if state.machine else []) + list(
            (state.regions or {}).values()):
        yield from machine.walk()


def _placed(machine: MachineSpec, prefix: str) -> MachineSpec:
    """The machine with each state's path under ``prefix`` (``FIND`` + ``SEARCH``)."""
    states = {}
    for name, state in machine.states.items():
        inner = _placed(state.machine, f"{prefix}.{name}") if state.machine else None
        regions = ({region: _placed(m, f"{prefix}.{name}.{region}")
                    for region, m in state.regions.items()} if state.regions else None)
        states[name] = dataclasses.replace(state, path=f"{prefix}.{name}", machine=inner,
                                           regions=regions)
    return dataclasses.replace(machine, states=states)


def _read_submission(file: Path, node: Node | None, where: str, ck: Checker) -> str | None:
    """The text of a sub-mission file, or None with the problem reported at ``mission:``."""
    try:
        return _read_yaml_file(file, "sub-mission")
    except InputErrors as errors:
        for error in errors.errors:
            found, _, expected = error.problem.removeprefix("found ").partition(
                ", expected ")
            ck.error(node, where, f"{file.name}: {found}", expected or "a sub-mission file")
        return None


def _patch(base: Node | None, patch: Node) -> None:
    """Merge ``patch`` (a mapping) into ``base`` key by key, as ``--set`` would:
    a mission's ``states:`` beside ``mission: file.yaml`` overrides the file's
    states (their class, params, timeout, transitions ...)."""
    if not isinstance(base, MappingNode) or not isinstance(patch, MappingNode):
        return
    for key, value in patch.value:
        entry = next((i for i, (k, _) in enumerate(base.value) if isinstance(k, ScalarNode)
                      and isinstance(key, ScalarNode) and k.value == key.value), None)
        if entry is None:
            base.value.append((key, value))
        elif isinstance(value, MappingNode) and isinstance(base.value[entry][1], MappingNode):
            _patch(base.value[entry][1], value)
        else:
            base.value[entry] = (base.value[entry][0], value)


def _locate_file(root: Node, source: str, origins: dict[int, str]) -> None:
    """Locate every node of a sub-mission file's tree in that file (the mission's
    checker reports its errors there)."""
    stack = [root]
    while stack:
        node = stack.pop()
        mark = node.start_mark
        origins[id(node)] = f"{source}:{mark.line + 1}:{mark.column + 1}"
        if isinstance(node, MappingNode):
            for k, v in node.value:
                stack.extend((k, v))
        elif isinstance(node, SequenceNode):
            stack.extend(node.value)


def _substitute(node: Node | None, values: dict[str, Node], path: str, ck: Checker) -> None:
    """Replace each ``${name}`` scalar under ``node`` by the parameter's value node."""
    if node is None:
        return
    stack: list[tuple[Node, str]] = [(node, path)]
    while stack:
        parent, at = stack.pop()
        if isinstance(parent, MappingNode):
            children = [(i, v, join_path(at, k.value if isinstance(k, ScalarNode) else "?"))
                        for i, (k, v) in enumerate(parent.value)]
        elif isinstance(parent, SequenceNode):
            children = [(i, v, join_path(at, i)) for i, v in enumerate(parent.value)]
        else:
            continue
        for i, child, child_at in children:
            if isinstance(child, ScalarNode) and child.tag == "tag:yaml.org,2002:str" \
                    and "${" in child.value:
                match = _PARAMETER_REFERENCE.fullmatch(child.value)
                if match is None or match.group(1) not in values:
                    names = sorted(values)
                    wanted = match.group(1) if match else child.value
                    close = difflib.get_close_matches(wanted, names, n=1)
                    hint = f" (did you mean ${{{close[0]}}}?)" if close else ""
                    ck.error(child, child_at, f"{child.value!r}", (
                        "${name} of one of the sub-mission's parameters " + ", ".join(names)
                        if names else "a value (the sub-mission declares no parameters)")
                        + hint)
                    child.tag = REPORTED_TAG  # reported once, not again as a wrong type
                    continue
                replacement = values[match.group(1)]
                if isinstance(parent, MappingNode):
                    parent.value[i] = (parent.value[i][0], replacement)
                else:
                    parent.value[i] = replacement
            else:
                stack.append((child, child_at))


def _build(doc: _Document, root: Node, ck: Checker, source: str, base_dir: Path,
           model_check: ModelCheck | None | object) -> MissionSpec | None:
    initial = doc.initial or (next(iter(doc.states)) if doc.states else None)
    if not doc.states:
        ck.error(_find(root, "states"), "states", "no states",
                 "at least an initial state and a terminal state")
    machine = _Machines(ck, doc.framework).check(
        root, doc.states, initial, path="", exits=(), base_dir=base_dir, guards_node=doc.guards,
        top_transitions=dict(doc.transitions or {}), source=source)
    states = machine.states if machine is not None else {}
    guards = machine.guards if machine is not None else {}
    p = doc.parameters
    if p.approach_tolerance >= p.approach_distance:
        ck.error(_find(root, "parameters", "approach_tolerance") or _find(root, "parameters"),
                 "parameters.approach_tolerance", f"{p.approach_tolerance:g}",
                 f"less than parameters.approach_distance ({p.approach_distance:g} m)")
    target_node = _find(root, "parameters", "target") or _find(root, "parameters") or root
    if doc.framework == "offline":
        if p.target is None or p.target == "random":
            ck.error(target_node, "parameters.target",
                     "no target" if p.target is None else "'random'",
                     "the label of the target diver (offline missions pre-assign it)")
    else:
        names = online_diver_names(p.divers)
        _check_online_target(p.target, names, target_node, "parameters.target", ck)
        if p.model not in ONLINE_MODEL_NAMES:
            ck.error(_find(root, "parameters", "model"), "parameters.model", repr(p.model),
                     "a model trainable online: " + ", ".join(ONLINE_MODEL_NAMES))
    for i, event in enumerate(doc.events):
        changes = event.set.changes()
        set_node = _find(root, "events", i, "set")
        path = f"events[{i}].set"
        if not changes:
            ck.error(set_node, path, "no change",
                     "at least one of " + ", ".join(CHANGEABLE_PARAMETERS))
        if doc.framework == "online" and "target" in changes:
            _check_online_target(changes["target"], online_diver_names(p.divers),
                                 _find(root, "events", i, "set", "target"), path + ".target", ck)
        if doc.framework == "offline" and changes.get("target") == "random":
            ck.error(_find(root, "events", i, "set", "target"), path + ".target", "'random'",
                     "a diver label (offline models know their divers)")
        distance = changes.get("approach_distance", p.approach_distance)
        tolerance = changes.get("approach_tolerance", p.approach_tolerance)
        if tolerance >= distance:
            ck.error(set_node, path, f"approach_tolerance {tolerance:g} m with "
                     f"approach_distance {distance:g} m", "a tolerance less than the distance")
    _check_world(doc.world, root, ck)
    _check_signing_key(doc.vehicle, root, ck, base_dir)
    if doc.simulator.distance_max < doc.simulator.distance_min:
        ck.error(_find(root, "simulator", "distance_max") or _find(root, "simulator"),
                 "simulator.distance_max", f"{doc.simulator.distance_max:g} m",
                 f"at least simulator.distance_min ({doc.simulator.distance_min:g} m)")
    spec = MissionSpec(doc.mission, doc.framework, doc.description, p, doc.vehicle,
                       doc.perception, doc.control, doc.world, doc.events, initial or "",
                       states, source, base_dir, _locations(root, ck), doc.simulator,
                       guards, dict(doc.transitions or {}))
    preflight = model_check is _USE_WIRING
    if model_check is _USE_WIRING:
        from . import wiring
        model_check = wiring.model_check_for(spec)
    if preflight:  # what building the parts would refuse, checked before anything is built
        ck.errors.extend(wiring.preflight(spec))
    if model_check is not None:
        problem = model_check(spec.models_path, p.model, doc.framework)
        if problem is not None:
            found, expected = problem
            ck.error(_find(root, "parameters", "models_dir") or _find(root, "parameters")
                     or root, "parameters.models_dir", found, expected)
    return spec


def _check_online_target(target: str | None, names: list[str], node: Node | None, path: str,
                         ck: Checker) -> None:
    if target is not None and target != "random" and target not in names:
        ck.error(node, path, repr(target),
                 "random or one of " + ", ".join(names) + " (the names the robot gives the "
                 "divers in the order it meets them)")


def _check_world(world: WorldSpec, root: Node, ck: Checker) -> None:
    divers = world.divers or ()
    labels = [d.label for d in divers]
    for i, diver in enumerate(divers):
        if labels.index(diver.label) != i:
            ck.error(_find(root, "world", "divers", i, "label"), f"world.divers[{i}].label",
                     f"{diver.label!r} a second time", "each diver's label once")
        for j, span in enumerate(diver.hidden):
            if span.end <= span.start:
                ck.error(_find(root, "world", "divers", i, "hidden", j),
                         f"world.divers[{i}].hidden[{j}]",
                         f"end {span.end:g} s before start {span.start:g} s",
                         "end after start")
        known = set(world.known or labels)
        if diver.appears_as is not None and diver.appears_as not in known | set(labels):
            ck.error(_find(root, "world", "divers", i, "appears_as"),
                     f"world.divers[{i}].appears_as", repr(diver.appears_as),
                     "one of the divers' or known labels: " + ", ".join(sorted(known)))
