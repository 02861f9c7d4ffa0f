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

The format is declared in :mod:`mission.declarations` and read by
:mod:`mission.loader`, which takes a :class:`~mission.catalog.Catalog` of
what exists. This module is their public face: :func:`load_mission` here
loads with the installation's catalog (:func:`mission.builtins.default_catalog`)
unless given another, and raises one :class:`~perception.errors.InputErrors`
listing every problem as ``file:line:column: key.path: found X, expected Y``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .builtins import default_catalog
from .catalog import Catalog
from .declarations import (ALL_DONE_OUTCOME, CHANGEABLE_PARAMETERS,  # noqa: F401
                           CLASS_PATTERN, DOCUMENT, FRAMEWORKS, LABEL_PATTERN, MODEL_NAMES,
                           ONLINE_MODEL_NAMES, OUTCOME_PATTERN, PARALLEL_POLICIES,
                           RESERVED_OUTCOME_PREFIXES, RESERVED_OUTCOMES, STATE_NAME_PATTERN,
                           SUBMISSION_DOCUMENT, AngleYawControl, ControlSpec,
                           EventChanges, EventSpec, MachineSpec, MissionSpec,
                           ModelCheck, Parameters, PerceptionSpec, PidGains, PolicySpec,
                           PoseFilterSpec, RetrySpec, SearchControl, StateSpec,
                           TimeoutSpec, VehicleSpec, manifest_model_check,
                           online_diver_names)
# the sections the built-in parts declare (mission.builtins registers them with the parts)
from .simulator_settings import SimulatorSpec  # noqa: F401
from .world_settings import DiverSpec, Interval, WorldSpec  # noqa: F401
from . import loader
from .loader import CATALOG_CHECKS, MAX_SUBMISSION_DEPTH, apply_overrides  # noqa: F401


def load_mission(path: str | Path, overrides: Sequence[str] = (), *,
                 catalog: Catalog | None = None,
                 model_check: ModelCheck | None | object = CATALOG_CHECKS) -> MissionSpec:
    """Read, override and validate a mission file (:func:`mission.loader.load_mission`)
    with ``catalog``, by default the installation's."""
    return loader.load_mission(path, overrides, catalog=catalog or default_catalog(),
                               model_check=model_check)


def load_mission_text(text: str, *, source: str = "<mission>", base_dir: Path | str = ".",
                      overrides: Sequence[str] = (), catalog: Catalog | None = None,
                      model_check: ModelCheck | None | object = CATALOG_CHECKS) -> MissionSpec:
    """:func:`load_mission` on YAML text (``source`` names it in errors)."""
    return loader.load_mission_text(text, catalog=catalog or default_catalog(), source=source,
                                    base_dir=base_dir, overrides=overrides,
                                    model_check=model_check)


def resolve_state_class(name: str, search_dir: Path | None = None,
                        catalog: Catalog | None = None):
    """:func:`mission.loader.resolve_state_class` with the installation's catalog by default."""
    return loader.resolve_state_class(name, search_dir, catalog or default_catalog())
