"""The scripted test world's own section of the mission file, ``world:``.

The ``scripted`` vehicle driver and perception backend (:mod:`mission.scripted`)
declare it and register it with themselves
(:meth:`mission.catalog.Catalog.add_vehicle` / ``add_perception``,
``sections={"world": ...}``); the ``sim`` backend and the simulated MAVLink
vehicle read its ``divers`` and ``link_lost_at`` and declare it too. The
loader accepts the sections the catalog's parts declare, so a catalog
without them refuses ``world:`` as an unknown key. Standard library and
:mod:`mission.fields` only: reading a mission imports no world.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from .declarations import LABEL_PATTERN
from .fields import Float, ListOf, Int, Nullable, Section, SectionProblem, Str, param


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

    def problems(self, where: str) -> Iterator[SectionProblem]:
        """What the fields' own rules cannot see: each label once, hidden spans that
        end after they start, look-alikes of someone known (``where``: the
        section's key, for the messages)."""
        divers = self.divers or ()
        labels = [d.label for d in divers]
        known = set(self.known or labels)
        for i, diver in enumerate(divers):
            if labels.index(diver.label) != i:
                yield ("divers", i, "label"), f"{diver.label!r} a second time", \
                    "each diver's label once"
            for j, span in enumerate(diver.hidden):
                if span.end <= span.start:
                    yield ("divers", i, "hidden", j), \
                        f"end {span.end:g} s before start {span.start:g} s", "end after start"
            if diver.appears_as is not None and diver.appears_as not in known | set(labels):
                yield ("divers", i, "appears_as"), repr(diver.appears_as), \
                    "one of the divers' or known labels: " + ", ".join(sorted(known))
