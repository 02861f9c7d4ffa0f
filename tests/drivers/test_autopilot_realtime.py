"""Real-time mode and ``diverid sim``: short smoke tests, no timing asserts."""

from __future__ import annotations

import threading

import pytest

from drivers.clock import RealClock, SimClock
from drivers.mavlink import MavlinkVehicle
from drivers.sim.autopilot import SimulatedAutopilot
from drivers.vehicle import Setpoint
from mission.cli import main as diverid


def test_realtime_autopilot_and_driver_talk_over_loopback():
    clock = RealClock()
    events: list[str] = []
    with MavlinkVehicle("udpin:127.0.0.1:0", clock=clock) as vehicle:
        autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{vehicle.local_port}", clock=clock, rate_hz=50,
                                       on_event=events.append)
        runner = threading.Thread(target=autopilot.run_realtime, kwargs={"duration": 20.0}, daemon=True)
        runner.start()
        try:
            vehicle.connect(timeout=5.0)
            vehicle.arm(timeout=5.0)
            vehicle.set_mode("STABILIZE", timeout=5.0)
            deadline = clock.now() + 0.5
            while clock.now() < deadline:
                vehicle.update()
                vehicle.send_setpoint(Setpoint(surge=1.0))
                clock.sleep_until(clock.now() + 0.05)
            assert vehicle.telemetry.armed and vehicle.telemetry.mode == "STABILIZE"
            assert autopilot.pilot.forward > 0 and autopilot.state.x > 0
            assert any(e.startswith("armed") for e in events) and "mode STABILIZE (GCS command)" in events
        finally:
            autopilot.stop()
            runner.join(timeout=5.0)
            autopilot.close()
    assert not runner.is_alive()


def test_realtime_needs_a_real_clock():
    with SimulatedAutopilot("udpout:127.0.0.1:9", clock=SimClock()) as autopilot:
        with pytest.raises(ValueError, match="real-time clock"):
            autopilot.run_realtime(1.0)


def test_diverid_sim_runs_and_reports_its_url(capsys):
    assert diverid(["sim", "--mavlink", "udpout:127.0.0.1:9", "--duration", "0.2", "--rate", "50"]) == 0
    out = capsys.readouterr().out
    assert "udpout:127.0.0.1:9" in out and "MANUAL" in out


@pytest.mark.parametrize("argv, field", [
    (["--rate", "0"], "--rate"),
    (["--duration", "-1"], "--duration"),
    (["--gcs-system-id", "300"], "--gcs-system-id"),
    (["--mavlink", "udpin:no-port"], "--mavlink"),
])
def test_diverid_sim_rejects_bad_arguments(capsys, argv, field):
    assert diverid(["sim", *argv]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
