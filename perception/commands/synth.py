"""``diverid synth --out DIR``: write a synthetic train.csv and test.csv."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

NAME = "synth"
HELP = ("Generate a realistic synthetic keypoint dataset (ANSUR II bodies, posture variation, "
        "pinhole cameras, pose-estimator noise and failures): DIR/train.csv and DIR/test.csv.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from perception.camera import CAMERA_PRESETS
    from perception.synth import SynthConfig

    d = SynthConfig()
    obs = d.observation
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (created if needed)")
    parser.add_argument("--divers", type=int, default=d.n_divers, metavar="N",
                        help=f"number of divers, who wear gear (default {d.n_divers})")
    parser.add_argument("--swimmers", type=int, default=d.n_swimmers, metavar="N",
                        help=f"number of swimmers (default {d.n_swimmers})")
    parser.add_argument("--train-frames", type=int, default=d.train_frames, metavar="N",
                        help=f"training frames per person (default {d.train_frames})")
    parser.add_argument("--test-frames", type=int, default=d.test_frames, metavar="N",
                        help=f"test frames per person (default {d.test_frames})")
    parser.add_argument("--noise", type=float, default=obs.noise_scale, metavar="X",
                        help="keypoint noise SD in units of the COCO OKS scale 2*sigma*s "
                             f"(default {obs.noise_scale})")
    parser.add_argument("--failures", type=float, default=1.0, metavar="X",
                        help="multiply every pose-estimator failure rate (fast arms, swaps, missed "
                             "points, garbage poses) by X; 0 turns failures off (default 1)")
    parser.add_argument("--seed", type=int, default=d.seed, metavar="S",
                        help=f"random seed (default {d.seed})")
    parser.add_argument("--sex", choices=("male", "female"), default=None,
                        help="draw only men or only women (default: anyone)")
    cams = sorted(CAMERA_PRESETS)
    parser.add_argument("--train-camera", choices=cams, default=d.train.camera,
                        help=f"camera of the training session (default {d.train.camera})")
    parser.add_argument("--test-camera", choices=cams, default=d.test.camera,
                        help=f"camera of the test session (default {d.test.camera})")
    parser.add_argument("--train-distance", type=float, nargs=2, default=d.train.distance,
                        metavar=("MIN", "MAX"),
                        help="training camera distance band in metres (default %(default)s)")
    parser.add_argument("--test-distance", type=float, nargs=2, default=d.test.distance,
                        metavar=("MIN", "MAX"),
                        help="test camera distance band in metres (default %(default)s)")


def run(args: argparse.Namespace) -> int:
    from perception.datasets import write_keypoint_csv
    from perception.errors import InputError
    from perception.synth import SynthConfig, generate, with_noise

    base = SynthConfig()
    config = dataclasses.replace(
        base, n_divers=args.divers, n_swimmers=args.swimmers, train_frames=args.train_frames,
        test_frames=args.test_frames, seed=args.seed, sex=args.sex,
        train=dataclasses.replace(base.train, camera=args.train_camera,
                                  distance=tuple(args.train_distance)),
        test=dataclasses.replace(base.test, camera=args.test_camera,
                                 distance=tuple(args.test_distance)))
    try:
        config = with_noise(config, noise_scale=args.noise, failure_scale=args.failures)
        train, test = generate(config)
    except InputError as exc:  # name the command-line option, not the config field
        option = {"n_divers": "--divers", "n_swimmers": "--swimmers", "train_frames": "--train-frames",
                  "test_frames": "--test-frames", "train.distance": "--train-distance",
                  "test.distance": "--test-distance", "noise": "--noise",
                  "failures": "--failures"}.get(exc.location or "", exc.location)
        raise InputError(exc.problem, option) from None
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory (expected an output directory)", str(out))
    out.mkdir(parents=True, exist_ok=True)
    for name, data in (("train", train), ("test", test)):
        path = out / f"{name}.csv"
        write_keypoint_csv(path, data)
        sessions = ",".join(sorted(set(data.session.tolist())))
        print(f"{path}: {len(data)} rows, {len(data.subjects)} subjects "
              f"({config.n_divers} divers, {config.n_swimmers} swimmers), session {sessions}")
    return 0
