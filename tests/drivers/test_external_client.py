"""An independent check: MAVProxy, a ground station we did not write, flies the simulator.

MAVProxy connects to the simulated ArduSub over UDP on 127.0.0.1 (it listens,
the simulator sends, as between a BlueROV2 and its topside), arms it with
``arm throttle``, switches to ``ALT_HOLD``, drives it forward with RC
override on channel 5 (ArduSub's forward channel) and reads its telemetry
with ``status``. Needs ``pip install pyserial && pip install --no-deps
mavproxy``; skipped when MAVProxy is not installed.
"""

from __future__ import annotations

import sys
import threading

import pytest

from mavproxy_console import MISSING, Console, free_udp_port, wait_for  # tests/integration

from drivers.clock import RealClock
from drivers.sim.autopilot import SimulatedAutopilot
from drivers.sim.dynamics import VehicleState

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(MISSING is not None, reason=MISSING or ""),
]


def test_mavproxy_connects_arms_changes_mode_moves_and_reads_telemetry(tmp_path):
    port = free_udp_port()
    console = Console([sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}"], tmp_path)
    autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{port}", clock=RealClock(), rate_hz=50,
                                   initial_state=VehicleState(z=2.0))
    runner = threading.Thread(target=autopilot.run_realtime, kwargs={"duration": 60.0}, daemon=True)
    runner.start()
    try:
        console.expect(r"online system 1", timeout=30)
        assert wait_for(lambda: autopilot.gcs_heartbeat_at is not None)

        console.send("rc 3 1500")  # start MAVProxy's RC-override stream: pilot input, throttle centred
        console.send("arm throttle")
        console.expect(r"^ARMED|\bARMED\b")
        assert wait_for(lambda: autopilot.armed)

        console.send("mode ALT_HOLD")
        console.expect(r"Mode ALT_HOLD")
        assert autopilot.mode == "ALT_HOLD"

        console.send("rc 5 1800")  # forward channel
        assert wait_for(lambda: autopilot.state.x > 1.0), autopilot.state
        console.send("status VFR_HUD")
        speed = float(console.expect(r"VFR_HUD \{airspeed : ([-0-9.e]+)").group(1))
        assert speed > 0.5
        console.send("status LOCAL_POSITION_NED")
        x = float(console.expect(r"LOCAL_POSITION_NED \{.*\bx : ([-0-9.e]+)").group(1))
        assert x > 0.5  # MAVProxy's latest copy (4 Hz stream) lags the truth a little
        assert autopilot.state.z == pytest.approx(2.0, abs=0.2)  # ALT_HOLD kept the depth

        console.send("rc 5 1500")
        console.send("disarm")
        console.expect(r"DISARMED")
        assert wait_for(lambda: not autopilot.armed)
    finally:
        console.close()
        autopilot.stop()
        runner.join(timeout=5)
        autopilot.close()
