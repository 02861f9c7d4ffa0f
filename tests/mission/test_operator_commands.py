"""Operator commands over MAVLink to a running mission (the scripted world, simulated clock).

A ground station (pymavlink on 127.0.0.1, system 255 / component 190, as
QGroundControl) talks to the mission's onboard-computer component (1/191)
while the engine runs: each command is sent from the engine's tick hook at
a chosen moment, and the test waits until the datagram has arrived before
letting the mission go on, so the run stays a function of its inputs.
"""

from __future__ import annotations

import argparse
import os
import socket
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from mission.engine import Engine  # noqa: E402
from mission.live import LiveOutputs  # noqa: E402
from mission.log import MissionLog  # noqa: E402
from mission.operator import COMPONENT_ID, status_text  # noqa: E402
from mission.spec import load_mission  # noqa: E402
from mission.wiring import build_parts  # noqa: E402

MISSIONS = __import__("pathlib").Path(__file__).resolve().parents[2] / "mission" / "missions"
OFFLINE = MISSIONS / "offline_scripted.yaml"
ONLINE = MISSIONS / "online_scripted.yaml"

mav = mavutil.mavlink


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class GroundStation:
    """A pymavlink ground station listening where the mission sends."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190, dialect="ardupilotmega")
        self.received: list = []

    def drain(self, timeout: float = 0.0) -> list:
        deadline = time.monotonic() + timeout
        new = []
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is not None:
                if msg.get_type() != "BAD_DATA":
                    new.append(msg)
                continue
            if time.monotonic() >= deadline:
                break
            time.sleep(0.005)
        self.received.extend(new)
        return new

    def wait_for_peer(self) -> None:
        deadline = time.monotonic() + 10
        while not self.received and time.monotonic() < deadline:
            self.drain(0.05)
        assert self.received, "the mission's onboard computer never spoke"

    def command(self, command: int, *params: float, component: int = COMPONENT_ID) -> None:
        params = tuple(params) + (0.0,) * (7 - len(params))
        self.conn.mav.command_long_send(1, component, command, 0, *params)
        time.sleep(0.05)  # the datagram is in the mission's socket before its next tick

    def acks(self) -> list[tuple[int, int]]:
        return [(m.command, m.result) for m in self.received if m.get_type() == "COMMAND_ACK"]

    def texts(self) -> list[str]:
        """The STATUSTEXTs, chunks joined as a ground station joins them (by ``id``)."""
        texts, open_ids = [], {}
        for m in self.received:
            if m.get_type() != "STATUSTEXT":
                continue
            if m.id == 0:
                texts.append(m.text)
            elif m.chunk_seq == 0:
                open_ids[m.id] = len(texts)
                texts.append(m.text)
            else:
                texts[open_ids[m.id]] += m.text
        return texts

    def close(self) -> None:
        self.conn.close()


def run_with_operator(tmp_path, mission, overrides, script):
    """Run a mission with ``--operator`` pointing at a ground station; ``script(gs, ctx, engine)``
    is called after each tick."""
    port = free_udp_port()
    gs = GroundStation(port)
    spec = load_mission(mission, overrides)
    parts = build_parts(spec)
    log_path = tmp_path / "mission.jsonl"
    args = argparse.Namespace(mcap=None, foxglove=None, operator=f"udpout:127.0.0.1:{port}",
                              operator_system=1, web=None)
    live = LiveOutputs(args, spec, log_path)
    holder = {}

    def on_tick(ctx):
        live.on_tick(ctx)
        gs.drain()
        script(gs, ctx, holder["engine"])

    engine = holder["engine"] = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                                       clock=parts.clock, models=parts.models,
                                       trainer=parts.trainer, log=MissionLog(log_path),
                                       on_tick=on_tick)
    live.attach(engine, parts.clock)
    try:
        result = engine.run()
    finally:
        parts.close()
        live.close()
    gs.drain(0.2)
    gs.close()
    return engine, result, gs


def test_pause_resume_target_skip_and_abort_over_mavlink(tmp_path):
    plan = {"paused_at": None, "step": 0}

    def script(gs, ctx, engine):
        step = plan["step"]
        if step == 0 and ctx.state == "APPROACH":
            gs.wait_for_peer()
            gs.command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)
            plan["step"], plan["paused_at"] = 1, ctx.elapsed
        elif step == 1 and ctx.elapsed >= plan["paused_at"] + 5.0:
            assert engine.paused and ctx.state == "APPROACH"
            gs.command(mav.MAV_CMD_DO_PAUSE_CONTINUE, 1)
            plan["step"] = 2
        elif step == 2 and not engine.paused:
            gs.command(mav.MAV_CMD_USER_1, 1)      # the first label: diver_A
            gs.command(mav.MAV_CMD_USER_1, 99)     # no such label
            plan["step"] = 3
        elif step == 3 and ctx.state == "APPROACH" and ctx.target == "diver_A":
            gs.command(mav.MAV_CMD_USER_2)         # skip this diver
            plan["step"] = 4
        elif step == 4 and ctx.state == "SEARCH":
            gs.command(mav.MAV_CMD_DO_SET_MODE, 1, 2)  # not ours: UNSUPPORTED
            gs.command(mav.MAV_CMD_DO_FLIGHTTERMINATION, 1)
            plan["step"] = 5

    engine, result, gs = run_with_operator(tmp_path, OFFLINE, ["parameters.target=diver_B"], script)
    assert plan["step"] == 5
    assert result.outcome == "aborted" and "operator (mavlink 255/190)" in result.reason
    assert engine.summary()["safe_stop"]["disarm"] == "disarmed"
    records = engine.log.records
    operator = [(r["command"], r["result"], r["sender"]) for r in records if r["event"] == "operator"]
    who = "mavlink 255/190"
    assert operator == [("pause", "ACCEPTED", who), ("resume", "ACCEPTED", who),
                        ("target", "ACCEPTED", who), ("target", "DENIED", who),
                        ("skip", "ACCEPTED", who), ("MAV_CMD_DO_SET_MODE", "UNSUPPORTED", who),
                        ("abort", "ACCEPTED", who)]
    # Held 5 s in APPROACH: the state did not change, and its time did not run.
    pause = next(r for r in records if r["event"] == "pause")
    resume = next(r for r in records if r["event"] == "resume")
    assert pause["state"] == resume["state"] == "APPROACH" and resume["paused"] >= 5.0
    between = [r for r in records if pause["t"] <= r["t"] <= resume["t"] and r["event"] == "transition"]
    assert between == []
    assert next(r for r in records if r["event"] == "target" and r["source"] == "api")["target"] == "diver_A"
    skipped = [r for r in records if r["event"] == "note" and "skipped by the operator" in r["message"]]
    assert len(skipped) == 1
    after_skip = next(r for r in records if r["event"] == "transition" and r["t"] >= skipped[0]["t"])
    assert (after_skip["from"], after_skip["outcome"], after_skip["to"]) == ("APPROACH", "lost", "SEARCH")
    # Every command acknowledged, as the ground station saw it.
    assert gs.acks() == [(mav.MAV_CMD_DO_PAUSE_CONTINUE, mav.MAV_RESULT_ACCEPTED),
                         (mav.MAV_CMD_DO_PAUSE_CONTINUE, mav.MAV_RESULT_ACCEPTED),
                         (mav.MAV_CMD_USER_1, mav.MAV_RESULT_ACCEPTED),
                         (mav.MAV_CMD_USER_1, mav.MAV_RESULT_DENIED),
                         (mav.MAV_CMD_USER_2, mav.MAV_RESULT_ACCEPTED),
                         (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_UNSUPPORTED),
                         (mav.MAV_CMD_DO_FLIGHTTERMINATION, mav.MAV_RESULT_ACCEPTED)]
    assert all(m.target_system == 255 and m.target_component == 190
               for m in gs.received if m.get_type() == "COMMAND_ACK")
    # The onboard computer's identity and heartbeat.
    beats = [m for m in gs.received if m.get_type() == "HEARTBEAT"]
    assert beats and all(m.type == mav.MAV_TYPE_ONBOARD_CONTROLLER for m in beats)
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in gs.received} == {(1, 191)}


def test_status_texts_and_values_show_the_mission(tmp_path):
    engine, result, gs = run_with_operator(tmp_path, ONLINE, ["parameters.target=diver_B"],
                                           lambda gs, ctx, engine: None)
    assert result.success
    texts = gs.texts()
    assert all(t.startswith("diverid: ") or not t for t in texts)
    assert texts[0] == "diverid: mission online-three-divers started in INIT"
    assert any("targets (USER_1 n): 0=random 1=diver_A 2=diver_B 3=diver_C" in t for t in texts)
    transitions = [r for r in engine.log.records if r["event"] == "transition"]
    shown = [t for t in texts if ">" in t and " targets" not in t]
    assert len(shown) == len(transitions)
    assert shown[0].startswith("diverid: INIT>SEARCH ready")
    decision = engine.summary()["decisions"][-1]
    assert any(t.startswith(f"diverid: {decision['diver']} is diver_B conf "
                            f"{decision['confidence']:.2f}") and t.endswith("TARGET") for t in texts)
    conclusion = [t for t in texts if "CONCLUSION" in t]
    assert conclusion and conclusion[-1].startswith("diverid: CONCLUSION success")
    # Long texts arrive in chunks a ground station joins (MAVLink 2 id / chunk_seq).
    chunked = [m for m in gs.received if m.get_type() == "STATUSTEXT" and m.id != 0]
    assert chunked and all(len(m.text) <= 50 for m in chunked)
    values = [(m.name, m.value) for m in gs.received if m.get_type() == "NAMED_VALUE_FLOAT"]
    distances = [v for n, v in values if n == "drp_dist"]
    confidences = [v for n, v in values if n == "id_conf"]
    # Rate-limited: at most STATUS_RATE_HZ (2) of each per mission second.
    duration = result.time
    assert 0.5 * duration <= len(distances) <= 2 * duration + 2
    assert confidences and confidences[-1] == pytest.approx(decision["confidence"], abs=1e-6)
    assert min(distances) == pytest.approx(2.0, abs=0.6)  # APPROACH held 2 m


def test_a_record_without_a_status_text_is_quiet():
    assert status_text({"event": "sample", "t": 1.0}) is None
    assert status_text({"event": "transition", "t": 1.0, "from": "A", "to": "B", "outcome": "x",
                        "distance": None})[1] == "A>B x"
