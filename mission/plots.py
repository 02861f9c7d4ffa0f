"""Plots of a mission log (JSON Lines, :mod:`mission.log`), drawn with matplotlib's Agg.

- ``trajectory.png`` — the vehicle's path seen from above (east right, north
  up), coloured by state, with the divers' true positions and facing (the
  simulator's ``world`` record), where the robot thought each checked diver
  was and what it called them;
- ``timeline.png`` — the DRP distance over time, and the state over time,
  with the identity decisions marked (green: the target, red: not), each
  with whether it was right when the simulator's truth is in the log.

With a simulated water preset (the ``world`` record's ``water`` entry) the
trajectory also shows who is who — divers, strangers and swimmers — the
visibility and the current.

The vehicle path and distances come from the log's ``sample`` records
(``parameters.log_rate``), states from ``transition`` records.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from perception.errors import InputError

from .ports import GROUND_TRUTH_RECORD

#: Colour of each built-in state (others get the next colour of the cycle).
STATE_COLOURS = {"INIT": "#7f7f7f", "SEARCH": "#1f77b4", "APPROACH": "#ff7f0e",
                 "DATA_COLLECTION": "#2ca02c", "IDENTIFICATION": "#d62728",
                 "ANGLE_YAW": "#9467bd", "MODEL_TRAINING": "#8c564b", "CONCLUSION": "#17becf"}


#: Face and edge colour of each role in the water (the ``world`` record's ``role``).
ROLE_STYLE = {"diver": ("#dddddd", "#444444"), "stranger": ("#ffd8a8", "#d9480f"),
              "swimmer": ("#d0ebff", "#1971c2")}


def identification_verdict(identity: dict, world: dict | None) -> str | None:
    """"right" or "WRONG" for an ``identity`` record, from the simulator's truth (None: unknown).

    The identity's ``track`` is the person really looked at. A known diver
    is rightly identified by their own label; anyone else (a stranger, a
    swimmer) rightly as nobody known.
    """
    truth = identity.get("track")
    if world is None or truth is None:
        return None
    roles = {d.get("label"): d.get("role", "diver") for d in world.get("divers", [])}
    if truth not in roles:
        return None
    expected = truth if roles[truth] == "diver" else None
    return "right" if identity.get("label") == expected else "WRONG"


def _draw_water(ax, water: dict) -> None:
    """The preset, visibility and current of a simulated water, in the plot's corner."""
    lines = [f"water: {water.get('preset', '?')}"]
    if water.get("visibility") is not None:
        lines.append(f"visibility {water['visibility']:g} m")
    if water.get("strangers"):
        lines.append(f"strangers {water['strangers']}")
    current = water.get("current") or [0.0, 0.0]
    speed = math.hypot(current[0], current[1])
    lines.append(f"current {speed:.2f} m/s" + (f", gusts {water['gust_speed']:g} m/s"
                                                if water.get("gust_speed") else ""))
    ax.text(0.01, 0.99, "\n".join(lines), transform=ax.transAxes, fontsize=8, va="top",
            bbox={"boxstyle": "round", "fc": "white", "ec": "#999999", "alpha": 0.85})
    if speed > 0:  # the current's direction (north, east), drawn from the corner
        ax.annotate("", (0.12 + 0.08 * current[1] / speed, 0.72 + 0.08 * current[0] / speed), (0.12, 0.72),
                    xycoords="axes fraction", arrowprops={"arrowstyle": "->", "color": "#1971c2", "lw": 2})


def read_mission_log(path: str | Path) -> list[dict]:
    """The records of a mission log.

    Raises:
        InputError: missing file, a line that is not a JSON object (named by
            line number), or no ``start`` record.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise InputError("found no such file, expected a mission log (JSON Lines from "
                         "diverid run --log)", str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"found an unreadable file ({exc}), expected a mission log",
                         str(path)) from None
    records = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise InputError(f"found text that is not JSON ({exc.msg}), expected one JSON "
                             "record per line", f"{path}:{number}") from None
        if not isinstance(record, dict) or "event" not in record or "t" not in record:
            raise InputError("found a line without 'event' and 't', expected a mission log record",
                             f"{path}:{number}")
        records.append(record)
    if not records or records[0]["event"] != "start":
        raise InputError("found no 'start' record first, expected a mission log written by "
                         "diverid run", str(path))
    return records


def _states_in_order(records: list[dict]) -> list[str]:
    order = [records[0].get("initial") or "INIT"]
    for r in records:
        for key in ("from", "to", "state"):
            name = r.get(key)
            if r["event"] in ("transition", "sample") and name and name not in order:
                order.append(name)
    return order


def _state_spans(records: list[dict], end: float) -> list[tuple[str, float, float]]:
    """``(state, start, end)`` of every visit, from the transitions."""
    spans, state, since = [], records[0].get("initial") or "INIT", 0.0
    for r in records:
        if r["event"] == "transition":
            spans.append((state, since, r["t"]))
            state, since = r["to"], r["t"]
    spans.append((state, since, end))
    return spans


def _colours(states: list[str]) -> dict[str, str]:
    cycle = ["#bcbd22", "#e377c2", "#393b79", "#637939", "#843c39"]
    extra = iter(cycle * (len(states) // len(cycle) + 1))
    return {s: STATE_COLOURS.get(s) or next(extra) for s in states}


def plot_log(log: str | Path, out_dir: str | Path, *, dpi: int = 120) -> list[Path]:
    """Write the plots of mission log ``log`` into ``out_dir``; returns the files.

    Raises:
        InputError: the log cannot be read or has no vehicle samples.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = read_mission_log(log)
    samples = [r for r in records if r["event"] == "sample"]
    if not samples:
        raise InputError("found no 'sample' records, expected a log of a mission run with "
                         "parameters.log_rate > 0", str(log))
    start = records[0]
    summary = next((r for r in reversed(records) if r["event"] == "summary"), None)
    end = summary["t"] if summary else records[-1]["t"]
    states = _states_in_order(records)
    colours = _colours(states)
    title = f"{start.get('mission', 'mission')} ({start.get('framework', '?')}, seed {start.get('seed')})"
    if summary:
        title += f": {summary.get('outcome')}"
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory (expected an output directory)", str(out))
    out.mkdir(parents=True, exist_ok=True)
    files = [_trajectory(plt, records, samples, states, colours, title, out / "trajectory.png", dpi),
             _timeline(plt, records, samples, states, colours, title, end, out / "timeline.png", dpi)]
    return files


def _trajectory(plt, records, samples, states, colours, title, path, dpi) -> Path:
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    positioned = [s for s in samples if s.get("position")]
    for state in states:  # the path, one colour per state (segments end at the next sample)
        xs, ys = [], []
        for a, b in zip(positioned, positioned[1:]):
            if a["state"] == state:
                xs += [a["position"][1], b["position"][1], math.nan]
                ys += [a["position"][0], b["position"][0], math.nan]
        if xs:
            ax.plot(xs, ys, color=colours[state], lw=2, label=state)
    if positioned:
        first, last = positioned[0]["position"], positioned[-1]["position"]
        ax.plot(first[1], first[0], "k^", ms=9, label="vehicle start")
        ax.plot(last[1], last[0], "ks", ms=8, label="vehicle end")
        heading = positioned[-1].get("heading")
        if heading is not None:
            ax.annotate("", (last[1] + 0.8 * math.sin(heading), last[0] + 0.8 * math.cos(heading)),
                        (last[1], last[0]), arrowprops={"arrowstyle": "->", "color": "k"})
    world = next((r for r in records if r["event"] == GROUND_TRUTH_RECORD), None)
    if world:
        labelled: set[str] = set()
        for diver in world.get("divers", []):
            north, east = diver["position"][0], diver["position"][1]
            role = diver.get("role", "diver")
            face, edge = ROLE_STYLE.get(role, ROLE_STYLE["diver"])
            name = f"{role}s (true)"
            ax.plot(east, north, "o", color=edge, ms=11, mfc=face, label=None if name in labelled else name)
            labelled.add(name)
            h = diver.get("heading")
            if h is not None:
                ax.annotate("", (east + 0.7 * math.sin(h), north + 0.7 * math.cos(h)), (east, north),
                            arrowprops={"arrowstyle": "->", "color": "#444444"})
            ax.annotate(diver["label"], (east, north), textcoords="offset points", xytext=(8, 8),
                        fontsize=9)
        water = world.get("water")
        if water:
            _draw_water(ax, water)
    else:
        ax.text(0.01, 0.01, f"no '{GROUND_TRUTH_RECORD}' record: true diver positions unknown",
                transform=ax.transAxes, fontsize=8, color="#666666")
    summary = next((r for r in reversed(records) if r["event"] == "summary"), None)
    for i, checked in enumerate((summary or {}).get("checked") or []):
        position = checked.get("position")
        if not position:
            continue
        ax.plot(position[1], position[0], "x", color="#d62728", ms=10, mew=2,
                label="checked (estimated)" if i == 0 else None)
        identity = next((r for r in records if r["event"] == "identity" and r.get("diver") == checked["name"]),
                        None)
        verdict = identification_verdict(identity, world) if identity else None
        ax.annotate(f"{checked['name']}: {checked.get('label') or 'unknown'}" + (f" ({verdict})" if verdict else ""),
                    (position[1], position[0]), textcoords="offset points", xytext=(8, -14),
                    fontsize=8, color="#d62728")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _timeline(plt, records, samples, states, colours, title, end, path, dpi) -> Path:
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9.0, 5.5), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})
    t = [s["t"] for s in samples]
    distance = [s["distance"] if s.get("distance") is not None else math.nan for s in samples]
    top.plot(t, distance, color="#1f77b4", lw=1.5)
    world = next((r for r in records if r["event"] == GROUND_TRUTH_RECORD), None)
    for r in records:
        if r["event"] == "identity":
            colour = "#2ca02c" if r.get("is_target") else "#d62728"
            for ax in (top, bottom):
                ax.axvline(r["t"], color=colour, lw=1, alpha=0.7)
            verdict = identification_verdict(r, world)
            top.annotate(f"{r.get('diver')}: {r.get('label') or 'unknown'} "
                         f"({r.get('confidence', 0) or 0:.2f})" + (f" — {verdict}" if verdict else ""), (r["t"], 1.0),
                         xycoords=("data", "axes fraction"), rotation=90, va="top", ha="right",
                         fontsize=7, color=colour)
    top.set_ylabel("DRP distance (m)")
    top.grid(True, alpha=0.3)
    top.set_title(title, fontsize=10)
    rows = {s: i for i, s in enumerate(states)}
    for state, a, b in _state_spans(records, end):
        bottom.barh(rows.get(state, 0), max(b - a, 1e-3), left=a, height=0.6,
                    color=colours.get(state, "#999999"))
    bottom.set_yticks(range(len(states)))
    bottom.set_yticklabels(states, fontsize=8)
    bottom.invert_yaxis()
    bottom.set_xlabel("mission time (s)")
    bottom.grid(True, axis="x", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
