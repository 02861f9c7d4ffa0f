"""The live status line on stderr: state, distance, identity."""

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
