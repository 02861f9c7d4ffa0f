"""The driver's safety on the link: a stalled autopilot, the neutral confirmed on the
wire, never a non-finite setpoint or command.

The stalled autopilot is a pymavlink socket this test controls on 127.0.0.1: it
talks like ArduSub, then stops reading and sending (a frozen process: the kernel
keeps queueing what the driver sends), then reads its backlog in order as the
autopilot would on resuming. Time is a SimClock stepped by the test.
"""

from __future__ import annotations

import math
import select
import socket
import struct

import pytest

from drivers.clock import SimClock
from drivers.mavlink import MavlinkVehicle, mavlink, non_finite_fields, open_connection, read_messages
from drivers.sim.autopilot import NEUTRAL_INPUT
from drivers.sim.lockstep import Lockstep
from drivers.vehicle import NEUTRAL, LinkLostError, Setpoint

DT = 0.05
FORWARD = Setpoint(surge=0.5)
NEUTRAL_CONTROL = (0, 0, 500, 0)


class StallingAutopilot:
    """An ArduSub-looking peer on a socket we control (system 1, component 1)."""

    def __init__(self, driver_port: int):
        self.conn = open_connection(f"udpout:127.0.0.1:{driver_port}", source_system=1,
                                    source_component=1)

    def talk(self, boot_ms: int) -> None:
        mav = self.conn.mav
        base = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        mav.heartbeat_send(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 2,
                           mavlink.MAV_STATE_ACTIVE)
        mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def read_controls(self) -> list[tuple[int, int, int, int]]:
        """MANUAL_CONTROL (x, y, z, r) waiting in our socket, oldest first."""
        return [(m.x, m.y, m.z, m.r) for m in read_messages(self.conn)
                if m.get_type() == "MANUAL_CONTROL"]

    def close(self) -> None:
        self.conn.close()


def _delivered(vehicle: MavlinkVehicle, count: int) -> None:
    """Wait (wall clock, transport only) until the driver holds ``count`` packets from system 1."""
    for _ in range(200):
        vehicle.receive()
        if vehicle.received_from.get(1, 0) >= count:
            return
        select.select([vehicle.fileno], [], [], 0.01)
    raise AssertionError("loopback packets did not arrive")


def _stall(input_timeout_s: float) -> tuple[list, list, float | None, list[str]]:
    """Fly forward 2 s with a live autopilot, freeze it for 4 s, then read its backlog."""
    clock = SimClock()
    vehicle = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, link_timeout_s=3.0,
                             input_timeout_s=input_timeout_s)
    autopilot = StallingAutopilot(vehicle.local_port)
    try:
        autopilot.talk(0)
        _delivered(vehicle, 2)
        vehicle.connect()
        heard, lost_at = 2, None
        live: list = []
        for i in range(1, round(6.0 / DT) + 1):
            clock.advance(DT)
            if clock.now() < 2.0 - 1e-9:  # alive: talks, and reads what the driver sends
                autopilot.talk(int(clock.now() * 1000))
                heard += 2
                _delivered(vehicle, heard)
                live += autopilot.read_controls()
            try:
                vehicle.update()
            except LinkLostError:
                lost_at = clock.now() if lost_at is None else lost_at
            vehicle.send_setpoint(FORWARD)
        return live, autopilot.read_controls(), lost_at, vehicle.take_notices()
    finally:
        autopilot.close()
        vehicle.close()


def test_a_stalled_autopilot_is_left_a_backlog_that_ends_in_neutral():
    live, backlog, lost_at, notices = _stall(input_timeout_s=0.5)
    forward = (500, 0, 500, 0)
    assert live[-1] == forward  # flying before the stall
    assert lost_at == pytest.approx(5.0, abs=DT + 1e-6)  # last heartbeat ~1.95 s + link timeout
    # What the kernel queued for the frozen autopilot, in the order it will read it:
    # at most input_timeout_s of the old demand, then nothing but neutral.
    stale = [c for c in backlog if c != NEUTRAL_CONTROL]
    assert stale == [forward] * len(stale) and len(stale) <= round(0.5 / DT) + 1
    assert backlog[len(stale):] == [NEUTRAL_CONTROL] * (len(backlog) - len(stale))
    assert len(backlog) - len(stale) >= 60  # neutral streamed through the rest of the stall
    assert any("vehicle quiet" in n for n in notices) and any("link lost" in n for n in notices)


def test_without_the_quiet_guard_the_whole_stall_of_old_demand_is_queued():
    # The mechanism the guard removes (issue 11): streaming into the silent link until
    # the loss is seen queues link_timeout_s of the old forward command before the neutral.
    _, backlog, _, _ = _stall(input_timeout_s=3.0)
    stale = [c for c in backlog if c != NEUTRAL_CONTROL]
    assert len(stale) >= round(2.9 / DT)
    assert backlog[-1] == NEUTRAL_CONTROL


def test_neutral_reports_whether_it_went_out_on_the_wire():
    clock = SimClock()
    server = socket.create_server(("127.0.0.1", 0))
    try:
        vehicle = MavlinkVehicle(f"tcp:127.0.0.1:{server.getsockname()[1]}", clock=clock)
        peer, _ = server.accept()
        try:
            assert vehicle.neutral() is False  # no vehicle heard yet: nothing to address
            autopilot = open_connection("udpout:127.0.0.1:9", source_system=1, source_component=1)
            heartbeat = autopilot.mav.heartbeat_encode(
                mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 19, mavlink.MAV_STATE_STANDBY)
            peer.sendall(heartbeat.pack(autopilot.mav))
            autopilot.close()
            select.select([vehicle.fileno], [], [], 2.0)
            vehicle.connect(timeout=1.0)
            assert vehicle.neutral() is True and vehicle.last_write_error is None
            # The autopilot's end goes away (reset): the next neutral cannot go out, and says so.
            peer.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            peer.close()
            select.select([vehicle.fileno], [], [], 2.0)
            results = [vehicle.neutral() for _ in range(3)]
            assert results[-1] is False
            assert vehicle.last_write_error and "Error" in vehicle.last_write_error
        finally:
            vehicle.close()
    finally:
        server.close()


def test_a_non_finite_setpoint_goes_out_as_neutral_and_is_noted():
    with Lockstep.on_loopback(dt=DT) as ls:
        v = ls.vehicle
        v.connect()
        v.arm()
        for bad in (Setpoint(surge=math.nan, yaw=0.5), Setpoint(0.3, 0.0, 0.0, math.inf)):
            for _ in range(10):
                ls.tick()
                v.update()
                v.send_setpoint(bad)
            assert v.last_control_sent == NEUTRAL_CONTROL
            ls.tick()
            assert ls.autopilot.pilot == NEUTRAL_INPUT
        notices = v.take_notices()
        assert len([n for n in notices if "non-finite setpoint" in n]) == 1  # once per run of them
        v.send_setpoint(FORWARD)
        assert v.demand == FORWARD
        v.send_setpoint(Setpoint(surge=math.nan))
        assert v.demand == NEUTRAL and len(v.take_notices()) == 1


def test_no_command_with_a_non_finite_float_is_ever_sent():
    with pytest.raises(ValueError, match=r"telemetry_rates_hz\['ATTITUDE'\] must be a finite"):
        MavlinkVehicle("udpin:127.0.0.1:0", clock=SimClock(), telemetry_rates_hz={"ATTITUDE": math.nan})
    with pytest.raises(ValueError, match="input_timeout_s must be a positive number"):
        MavlinkVehicle("udpin:127.0.0.1:0", clock=SimClock(), input_timeout_s=math.inf)
    with Lockstep.on_loopback(dt=DT) as ls:
        v = ls.vehicle
        v.connect()
        sent = v.packets_sent
        with pytest.raises(ValueError, match="refusing to send COMMAND_LONG with non-finite param2"):
            v._command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 30, math.inf)
        assert v.packets_sent == sent
    msg = mavlink.MAVLink_command_long_message(1, 1, 511, 0, 30, math.nan, 0, 0, 0, -math.inf, 0)
    assert non_finite_fields(msg) == ["param2", "param6"]
    assert non_finite_fields(mavlink.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0)) == []
