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
    from perception.synth import DEFAULT_PRESET, PRESETS, TRAIN_SETUPS, SynthConfig

    d = SynthConfig()
    parser.add_argument("--out", required=True, type=Path, metavar="DIR",
                        help="output directory (created if needed)")
    parser.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET,
                        help="difficulty: " + "; ".join(f"{p.name}: {p.summary}" for p in PRESETS.values())
                             + f" (default {DEFAULT_PRESET})")
    parser.add_argument("--divers", type=int, default=d.n_divers, metavar="N",
                        help=f"number of divers, who wear gear (default {d.n_divers})")
    parser.add_argument("--swimmers", type=int, default=d.n_swimmers, metavar="N",
                        help=f"number of swimmers (default {d.n_swimmers})")
    parser.add_argument("--train-frames", type=int, default=d.train_frames, metavar="N",
                        help=f"training frames per person, shared among the training "
                             f"sessions (default {d.train_frames})")
    parser.add_argument("--train-sessions", type=int, default=len(d.train), metavar="N",
                        help=f"training sessions (days, each with the people's own posture of the day), "
                             f"cycling through the {len(TRAIN_SETUPS)} set-ups near / farther / lower "
                             f"(default {len(d.train)})")
    parser.add_argument("--test-frames", type=int, default=d.test_frames, metavar="N",
                        help=f"test frames per person (default {d.test_frames})")
    parser.add_argument("--noise", type=float, default=None, metavar="X",
                        help="keypoint noise SD in units of the COCO OKS scale 2*sigma*s "
                             "(default: the preset's)")
    parser.add_argument("--failures", type=float, default=None, metavar="X",
                        help="multiply every pose-estimator failure rate (fast arms, swaps, missed "
                             "points, garbage poses) by X; 0 turns failures off (default: the preset's)")
    parser.add_argument("--seed", type=int, default=d.seed, metavar="S",
                        help=f"random seed (default {d.seed})")
    parser.add_argument("--sex", choices=("male", "female"), default=None,
                        help="draw only men or only women (default: anyone)")
    cams = sorted(CAMERA_PRESETS)
    parser.add_argument("--train-camera", choices=cams, default=None,
                        help=f"camera of every training session (default {d.train[0].camera})")
    parser.add_argument("--test-camera", choices=cams, default=None,
                        help=f"camera of the test session (default {d.test[0].camera})")
    parser.add_argument("--train-distance", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help="camera distance band of every training session in metres (default: "
                             + ", ".join(f"{s.distance[0]:g}-{s.distance[1]:g}" for s in d.train) + ")")
    parser.add_argument("--test-distance", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help="test camera distance band in metres (default "
                             + ", ".join(f"{s.distance[0]:g}-{s.distance[1]:g}" for s in d.test) + ")")


def _sessions(sessions, camera, distance):
    changes = {}
    if camera is not None:
        changes["camera"] = camera
    if distance is not None:
        changes["distance"] = tuple(distance)
    return tuple(dataclasses.replace(s, **changes) for s in sessions)


def run(args: argparse.Namespace) -> int:
    from perception.datasets import write_keypoint_csv
    from perception.errors import InputError
    from perception.synth import SynthConfig, generate, preset_config, training_sessions

    base = SynthConfig()
    try:
        train_sessions = training_sessions(args.train_sessions)
        config = preset_config(
            args.preset, args.noise, args.failures, n_divers=args.divers, n_swimmers=args.swimmers, train_frames=args.train_frames,
            test_frames=args.test_frames, seed=args.seed, sex=args.sex,
            train=_sessions(train_sessions, args.train_camera, args.train_distance),
            test=_sessions(base.test, args.test_camera, args.test_distance))
        train, test = generate(config)
    except InputError as exc:  # name the command-line option, not the config field
        location = exc.location or ""
        split = location.split("[")[0].split(".")[0]
        option = {"n_divers": "--divers", "n_swimmers": "--swimmers", "train_frames": "--train-frames",
                  "test_frames": "--test-frames", "noise": "--noise", "failures": "--failures",
                  "preset": "--preset", "train_sessions": "--train-sessions"}.get(location)
        if option is None and location.endswith(".distance") and split in ("train", "test"):
            option = f"--{split}-distance"
        raise InputError(exc.problem, option or location) from None
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a directory (expected an output directory)", str(out))
    out.mkdir(parents=True, exist_ok=True)
    for name, data in (("train", train), ("test", test)):
        path = out / f"{name}.csv"
        write_keypoint_csv(path, data)
        sessions = ",".join(sorted(set(data.session.tolist())))
        print(f"{path}: {len(data)} rows, {len(data.subjects)} subjects "
              f"({config.n_divers} divers, {config.n_swimmers} swimmers), preset {args.preset}, "
              f"session{'s' if ',' in sessions else ''} {sessions}")
    return 0
