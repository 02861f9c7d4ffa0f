"""The simulated ArduSub at the MAVLink level, driven by a bare pymavlink GCS.

A :class:`RawGcs` sends exactly the messages a test wants (or stops sending
them), which the driver would never do, to check the autopilot's protocol
handling and its pilot-input and GCS failsafes; the last part checks the
simulator against ArduSub SITL, row by row.
"""

from __future__ import annotations

import math

import pytest

from drivers.clock import SimClock
from drivers.mavlink import ARDUSUB_MODES, mavlink, open_connection
from drivers.sim.autopilot import (AutopilotParams, DEFAULT_STREAM_RATES_HZ, FS_GCS_HOLD, FS_PILOT_INPUT_WARN_ONLY,
                                   SimulatedAutopilot, manual_control_to_pilot)
from drivers.sim.dynamics import VehicleState, wrap_angle
from drivers.sim.lockstep import Lockstep
from drivers.vehicle import Setpoint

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
    assert acks(gcs, mavlink.MAVLINK_MSG_ID_SET_MODE) == []  # ArduSub acts on SET_MODE without an ACK
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, flag, ARDUSUB_MODES["AUTO"], 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 0, ARDUSUB_MODES["MANUAL"], 0, 0, 0, 0, 0)
    run(ls, 0.2)
    assert ap.mode == "POSHOLD"
    assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE)[-2:] == [mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_DENIED]
    assert "Flight mode change failed AUTO" in statustexts(gcs)  # no stored mission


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


@pytest.fixture
def hardware_bench():
    """As ``bench``, with the failsafes of ArduSub's flight-controller build (``sitl_build=False``)."""
    clock = SimClock()
    gcs = RawGcs(clock)
    autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock,
                                   initial_state=VehicleState(z=2.0), params=AutopilotParams(sitl_build=False))
    ls = Lockstep(clock, autopilot, gcs, dt=DT)
    ls.tick()
    yield ls, autopilot, gcs
    gcs.close()
    autopilot.close()


def test_pilot_input_failsafe_disarms_after_three_seconds_on_a_flight_controller(hardware_bench):
    ls, ap, gcs = hardware_bench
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
                            params=AutopilotParams(fs_pilot_input=FS_PILOT_INPUT_WARN_ONLY, sitl_build=False))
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


def test_gcs_failsafe_disarms_five_seconds_after_all_gcs_traffic_stops(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 2.0, gcs_alive(gcs))
    silent_from = ls.clock.now()
    run(ls, 4.9, gcs_alive(gcs, heartbeat=False, pilot=False))
    assert ap.armed and ap.pilot.forward == 0.0  # RC_OVERRIDE_TIME (3 s) put the sticks to neutral
    run(ls, 0.2, gcs_alive(gcs, heartbeat=False, pilot=False))
    assert not ap.armed and ap.failsafe_gcs
    assert "MYGCS: 255, heartbeat lost" in statustexts(gcs)
    assert ap.gcs_heartbeat_at <= silent_from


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
        run(ls, 6.0, gcs_alive(gcs, heartbeat=False, pilot=False))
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
    """The driver sees the loss after 3 s; the vehicle's GCS failsafe disarms it on its own
    at 5 s (SITL has no pilot-input failsafe; its sticks went neutral at 3 s)."""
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
        assert not ap.armed and ap.failsafe_gcs and not ap.failsafe_pilot_input


# ============================================================================
# ArduSub SITL, row by row (issue 11's comparison table): what ArduSub SITL
# (ArduPilot 4.7.0-dev, vectored frame) was measured to do, over 127.0.0.1 —
# through the driver, or this bare GCS for what the driver never sends.

CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def raw_bench(**autopilot_options):
    clock = SimClock()
    gcs = RawGcs(clock)
    autopilot_options.setdefault("initial_state", VehicleState(z=2.0))
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock, **autopilot_options)
    return Lockstep(clock, ap, gcs, dt=DT), ap, gcs


def set_mode(gcs: RawGcs, mode: int) -> None:
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, CUSTOM, mode, 0, 0, 0, 0, 0)


# ------------------------------------------------------------------ yaw rates
def mean_yaw_rate_dps(mode: str, setpoint: Setpoint, seconds: float = 8.0, settle: float = 2.0) -> float:
    """The probe of the issue: the driver streams ``setpoint``; mean yaw rate after ``settle`` s."""
    with Lockstep.on_loopback(dt=DT, autopilot_options={"initial_state": VehicleState(z=3.0)}) as ls:
        ls.vehicle.connect()
        ls.vehicle.set_mode(mode)
        ls.vehicle.arm()
        turned, previous = 0.0, None
        for i in range(round(seconds / DT)):
            ls.tick()
            ls.vehicle.update()
            ls.vehicle.send_setpoint(setpoint)
            if i * DT >= settle:
                yaw = ls.vehicle.telemetry.yaw  # ATTITUDE, as a ground station reads it
                if previous is not None:
                    turned += wrap_angle(yaw - previous)
                previous = yaw
        return math.degrees(turned / (seconds - settle - DT))


@pytest.mark.parametrize("mode, sitl_dps", [("MANUAL", 27.0), ("STABILIZE", 22.0), ("ALT_HOLD", 22.0)])
def test_yaw_rate_for_r_400_is_within_15_percent_of_ardusub_sitl(mode, sitl_dps):
    rate = mean_yaw_rate_dps(mode, Setpoint(yaw=0.4))  # MANUAL_CONTROL r = +400
    assert rate == pytest.approx(sitl_dps, rel=0.15)


def test_yaw_rate_under_the_missions_search_input_is_within_15_percent_of_ardusub_sitl():
    rate = mean_yaw_rate_dps("ALT_HOLD", Setpoint(yaw=0.3, surge=0.5))  # SEARCH: r = +300, x = +500
    assert rate == pytest.approx(14.0, rel=0.15)


# ---------------------------------------------------------- commands and ACKs
def test_set_mode_message_changes_the_mode_without_an_ack(bench):
    ls, ap, gcs = bench
    gcs.mav.set_mode_send(1, CUSTOM, ARDUSUB_MODES["STABILIZE"])
    ls.tick()
    assert ap.mode == "STABILIZE"
    assert gcs.of_type("HEARTBEAT")[-1].custom_mode == ARDUSUB_MODES["STABILIZE"]  # sent at once
    run(ls, 1.0)
    assert gcs.of_type("COMMAND_ACK") == []


def test_arm_with_param1_half_is_unsupported_and_unknown_mode_99_failed(bench):
    ls, ap, gcs = bench
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0.5, 0, 0, 0, 0, 0, 0)
    set_mode(gcs, 99)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == [mavlink.MAV_RESULT_UNSUPPORTED]
    assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE) == [mavlink.MAV_RESULT_FAILED]
    assert "No such mode 99" in statustexts(gcs)
    assert not ap.armed and ap.mode == "MANUAL"


def test_surftrak_and_motor_detect_are_accepted(bench):
    ls, ap, gcs = bench
    set_mode(gcs, ARDUSUB_MODES["SURFTRAK"])
    ls.tick()
    assert ap.mode == "SURFTRAK" and "waiting for a rangefinder reading" in statustexts(gcs)
    set_mode(gcs, ARDUSUB_MODES["MOTOR_DETECT"])
    ls.tick()
    assert ap.mode == "MOTOR_DETECT"
    assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE) == [mavlink.MAV_RESULT_ACCEPTED] * 2


def test_surftrak_without_a_rangefinder_holds_depth():
    with Lockstep.on_loopback(dt=DT, autopilot_options={"initial_state": VehicleState(z=3.0)}) as ls:
        ls.vehicle.connect()
        ls.vehicle.set_mode("SURFTRAK")
        ls.vehicle.arm()
        run(ls, 8.0, lambda: (ls.vehicle.update(), ls.vehicle.send_setpoint(Setpoint(surge=0.5))))
        assert ls.autopilot.state.z == pytest.approx(3.0, abs=0.05)


def test_motor_detection_pulses_each_thruster_then_disarms(bench):
    ls, ap, gcs = bench
    set_mode(gcs, ARDUSUB_MODES["STABILIZE"])
    ls.tick()
    set_mode(gcs, ARDUSUB_MODES["MOTOR_DETECT"])
    arm(gcs)
    alive = gcs_alive(gcs, pilot=False)
    run(ls, 0.5, alive)
    while ap.armed and ls.clock.now() < 120.0:  # each pulse waits for the vehicle to settle
        alive()
        ls.tick()
    texts = statustexts(gcs)
    assert [t for t in texts if t.startswith("Thruster")] == [f"Thruster {i} is ok!" for i in range(1, 7)]
    assert "Motor direction detection is complete." in texts
    assert not ap.armed and ap.mode == "STABILIZE"  # back to the previous mode, disarmed


@pytest.mark.parametrize("mode", ["POSHOLD", "GUIDED", "AUTO", "CIRCLE"])
def test_position_modes_fail_requiring_position_until_a_position_estimate(mode):
    ls, ap, gcs = raw_bench(boot=True)
    try:
        ap.params.boot_origin_s = 4.0
        ls.tick()
        set_mode(gcs, ARDUSUB_MODES[mode])
        ls.tick()
        assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE) == [mavlink.MAV_RESULT_FAILED]
        assert f"Mode change failed: {mode} requires position" in statustexts(gcs)
        run(ls, 4.0)  # the EKF has an origin now
        set_mode(gcs, ARDUSUB_MODES[mode])
        ls.tick()
        expected = mavlink.MAV_RESULT_FAILED if mode == "AUTO" else mavlink.MAV_RESULT_ACCEPTED
        assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE)[-1] == expected
        assert (ap.mode == mode) == (mode != "AUTO")
        if mode == "AUTO":
            assert "Flight mode change failed AUTO" in statustexts(gcs)  # and no stored mission
    finally:
        gcs.close()
        ap.close()


def test_guided_holds_its_position_and_circle_orbits_facing_the_centre():
    with Lockstep.on_loopback(dt=DT, autopilot_options={"initial_state": VehicleState(x=2.0, z=3.0)}) as ls:
        v, ap = ls.vehicle, ls.autopilot
        v.connect()
        v.set_mode("GUIDED")
        v.arm()
        run(ls, 6.0, lambda: (v.update(), v.send_setpoint(Setpoint(surge=1.0))))  # sticks ignored
        assert math.hypot(ap.state.x - 2.0, ap.state.y) < 0.1 and ap.state.z == pytest.approx(3.0, abs=0.05)
        v.set_mode("CIRCLE")  # centre 10 m ahead (north): (12, 0); 0.05 rad/s for 0.5 m/s
        run(ls, 30.0, v.update)
        s = ap.state
        assert math.hypot(s.x - 12.0, s.y) == pytest.approx(10.0, abs=1.0)
        assert abs(wrap_angle(math.atan2(-s.y, 12.0 - s.x) - s.yaw)) < 0.2  # facing the centre
        assert s.y < -5.0  # clockwise seen from above: from the south of the centre, west first


# -------------------------------------------------------------------- streams
def test_ardusubs_default_streams_arrive_before_any_request(bench):
    ls, ap, gcs = bench
    run(ls, 2.0)
    types = {m.get_type() for _, m in gcs.messages}
    for name in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "VFR_HUD", "GLOBAL_POSITION_INT", "SCALED_PRESSURE",
                 "RAW_IMU", "SERVO_OUTPUT_RAW", "RC_CHANNELS", "BATTERY_STATUS", "SYSTEM_TIME",
                 "LOCAL_POSITION_NED", "AHRS2", "EKF_STATUS_REPORT"):
        assert name in types
    assert len(types) >= 20 and set(DEFAULT_STREAM_RATES_HZ) <= types
    attitude = [t for t, m in gcs.messages if m.get_type() == "ATTITUDE"]
    assert len(attitude) in (19, 20, 21)  # SR0_EXTRA1 = 10 Hz
    pressure = gcs.of_type("SCALED_PRESSURE2")[-1].press_abs  # the depth sensor, in fresh water
    assert pressure == pytest.approx(1013.25 + 997.0 * 9.80665 * ap.state.z / 100.0, abs=0.5)


def test_local_position_only_with_an_ekf_origin():
    ls, ap, gcs = raw_bench(boot=True)
    try:
        ap.params.boot_origin_s = 3.0
        run(ls, 2.9)
        assert not gcs.of_type("LOCAL_POSITION_NED") and gcs.of_type("GLOBAL_POSITION_INT")
        run(ls, 1.0)
        assert gcs.of_type("LOCAL_POSITION_NED")
    finally:
        gcs.close()
        ap.close()


def test_servo_output_raw_on_request_is_accepted(bench):
    ls, ap, gcs = bench
    gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    arm(gcs)
    ls.tick()
    gcs.mav.manual_control_send(1, 0, 0, 500, 500, 0)  # yaw right: the vectored thrusters split
    ls.tick()
    before = len(gcs.of_type("SERVO_OUTPUT_RAW"))
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                              mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 0, 0, 0, 0, 0, 0)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE) == [mavlink.MAV_RESULT_ACCEPTED]
    servo = gcs.of_type("SERVO_OUTPUT_RAW")[-1]
    assert len(gcs.of_type("SERVO_OUTPUT_RAW")) > before
    thrusters = [servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw]
    assert thrusters[0] > 1500 and thrusters[1] < 1500 and thrusters[2] < 1500 and thrusters[3] > 1500


# ------------------------------------------------------------------ failsafes
def test_pilot_input_stops_heartbeat_goes_on_holds_3_s_then_neutral_and_stays_armed(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 2.0, gcs_alive(gcs))
    assert ap.pilot.forward == pytest.approx(0.4)
    run(ls, 2.9, gcs_alive(gcs, pilot=False))
    assert ap.pilot.forward == pytest.approx(0.4)  # the last input holds for RC_OVERRIDE_TIME
    run(ls, 0.2, gcs_alive(gcs, pilot=False))
    assert ap.pilot.forward == 0.0 and ap.pilot_input_expired
    run(ls, 10.0, gcs_alive(gcs, pilot=False))
    assert ap.armed and not ap.failsafe_pilot_input and not ap.failsafe_gcs
    assert "Lost manual control" not in statustexts(gcs)  # SITL builds have no pilot-input failsafe


def test_all_gcs_traffic_stops_disarms_at_5_s_and_manual_control_counts_as_traffic(bench):
    ls, ap, gcs = bench
    arm(gcs)
    run(ls, 1.0, gcs_alive(gcs))
    run(ls, 7.0, gcs_alive(gcs, heartbeat=False))  # MANUAL_CONTROL alone keeps the GCS seen
    assert ap.armed and not ap.failsafe_gcs
    silent_from = ls.clock.now()
    while ap.armed and ls.clock.now() - silent_from < 8.0:
        ls.tick()
    assert not ap.armed and ap.failsafe_gcs
    assert ls.clock.now() - silent_from == pytest.approx(5.0, abs=DT + 1e-6)
