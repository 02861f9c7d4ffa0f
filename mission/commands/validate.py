"""``diverid validate FILE``: check a mission file, listing every problem."""

from __future__ import annotations

import argparse
import sys

from perception.errors import InputErrors

NAME = "validate"
HELP = "Check a mission YAML file and list every problem (exit 0 when valid, 2 otherwise)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="the mission YAML file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a value, e.g. parameters.F=20 "
                        "(repeatable)")


def run(args: argparse.Namespace) -> int:
    from ..preflight import check_vehicle
    from ..spec import load_mission

    try:
        spec = load_mission(args.file, args.overrides)
        check_vehicle(spec)  # the driver's own checks (its flight modes)
    except InputErrors as exc:
        for error in exc.errors:
            print(error, file=sys.stderr)
        count = len(exc.errors)
        print(f"{args.file}: {count} error{'s' if count != 1 else ''}", file=sys.stderr)
        return 2
    nested = len(spec.states) != len(spec.leaves())
    inside = f" (in {len(spec.states)} at the top level)" if nested else ""
    print(f"{args.file}: OK — {spec.framework} mission {spec.name!r}, {len(spec.leaves())} "
          f"states{inside}, initial {spec.initial}")
    return 0
