"""A tiny command-line host shared by ``diverid`` and ``python -m perception``.

Each subcommand is a module (see :mod:`perception.commands`). User errors
(:class:`~perception.errors.InputError`) print one message and exit 2;
Ctrl-C exits 130. Neither prints a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Iterable, Sequence

from .errors import InputError


def build_parser(prog: str, packages: Iterable[str], description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for package in packages:
        registry = importlib.import_module(f"{package}.commands")
        for name in registry.COMMANDS:
            module = importlib.import_module(f"{package}.commands.{name}")
            p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    return parser


def run_cli(prog: str, packages: Iterable[str], description: str,
            argv: Sequence[str] | None = None) -> int:
    parser = build_parser(prog, packages, description)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def main(argv: Sequence[str] | None = None) -> int:
    return run_cli("python -m perception", ["perception"],
                   "Perception tools: synthetic datasets, training, evaluation, extraction.", argv)
