"""The simulated ArduSub flies the right way: setpoints, modes, dynamics."""

from __future__ import annotations

import math

import pytest

from drivers.sim.dynamics import (DynamicsParams, VehicleDynamics, VehicleState, Wrench, saturate_horizontal,
                                  wrap_angle)
from drivers.sim.lockstep import Lockstep
from drivers.vehicle import Setpoint

DT = 0.05


def start(mode: str = "MANUAL", state: VehicleState | None = None, **autopilot_options) -> Lockstep:
    if state is not None:
        autopilot_options["initial_state"] = state
    ls = Lockstep.on_loopback(dt=DT, autopilot_options=autopilot_options)
    ls.vehicle.connect()
    ls.vehicle.set_mode(mode)
    ls.vehicle.arm()
    return ls


def fly(ls: Lockstep, seconds: float, setpoint: Setpoint = Setpoint()) -> None:
    for _ in range(round(seconds / ls.dt)):
        ls.tick()
        ls.vehicle.update()
        ls.vehicle.send_setpoint(setpoint)


@pytest.mark.parametrize("heading", [0.0, math.pi / 2, -2.5])
def test_forward_surge_moves_along_the_heading(heading):
    with start("STABILIZE", VehicleState(z=2.0, yaw=heading)) as ls:
        x0, y0 = ls.autopilot.state.x, ls.autopilot.state.y
        fly(ls, 4.0, Setpoint(surge=1.0))
        s = ls.autopilot.state
        dx, dy = s.x - x0, s.y - y0
        assert math.hypot(dx, dy) > 2.5
        assert abs(wrap_angle(math.atan2(dy, dx) - heading)) < 0.05
        assert s.u > 0.9


def test_sway_right_moves_to_starboard():
    with start("STABILIZE", VehicleState(z=2.0)) as ls:  # heading north: right is east (+y)
        fly(ls, 4.0, Setpoint(sway=1.0))
        s = ls.autopilot.state
        assert s.y > 2.0 and abs(s.x) < 0.3 * s.y


@pytest.mark.parametrize("mode", ["MANUAL", "STABILIZE", "ACRO", "ALT_HOLD"])
def test_positive_yaw_increases_heading(mode):
    with start(mode, VehicleState(z=2.0, yaw=0.2)) as ls:
        fly(ls, 0.5, Setpoint(yaw=0.5))
        turned = wrap_angle(ls.autopilot.state.yaw - 0.2)
        assert turned > 0.05
        assert ls.vehicle.telemetry.yaw == pytest.approx(ls.autopilot.state.yaw, abs=0.05)
    with start(mode, VehicleState(z=2.0, yaw=0.2)) as ls:
        fly(ls, 0.5, Setpoint(yaw=-0.5))
        assert wrap_angle(ls.autopilot.state.yaw - 0.2) < -0.05


def test_full_yaw_rate_in_stabilize_matches_ardusub_scaling():
    with start("STABILIZE", VehicleState(z=2.0)) as ls:
        fly(ls, 4.0, Setpoint(yaw=1.0))
        # r = 1000 at JS_GAIN 0.5: 200 µs past 1500, less the 20 µs dead zone (RC4_DZ × gain), over
        # the 380 µs left to 1900 → 4500 × 180/380 cd × ACRO_YAW_P 3.375 = 71.9 °/s, flown at 0.9 of it
        target = math.radians(45.0 * 180.0 / 380.0 * 3.375)
        assert ls.autopilot.yaw_rate_target(0.5) == pytest.approx(target)
        assert ls.autopilot.state.r == pytest.approx(0.9 * target, rel=0.03)


@pytest.mark.parametrize("mode", ["MANUAL", "STABILIZE"])
def test_positive_heave_reduces_depth(mode):
    with start(mode, VehicleState(z=5.0)) as ls:
        fly(ls, 3.0, Setpoint(heave=1.0))
        assert ls.autopilot.state.z < 4.0
        assert ls.vehicle.telemetry.depth == pytest.approx(ls.autopilot.state.z, abs=0.1)
    with start(mode, VehicleState(z=5.0)) as ls:
        fly(ls, 3.0, Setpoint(heave=-1.0))
        assert ls.autopilot.state.z > 6.0


def test_manual_mode_floats_up_without_input():
    with start("MANUAL", VehicleState(z=3.0)) as ls:
        fly(ls, 10.0)
        assert ls.autopilot.state.z < 2.9  # slightly positive buoyancy


def test_alt_hold_holds_depth_against_buoyancy_and_while_moving():
    with start("ALT_HOLD", VehicleState(z=3.0)) as ls:
        fly(ls, 10.0, Setpoint(surge=0.8, yaw=0.2))
        assert ls.autopilot.state.z == pytest.approx(3.0, abs=0.05)


def test_alt_hold_heave_outside_the_deadzone_changes_depth_and_holds_the_new_one():
    with start("ALT_HOLD", VehicleState(z=3.0)) as ls:
        held = ls.autopilot.state.z  # captured at arming
        fly(ls, 2.0, Setpoint(heave=0.3))  # inside THR_DZ at gain 0.5: ignored
        assert ls.autopilot.state.z == pytest.approx(held, abs=0.02)
        fly(ls, 4.0, Setpoint(heave=1.0))
        climbed_to = ls.autopilot.state.z
        assert climbed_to < held - 0.5
        fly(ls, 8.0)
        assert ls.autopilot.state.z == pytest.approx(climbed_to, abs=0.15)


def test_stabilize_holds_heading_after_a_turn():
    with start("STABILIZE", VehicleState(z=2.0)) as ls:
        fly(ls, 1.0, Setpoint(yaw=0.6))
        fly(ls, 1.0)
        held = ls.autopilot.state.yaw
        fly(ls, 6.0, Setpoint(surge=0.5, sway=0.3))
        assert abs(wrap_angle(ls.autopilot.state.yaw - held)) < 0.03


def test_poshold_holds_position_with_centred_sticks():
    with start("POSHOLD", VehicleState(x=5.0, y=-2.0, z=3.0)) as ls:
        fly(ls, 10.0)
        s = ls.autopilot.state
        assert math.hypot(s.x - 5.0, s.y + 2.0) < 0.05 and s.z == pytest.approx(3.0, abs=0.05)


def test_surface_mode_climbs_to_the_surface():
    with start("SURFACE", VehicleState(z=3.0)) as ls:
        fly(ls, 15.0)
        assert ls.autopilot.state.z <= 0.1


def test_disarmed_vehicle_does_not_thrust():
    with Lockstep.on_loopback(dt=DT, autopilot_options={"initial_state": VehicleState(z=2.0)}) as ls:
        ls.vehicle.connect()
        fly(ls, 2.0, Setpoint(surge=1.0, yaw=1.0))
        s = ls.autopilot.state
        assert abs(s.x) < 1e-9 and abs(s.r) < 1e-9


# ---------------------------------------------------------------- dynamics only
def settle(demand: Wrench, seconds: float = 20.0) -> VehicleState:
    dyn = VehicleDynamics(state=VehicleState(z=20.0))
    for _ in range(round(seconds / 0.05)):
        dyn.step(demand, 0.05)
    return dyn.state


def test_bluerov2_top_speeds():
    assert settle(Wrench(surge=1.0)).u == pytest.approx(1.5, abs=0.05)
    assert settle(Wrench(sway=1.0)).v == pytest.approx(1.33, abs=0.05)
    assert -settle(Wrench(heave=1.0)).w == pytest.approx(0.86, abs=0.05)
    assert settle(Wrench(yaw=1.0)).r == pytest.approx(2.44, abs=0.05)  # quadratic thrusters, as SITL


def test_horizontal_thrust_is_shared():
    assert saturate_horizontal(Wrench(1.0, 0.0, 1.0, 1.0)) == Wrench(0.5, 0.0, 1.0, 0.5)
    assert saturate_horizontal(Wrench(0.3, -0.2, 0.0, 0.1)) == Wrench(0.3, -0.2, 0.0, 0.1)
    assert saturate_horizontal(Wrench(5.0, 0.0, -3.0, 0.0)) == Wrench(1.0, 0.0, -1.0, 0.0)


def test_vehicle_cannot_leave_the_water():
    dyn = VehicleDynamics(state=VehicleState(z=0.2))
    for _ in range(100):
        dyn.step(Wrench(heave=1.0), 0.05)
    assert dyn.state.z == 0.0 and dyn.state.w >= 0.0


def test_integration_does_not_depend_much_on_the_tick_length():
    def run(dt):
        dyn = VehicleDynamics(state=VehicleState(z=5.0))
        for _ in range(round(6.0 / dt)):
            dyn.step(Wrench(surge=0.8, yaw=0.3, heave=0.2), dt)
        return dyn.state

    a, b = run(0.01), run(0.1)
    assert math.hypot(a.x - b.x, a.y - b.y) < 0.1 and abs(wrap_angle(a.yaw - b.yaw)) < 0.05


def test_thrusters_lag_their_demand():
    dyn = VehicleDynamics(DynamicsParams(thruster_time_constant_s=0.1))
    dyn.step(Wrench(surge=1.0), 0.1)
    assert dyn.thrust.surge == pytest.approx(1 - math.exp(-1), abs=1e-9)
    with pytest.raises(ValueError):
        dyn.step(Wrench(), -0.1)


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.3 + 4 * math.pi) == pytest.approx(0.3)
