"""The simulated ArduSub at the MAVLink level, driven by a bare pymavlink GCS.

A :class:`RawGcs` sends exactly the messages a test wants (or stops sending
them), which the driver would never do, to check the autopilot's protocol
handling and its pilot-input and GCS failsafes.
"""

from __future__ import annotations

import pytest

from drivers.clock import SimClock
from drivers.mavlink import ARDUSUB_MODES, mavlink, open_connection
from drivers.sim.autopilot import (AutopilotParams, FS_GCS_HOLD, FS_PILOT_INPUT_WARN_ONLY, SimulatedAutopilot,
                                   manual_control_to_pilot)
from drivers.sim.dynamics import VehicleState
from drivers.sim.lockstep import Lockstep

DT = 0.05


class RawGcs:
    """A bare ground station on udpin, shaped for :class:`Lockstep` (which it pumps)."""

    def __init__(self, clock: SimClock, system_id: int = 255):
        self.clock = clock
        self.gcs_system_id = system_id
        self.pump = None
        self.conn = open_connection("udpin:127.0.0.1:0", source_system=system_id, source_component=190)
        self.mav = self.conn.mav
        self.received_from: dict[int, int] = {}
        self.messages: list = []

    @property
    def local_port(self) -> int:
        return self.conn.port.getsockname()[1]

    @property
    def fileno(self) -> int:
        return self.conn.fd

    @property
    def packets_sent(self) -> int:
        return self.mav.total_packets_sent

    def receive(self) -> int:
        count = 0
        while (msg := self.conn.recv_msg()) is not None:
            count += 1
            src = msg.get_srcSystem()
            self.received_from[src] = self.received_from.get(src, 0) + 1
            self.messages.append((self.clock.now(), msg))
        return count

    def of_type(self, mtype: str) -> list:
        return [m for _, m in self.messages if m.get_type() == mtype]

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def bench():
    """(lockstep, autopilot, raw gcs); the GCS has heard the vehicle once."""
    clock = SimClock()
    gcs = RawGcs(clock)
    autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock,
                                   initial_state=VehicleState(z=2.0))
    ls = Lockstep(clock, autopilot, gcs, dt=DT)
    ls.tick()
    yield ls, autopilot, gcs
    gcs.close()
    autopilot.close()


def run(ls: Lockstep, seconds: float, each_tick=None) -> None:
    for _ in range(round(seconds / ls.dt)):
        if each_tick is not None:
            each_tick()
        ls.tick()


def arm(gcs: RawGcs, value: int = 1) -> None:
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, value, 0, 0, 0, 0, 0, 0)


def acks(gcs: RawGcs, command: int) -> list[int]:
    return [m.result for m in gcs.of_type("COMMAND_ACK") if m.command == command]


def statustexts(gcs: RawGcs) -> list[str]:
    return [m.text for m in gcs.of_type("STATUSTEXT")]


def test_heartbeat_is_an_ardusub_submarine_in_mavlink2(bench):
    ls, ap, gcs = bench
    hb = gcs.of_type("HEARTBEAT")[0]
    assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == ARDUSUB_MODES["MANUAL"]
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2 start byte
    gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    arm(gcs)
    run(ls, 1.0)
    last = gcs.of_type("HEARTBEAT")[-1]
    assert last.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and last.system_status == mavlink.MAV_STATE_ACTIVE
    assert acks(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == [mavlink.MAV_RESULT_ACCEPTED]
    assert "ArduSub simulator (diverid)" in statustexts(gcs)


def test_mode_changes_by_command_and_by_set_mode(bench):
    ls, ap, gcs = bench
    flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, flag, ARDUSUB_MODES["ALT_HOLD"], 0, 0, 0, 0, 0)
    run(ls, 1.0)
    assert ap.mode == "ALT_HOLD" and gcs.of_type("HEARTBEAT")[-1].custom_mode == 2
    gcs.mav.set_mode_send(1, flag, ARDUSUB_MODES["POSHOLD"])
    run(ls, 1.0)
    assert ap.mode == "POSHOLD"
    assert acks(gcs, mavlink.MAVLINK_MSG_ID_SET_MODE) == [mavlink.MAV_RESULT_ACCEPTED]  # ArduPilot acks id 11
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, flag, ARDUSUB_MODES["GUIDED"], 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, flag, 42, 0, 0, 0, 0, 0)
    run(ls, 0.2)
    assert ap.mode == "POSHOLD"
    assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE)[-2:] == [mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED]
    assert any("GUIDED" in text for text in statustexts(gcs))


def test_set_message_interval_controls_stream_rates(bench):
    ls, ap, gcs = bench
    attitude = mavlink.MAVLINK_MSG_ID_ATTITUDE
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, attitude, 100_000, 0, 0, 0, 0, 0)
    ls.tick()
    start = len(gcs.of_type("ATTITUDE"))
    run(ls, 2.0)
    assert len(gcs.of_type("ATTITUDE")) - start in (19, 20, 21)
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, attitude, -1, 0, 0, 0, 0, 0)
    ls.tick()
    start = len(gcs.of_type("ATTITUDE"))
    run(ls, 2.0)
    assert len(gcs.of_type("ATTITUDE")) == start
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 9999, 100_000, 0, 0, 0, 0, 0)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) == [
        mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED]


def test_request_data_stream_and_request_message(bench):
    ls, ap, gcs = bench
    gcs.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA2, 10, 1)  # VFR_HUD
    ls.tick()
    start = len(gcs.of_type("VFR_HUD"))
    run(ls, 2.0)
    assert len(gcs.of_type("VFR_HUD")) - start in (19, 20, 21)
    assert gcs.of_type("VFR_HUD")[-1].alt == pytest.approx(-ap.state.z, abs=0.05)
    gcs.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)
    ls.tick()
    count = len(gcs.messages)
    run(ls, 0.5)
    assert {m.get_type() for _, m in gcs.messages[count:]} <= {"HEARTBEAT"}
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                              mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                              mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 0, 0, 0, 0, 0, 0)
    ls.tick()
    assert gcs.of_type("AUTOPILOT_VERSION") and gcs.of_type("LOCAL_POSITION_NED")[-1].z == pytest.approx(ap.state.z, abs=0.01)


def test_pilot_input_only_from_the_gcs_system_id_and_addressed_to_us():
    clock = SimClock()
    gcs, rogue = RawGcs(clock, 255), RawGcs(clock, 254)
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock)
    ls = Lockstep(clock, ap, gcs, dt=DT)
    try:
        ls.tick()
        rogue.conn.clients.add(("127.0.0.1", ap.local_port))  # let the rogue talk to the vehicle
        rogue.mav.manual_control_send(1, 1000, 0, 500, 0, 0)
        gcs.mav.manual_control_send(7, 1000, 0, 500, 0, 0)  # addressed to another vehicle
        while ap.received_from.get(254, 0) < 1:
            ap.receive()
        ls.tick()
        assert ap.last_pilot_input_at is None and ap.pilot.forward == 0.0
        gcs.mav.manual_control_send(1, 1000, -500, 1000, 200, 0)
        ls.tick()
        assert ap.pilot.forward == pytest.approx(0.5) and ap.pilot.lateral == pytest.approx(-0.25)
        assert ap.pilot.throttle == pytest.approx(0.5) and ap.pilot.yaw == pytest.approx(0.1)
        gcs.mav.rc_channels_override_send(1, 1, 1500, 1500, 1700, 1400, 1900, 65535, 0, 0)
        ls.tick()
        assert (ap.pilot.throttle, ap.pilot.yaw, ap.pilot.forward) == pytest.approx((0.5, -0.25, 1.0))
        assert ap.pilot.lateral == pytest.approx(-0.25)  # 65535: field ignored
    finally:
        rogue.close()
        gcs.close()
        ap.close()


def test_manual_control_mapping_follows_the_pilot_gain():
    p = manual_control_to_pilot(1000, -1000, 0, 500, gain=1.0, throttle_gain=1.0)
    assert (p.forward, p.lateral, p.throttle, p.yaw) == (1.0, -1.0, -1.0, 0.5)
    p = manual_control_to_pilot(600, 0, 750, 0, gain=0.5, throttle_gain=1.0)
    assert (p.forward, p.throttle) == pytest.approx((0.3, 0.25))
    p = manual_control_to_pilot(32767, 32767, 32767, 32767, gain=1.0, throttle_gain=1.0)  # axes not in use
    assert (p.forward, p.lateral, p.throttle, p.yaw) == (0.0, 0.0, 0.0, 0.0)


def test_parameters_over_mavlink(bench):
    ls, ap, gcs = bench
    gcs.mav.param_request_list_send(1, 1)
    ls.tick()
    values = {m.param_id: m.param_value for m in gcs.of_type("PARAM_VALUE")}
    assert values["FS_PILOT_TIMEOUT"] == pytest.approx(3.0) and values["FS_GCS_TIMEOUT"] == pytest.approx(5.0)
    assert values["FS_PILOT_INPUT"] == 2 and values["FS_GCS_ENABLE"] == 2
    assert values["JS_GAIN_DEFAULT"] == pytest.approx(0.5) and values["PILOT_SPEED_UP"] == pytest.approx(100)
    assert values["SURFACE_DEPTH"] == pytest.approx(-10)
    gcs.mav.param_set_send(1, 1, b"FS_PILOT_TIMEOUT", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
    gcs.mav.param_set_send(1, 1, b"PILOT_SPEED_UP", 50, mavlink.MAV_PARAM_TYPE_INT16)
    ls.tick()
    assert ap.params.fs_pilot_timeout_s == pytest.approx(1.5) and ap.params.pilot_speed_up_mps == pytest.approx(0.5)
    assert gcs.of_type("PARAM_VALUE")[-1].param_id == "PILOT_SPEED_UP"
    gcs.mav.param_request_read_send(1, 1, b"THR_DZ", -1)
    ls.tick()
    assert gcs.of_type("PARAM_VALUE")[-1].param_value == 100


def test_unknown_commands_are_unsupported_and_missions_are_empty(bench):
    ls, ap, gcs = bench
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)
    gcs.mav.mission_request_list_send(1, 1)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_NAV_TAKEOFF) == [mavlink.MAV_RESULT_UNSUPPORTED]
    assert gcs.of_type("MISSION_COUNT")[0].count == 0


# -------------------------------------------------------------------- failsafes
def gcs_alive(gcs: RawGcs, *, heartbeat: bool = True, pilot: bool = True):
    """A per-tick callback sending a 1 Hz heartbeat and/or 20 Hz MANUAL_CONTROL."""
    state = {"last_heartbeat": -1.0}

    def each_tick():
        now = gcs.clock.now()
        if heartbeat and now - state["last_heartbeat"] >= 1.0 - 1e-6:
            gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            state["last_heartbeat"] = now
        if pilot:
            gcs.mav.manual_control_send(1, 800, 0, 500, 0, 0)

    return each_tick


def test_pilot_input_failsafe_disarms_after_three_seconds(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 2.0, gcs_alive(gcs))
    assert ap.armed and ap.pilot.forward == pytest.approx(0.4)
    silent_from = ls.clock.now()
    run(ls, 2.9, gcs_alive(gcs, pilot=False))
    assert ap.armed  # FS_PILOT_TIMEOUT not reached yet
    run(ls, 0.2, gcs_alive(gcs, pilot=False))
    assert not ap.armed and ap.failsafe_pilot_input and ap.pilot.forward == 0.0
    assert ls.clock.now() - silent_from == pytest.approx(3.0, abs=0.1 + 1e-6)
    assert "Lost manual control" in statustexts(gcs)
    run(ls, 1.0, gcs_alive(gcs, pilot=False))
    assert gcs.of_type("HEARTBEAT")[-1].system_status == mavlink.MAV_STATE_CRITICAL
    run(ls, 0.2, gcs_alive(gcs))
    assert not ap.failsafe_pilot_input  # input back clears it (the vehicle stays disarmed)


def test_pilot_input_failsafe_warn_only_keeps_armed_and_goes_neutral():
    clock = SimClock()
    gcs = RawGcs(clock)
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock,
                            params=AutopilotParams(fs_pilot_input=FS_PILOT_INPUT_WARN_ONLY))
    ls = Lockstep(clock, ap, gcs, dt=DT)
    try:
        ls.tick()
        arm(gcs)
        run(ls, 1.0, gcs_alive(gcs))
        run(ls, 3.5, gcs_alive(gcs, pilot=False))
        assert ap.armed and ap.failsafe_pilot_input and ap.pilot.forward == 0.0
    finally:
        gcs.close()
        ap.close()


def test_gcs_failsafe_disarms_after_five_seconds_without_heartbeat(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 2.0, gcs_alive(gcs))
    last_heartbeat = max(t for t, _ in gcs.messages)  # a heartbeat went out within the last second
    run(ls, 3.0, gcs_alive(gcs, heartbeat=False))
    assert ap.armed
    run(ls, 3.0, gcs_alive(gcs, heartbeat=False))
    assert not ap.armed and ap.failsafe_gcs
    assert "MYGCS: 255, heartbeat lost" in statustexts(gcs)
    assert ap.gcs_heartbeat_at <= last_heartbeat


def test_gcs_failsafe_can_hold_depth_instead():
    clock = SimClock()
    gcs = RawGcs(clock)
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock,
                            params=AutopilotParams(fs_gcs_enable=FS_GCS_HOLD))
    ls = Lockstep(clock, ap, gcs, dt=DT)
    try:
        ls.tick()
        arm(gcs)
        run(ls, 1.0, gcs_alive(gcs))
        run(ls, 6.0, gcs_alive(gcs, heartbeat=False))
        assert ap.armed and ap.mode == "ALT_HOLD" and ap.failsafe_gcs
    finally:
        gcs.close()
        ap.close()


def test_no_gcs_failsafe_before_a_gcs_was_ever_seen(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 8.0, gcs_alive(gcs, heartbeat=False))
    assert ap.armed and not ap.failsafe_gcs


def test_cut_tether_ends_disarmed_on_both_sides():
    """The driver sees the loss after 3 s; the vehicle's failsafes disarm it on its own
    (pilot input after 3 s, ahead of the GCS failsafe's 5 s, as on ArduSub defaults)."""
    from drivers.vehicle import LinkLostError, Setpoint

    with Lockstep.on_loopback(dt=DT) as ls:
        v, ap = ls.vehicle, ls.autopilot
        v.connect()
        v.arm()
        ap.transmit_enabled = ap.receive_enabled = False
        cut, lost = ls.clock.now(), None
        for _ in range(round(8.0 / DT)):
            ls.tick()
            try:
                v.update()
                v.send_setpoint(Setpoint(surge=1.0))
            except LinkLostError:
                lost = ls.clock.now() if lost is None else lost
        assert lost is not None and 2.0 < lost - cut <= 3.0 + DT + 1e-6
        assert not ap.armed and ap.failsafe_pilot_input
