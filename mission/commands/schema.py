"""``diverid schema``: the JSON Schema of the mission format (for editors)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "schema"
HELP = "Print the JSON Schema (draft 2020-12) of mission files."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", metavar="FILE", help="write it to FILE instead of stdout")


def run(args: argparse.Namespace) -> int:
    from ..schema import mission_schema

    text = json.dumps(mission_schema(), indent=2) + "\n"
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return 0
