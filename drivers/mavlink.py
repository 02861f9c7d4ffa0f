"""The vehicle over MAVLink, the way ArduSub expects a ground station to talk.

:class:`MavlinkVehicle` implements :class:`drivers.vehicle.Vehicle` for an
ArduSub vehicle (a BlueROV2-class ROV/AUV or :mod:`drivers.sim`):

* it is a ground station: HEARTBEAT at ``heartbeat_hz`` as MAV_TYPE_GCS /
  MAV_AUTOPILOT_INVALID from ``gcs_system_id`` (ArduSub only accepts
  MANUAL_CONTROL and RC override from its configured GCS system id,
  parameter MAV_GCS_SYSID / SYSID_MYGCS, 255 by default);
* it locks onto the first vehicle heartbeat (or ``vehicle_system_id``),
  arms/disarms with COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM and changes
  mode with MAV_CMD_DO_SET_MODE, confirming both from the vehicle's
  heartbeat (MAV_MODE_FLAG_SAFETY_ARMED, ``custom_mode``), and asks for
  telemetry rates with MAV_CMD_SET_MESSAGE_INTERVAL;
* setpoints go out as MANUAL_CONTROL (ArduSub's joystick message, see
  :func:`setpoint_to_manual_control`) streamed at ``control_rate_hz``, so
  ArduSub's pilot-input failsafe (FS_PILOT_TIMEOUT, 3 s) never fires while
  the mission runs;
* a vehicle silent for ``link_timeout_s`` is a lost link: the driver
  commands neutral at once and :meth:`MavlinkVehicle.update` raises
  :class:`~drivers.vehicle.LinkLostError`;
* every packet goes out through one checked write (:class:`CheckedLink`):
  pymavlink's own ``write`` swallows socket errors and ignores short writes,
  so :meth:`MavlinkVehicle.neutral` could not tell whether the neutral went
  on the wire; here it can, and says so. Nothing non-finite is ever sent: a
  setpoint with a NaN/inf axis is replaced by neutral (and noted), and a
  command with a non-finite float field is refused before it is encoded
  (:func:`non_finite_fields`, the same check the simulator applies to what it
  receives).

Inputs queued behind a stalled autopilot. When the autopilot's process stops
(a frozen SITL, a companion computer stuck in I/O) the kernel keeps accepting
what we send: UDP datagrams wait in the vehicle's receive buffer (~200 KB on
Linux, minutes of MANUAL_CONTROL), TCP data in its receive window and then
in our send buffer. Everything streamed during the stall is replayed, in
order, when it resumes — and a neutral sent when the loss is finally seen
(``link_timeout_s`` later) sits behind seconds of old demands. A vehicle that
works through that backlog at its own pace (bytes per loop, a baud-limited
radio or serial link) flies the old demand for about as long as the stall
lasted; this is what was measured against ArduSub SITL (3 s stall → the old
forward command ran 3 s more). Datagrams already in the vehicle's buffer
cannot be recalled, so the driver stops feeding the queue instead: once the
vehicle has been quiet (no packet at all) for ``input_timeout_s`` (0.5 s by
default, well under ``link_timeout_s``), only neutral is streamed until it is
heard again. What a stall can leave queued is then at most
``input_timeout_s`` of the old demand followed by neutral — the vehicle ends
the backlog stopped. On link loss what our side still holds is discarded
(a serial port's output buffer is flushed) before the neutral is written.

Depth has one source, GLOBAL_POSITION_INT ``relative_alt`` (mm, up): it is
ArduSub's ``Sub::get_alt_rel()``, the EKF's vertical position relative to
home (the barometer when the EKF has none), the estimate its depth hold
controls. VFR_HUD ``alt`` is ``Sub::get_alt_msl()``: above mean sea level,
so it includes the EKF origin's altitude and reads 0 until an origin exists;
on ArduSub SITL the two differ by ~9 cm, and writing both made the logged
depth swing. VFR_HUD is neither requested nor read for depth.

All timing comes from the injected clock. :meth:`update` never blocks; the
blocking helpers (:meth:`connect`, :meth:`arm`, :meth:`disarm`,
:meth:`set_mode`) wait by calling ``pump`` when one is given (the lock-step
helper :class:`drivers.sim.lockstep.Lockstep` passes one that steps the
simulator and the shared :class:`~drivers.clock.SimClock`), otherwise by
``clock.sleep_until`` in short steps (real time). On a SimClock without a
pump nothing answers, so the waits time out at once instead of hanging.
"""

from __future__ import annotations

import logging
import math
import os
import select
import socket
import time
from collections.abc import Callable, Mapping

from .clock import Clock
from .vehicle import NEUTRAL, LinkLostError, Setpoint, Telemetry

# MAVLink 2 framing: pymavlink picks the wire protocol from this variable
# when a dialect is loaded, so set it before mavutil is imported.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

from .signing import sign_connection  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from .ardusub import ARDUSUB_MODE_NAMES, ARDUSUB_MODES  # noqa: E402,F401 (re-exported)

#: Telemetry the driver asks for on connect (Hz; 0 or less disables a stream).
DEFAULT_TELEMETRY_RATES_HZ: dict[str, float] = {
    "ATTITUDE": 20.0,
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 10.0,  # depth (relative_alt), see the module docstring
    "SYS_STATUS": 1.0,
}

#: Where each :class:`~drivers.vehicle.Telemetry` quantity comes from (one message each).
TELEMETRY_SOURCES: dict[str, str] = {
    "roll": "ATTITUDE", "pitch": "ATTITUDE", "yaw": "ATTITUDE",
    "depth": "GLOBAL_POSITION_INT",
    "position": "LOCAL_POSITION_NED", "velocity": "LOCAL_POSITION_NED",
    "armed": "HEARTBEAT", "mode": "HEARTBEAT", "heartbeat": "HEARTBEAT",
    "statustext": "STATUSTEXT",
    "battery_voltage": "SYS_STATUS", "battery_remaining": "SYS_STATUS",
    "leak": "STATUSTEXT",
}
#: SYS_STATUS's "not known" values.
_UNKNOWN_VOLTAGE_MV = 0xFFFF
#: ArduSub's leak detector announces itself in a STATUSTEXT ("Leak Detected").
_LEAK_TEXT = "leak detected"

_log = logging.getLogger(__name__)

MAV_COMP_ID_MISSIONPLANNER = 190
_TIME_TOLERANCE_S = 1e-6  # float slack when comparing clock times on a grid
_REAL_TIME_POLL_S = 0.01
_EARLY_SLACK = 0.2


class CommandError(RuntimeError):
    """The vehicle refused a command or did not confirm it in time."""


def non_finite_fields(msg) -> list[str]:
    """Names of ``msg``'s float fields holding NaN or ±inf (array fields by element).

    The one check of floats at the MAVLink boundary: the driver applies it to
    what it sends, the simulator to what it receives.
    """
    fields = _FLOAT_FIELDS.get(msg.get_msgId())
    if fields is None:
        fields = _FLOAT_FIELDS[msg.get_msgId()] = tuple(
            name for name, ftype in zip(msg.get_fieldnames(), getattr(msg, "fieldtypes", ()))
            if ftype in ("float", "double"))
    bad = []
    for name in fields:
        value = getattr(msg, name, None)
        if isinstance(value, (list, tuple)):
            bad.extend(f"{name}[{i}]" for i, v in enumerate(value)
                       if isinstance(v, float) and not math.isfinite(v))
        elif isinstance(value, float) and not math.isfinite(value):
            bad.append(name)
    return bad


_FLOAT_FIELDS: dict[int, tuple[str, ...]] = {}


class CheckedLink:
    """What pymavlink's encoder writes to (``conn.mav.file``): each packet is
    written whole or reported as not sent.

    pymavlink's ``mavudp.write`` / ``mavtcp.write`` swallow socket errors and
    ignore short writes; this writes the bytes itself (``sendto`` to each
    peer of a UDP link, ``send`` until done on TCP, the device's ``write``
    otherwise) and records the outcome in :attr:`last_ok` / :attr:`last_error`.

    Attributes:
        written: packets written whole.
        failed: packets that did not go out whole.
    """

    _TCP_FINISH_S = 0.2  # a short write on TCP is finished within this (the frame must stay whole)

    def __init__(self, conn):
        self.conn = conn
        self.last_ok = True
        self.last_error: str | None = None
        self.written = 0
        self.failed = 0

    def write(self, buf) -> None:
        try:
            error = self._write(bytes(buf))
        except OSError as exc:
            error = f"{type(exc).__name__}: {exc}"
        self.last_ok, self.last_error = error is None, error
        if error is None:
            self.written += 1
        else:
            self.failed += 1

    def _write(self, buf: bytes) -> str | None:
        conn = self.conn
        if isinstance(conn, mavutil.mavudp):
            if conn.udp_server:
                peers = list(conn.clients)
                if not peers:
                    return "no peer yet (listening UDP link)"
            else:
                if conn.destination_addr[0] != conn.resolved_destination_addr:
                    conn.resolved_destination_addr = conn.destination_addr[0]
                    conn.destination_addr = (socket.gethostbyname(conn.destination_addr[0]),
                                             conn.destination_addr[1])
                peers = [conn.destination_addr]
            for peer in peers:
                sent = conn.port.sendto(buf, peer)
                if sent != len(buf):
                    return f"short UDP write to {peer[0]}:{peer[1]} ({sent} of {len(buf)} bytes)"
            return None
        if isinstance(conn, mavutil.mavtcp):
            if conn.port is None:
                return "TCP link closed"
            view, deadline = memoryview(buf), time.monotonic() + self._TCP_FINISH_S
            while view:
                try:
                    view = view[conn.port.send(view):]
                except BlockingIOError:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0 or not select.select([], [conn.port], [], remaining)[1]:
                        return f"TCP send buffer full ({len(view)} of {len(buf)} bytes not sent)"
            return None
        result = conn.write(buf)  # serial and other devices report the bytes written
        if isinstance(result, int) and result != len(buf):
            return f"device write failed ({result} of {len(buf)} bytes)"
        return None

    def discard_output(self) -> None:
        """Drop what the link still holds unsent (a serial port's output buffer)."""
        port = getattr(self.conn, "port", None)
        reset = getattr(port, "reset_output_buffer", None)
        if callable(reset):
            try:
                reset()
            except (OSError, ValueError):
                pass


def open_connection(url: str, *, source_system: int, source_component: int):
    """Open a pymavlink connection speaking MAVLink 2 (ardupilotmega dialect).

    Args:
        url: a pymavlink connection string: ``udpin:HOST:PORT`` (listen),
            ``udpout:HOST:PORT`` (send to), ``tcp:HOST:PORT``,
            ``tcpin:HOST:PORT`` or a serial device such as ``/dev/ttyACM0``
            (optionally ``,BAUD``; needs pyserial).
        source_system: our MAVLink system id.
        source_component: our MAVLink component id.

    Raises:
        ValueError: the connection string cannot be opened.
    """
    os.environ["MAVLINK20"] = "1"
    device, baud = url, 115200
    if "," in url and not url.startswith(("udp", "tcp")):
        device, _, baud_text = url.partition(",")
        try:
            baud = int(baud_text)
        except ValueError:
            raise ValueError(f"MAVLink connection {url!r}: baud rate {baud_text!r} is not an integer") from None
    try:
        conn = mavutil.mavlink_connection(device, baud=baud, source_system=source_system,
                                          source_component=source_component, dialect="ardupilotmega")
    except ImportError as exc:
        raise ValueError(f"MAVLink connection {url!r}: serial links need pyserial ({exc})") from None
    except Exception as exc:  # pymavlink raises plain OSError/ValueError/SerialException
        raise ValueError(
            f"MAVLink connection {url!r} cannot be opened ({exc}); expected udpin:HOST:PORT, "
            "udpout:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT or a serial device") from None
    if conn.WIRE_PROTOCOL_VERSION != "2.0":  # guarded by MAVLINK20 above
        raise RuntimeError("pymavlink did not load the MAVLink 2 dialect")
    return conn


def read_messages(conn) -> list:
    """Every complete MAVLink message already received on ``conn``; never blocks.

    Reads raw bytes and parses them straight into messages, skipping
    mavutil's per-message bookkeeping (which this package does not use) and
    malformed data.
    """
    messages = []
    mav = conn.mav
    while True:
        data = conn.recv(65535)
        if not data:
            return messages
        parsed = mav.parse_buffer(data)
        if parsed:
            messages.extend(m for m in parsed if m.get_type() != "BAD_DATA")


def setpoint_to_manual_control(setpoint: Setpoint) -> tuple[int, int, int, int]:
    """Map a normalised setpoint to MANUAL_CONTROL ``(x, y, z, r)``.

    ArduSub reads ``x`` as forward, ``y`` as right (lateral), ``r`` as yaw
    clockwise, each in [-1000, 1000], and ``z`` as throttle in [0, 1000]
    with 500 neutral and up above 500 (ArduSub/joystick.cpp,
    ``transform_manual_control_to_rc_override``).
    """
    sp = setpoint.clipped()
    return (round(sp.surge * 1000), round(sp.sway * 1000),
            round(500 + sp.heave * 500), round(sp.yaw * 1000))


def _is_vehicle_heartbeat(msg) -> bool:
    return (msg.type not in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)
            and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID)


def _result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT {result}"


class MavlinkVehicle:
    """An ArduSub vehicle over MAVLink (see the module docstring).

    Args:
        url: pymavlink connection string, e.g. ``udpin:0.0.0.0:14550`` (a
            BlueROV2's topside port) or ``udpout:192.168.2.2:14550``.
        clock: the injected clock (real or simulated).
        gcs_system_id: our system id; must equal the vehicle's MAV_GCS_SYSID.
        gcs_component_id: our component id (190, MAV_COMP_ID_MISSIONPLANNER).
        control_rate_hz: MANUAL_CONTROL stream rate.
        link_timeout_s: vehicle silence (no heartbeat) that counts as a lost link.
        input_timeout_s: vehicle silence (no packet at all) after which only
            neutral is streamed until it is heard again, so a stalled
            autopilot never has more than this much of an old demand queued
            (see the module docstring); at most ``link_timeout_s``.
        heartbeat_hz: our GCS heartbeat rate.
        telemetry_rates_hz: message name → rate requested on connect
            (defaults to :data:`DEFAULT_TELEMETRY_RATES_HZ`).
        stop_default_streams: on connect, first ask the vehicle to stop
            every stream it sends on this link unasked (REQUEST_DATA_STREAM
            MAV_DATA_STREAM_ALL, stop; ArduSub's SRx_ defaults are ~30
            message types), so only ``telemetry_rates_hz`` arrives. Off by
            default: on a BlueROV2 the autopilot's link may be shared with
            QGroundControl through a router; the in-process simulator
            (:meth:`drivers.sim.lockstep.Lockstep.on_loopback`) turns it on.
        vehicle_system_id: only talk to this system (default: the first
            vehicle heard).
        command_retry_s: resend interval of unconfirmed arm/mode commands.
        pump: called to make progress while a blocking helper waits (see
            the module docstring); may also be assigned later.
        statustext_history: STATUSTEXT lines kept in the telemetry.
        signing_key: MAVLink 2 signing (:mod:`drivers.signing`): the vehicle's
            32-byte key (bytes, 64 hex digits or a key file's path). With one,
            every packet sent is signed and only packets signed with it are
            read (RADIO_STATUS / RADIO excepted, as ArduPilot does); the rest
            are dropped and counted in :attr:`signing_rejected`. None: no
            signing (a vehicle that signs is still heard: pymavlink reads
            signed packets without checking them).
    """

    def __init__(self, url: str, *, clock: Clock, gcs_system_id: int = 255,
                 gcs_component_id: int = MAV_COMP_ID_MISSIONPLANNER, control_rate_hz: float = 20.0,
                 link_timeout_s: float = 3.0, input_timeout_s: float = 0.5, heartbeat_hz: float = 1.0,
                 telemetry_rates_hz: Mapping[str, float] | None = None,
                 vehicle_system_id: int | None = None, command_retry_s: float = 1.0,
                 pump: Callable[[], object] | None = None, statustext_history: int = 100,
                 stop_default_streams: bool = False, signing_key: bytes | str | None = None):
        for name, value in (("control_rate_hz", control_rate_hz), ("link_timeout_s", link_timeout_s),
                            ("input_timeout_s", input_timeout_s),
                            ("heartbeat_hz", heartbeat_hz), ("command_retry_s", command_retry_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"MavlinkVehicle {name} must be a positive number, got {value!r}")
        if not 1 <= int(gcs_system_id) <= 255:
            raise ValueError(f"MavlinkVehicle gcs_system_id must be in 1..255, got {gcs_system_id!r}")
        rates = dict(DEFAULT_TELEMETRY_RATES_HZ if telemetry_rates_hz is None else telemetry_rates_hz)
        self._rate_requests: list[tuple[int, float]] = []
        for name, hz in rates.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None:
                raise ValueError(f"MavlinkVehicle telemetry_rates_hz: unknown MAVLink message {name!r}")
            if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not math.isfinite(hz):
                raise ValueError(f"MavlinkVehicle telemetry_rates_hz[{name!r}] must be a finite "
                                 f"number of Hz (0 or less: off), got {hz!r}")
            self._rate_requests.append((msg_id, float(hz)))
        self.stop_default_streams = bool(stop_default_streams)

        self.url = url
        self.clock = clock
        self.gcs_system_id = int(gcs_system_id)
        self.gcs_component_id = int(gcs_component_id)
        self.control_period_s = 1.0 / control_rate_hz
        self.heartbeat_period_s = 1.0 / heartbeat_hz
        self.link_timeout_s = float(link_timeout_s)
        self.input_timeout_s = min(float(input_timeout_s), self.link_timeout_s)
        self.command_retry_s = float(command_retry_s)
        self.vehicle_system_id = vehicle_system_id
        self.pump = pump
        self.statustext_history = int(statustext_history)

        self._conn = open_connection(url, source_system=self.gcs_system_id,
                                     source_component=self.gcs_component_id)
        self.signing = sign_connection(self._conn, signing_key, "MavlinkVehicle")
        """Whether packets are signed and only signed packets are read."""
        self._link = CheckedLink(self._conn)
        self._conn.mav.file = self._link  # every packet goes through the checked write
        self._telemetry = Telemetry(sources=dict(TELEMETRY_SOURCES))
        self.target_system: int | None = None
        self.target_component: int | None = None
        self.demand: Setpoint = NEUTRAL
        """The demand asked for (neutral when idle or after link loss); while the
        vehicle is quiet neutral is streamed instead (:attr:`quiet`)."""
        self.last_control_sent: tuple[int, int, int, int] | None = None
        """MANUAL_CONTROL ``(x, y, z, r)`` last sent."""
        self.last_control_sent_at = -math.inf
        self._last_control_was_keepalive = False
        self._next_control_due = -math.inf
        self._setpoint_since_update = False
        self._last_heartbeat_sent_at = -math.inf
        self._vehicle_heartbeat_at: float | None = None
        self._vehicle_heard_at: float | None = None
        self._quiet = False
        self._finite_setpoints = True
        self._statustexts_received = 0
        self._notices: list[str] = []
        self._connected = False
        self._link_lost = False
        self._acks: dict[int, int] = {}
        self.received_from: dict[int, int] = {}
        """Packets read per source system id."""

    # ------------------------------------------------------------------ state
    @property
    def telemetry(self) -> Telemetry:
        return self._telemetry

    @property
    def signing_rejected(self) -> int:
        """Packets dropped for a missing or wrong signature (with a :attr:`signing` key)."""
        signing = self._conn.mav.signing
        return signing.reject_count if self.signing else 0  # (every refusal goes through the callback)

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def link_lost(self) -> bool:
        return self._link_lost

    @property
    def quiet(self) -> bool:
        """Nothing heard from the vehicle for ``input_timeout_s``: neutral is streamed."""
        return self._quiet

    def take_notices(self) -> list[str]:
        """What happened that the mission log should record, since the last call."""
        notices, self._notices = self._notices, []
        return notices

    @property
    def local_port(self) -> int | None:
        """The local UDP/TCP port of the connection (useful with ``udpin:…:0``)."""
        sock = getattr(self._conn, "port", None)
        try:
            return sock.getsockname()[1]
        except (AttributeError, OSError):
            return None

    @property
    def packets_sent(self) -> int:
        """Packets written whole to the link."""
        return self._link.written

    @property
    def packets_received(self) -> int:
        return self._conn.mav.total_packets_received

    @property
    def fileno(self) -> int | None:
        """File descriptor to wait on for incoming data (None if not selectable)."""
        fd = getattr(self._conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    # --------------------------------------------------------------- protocol
    def connect(self, timeout: float = 10.0) -> None:
        """Wait for the vehicle's heartbeat, then request telemetry rates.

        Raises:
            LinkLostError: no vehicle heartbeat within ``timeout`` seconds.
        """
        deadline = self.clock.now() + timeout
        while self._vehicle_heartbeat_at is None:
            self.receive()
            self._send_heartbeat_if_due(self.clock.now())
            if self._vehicle_heartbeat_at is not None:
                break
            if self.clock.now() >= deadline:
                raise LinkLostError(f"no vehicle heartbeat on {self.url} within {timeout:g} s")
            self._wait(deadline)
        self._connected = True
        now = self.clock.now()
        self._send_heartbeat(now)
        self._request_rates()
        self._send_control(now)

    def arm(self, timeout: float = 5.0) -> None:
        """Arm and wait until the heartbeat shows MAV_MODE_FLAG_SAFETY_ARMED.

        Raises:
            CommandError: refused (COMMAND_ACK) or not confirmed in time.
            LinkLostError: the vehicle went silent meanwhile.
        """
        self._set_armed(True, timeout)

    def disarm(self, timeout: float = 5.0) -> None:
        """Disarm and wait until the heartbeat shows it (see :meth:`arm`)."""
        self._set_armed(False, timeout)

    def set_mode(self, name: str, timeout: float = 5.0) -> None:
        """Change flight mode by ArduSub name and wait for ``custom_mode`` to show it.

        Raises:
            ValueError: ``name`` is not an ArduSub mode (:data:`ARDUSUB_MODES`).
            CommandError: refused or not confirmed in time.
            LinkLostError: the vehicle went silent meanwhile.
        """
        key = str(name).strip().upper()
        if key not in ARDUSUB_MODES:
            raise ValueError(f"unknown ArduSub mode {name!r}; expected one of {', '.join(ARDUSUB_MODES)}")
        number = ARDUSUB_MODES[key]
        self._require_connected()
        if self._telemetry.mode == key:
            return

        def send() -> None:
            self._command_long(mavlink.MAV_CMD_DO_SET_MODE,
                               mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)

        self._command_until(send, mavlink.MAV_CMD_DO_SET_MODE, lambda: self._telemetry.mode == key,
                            timeout, f"mode {key}")

    def send_setpoint(self, setpoint: Setpoint) -> None:
        """Set the streamed demand and send it at once, unless that would exceed the control rate.

        Called faster than the control rate, the latest demand goes out with the
        next call that is due (or with :meth:`update`'s keep-alive). A changed
        demand right after a keep-alive is sent at once. While the link is lost
        the demand stays neutral; a setpoint with a NaN or infinite axis is
        replaced by neutral, and noted (:meth:`take_notices`).
        """
        finite = setpoint.finite
        if not finite and self._finite_setpoints:  # noted once per run of bad setpoints
            self._notice(f"non-finite setpoint {setpoint} replaced by neutral")
        self._finite_setpoints = finite
        demand = NEUTRAL if self._link_lost else setpoint.clipped()
        changed = demand != self.demand
        self.demand = demand
        self._setpoint_since_update = True
        if self.target_system is None:
            return
        now = self.clock.now()
        self._check_quiet(now)
        if self._control_due(now) or (changed and self._last_control_was_keepalive):
            self._send_control(now)

    def neutral(self) -> bool:
        """Command zero thrust now (and keep streaming it).

        Returns:
            True when the neutral MANUAL_CONTROL was written whole to the link;
            False when it could not be (no vehicle heard yet, a listening UDP
            link without a peer, a socket error: :attr:`last_write_error`).
        """
        self.demand = NEUTRAL
        if self.target_system is None:
            return False
        return self._send_control(self.clock.now())

    @property
    def last_write_error(self) -> str | None:
        """Why the last packet did not go out whole (None when it did)."""
        return self._link.last_error

    def update(self) -> Telemetry:
        """Process all pending messages and keep the streams alive; never blocks.

        The MANUAL_CONTROL stream is kept alive here (at the control rate, with
        the current demand) only when no setpoint was given since the previous
        call, so a mission that calls :meth:`send_setpoint` every tick sets the
        stream itself, with no duplicates.

        Raises:
            LinkLostError: connected, and no vehicle heartbeat for ``link_timeout_s``
                (raised on every call until the vehicle is heard again; neutral
                is commanded the moment the loss is seen).
        """
        self.receive()
        now = self.clock.now()
        self._check_quiet(now)
        if self._connected and not self._link_lost and now - self._vehicle_heartbeat_at > self.link_timeout_s:
            self._link_lost = True
            self.demand = NEUTRAL
            self._link.discard_output()  # nothing older than the neutral may still go out
            sent = self._send_control(now)
            self._notice(f"link lost: no heartbeat for {now - self._vehicle_heartbeat_at:.1f} s; "
                         f"neutral {'sent' if sent else 'could not be sent'}"
                         + ("" if sent else f" ({self._link.last_error})"))
        self._send_heartbeat_if_due(now)
        if self.target_system is not None and not self._setpoint_since_update and self._control_due(now):
            self._send_control(now, keepalive=True)
        self._setpoint_since_update = False
        if self._link_lost:
            age = now - self._vehicle_heartbeat_at
            raise LinkLostError(f"no heartbeat from vehicle {self.target_system} for {age:.1f} s "
                                f"(link timeout {self.link_timeout_s:g} s); neutral commanded")
        return self._telemetry

    def receive(self) -> int:
        """Read and handle every message already received; returns how many."""
        messages = read_messages(self._conn)
        for msg in messages:
            src = msg.get_srcSystem()
            self.received_from[src] = self.received_from.get(src, 0) + 1
            self._handle(msg, src)
            if src == self.target_system and self.target_system is not None:
                self._vehicle_heard_at = self.clock.now()
        return len(messages)

    def close(self) -> None:
        """Command neutral (if the vehicle is reachable) and close the connection."""
        try:
            if self.target_system is not None and not self._link_lost:
                self.neutral()
        finally:
            self._conn.close()

    def __enter__(self) -> "MavlinkVehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- helpers
    def _require_connected(self) -> None:
        if not self._connected:
            raise CommandError("not connected: call connect() first")

    def _wait(self, deadline: float) -> None:
        if self.pump is not None:
            self.pump()
        else:
            now = self.clock.now()
            self.clock.sleep_until(min(deadline, now + _REAL_TIME_POLL_S))

    def _set_armed(self, armed: bool, timeout: float) -> None:
        self._require_connected()
        if self._telemetry.armed == armed:
            return

        def send() -> None:
            self._command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1 if armed else 0)

        self._command_until(send, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                            lambda: self._telemetry.armed == armed, timeout,
                            "arming" if armed else "disarming")

    def _command_until(self, send: Callable[[], None], command: int, confirmed: Callable[[], bool],
                       timeout: float, what: str) -> None:
        """Send, resend every ``command_retry_s``, until ``confirmed()`` or ``timeout``.

        A vehicle that is not ready yet refuses with MAV_RESULT_FAILED or
        TEMPORARILY_REJECTED (ArduSub right after boot: "Arm: Battery 1
        unhealthy", "ALT_HOLD need alt estimate"): such refusals are retried
        until ``timeout``, each new reason noted (:meth:`take_notices`). DENIED
        and UNSUPPORTED will not change by waiting and end the wait at once.
        """
        start = self.clock.now()
        deadline = start + timeout
        self._acks.pop(command, None)
        seen_text = self._statustexts_received
        send()
        last_sent = start
        refusal: str | None = None
        refusal_text: str | None = None
        while True:
            self.update()
            if confirmed():
                return
            result = self._acks.pop(command, None)
            if result is not None and result not in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
                if self._statustexts_received > seen_text:  # the vehicle said why
                    refusal_text = self._telemetry.statustext[-1]
                seen_text = self._statustexts_received
                detail = f" ({refusal_text})" if refusal_text else ""
                reason = f"{_result_name(result)}{detail}"
                if result not in (mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED):
                    raise CommandError(f"vehicle refused {what}: {reason}")
                if reason != refusal:
                    self._notice(f"vehicle not ready for {what}: {reason}; retrying for up to "
                                 f"{timeout:g} s")
                refusal = reason
            now = self.clock.now()
            if now >= deadline:
                if refusal is not None:
                    raise CommandError(f"vehicle refused {what}: {refusal}, still after {timeout:g} s")
                raise CommandError(f"vehicle did not confirm {what} within {timeout:g} s")
            if now - last_sent >= self.command_retry_s - _TIME_TOLERANCE_S:
                self._acks.pop(command, None)
                send()
                last_sent = now
            self._wait(deadline)

    def _request_rates(self) -> None:
        if self.stop_default_streams:  # before the intervals, which it would otherwise reset
            self._send(self._conn.mav.request_data_stream_encode(
                self.target_system, self.target_component, mavlink.MAV_DATA_STREAM_ALL, 0, 0))
        for msg_id, hz in self._rate_requests:
            interval_us = 1e6 / hz if hz > 0 else -1
            self._command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def _command_long(self, command: int, *params: float) -> bool:
        params = tuple(params) + (0,) * (7 - len(params))
        return self._send(self._conn.mav.command_long_encode(
            self.target_system, self.target_component, command, 0, *params))

    def _send(self, msg) -> bool:
        """Encode and write one message; True when it went out whole.

        Raises:
            ValueError: a float field is NaN or infinite (never sent).
        """
        bad = non_finite_fields(msg)
        if bad:
            raise ValueError(f"refusing to send {msg.get_type()} with non-finite {', '.join(bad)}")
        self._conn.mav.send(msg)
        return self._link.last_ok

    def _notice(self, text: str) -> None:
        _log.warning("%s: %s", self.url, text)
        self._notices.append(text)

    def _check_quiet(self, now: float) -> None:
        if self._vehicle_heard_at is None:
            return
        quiet = now - self._vehicle_heard_at > self.input_timeout_s + _TIME_TOLERANCE_S
        if quiet and not self._quiet:
            self._quiet = True
            self._notice(f"vehicle quiet for {now - self._vehicle_heard_at:.2f} s: streaming neutral "
                         "until it is heard again")
            self._send_control(now)  # the neutral goes out now, not behind more of the old demand
        elif not quiet and self._quiet:
            self._quiet = False
            self._notice("vehicle heard again: streaming the demand")

    def _can_send(self) -> bool:
        # A listening UDP socket has nobody to send to until a packet arrives.
        return not (getattr(self._conn, "udp_server", False) and not self._conn.clients)

    def _send_heartbeat_if_due(self, now: float) -> None:
        if now - self._last_heartbeat_sent_at >= self.heartbeat_period_s - _TIME_TOLERANCE_S:
            self._send_heartbeat(now)

    def _send_heartbeat(self, now: float) -> None:
        if not self._can_send():
            return
        self._send(self._conn.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                   0, 0, mavlink.MAV_STATE_ACTIVE))
        self._last_heartbeat_sent_at = now

    def _control_due(self, now: float) -> bool:
        # Sends sit on a grid at the control rate; a call up to 20 % of a period
        # early still counts, so a jittery loop at the control rate is not halved
        # and a faster one is thinned to the control rate on average.
        return now >= self._next_control_due - _EARLY_SLACK * self.control_period_s

    def _send_control(self, now: float, keepalive: bool = False) -> bool:
        if not self._can_send() or self.target_system is None:
            return False
        x, y, z, r = setpoint_to_manual_control(NEUTRAL if self._quiet else self.demand)
        sent = self._send(self._conn.mav.manual_control_encode(self.target_system, x, y, z, r, 0))
        self.last_control_sent = (x, y, z, r)
        self.last_control_sent_at = now
        self._last_control_was_keepalive = keepalive
        period = self.control_period_s
        on_grid = self._next_control_due + period
        self._next_control_due = on_grid if on_grid > now else now + period
        return sent

    def _handle(self, msg, src: int) -> None:
        mtype = msg.get_type()
        now = self.clock.now()
        if mtype == "HEARTBEAT":
            self._on_heartbeat(msg, src, msg.get_srcComponent(), now)
            return
        if src != self.target_system:
            return  # other systems on the link, or a vehicle not yet heard
        t = self._telemetry
        if mtype == "ATTITUDE":
            t.roll, t.pitch, t.yaw = msg.roll, msg.pitch, msg.yaw
            t.updated["roll"] = t.updated["pitch"] = t.updated["yaw"] = now
        elif mtype == "LOCAL_POSITION_NED":
            t.position = (msg.x, msg.y, msg.z)
            t.velocity = (msg.vx, msg.vy, msg.vz)
            t.updated["position"] = t.updated["velocity"] = now
        elif mtype == "GLOBAL_POSITION_INT":  # the one depth source (module docstring)
            t.depth = -msg.relative_alt / 1000.0
            t.updated["depth"] = now
        elif mtype == "SYS_STATUS":
            if msg.voltage_battery != _UNKNOWN_VOLTAGE_MV:
                t.battery_voltage = msg.voltage_battery / 1000.0
                t.updated["battery_voltage"] = now
            if msg.battery_remaining >= 0:  # -1: the autopilot does not estimate it
                t.battery_remaining = float(msg.battery_remaining)
                t.updated["battery_remaining"] = now
        elif mtype == "STATUSTEXT":
            if _LEAK_TEXT in msg.text.lower():
                t.leak = True
                t.updated["leak"] = now
            t.statustext.append(msg.text)
            self._statustexts_received += 1
            del t.statustext[:-self.statustext_history]
            t.updated["statustext"] = now
        elif mtype == "COMMAND_ACK":
            self._acks[msg.command] = msg.result

    def _on_heartbeat(self, msg, src: int, comp: int, now: float) -> None:
        if src == self.gcs_system_id or not _is_vehicle_heartbeat(msg):
            return
        if self.target_system is None:
            if self.vehicle_system_id is not None and src != self.vehicle_system_id:
                return
            self.target_system, self.target_component = src, comp
        if (src, comp) != (self.target_system, self.target_component):
            return
        self._vehicle_heartbeat_at = now
        self._link_lost = False
        t = self._telemetry
        t.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            t.mode = ARDUSUB_MODE_NAMES.get(msg.custom_mode, f"MODE({msg.custom_mode})")
        t.updated["heartbeat"] = t.updated["armed"] = t.updated["mode"] = now
