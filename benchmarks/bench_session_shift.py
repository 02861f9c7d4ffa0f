"""What limits identification across sessions: the plain reference under controlled shifts.

The robot meets its divers on another day than the training footage: people
stand differently (posture habits, :class:`perception.body.PostureParams`
``habit_*``), and the camera is another one, farther and lower. This
benchmark asks how far any decision over F = 50 frames can go on the
project's own presets, by running the plain scikit-learn reference — LDA on
log-ADRs, per-frame log-likelihoods summed over the window, the best plain
method in ``bench_perception.py`` section 6 — on data where one cause of
shift is removed at a time:

1. posture habits scaled by 0, 0.5 and 1 (1: the presets as shipped);
2. the test session made like a training one (the same 720p camera, 1.5–3.5 m,
   camera height 0.6–1.6 m) instead of the robot's 1080p camera at 3–6 m;
3. the 45 ADRs without the ratios of one pair of distances (the forearms —
   foreshortened by elbow flexion, the habit with the largest effect on a
   frontal view —, the thighs, the upper arms), to see which distances carry
   the session shift;
4. the same training frames spread over 3 and 12 days instead of the
   shipped six (``diverid synth --train-sessions``): fewer or more days of
   posture habits.

It prints, per preset, the F = 50 window accuracy of the reference on the
known people's test windows per seed and the median over seeds.

Usage::

    python benchmarks/bench_session_shift.py [--presets realistic,harsh] [--seeds 0,1,2,3,4]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sklearn.discriminant_analysis import LinearDiscriminantAnalysis  # noqa: E402

from perception.evaluation import window_indices  # noqa: E402
from perception.features import AD_INDEX, ADR_PAIRS  # noqa: E402
from perception.synth import TEST_SESSION, generate, preset_config, training_sessions  # noqa: E402
from perception.training import extract_features  # noqa: E402

FRAMES = 50
HABITS = ("habit_arm_abduction_sd", "habit_elbow_flexion_sd", "habit_stance_sd", "habit_torso_lean_sd")
TRAINING_LIKE_TEST = dataclasses.replace(TEST_SESSION, camera="720p", distance=(1.5, 3.5), camera_height=(0.6, 1.6))
DROPPED = {"forearms": ("left_forearm", "right_forearm"), "thighs": ("left_thigh", "right_thigh"),
           "upper arms": ("left_upper_arm", "right_upper_arm")}


def reference_accuracy(config, drop: tuple[str, ...] = ()) -> float:
    """F-frame window accuracy of LDA with summed log-likelihoods on the known people's test windows."""
    train, test = generate(config)
    tr, te = extract_features(train), extract_features(test)
    te = te.select(np.isin(te.subject, np.unique(tr.subject)))
    dropped = {AD_INDEX[name] for name in drop}
    cols = [c for c, (i, j) in enumerate(ADR_PAIRS) if i not in dropped and j not in dropped]
    lda = LinearDiscriminantAnalysis().fit(np.log(tr.adrs[:, cols]), tr.subject)
    idx, owner = window_indices(te, np.arange(len(te)), FRAMES)
    summed = lda.predict_log_proba(np.log(te.adrs[:, cols]))[idx].sum(axis=1)
    return float(np.mean(lda.classes_[summed.argmax(axis=1)] == owner))


def with_habits(config, scale: float):
    def scaled(posture):
        return dataclasses.replace(posture, **{k: getattr(posture, k) * scale for k in HABITS})
    return dataclasses.replace(config, diver_posture=scaled(config.diver_posture),
                               swimmer_posture=scaled(config.swimmer_posture))


def variants(preset: str, seed: int) -> dict[str, float]:
    base = preset_config(preset, seed=seed)
    out = {f"habits x{scale:g}": reference_accuracy(with_habits(base, scale)) for scale in (0.0, 0.5)}
    out["as shipped"] = reference_accuracy(base)
    out["test session like training"] = reference_accuracy(dataclasses.replace(base, test=(TRAINING_LIKE_TEST,)))
    out["both: no habits, like training"] = reference_accuracy(
        dataclasses.replace(with_habits(base, 0.0), test=(TRAINING_LIKE_TEST,)))
    for name, drop in DROPPED.items():
        out[f"without the {name}"] = reference_accuracy(base, drop)
    for days in sorted({3, 6, 12} - {len(base.train)}):
        out[f"{days} training days"] = reference_accuracy(dataclasses.replace(base, train=training_sessions(days)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--presets", default="realistic,harsh")
    parser.add_argument("--seeds", default="0,1,2,3,4")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"Plain reference (LDA on log-ADRs, summed log-likelihoods), F = {FRAMES} window accuracy on the "
          f"known people's test windows, seeds {seeds}")
    for preset in args.presets.split(","):
        table: dict[str, list[float]] = {}
        for seed in seeds:
            for name, value in variants(preset, seed).items():
                table.setdefault(name, []).append(value)
        print(f"\n{preset}")
        for name, values in table.items():
            per_seed = " ".join(f"{100 * v:5.1f}" for v in values)
            print(f"  {name:<32} median {100 * np.median(values):5.1f} %   seeds: {per_seed}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
