"""Perception benchmark: throughput, latency, training times, decision methods.

Prints, on the default synthetic dataset (``diverid synth`` defaults, or
``--data DIR`` with train.csv/test.csv):

1. filter + ADR + embed + classify throughput in batch (poses/s) per model
   (target ≥ 50,000/s), beside its compute ceiling: the rate if every
   multiply-add the model needs ran at this machine's measured GEMM peak.
   The paper's embedding alone is 706 k multiply-adds per pose, so on the
   2-core reference machine (83 GFLOP/s) no embedded model can pass ~59,000
   poses/s, and a KNN or SVM head over thousands of references lowers that;
2. one F = 50 identification call (target ≤ 1 ms), from ADRs and from
   evidence accumulated frame by frame during collection;
3. on-line training of the six on-line models on 3 divers × 100 frames
   (target < 0.3 s);
4. embedding training: time and epochs of the fast schedule to its best
   held-out accuracy, and of the paper's schedule to reach that accuracy
   (target < 60 s for the default);
5. the decision-method comparison (vote, mean_proba, aggregate, likelihood,
   window) over all models and F;
6. every difficulty preset of ``diverid synth`` over several seeds (each seed
   other people, other data): synth, train (with the cross-session
   calibration), evaluate — per-frame and F = 50 accuracy of All_NN_SVM with
   its chosen method (and what the method most accurate on the held-out
   days, ``diverid train``'s rule before ``identify.method_choice_margin``,
   and ``gaussian`` alone decide), known divers' windows rejected, unknown swimmers
   rejected by the Diver models, the calibration error; beside the plain
   scikit-learn references on the same features in the same run: LDA on
   log-ADRs with summed per-frame log-likelihoods (equal priors; also with
   scikit-learn's default priors, the class frequencies; its confidence also
   calibrated across sessions as ``diverid train`` calibrates the models',
   :func:`calibrated_lda_reference`), an RBF SVC on the
   median log-ADRs of random training windows, and for the open set the
   divers' Mahalanobis distance thresholded across held-out sessions
   (:func:`open_set_reference`). Medians over the seeds. ``--train-sessions
   N`` spreads the same training frames over N days; ``--references-only``
   runs the references alone (no training; the same figures, since each
   seed's data is the same).

Usage::

    python benchmarks/bench_perception.py [--data DIR] [--models DIR] [--paper-epochs N]
    python benchmarks/bench_perception.py --presets-only [--presets clean,realistic,harsh] [--seeds 0,1,2]
                                                [--train-sessions 3]
    python benchmarks/bench_perception.py --references-only [--presets ...] [--seeds ...]

``--models`` reuses a trained directory (skips section 4's full training);
``--paper-epochs`` caps the paper schedule (its full 1,000 epochs take about
an hour on two cores).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from perception.synth import TRAIN_DAYS


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def gemm_peak() -> float:
    """FLOP/s of a large float32 matrix product in torch on all threads (the FMA bound)."""
    import torch

    a, b = torch.randn(4096, 1024), torch.randn(1024, 512)
    t = median_time(lambda: a @ b, 5)
    return 2 * 4096 * 1024 * 512 / t


def multiply_adds(model) -> tuple[float, str]:
    """The fewest multiply-adds per pose a model's embedding and head need, and what they are."""
    parts, total = [], 0.0
    if model.embedding is not None:
        dims = (model.embedding.params.input_dim, *model.embedding.params.hidden_dims,
                model.embedding.params.output_dim)
        emb = sum(a * b for a, b in zip(dims[:-1], dims[1:]))
        total += emb
        parts.append(f"embedding {emb / 1e3:.0f} k")
    head = model.head
    if head.kind == "knn":
        refs, dim = head.X_.shape
        total += refs * dim
        parts.append(f"KNN {refs} refs x {dim}")
    elif head.kind == "svm":
        # each support vector: a distance, then one coefficient per pair its class is in
        sv, dim = head.support_vectors_.shape
        others = len(head.classes_) - 1
        total += sv * (dim + others)
        parts.append(f"SVM {sv} SVs x ({dim} + {others}), exp not counted")
    else:
        total += head.W1_.size + head.W2_.size
        parts.append("softmax net")
    return total, ", ".join(parts)


def load_data(args):
    from perception.datasets import read_keypoint_csv
    from perception.synth import SynthConfig, generate

    if args.data:
        return read_keypoint_csv(Path(args.data) / "train.csv"), read_keypoint_csv(Path(args.data) / "test.csv")
    return generate(SynthConfig())


def bench_embedding_schedules(feats, paper_epochs: int, seed: int) -> None:
    from perception.embedding import EmbeddingModel, encode_labels, stratified_split
    from perception.params import TrainingSchedule

    print("\n4. Embedding training (All set; same 90/10 split, nearest-centroid accuracy on the held-out 10 %)")
    _, yi = encode_labels(feats.subject)
    tr, va = stratified_split(yi, 0.1, np.random.default_rng(seed))
    X, y = feats.adrs, feats.subject
    runs = {}
    for name, schedule, epochs in (("fast", TrainingSchedule.fast(), None),
                                   ("paper", TrainingSchedule.paper(), paper_epochs)):
        curve = []
        start = time.perf_counter()
        model = EmbeddingModel(schedule=schedule, seed=seed, epochs=epochs,
                               callback=lambda e, r: curve.append((e, time.perf_counter() - start,
                                                                   r["val_accuracy"])))
        model.fit(X[tr], y[tr], validation=(X[va], y[va]))
        runs[name] = (curve, time.perf_counter() - start, model)
    fast_curve, fast_total, fast_model = runs["fast"]
    best_epoch, best_time, best_acc = max(fast_curve, key=lambda c: (c[2], -c[0]))
    print(f"   fast : best held-out {best_acc:.4f} at epoch {best_epoch} ({best_time:.1f} s); "
          f"stopped after {len(fast_curve)} epochs, {fast_total:.1f} s in all")
    paper_curve, paper_total, _ = runs["paper"]
    reached = next(((e, t, a) for e, t, a in paper_curve if a >= best_acc - 0.005), None)
    paper_best = max(paper_curve, key=lambda c: c[2])
    if reached:
        print(f"   paper: reached {reached[2]:.4f} (within 0.5 pt of fast) at epoch {reached[0]} ({reached[1]:.1f} s)")
    else:
        print(f"   paper: not within 0.5 pt of {best_acc:.4f} after {len(paper_curve)} epochs "
              f"({paper_total:.1f} s); best {paper_best[2]:.4f} at epoch {paper_best[0]}")
    for e, t, a in paper_curve:
        if e in (1, 10, 50, 100, 200, 500, 1000) or e == len(paper_curve):
            print(f"          epoch {e:4d}: {a:.4f} ({t:.0f} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="directory with train.csv and test.csv (default: generate the default set)")
    parser.add_argument("--models", help="reuse a trained models directory instead of training one")
    parser.add_argument("--paper-epochs", type=int, default=100,
                        help="epochs of the paper schedule in section 4 (default 100; the paper used 1000)")
    parser.add_argument("--skip-schedules", action="store_true", help="skip section 4")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--presets", default="clean,realistic,harsh", help="section 6's presets")
    parser.add_argument("--seeds", default="0,1,2", help="section 6's seeds (the median is reported)")
    parser.add_argument("--train-sessions", type=int, default=TRAIN_DAYS, metavar="N",
                        help=f"section 6's training sessions (days; diverid synth --train-sessions, default {TRAIN_DAYS})")
    parser.add_argument("--presets-only", action="store_true", help="run section 6 alone")
    parser.add_argument("--references-only", action="store_true",
                        help="section 6's scikit-learn references alone (no training: seconds a seed)")
    parser.add_argument("--skip-presets", action="store_true", help="skip section 6")
    parser.add_argument("--json", help="write section 6's per-seed figures to this JSON file")
    parser.add_argument("--param", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                        help="section 6: train with this parameter changed (repeatable), as diverid train --param")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    if args.references_only:
        return bench_references(args)
    if args.presets_only:
        return bench_presets(args)

    from perception.classifiers import MODEL_NAMES
    from perception.evaluation import evaluate
    from perception.features import adr
    from perception.filtering import PoseFilter
    from perception.identify import METHODS
    from perception.kernels import SMALL_BATCH
    from perception.models import ModelSet
    from perception.training import extract_features, train_all, train_online_models

    train, test = load_data(args)
    train_feats, test_feats = extract_features(train), extract_features(test)
    print(f"data: train {len(train)} poses ({len(train_feats)} kept), test {len(test)} poses "
          f"({len(test_feats)} kept), {len(train.subjects)} subjects")
    if args.models:
        models = ModelSet.load(args.models)
        print(f"models: {args.models}")
    else:
        start = time.perf_counter()
        models = train_all(train, seed=args.seed, progress=False)
        info = models.info["embeddings"]
        print(f"models: trained in {time.perf_counter() - start:.1f} s "
              f"(embedding epochs All {info['All']['epochs']}, Diver {info['Diver']['epochs']})")

    # 1. batch throughput --------------------------------------------------------------------
    n = 50_000
    kps = np.concatenate([test.keypoints] * int(np.ceil(n / len(test))))[:n]
    pose_filter = PoseFilter(models.params.filter)
    t_filter = median_time(lambda: adr(kps[pose_filter.mask(kps)]), 3)
    kept = adr(kps[pose_filter.mask(kps)])
    peak = gemm_peak()
    print(f"\n1. Batch throughput on {n} poses ({len(kept)} pass the filter), poses/s (target >= 50,000)")
    print(f"   filter + ADR only: {n / t_filter:10.0f}")
    print(f"   this machine's float32 GEMM peak: {peak / 1e9:.0f} GFLOP/s (torch, all threads); 'ceiling' is the\n"
          f"   rate if the filter took its measured time and every multiply-add ran at that peak")
    print(f"   {'model':<13} {'poses/s':>10} {'ceiling':>10}  multiply-adds per kept pose")
    for name in MODEL_NAMES:
        model = models[name]
        model.predict(kept[:2 * SMALL_BATCH])  # warm up: torch import, tensor views of the arrays
        t = median_time(lambda: model.predict(adr(kps[pose_filter.mask(kps)])), 3)
        macs, what = multiply_adds(model)
        ceiling = n / (t_filter + len(kept) * 2 * macs / peak)
        print(f"   {name:<13} {n / t:10.0f} {ceiling:10.0f}  {macs / 1e3:6.0f} k ({what})")

    # 2. identification latency ----------------------------------------------------------------
    print("\n2. One F=50 identification call, median of 200 (target <= 1 ms)")
    print(f"   {'model':<13}" + "".join(f"{m:>12}" for m in METHODS) + f"{'evidence':>12}")
    frames = test_feats.adrs[test_feats.subject == test_feats.subject[0]][:50]
    for name in MODEL_NAMES:
        row = []
        for m in METHODS:
            ident = models.identifier(name, method=m)
            ident.identify(frames)
            row.append(median_time(lambda: ident.identify(frames), 200))
        ident = models.identifier(name)
        ev = ident.evidence()
        ev.add(frames)
        per_frame = median_time(lambda: ident.evidence().add(frames[:1]), 200)
        decide = median_time(ev.identify, 200)
        print(f"   {name:<13}" + "".join(f"{1e3 * v:10.3f}ms" for v in row)
              + f"{1e3 * decide:10.3f}ms   (+{1e3 * per_frame:.3f} ms per frame at collection, "
              f"{ident.method})")

    # 3. on-line training ----------------------------------------------------------------------
    divers = sorted(s for s, r in test_feats.roles.items() if r == "diver")[:3]
    rows = np.concatenate([np.flatnonzero(test_feats.subject == d)[:100] for d in divers])
    X, y = test_feats.adrs[rows], test_feats.subject[rows]
    train_online_models(X, y, models)
    t_online = median_time(lambda: train_online_models(X, y, models), 5)
    print(f"\n3. On-line training of the six on-line models, {len(divers)} divers x 100 frames: "
          f"{t_online:.3f} s (target < 0.3 s)")

    # 4. embedding schedules -------------------------------------------------------------------
    if not args.skip_schedules:
        bench_embedding_schedules(train_feats, args.paper_epochs, args.seed)

    # 5. decision methods ----------------------------------------------------------------------
    result = evaluate(models, test)
    comp = result["method_comparison"]
    fcs = [str(f) for f in result["frame_counts"]]
    print("\n5. Decision methods, mean accuracy over the models (%)")
    print(f"   {'method':<12}" + "".join(f"{'F=' + f:>8}" for f in fcs) + f"{'mean F>1':>10}")
    for m in METHODS:
        by = comp[m]["by_frames"]
        print(f"   {m:<12}" + "".join(f"{100 * by[f]:8.2f}" if by[f] is not None else "       -" for f in fcs)
              + f"{100 * comp[m]['mean_over_multi_frame']:10.2f}")
    print(f"   best: {comp['best']} (default: {models.params.identify.method})")
    e = result["models"]["All_NN_SVM"]
    print(f"   All_NN_SVM at F={result['identify_frames']} ({e['method']}): "
          f"{100 * e['decision_accuracy'].get(str(result['identify_frames']), float('nan')):.2f} %, "
          f"every subject identified: {e['all_subjects_identified']}")
    s = result["summary"]
    print(f"   embedded vs raw models: per frame {100 * s['embedded']['mean_frame_accuracy']:.2f} vs "
          f"{100 * s['raw']['mean_frame_accuracy']:.2f} %, per decision "
          f"{100 * s['embedded']['mean_decision_accuracy']:.2f} vs {100 * s['raw']['mean_decision_accuracy']:.2f} %")
    if not args.skip_presets:
        bench_presets(args)
    return 0


def reference_lda(X: np.ndarray, subject: np.ndarray, equal_priors: bool = True):
    """The plain reference: scikit-learn's LDA fitted on log-ADRs ``X`` with equal class
    priors, so that its per-frame log-probabilities summed over a window are the summed
    log-likelihoods (plus a constant per frame), which is what the reference stands for. With
    scikit-learn's default priors (``equal_priors=False``: the class frequencies) a
    window's sum adds F times the log-prior and favours whoever kept most frames
    through the pose filter; section 6 reports that variant too."""
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    classes = np.unique(subject)
    priors = np.full(len(classes), 1.0 / len(classes)) if equal_priors else None
    return LinearDiscriminantAnalysis(priors=priors).fit(X, subject)


def sklearn_references(train_feats, test_feats, frames: int, seed: int) -> dict:
    """Plain scikit-learn baselines on the same filtered frames and the same test windows."""
    from sklearn.svm import SVC

    from perception.evaluation import window_indices
    from perception.windows import group_keys, random_windows, window_location

    Xtr, Xte = np.log(train_feats.adrs), np.log(test_feats.adrs)
    idx, owner = window_indices(test_feats, np.arange(len(test_feats)), frames)
    lda = reference_lda(Xtr, train_feats.subject)
    summed = lda.predict_log_proba(Xte)[idx].sum(axis=1)
    frequency_priors = reference_lda(Xtr, train_feats.subject, equal_priors=False)
    summed_with_priors = frequency_priors.predict_log_proba(Xte)[idx].sum(axis=1)
    rng = np.random.default_rng(seed)
    widx, _ = random_windows(group_keys(train_feats.subject, train_feats.session), frames, 100, rng)
    svc = SVC().fit(window_location(Xtr[widx]), train_feats.subject[widx[:, 0]])
    return {"lda_frame": float(lda.score(Xte, test_feats.subject)),
            "lda_summed": float(np.mean(lda.classes_[summed.argmax(axis=1)] == owner)),
            "lda_summed_frequency_priors": float(np.mean(frequency_priors.classes_[summed_with_priors.argmax(axis=1)]
                                                         == owner)),
            "svc_window_median": float(svc.score(window_location(Xte[idx]), owner)),
            **calibrated_lda_reference(train_feats, summed, lda.classes_, owner, frames, seed),
            **open_set_reference(train_feats, test_feats, frames)}


def calibrated_lda_reference(train_feats, summed, classes, owner, frames: int, seed: int) -> dict:
    """The LDA reference's confidence made a posterior as ``diverid train`` makes the
    models': LDA fitted without each calibration fold's held-out day, one temperature
    (:class:`perception.calibration.TemperatureScaling`) fitted on random F-frame
    windows of the held-out days, applied to the test windows' summed log-likelihoods
    ``summed`` ``(W, C)``, columns in ``classes`` order. Reports the known people's windows rejected at
    ``identify.reject_threshold``, the wrong names accepted and the calibration error,
    to set beside the product's (the LDA knows no strangers: no open set)."""
    from perception.calibration import TemperatureScaling, expected_calibration_error, softmax
    from perception.params import PaperParams
    from perception.training import calibration_folds
    from perception.windows import random_windows

    params = PaperParams()
    X = np.log(train_feats.adrs)
    rng = np.random.default_rng(seed)
    logits, truths = [], []
    for fit_rows, held_rows in calibration_folds(train_feats, params)[1]:
        lda = reference_lda(X[fit_rows], train_feats.subject[fit_rows])
        idx, held_owner = random_windows(train_feats.subject[held_rows], frames,
                                         params.identify.calibration_windows_per_subject, rng)
        logits.append(lda.predict_log_proba(X[held_rows])[idx].sum(axis=1))
        truths.append(np.searchsorted(lda.classes_, held_owner))
    scaling = TemperatureScaling().fit(np.concatenate(logits), np.concatenate(truths))
    posterior = softmax(summed / scaling.temperature_)
    right = classes[posterior.argmax(axis=1)] == owner
    confidence = posterior.max(axis=1)
    accepted = confidence >= params.identify.reject_threshold
    return {"lda_known_rejected": float(np.mean(~accepted)),
            "lda_wrong_accepted": float(np.mean(accepted & ~right)),
            "lda_ece": float(expected_calibration_error(confidence, right)),
            "lda_temperature": float(scaling.temperature_)}


def open_set_reference(train_feats, test_feats, frames: int) -> dict:
    """The plain open-set reference of the Diver models: the squared Mahalanobis
    distance of a window's mean log-ADRs to the nearest diver's mean, under the
    pooled within-person covariance of frames (scikit-learn's Ledoit–Wolf); the
    threshold is the 95th percentile of the distances of held-out sessions'
    windows (each training session left out in turn). Reports the known divers'
    and the unknown swimmers' test windows rejected and the ROC AUC."""
    from sklearn.covariance import LedoitWolf
    from sklearn.metrics import roc_auc_score

    from perception.evaluation import window_indices

    divers = train_feats.select(train_feats.role == "diver")
    X = np.log(divers.adrs)

    def fit(rows):
        names = np.unique(divers.subject[rows])
        means = np.array([X[rows & (divers.subject == n)].mean(axis=0) for n in names])
        residuals = X[rows] - means[np.searchsorted(names, divers.subject[rows])]
        return means, LedoitWolf().fit(residuals).precision_

    def distance(model, windows):
        means, precision = model
        diff = windows.mean(axis=1)[:, None, :] - means[None]
        return np.einsum("wcd,de,wce->wc", diff, precision, diff).min(axis=1)

    held = []
    for session in np.unique(divers.session):
        out = divers.session == session
        idx, _ = window_indices(divers, np.flatnonzero(out), frames)
        held.append(distance(fit(~out), X[idx]))
    threshold = float(np.percentile(np.concatenate(held), 95)) if len(held) > 1 else float("inf")
    idx, owner = window_indices(test_feats, np.arange(len(test_feats)), frames)
    scores = distance(fit(np.ones(len(X), dtype=bool)), np.log(test_feats.adrs)[idx])
    known = np.isin(owner, np.unique(divers.subject))
    return {"ref_open_known_rejected": float(np.mean(scores[known] > threshold)),
            "ref_open_unknown_rejected": float(np.mean(scores[~known] > threshold)),
            "ref_open_auc": float(roc_auc_score(~known, scores))}


REFERENCE_KEYS = ("lda_frame", "lda_summed", "lda_summed_frequency_priors", "lda_known_rejected",
                  "lda_wrong_accepted", "lda_ece", "svc_window_median", "ref_open_known_rejected",
                  "ref_open_unknown_rejected", "ref_open_auc")
"""The figures :func:`sklearn_references` returns, as section 6 tabulates them."""


def bench_references(args) -> int:
    """Section 6's plain references alone, on the same data (each seed's data is
    deterministic, so they equal those of a full section-6 run of the same seeds)."""
    import json

    from perception.params import PaperParams
    from perception.synth import generate, preset_config, training_sessions
    from perception.training import extract_features

    presets = [p for p in args.presets.split(",") if p]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    frames = PaperParams().identify.frames
    print(f"\n6. Plain references on the difficulty presets, seeds {seeds}, {args.train_sessions} training "
          f"sessions, F = {frames} (no training of the product)")
    runs = []
    for preset in presets:
        for seed in seeds:
            train, test = generate(preset_config(preset, seed=seed, train=training_sessions(args.train_sessions)))
            run = {"preset": preset, "seed": seed,
                   **sklearn_references(extract_features(train), extract_features(test), frames, seed)}
            runs.append(run)
            print(f"   {preset:<10} seed {seed}: " + ", ".join(f"{k} {100 * run[k]:.1f}" for k in REFERENCE_KEYS),
                  flush=True)
    print(f"\n   medians over seeds {seeds} (range)")
    for preset in presets:
        mine = [r for r in runs if r["preset"] == preset]
        print(f"   {preset:<10} " + ", ".join(
            f"{k} {100 * np.median([r[k] for r in mine]):.1f} ({100 * min(r[k] for r in mine):.0f}-"
            f"{100 * max(r[k] for r in mine):.0f})" for k in REFERENCE_KEYS))
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=2) + "\n")
    return 0


def bench_presets(args) -> int:
    """Section 6: every preset over several seeds, with the scikit-learn references."""
    import json

    from perception.evaluation import evaluate
    from perception.params import PaperParams, override
    from perception.synth import generate, preset_config, training_sessions
    from perception.training import ADVANTAGE_REFERENCE, extract_features, most_accurate_method, train_all

    presets = [p for p in args.presets.split(",") if p]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    print(f"\n6. Difficulty presets, seeds {seeds}, {args.train_sessions} training sessions (median over seeds; "
          "each seed: other people, other data)" + (f"; trained with {', '.join(args.param)}" if args.param else ""))
    runs = []
    for preset in presets:
        for seed in seeds:
            train, test = generate(preset_config(preset, seed=seed,
                                                 train=training_sessions(args.train_sessions)))
            start = time.perf_counter()
            models = train_all(train, params=override(PaperParams(), args.param), seed=seed, progress=False)
            t_train = time.perf_counter() - start
            result = evaluate(models, test)
            f = str(result["identify_frames"])
            e = result["models"]["All_NN_SVM"]
            diver_models = [m for m in result["models"].values() if "open_set" in m]
            # the other choice rule, beside the product's: the most accurate method on the held-out days
            most_accurate = most_accurate_method(models.info["calibration"]["models"]["All_NN_SVM"]["methods"])
            run = {"preset": preset, "seed": seed, "train_s": t_train,
                   "frame": e["frame_accuracy"], "decision": e["decision_accuracy"][f], "method": e["method"],
                   "known_rejected": e["known_rejection_rate"], "ece": e["calibration"][e["method"]]["ece"],
                   "wrong_accepted": e["accepted_wrong_rate"],
                   "windows": e["windows"][f],
                   "most_accurate_method": most_accurate,
                   "most_accurate_decision": e["method_accuracy"][most_accurate][f],
                   "gaussian_decision": e["method_accuracy"][ADVANTAGE_REFERENCE][f],
                   "unknown_rejected_min": min(m["open_set"]["rejection_rate"] for m in diver_models),
                   "unknown_rejected_median": float(np.median([m["open_set"]["rejection_rate"]
                                                               for m in diver_models])),
                   "diver_known_rejected_max": max(m["known_rejection_rate"] for m in diver_models),
                   "auc_min": min(m["open_set"]["roc"]["auc"] for m in diver_models if "roc" in m["open_set"]),
                   "mean_decision_all_models": float(np.mean([m["decision_accuracy"][f]
                                                              for m in result["models"].values()])),
                   # the mission's sequential decision (F, F more while undecided, up to max_frames)
                   "seq_decision": e["sequential"]["decision_accuracy"],
                   "seq_known_rejected": e["sequential"]["known_rejection_rate"],
                   "seq_wrong_accepted": e["sequential"]["accepted_wrong_rate"],
                   "seq_frames": e["sequential"]["mean_frames"],
                   "seq_unknown_rejected_min": min(m["sequential"].get("unknown_rejection_rate", 1.0)
                                                   for m in diver_models if "sequential" in m),
                   **sklearn_references(extract_features(train), extract_features(test),
                                        result["identify_frames"], seed)}
            runs.append(run)
            print(f"   {preset:<10} seed {seed}: All_NN_SVM per frame {100 * run['frame']:.1f} %, F={f} "
                  f"({run['method']}) {100 * run['decision']:.1f} % of {run['windows']} windows, known rejected "
                  f"{100 * run['known_rejected']:.1f} %, wrong accepted {100 * run['wrong_accepted']:.1f} %, ECE {100 * run['ece']:.1f} %; Diver models reject "
                  f"{100 * run['unknown_rejected_min']:.0f}-{100 * max(1e-9, run['unknown_rejected_median']):.0f} % "
                  f"(min-median) of swimmers; sklearn LDA summed {100 * run['lda_summed']:.1f} % "
                  f"({100 * run['lda_summed_frequency_priors']:.1f} % with frequency priors; calibrated "
                  f"across sessions: known rejected {100 * run['lda_known_rejected']:.1f} %, wrong accepted "
                  f"{100 * run['lda_wrong_accepted']:.1f} %, ECE {100 * run['lda_ece']:.1f} %), window SVC "
                  f"{100 * run['svc_window_median']:.1f} %; trained in {t_train:.0f} s", flush=True)
            print(f"   {'':<10}         method rules: most accurate held out ({most_accurate}) "
                  f"{100 * run['most_accurate_decision']:.1f} %, {ADVANTAGE_REFERENCE} alone "
                  f"{100 * run['gaussian_decision']:.1f} %", flush=True)
            print(f"   {'':<10}         open-set reference (divers' Mahalanobis, held-out sessions' 95th "
                  f"percentile): known rejected {100 * run['ref_open_known_rejected']:.1f} %, swimmers rejected "
                  f"{100 * run['ref_open_unknown_rejected']:.1f} %, AUC {run['ref_open_auc']:.3f}", flush=True)
            print(f"   {'':<10}         sequential (F={f}, up to {e['sequential']['max_frames']}): "
                  f"{100 * run['seq_decision']:.1f} %, known rejected {100 * run['seq_known_rejected']:.1f} %, "
                  f"wrong accepted {100 * run['seq_wrong_accepted']:.1f} %, {run['seq_frames']:.0f} frames; "
                  f"Diver models reject >= {100 * run['seq_unknown_rejected_min']:.0f} % of swimmers", flush=True)
    keys = ("frame", "decision", "most_accurate_decision", "gaussian_decision", "known_rejected", "wrong_accepted", "ece", "unknown_rejected_min", "diver_known_rejected_max",
            "auc_min", "mean_decision_all_models", *REFERENCE_KEYS, "seq_decision", "seq_known_rejected", "seq_wrong_accepted", "seq_unknown_rejected_min", "train_s")
    print(f"\n   medians over seeds {seeds}")
    width = {k: max(14, len(k) + 2) for k in keys}
    print(f"   {'preset':<10}" + "".join(f"{k:>{width[k]}}" for k in keys[:-1]) + f"{'train s':>10}")
    for preset in presets:
        mine = [r for r in runs if r["preset"] == preset]
        med = {k: float(np.median([r[k] for r in mine])) for k in keys}
        print(f"   {preset:<10}" + "".join(f"{100 * med[k]:{width[k]}.2f}" for k in keys[:-1])
              + f"{med['train_s']:10.0f}")
    if args.json:
        Path(args.json).write_text(json.dumps(runs, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
