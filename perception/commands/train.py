"""``diverid train --data TRAIN.csv --out MODELS_DIR``: train the embeddings and the 10 models."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "train"
HELP = ("Train the two embedding networks (All, Diver) and the paper's 10 identification models "
        "on a keypoint dataset, and save them to a models directory.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, type=Path, metavar="TRAIN.csv",
                        help="training keypoint dataset (see perception/datasets.py for the format)")
    parser.add_argument("--out", required=True, type=Path, metavar="MODELS_DIR",
                        help="directory to write the models to (created if needed)")
    parser.add_argument("--schedule", choices=("fast", "paper"), default="fast",
                        help="embedding training schedule: 'fast' (default: semi-hard mining, Adam, "
                             "early stopping) or 'paper' (SGD lr 5e-4, batch 512, 1000 epochs)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--epochs", type=int, default=None, metavar="N",
                        help="override the schedule's number of embedding epochs")
    parser.add_argument("--param", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                        help="override a paper parameter of perception/params.py, e.g. filter.hw_min=12, "
                             "embedding.margin=0.2, embedding.batch_size=256, classifier.knn_k=7, "
                             "identify.frames=25 (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")


def run(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    from perception.datasets import read_keypoint_csv
    from perception.errors import InputError
    from perception.params import PaperParams, override
    from perception.training import train_all

    from perception.params import InvalidParameter, TrainingSchedule

    if args.epochs is not None:
        try:
            TrainingSchedule(epochs=args.epochs)
        except InvalidParameter as exc:
            raise InputError(f"is {args.epochs} (expected {exc.expected} epochs)", "--epochs") from None
    if not 0 <= args.seed < 2 ** 63:
        raise InputError(f"is {args.seed} (expected an integer from 0 to 2**63 - 1)", "--seed")
    if "\x00" in str(args.out):
        raise InputError("contains a NUL character (expected a directory path)", "--out")
    if args.out.exists() and not args.out.is_dir():
        raise InputError("exists and is not a directory (expected a models directory)", str(args.out))
    params = override(PaperParams(), args.param)
    data = read_keypoint_csv(args.data, min_subjects=2)
    print(f"training on {args.data}: {len(data)} poses, {len(data.subjects)} subjects")
    models = train_all(data, params, schedule=args.schedule, seed=args.seed, epochs=args.epochs,
                       progress=not args.no_progress, log=print if args.no_progress else tqdm.write)
    path = models.save(args.out)
    print(f"saved {len(models.models)} models and {len(models.embeddings)} embeddings to {path}")
    return 0
