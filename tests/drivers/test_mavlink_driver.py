"""MavlinkVehicle against the simulated ArduSub over loopback, in lock-step."""

from __future__ import annotations

import math

import pytest

from drivers.clock import SimClock
from drivers.mavlink import (ARDUSUB_MODES, CommandError, MavlinkVehicle, setpoint_to_manual_control)
from drivers.sim.lockstep import Lockstep
from drivers.vehicle import NEUTRAL, LinkLostError, Setpoint

DT = 0.05


@pytest.fixture
def sim():
    with Lockstep.on_loopback(dt=DT) as ls:
        yield ls


def fly(ls: Lockstep, seconds: float, setpoint: Setpoint | None = None) -> None:
    """Mission-like loop: tick, update, send the setpoint."""
    for _ in range(round(seconds / ls.dt)):
        ls.tick()
        ls.vehicle.update()
        if setpoint is not None:
            ls.vehicle.send_setpoint(setpoint)


def count_pilot_inputs(autopilot) -> list[float]:
    """Record the clock time of every pilot input the autopilot accepts."""
    times: list[float] = []
    original = autopilot._pilot_input

    def record(pilot):
        times.append(autopilot.clock.now())
        original(pilot)

    autopilot._pilot_input = record
    return times


def test_heartbeat_exchange(sim):
    sim.vehicle.connect(timeout=2.0)
    assert (sim.vehicle.target_system, sim.vehicle.target_component) == (1, 1)
    assert sim.vehicle.telemetry.mode == "MANUAL" and sim.vehicle.telemetry.armed is False
    fly(sim, 5.0)
    assert sim.autopilot.gcs_heartbeat_at == pytest.approx(sim.clock.now(), abs=1.0 + 1e-6)
    assert sim.vehicle.telemetry.age("heartbeat", sim.clock.now()) <= 1.0 + 1e-6


def test_gcs_heartbeat_rate_is_one_hertz(sim):
    sim.vehicle.connect()
    seen = []
    original = sim.autopilot._handle

    def handle(msg, src):
        if msg.get_type() == "HEARTBEAT":
            seen.append(sim.clock.now())
        original(msg, src)

    sim.autopilot._handle = handle
    fly(sim, 10.0)
    assert len(seen) in (10, 11)


def test_arm_and_disarm_are_confirmed(sim):
    v = sim.vehicle
    v.connect()
    v.arm()
    assert v.telemetry.armed and sim.autopilot.armed
    assert "Arming motors" in v.telemetry.statustext
    v.disarm()
    assert not v.telemetry.armed and not sim.autopilot.armed


def test_mode_change_is_confirmed(sim):
    v = sim.vehicle
    v.connect()
    v.set_mode("ALT_HOLD")
    assert v.telemetry.mode == "ALT_HOLD" == sim.autopilot.mode
    v.set_mode("stabilize")
    assert v.telemetry.mode == "STABILIZE" == sim.autopilot.mode


def test_refused_and_unknown_modes(sim):
    v = sim.vehicle
    v.connect()
    with pytest.raises(CommandError, match="FAILED"):
        v.set_mode("AUTO")
    assert sim.autopilot.mode == "MANUAL"
    with pytest.raises(ValueError, match="ALT_HOLD"):
        v.set_mode("HOVER")


def test_commands_need_a_connection(sim):
    with pytest.raises(CommandError, match="connect"):
        sim.vehicle.arm()


def test_setpoint_to_manual_control_conventions():
    assert setpoint_to_manual_control(NEUTRAL) == (0, 0, 500, 0)
    assert setpoint_to_manual_control(Setpoint(1.0, -1.0, 1.0, -1.0)) == (1000, -1000, 1000, -1000)
    assert setpoint_to_manual_control(Setpoint(0.25, 0.5, -1.0, 0.1)) == (250, 500, 0, 100)
    assert setpoint_to_manual_control(Setpoint(3.0, 0.0, -7.0, 0.0)) == (1000, 0, 0, 0)
    # One non-finite axis makes the whole setpoint neutral (the others must not keep pushing).
    assert setpoint_to_manual_control(Setpoint(3.0, math.nan, -7.0, math.inf)) == (0, 0, 500, 0)


def test_manual_control_streams_at_the_control_rate(sim):
    v = sim.vehicle
    v.connect()
    inputs = count_pilot_inputs(sim.autopilot)
    fly(sim, 2.0)  # idle: the driver keeps a neutral stream alive
    assert 38 <= len(inputs) <= 41
    inputs.clear()
    fly(sim, 2.0, Setpoint(surge=0.2))  # the mission sets the stream itself: no duplicates
    assert 38 <= len(inputs) <= 41
    assert sim.autopilot.pilot.forward == pytest.approx(0.2 * 0.5)  # JS_GAIN_DEFAULT 0.5


def test_setpoints_faster_than_the_control_rate_are_rate_limited():
    with Lockstep.on_loopback(dt=0.01) as ls:
        ls.vehicle.connect()
        inputs = count_pilot_inputs(ls.autopilot)
        for i in range(200):  # 2 s at 100 Hz, a new setpoint every tick
            ls.tick()
            ls.vehicle.update()
            ls.vehicle.send_setpoint(Setpoint(surge=(i % 10) / 10))
        assert 38 <= len(inputs) <= 42


def test_a_jittery_loop_at_the_control_rate_sends_every_setpoint(sim):
    v = sim.vehicle
    v.connect()
    inputs = count_pilot_inputs(sim.autopilot)
    for i in range(40):  # 20 Hz on average, each period 2 ms early or late
        sim.tick(DT + (0.002 if i % 2 else -0.002))
        v.update()
        v.send_setpoint(Setpoint(surge=0.1 * (i % 3)))
    assert len(inputs) in (40, 41)


def test_telemetry_ages_grow_and_reset(sim):
    v = sim.vehicle
    v.connect()
    fly(sim, 1.0)
    now = sim.clock.now()
    for name in ("yaw", "roll", "depth", "position", "velocity", "armed", "mode"):
        assert v.telemetry.age(name, now) <= 1.0 + 1e-6, name
    assert v.telemetry.age("yaw", now) <= DT + 1e-6
    assert math.isinf(v.telemetry.age("never-sent", now))
    sim.autopilot.transmit_enabled = False
    fly(sim, 2.0)
    assert v.telemetry.age("yaw", sim.clock.now()) == pytest.approx(2.0, abs=DT + 1e-6)
    sim.autopilot.transmit_enabled = True
    fly(sim, 0.2)
    assert v.telemetry.age("yaw", sim.clock.now()) <= DT + 1e-6


def test_telemetry_matches_the_true_state(sim):
    v = sim.vehicle
    v.connect()
    v.arm()
    fly(sim, 3.0, Setpoint(surge=0.6, yaw=0.3))
    s, t = sim.autopilot.state, v.telemetry
    assert t.yaw == pytest.approx(s.yaw, abs=0.01)
    assert t.position == pytest.approx((s.x, s.y, s.z), abs=1e-3)
    assert t.depth == pytest.approx(s.z, abs=0.05)
    assert t.velocity[0] == pytest.approx(s.velocity_ned[0], abs=1e-3)


def test_link_loss_commands_neutral_and_raises(sim):
    v, ap = sim.vehicle, sim.autopilot
    v.connect()
    v.arm()
    fly(sim, 1.0, Setpoint(surge=1.0))
    assert ap.pilot.forward == pytest.approx(0.5)
    ap.transmit_enabled = False  # the vehicle falls silent; our uplink still works
    cut_at = sim.clock.now()
    with pytest.raises(LinkLostError, match="heartbeat"):
        for _ in range(200):
            sim.tick()
            v.update()
            v.send_setpoint(Setpoint(surge=1.0))
    lost_after = sim.clock.now() - cut_at
    assert 3.0 - 1.0 < lost_after <= 3.0 + DT + 1e-6  # last heartbeat came within 1 s before the cut
    assert v.link_lost and v.demand == NEUTRAL
    assert v.last_control_sent == (0, 0, 500, 0)
    sim.tick()
    assert ap.pilot.forward == 0.0 and ap.pilot.throttle == 0.0  # the neutral reached the thrusters
    v.send_setpoint(Setpoint(surge=1.0))
    assert v.demand == NEUTRAL  # no thrust while the link is down
    with pytest.raises(LinkLostError):
        v.update()
    ap.transmit_enabled = True  # the next vehicle heartbeat (within 1 s) restores the link
    for _ in range(round(1.0 / DT) + 1):
        sim.tick()
        try:
            v.update()
            break
        except LinkLostError:
            continue
    assert not v.link_lost


def test_connect_times_out_without_a_vehicle(sim):
    sim.autopilot.transmit_enabled = False
    with pytest.raises(LinkLostError, match="within 1 s"):
        sim.vehicle.connect(timeout=1.0)
    assert sim.clock.now() == pytest.approx(1.0, abs=DT + 1e-9)


def test_waits_on_a_sim_clock_without_pump_time_out_instead_of_hanging():
    clock = SimClock()
    with MavlinkVehicle("udpin:127.0.0.1:0", clock=clock) as v:
        with pytest.raises(LinkLostError):
            v.connect(timeout=0.5)
        assert clock.now() == pytest.approx(0.5)


def test_gcs_with_the_wrong_system_id_is_ignored():
    with Lockstep.on_loopback(dt=DT, gcs_system_id=200, autopilot_options={"gcs_system_id": 255}) as ls:
        v, ap = ls.vehicle, ls.autopilot
        v.connect()
        v.arm()  # ArduSub accepts commands from any GCS, pilot input only from its own
        fly(ls, 2.0, Setpoint(surge=1.0, yaw=1.0))
        assert ap.armed
        assert ap.last_pilot_input_at is None and ap.pilot.forward == 0.0
        assert math.hypot(ap.state.x, ap.state.y) < 0.01 and abs(ap.state.r) < 1e-6
    with Lockstep.on_loopback(dt=DT) as ls:  # the same script from the right GCS moves it
        ls.vehicle.connect()
        ls.vehicle.arm()
        fly(ls, 2.0, Setpoint(surge=1.0, yaw=1.0))
        assert ls.autopilot.state.x > 0.5


def test_lockstep_runs_are_repeatable():
    def run():
        with Lockstep.on_loopback(dt=DT) as ls:
            ls.vehicle.connect()
            ls.vehicle.arm()
            ls.vehicle.set_mode("ALT_HOLD")
            for i in range(100):
                ls.tick()
                ls.vehicle.update()
                ls.vehicle.send_setpoint(Setpoint(surge=0.8, sway=0.1 * math.sin(i / 7), yaw=0.4))
            return ls.autopilot.state.copy(), ls.clock.now(), ls.vehicle.telemetry.position

    assert run() == run()


def test_invalid_driver_arguments():
    clock = SimClock()
    with pytest.raises(ValueError, match="control_rate_hz"):
        MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, control_rate_hz=0)
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, telemetry_rates_hz={"NOT_A_MESSAGE": 5})
    with pytest.raises(ValueError, match="cannot be opened"):
        MavlinkVehicle("udpin:127.0.0.1", clock=clock)


def test_mode_table_matches_ardusub():
    # ArduSub/mode.h Mode::Number
    assert ARDUSUB_MODES == {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "CIRCLE": 7,
                             "SURFACE": 9, "POSHOLD": 16, "MANUAL": 19, "MOTOR_DETECT": 20, "SURFTRAK": 21}


@pytest.mark.parametrize("stop", [True, False])
def test_the_driver_can_turn_off_the_streams_it_does_not_read(stop):
    """ArduSub streams ~30 message types unasked; with ``stop_default_streams`` (the in-process
    simulator's default) the driver stops them on its link and gets only what it asked for."""
    with Lockstep.on_loopback(dt=DT, stop_default_streams=stop) as ls:
        ls.vehicle.connect()
        ls.tick()
        before = ls.vehicle.received_from[ls.autopilot.system_id]
        ls.run(2.0, each_tick=ls.vehicle.update)
        received = ls.vehicle.received_from[ls.autopilot.system_id] - before
        asked = 2 * (20 + 20 + 10 + 1 + 1)  # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, SYS_STATUS, HEARTBEAT
        if stop:
            assert asked - 4 <= received <= asked + 4
        else:
            assert received > asked + 50  # RAW_IMU, VFR_HUD, AHRS2, SERVO_OUTPUT_RAW, ... besides
        assert ls.vehicle.telemetry.position is not None and math.isfinite(ls.vehicle.telemetry.depth)
