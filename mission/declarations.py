"""The declarations of the mission file: its sections, their fields and the validated result.

These dataclasses say what a mission YAML may hold (each field's kind,
default and documentation, :func:`mission.fields.param`) and what loading
it gives (:class:`MissionSpec`, :class:`StateSpec`, :class:`MachineSpec`).
They import no loader, no driver and no integration: :mod:`mission.loader`
reads a file into them with a :class:`~mission.catalog.Catalog` of what
exists (states, vehicle drivers, perception backends); :mod:`mission.spec`
is the public face of both.

Every default here is the one place that parameter is defined (the paper's
numbers come from :mod:`perception.params`, the model names from
:mod:`perception.classifiers`).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import os
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import Node, ScalarNode

from perception.camera import CAMERA_PRESETS
from perception.classifiers import MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES  # noqa: F401
from perception.params import FilterParams, IdentifyParams, InvalidParameter

from .catalog import registered_names
from .fields import (INVALID, Bool, Float, Int, ListOf, MapOf, Nullable, PathStr, RawNode, Section,
                     Str, construct_scalar, describe_node, is_reported, param)
from .guards import GuardSpec

FRAMEWORKS = ("offline", "online")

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
    """The vehicle driver and what every driver is held to; each driver adds
    its own keys (the ``mavlink`` driver: :class:`mission.mavlink_settings.MavlinkSettings`)."""

    driver: str = param(Str(choices=registered_names("vehicle drivers")), "mavlink",
                        "mavlink (ArduSub over MAVLink) or scripted (the kinematic test world).")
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


def _copied(field: dataclasses.Field) -> tuple[str, Any, dataclasses.Field]:
    """A dataclass field as ``make_dataclass`` takes it (its default and metadata kept)."""
    if field.default_factory is not dataclasses.MISSING:
        made = dataclasses.field(default_factory=field.default_factory, metadata=field.metadata)
    elif field.default is not dataclasses.MISSING:
        made = dataclasses.field(default=field.default, metadata=field.metadata)
    else:
        made = dataclasses.field(metadata=field.metadata)
    return field.name, field.type, made


@functools.cache
def vehicle_section(configs: tuple[type, ...] = ()) -> type:
    """The ``vehicle:`` section: :class:`VehicleSpec`'s keys, then each driver's
    own (``configs``, in registration order; a key declared twice is the first
    one's)."""
    fields = [_copied(f) for f in dataclasses.fields(VehicleSpec)]
    for config in configs:
        taken = {name for name, _, _ in fields}
        fields += [_copied(f) for f in dataclasses.fields(config) if f.name not in taken]
    cls = dataclasses.make_dataclass("VehicleSpec", fields, frozen=True,
                                     namespace={"__doc__": VehicleSpec.__doc__})
    cls.__module__ = __name__
    return cls


class PaperParameter(Float):
    """A number for one field of a :mod:`perception.params` dataclass: the
    dataclass's own rule decides what it accepts (and says what fits)."""

    def __init__(self, owner: type, name: str, unit: str = ""):
        super().__init__(unit=unit)
        self.owner, self.name = owner, name

    def check_value(self, value, node, path, ck):
        value = super().check_value(value, node, path, ck)
        if value is INVALID:
            return value
        try:
            self.owner(**{self.name: value})
        except InvalidParameter as exc:
            unit = f" ({self.unit})" if self.unit else ""
            ck.error(node, path, describe_node(node), exc.expected + unit)
            return INVALID
        return value


def _attribute_docs(cls: type) -> dict[str, str]:
    """The docstrings under a dataclass's fields (``x: float = 1.0`` then ``\"\"\"...\"\"\"``)."""
    body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0].body
    return {a.target.id: " ".join(b.value.value.split()) for a, b in zip(body, body[1:])
            if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)
            and isinstance(b.value.value, str)}


#: The fields of :class:`perception.params.FilterParams` a mission sets (the
#: paper's pixel thresholds); the tolerances of the "similar"/"slightly" rules
#: come from the models' manifest (what they were trained with).
POSE_FILTER_FIELDS = ("hw_min", "k_th", "sw_min")


def _pose_filter_spec() -> type:
    defaults, docs = FilterParams(), _attribute_docs(FilterParams)
    cls = dataclasses.make_dataclass(
        "PoseFilterSpec",
        [(name, float, param(PaperParameter(FilterParams, name, unit="px"),
                             getattr(defaults, name), docs.get(name, "")))
         for name in POSE_FILTER_FIELDS],
        frozen=True, namespace={"__doc__": (
            "The paper's pixel thresholds of the anthropometric pose filter used in the "
            "water: the fields, defaults, rules and documentation of "
            ":class:`perception.params.FilterParams` (" + ", ".join(POSE_FILTER_FIELDS) + "). "
            "The tolerances of its \"similar\"/\"slightly\" rules come from the models' "
            "manifest (what they were trained with).")})
    cls.__module__ = __name__
    return cls


PoseFilterSpec = _pose_filter_spec()


@dataclass(frozen=True)
class PerceptionSpec:
    """Camera, pose backend and the diver-relative position (DRP) estimator."""

    backend: str = param(Str(choices=registered_names("perception backends")), "sim",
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


def _water_presets() -> tuple[str, ...]:
    """The simulator's water presets, named by the simulator itself (imported
    only when a mission names one: a mission that does not, loads without it)."""
    from drivers.sim.water import PRESETS

    return tuple(PRESETS)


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
    preset: str | None = param(Nullable(Str(choices=_water_presets)), None,
                        "Difficulty of the simulated water: calm (clear, upright divers facing "
                        "the robot, the training set's estimator, no strangers, still water: the "
                        "simulator as it always was), pool (a pool test dive: another session's "
                        "estimator noise, tilts and turns, bubbles, a stranger, several people in "
                        "view, camera latency and drops) or open_water (murky and moving: less "
                        "visibility varying with depth and time, more failures, strangers and a "
                        "swimmer, a current with gusts). Every knob below overrides the preset's "
                        "value (drivers.sim.water.PRESETS). Default (null): drivers.sim.water.DEFAULT_PRESET.")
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
        "A name the catalog registers (the built-ins: Init, Search, Approach, DataCollection, "
        "AngleYaw, ModelTraining, Identification, Surface, ReturnToStart, Conclusion), an "
        "installed module's class "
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


@functools.cache
def document_section(vehicle_configs: tuple[type, ...] = ()) -> Section:
    """The mission document with the ``vehicle:`` keys of the drivers whose own
    settings are ``vehicle_configs`` (what the catalog in use registers)."""
    if not vehicle_configs:
        return DOCUMENT
    vehicle = vehicle_section(vehicle_configs)
    cls = dataclasses.make_dataclass(
        "_Document", [("vehicle", vehicle, param(Section(vehicle), vehicle(),
                                                 VehicleSpec.__doc__))],
        bases=(_Document,), frozen=True, kw_only=True,
        namespace={"__doc__": _Document.__doc__})
    cls.__module__ = __name__
    return Section(cls, what=DOCUMENT.what)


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
    #: The :class:`~mission.catalog.Catalog` it was loaded with (its parts are built from it).
    catalog: Any = dataclasses.field(default=None, repr=False, compare=False)
    #: Every flight mode the file names, with where: ``(mode, "file:line:column: key.path")``
    #: (checked against the vehicle driver's modes by
    #: :func:`mission.preflight.check_vehicle_modes`).
    named_modes: tuple[tuple[str, str], ...] = dataclasses.field(default=(), repr=False,
                                                                 compare=False)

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
    if framework == "online" and not getattr(MODEL_SPECS.get(model), "embedded", False):
        return None
    expected = (f"a directory of trained models with manifest.json (for {model}; train them "
                "with `diverid train`)")
    if not models_dir.is_dir():
        return f"{os.path.normpath(models_dir)!r}, which is not a directory", expected
    if not (models_dir / "manifest.json").is_file():
        return f"{os.path.normpath(models_dir)!r} without manifest.json", expected
    return None



def _plain_value(node: Node | None) -> Any:
    """The value of a scalar node, or None (not a scalar, or unreadable)."""
    if not isinstance(node, ScalarNode):
        return None
    try:
        return construct_scalar(node)
    except yaml.YAMLError:
        return None

