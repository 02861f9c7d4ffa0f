"""``diverid plot LOG.jsonl --out DIR``: PNG plots of a mission log."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "plot"
HELP = ("Plot a mission log: the vehicle's trajectory and the divers seen from above "
        "(trajectory.png), distance and state over time (timeline.png).")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="the mission log (JSON Lines from diverid run)")
    parser.add_argument("--out", type=Path, default=Path("plots"), metavar="DIR",
                        help="directory for the PNG files (default: plots)")
    parser.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")


def run(args: argparse.Namespace) -> int:
    from perception.errors import InputError

    from ..plots import plot_log

    if not 20 <= args.dpi <= 600:
        raise InputError(f"is {args.dpi} (expected 20..600 dots per inch)", "--dpi")
    for path in plot_log(args.log, args.out, dpi=args.dpi):
        print(path)
    return 0
