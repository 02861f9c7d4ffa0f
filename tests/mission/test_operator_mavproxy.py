"""MAVProxy, a ground station we did not write, commands a running mission from its console.

Three processes on 127.0.0.1, as on a dive: ``diverid sim`` (the simulated
ArduSub BlueROV2, real time), ``diverid run`` flying it (the shipped offline
mission on the real clock, ``--operator`` to the ground station) and
MAVProxy listening for the onboard computer. From MAVProxy's own console the
operator pauses, resumes, retargets and aborts the mission; its console shows
the mission's STATUSTEXT, its NAMED_VALUE_FLOAT and the COMMAND_ACKs, and the mission's log names
MAVProxy (system 255, component 230) as the sender of each command.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mavproxy_console import MISSING, Console, free_udp_port  # tests/integration
from mission.log import read_log

pytestmark = [pytest.mark.slow, pytest.mark.skipif(MISSING is not None, reason=MISSING or "")]

REPO = Path(__file__).resolve().parents[2]
OFFLINE_SIM = REPO / "mission" / "missions" / "offline.yaml"


def test_mavproxy_pauses_resumes_retargets_and_aborts_a_running_mission(tmp_path):
    vehicle_port, operator_port = free_udp_port(), free_udp_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sim = subprocess.Popen([sys.executable, "-m", "mission.cli", "sim", "--mavlink",
                            f"udpout:127.0.0.1:{vehicle_port}", "--duration", "240"],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                           text=True)
    console = Console([sys.executable, "-m", "MAVProxy.mavproxy",
                       f"--master=udpin:127.0.0.1:{operator_port}"], tmp_path)
    log = tmp_path / "run.jsonl"
    mission = subprocess.Popen(
        [sys.executable, "-m", "mission.cli", "run", str(OFFLINE_SIM), "--quiet", "--log", str(log),
         "--set", "parameters.clock=real", "--set", f"vehicle.connection=udpin:127.0.0.1:{vehicle_port}",
         "--operator", f"udpout:127.0.0.1:{operator_port}"],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        console.expect(r"AP: diverid: mission offline-three-divers started in INIT", timeout=60)
        console.expect(r"AP: diverid: targets \(USER_1 n\): 0=random 1=diver_1 2=diver_2")
        console.expect(r"AP: diverid: INIT>SEARCH ready", timeout=60)

        console.send("long DO_PAUSE_CONTINUE 0")
        console.expect(r"Got COMMAND_ACK: DO_PAUSE_CONTINUE: ACCEPTED")
        state = console.expect(r"AP: diverid: paused in (\w+)").group(1)
        held_from = len(console.transcript)
        console.send("watch NAMED_VALUE_FLOAT")  # MAVProxy prints each one it receives
        value = console.expect(r"NAMED_VALUE_FLOAT \{.*name : drp_dist, value : ([-0-9.e]+)")
        assert 0.0 < float(value.group(1)) < 20.0
        console.send("watch")
        time.sleep(4.0)
        console.send("long DO_PAUSE_CONTINUE 1")
        console.expect(r"Got COMMAND_ACK: DO_PAUSE_CONTINUE: ACCEPTED")
        console.expect(rf"AP: diverid: resumed {state} after [0-9.]+s")
        assert not [line for line in console.transcript[held_from:-1]
                    if re.search(r"diverid: \w+>\w+ ", line)], "a transition while paused"

        console.send("long USER_1 2")
        console.expect(r"Got COMMAND_ACK: USER_1: ACCEPTED")
        console.expect(r"AP: diverid: target diver_2")
        console.send("long USER_1 42")
        console.expect(r"Got COMMAND_ACK: USER_1: DENIED")

        console.send("long DO_FLIGHTTERMINATION 1")
        console.expect(r"Got COMMAND_ACK: DO_FLIGHTTERMINATION: ACCEPTED")
        console.expect(r"AP: diverid: ABORT in \w+: aborted on request: operator \(mavlink 255/230\)")
        assert mission.wait(timeout=60) == 1
    finally:
        for proc in (mission, sim):
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        console.close()
    records = read_log(log)
    operator = [(r["command"], r["result"], r["sender"]) for r in records if r["event"] == "operator"]
    who = "mavlink 255/230"
    assert operator == [("pause", "ACCEPTED", who), ("resume", "ACCEPTED", who),
                        ("target", "ACCEPTED", who), ("target", "DENIED", who),
                        ("abort", "ACCEPTED", who)]
    pause = next(r for r in records if r["event"] == "pause")
    resume = next(r for r in records if r["event"] == "resume")
    assert pause["state"] == resume["state"] == state and resume["paused"] >= 3.5
    assert not [r for r in records if r["event"] == "transition" and pause["t"] < r["t"] < resume["t"]]
    summary = records[-1]
    assert summary["outcome"] in ("aborted", "success")  # success only if the target was found first
    assert summary["safe_stop"]["disarm"] == "disarmed"
    assert summary["time_paused"] >= 3.5
    assert "disarmed" in sim.stdout.read()
