"""The operator in the loop: commands from the ground station, live status back.

A field crew runs a mission from a topside laptop with QGroundControl or
MAVProxy open. With ``diverid run --operator URL`` the runtime is on that
MAVLink network as the vehicle's **onboard computer**: system id
``--operator-system`` (the vehicle's, 1 by default), component
MAV_COMP_ID_ONBOARD_COMPUTER (191), heartbeat at 1 Hz as
MAV_TYPE_ONBOARD_CONTROLLER. It takes these COMMAND_LONGs (addressed to it,
or to every component of its system) and answers each with a COMMAND_ACK:

==================================  ==========  ===========================================
command                             param1      does
==================================  ==========  ===========================================
MAV_CMD_DO_PAUSE_CONTINUE (193)     0           pause: hold station, state timers frozen
MAV_CMD_DO_PAUSE_CONTINUE (193)     1           resume where it was
MAV_CMD_DO_FLIGHTTERMINATION (185)  1           abort: neutral, disarm, conclusion
MAV_CMD_USER_1 (31010)              n           set the target: the n-th of the mission's
                                                labels (1-based, announced by STATUSTEXT
                                                at the start), 0 for a random one
MAV_CMD_USER_2 (31011)              —           skip this diver: mark the diver being
                                                dealt with checked and move on
==================================  ==========  ===========================================

Results: ACCEPTED; DENIED when the request cannot be met (the mission has
ended, a target number that is no label, resume while not paused);
TEMPORARILY_REJECTED for a skip with no diver to skip right now;
UNSUPPORTED for any other command addressed to component 191 (commands
broadcast to all components that are not ours are left to the others).
Every command is logged as an ``operator`` record naming its sender
(``mavlink SYSID/COMPID``, ``web ADDRESS``) and the result.

Status goes back on the same link: a STATUSTEXT (``diverid: ...``) on every
transition, identification (diver, identity, confidence, novelty, target or
not), target change, pause, resume, abort, conclusion and operator command;
NAMED_VALUE_FLOAT ``drp_dist`` (m) and ``id_conf`` (the latest decision's
confidence) at :data:`STATUS_RATE_HZ` of mission time.

The same commands come from the web page (:mod:`mission.web`) through
:class:`OperatorDesk`, which runs every command on the engine's thread,
between its ticks, so the log stays written by one thread.
"""

from __future__ import annotations

import math
import queue
import threading
from concurrent.futures import Future
from dataclasses import dataclass

from drivers.mavlink import mavlink, open_connection, read_messages

from .declarations import online_diver_names

#: Mission-Hz of the NAMED_VALUE_FLOAT status values.
STATUS_RATE_HZ = 2.0
#: Heartbeat period of the onboard-computer component (MAVLink: 1 Hz).
HEARTBEAT_PERIOD_S = 1.0
#: Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
COMPONENT_ID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
#: STATUSTEXT prefix, so a ground station's panel tells the mission's lines apart.
PREFIX = "diverid: "

#: MAVLink command → operator command (see the module docstring).
MAV_COMMANDS = {
    mavlink.MAV_CMD_DO_PAUSE_CONTINUE: "pause/resume",
    mavlink.MAV_CMD_DO_FLIGHTTERMINATION: "abort",
    mavlink.MAV_CMD_USER_1: "target",
    mavlink.MAV_CMD_USER_2: "skip",
}
COMMANDS = ("pause", "resume", "abort", "target", "skip")


@dataclass(frozen=True)
class Reply:
    """What a command got: a MAV_RESULT and a sentence."""

    result: int
    text: str

    @property
    def accepted(self) -> bool:
        return self.result == mavlink.MAV_RESULT_ACCEPTED

    @property
    def result_name(self) -> str:
        return mavlink.enums["MAV_RESULT"][self.result].name.removeprefix("MAV_RESULT_")


class OperatorDesk:
    """Carries out operator commands on a running :class:`mission.engine.Engine`.

    :meth:`execute` runs on the engine's thread (from ``on_tick``);
    :meth:`submit` may be called from any thread and is carried out at the
    next :meth:`service`.
    """

    def __init__(self, engine):
        self.engine = engine
        self._pending: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()

    def labels(self) -> list[str]:
        """The targets an operator may choose, in the order USER_1 numbers them."""
        ctx = self.engine.ctx
        if ctx.models is not None:
            return sorted(ctx.models.labels)
        return online_diver_names(ctx.params.divers)

    def submit(self, command: str, value=None, sender: str = "api") -> Future:
        """Queue a command from another thread; the future gets its :class:`Reply`."""
        future: Future = Future()
        self._pending.put((command, value, sender, future))
        return future

    def service(self) -> None:
        """Carry out the queued commands (engine thread)."""
        while True:
            try:
                command, value, sender, future = self._pending.get_nowait()
            except queue.Empty:
                return
            try:
                future.set_result(self.execute(command, value, sender))
            except Exception as exc:  # noqa: BLE001 - a bad request never stops the mission
                future.set_exception(exc)

    def execute(self, command: str, value, sender: str) -> Reply:
        """Carry out one command now (engine thread) and log it as an ``operator`` record."""
        return self.record(command, value, sender, self._execute(command, value, sender))

    def refuse(self, command: str, value, sender: str, result: int, text: str) -> Reply:
        """Log a command refused before it reached the mission (bad parameters)."""
        return self.record(command, value, sender, Reply(result, text))

    def record(self, command: str, value, sender: str, reply: Reply) -> Reply:
        engine = self.engine
        engine.log.record("operator", engine.ctx.elapsed, command=command, value=value,
                          sender=sender, result=reply.result_name, message=reply.text,
                          state=engine.state)
        return reply

    def _execute(self, command: str, value, sender: str) -> Reply:
        engine, ok = self.engine, mavlink.MAV_RESULT_ACCEPTED
        denied = mavlink.MAV_RESULT_DENIED
        if engine.finished:
            return Reply(denied, "the mission has ended")
        who = f"operator ({sender})"
        if command == "pause":
            if engine.paused:
                return Reply(ok, "already paused")
            engine.pause(who)
            return Reply(ok, f"pausing in {engine.state}")
        if command == "resume":
            if not engine.paused:
                return Reply(denied, "not paused")
            engine.resume()
            return Reply(ok, f"resuming {engine.state}")
        if command == "abort":
            engine.abort(who)
            return Reply(ok, "aborting: neutral, disarm, conclusion")
        if command == "target":
            label = self._label(value)
            if label is None:
                labels = self.labels()
                return Reply(denied, f"no target {value!r}: expected 0 (random) or 1..{len(labels)} "
                                     f"({', '.join(labels)}), or one of those labels")
            try:
                engine.set_target(label)
            except ValueError as exc:
                return Reply(denied, str(exc))
            return Reply(ok, f"target {label}")
        if command == "skip":
            why = engine.skip_diver(f"skipped by the {who}")
            if why is not None:
                return Reply(mavlink.MAV_RESULT_TEMPORARILY_REJECTED, why)
            return Reply(ok, f"skipping the diver in {engine.state}")
        return Reply(mavlink.MAV_RESULT_UNSUPPORTED, f"unknown command {command!r}")

    def _label(self, value) -> str | None:
        labels = self.labels()
        if isinstance(value, str) and not value.strip().lstrip("-").isdigit():
            value = value.strip()
            return value if value in labels or value == "random" else None
        try:
            number = float(value)
        except (TypeError, ValueError):
            return None
        if not math.isfinite(number) or number != int(number):
            return None
        number = int(number)
        if number == 0:
            return "random"
        return labels[number - 1] if 1 <= number <= len(labels) else None


def _ascii(text: str) -> str:
    return text.replace("→", "->").encode("ascii", "replace").decode("ascii")


def status_text(record: dict) -> tuple[int, str] | None:
    """``(severity, text)`` of the STATUSTEXT a log record gives, or None."""
    event = record.get("event")
    sev = mavlink
    if event == "transition":
        distance = record.get("distance")
        at = f" {distance:.1f}m" if distance is not None else ""
        return sev.MAV_SEVERITY_INFO, f"{record['from']}>{record['to']} {record['outcome']}{at}"
    if event == "identity":
        conf, nov = record.get("confidence"), record.get("novelty")
        text = (f"{record.get('diver')} is {record.get('label') or 'unknown'}"
                f" conf {conf:.2f}" if conf is not None else f"{record.get('diver')} unknown")
        if nov is not None:
            text += f" nov {nov:.2f}"
        text += " TARGET" if record.get("is_target") else f" (target {record.get('target')})"
        return sev.MAV_SEVERITY_NOTICE, text
    if event == "target":
        return sev.MAV_SEVERITY_NOTICE, f"target {record.get('target')} ({record.get('source')})"
    if event == "pause":
        return sev.MAV_SEVERITY_WARNING, f"paused in {record.get('state')} ({record.get('reason')})"
    if event == "resume":
        return (sev.MAV_SEVERITY_NOTICE,
                f"resumed {record.get('state')} after {record.get('paused', 0):.1f}s")
    if event == "abort":
        return sev.MAV_SEVERITY_WARNING, (f"ABORT in {record.get('state')}: {record.get('reason')};"
                                          f" disarm {record.get('disarm')}")
    if event == "conclusion":
        return sev.MAV_SEVERITY_NOTICE, (f"CONCLUSION {record.get('outcome')}: "
                                         f"{record.get('reason')}")
    if event == "operator":
        return sev.MAV_SEVERITY_INFO, (f"{record.get('command')} from {record.get('sender')}: "
                                       f"{record.get('result')} ({record.get('message')})")
    if event == "start":
        return sev.MAV_SEVERITY_INFO, (f"mission {record.get('mission')} started in "
                                       f"{record.get('initial')}")
    return None


class OperatorLink:
    """The mission's onboard-computer component on a MAVLink link (module docstring).

    Args:
        url: pymavlink connection string to the ground station, e.g.
            ``udpout:192.168.2.1:14551`` or ``udpin:0.0.0.0:14551``.
        desk: carries out the commands.
        clock: the mission's clock (heartbeat and status rates, ``time_boot_ms``).
        system_id: the vehicle's system id (the onboard computer is part of it).

    Raises:
        ValueError: the connection cannot be opened.
    """

    def __init__(self, url: str, desk: OperatorDesk, clock, *, system_id: int = 1):
        self.url = url
        self.desk = desk
        self.clock = clock
        self.system_id = system_id
        self.conn = open_connection(url, source_system=system_id, source_component=COMPONENT_ID)
        self._next_heartbeat = -math.inf
        self._next_status = 0.0
        self._statustext_id = 0
        self.commands_received = 0

    # -- from the engine's thread
    def on_record(self, record: dict) -> None:
        """A log listener: the STATUSTEXT of each record that gives one."""
        status = status_text(record)
        if status is not None:
            self.send_text(*status)

    def on_tick(self, ctx) -> None:
        """After each tick: heartbeat, commands, status values."""
        now = self.clock.now()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
            self._send(self.conn.mav.heartbeat_encode(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                mavlink.MAV_STATE_ACTIVE))
        self.poll()
        if ctx.elapsed + 1e-9 >= self._next_status:
            self._next_status = ctx.elapsed + 1.0 / STATUS_RATE_HZ
            ms = int(ctx.elapsed * 1000) & 0xFFFFFFFF
            drp = ctx.drp
            if drp is not None and math.isfinite(drp.distance):
                self._send(self.conn.mav.named_value_float_encode(ms, b"drp_dist", drp.distance))
            decision = ctx.decisions[-1] if ctx.decisions else None
            if decision is not None and math.isfinite(decision.confidence):
                self._send(self.conn.mav.named_value_float_encode(ms, b"id_conf",
                                                                  decision.confidence))

    def announce_targets(self) -> None:
        labels = self.desk.labels()
        self.send_text(mavlink.MAV_SEVERITY_INFO, "targets (USER_1 n): 0=random " + " ".join(
            f"{i}={label}" for i, label in enumerate(labels, 1)))

    def poll(self) -> int:
        """Read what arrived and answer the commands addressed to us; returns how many."""
        handled = 0
        for msg in read_messages(self.conn):
            if msg.get_type() != "COMMAND_LONG":
                continue
            if msg.target_system not in (0, self.system_id) or \
                    msg.target_component not in (0, COMPONENT_ID):
                continue
            sender = (msg.get_srcSystem(), msg.get_srcComponent())
            reply = self._command(msg, sender)
            if reply is None:
                continue
            handled += 1
            self.commands_received += 1
            self._send(self.conn.mav.command_ack_encode(
                msg.command, reply.result, 0, 0, sender[0], sender[1]))
        return handled

    def send_text(self, severity: int, text: str) -> None:
        """STATUSTEXT, in 50-character chunks (MAVLink 2 ``id`` / ``chunk_seq``) when longer."""
        text = _ascii(PREFIX + text)
        if len(text) <= 50:  # one message (id 0: complete as it is)
            self._send(self.conn.mav.statustext_encode(severity, text.encode(), 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [text[i:i + 50] for i in range(0, len(text), 50)]
        if len(chunks[-1]) == 50:
            chunks.append("")  # a full last chunk would leave the receiver waiting for more
        for seq, chunk in enumerate(chunks):
            self._send(self.conn.mav.statustext_encode(severity, chunk.encode(),
                                                       self._statustext_id, seq))

    def close(self) -> None:
        self.conn.close()

    # -- internals
    def _command(self, msg, sender: tuple[int, int]) -> Reply | None:
        who = f"mavlink {sender[0]}/{sender[1]}"
        kind = MAV_COMMANDS.get(msg.command)
        denied = mavlink.MAV_RESULT_DENIED
        if kind is None:
            if msg.target_component == COMPONENT_ID:  # ours and unknown: say so
                entry = mavlink.enums["MAV_CMD"].get(msg.command)
                return self.desk.refuse(entry.name if entry else str(msg.command), None, who,
                                        mavlink.MAV_RESULT_UNSUPPORTED, "not an operator command")
            return None  # broadcast: another component's business
        if kind == "pause/resume":
            if msg.param1 not in (0.0, 1.0):
                return self.desk.refuse("pause", msg.param1, who, denied,
                                        "param1 must be 0 (pause) or 1 (continue)")
            return self.desk.execute("resume" if msg.param1 == 1.0 else "pause", None, who)
        if kind == "abort":
            if not msg.param1 > 0.5:
                return self.desk.refuse("abort", msg.param1, who, denied, "param1 must be 1 to abort")
            return self.desk.execute("abort", None, who)
        if kind == "target":
            return self.desk.execute("target", msg.param1, who)
        return self.desk.execute("skip", None, who)

    def _send(self, msg) -> None:
        if getattr(self.conn, "udp_server", False) and not self.conn.clients:
            return  # listening and nobody has spoken yet: no one to send to
        try:
            self.conn.mav.send(msg)
        except OSError:
            pass  # a ground station that went away must not stop the mission
