"""Injected time: one clock drives the mission engine and the simulator.

On a robot the :class:`RealClock` follows the monotonic wall clock and
``sleep_until`` really waits. In tests and trials the :class:`SimClock` only
moves when told to, so a whole mission runs as fast as the CPU allows and is
a pure function of its inputs and seed.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds since an arbitrary epoch (monotonic)."""

    def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t``: waits on a real clock, jumps on a simulated one."""


class RealClock:
    """Monotonic wall-clock time."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class SimClock:
    """Simulated time that advances only through :meth:`sleep_until` / :meth:`advance`."""

    def __init__(self, start: float = 0.0):
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t > self._t:
            self._t = float(t)

    def advance(self, dt: float) -> None:
        if dt < 0:
            raise ValueError("time cannot run backwards")
        self._t += float(dt)
