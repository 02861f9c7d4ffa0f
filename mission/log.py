"""The structured mission log: JSON Lines, one record per event, flushed as it happens.

Records (``event`` field): ``start``, ``transition`` (time, from, to,
outcome, distance, identity, confidence), ``target`` (a target assigned or
changed), ``event`` (a scheduled change), ``note``, ``sample`` (vehicle and
DRP at ``parameters.log_rate``), ``vehicle`` (what the driver reports: a
non-finite setpoint replaced by neutral, a quiet or lost link), ``abort``
(reason, outcome, ``neutral``, ``disarm``), ``pause`` / ``resume`` (an
operator held the mission: reason, state; ``paused``: seconds held),
``error`` (an exception a state's ``on_error`` turned into an outcome:
state, during, error, outcome, handled_by, traceback), ``guard`` (a guard
fired: guard, kind, condition, value, state, outcome), ``region`` (a region
of a parallel state ended: state, region, outcome),
``operator`` (a command from the ground station or the web page: command,
value, ``sender``, result, message; :mod:`mission.operator`),
``listener`` (an observer removed after it failed), ``collected``,
``checked``, ``models`` and ``resumed_from`` (what ``diverid run --resume``
reads back: :mod:`mission.collected`) and, last, ``summary`` (outcome,
``safe_stop``, time in each state, divers checked, identity decisions).

Times are mission seconds (since the mission started on its clock); there
is no wall-clock time in the log, so a simulated mission's log is a pure
function of its YAML and seed.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from collections.abc import Callable
from typing import IO, Any

import numpy as np

from perception.errors import InputError


def _clean(value: Any) -> Any:
    """JSON-ready: finite floats rounded to 6 decimals, NaN/inf → null, numpy → Python."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return round(value, 6) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_clean(v) for v in value]
    return value


class MissionLog:
    """Writes records to a JSON Lines file (if given) and keeps them in memory.

    Args:
        path: the ``.jsonl`` file, created with its directory; None keeps
            the records in memory only.
    """

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path is not None else None
        self.records: list[dict] = []
        self._listeners: list[Callable[[dict], None]] = []
        self._file: IO[str] | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = self.path.open("w", encoding="utf-8")

    def record(self, event: str, t: float, **fields: Any) -> dict:
        """Append one record, flush it to disk, then hand it to each listener."""
        record = _clean({"event": event, "t": t, **fields})
        self.records.append(record)
        if self._file is not None:
            self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
            self._file.flush()
        for listener in list(self._listeners):
            try:
                listener(record)
            except Exception as error:  # an observer must never stop the mission
                self._listeners.remove(listener)
                self.record("listener", t, message=f"listener {listener!r} removed after "
                            f"{type(error).__name__}: {error}")
        return record

    def add_listener(self, listener: Callable[[dict], None]) -> None:
        """Call ``listener(record)`` with every record from now on, as it is
        written (on the thread that writes it: the engine's). A listener that
        raises is removed and a ``listener`` record says why."""
        self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[dict], None]) -> None:
        """Stop calling ``listener`` (no error if it was not listening)."""
        if listener in self._listeners:
            self._listeners.remove(listener)

    def of(self, event: str) -> list[dict]:
        """The records of one kind, in order."""
        return [r for r in self.records if r["event"] == event]

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "MissionLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path: str | Path) -> list[dict]:
    """The records of a mission's JSON Lines log, in order.

    Raises:
        InputError: a missing or unreadable file, or a line that is not a log
            record (names the file and line).
    """
    path = Path(path)
    records = []
    try:
        with path.open(encoding="utf-8") as f:
            for number, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise InputError(f"is not JSON ({exc.msg}; expected one log record per line)",
                                     f"{path}:{number}") from None
                if not isinstance(record, dict) or "event" not in record:
                    raise InputError("is not a log record (expected a JSON object with an 'event')",
                                     f"{path}:{number}")
                records.append(record)
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc}; expected a mission log file)", str(path)) from None
    except UnicodeDecodeError:
        raise InputError("is not UTF-8 text (expected a mission log file)", str(path)) from None
    return records


def format_summary(summary: dict) -> str:
    """The summary record as a few human-readable lines."""
    lines = [f"mission {summary.get('mission')}: {summary['outcome']} — {summary['reason']} "
             f"({summary['duration']:.1f} s)"]
    times = summary.get("time_in_state") or {}
    if times:
        lines.append("time in states: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
    stop = summary.get("safe_stop")
    if stop:
        neutral = stop.get("neutral")
        error = f" ({stop['neutral_error']})" if stop.get("neutral_error") else ""
        lines.append(f"safe stop: neutral {neutral}{error}; disarm {stop.get('disarm')}")
    lines.append(f"divers checked: {summary.get('divers_checked', 0)}")
    decisions = summary.get("decisions") or []
    for d in decisions:
        confidence = d.get("confidence")
        conf = f"{confidence:.2f}" if confidence is not None else "-"
        novelty = f", novelty {d['novelty']:.2f}" if d.get("novelty") is not None else ""
        verdict = "TARGET" if d.get("is_target") else "not the target"
        lines.append(f"  {d['diver']}: identified as {d.get('label') or 'unknown'} "
                     f"(confidence {conf}{novelty}, target {d.get('target')}): {verdict}")
    if not decisions:
        lines.append("identity decisions: none")
    return "\n".join(lines)
