"""``diverid sim``: run the simulated ArduSub vehicle in real time.

By default it sends MAVLink to ``udpout:127.0.0.1:14550``, as a BlueROV2
sends to its topside computer, so a ground station listening there
(QGroundControl, or ``mavproxy.py --master=udpin:127.0.0.1:14550``)
connects, arms it, changes modes and flies it.
"""

from __future__ import annotations

import argparse
import math

NAME = "sim"
HELP = "Run the simulated ArduSub vehicle (BlueROV2) in real time for a ground station."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mavlink", metavar="URL", default="udpout:127.0.0.1:14550",
                        help="pymavlink connection string (default: udpout:127.0.0.1:14550)")
    parser.add_argument("--rate", metavar="HZ", type=float, default=100.0,
                        help="autopilot loop rate in Hz (default: 100)")
    parser.add_argument("--duration", metavar="S", type=float, default=None,
                        help="stop after S seconds (default: run until Ctrl-C)")
    parser.add_argument("--system-id", metavar="ID", type=int, default=1,
                        help="vehicle MAVLink system id (default: 1)")
    parser.add_argument("--gcs-system-id", metavar="ID", type=int, default=255,
                        help="system id whose pilot input is accepted (ArduSub SYSID_MYGCS, default: 255)")
    parser.add_argument("--signing-key", metavar="KEY|FILE", default=None,
                        help="MAVLink 2 signing, as on an ArduSub board after SETUP_SIGNING: the 32-byte "
                             "key as 64 hex digits, or a file holding them (or the 32 bytes); then "
                             "everything sent is signed and only packets signed with it are accepted "
                             "(RADIO_STATUS excepted)")
    parser.add_argument("--boot", action="store_true",
                        help="start just booted, as ArduSub is: arming refused for 2 s, ALT_HOLD "
                             "refused and status CRITICAL until an altitude estimate (3 s), no "
                             "LOCAL_POSITION_NED until an EKF origin (15 s)")
    parser.add_argument("--web", metavar="[HOST:]PORT", default=None,
                        help="serve a live page of the simulated vehicle (mode, armed, GCS link, "
                             "position, heading, track, events), e.g. :8081 or 127.0.0.1:8081")


def run(args: argparse.Namespace) -> int:
    from perception.errors import InputError

    from ..clock import RealClock
    from ..sim.autopilot import SimulatedAutopilot

    if not (math.isfinite(args.rate) and args.rate > 0):
        raise InputError(f"must be a positive number of Hz, got {args.rate:g}", "--rate")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"must be a positive number of seconds, got {args.duration:g}", "--duration")
    for flag, value in (("--system-id", args.system_id), ("--gcs-system-id", args.gcs_system_id)):
        if not 1 <= value <= 255:
            raise InputError(f"must be a MAVLink system id in 1..255, got {value}", flag)

    key = None
    if args.signing_key is not None:
        from ..signing import read_signing_key

        try:
            key = read_signing_key(args.signing_key)
        except ValueError as exc:
            raise InputError(f"found {exc}", "--signing-key") from None

    address = None
    if args.web is not None:
        from ..webpage import parse_address
        try:
            address = parse_address(args.web)
        except ValueError as exc:
            raise InputError(str(exc), "--web") from None
    page = None

    def event(text: str) -> None:
        print(f"diverid sim: {text}", flush=True)
        if page is not None:
            page.event(text)

    try:
        autopilot = SimulatedAutopilot(args.mavlink, clock=RealClock(), system_id=args.system_id,
                                       gcs_system_id=args.gcs_system_id, rate_hz=args.rate, on_event=event,
                                       boot=args.boot, signing_key=key)
    except ValueError as exc:
        raise InputError(str(exc), "--mavlink") from None
    print(f"diverid sim: simulated ArduSub BlueROV2 (system {args.system_id}) on {args.mavlink}; "
          f"accepting pilot input from GCS {args.gcs_system_id}; mode {autopilot.mode}, disarmed"
          + ("; just booted (not ready yet)" if args.boot else "")
          + ("; MAVLink 2 signing: only signed packets accepted" if key is not None else ""), flush=True)
    if address is not None:
        from ..sim.page import SimulatorPage
        page = SimulatorPage(autopilot, *address)
        try:
            page.start()
        except OSError as exc:
            autopilot.close()
            raise InputError(f"found {args.web!r}, which cannot be listened on ({exc})",
                             "--web") from None
        print(f"diverid sim: the live vehicle page is at {page.url}", flush=True)
    try:
        autopilot.run_realtime(args.duration)
    finally:
        if page is not None:
            page.close()
        autopilot.close()
    return 0
