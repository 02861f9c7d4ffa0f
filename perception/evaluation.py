"""Evaluating a trained model set the way the paper reports it.

- Table III: per-frame accuracy of the two embeddings (nearest class centroid)
  and of every model, on the training set (stored at training time) and on
  the test set.
- Accuracy as a function of the number of frames per decision F (1, 10, 25,
  50, 100): every test subject's filtered frames, in recording order, are cut
  into consecutive non-overlapping windows of F frames; each window is one
  decision. Measured for every decision method of :mod:`perception.identify`,
  each with its calibrated confidence; ``decision_accuracy`` is the model's
  own (chosen) method.
- Calibration: at F = ``identify.frames``, the expected calibration error and
  the reliability table of every method's confidence.
- Open set: the Diver models never saw the swimmers; their windows should be
  rejected ("none of the known divers"). Reported as the rejection rate of
  the identifier (confidence below ``reject_threshold`` or novelty above
  ``reject_novelty``), and of each rule alone, next to the rates at which
  known people are wrongly rejected, and as the ROC of the distance rule
  (known windows kept against unknown windows rejected, its AUC, and the
  default threshold's operating point).

:func:`evaluate` returns a JSON-ready dict; :func:`format_tables` prints it;
:func:`save_plots` draws the t-SNE of the embeddings and accuracy vs F.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .model_names import MODEL_SPECS
from .datasets import KeypointDataset
from .errors import InputError
from .calibration import expected_calibration_error, reliability, softmax
from .identify import AUTO, METHODS, Identifier, available_methods, method_logits, resolve_method, temperature_of
from .models import ModelSet
from .novelty import calibration_of
from .training import FeatureSet, extract_features
from .windows import FRAME_COUNTS


def window_indices(features: FeatureSet, rows: np.ndarray, frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Consecutive windows of ``frames`` rows per subject, in (session, frame) order.

    Args:
        rows: indices into ``features`` to draw from.

    Returns:
        ``(idx (W, frames) int, subject (W,) str)``; a subject's last partial
        window is dropped.
    """
    windows, owners = [], []
    for subject in np.unique(features.subject[rows]):
        mine = rows[features.subject[rows] == subject]
        order = mine[np.lexsort((features.frame[mine], features.session[mine]))]
        n = len(order) // frames
        if n:
            windows.append(order[:n * frames].reshape(n, frames))
            owners.append(np.full(n, subject))
    if not windows:
        return np.zeros((0, frames), dtype=int), np.zeros(0, dtype=str)
    return np.concatenate(windows), np.concatenate(owners)


def _rejections(confidence: np.ndarray, novelty, threshold: float, reject_novelty) -> dict:
    by_confidence = confidence < threshold
    out = {"by_confidence": float(by_confidence.mean())}
    if novelty is not None and reject_novelty is not None:
        by_novelty = novelty > reject_novelty
        out.update(by_novelty=float(by_novelty.mean()), rate=float((by_confidence | by_novelty).mean()),
                   novelty_median=float(np.median(novelty)))
    else:
        out.update(by_novelty=None, rate=out["by_confidence"],
                   novelty_median=None if novelty is None else float(np.median(novelty)))
    return out


def rejection_roc(known_novelty: np.ndarray, unknown_novelty: np.ndarray, reject_novelty) -> dict:
    """ROC of the distance rule: known windows kept against unknown windows rejected.

    Returns the AUC (the chance a random unknown window scores farther than
    a random known one), the curve at every threshold (``kept`` = known
    windows kept, ``rejected`` = unknown windows rejected) and the operating
    point of ``reject_novelty``.
    """
    from sklearn.metrics import roc_auc_score, roc_curve

    truth = np.concatenate([np.zeros(len(known_novelty)), np.ones(len(unknown_novelty))])
    scores = np.concatenate([known_novelty, unknown_novelty])
    fpr, tpr, thresholds = roc_curve(truth, scores)
    out = {"auc": float(roc_auc_score(truth, scores)),
           "curve": [{"threshold": float(t), "known_kept": float(1 - f), "unknown_rejected": float(r)}
                     for f, r, t in zip(fpr, tpr, thresholds) if np.isfinite(t)]}
    if reject_novelty is not None:
        out["operating_point"] = {"threshold": float(reject_novelty),
                                  "known_kept": float(np.mean(known_novelty <= reject_novelty)),
                                  "unknown_rejected": float(np.mean(unknown_novelty > reject_novelty))}
    return out


def decision_lengths(frames: int, max_frames: int) -> list[int]:
    """The frame counts a sequential decision decides at: F, 2F, 3F... and ``max_frames``
    (as DATA_COLLECTION extends its collection F frames at a time)."""
    lengths = list(range(frames, max_frames + 1, frames))
    if lengths[-1] != max_frames:
        lengths.append(max_frames)
    return lengths


def sequential_decisions(identifier: Identifier, adrs, proba, features, blocks: np.ndarray) -> dict:
    """The mission's sequential decision on consecutive frames ``blocks`` ``(W, max_frames)``:
    decide on the first F, extend by F while undecided (:meth:`Identifier.decisive`).

    Returns ``best``, ``confidence``, ``accepted`` (W,) of the decision taken (as
    :meth:`Identifier.identify` would: named only when clearly known) and
    ``frames`` (W,), the frames it took. Vectorised: one batched decision per length.
    """
    p = identifier.params
    W = len(blocks)
    out = {"best": np.zeros(W, dtype=int), "confidence": np.zeros(W), "accepted": np.zeros(W, dtype=bool),
           "frames": np.zeros(W, dtype=int)}
    open_ = np.ones(W, dtype=bool)
    for n in decision_lengths(p.frames, blocks.shape[1]):
        rows = np.flatnonzero(open_)
        if not len(rows):
            break
        sub = blocks[rows, :n]
        best, confidence, _, novelty = identifier.decide_with_novelty(adrs[sub], proba[sub], features[sub])
        accepted = np.asarray(identifier.accepts(confidence, novelty))
        take = np.asarray(identifier.decisive(confidence, novelty, np.full(len(rows), n)))
        take |= n >= blocks.shape[1]
        chosen = rows[take]
        out["best"][chosen], out["confidence"][chosen] = best[take], confidence[take]
        out["accepted"][chosen], out["frames"][chosen] = accepted[take], n
        open_[chosen] = False
    return out


def evaluate(models: ModelSet, test: KeypointDataset, frame_counts=FRAME_COUNTS,
             method: str | None = None) -> dict:
    """Score every model of ``models`` on ``test``.

    Args:
        models: a trained :class:`ModelSet`.
        test: labelled keypoints (its subjects must be known to the models).
        frame_counts: the F values of the accuracy-vs-frames table.
        method: decision method reported as ``decision_accuracy`` and used for
            the open set (default: the models' ``params.identify.method``,
            ``"auto"``: each model's chosen one); all methods are measured.

    Raises:
        InputError: every pose filtered out, or test subjects none of the
            models was trained on.
    """
    params = models.params
    method = method or params.identify.method
    if method not in (AUTO, *METHODS):
        raise InputError(f"unknown decision method {method!r} (expected {AUTO!r} or one of {METHODS})",
                         "--method")
    feats = extract_features(test, params)
    known_all = set(map(str, models.labels))
    unknown = sorted(set(feats.subject.tolist()) - known_all)
    if unknown:
        raise InputError(f"test subject(s) {unknown} are unknown to the models (trained on "
                         f"{sorted(known_all)}); evaluate on the people the models were trained on",
                         test.source)
    all_rows = np.arange(len(feats))
    id_frames = params.identify.frames
    threshold = params.identify.reject_threshold
    reject_novelty = params.identify.reject_novelty
    result = {"data": test.source, "decision_method": method, "frame_counts": list(frame_counts),
              "identify_frames": id_frames, "reject_threshold": threshold, "reject_novelty": reject_novelty,
              "filter": feats.report.to_dict(), "embeddings": {}, "models": {},
              "calibration": models.info.get("calibration", {}).get("basis")}
    for set_name, emb in models.embeddings.items():
        rows = np.isin(feats.subject, emb.classes_)
        stored = models.info.get("embeddings", {}).get(set_name, {})
        result["embeddings"][set_name] = {
            "train_accuracy": stored.get("train_accuracy"),
            "test_accuracy": emb.score(feats.adrs[rows], feats.subject[rows]) if rows.any() else None,
            "test_frames": int(rows.sum())}
    for name, model in models.models.items():
        classes = model.classes_
        known = np.isin(feats.subject, classes)
        rows = all_rows[known]
        try:
            chosen = resolve_method(model, method)
        except ValueError as exc:
            raise InputError(f"{exc} (model {name})", "--method") from None
        methods = available_methods(model)
        entry = {"train_accuracy": models.info.get("models", {}).get(name, {}).get("train_accuracy"),
                 "method": chosen, "frame_accuracy": None, "decision_accuracy": {},
                 "method_accuracy": {m: {} for m in methods}, "calibration": {}, "windows": {},
                 "subject_accuracy": {}, "test_frames": int(known.sum())}
        result["models"][name] = entry
        if not known.any():
            continue
        # per-frame probabilities and head features once, for every row (windows index into them)
        proba, features = model.predict_proba_and_features(feats.adrs)
        truth = np.searchsorted(classes, feats.subject[rows])
        entry["frame_accuracy"] = float(np.mean(np.argmax(proba[rows], axis=1) == truth))
        for f in frame_counts:
            idx, owner = window_indices(feats, rows, f)
            entry["windows"][str(f)] = int(len(idx))
            if not len(idx):
                for m in methods:
                    entry["method_accuracy"][m][str(f)] = None
                continue
            owner_idx = np.searchsorted(classes, owner)
            windows, window_proba, window_features = feats.adrs[idx], proba[idx], features[idx]
            for m in methods:
                logits = method_logits(model, m, windows, window_proba, window_features)
                posterior = softmax(logits / temperature_of(model, m, f))
                correct = np.argmax(posterior, axis=1) == owner_idx
                entry["method_accuracy"][m][str(f)] = float(correct.mean())
                if f == id_frames:
                    confidence = posterior.max(axis=1)
                    entry["calibration"][m] = {
                        "ece": expected_calibration_error(confidence, correct),
                        "mean_confidence": float(confidence.mean()),
                        "reliability": reliability(confidence, correct)}
        entry["decision_accuracy"] = dict(entry["method_accuracy"][chosen])
        # the mission's setting: F = identify.frames with the chosen method
        identifier = Identifier(model, params.identify, chosen)
        novelty_of = calibration_of(model)
        idx, owner = window_indices(feats, rows, id_frames)
        known_novelty = None
        if len(idx):
            best, confidence, accepted, known_novelty = identifier.decide_with_novelty(
                feats.adrs[idx], proba[idx], features[idx])
            correct = best == np.searchsorted(classes, owner)
            entry["subject_accuracy"] = {s: float(correct[owner == s].mean()) for s in np.unique(owner)}
            known_rej = _rejections(confidence, known_novelty, threshold, reject_novelty)
            entry["known_rejection_rate"] = known_rej["rate"]
            entry["known_rejection"] = known_rej
            # the worst outcome for a known person: a wrong name, accepted (the robot obeys the wrong diver)
            entry["accepted_wrong_rate"] = float(np.mean(accepted & ~correct))
            if known_novelty is None and novelty_of is not None:
                known_novelty = novelty_of.score(feats.adrs[idx])
        max_frames = params.identify.max_frames
        seq_blocks, seq_owner = window_indices(feats, rows, max_frames)
        if max_frames > id_frames and len(seq_blocks):
            seq = sequential_decisions(identifier, feats.adrs, proba, features, seq_blocks)
            correct = seq["best"] == np.searchsorted(classes, seq_owner)
            entry["sequential"] = {"max_frames": max_frames, "blocks": int(len(seq_blocks)),
                                   "decision_accuracy": float(correct.mean()),
                                   "known_rejection_rate": float(np.mean(~seq["accepted"])),
                                   "accepted_wrong_rate": float(np.mean(seq["accepted"] & ~correct)),
                                   "mean_frames": float(seq["frames"].mean()),
                                   # calibrated per window length, whatever length the decision took
                                   "ece": expected_calibration_error(seq["confidence"], correct)}
        subj = entry["subject_accuracy"]
        entry["all_subjects_identified"] = bool(subj) and all(v == 1.0 for v in subj.values())
        # open set: people this model was not trained on
        others = all_rows[~known]
        if len(others):
            idx, owner = window_indices(feats, others, id_frames)
            if len(idx):
                _, confidence, _, novelty = identifier.decide_with_novelty(feats.adrs[idx], proba[idx],
                                                                           features[idx])
                if novelty is None and novelty_of is not None:
                    novelty = novelty_of.score(feats.adrs[idx])
                rej = _rejections(confidence, novelty, threshold, reject_novelty)
                entry["open_set"] = {"unknown_subjects": sorted(set(owner.tolist())),
                                     "windows": int(len(idx)), "rejection_rate": rej["rate"],
                                     "rejection_by_confidence": rej["by_confidence"],
                                     "rejection_by_novelty": rej["by_novelty"],
                                     "novelty_median": rej["novelty_median"]}
                if novelty is not None and known_novelty is not None and len(known_novelty):
                    entry["open_set"]["roc"] = rejection_roc(known_novelty, novelty, reject_novelty)
            seq_blocks, _ = window_indices(feats, others, max_frames)
            if "sequential" in entry and len(seq_blocks):
                seq = sequential_decisions(identifier, feats.adrs, proba, features, seq_blocks)
                entry["sequential"]["unknown_rejection_rate"] = float(np.mean(~seq["accepted"]))
                entry["sequential"]["unknown_mean_frames"] = float(seq["frames"].mean())
    result["method_comparison"] = _method_comparison(result, frame_counts)
    result["summary"] = _summary(result)
    return result


def _method_comparison(result: dict, frame_counts) -> dict:
    """Mean accuracy of each decision method over models, per F and over F > 1."""
    table = {}
    for m in METHODS:
        per_f = {}
        for f in frame_counts:
            vals = [e["method_accuracy"].get(m, {}).get(str(f)) for e in result["models"].values()]
            vals = [v for v in vals if v is not None]
            per_f[str(f)] = float(np.mean(vals)) if vals else None
        multi = [v for f, v in per_f.items() if int(f) > 1 and v is not None]
        table[m] = {"by_frames": per_f, "mean_over_multi_frame": float(np.mean(multi)) if multi else None}
    ranked = sorted((v["mean_over_multi_frame"] or 0.0, m) for m, v in table.items())
    table["best"] = ranked[-1][1]
    return table


def _summary(result: dict) -> dict:
    """Embedded (NN) vs raw-ADR models, mean per-frame and per-decision accuracy."""
    groups = {"raw": [], "embedded": []}
    for name, e in result["models"].items():
        if e["frame_accuracy"] is None:
            continue
        groups["embedded" if MODEL_SPECS[name].embedded else "raw"].append(e)
    out = {}
    for g, entries in groups.items():
        if not entries:
            continue
        decisions = [[v for v in e["decision_accuracy"].values() if v is not None] for e in entries]
        decisions = [float(np.mean(d)) for d in decisions if d]  # a model with no window of any F has none
        out[g] = {"mean_frame_accuracy": float(np.mean([e["frame_accuracy"] for e in entries])),
                  "mean_decision_accuracy": float(np.mean(decisions)) if decisions else None}
    return out


def _pct(value) -> str:
    return "   -  " if value is None else f"{100 * value:6.2f}"


def format_tables(result: dict) -> str:
    """The paper-style tables as text."""
    lines = [f"test data: {result['data']}",
             f"filtered poses: kept {result['filter']['kept']} of {result['filter']['total']}", ""]
    embs = result["embeddings"]
    if embs:
        names = list(embs)
        lines.append("Embedding network (nearest-centroid accuracy, %)")
        lines.append("  " + " " * 18 + "".join(f"{n:>10}" for n in names))
        lines.append("  Training accuracy " + "".join(f"{_pct(embs[n]['train_accuracy']):>10}" for n in names))
        lines.append("  Testing accuracy  " + "".join(f"{_pct(embs[n]['test_accuracy']):>10}" for n in names))
        lines.append("")
    fcs = [str(f) for f in result["frame_counts"]]
    lines.append(f"Models: per-frame accuracy and accuracy of decisions over F frames (%), method "
                 f"{result['decision_method']}" + (f" (calibrated {result['calibration']})"
                                                   if result.get("calibration") else " (uncalibrated)"))
    header = (f"  {'model':<13}{'method':>11}{'train':>8}{'test':>8}" + "".join(f"{'F=' + f:>8}" for f in fcs)
              + f"{'known rejected':>16}{'wrong accepted':>16}")
    lines += [header, "  " + "-" * (len(header) - 2)]
    for name, e in result["models"].items():
        lines.append(f"  {name:<13}{e['method']:>11}{_pct(e['train_accuracy']):>8}{_pct(e['frame_accuracy']):>8}"
                     + "".join(f"{_pct(e['decision_accuracy'].get(f)):>8}" for f in fcs)
                     + f"{_pct(e.get('known_rejection_rate')):>16}{_pct(e.get('accepted_wrong_rate')):>16}")
    lines.append(f"  (at F={result['identify_frames']}, of the model's own people's windows: known rejected = "
                 "called nobody known; wrong accepted = another known person's name, not rejected)")
    lines.append("")
    f_id = result["identify_frames"]
    lines.append(f"Confidence calibration at F={f_id}: expected calibration error per method (%, 0 = the "
                 "confidence is the chance of being right)")
    lines.append(f"  {'model':<13}" + "".join(f"{m:>12}" for m in METHODS))
    for name, e in result["models"].items():
        cal = e.get("calibration", {})
        lines.append(f"  {name:<13}" + "".join(f"{_pct(cal[m]['ece'] if m in cal else None):>12}" for m in METHODS))
    lines.append("")
    comp = result["method_comparison"]
    lines.append("Decision methods: mean accuracy over models (%)")
    lines.append(f"  {'method':<12}" + "".join(f"{'F=' + f:>8}" for f in fcs) + f"{'mean F>1':>10}")
    for m in METHODS:
        row = comp[m]
        lines.append(f"  {m:<12}" + "".join(f"{_pct(row['by_frames'].get(f)):>8}" for f in fcs)
                     + f"{_pct(row['mean_over_multi_frame']):>10}")
    lines.append(f"  best measured: {comp['best']}")
    lines.append("")
    open_rows = [(n, e) for n, e in result["models"].items() if "open_set" in e]
    if open_rows:
        lines.append(f"Open set at F={result['identify_frames']} (confidence < {result['reject_threshold']} "
                     f"or novelty > {result.get('reject_novelty')}): people rejected (%)")
        lines.append(f"  {'model':<13}{'unknown':>8}{'known':>8}   unknown by confidence / by distance   "
                     "known by confidence / by distance")
        for name, e in open_rows:
            o, k = e["open_set"], e.get("known_rejection", {})
            lines.append(f"  {name:<13}{_pct(o['rejection_rate']):>8}{_pct(e.get('known_rejection_rate')):>8}"
                         f"   {_pct(o.get('rejection_by_confidence')):>8} / {_pct(o.get('rejection_by_novelty')):<8}"
                         f"{'':14}{_pct(k.get('by_confidence')):>8} / {_pct(k.get('by_novelty'))}")
        lines.append("  unknown: " + ", ".join(open_rows[0][1]["open_set"]["unknown_subjects"]))
        roc_rows = [(n, e["open_set"]["roc"]) for n, e in open_rows if "roc" in e["open_set"]]
        if roc_rows:
            lines.append("  distance rule, known windows kept vs unknown rejected: AUC, and at the default "
                         "threshold")
            for name, roc in roc_rows:
                point = roc.get("operating_point")
                lines.append(f"  {name:<13} AUC {roc['auc']:.3f}" + (
                    f"   at {point['threshold']:g}: known kept {_pct(point['known_kept']).strip()} %, "
                    f"unknown rejected {_pct(point['unknown_rejected']).strip()} %" if point else ""))
        lines.append("")
    seq_rows = [(n, e["sequential"]) for n, e in result["models"].items() if "sequential" in e]
    if seq_rows:
        lines.append(f"Sequential decision (the mission's): F={result['identify_frames']} frames, F more while "
                     f"undecided, at most {seq_rows[0][1]['max_frames']}; blocks of consecutive frames (%)")
        lines.append(f"  {'model':<13}{'decision':>10}{'known rejected':>16}{'wrong accepted':>16}"
                     f"{'frames':>8}{'ECE':>7}{'unknown rejected':>18}{'frames':>8}")
        for name, q in seq_rows:
            frames_unknown = q.get("unknown_mean_frames")
            lines.append(f"  {name:<13}{_pct(q['decision_accuracy']):>10}{_pct(q['known_rejection_rate']):>16}"
                         f"{_pct(q['accepted_wrong_rate']):>16}{q['mean_frames']:>8.0f}"
                         f"{q.get('ece', float('nan')):>7.3f}"
                         f"{_pct(q.get('unknown_rejection_rate')):>18}"
                         f"{'' if frames_unknown is None else f'{frames_unknown:.0f}':>8}")
        lines.append("")
    s = result["summary"]
    if "raw" in s and "embedded" in s and None not in (s["raw"]["mean_decision_accuracy"],
                                                        s["embedded"]["mean_decision_accuracy"]):
        lines.append("Embedded (NN) vs raw-ADR models, mean accuracy (%): per frame "
                     f"{_pct(s['embedded']['mean_frame_accuracy']).strip()} vs "
                     f"{_pct(s['raw']['mean_frame_accuracy']).strip()}; per decision "
                     f"{_pct(s['embedded']['mean_decision_accuracy']).strip()} vs "
                     f"{_pct(s['raw']['mean_decision_accuracy']).strip()}")
    ident = [n for n, e in result["models"].items() if e.get("all_subjects_identified")]
    lines.append(f"Models identifying every test subject in every F={result['identify_frames']} window: "
                 + (", ".join(ident) if ident else "none"))
    return "\n".join(lines)


def save_plots(result: dict, models: ModelSet, test: KeypointDataset, directory, *,
               tsne_samples: int = 500, seed: int = 0) -> list[Path]:
    """Write ``accuracy_vs_frames.png`` and ``tsne_embeddings.png`` to ``directory``.

    The t-SNE panels show each embedding (columns) on training data (the
    samples stored by the raw KNN model of the same set, when present) and
    on test data (rows), ``tsne_samples`` points each, coloured by subject.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.manifold import TSNE
    from threadpoolctl import threadpool_limits

    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise InputError("exists and is not a directory (expected a plots directory)", str(directory))
    directory.mkdir(parents=True, exist_ok=True)
    written = []

    fig, ax = plt.subplots(figsize=(7, 4.5))
    fcs = result["frame_counts"]
    for name, e in result["models"].items():
        ys = [e["decision_accuracy"].get(str(f)) for f in fcs]
        pts = [(f, 100 * y) for f, y in zip(fcs, ys) if y is not None]
        if pts:
            ax.plot(*zip(*pts), marker="o", label=name, linestyle="--" if name.startswith("Diver") else "-")
    ax.set_xlabel("frames per decision F")
    ax.set_ylabel("accuracy (%)")
    ax.set_title(f"Accuracy vs frames (method {result['decision_method']})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = directory / "accuracy_vs_frames.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    feats = extract_features(test, models.params)
    rng = np.random.default_rng(seed)
    panels = []
    for set_name, emb in models.embeddings.items():
        knn = models.models.get(f"{set_name}_KNN")
        if knn is not None:
            X, labels = knn.head.X_, knn.classes_[knn.head.labels_]
            panels.append(("train", set_name, emb, X, labels))
        rows = np.isin(feats.subject, emb.classes_)
        panels.append(("test", set_name, emb, feats.adrs[rows], feats.subject[rows]))
    subjects = sorted({str(s) for *_, labels in panels for s in labels})
    colours = {s: plt.cm.tab10(i % 10) for i, s in enumerate(subjects)}
    splits = [s for s in ("train", "test") if any(p[0] == s for p in panels)]
    sets = list(models.embeddings)
    fig, axes = plt.subplots(len(splits), len(sets), figsize=(5 * len(sets), 4.5 * len(splits)), squeeze=False)
    for split, set_name, emb, X, labels in panels:
        ax = axes[splits.index(split)][sets.index(set_name)]
        if len(X) > tsne_samples:
            pick = rng.choice(len(X), tsne_samples, replace=False)
            X, labels = X[pick], labels[pick]
        if len(X) < 5:
            ax.set_axis_off()
            continue
        with threadpool_limits(1):  # OpenMP workers spin-wait on a busy 2-core machine
            Z = TSNE(n_components=2, perplexity=min(30.0, (len(X) - 1) / 3), init="pca",
                     random_state=seed).fit_transform(emb.transform(X))
        for s in np.unique(labels):
            m = labels == s
            ax.scatter(Z[m, 0], Z[m, 1], s=6, color=colours[str(s)], label=str(s))
        ax.set_title(f"{set_name} embedding, {split} data")
        ax.set_xticks([])
        ax.set_yticks([])
    handles = [plt.Line2D([], [], marker="o", linestyle="", color=colours[s], label=s) for s in subjects]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(subjects), 8), fontsize=8)
    fig.suptitle("t-SNE of the 16-d embeddings")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    path = directory / "tsne_embeddings.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    return written
