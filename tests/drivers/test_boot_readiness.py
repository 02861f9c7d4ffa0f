"""A just-booted simulated ArduSub (``boot=True``, ``diverid sim --boot``) and the
driver's readiness retries: refusals that waiting cures (MAV_RESULT_FAILED) are
retried until the caller's timeout, each reason noted; the rest end at once."""

from __future__ import annotations

import pytest

from drivers.mavlink import CommandError, mavlink
from drivers.sim.lockstep import Lockstep

DT = 0.05


@pytest.fixture
def booting():
    with Lockstep.on_loopback(dt=DT, autopilot_options={"boot": True}) as ls:
        ls.vehicle.connect()
        yield ls


def test_arming_is_retried_until_the_vehicle_is_ready(booting):
    v = booting.vehicle
    v.arm(timeout=10.0)
    assert booting.autopilot.armed and v.telemetry.armed
    assert 2.0 <= booting.clock.now() <= 3.5  # refused for boot_arm_delay_s, then accepted
    notices = v.take_notices()
    assert notices == ["vehicle not ready for arming: MAV_RESULT_FAILED (Arm: Battery 1 unhealthy); "
                       "retrying for up to 10 s"]


def test_alt_hold_waits_for_an_altitude_estimate(booting):
    v = booting.vehicle
    v.set_mode("ALT_HOLD", timeout=10.0)
    assert booting.autopilot.mode == "ALT_HOLD" and 3.0 <= booting.clock.now() <= 4.5
    assert any("ALT_HOLD need alt estimate" in n for n in v.take_notices())


def test_not_ready_within_the_timeout_is_a_clear_failure(booting):
    with pytest.raises(CommandError, match=r"^vehicle refused arming: MAV_RESULT_FAILED "
                                           r"\(Arm: Battery 1 unhealthy\), still after 1 s$"):
        booting.vehicle.arm(timeout=1.0)
    assert not booting.autopilot.armed


def test_a_mode_the_vehicle_cannot_fly_fails_at_the_timeout_with_its_reason(booting):
    start = booting.clock.now()
    with pytest.raises(CommandError, match=r"refused mode AUTO: MAV_RESULT_FAILED \(Mode change failed: "
                                           r"AUTO requires position\), still after 1 s"):
        booting.vehicle.set_mode("AUTO", timeout=1.0)
    assert booting.clock.now() - start <= 1.0 + 2 * DT


def test_status_critical_and_no_local_position_until_ready(booting):
    v, statuses = booting.vehicle, []
    original = v._on_heartbeat

    def on_heartbeat(msg, src, comp, now):
        statuses.append((round(now, 2), msg.system_status))
        original(msg, src, comp, now)

    v._on_heartbeat = on_heartbeat
    booting.run(16.0, each_tick=v.update)
    assert [s for t, s in statuses if t < 3.0] and \
        all(s == mavlink.MAV_STATE_CRITICAL for t, s in statuses if t < 3.0 - 1e-6)
    assert all(s == mavlink.MAV_STATE_STANDBY for t, s in statuses if t >= 3.0)
    assert v.telemetry.updated["position"] >= 15.0  # local position only once the origin exists
    assert v.telemetry.age("depth", booting.clock.now()) <= 0.25  # depth all along
