"""``diverid evaluate --models MODELS_DIR --data TEST.csv``: the paper's tables and plots."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

NAME = "evaluate"
HELP = ("Evaluate a models directory on a test keypoint dataset: per-frame accuracy of the "
        "embeddings and models, accuracy vs frames per decision, open-set rejection; "
        "optional JSON and PNG plots.")


def _frame_counts(text: str) -> tuple[int, ...]:
    from perception.params import MAX_FRAMES

    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:80]!r} is not a comma-separated list of integers") from None
    if not values or min(values) < 1 or max(values) > MAX_FRAMES:
        raise argparse.ArgumentTypeError(f"frame counts must be integers from 1 to {MAX_FRAMES}")
    return values


def _check_windows(result: dict, frame_counts) -> list[str]:
    """InputError when a model has test frames but no window of any F; notes for F without windows."""
    from perception.errors import InputError

    for name, entry in result["models"].items():
        if entry["frame_accuracy"] is not None and not any(entry["windows"].get(str(f)) for f in frame_counts):
            raise InputError(f"no window of {min(frame_counts)} frames for model {name}: none of its test "
                             f"subjects has that many filtered frames ({entry['test_frames']} in all); "
                             "ask for fewer frames per decision", "--frames")
    return [f"F={f}: no window of {f} frames (no test subject has that many filtered frames)"
            for f in frame_counts if not any(e["windows"].get(str(f)) for e in result["models"].values())]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from perception.identify import AUTO, METHODS
    from perception.windows import FRAME_COUNTS

    parser.add_argument("--models", required=True, type=Path, metavar="MODELS_DIR",
                        help="a directory written by 'diverid train'")
    parser.add_argument("--data", required=True, type=Path, metavar="TEST.csv",
                        help="test keypoint dataset with the same subjects")
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write every figure to this JSON file")
    parser.add_argument("--plots", type=Path, metavar="DIR",
                        help="write accuracy_vs_frames.png and tsne_embeddings.png here")
    parser.add_argument("--frames", type=_frame_counts, default=FRAME_COUNTS, metavar="F1,F2,...",
                        help="frames per decision to tabulate (default %s)" % ",".join(map(str, FRAME_COUNTS)))
    parser.add_argument("--method", choices=(AUTO, *METHODS), default=None,
                        help="decision method to report and to use for the open set (default: the models' "
                             "identify method, 'auto': each model's own, chosen at training)")
    parser.add_argument("--tsne-samples", type=int, default=500, metavar="N",
                        help="points per t-SNE panel (default 500)")


def run(args: argparse.Namespace) -> int:
    from perception.datasets import read_keypoint_csv
    from perception.errors import InputError
    from perception.evaluation import evaluate, format_tables, save_plots
    from perception.models import ModelSet

    for option, path in (("--json", args.json), ("--plots", args.plots)):
        if path is not None and "\x00" in str(path):
            raise InputError("contains a NUL character (expected a path)", option)
    if args.json is not None and args.json.is_dir():
        raise InputError("is a directory (expected a JSON file path)", str(args.json))
    if args.tsne_samples < 5:
        raise InputError(f"is {args.tsne_samples} (expected at least 5 points)", "--tsne-samples")
    models = ModelSet.load(args.models)
    data = read_keypoint_csv(args.data)
    result = evaluate(models, data, frame_counts=args.frames, method=args.method)
    result["models_dir"] = str(args.models)
    notes = _check_windows(result, args.frames)
    print(format_tables(result))
    for note in notes:
        print(note)
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2) + "\n")
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot be written ({getattr(exc, 'strerror', None) or exc})", str(args.json)) from None
        print(f"wrote {args.json}")
    if args.plots is not None:
        try:
            written = save_plots(result, models, data, args.plots, tsne_samples=args.tsne_samples)
        except OSError as exc:
            raise InputError(f"cannot be written ({exc.strerror or exc})", str(args.plots)) from None
        for path in written:
            print(f"wrote {path}")
    return 0
