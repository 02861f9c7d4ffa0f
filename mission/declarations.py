"""The declarations of the mission file: its sections, their fields and the validated result.

These dataclasses say what a mission YAML may hold (each field's kind,
default and documentation, :func:`mission.fields.param`) and what loading
it gives (:class:`MissionSpec`, :class:`StateSpec`, :class:`MachineSpec`).
They import no loader, no driver and no integration: :mod:`mission.loader`
reads a file into them with a :class:`~mission.catalog.Catalog` of what
exists (states, vehicle drivers, perception backends); :mod:`mission.spec`
is the public face of both. The sections a part reads on its own (a driver's
keys under ``vehicle:``, the scripted world's ``world:``, the simulator's
``simulator:``) are declared next to the part and registered with it in the
catalog (:mod:`mission.mavlink_settings`, :mod:`mission.world_settings`,
:mod:`mission.simulator_settings`); :func:`document_section` adds them.

Every default here is the one place that parameter is defined (the paper's
numbers come from :mod:`perception.params`, the model names from
:mod:`perception.model_names`).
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
from perception.model_names import MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES  # noqa: F401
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


#: The key after which the sections the catalog's parts declare come (``world``,
#: ``simulator``: :meth:`mission.catalog.Catalog.mission_sections`).
_SECTIONS_AFTER = "control"


@functools.cache
def document_section(vehicle_configs: tuple[type, ...] = (),
                     sections: tuple[tuple[str, type], ...] = ()) -> Section:
    """The mission document with the ``vehicle:`` keys of the drivers whose own
    settings are ``vehicle_configs`` and the top-level ``sections`` (``(key,
    dataclass)``) the parts declare: what the catalog in use registers.

    Raises:
        ValueError: a declared section takes the key of one of the document's own.
    """
    if not vehicle_configs and not sections:
        return DOCUMENT
    own = [f.name for f in dataclasses.fields(_Document)]
    fields = []
    for field in dataclasses.fields(_Document):
        if field.name == "vehicle" and vehicle_configs:
            vehicle = vehicle_section(vehicle_configs)
            fields.append(("vehicle", vehicle, param(Section(vehicle), vehicle(),
                                                     VehicleSpec.__doc__)))
        else:
            fields.append(_copied(field))
        if field.name == _SECTIONS_AFTER:
            fields += [_declared_section(key, cls, own) for key, cls in sections]
    cls = dataclasses.make_dataclass("_Document", fields, frozen=True, kw_only=True,
                                     namespace={"__doc__": _Document.__doc__})
    cls.__module__ = __name__
    return Section(cls, what=DOCUMENT.what)


def _declared_section(key: str, cls: type, own: list[str]) -> tuple[str, type, Any]:
    """A part's top-level section as a field of the document: optional, each key
    defaulted (a mission whose parts do not read it leaves it out)."""
    if key in own or not key.isidentifier():
        raise ValueError(f"a part declares the mission section {key!r}, which "
                         + ("is one of the document's own keys" if key in own
                            else "is no identifier"))
    try:
        default = cls()
    except TypeError as exc:
        raise TypeError(f"the mission section {key!r} ({cls.__qualname__}) needs a default "
                        f"for every key ({exc})") from None
    return key, cls, param(Section(cls), default, cls.__doc__ or "")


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
    events: tuple[EventSpec, ...]
    initial: str
    states: dict[str, StateSpec]
    source: str = "<mission>"
    base_dir: Path = Path(".")
    #: key path → ``file:line:column`` (or ``--set ...``) of its value.
    locations: dict[str, str] = dataclasses.field(default_factory=dict, repr=False,
                                                  compare=False)
    #: The top-level sections the catalog's parts declare, by key (``world``,
    #: ``simulator``: :meth:`mission.catalog.Catalog.mission_sections`), each
    #: defaulted when the file leaves it out; read as attributes (``spec.world``).
    sections: dict[str, Any] = dataclasses.field(default_factory=dict)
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

    def __getattr__(self, name: str) -> Any:
        """A section a part declares (``spec.world``, ``spec.simulator``)."""
        sections = self.__dict__.get("sections")  # absent while copying or unpickling
        if sections is not None and name in sections:
            return sections[name]
        known = f" (the sections its catalog's parts declare: {', '.join(sections) or 'none'})" \
            if sections is not None and not name.startswith("__") else ""
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}{known}")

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

