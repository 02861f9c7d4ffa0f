"""A simulated ArduSub autopilot speaking MAVLink over UDP.

Our own autopilot, ArduSub-compatible enough that :class:`drivers.mavlink.
MavlinkVehicle` (or MAVProxy / QGroundControl) cannot tell: pymavlink does
the MAVLink 2 encoding, this module does what ArduSub does with it.

What it emulates (ArduSub source files of ArduPilot 4.7.0-dev in brackets),
checked against ArduSub SITL (vectored frame) with the same probes, row by
row (issue 11; ``tests/drivers/test_autopilot_protocol.py``):

* HEARTBEAT at 1 Hz as MAV_TYPE_SUBMARINE / MAV_AUTOPILOT_ARDUPILOTMEGA,
  ``custom_mode`` = ArduSub mode number, ``base_mode`` with
  CUSTOM_MODE_ENABLED | MANUAL_INPUT_ENABLED | STABILIZE_ENABLED
  (+ GUIDED_ENABLED in POSHOLD, + SAFETY_ARMED when armed), system status
  CRITICAL while a failsafe is active [GCS_MAVLink_Sub.cpp]; one more at
  once on every mode change [mode.cpp ``Sub::set_mode``].
* COMMAND_LONG: arm/disarm, MAV_CMD_DO_SET_MODE, SET/GET_MESSAGE_INTERVAL,
  REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, each with a COMMAND_ACK
  [GCS_Common.cpp]: arming with param1 neither 0 nor 1 is UNSUPPORTED, arming
  an armed vehicle ACCEPTED; a mode without the custom-mode flag DENIED, a
  mode number ArduSub does not have FAILED ("No such mode 99"). The SET_MODE
  message changes the mode and is never acknowledged (``handle_set_mode``):
  the heartbeat confirms it. REQUEST_DATA_STREAM sets a stream group's rate;
  PARAM_REQUEST_LIST / _READ / PARAM_SET for the ArduSub parameters of
  :class:`AutopilotParams`; MISSION_REQUEST_LIST (no mission: count 0).
* MANUAL_CONTROL and RC_CHANNELS_OVERRIDE only from the GCS system id and
  only when addressed to us; MANUAL_CONTROL is turned into channels the
  way joystick.cpp does it (x forward, y lateral, r yaw: ±1000 scaled by the
  pilot gain JS_GAIN_DEFAULT onto ±400 µs; z throttle 0..1000, 500 neutral,
  scaled by 0.8 × gain × JS_THR_GAIN); RC override takes channels 3 (throttle),
  4 (yaw), 5 (forward), 6 (lateral) directly in µs.
* Modes [mode.cpp, mode.h, mode_*.cpp]: MANUAL (thrust = sticks), STABILIZE
  (heading hold, yaw stick = yaw rate), ACRO (yaw-rate control), ALT_HOLD
  (STABILIZE + depth hold while the throttle is inside THR_DZ, climb rate
  outside it), SURFTRAK (ALT_HOLD; with no rangefinder here it says "waiting
  for a rangefinder reading" and holds depth), POSHOLD (ALT_HOLD + position
  hold while the sticks are centred), GUIDED (holds the position it was
  entered at; sticks ignored), CIRCLE (orbits a centre CIRCLE_RADIUS ahead
  at CIRCLE_RATE, clockwise, facing the centre), SURFACE (climb to the
  surface), MOTOR_DETECT (pulses each thruster, reports it, then back to the
  previous mode, disarmed). POSHOLD, GUIDED, AUTO and CIRCLE require a
  position estimate (FAILED, "Mode change failed: POSHOLD requires
  position") until the EKF has an origin; AUTO then still fails ("Flight
  mode change failed AUTO": no stored mission).
* Yaw, calibrated to ArduSub SITL with MANUAL_CONTROL r = +400 (pilot yaw
  0.2 at JS_GAIN_DEFAULT 0.5): 27 / 22 / 22 °/s in MANUAL / STABILIZE /
  ALT_HOLD, and 14 °/s under the mission's SEARCH input (r = +300 with
  x = +500) in ALT_HOLD; before calibration this simulator turned at
  48 / 29 / 30 and 24 °/s. Now 27.0 / 21.7 / 21.7 and 14.2 °/s. MANUAL sends
  the stick to the thrusters (the yaw torque curve is in
  :mod:`drivers.sim.dynamics`); the stabilised modes ask for ArduSub's rate,
  the yaw channel past its dead zone RC4_DZ (40 µs) × gain, scaled to ±4500
  over 1100–1900 µs, × ACRO_YAW_P 3.375 cd/s [mode_stabilize.cpp,
  radio.cpp, Attitude.cpp] — 24.0 °/s for r = +400, 16.0 °/s for +300 —
  and fly it at :attr:`AutopilotParams.yaw_rate_tracking` (0.9) of that, as
  SITL settles at 0.92 and 0.88 of its target. Surge is not calibrated:
  the SITL measurements give no figure for it.
* Failsafes [failsafe.cpp, Parameters.cpp defaults], as measured on SITL:
  MANUAL_CONTROL stops while the heartbeat goes on → the last input holds
  for RC_OVERRIDE_TIME (3 s), then the channels read neutral and the vehicle
  stays armed (SITL builds compile the pilot-input failsafe out; with
  ``AutopilotParams(sitl_build=False)`` FS_PILOT_INPUT = 2 disarms after
  FS_PILOT_TIMEOUT = 3 s, "Lost manual control", as on a flight controller).
  GCS — FS_GCS_ENABLE = 2 (disarm), FS_GCS_TIMEOUT = 5 s (FS_GCS_TIMEOUT_S):
  nothing from the GCS system id (HEARTBEAT, MANUAL_CONTROL and RC override
  all count [GCS_MAVLink_Sub.cpp]) for that long, after it was seen, while
  armed → "MYGCS: <id>, heartbeat lost", neutral, then the action.
* Boot (``boot=True``, ``diverid sim --boot``): a just-booted ArduSub is not
  ready at once [AP_Arming, mode.cpp, EKF]: arming is refused (FAILED, "Arm:
  Battery 1 unhealthy") for ``boot_arm_delay_s``, ALT_HOLD / POSHOLD are
  refused (FAILED, "Mode change failed: ALT_HOLD need alt estimate") and the heartbeat's
  system_status is CRITICAL until the altitude estimate exists
  (``boot_alt_estimate_s``), and LOCAL_POSITION_NED is sent only once an EKF
  origin exists (``boot_origin_s``; None: never, as on a sub without GPS or
  DVL). Without ``boot`` everything is ready at once.
* Non-finite floats [GCS_Param.cpp handle_param_set, GCS_Common.cpp]: a
  packet with NaN or ±inf in any float field (:func:`drivers.mavlink.
  non_finite_fields`, checked once for every packet received) is never acted
  on: COMMAND_LONG / COMMAND_INT get MAV_RESULT_DENIED ("supported, invalid
  parameters"), PARAM_SET is dropped without a PARAM_VALUE as ArduPilot's
  ``handle_param_set`` does (``isnan || isinf → return``), anything else is
  ignored. So ``PARAM_SET JS_GAIN_DEFAULT = NaN`` cannot turn neutral sticks
  into thrust, and no packet can stop the simulator.
* Telemetry [GCS_MAVLink_Parameters.cpp]: before any request, ArduSub's
  default streams at its SRx_ rates (:data:`STREAM_GROUPS`: RAW_SENSORS 2 Hz,
  EXTENDED_STATUS 2 Hz, POSITION 3 Hz, RC_CHANNELS 2 Hz, EXTRA1 10 Hz, EXTRA2
  10 Hz, EXTRA3 3 Hz) — 21 message types with HEARTBEAT, among them
  SYS_STATUS, ATTITUDE, VFR_HUD (``alt`` = -depth), GLOBAL_POSITION_INT,
  SCALED_PRESSURE(2), RAW_IMU, SERVO_OUTPUT_RAW, RC_CHANNELS, BATTERY_STATUS,
  SYSTEM_TIME, EKF_STATUS_REPORT; LOCAL_POSITION_NED only once the EKF has an
  origin. Any of them at a requested rate (SET_MESSAGE_INTERVAL) or once
  (REQUEST_MESSAGE, ACCEPTED); STATUSTEXT on events.

It runs two ways from the same code: :meth:`SimulatedAutopilot.step` in
lock-step with a :class:`~drivers.clock.SimClock` (see
:mod:`drivers.sim.lockstep`), or :meth:`SimulatedAutopilot.run_realtime`
(``diverid sim``), which by default sends to ``udpout:127.0.0.1:14550`` like
a BlueROV2 to its topside computer. The true state for the simulated world
and camera is :attr:`SimulatedAutopilot.state`.
"""

from __future__ import annotations

import dataclasses
import math
import select
from collections.abc import Callable
from dataclasses import dataclass

from simple_pid import PID

from ..clock import Clock, SimClock
from ..mavlink import (ARDUSUB_MODE_NAMES, ARDUSUB_MODES, mavlink, non_finite_fields, open_connection,
                       read_messages)
from ..signing import sign_connection
from .dynamics import (DynamicsParams, VehicleDynamics, VehicleState, Wrench, ZERO_WRENCH, saturate_horizontal,
                       wrap_angle)

FS_PILOT_INPUT_DISABLED, FS_PILOT_INPUT_WARN_ONLY, FS_PILOT_INPUT_DISARM = 0, 1, 2
FS_GCS_DISABLED, FS_GCS_WARN_ONLY, FS_GCS_DISARM, FS_GCS_HOLD, FS_GCS_SURFACE = 0, 1, 2, 3, 4

#: Every ArduSub mode this simulated vehicle accepts (see the module docstring).
FLYABLE_MODES = ("MANUAL", "STABILIZE", "ACRO", "ALT_HOLD", "SURFTRAK", "POSHOLD", "GUIDED", "CIRCLE",
                 "SURFACE", "MOTOR_DETECT")
#: Modes whose requires_GPS() is true in ArduSub's mode.h: refused until a position estimate.
POSITION_MODES = ("POSHOLD", "GUIDED", "AUTO", "CIRCLE")
#: Modes whose requires_altitude() is true: refused until an altitude estimate.
ALTITUDE_MODES = ("ALT_HOLD", "SURFTRAK", "POSHOLD", "GUIDED", "AUTO", "CIRCLE")
_DEPTH_HOLD_MODES = ("ALT_HOLD", "SURFTRAK", "POSHOLD", "GUIDED", "CIRCLE")
_HEADING_HOLD_MODES = ("STABILIZE", "ALT_HOLD", "SURFTRAK", "POSHOLD", "SURFACE")
_AUTOPILOT_MODES = ("GUIDED", "CIRCLE")  # sticks ignored: the autopilot flies

# ArduSub's stream groups [GCS_MAVLink_Parameters.cpp, STREAM_*_msgs], the messages of
# each that this simulator sends, and ArduSub's default SRx_ rates (Hz) for them.
STREAM_GROUPS: dict[str, tuple[float, tuple[str, ...]]] = {
    "RAW_SENSORS": (2.0, ("RAW_IMU", "SCALED_IMU2", "SCALED_PRESSURE", "SCALED_PRESSURE2")),
    "EXTENDED_STATUS": (2.0, ("SYS_STATUS", "POWER_STATUS", "MEMINFO", "MISSION_CURRENT",
                              "NAV_CONTROLLER_OUTPUT", "NAMED_VALUE_FLOAT")),
    "POSITION": (3.0, ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")),
    "RC_CHANNELS": (2.0, ("SERVO_OUTPUT_RAW", "RC_CHANNELS")),
    "EXTRA1": (10.0, ("ATTITUDE", "AHRS2")),
    "EXTRA2": (10.0, ("VFR_HUD",)),
    "EXTRA3": (3.0, ("AHRS", "SYSTEM_TIME", "BATTERY_STATUS", "EKF_STATUS_REPORT", "VIBRATION")),
}
#: Every stream message, with its rate before any request (Hz): ArduSub's defaults.
DEFAULT_STREAM_RATES_HZ: dict[str, float] = {
    name: hz for hz, names in STREAM_GROUPS.values() for name in names}
_STREAM_GROUP_OF = {name: group for group, (_, names) in STREAM_GROUPS.items() for name in names}
# REQUEST_DATA_STREAM ids → stream groups [GCS_Param.cpp handle_request_data_stream].
_DATA_STREAMS = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: "RAW_SENSORS",
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: "EXTENDED_STATUS",
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: "RC_CHANNELS",
    mavlink.MAV_DATA_STREAM_POSITION: "POSITION",
    mavlink.MAV_DATA_STREAM_EXTRA1: "EXTRA1",
    mavlink.MAV_DATA_STREAM_EXTRA2: "EXTRA2",
    mavlink.MAV_DATA_STREAM_EXTRA3: "EXTRA3",
}
_STREAM_IDS = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): name for name in DEFAULT_STREAM_RATES_HZ}
# SITL's vectored frame [SIM_Submarine.cpp vectored_thrusters]: yaw, forward, lateral factors of
# the four horizontal thrusters; the two vertical ones push (up) together.
_VECTORED_THRUSTERS = ((1.0, -1.0, 1.0), (-1.0, -1.0, -1.0), (-1.0, 1.0, 1.0), (1.0, 1.0, -1.0))
_EARTH_RADIUS_M = 6378137.0
_UINT16_MAX = 65535
_INT16_MAX = 32767


@dataclass
class AutopilotParams:
    """ArduSub parameters (defaults = ArduSub's) and the simulator's controller gains.

    The first block mirrors ArduSub parameters of the same name (exposed over
    PARAM_* messages, see :data:`PARAMETERS`); the second block is this
    simulator's own depth/heading/position controllers.
    """

    fs_pilot_input: int = FS_PILOT_INPUT_DISARM  #: FS_PILOT_INPUT
    fs_pilot_timeout_s: float = 3.0  #: FS_PILOT_TIMEOUT
    fs_gcs_enable: int = FS_GCS_DISARM  #: FS_GCS_ENABLE
    fs_gcs_timeout_s: float = 5.0  #: FS_GCS_TIMEOUT (FS_GCS_TIMEOUT_S)
    rc_override_time_s: float = 3.0  #: RC_OVERRIDE_TIME: pilot overrides expire (→ neutral) after this
    rc4_dz_us: float = 40.0  #: RC4_DZ, yaw stick dead zone (ArduSub radio.cpp default)
    circle_radius_m: float = 10.0  #: CIRCLE_RADIUS (AC_Circle default 1000 cm)
    circle_rate_dps: float = 20.0  #: CIRCLE_RATE (AC_Circle default), clockwise
    sitl_build: bool = True
    """Behave as ArduSub's SITL build, which the calibration was measured on: its
    pilot-input failsafe check is compiled out (failsafe.cpp, ``#if CONFIG_HAL_BOARD !=
    HAL_BOARD_SITL``), so lost pilot input only times out to neutral (RC_OVERRIDE_TIME)
    and the vehicle stays armed. False: as on a BlueROV2's flight controller, where
    FS_PILOT_INPUT acts after FS_PILOT_TIMEOUT."""
    js_gain: float = 0.5  #: JS_GAIN_DEFAULT, pilot gain on MANUAL_CONTROL
    js_thr_gain: float = 1.0  #: JS_THR_GAIN
    thr_dz_us: float = 100.0  #: THR_DZ, throttle deadzone around 1500 µs
    pilot_speed_up_mps: float = 1.0  #: PILOT_SPEED_UP (ArduSub board default 100 cm/s)
    pilot_speed_dn_mps: float = 1.0  #: PILOT_SPEED_DN (0 in ArduSub means "same as up")
    acro_yaw_p: float = 3.375  #: ACRO_YAW_P: full yaw stick = ACRO_YAW_P × 45 °/s
    surface_depth_m: float = 0.10  #: SURFACE_DEPTH (-10 cm)

    boot_arm_delay_s: float = 2.0
    """Just booted: arming refused this long (ArduSub SITL: ~2 s, battery monitor)."""
    boot_alt_estimate_s: float = 3.0
    """Just booted: no altitude estimate (depth modes refused, status CRITICAL) this long."""
    boot_origin_s: float | None = 15.0
    """Just booted: no EKF origin, so no LOCAL_POSITION_NED, this long (None: never)."""

    heading_pid: tuple[float, float, float] = (2.0, 1.0, 0.0)
    """Heading hold: heading error (rad) → yaw-rate target (rad/s); the integral takes
    up steady yaw moments (the Munk moment while surging and swaying)."""
    yaw_rate_p: float = 2.5
    """Yaw-rate error (rad/s) → normalised yaw demand (the inner loop; the heading loop's
    integral gives the steady-state accuracy)."""
    yaw_rate_tracking: float = 0.9
    """Commanded yaw rates are flown at this fraction of ArduSub's target. Calibration: ArduSub
    SITL settles at 22 °/s for MANUAL_CONTROL r = +400 in STABILIZE and ALT_HOLD, where its
    target is 24.0 °/s, and at 14 °/s for the mission's SEARCH input (r = +300, x = +500),
    target 16.0 °/s (issue 11): 0.92 and 0.88 of the target, its P-dominated rate loop
    (ATC_RAT_YAW_P 0.18 against I 0.018, AC_AttitudeControl_Sub.h)."""
    yaw_error_max_rad: float = 0.5
    """The moving heading target is kept within this of the heading (no wind-up)."""
    yaw_hold_delay_s: float = 0.25
    """Yaw stick released → heading captured this much later (ArduSub: 250 ms)."""
    depth_p: float = 1.0
    """Depth error (m) → climb-rate target (m/s)."""
    climb_rate_pid: tuple[float, float, float] = (1.5, 1.0, 0.0)
    """Climb-rate error (m/s) → normalised heave thrust."""
    position_p: float = 0.6
    """POSHOLD: position error (m) → normalised horizontal thrust."""
    position_d: float = 1.2
    """POSHOLD: velocity (m/s) → normalised horizontal thrust (damping)."""
    stick_deadzone: float = 0.02
    """Normalised forward/lateral magnitude below which POSHOLD counts the sticks as centred."""
    circle_speed_mps: float = 0.5
    """CIRCLE: the orbit's rate is lowered so that the vehicle need not go faster than this."""
    battery_capacity_ah: float = 18.0  #: Blue Robotics 18 Ah Li-ion pack
    battery_idle_current_a: float = 0.6
    battery_full_thrust_current_a: float = 20.0


# name → (AutopilotParams field, MAVLink param type, scale from field units to param units)
PARAMETERS: dict[str, tuple[str, int, float]] = {
    "FS_PILOT_INPUT": ("fs_pilot_input", mavlink.MAV_PARAM_TYPE_INT8, 1.0),
    "FS_PILOT_TIMEOUT": ("fs_pilot_timeout_s", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "FS_GCS_ENABLE": ("fs_gcs_enable", mavlink.MAV_PARAM_TYPE_INT8, 1.0),
    "FS_GCS_TIMEOUT": ("fs_gcs_timeout_s", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "JS_GAIN_DEFAULT": ("js_gain", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "JS_THR_GAIN": ("js_thr_gain", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "THR_DZ": ("thr_dz_us", mavlink.MAV_PARAM_TYPE_INT16, 1.0),
    "PILOT_SPEED_UP": ("pilot_speed_up_mps", mavlink.MAV_PARAM_TYPE_INT16, 100.0),
    "PILOT_SPEED_DN": ("pilot_speed_dn_mps", mavlink.MAV_PARAM_TYPE_INT16, 100.0),
    "ACRO_YAW_P": ("acro_yaw_p", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "RC_OVERRIDE_TIME": ("rc_override_time_s", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "RC4_DZ": ("rc4_dz_us", mavlink.MAV_PARAM_TYPE_INT16, 1.0),
    "CIRCLE_RADIUS": ("circle_radius_m", mavlink.MAV_PARAM_TYPE_REAL32, 100.0),
    "CIRCLE_RATE": ("circle_rate_dps", mavlink.MAV_PARAM_TYPE_REAL32, 1.0),
    "SURFACE_DEPTH": ("surface_depth_m", mavlink.MAV_PARAM_TYPE_INT16, -100.0),
}
_INTEGER_PARAM_TYPES = (mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16)


@dataclass(frozen=True)
class PilotInput:
    """Pilot channels as normalised PWM offsets, (µs - 1500) / 400, in [-1, 1]."""

    forward: float = 0.0
    lateral: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0


NEUTRAL_INPUT = PilotInput()


def _clip(value: float, limit: float = 1.0) -> float:
    return max(-limit, min(limit, value))


def manual_control_to_pilot(x: int, y: int, z: int, r: int, gain: float, throttle_gain: float) -> PilotInput:
    """ArduSub's MANUAL_CONTROL → channel mapping (joystick.cpp), normalised.

    ``INT16_MAX`` on an axis means "not used" in MAVLink and is read as centred.
    """
    used = lambda value, centre: centre if value == _INT16_MAX else value
    x, y, r, z = used(x, 0), used(y, 0), used(r, 0), used(z, 500)
    return PilotInput(forward=_clip(x / 1000.0 * gain), lateral=_clip(y / 1000.0 * gain),
                      throttle=_clip((z - 500) / 500.0 * gain * throttle_gain), yaw=_clip(r / 1000.0 * gain))


def _pwm_channel(raw: int, previous: float) -> float:
    if raw == _UINT16_MAX:
        return previous  # "ignore this field"
    if raw == 0:
        return 0.0  # "release": back to neutral
    return _clip((raw - 1500) / 400.0)


class SimulatedAutopilot:
    """A BlueROV2 running ArduSub, simulated (see the module docstring).

    Args:
        url: pymavlink connection string; ``udpout:HOST:PORT`` sends to a
            ground station listening there (a BlueROV2's default).
        clock: the injected clock; a :class:`~drivers.clock.SimClock` for
            :meth:`step` in lock-step, a real clock for :meth:`run_realtime`.
        system_id: our MAVLink system id (ArduSub SYSID_THISMAV, 1).
        component_id: our component id (1, the autopilot).
        gcs_system_id: the only system whose pilot input is accepted
            (ArduSub MAV_GCS_SYSID / SYSID_MYGCS, 255).
        params: ArduSub parameters and controller gains.
        dynamics: physical parameters of the vehicle.
        initial_state: where the vehicle starts (at rest at the origin,
            at the surface, heading north by default).
        rate_hz: loop rate of :meth:`run_realtime`.
        home: (latitude, longitude) in degrees of the local origin, for
            GLOBAL_POSITION_INT (default: Minneapolis, where the paper's
            trials were run).
        on_event: called with one human-readable line on arming, mode
            changes, failsafes and GCS contact.
        boot: start in the just-booted state (see the module docstring).
        signing_key: MAVLink 2 signing set up, as on an ArduSub board after
            SETUP_SIGNING (:mod:`drivers.signing`: bytes, 64 hex digits or a
            key file's path): everything sent is signed and only packets
            signed with this key are accepted (RADIO_STATUS / RADIO
            excepted); the others are dropped, counted in
            :attr:`signing_rejected` and reported by ``on_event``.
    """

    def __init__(self, url: str = "udpout:127.0.0.1:14550", *, clock: Clock, system_id: int = 1,
                 component_id: int = 1, gcs_system_id: int = 255, params: AutopilotParams | None = None,
                 dynamics: DynamicsParams | None = None, initial_state: VehicleState | None = None,
                 rate_hz: float = 100.0, home: tuple[float, float] = (44.9727, -93.2354),
                 on_event: Callable[[str], object] | None = None, boot: bool = False,
                 signing_key: bytes | str | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"SimulatedAutopilot rate_hz must be a positive number, got {rate_hz!r}")
        self.url = url
        self.clock = clock
        self.system_id = int(system_id)
        self.component_id = int(component_id)
        self.gcs_system_id = int(gcs_system_id)
        self.params = dataclasses.replace(params) if params is not None else AutopilotParams()
        self.rate_hz = float(rate_hz)
        self.home = (float(home[0]), float(home[1]))
        self.on_event = on_event
        self.booting = bool(boot)
        self.transmit_enabled = True
        """False simulates a cut downlink: nothing is sent."""
        self.receive_enabled = True
        """False simulates a cut uplink: everything received is dropped."""

        self._conn = open_connection(url, source_system=self.system_id, source_component=self.component_id)
        self._mav = self._conn.mav
        self.signing = sign_connection(self._conn, signing_key, "SimulatedAutopilot")
        """Whether only signed packets are accepted (and everything sent is signed)."""
        self._signing_reported = 0
        self.dynamics = VehicleDynamics(dynamics, initial_state)
        self.received_from: dict[int, int] = {}
        """Packets read per source system id (dropped ones included)."""

        self.armed = False
        self.mode = "MANUAL"  # ArduSub always boots in MANUAL
        self.pilot = NEUTRAL_INPUT
        self.thrust_demand: Wrench = ZERO_WRENCH
        """Normalised demand handed to the thrusters at the last step."""
        self.last_pilot_input_at: float | None = None
        """Clock time of the last accepted MANUAL_CONTROL / RC override."""
        self.last_step_at: float | None = None
        self.failsafe_pilot_input = False
        self.pilot_input_expired = False
        """The last pilot input is older than RC_OVERRIDE_TIME: the sticks read neutral."""
        self.failsafe_gcs = False
        self.gcs_heartbeat_at: float | None = None
        """Clock time the GCS was last seen (HEARTBEAT, MANUAL_CONTROL or RC override from it)."""
        self.previous_mode = self.mode
        self._gcs_greeted = False
        self._stop_requested = False

        now = clock.now()
        self._boot_time = now
        self._armed_at = now
        self._last_gcs_warning_at = -math.inf
        self._next_heartbeat = now
        self._streams: dict[str, tuple[float | None, float]] = {}
        for name, hz in DEFAULT_STREAM_RATES_HZ.items():
            self._set_stream(name, 1.0 / hz, now)
        self._motor_test: tuple[str, int, float] | None = None  # MOTOR_DETECT: (phase, motor, since)
        self._circle: tuple[float, float, float] | None = None  # CIRCLE: centre north, east, angle
        self._battery_used_ah = 0.0
        self._battery_current_a = self.params.battery_idle_current_a

        self._yaw_rate_pid = PID(self.params.yaw_rate_p, 0.0, 0.0, output_limits=(-1.0, 1.0))
        kp, ki, kd = self.params.heading_pid
        self._heading_pid = PID(kp, ki, kd, setpoint=0.0)
        kp, ki, kd = self.params.climb_rate_pid
        self._climb_pid = PID(kp, ki, kd, output_limits=(-1.0, 1.0))
        self._target_heading: float | None = None
        self._yaw_released_at: float | None = None
        self._target_depth: float | None = None
        self._target_position: tuple[float, float] | None = None
        self._reset_controllers()

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> VehicleState:
        """The true vehicle state (live object; NED metres, yaw rad from north)."""
        return self.dynamics.state

    @property
    def packets_sent(self) -> int:
        return self._mav.total_packets_sent

    @property
    def fileno(self) -> int | None:
        fd = getattr(self._conn, "fd", None)
        return fd if isinstance(fd, int) and fd >= 0 else None

    @property
    def local_port(self) -> int | None:
        try:
            return self._conn.port.getsockname()[1]
        except (AttributeError, OSError):
            return None

    @property
    def any_failsafe(self) -> bool:
        return self.failsafe_pilot_input or self.failsafe_gcs

    def _booted_for(self, seconds: float | None) -> bool:
        if not self.booting:
            return True
        return seconds is not None and self.clock.now() - self._boot_time >= seconds - 1e-9

    @property
    def ready_to_arm(self) -> bool:
        return self._booted_for(self.params.boot_arm_delay_s)

    @property
    def has_altitude_estimate(self) -> bool:
        return self._booted_for(self.params.boot_alt_estimate_s)

    @property
    def has_origin(self) -> bool:
        return self._booted_for(self.params.boot_origin_s)

    @property
    def has_position(self) -> bool:
        """A horizontal position estimate (ArduSub ``position_ok``): once the EKF has an origin."""
        return self.has_origin

    # -------------------------------------------------------------- main loop
    def step(self, dt: float) -> VehicleState:
        """One autopilot loop: handle pending input, fly ``dt`` seconds, send due telemetry.

        The clock must already read the end of the step (the lock-step helper
        advances it first; in real time it simply moves on).
        """
        if dt < 0:
            raise ValueError("dt must be non-negative")
        self.receive()
        now = self.clock.now()
        self._check_failsafes(now)
        if dt > 0:
            demand = self._control(now, dt) if self.armed else ZERO_WRENCH
            self.thrust_demand = demand
            self.dynamics.step(demand, dt)
            self._drain_battery(dt)
        self.last_step_at = now
        self._send_due(now)
        return self.dynamics.state

    def run_realtime(self, duration: float | None = None) -> None:
        """Run at :attr:`rate_hz` in real time for ``duration`` seconds (forever if None).

        Input is handled as soon as it arrives; physics and telemetry run at the
        loop rate. Needs a clock that follows wall time (not a SimClock).
        """
        if isinstance(self.clock, SimClock):
            raise ValueError("run_realtime needs a real-time clock; drive a SimClock with step()")
        period = 1.0 / self.rate_hz
        start = last = self.clock.now()
        next_step = start + period
        fd = self.fileno
        while (duration is None or self.clock.now() - start < duration) and not self._stop_requested:
            while True:
                remaining = next_step - self.clock.now()
                if remaining <= 0:
                    break
                if fd is None:
                    self.clock.sleep_until(next_step)
                elif select.select([fd], [], [], remaining)[0]:
                    self.receive()
            now = self.clock.now()
            self.step(now - last)
            last = now
            next_step += period
            if next_step < now:  # fell behind: skip rather than burst
                next_step = now + period
        self._stop_requested = False

    def stop(self) -> None:
        """Ask :meth:`run_realtime` (running in another thread) to return after its current step."""
        self._stop_requested = True

    def receive(self) -> int:
        """Read and handle every message already received; returns how many."""
        messages = read_messages(self._conn)
        for msg in messages:
            src = msg.get_srcSystem()
            self.received_from[src] = self.received_from.get(src, 0) + 1
            if self.receive_enabled:
                self._handle(msg, src)
        rejected = self.signing_rejected
        if rejected > self._signing_reported and (self._signing_reported == 0 or rejected >= 2 * self._signing_reported):
            self._event(f"refused {rejected} packet(s) without a valid signature (signing is set up)")
            self._signing_reported = rejected
        return len(messages)

    @property
    def signing_rejected(self) -> int:
        """Packets refused for a missing or wrong signature (with a signing key)."""
        signing = self._mav.signing
        return signing.reject_count if self.signing else 0  # (every refusal goes through the callback)

    def close(self) -> None:
        self._conn.close()

    def __enter__(self) -> "SimulatedAutopilot":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ arm & mode
    def set_armed(self, armed: bool, reason: str = "GCS command") -> None:
        if armed == self.armed:
            return
        self.armed = armed
        now = self.clock.now()
        if armed:
            self._armed_at = now
            self.failsafe_pilot_input = False
            self._reset_controllers()
            self._statustext(mavlink.MAV_SEVERITY_INFO, "Arming motors")
        else:
            self.thrust_demand = ZERO_WRENCH
            self._statustext(mavlink.MAV_SEVERITY_INFO, "Disarming motors")
        self._event(f"{'armed' if armed else 'disarmed'} ({reason})")

    def set_mode(self, name: str, reason: str = "GCS command") -> bool:
        """Enter a flight mode by name; False (and a STATUSTEXT) when refused.

        The checks and texts of ArduSub's ``Sub::set_mode`` [mode.cpp] and the
        modes' ``init`` [mode_*.cpp]; a change sends a HEARTBEAT at once, as
        ArduSub does, which is how a SET_MODE (never acknowledged) is confirmed.
        """
        if name not in ARDUSUB_MODES:
            return False
        if name == self.mode:
            return True
        label = "MOTORDETECT" if name == "MOTOR_DETECT" else name  # ArduSub's Mode::name()
        if name in POSITION_MODES and not self.has_position:
            self._statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change failed: {label} requires position")
            return False
        if name in ALTITUDE_MODES and self.mode not in ALTITUDE_MODES and not self.has_altitude_estimate:
            self._statustext(mavlink.MAV_SEVERITY_WARNING, f"Mode change failed: {label} need alt estimate")
            return False
        if name not in FLYABLE_MODES:  # AUTO: ModeAuto::init needs a stored mission, and there is none
            self._statustext(mavlink.MAV_SEVERITY_WARNING, f"Flight mode change failed {label}")
            return False
        if name == "SURFTRAK":  # ModeSurftrak::init: no rangefinder here, so it holds depth as ALT_HOLD
            self._statustext(mavlink.MAV_SEVERITY_INFO, "waiting for a rangefinder reading")
        self.previous_mode, self.mode = self.mode, name
        self._reset_controllers()
        self._event(f"mode {name} ({reason})")
        self._send_heartbeat()
        return True

    # -------------------------------------------------------------- failsafes
    def _check_failsafes(self, now: float) -> None:
        p = self.params
        # RC overrides (what MANUAL_CONTROL becomes, joystick.cpp) expire after RC_OVERRIDE_TIME
        # [RC_Channel.cpp has_override]: the channels fall back to neutral; the vehicle stays armed.
        if (self.last_pilot_input_at is not None and not self.pilot_input_expired
                and now - self.last_pilot_input_at >= p.rc_override_time_s - 1e-9):
            self.pilot_input_expired = True
            self.pilot = NEUTRAL_INPUT
            self._event(f"pilot input timed out after {p.rc_override_time_s:g} s (RC_OVERRIDE_TIME): neutral")
        # Pilot input [failsafe.cpp failsafe_pilot_input_check, not in SITL builds]; the timer starts at arming.
        if (self.armed and not p.sitl_build and p.fs_pilot_input != FS_PILOT_INPUT_DISABLED
                and not self.failsafe_pilot_input):
            last = max(self.last_pilot_input_at or -math.inf, self._armed_at)
            if now - last >= p.fs_pilot_timeout_s:
                self.failsafe_pilot_input = True
                self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "Lost manual control")
                self._event(f"failsafe: no pilot input for {p.fs_pilot_timeout_s:g} s")
                self.pilot = NEUTRAL_INPUT
                if p.fs_pilot_input == FS_PILOT_INPUT_DISARM:
                    self.set_armed(False, "pilot input failsafe")
        # GCS heartbeat [failsafe.cpp failsafe_gcs_check]: only once a GCS was seen.
        if p.fs_gcs_enable == FS_GCS_DISABLED or self.gcs_heartbeat_at is None:
            return
        if now - self.gcs_heartbeat_at < p.fs_gcs_timeout_s:
            if self.failsafe_gcs:
                self.failsafe_gcs = False
                self._event("GCS heartbeat back")
            return
        if now - self._last_gcs_warning_at >= 30.0:
            self._last_gcs_warning_at = now
            self._statustext(mavlink.MAV_SEVERITY_WARNING, f"MYGCS: {self.gcs_system_id}, heartbeat lost")
        if self.failsafe_gcs or not self.armed:
            return
        self.failsafe_gcs = True
        self.pilot = NEUTRAL_INPUT
        self._event(f"failsafe: no GCS heartbeat for {p.fs_gcs_timeout_s:g} s")
        if p.fs_gcs_enable == FS_GCS_DISARM:
            self.set_armed(False, "GCS failsafe")
        elif p.fs_gcs_enable == FS_GCS_HOLD:
            self.set_mode("ALT_HOLD", "GCS failsafe")
        elif p.fs_gcs_enable == FS_GCS_SURFACE:
            self.set_mode("SURFACE", "GCS failsafe")

    # ------------------------------------------------------------ controllers
    def _reset_controllers(self) -> None:
        s = self.dynamics.state
        self._target_heading = s.yaw
        self._yaw_released_at = None
        self._target_depth = s.z
        self._target_position = None
        self._yaw_rate_pid.reset()
        self._heading_pid.reset()
        self._climb_pid.reset()
        self._motor_test = None
        self._circle = None
        if self.mode == "GUIDED":  # guided_pos_control_start: hold where it is
            self._target_position = (s.x, s.y)
        elif self.mode == "CIRCLE":  # AC_Circle::init: the centre is one radius ahead
            r = self.params.circle_radius_m
            self._circle = (s.x + r * math.cos(s.yaw), s.y + r * math.sin(s.yaw), s.yaw + math.pi)

    def yaw_rate_target(self, yaw: float) -> float:
        """The yaw rate (rad/s) ArduSub asks for from a yaw channel at ``yaw`` ((µs - 1500) / 400).

        STABILIZE / ALT_HOLD / POSHOLD [mode_stabilize.cpp, mode_althold.cpp]:
        ``pwm_to_angle_dz_trim(RC4_DZ × gain, trim)`` scaled to ±4500 over the
        channel's 1100-1900 µs range, times ACRO_YAW_P (Attitude.cpp) in
        centidegrees/s; ACRO reads the channel with its own dead zone. Zero
        inside the dead zone, where the heading is held.
        """
        p = self.params
        dz = p.rc4_dz_us * (1.0 if self.mode == "ACRO" else p.js_gain) / 400.0
        excess = (abs(yaw) - dz) / (1.0 - dz) if abs(yaw) > dz else 0.0
        return math.copysign(min(1.0, excess) * math.radians(45.0 * p.acro_yaw_p), yaw) if excess else 0.0

    def _control(self, now: float, dt: float) -> Wrench:
        """The flight mode's demand for this step (normalised body wrench)."""
        p, s, pilot = self.params, self.dynamics.state, self.pilot
        if self.mode == "MANUAL":  # mode_manual.cpp: channels straight to the motors
            return Wrench(pilot.forward, pilot.lateral, pilot.throttle, pilot.yaw)
        if self.mode == "MOTOR_DETECT":
            return self._motor_detect(now)
        if self.mode in _AUTOPILOT_MODES:
            pilot = NEUTRAL_INPUT  # the autopilot flies; sticks are not read here
        circle_heading = None
        if self.mode == "CIRCLE":
            circle_heading = self._advance_circle(s, dt)

        # Yaw as ArduSub's attitude controller: a heading target that moves at the commanded
        # rate (the yaw stick outside its dead zone) or stands still (inside it, 250 ms after
        # release), the heading loop on the error plus the rate as feed-forward, then the rate loop.
        max_rate = math.radians(p.acro_yaw_p * 45.0)
        feed_forward = p.yaw_rate_tracking * self.yaw_rate_target(pilot.yaw)
        if circle_heading is not None:
            self._target_heading, feed_forward = circle_heading, 0.0  # faces the centre
        elif feed_forward != 0.0:
            base = s.yaw if self._target_heading is None else self._target_heading
            error = _clip(wrap_angle(base + feed_forward * dt - s.yaw), p.yaw_error_max_rad)
            self._target_heading = wrap_angle(s.yaw + error)
            self._yaw_released_at = now
        elif self._yaw_released_at is not None and now - self._yaw_released_at < p.yaw_hold_delay_s:
            self._target_heading = s.yaw  # 250 ms to slow down, then the heading is held
        elif self._target_heading is None:
            self._target_heading = s.yaw
        self._heading_pid.output_limits = (-max_rate, max_rate)
        rate_target = _clip(feed_forward + self._heading_pid(-wrap_angle(self._target_heading - s.yaw), dt=dt),
                            max_rate)
        self._yaw_rate_pid.setpoint = rate_target
        yaw = self._yaw_rate_pid(s.r, dt=dt)

        heave = pilot.throttle
        if self.mode in _DEPTH_HOLD_MODES or self.mode == "SURFACE":
            heave = self._depth_control(pilot.throttle, s, dt)

        forward, lateral = pilot.forward, pilot.lateral
        if self.mode in ("POSHOLD", "GUIDED", "CIRCLE"):
            forward, lateral = self._position_control(forward, lateral, s)
        return Wrench(forward, lateral, heave, yaw)

    def _advance_circle(self, s: VehicleState, dt: float) -> float:
        """CIRCLE: move the target round the centre (AC_Circle); returns the heading to hold."""
        p = self.params
        north, east, angle = self._circle
        radius = max(p.circle_radius_m, 0.1)
        rate = min(math.radians(abs(p.circle_rate_dps)), p.circle_speed_mps / radius)
        angle += math.copysign(rate, p.circle_rate_dps or 1.0) * dt
        self._circle = (north, east, angle)
        self._target_position = (north + radius * math.cos(angle), east + radius * math.sin(angle))
        return wrap_angle(math.atan2(east - s.y, north - s.x))

    def _motor_detect(self, now: float) -> Wrench:
        """MOTOR_DETECT [mode_motordetect.cpp]: settle 0.5 s, pulse each thruster 0.5 s at
        ±300 µs, read the result, then back to the previous mode and disarm. A simulated
        frame is never wired backwards, so every thruster reads "ok"."""
        phase, motor, since = self._motor_test or ("settling", 0, now)
        s = self.dynamics.state
        if phase == "settling":
            if abs(s.r) > 0.1:  # ArduSub: gyro product under 0.01 for 500 ms
                since = now
            if now - since >= 0.5:
                phase, since = "thrusting", now
        elif phase == "thrusting" and now - since >= 0.5:
            self._statustext(mavlink.MAV_SEVERITY_INFO, f"Thruster {motor + 1} is ok!")
            phase, motor, since = "settling", motor + 1, now
            if motor >= len(_VECTORED_THRUSTERS) + 2:
                self._statustext(mavlink.MAV_SEVERITY_WARNING, "Motor direction detection is complete.")
                self._motor_test = None
                self.set_mode(self.previous_mode, "motor detection done")
                self.set_armed(False, "motor detection done")
                return ZERO_WRENCH
        self._motor_test = (phase, motor, since)
        if phase != "thrusting":
            return ZERO_WRENCH
        output = 300.0 / 400.0
        if motor < len(_VECTORED_THRUSTERS):  # one of four horizontal thrusters: a quarter of each axis
            yaw, forward, lateral = (f * output / 4.0 for f in _VECTORED_THRUSTERS[motor])
            return Wrench(forward, lateral, 0.0, yaw)
        return Wrench(0.0, 0.0, output / 2.0, 0.0)  # one of the two vertical thrusters

    def _depth_control(self, throttle: float, s: VehicleState, dt: float) -> float:
        p = self.params
        climb = -s.w  # up-positive
        if self.mode == "SURFACE":
            if s.z <= p.surface_depth_m:
                return 0.0  # surfaced: positive buoyancy keeps it there
            climb_target = p.pilot_speed_up_mps
        else:
            deadzone = p.thr_dz_us / 400.0
            if abs(throttle) <= deadzone:
                if self._target_depth is None:
                    self._target_depth = s.z
                self._target_depth = max(self._target_depth, 0.0)
                climb_target = max(-p.pilot_speed_dn_mps,
                                   min(p.pilot_speed_up_mps, p.depth_p * (s.z - self._target_depth)))
            else:
                self._target_depth = None  # recaptured when the stick returns to the deadzone
                excess = (abs(throttle) - deadzone) / (1.0 - deadzone)
                climb_target = excess * (p.pilot_speed_up_mps if throttle > 0 else -p.pilot_speed_dn_mps)
        self._climb_pid.setpoint = climb_target
        return self._climb_pid(climb, dt=dt)

    def _position_control(self, forward: float, lateral: float, s: VehicleState) -> tuple[float, float]:
        p = self.params
        if abs(forward) > p.stick_deadzone or abs(lateral) > p.stick_deadzone:
            self._target_position = None
            return forward, lateral
        if self._target_position is None:
            self._target_position = (s.x, s.y)
        dn, de = self._target_position[0] - s.x, self._target_position[1] - s.y
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        ex, ey = dn * c + de * sn, -dn * sn + de * c  # error in the body frame
        return (_clip(p.position_p * ex - p.position_d * s.u),
                _clip(p.position_p * ey - p.position_d * s.v))

    def _drain_battery(self, dt: float) -> None:
        p, t = self.params, self.dynamics.thrust
        load = (abs(t.surge) + abs(t.sway) + abs(t.yaw)) / 3.0 + abs(t.heave)
        current = p.battery_idle_current_a + p.battery_full_thrust_current_a * min(1.0, load)
        self._battery_used_ah += current * dt / 3600.0
        self._battery_current_a = current

    # --------------------------------------------------------------- handlers
    def _handle(self, msg, src: int) -> None:
        mtype = msg.get_type()
        bad = non_finite_fields(msg)
        if bad:
            self._refuse_non_finite(msg, src, bad)
            return
        if mtype == "HEARTBEAT":
            if src == self.gcs_system_id:
                if not self._gcs_greeted:
                    self._gcs_greeted = True
                    self._event(f"GCS {src} connected")
                    self._statustext(mavlink.MAV_SEVERITY_INFO, "ArduSub simulator (diverid)")
                    self._statustext(mavlink.MAV_SEVERITY_INFO, "Frame: VECTORED")
                self.gcs_heartbeat_at = self.clock.now()
        elif mtype == "MANUAL_CONTROL":
            if src == self.gcs_system_id and msg.target == self.system_id:
                p = self.params
                self._pilot_input(manual_control_to_pilot(msg.x, msg.y, msg.z, msg.r, p.js_gain, p.js_thr_gain))
        elif mtype == "RC_CHANNELS_OVERRIDE":
            if src == self.gcs_system_id and msg.target_system == self.system_id:
                old = self.pilot
                self._pilot_input(PilotInput(forward=_pwm_channel(msg.chan5_raw, old.forward),
                                             lateral=_pwm_channel(msg.chan6_raw, old.lateral),
                                             throttle=_pwm_channel(msg.chan3_raw, old.throttle),
                                             yaw=_pwm_channel(msg.chan4_raw, old.yaw)))
        elif mtype == "COMMAND_LONG":
            if msg.target_system in (self.system_id, 0):
                self._command_long(msg, src)
        elif mtype == "COMMAND_INT":
            if msg.target_system in (self.system_id, 0):
                self._ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, src, msg.get_srcComponent())
        elif mtype == "SET_MODE":  # GCS_Common.cpp handle_set_mode: acted on, never acknowledged
            if msg.target_system == self.system_id:
                self._mode_request(msg.base_mode, msg.custom_mode)
        elif mtype == "REQUEST_DATA_STREAM":
            if msg.target_system == self.system_id:
                self._request_data_stream(msg.req_stream_id, msg.req_message_rate, msg.start_stop)
        elif mtype == "PARAM_REQUEST_LIST":
            if msg.target_system == self.system_id:
                for index, name in enumerate(PARAMETERS):
                    self._send_param(name, index)
        elif mtype == "PARAM_REQUEST_READ":
            if msg.target_system == self.system_id:
                names = list(PARAMETERS)
                name = msg.param_id if msg.param_index < 0 else (
                    names[msg.param_index] if msg.param_index < len(names) else None)
                if name in PARAMETERS:
                    self._send_param(name, names.index(name))
        elif mtype == "PARAM_SET":
            if msg.target_system == self.system_id and msg.param_id in PARAMETERS:
                self._set_param(msg.param_id, msg.param_value)
        elif mtype == "MISSION_REQUEST_LIST":
            if msg.target_system == self.system_id:
                self._tx(self._mav.mission_count_encode(src, msg.get_srcComponent(), 0,
                                                        getattr(msg, "mission_type", 0)))

    def _refuse_non_finite(self, msg, src: int, bad: list[str]) -> None:
        mtype = msg.get_type()
        what = f"{mtype} from system {src} with non-finite {', '.join(bad)}"
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system in (self.system_id, 0):
                self._ack(msg.command, mavlink.MAV_RESULT_DENIED, src, msg.get_srcComponent())
                self._event(f"refused {what}: MAV_RESULT_DENIED")
            return
        self._event(f"ignored {what}")

    def _pilot_input(self, pilot: PilotInput) -> None:
        self.last_pilot_input_at = self.gcs_heartbeat_at = self.clock.now()  # also a GCS "heartbeat"
        self.pilot_input_expired = False
        if self.failsafe_pilot_input:
            self.failsafe_pilot_input = False
            self._event("pilot input back")
        self.pilot = pilot

    def _command_long(self, msg, src: int) -> None:
        command, comp = msg.command, msg.get_srcComponent()
        result = mavlink.MAV_RESULT_ACCEPTED
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:  # GCS_Common.cpp handle_command_component_arm_disarm
            if msg.param1 not in (0.0, 1.0):
                result = mavlink.MAV_RESULT_UNSUPPORTED
            elif msg.param1 == 1.0 and not self.armed and not self.ready_to_arm:
                self._statustext(mavlink.MAV_SEVERITY_CRITICAL, "Arm: Battery 1 unhealthy")
                result = mavlink.MAV_RESULT_FAILED
            else:
                self.set_armed(msg.param1 == 1.0)
        elif command == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._mode_request(int(msg.param1), int(msg.param2))
        elif command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._message_interval(int(msg.param1), msg.param2)
        elif command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = self._stream_name(int(msg.param1))
            if name is None:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                interval = self._streams.get(name, (None, 0.0))[0]
                interval_us = -1 if interval is None else int(round(interval * 1e6))
                self._tx(self._mav.message_interval_encode(int(msg.param1), interval_us))
        elif command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            if not self._send_message_now(int(msg.param1)):
                result = mavlink.MAV_RESULT_UNSUPPORTED
        elif command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_autopilot_version()
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self._ack(command, result, src, comp)

    def _mode_request(self, base_mode: int, custom_mode: int) -> int:
        """GCS_Common.cpp ``_set_mode_common``: custom modes only (else DENIED); a mode
        that does not exist ("No such mode N") or is refused is FAILED."""
        if not base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_DENIED
        name = ARDUSUB_MODE_NAMES.get(custom_mode)
        if name is None:
            self._statustext(mavlink.MAV_SEVERITY_WARNING, f"No such mode {custom_mode & 0xFF}")
            return mavlink.MAV_RESULT_FAILED
        return mavlink.MAV_RESULT_ACCEPTED if self.set_mode(name) else mavlink.MAV_RESULT_FAILED

    def _stream_name(self, msg_id: int) -> str | None:
        return _STREAM_IDS.get(msg_id)

    def _message_interval(self, msg_id: int, interval_us: float) -> int:
        name = self._stream_name(msg_id)
        if name is None:
            return mavlink.MAV_RESULT_UNSUPPORTED
        now = self.clock.now()
        if interval_us < 0:
            self._set_stream(name, None, now)
        elif interval_us == 0:
            self._set_stream(name, 1.0 / DEFAULT_STREAM_RATES_HZ[name], now)
        else:
            self._set_stream(name, interval_us / 1e6, now)
        return mavlink.MAV_RESULT_ACCEPTED

    def _request_data_stream(self, stream_id: int, rate_hz: int, start: int) -> None:
        if start not in (0, 1):
            return  # GCS_Param.cpp handle_request_data_stream ignores other values
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            names = tuple(DEFAULT_STREAM_RATES_HZ)
        else:
            group = _DATA_STREAMS.get(stream_id)
            names = STREAM_GROUPS[group][1] if group is not None else ()
        now = self.clock.now()
        for name in names:
            self._set_stream(name, 1.0 / rate_hz if start and rate_hz > 0 else None, now)

    def _set_stream(self, name: str, interval: float | None, now: float) -> None:
        self._streams[name] = (interval, now if interval is None else now + interval)

    def _set_param(self, name: str, value: float) -> None:
        field, ptype, scale = PARAMETERS[name]
        converted = value / scale
        if ptype in _INTEGER_PARAM_TYPES and scale == 1.0:
            converted = int(round(converted))
        setattr(self.params, field, converted)
        self._send_param(name, list(PARAMETERS).index(name))

    def _send_param(self, name: str, index: int) -> None:
        field, ptype, scale = PARAMETERS[name]
        value = float(getattr(self.params, field)) * scale
        self._tx(self._mav.param_value_encode(name.encode(), value, ptype, len(PARAMETERS), index))

    # -------------------------------------------------------------- telemetry
    def _tx(self, msg) -> None:
        if self.transmit_enabled:
            self._mav.send(msg)

    def _ack(self, command: int, result: int, target_system: int, target_component: int) -> None:
        self._tx(self._mav.command_ack_encode(command, result, 0, 0, target_system, target_component))

    def _statustext(self, severity: int, text: str) -> None:
        self._tx(self._mav.statustext_encode(severity, text[:50].encode()))

    def _event(self, text: str) -> None:
        if self.on_event is not None:
            self.on_event(text)

    def _time_boot_ms(self, now: float) -> int:
        return int((now - self._boot_time) * 1000) & 0xFFFFFFFF

    def _send_due(self, now: float) -> None:
        if now >= self._next_heartbeat - 1e-9:
            self._send_heartbeat()
            self._next_heartbeat += 1.0
            if self._next_heartbeat <= now:
                self._next_heartbeat = now + 1.0
        for name, (interval, due) in self._streams.items():
            if interval is None or now < due - 1e-9:
                continue
            self._send_stream(name, now)
            due += interval
            self._streams[name] = (interval, now + interval if due <= now else due)

    def _send_message_now(self, msg_id: int) -> bool:
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self._send_heartbeat()
        elif msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send_autopilot_version()
        else:
            name = self._stream_name(msg_id)
            if name is None:
                return False
            self._send_stream(name, self.clock.now())
        return True

    def _send_heartbeat(self) -> None:
        base = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED)
        if self.mode == "POSHOLD":
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = (mavlink.MAV_STATE_CRITICAL if self.any_failsafe or not self.has_altitude_estimate
                  else mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)
        self._tx(self._mav.heartbeat_encode(mavlink.MAV_TYPE_SUBMARINE, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                            base, ARDUSUB_MODES[self.mode], status))

    def _send_autopilot_version(self) -> None:
        capabilities = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
        version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official, the ArduSub this mimics
        self._tx(self._mav.autopilot_version_encode(capabilities, version, 0, 0, 0, [0] * 8, [0] * 8,
                                                    [0] * 8, 0, 0, self.system_id))

    def _send_stream(self, name: str, now: float) -> None:
        s, mav, boot_ms = self.dynamics.state, self._mav, self._time_boot_ms(now)
        vn, ve, vd = s.velocity_ned
        if name == "ATTITUDE":
            self._tx(mav.attitude_encode(boot_ms, 0.0, 0.0, s.yaw, 0.0, 0.0, s.r))
        elif name == "LOCAL_POSITION_NED":
            if not self.has_origin:
                return  # no EKF origin yet: ArduSub sends no local position
            self._tx(mav.local_position_ned_encode(boot_ms, s.x, s.y, s.z, vn, ve, vd))
        elif name == "VFR_HUD":
            heading = int(round(math.degrees(s.yaw))) % 360
            throttle = int(round(50 + 50 * self.thrust_demand.heave))
            speed = math.hypot(s.u, s.v)
            self._tx(mav.vfr_hud_encode(speed, speed, heading, throttle, -s.z, -vd))
        elif name == "GLOBAL_POSITION_INT":
            lat0 = math.radians(self.home[0])
            lat = self.home[0] + math.degrees(s.x / _EARTH_RADIUS_M)
            lon = self.home[1] + math.degrees(s.y / (_EARTH_RADIUS_M * math.cos(lat0)))
            hdg = int(round(math.degrees(s.yaw) * 100)) % 36000
            self._tx(mav.global_position_int_encode(
                boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(-s.z * 1000)),
                int(round(-s.z * 1000)), int(round(vn * 100)), int(round(ve * 100)), int(round(vd * 100)), hdg))
        elif name == "SYS_STATUS":
            sensors = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                       | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                       | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                       | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                       | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                       | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY)
            remaining = max(0.0, 1.0 - self._battery_used_ah / self.params.battery_capacity_ah)
            voltage_mv = int(round((13.6 + 3.2 * remaining) * 1000))  # 4S Li-ion, 16.8 V full
            current_ca = int(round(self._battery_current_a * 100))
            # Health also flags what is absent but not failing (no fence → no breach), as ArduPilot does.
            health = sensors | mavlink.MAV_SYS_STATUS_GEOFENCE
            self._tx(mav.sys_status_encode(sensors, sensors, health, 150, voltage_mv, current_ca,
                                           int(round(remaining * 100)), 0, 0, 0, 0, 0, 0))
        else:
            self._send_other_stream(name, s, boot_ms)

    def _send_other_stream(self, name: str, s: VehicleState, boot_ms: int) -> None:
        """The rest of ArduSub's default streams (sensors, outputs, estimator and system state)."""
        mav, p = self._mav, self.params
        if name in ("RAW_IMU", "SCALED_IMU2"):  # level and still but for the yaw rate; field 0.2 G north
            mag = (int(round(200 * math.cos(s.yaw))), int(round(-200 * math.sin(s.yaw))), 400)
            gyro = (0, 0, int(round(s.r * 1000)))
            if name == "RAW_IMU":
                self._tx(mav.raw_imu_encode(boot_ms * 1000, 0, 0, -1000, *gyro, *mag, 0, 4500))
            else:
                self._tx(mav.scaled_imu2_encode(boot_ms, 0, 0, -1000, *gyro, *mag, 4500))
        elif name == "SCALED_PRESSURE":  # the enclosure's own barometer
            self._tx(mav.scaled_pressure_encode(boot_ms, 1013.25, 0.0, 3000, 0))
        elif name == "SCALED_PRESSURE2":  # the external depth sensor (fresh water, BARO_SPEC_GRAV 1)
            self._tx(mav.scaled_pressure2_encode(boot_ms, 1013.25 + 997.0 * 9.80665 * s.z / 100.0, 0.0, 1500, 0))
        elif name == "POWER_STATUS":
            self._tx(mav.power_status_encode(5000, 0, 0))
        elif name == "MEMINFO":
            self._tx(mav.meminfo_encode(0, 65535, 131072))
        elif name == "MISSION_CURRENT":  # no stored mission
            self._tx(mav.mission_current_encode(0, 0, mavlink.MISSION_STATE_NO_MISSION, 0))
        elif name == "NAV_CONTROLLER_OUTPUT":
            alt_error = 0.0 if self._target_depth is None else s.z - self._target_depth
            self._tx(mav.nav_controller_output_encode(0.0, 0.0, int(round(math.degrees(s.yaw))), 0, 0,
                                                      alt_error, 0.0, 0.0))
        elif name == "NAMED_VALUE_FLOAT":
            self._tx(mav.named_value_float_encode(boot_ms, b"PilotGain", p.js_gain))
        elif name == "SERVO_OUTPUT_RAW":
            self._tx(mav.servo_output_raw_encode(boot_ms * 1000, 0, *self.servo_outputs(), 0, 0,
                                                 0, 0, 0, 0, 0, 0))
        elif name == "RC_CHANNELS":
            pilot = self.pilot
            pwm = lambda value: int(round(1500 + 400 * value))
            self._tx(mav.rc_channels_encode(boot_ms, 8, 1500, 1500, pwm(pilot.throttle), pwm(pilot.yaw),
                                            pwm(pilot.forward), pwm(pilot.lateral), 1500, 1500,
                                            *([_UINT16_MAX] * 10), 255))
        elif name in ("AHRS2", "AHRS"):
            if name == "AHRS":
                self._tx(mav.ahrs_encode(0.0, 0.0, 0.0, 0.0, 0.0, 0.002, 0.01))
            else:
                lat, lon = self._lat_lon(s)
                self._tx(mav.ahrs2_encode(0.0, 0.0, s.yaw, -s.z, int(round(lat * 1e7)), int(round(lon * 1e7))))
        elif name == "SYSTEM_TIME":  # no GPS: no UTC time
            self._tx(mav.system_time_encode(0, boot_ms))
        elif name == "BATTERY_STATUS":
            remaining = max(0.0, 1.0 - self._battery_used_ah / p.battery_capacity_ah)
            voltages = [int(round((13.6 + 3.2 * remaining) * 1000))] + [_UINT16_MAX] * 9
            self._tx(mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LION,
                                               _INT16_MAX, voltages, int(round(self._battery_current_a * 100)),
                                               int(round(self._battery_used_ah * 1000)), -1,
                                               int(round(remaining * 100)), 0, mavlink.MAV_BATTERY_CHARGE_STATE_OK,
                                               [0, 0, 0, 0], 0, 0))
        elif name == "EKF_STATUS_REPORT":
            flags = mavlink.EKF_ATTITUDE
            if self.has_altitude_estimate:
                flags |= mavlink.EKF_VELOCITY_VERT | mavlink.EKF_POS_VERT_ABS | mavlink.EKF_PRED_POS_HORIZ_REL
            if self.has_origin:
                flags |= (mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS
                          | mavlink.EKF_PRED_POS_HORIZ_ABS)
            self._tx(mav.ekf_status_report_encode(flags, 0.01, 0.01, 0.01, 0.01, 0.0, 0.0))
        elif name == "VIBRATION":
            self._tx(mav.vibration_encode(boot_ms * 1000, 0.01, 0.01, 0.01, 0, 0, 0))

    def servo_outputs(self) -> list[int]:
        """PWM of the six thrusters (SITL's vectored frame) for the last demand; 1500 disarmed."""
        if not self.armed:
            return [1500] * (len(_VECTORED_THRUSTERS) + 2)
        t = saturate_horizontal(self.thrust_demand)
        pwm = lambda value: int(round(1500 + 400 * _clip(value)))
        horizontal = [pwm(y * t.yaw + f * t.surge + l * t.sway) for y, f, l in _VECTORED_THRUSTERS]
        return horizontal + [pwm(t.heave)] * 2

    def _lat_lon(self, s: VehicleState) -> tuple[float, float]:
        lat0 = math.radians(self.home[0])
        return (self.home[0] + math.degrees(s.x / _EARTH_RADIUS_M),
                self.home[1] + math.degrees(s.y / (_EARTH_RADIUS_M * math.cos(lat0))))
