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
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of integers") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError("frame counts must be positive integers")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from perception.evaluation import FRAME_COUNTS
    from perception.identify import AUTO, METHODS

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

    if args.json is not None and args.json.is_dir():
        raise InputError("is a directory (expected a JSON file path)", str(args.json))
    if args.tsne_samples < 5:
        raise InputError(f"is {args.tsne_samples} (expected at least 5 points)", "--tsne-samples")
    models = ModelSet.load(args.models)
    data = read_keypoint_csv(args.data)
    result = evaluate(models, data, frame_counts=args.frames, method=args.method)
    result["models_dir"] = str(args.models)
    print(format_tables(result))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    if args.plots is not None:
        for path in save_plots(result, models, data, args.plots, tsne_samples=args.tsne_samples):
            print(f"wrote {path}")
    return 0
