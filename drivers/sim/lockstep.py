"""Run the simulated autopilot and the MAVLink driver in lock-step on one SimClock.

Both ends talk real MAVLink over UDP on 127.0.0.1, but time only moves in
:meth:`Lockstep.tick`, so a mission runs as fast as the CPU allows and is
repeatable. Each tick:

1. waits until the autopilot's socket holds every packet the driver has sent
   so far, and lets the autopilot read them (at the old time);
2. advances the clock by ``dt``;
3. steps the autopilot (control, physics, telemetry due at the new time);
4. waits until the driver's socket holds every packet the autopilot sent and
   lets the driver read them.

"Holds every packet" is checked by counting, per source system, what one end
sent and the other received, so nothing depends on how quickly the kernel
delivers loopback datagrams. The caller (the mission engine) then calls
``vehicle.update()`` and ``vehicle.send_setpoint()`` as on a real robot;
those packets are delivered at the start of the next tick. The driver's
blocking helpers (connect/arm/set_mode) advance the simulation through
``vehicle.pump``, which :class:`Lockstep` sets to :meth:`Lockstep.tick`.
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable, Mapping
from typing import Any

from ..clock import SimClock
from ..mavlink import MavlinkVehicle
from .autopilot import SimulatedAutopilot


class Lockstep:
    """Advance a :class:`SimulatedAutopilot` and a :class:`MavlinkVehicle` together.

    Args:
        clock: the shared simulated clock (both ends must use it).
        autopilot: the simulated vehicle.
        vehicle: the driver talking to it.
        dt: default tick length in seconds.
        delivery_timeout_s: wall-clock bound on waiting for loopback packets
            (a transport safety net, not simulation time).
    """

    def __init__(self, clock: SimClock, autopilot: SimulatedAutopilot, vehicle: MavlinkVehicle, *,
                 dt: float = 0.05, delivery_timeout_s: float = 2.0):
        if not dt > 0:
            raise ValueError(f"Lockstep dt must be positive, got {dt!r}")
        if autopilot.clock is not clock or vehicle.clock is not clock:
            raise ValueError("Lockstep: the autopilot and the vehicle must share the lock-step clock")
        self.clock = clock
        self.autopilot = autopilot
        self.vehicle = vehicle
        self.dt = float(dt)
        self.delivery_timeout_s = float(delivery_timeout_s)
        self.ticks = 0
        if vehicle.pump is None:
            vehicle.pump = self.tick

    @classmethod
    def on_loopback(cls, clock: SimClock | None = None, *, dt: float = 0.05,
                    autopilot_options: Mapping[str, Any] | None = None, **vehicle_options: Any) -> "Lockstep":
        """Build both ends on free 127.0.0.1 ports, like a BlueROV2 and its topside.

        The driver listens (``udpin:127.0.0.1:<free port>``) and the autopilot
        sends to it (``udpout``), as a BlueROV2 does to port 14550.

        Args:
            clock: shared clock (a new SimClock at 0 by default).
            dt: default tick length.
            autopilot_options: keyword arguments for :class:`SimulatedAutopilot`
                (its ``gcs_system_id`` defaults to the driver's).
            **vehicle_options: keyword arguments for :class:`MavlinkVehicle`
                (``stop_default_streams`` defaults to True: the driver asks
                only for what it reads, on this private link).
        """
        clock = SimClock() if clock is None else clock
        vehicle_options.setdefault("stop_default_streams", True)
        vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, **vehicle_options)
        try:
            options = dict(autopilot_options or {})
            options.setdefault("gcs_system_id", vehicle.gcs_system_id)
            autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{vehicle.local_port}", clock=clock, **options)
        except BaseException:
            vehicle.close()
            raise
        return cls(clock, autopilot, vehicle, dt=dt)

    def tick(self, dt: float | None = None) -> None:
        """Advance the simulation by ``dt`` (default :attr:`dt`) seconds."""
        dt = self.dt if dt is None else float(dt)
        ap, veh = self.autopilot, self.vehicle
        self._deliver(ap.fileno, lambda: ap.received_from.get(veh.gcs_system_id, 0),
                      lambda: veh.packets_sent, ap.receive, "driver → autopilot")
        self.clock.advance(dt)
        ap.step(dt)
        self._deliver(veh.fileno, lambda: veh.received_from.get(ap.system_id, 0),
                      lambda: ap.packets_sent, veh.receive, "autopilot → driver")
        self.ticks += 1

    def run(self, duration: float, *, dt: float | None = None,
            each_tick: Callable[[], object] | None = None) -> None:
        """Tick until ``duration`` seconds of simulated time have passed.

        ``each_tick`` (e.g. ``vehicle.update``) is called after every tick.
        """
        dt = self.dt if dt is None else float(dt)
        end = self.clock.now() + duration - 1e-9
        while self.clock.now() < end:
            self.tick(dt)
            if each_tick is not None:
                each_tick()

    def close(self) -> None:
        try:
            self.vehicle.close()
        finally:
            self.autopilot.close()

    def __enter__(self) -> "Lockstep":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _deliver(self, fd: int | None, received: Callable[[], int], sent: Callable[[], int],
                 receive: Callable[[], int], what: str) -> None:
        receive()
        if received() >= sent():
            return
        deadline = time.monotonic() + self.delivery_timeout_s
        while received() < sent():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise RuntimeError(f"lock-step: {sent() - received()} MAVLink packet(s) {what} did not "
                                   f"arrive over loopback within {self.delivery_timeout_s:g} s")
            if fd is not None:
                select.select([fd], [], [], remaining)
            receive()
