"""The simulated ArduSub refuses packets carrying NaN or ±inf floats (issue 12).

One bare pymavlink ground station on 127.0.0.1 sends exactly the hostile packet;
the simulator in lock-step must answer as ArduSub does (COMMAND_ACK DENIED for a
command, silence for PARAM_SET), keep running, and keep the vehicle still.
"""

from __future__ import annotations

import math

import pytest

from drivers.clock import SimClock
from drivers.mavlink import mavlink, open_connection
from drivers.sim.autopilot import AutopilotParams, SimulatedAutopilot
from drivers.sim.dynamics import VehicleState
from drivers.sim.lockstep import Lockstep

DT = 0.05
NAN, INF = math.nan, math.inf


class Gcs:
    """A ground station on udpin, shaped for :class:`Lockstep`."""

    def __init__(self, clock: SimClock):
        self.clock, self.gcs_system_id, self.pump = clock, 255, None
        self.conn = open_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
        self.mav = self.conn.mav
        self.received_from: dict[int, int] = {}
        self.messages: list = []

    local_port = property(lambda self: self.conn.port.getsockname()[1])
    fileno = property(lambda self: self.conn.fd)
    packets_sent = property(lambda self: self.mav.total_packets_sent)

    def receive(self) -> int:
        count = 0
        while (msg := self.conn.recv_msg()) is not None:
            count += 1
            self.received_from[msg.get_srcSystem()] = self.received_from.get(msg.get_srcSystem(), 0) + 1
            self.messages.append(msg)
        return count

    def of_type(self, mtype: str) -> list:
        return [m for m in self.messages if m.get_type() == mtype]


@pytest.fixture
def bench():
    clock = SimClock()
    gcs = Gcs(clock)
    events: list[str] = []
    autopilot = SimulatedAutopilot(f"udpout:127.0.0.1:{gcs.local_port}", clock=clock,
                                   initial_state=VehicleState(z=2.0), on_event=events.append)
    ls = Lockstep(clock, autopilot, gcs, dt=DT)
    ls.tick()
    yield ls, autopilot, gcs, events
    gcs.conn.close()
    autopilot.close()


def command(gcs: Gcs, cmd: int, *params: float) -> None:
    params = tuple(params) + (0.0,) * (7 - len(params))
    gcs.mav.command_long_send(1, 1, cmd, 0, *params)


def acks(gcs: Gcs, cmd: int) -> list[int]:
    return [m.result for m in gcs.of_type("COMMAND_ACK") if m.command == cmd]


def fly(ls: Lockstep, gcs: Gcs, seconds: float) -> None:
    """Neutral sticks and a GCS heartbeat every tick."""
    for _ in range(round(seconds / DT)):
        gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        ls.tick()


@pytest.mark.parametrize("params", [(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, NAN),
                                    (NAN, 2), (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2, INF)])
def test_do_set_mode_with_a_non_finite_param_is_denied(bench, params):
    ls, autopilot, gcs, events = bench
    command(gcs, mavlink.MAV_CMD_DO_SET_MODE, *params)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_DO_SET_MODE) == [mavlink.MAV_RESULT_DENIED]
    assert autopilot.mode == "MANUAL"
    assert any("refused COMMAND_LONG from system 255 with non-finite" in e for e in events)


@pytest.mark.parametrize("params", [(mavlink.MAVLINK_MSG_ID_ATTITUDE, NAN),
                                    (mavlink.MAVLINK_MSG_ID_ATTITUDE, -INF),
                                    (NAN, 100000)])
def test_set_message_interval_with_a_non_finite_param_is_denied(bench, params):
    ls, autopilot, gcs, _ = bench
    before = dict(autopilot._streams)
    command(gcs, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, *params)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) == [mavlink.MAV_RESULT_DENIED]
    assert {k: v[0] for k, v in autopilot._streams.items()} == {k: v[0] for k, v in before.items()}


def test_get_message_interval_with_a_non_finite_param_is_denied(bench):
    ls, _, gcs, _ = bench
    command(gcs, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, INF)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL) == [mavlink.MAV_RESULT_DENIED]
    assert gcs.of_type("MESSAGE_INTERVAL") == []


def test_request_message_with_a_non_finite_param_is_denied(bench):
    ls, _, gcs, _ = bench
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, NAN)
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0,
            NAN)  # even an unused param: the packet is not acted on
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE) == [mavlink.MAV_RESULT_DENIED] * 2
    assert gcs.of_type("AUTOPILOT_VERSION") == []
    # The simulator is still there: a well-formed request right after is served.
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ls.tick()
    assert acks(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)[-1] == mavlink.MAV_RESULT_ACCEPTED
    assert len(gcs.of_type("AUTOPILOT_VERSION")) == 1


@pytest.mark.parametrize("value", [NAN, INF, -INF])
def test_param_set_to_a_non_finite_value_is_dropped_and_neutral_sticks_stay_still(bench, value):
    ls, autopilot, gcs, events = bench
    gcs.mav.param_set_send(1, 1, b"JS_GAIN_DEFAULT", value, mavlink.MAV_PARAM_TYPE_REAL32)
    ls.tick()
    assert autopilot.params.js_gain == AutopilotParams().js_gain
    assert gcs.of_type("PARAM_VALUE") == []  # ArduPilot's handle_param_set returns without a reply
    assert any("ignored PARAM_SET" in e for e in events)
    command(gcs, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2)  # ALT_HOLD
    command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    fly(ls, gcs, 0.1)
    assert autopilot.armed and autopilot.mode == "ALT_HOLD"
    start = (autopilot.state.x, autopilot.state.y, autopilot.state.z)
    fly(ls, gcs, 4.0)
    moved = math.dist(start, (autopilot.state.x, autopilot.state.y, autopilot.state.z))
    assert moved < 0.01 and autopilot.thrust_demand.surge == 0.0
