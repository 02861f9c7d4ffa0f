"""``diverid trials``: the paper's robot-trials table (Table 4), in simulation."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import IO

NAME = "trials"
HELP = ("Run N simulated robot trials (random divers and target per trial, seeded) and print "
        "the paper's table: per-trial TP/TN/FP/FN and the prediction accuracy.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from drivers.sim.water import PRESETS

    parser.add_argument("--n", type=int, default=16, metavar="N",
                        help="number of trials (default 16, as in the paper)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="seed of the trials' diver sets, targets and missions (default 0)")
    parser.add_argument("--seeds", metavar="S,S,...",
                        help="run the trials once per seed (e.g. 0,1,2) and print each seed's "
                             "figures and their median (instead of --seed's table)")
    parser.add_argument("--framework", choices=("offline", "online"), default="offline",
                        help="offline (pre-trained models, default) or online (trained in the "
                             "water)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=None,
                        help="difficulty of the simulated water (simulator.preset; default: the "
                             "mission file's, calm in the shipped ones)")
    parser.add_argument("--mission", type=Path, metavar="FILE",
                        help="mission file (default mission/missions/<framework>.yaml)")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a value in every trial (repeatable)")
    parser.add_argument("--json", type=Path, metavar="FILE",
                        help="also write {\"trials\": [...], \"prediction_accuracy\": x} to FILE "
                             "('-': stdout, instead of the table)")
    parser.add_argument("--logs", type=Path, metavar="DIR",
                        help="write each trial's mission log to DIR/trial-NN.jsonl")


def run(args: argparse.Namespace) -> int:
    from perception.errors import InputError

    from ..trials import format_table, run_trials, table_head, trial_line, write_json

    if args.n < 1:
        raise InputError(f"is {args.n} (expected at least 1 trial)", "--n")
    if args.seed < 0:
        raise InputError(f"is {args.seed} (expected a seed >= 0)", "--seed")
    to_stdout = args.json is not None and str(args.json) == "-"
    if args.seeds is not None:
        return run_seeds(args, parse_seeds(args.seeds), to_stdout)

    # Each row goes to stderr as its trial ends (progress), under the table's head; the
    # whole table then goes to stdout -- but when stdout is that same terminal, only what
    # follows the rows, so a terminal shows every row once.
    shown = not to_stdout and same_terminal(sys.stdout, sys.stderr)

    def progress(trial) -> None:
        head = table_head() + "\n" if trial.trial == 1 else ""
        print(head + trial_line(trial), file=sys.stderr, flush=True)

    report = run_trials(args.n, args.seed, args.framework, args.mission, args.overrides,
                        args.logs, on_trial=progress, preset=args.preset)
    if args.json is not None:
        write_json(report, args.json)
    if not to_stdout:
        print(format_table(report, head=not shown, rows=not shown))
        if args.json is not None:
            print(f"json: {args.json}")
    return 0


def same_terminal(out: IO[str], err: IO[str]) -> bool:
    """Whether ``out`` and ``err`` write to one terminal (the same device)."""
    try:
        if not (out.isatty() and err.isatty()):
            return False
        a, b = os.fstat(out.fileno()), os.fstat(err.fileno())
    except (OSError, ValueError, AttributeError):  # closed, or a stream without a file descriptor
        return False
    return (a.st_dev, a.st_ino, a.st_rdev) == (b.st_dev, b.st_ino, b.st_rdev)


def parse_seeds(text: str) -> list[int]:
    """``0,1,2`` → ``[0, 1, 2]``; one clear error otherwise."""
    from perception.errors import InputError

    try:
        seeds = [int(part) for part in text.split(",")]
    except ValueError:
        raise InputError(f"is {text!r} (expected comma-separated seeds, e.g. 0,1,2)", "--seeds") from None
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise InputError(f"is {text!r} (expected distinct seeds >= 0)", "--seeds")
    return seeds


def run_seeds(args: argparse.Namespace, seeds: list[int], to_stdout: bool) -> int:
    from ..trials import format_seeds, over_seeds, run_trials, trial_line, write_json

    reports = []
    for seed in seeds:
        def progress(trial, seed=seed) -> None:
            print(f"seed {seed} " + trial_line(trial), file=sys.stderr, flush=True)

        logs = args.logs / f"seed-{seed}" if args.logs is not None else None
        reports.append(run_trials(args.n, seed, args.framework, args.mission, args.overrides,
                                  logs, on_trial=progress, preset=args.preset))
    summary = over_seeds(reports)
    if args.json is not None:
        write_json({"seeds": seeds, "reports": reports, **summary}, args.json)
    if not to_stdout:
        print(format_seeds(summary, args.framework, reports[0]["preset"], args.n))
        if args.json is not None:
            print(f"json: {args.json}")
    return 0
