"""MAVLink 2 signing end to end over 127.0.0.1: the driver and the simulated ArduSub.

With a key the simulator signs what it sends and accepts only packets signed
with that key (as ArduSub does once SETUP_SIGNING has stored one); the driver
with the same key flies it, a ground station without the key (or with another
one) is refused: no arming, no heartbeat contact, no thrust.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from drivers.clock import SimClock  # noqa: E402
from drivers.mavlink import CommandError, MavlinkVehicle, mavlink  # noqa: E402
from drivers.signing import read_signing_key  # noqa: E402
from drivers.sim.autopilot import SimulatedAutopilot  # noqa: E402
from drivers.sim.lockstep import Lockstep  # noqa: E402
from drivers.vehicle import LinkLostError, Setpoint  # noqa: E402

KEY_HEX = "5a" * 16 + "c3" * 16
KEY = bytes.fromhex(KEY_HEX)
OTHER_KEY = bytes(range(32))
DT = 0.05


def test_a_signed_driver_flies_a_signing_simulator_in_lockstep(tmp_path):
    key_file = tmp_path / "vehicle.key"
    key_file.write_text(KEY_HEX + "\n")
    with Lockstep.on_loopback(dt=DT, signing_key=str(key_file), autopilot_options={"signing_key": KEY}) as ls:
        v, ap = ls.vehicle, ls.autopilot
        v.connect(timeout=2.0)
        v.arm()
        for _ in range(40):
            ls.tick()
            v.update()
            v.send_setpoint(Setpoint(surge=1.0))
        assert ap.armed and ap.state.x > 0.5  # it moved forward on signed MANUAL_CONTROL
        assert ap.signing_rejected == 0 and v.signing_rejected == 0
        assert ap._mav.signing.goodsig_count > 40  # what it accepted was signed and checked
        assert v._conn.mav.signing.goodsig_count > 10  # and so was what the driver read


def _pump(clock: SimClock, ap: SimulatedAutopilot, v: MavlinkVehicle):
    """One lock-step tick by hand (the Lockstep helper waits for every packet to arrive)."""
    def pump() -> None:
        clock.advance(DT)
        ap.step(DT)
        select.select([v.fileno], [], [], 0.02)
        v.receive()
        select.select([ap.fileno], [], [], 0.02)
        ap.receive()
    return pump


def test_an_unsigned_driver_is_refused_when_the_simulator_has_a_key():
    clock = SimClock()
    events = []
    v = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, stop_default_streams=True)
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{v.local_port}", clock=clock, signing_key=KEY,
                            on_event=events.append)
    try:
        v.pump = _pump(clock, ap, v)
        v.connect(timeout=2.0)  # the vehicle's signed heartbeats are heard ...
        with pytest.raises(CommandError):
            v.arm(timeout=1.0)  # ... but its commands are refused
        for _ in range(20):
            v.pump()
            v.send_setpoint(Setpoint(surge=1.0))
        assert not ap.armed and ap.gcs_heartbeat_at is None and ap.last_pilot_input_at is None
        assert ap.state.x == 0.0 and ap.state.y == 0.0
        assert ap.signing_rejected > 20
        assert any("without a valid signature" in e for e in events)
    finally:
        v.close()
        ap.close()


@pytest.mark.parametrize("key", [None, OTHER_KEY], ids=["unsigned", "wrong key"])
def test_packets_from_another_ground_station_are_refused(key):
    """An unsigned (or wrongly signed) ground station aimed at the simulator's port."""
    clock = SimClock()
    ap = SimulatedAutopilot("udpout:127.0.0.1:9", clock=clock, signing_key=KEY)
    ap.step(DT)  # its first heartbeat binds its port
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ap.local_port}", source_system=255,
                                     source_component=190, dialect="ardupilotmega")
    try:
        if key is not None:
            gcs.setup_signing(key, sign_outgoing=True)
        for _ in range(10):
            gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            gcs.mav.manual_control_send(1, 1000, 0, 500, 0, 0)
            gcs.mav.radio_status_send(200, 200, 100, 20, 20, 0, 0)  # a radio's report: accepted unsigned
            select.select([ap.fileno], [], [], 0.05)
            ap.receive()
            clock.advance(DT)
            ap.step(DT)
        assert not ap.armed and ap.gcs_heartbeat_at is None and ap.state.x == 0.0
        assert ap.signing_rejected == 30
        assert ap.received_from.get(255, 0) == 10  # only the RADIO_STATUS got through
    finally:
        gcs.close()
        ap.close()


def test_a_signing_driver_does_not_listen_to_an_unsigned_vehicle():
    clock = SimClock()
    v = MavlinkVehicle("udpin:127.0.0.1:0", clock=clock, signing_key=KEY)
    ap = SimulatedAutopilot(f"udpout:127.0.0.1:{v.local_port}", clock=clock)
    try:
        v.pump = _pump(clock, ap, v)
        with pytest.raises(LinkLostError):
            v.connect(timeout=1.0)
        assert v.signing_rejected > 0 and v.target_system is None
    finally:
        v.close()
        ap.close()


def test_signing_keys_are_checked(tmp_path):
    assert read_signing_key(KEY_HEX) == KEY and read_signing_key(KEY) == KEY
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    assert read_signing_key("raw.key", tmp_path) == KEY
    for bad, message in [("abcd" * 8, "32 hex digits, expected 64"), ("nokey.txt", "does not exist"),
                         (str(tmp_path), "not a regular file"), (b"short", "5 bytes")]:
        with pytest.raises(ValueError, match=message):
            read_signing_key(bad, tmp_path)
    (tmp_path / "text.key").write_text("not a key\n")
    with pytest.raises(ValueError, match="not a key"):
        read_signing_key(str(tmp_path / "text.key"))
    with pytest.raises(ValueError, match="MavlinkVehicle signing_key: found"):
        MavlinkVehicle("udpin:127.0.0.1:0", clock=SimClock(), signing_key="12")


def test_diverid_sim_refuses_a_bad_signing_key():
    proc = subprocess.run([sys.executable, "-m", "mission", "sim", "--signing-key", "abc123" * 4,
                           "--duration", "0.1"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--signing-key: found 24 hex digits, expected 64" in proc.stderr
