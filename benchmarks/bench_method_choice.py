"""How reliable is the decision-method choice ``diverid train`` makes on held-out sessions?

``diverid train`` holds each calibration session out in turn, scores random
F-frame windows of it with every decision method, and gives each model the
method most often right there (``identify.method=auto``). Seven methods
compete on a few hundred windows drawn from a few people and days, so the
winner may win by chance. This benchmark repeats that measurement with the
same folds, models and window counts (its own random stream, so on a given
seed its choice can differ from one training run's) and asks two things:

1. how large each method's held-out advantage over ``gaussian`` (the plain
   reference's own method) is, against its standard error over the
   independent units of the held-out data — (held-out session, person)
   pairs: windows of one person on one day share that day's posture and
   camera;
2. what each method, and two choice rules, give on the robot's test session
   (consecutive F-frame windows of the known people): the most accurate
   method held out (ties: lowest negative log-likelihood; what
   ``identify.method_choice_margin = 0`` nearly gives), and the rule ``diverid train`` now applies
   (:func:`perception.training.choose_method`: keep ``gaussian`` unless
   another method is more accurate held out by more than
   ``identify.method_choice_margin`` standard errors, one by default).

It prints, per preset and seed, each All/Diver NN_SVM model's figures, then
the medians over seeds of the test accuracy each rule gives.

Usage::

    python benchmarks/bench_method_choice.py [--presets clean,realistic,harsh] [--seeds 0,1,2]
        [--models All_NN_SVM,Diver_NN_SVM]

About 3–4 minutes a seed and preset on two cores (the three calibration
folds' models and the final ones are trained).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from perception import training  # noqa: E402
from perception.evaluation import window_indices  # noqa: E402
from perception.identify import COMBINED, COMBINED_OF, METHODS, combine, indexed_method_logits  # noqa: E402
from perception.params import PaperParams  # noqa: E402
from perception.synth import generate, preset_config  # noqa: E402
from perception.windows import random_windows  # noqa: E402

REFERENCE = training.ADVANTAGE_REFERENCE
PARTS = [m for m in METHODS if m != COMBINED]


def held_out_scores(feats, params, models_wanted, seed):
    """``{model: {method: (logits list per fold, truth list, unit list)}}`` on the calibration folds."""
    ident = params.identify
    _, folds = training.calibration_folds(feats, params)
    rng = np.random.default_rng(seed)
    out: dict = {}
    for k, (train_rows, held_rows) in enumerate(folds):
        train_rows = training._subsample(feats, train_rows, ident.calibration_frames_per_subject, rng)
        _, fold_models, _ = training._fit_models(feats.select(train_rows), params, "fast", seed, None, False,
                                                 lambda _line: None, novelty=False)
        held = feats.select(held_rows)
        idx, owner = random_windows(held.subject, ident.frames, ident.calibration_windows_per_subject, rng)
        for name in models_wanted:
            model = fold_models[name]
            known = np.isin(owner, model.classes_)
            [logits] = indexed_method_logits(model, held.adrs, [idx[known]], PARTS)
            entry = out.setdefault(name, {"logits": {m: [] for m in PARTS}, "truth": [], "unit": []})
            for method, values in logits.items():
                entry["logits"][method].append(values)
            entry["truth"].append(np.searchsorted(model.classes_, owner[known]))
            entry["unit"].append(np.char.add(f"{k}:", owner[known].astype(str)))
    return out


def with_combined(logits: dict, temperatures: dict, model, frames: int) -> dict:
    return {**logits, COMBINED: combine(model, {m: logits[m] for m in COMBINED_OF}, frames, temperatures)}


def seed_figures(preset: str, seed: int, models_wanted: list[str]) -> dict:
    params = PaperParams()
    frames = params.identify.frames
    train, test = generate(preset_config(preset, seed=seed))
    feats = training.extract_features(train, params)
    held = held_out_scores(feats, params, models_wanted, seed)
    _, models, _ = training._fit_models(feats, params, "fast", seed, None, False, lambda _line: None,
                                        novelty=False)
    te = training.extract_features(test, params)
    figures = {}
    for name in models_wanted:
        entry = held[name]
        truth, unit = np.concatenate(entry["truth"]), np.concatenate(entry["unit"])
        pooled = {m: np.concatenate(v) for m, v in entry["logits"].items()}
        # the held-out figures as diverid train computes them (temperature, accuracy, NLL)
        calibrated = {m: training._calibrated([v], [truth]) for m, v in pooled.items()}
        temps = {m: calibrated[m]["temperature"] for m in COMBINED_OF}
        pooled = with_combined(pooled, temps, models[name], frames)
        calibrated[COMBINED] = training._calibrated([pooled[COMBINED]], [truth])
        correct = {m: np.argmax(v, axis=1) == truth for m, v in pooled.items()}
        edges = training.method_advantages({m: [v] for m, v in pooled.items()}, [truth], [unit])
        advantage = {m: (e["mean"], e["se"]) for m, e in edges.items()}
        model = models[name]
        rows = np.flatnonzero(np.isin(te.subject, model.classes_))
        idx, owner = window_indices(te, rows, frames)
        [test_logits] = indexed_method_logits(model, te.adrs, [idx], PARTS)
        test_logits = with_combined(test_logits, temps, model, frames)
        test_truth = np.searchsorted(model.classes_, owner)
        test_acc = {m: float(np.mean(np.argmax(v, axis=1) == test_truth)) for m, v in test_logits.items()}
        most_accurate = training.most_accurate_method(calibrated)
        chosen = training.choose_method(calibrated, edges, params.identify.method_choice_margin)
        figures[name] = {"held": {m: float(c.mean()) for m, c in correct.items()}, "advantage": advantage,
                         "units": edges[REFERENCE]["units"], "test": test_acc, "most_accurate": most_accurate,
                         "chosen": chosen}
    return figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--presets", default="clean,realistic,harsh")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--models", default="All_NN_SVM,Diver_NN_SVM")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    wanted = args.models.split(",")
    print(f"Decision-method choice on held-out sessions against the robot's test session, F = "
          f"{PaperParams().identify.frames}; advantage over {REFERENCE} +- its standard error over "
          f"(held-out session, person) units")
    for preset in args.presets.split(","):
        rules: dict[str, dict[str, list[float]]] = {}
        for seed in seeds:
            for name, fig in seed_figures(preset, seed, wanted).items():
                print(f"\n{preset} seed {seed} {name} ({fig['units']} held-out units): most accurate -> "
                      f"{fig['most_accurate']}, margin rule -> {fig['chosen']}")
                for method in fig["held"]:
                    gain, se = fig["advantage"][method]
                    print(f"  {method:<11} held out {100 * fig['held'][method]:5.1f} %  advantage "
                          f"{100 * gain:+6.1f} +- {100 * se:4.1f}   test {100 * fig['test'][method]:5.1f} %")
                by_rule = rules.setdefault(name, {"most accurate": [], "margin rule": [], REFERENCE: []})
                by_rule["most accurate"].append(fig["test"][fig["most_accurate"]])
                by_rule["margin rule"].append(fig["test"][fig["chosen"]])
                by_rule[REFERENCE].append(fig["test"][REFERENCE])
        print(f"\n{preset}: test accuracy at F = 50, median over seeds {seeds} (per seed)")
        for name, by_rule in rules.items():
            for rule, values in by_rule.items():
                per_seed = " ".join(f"{100 * v:5.1f}" for v in values)
                print(f"  {name:<13} {rule:<13} {100 * np.median(values):5.1f} %   ({per_seed})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
