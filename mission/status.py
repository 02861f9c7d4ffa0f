"""What a running mission shows: the live status line on stderr (state,
distance, identity; only on a terminal) and one progress line per
transition, decision, error, guard, pause and abort on stdout (always, so a
robot's run under systemd or ``tee`` shows its progress)."""

from __future__ import annotations

import sys
import time
from typing import IO

from .context import MissionContext

#: Redraws per second of wall-clock time (display only, not mission logic).
REFRESH_HZ = 10.0


class StatusLine:
    """Redraws one line in place while a mission runs (only on a terminal).

    Args:
        stream: where to draw; nothing is drawn unless it is a TTY.
        enabled: force on or off (default: ``stream.isatty()``).
    """

    def __init__(self, stream: IO[str] | None = None, enabled: bool | None = None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._last_draw = -1.0
        self._width = 0

    @staticmethod
    def render(ctx: MissionContext) -> str:
        drp = ctx.drp
        distance = f"{drp.distance:5.2f} m" if drp is not None else "  -   "
        decision = ctx.decisions[-1] if ctx.decisions else None
        identity = (f"{decision.label or 'unknown'} ({decision.confidence:.2f})"
                    if decision else "-")
        collected = ""
        if ctx.collecting or ctx.state.upper().startswith("DATA"):
            collected = f"  poses {ctx.collected_count()}/{ctx.params.F}"
        return (f"[{ctx.elapsed:7.1f} s] {ctx.state:<16} distance {distance}  "
                f"target {ctx.target or ctx.target_request or '-'}  identity {identity}"
                f"  checked {len(ctx.divers_checked)}/{ctx.params.divers}{collected}")

    def update(self, ctx: MissionContext) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last_draw < 1.0 / REFRESH_HZ:
            return
        self._last_draw = now
        text = self.render(ctx)
        self.stream.write("\r" + text.ljust(self._width))
        self.stream.flush()
        self._width = len(text)

    def close(self) -> None:
        if self.enabled and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0

    def clear(self) -> None:
        """Blank the line (before other output on the same terminal); the next
        update draws it again."""
        self.close()
        self._last_draw = -1.0


def progress_line(record: dict) -> str | None:
    """The one line a log record shows while the mission runs, or None."""
    event, t = record.get("event"), f"[{record.get('t', 0.0):7.1f} s]"
    if event == "transition":
        to = record.get("to") or "(end of its region)"
        guard = f", guard {record['guard']}" if record.get("guard") else ""
        return f"{t} {record.get('from')} -> {to} ({record.get('outcome')}{guard})"
    if event == "identity":
        verdict = "TARGET" if record.get("is_target") else "not the target"
        return (f"{t} {record.get('diver')} identified as {record.get('label') or 'unknown'} "
                f"(confidence {record.get('confidence') or 0:.2f}, target "
                f"{record.get('target')}): {verdict}")
    if event == "error":
        return (f"{t} error in {record.get('state')} ({record.get('during')}): "
                f"{record.get('error')} -> {record.get('outcome')}")
    if event == "guard":
        return (f"{t} guard {record.get('guard')}: {record.get('condition')} in "
                f"{record.get('state')} -> {record.get('outcome')}")
    if event in ("pause", "resume"):
        return f"{t} {event} in {record.get('state')}: {record.get('reason')}"
    if event == "abort":
        return f"{t} abort in {record.get('state') or 'the start'}: {record.get('reason')}"
    if event == "conclusion":
        return f"{t} {record.get('state')}: {record.get('outcome')} — {record.get('reason')}"
    return None


class ProgressLines:
    """A log listener (:meth:`mission.engine.Engine.add_listener`) printing
    :func:`progress_line` of each record, flushed at once; around the status
    line when there is one."""

    def __init__(self, stream: IO[str] | None = None, status: StatusLine | None = None):
        self.stream = stream or sys.stdout
        self.status = status

    def __call__(self, record: dict) -> None:
        line = progress_line(record)
        if line is None:
            return
        if self.status is not None:
            self.status.clear()
        self.stream.write(line + "\n")
        self.stream.flush()
