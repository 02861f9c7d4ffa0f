"""Training the embeddings and the 10 models (offline), or the six on-line models.

Offline (``diverid train``)::

    keypoints ─▶ PoseFilter ─▶ ADRs ─┬─▶ All embedding   (divers + swimmers) ─▶ All_NN_*
                                     ├─▶ Diver embedding (divers only)       ─▶ Diver_NN_*
                                     └─▶ All_KNN, All_SVM, Diver_KNN, Diver_SVM (raw ADRs)

On-line (the mission's MODEL TRAINING state): the ADRs collected from the
divers in the water train Table II's six on-line models on top of the
pre-trained embeddings (:func:`train_online_models`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .classifiers import ADRClassifier, make_head
from .datasets import KeypointDataset
from .embedding import EmbeddingModel, check_features, encode_labels
from .errors import InputError
from .features import NUM_ADRS, adr
from .filtering import FilterReport, PoseFilter
from .gaussian import LinearGaussian
from .model_names import MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES
from .models import ModelSet
from .calibration import TemperatureScaling, expected_calibration_error, negative_log_likelihood
from .identify import COMBINED, COMBINED_OF, METHODS, combine, indexed_method_logits
from .novelty import SINGLE_SESSION_MARGIN, WindowNovelty, calibration_of, window_lengths
from .windows import random_windows
from .params import PaperParams, TrainingSchedule

MIN_FRAMES_PER_SUBJECT = 10
"""A subject with fewer filtered poses than this cannot be learned reliably
(KNN needs k = 5 neighbours, the SVM calibration 5 folds); training refuses."""


@dataclass
class FeatureSet:
    """Filtered poses of a dataset as ADRs, with their labels."""

    adrs: np.ndarray  #: (M, 45)
    subject: np.ndarray  #: (M,) str
    role: np.ndarray  #: (M,) str
    session: np.ndarray  #: (M,) str
    frame: np.ndarray  #: (M,) int
    report: FilterReport  #: the filter's verdict on every row of the dataset
    source: str = "<memory>"

    def __len__(self) -> int:
        return len(self.adrs)

    def select(self, mask) -> "FeatureSet":
        return FeatureSet(self.adrs[mask], self.subject[mask], self.role[mask], self.session[mask],
                          self.frame[mask], self.report, self.source)

    @property
    def roles(self) -> dict[str, str]:
        """``{subject: role}``."""
        return {str(s): str(r) for s, r in zip(self.subject, self.role)}


def extract_features(data: KeypointDataset, params: PaperParams = PaperParams()) -> FeatureSet:
    """Filter the poses of ``data`` and compute the ADRs of the kept ones.

    Raises:
        InputError: if no pose survives the filter (names the file and the
            per-rule rejection counts).
    """
    report = PoseFilter(params.filter).evaluate(data.keypoints)
    keep = report.mask
    if not keep.any():
        counts = ", ".join(f"{k}: {v}" for k, v in report.rejections.items() if v)
        raise InputError(f"every one of the {len(data)} poses was rejected by the pose filter "
                         f"(rejections per rule — {counts}); expected frontal, upright, "
                         "fully visible people", data.source)
    return FeatureSet(adr(data.keypoints[keep]), data.subject[keep].astype(str), data.role[keep].astype(str),
                      data.session[keep].astype(str), data.frame[keep], report, data.source)


def _check_subjects(features: FeatureSet, data: KeypointDataset, minimum: int) -> None:
    counts = {s: int(np.sum(features.subject == s)) for s in data.subjects}
    few = {s: n for s, n in counts.items() if n < minimum}
    if few:
        shown = ", ".join(f"{s}: {n}" for s, n in sorted(few.items()))
        raise InputError(f"subject(s) with too few poses left after filtering ({shown}; expected at least "
                         f"{minimum} each). Rejections per rule: {features.report.rejections}", data.source)


def novelty_calibration(params: PaperParams, seed: int = 0) -> WindowNovelty:
    """The open-set distance calibration a model is fitted with (F-frame windows, and the
    longer ones a sequential decision may gather, up to ``identify.max_frames``)."""
    return WindowNovelty(frames=params.identify.frames, quantile=params.identify.novelty_quantile,
                         windows_per_group=params.identify.window_samples, seed=seed,
                         max_frames=params.identify.max_frames, camera_dims=params.identify.novelty_camera_dims,
                         twin_out=params.identify.novelty_twin_out,
                         population=params.identify.novelty_population)


def make_model(name: str, params: PaperParams, embedding: EmbeddingModel | None, seed: int = 0) -> ADRClassifier:
    """Model ``name`` untrained: its per-frame head, window head and linear-Gaussian likelihood.

    Its open-set calibration is set by the caller: fitted once per training
    set (:func:`novelty_calibration`), or carried over on-line.
    """
    spec = MODEL_SPECS[name]
    return ADRClassifier(make_head(spec.head, params.classifier, seed), embedding, name,
                         window_head=make_head(spec.head, params.classifier, seed),
                         window_frames=params.identify.frames, window_samples=params.identify.window_samples,
                         seed=seed, gaussian=LinearGaussian())


def _fit_models(feats: FeatureSet, params: PaperParams, schedule, seed: int, epochs: int | None,
                progress: bool, say, novelty: bool = True, desc: str = "training"):
    """Both embeddings and the 10 models on ``feats``: ``(embeddings, models, info)``."""
    from tqdm.auto import tqdm

    sets = {"All": np.ones(len(feats), dtype=bool), "Diver": feats.role == "diver"}
    steps = ["embedding All", "embedding Diver", *MODEL_NAMES]
    bar = tqdm(steps, desc=desc, unit="step", disable=not progress)
    embeddings: dict[str, EmbeddingModel] = {}
    models: dict[str, ADRClassifier] = {}
    # The open-set calibration depends only on a training set's ADRs, people and
    # sessions: fitted once per set and shared by its five models.
    novelties: dict[str, WindowNovelty] = {}
    info: dict = {"embeddings": {}, "models": {}}
    for step in bar:
        bar.set_description(f"{desc} {step}")
        if step.startswith("embedding "):
            set_name = step.split()[1]
            rows = sets[set_name]
            emb = EmbeddingModel(params.embedding, schedule, seed=seed, epochs=epochs, progress=progress)
            emb.fit(feats.adrs[rows], feats.subject[rows])
            embeddings[set_name] = emb
            acc = emb.score(feats.adrs[rows], feats.subject[rows])
            held = [h["val_accuracy"] for h in emb.history_ if "val_accuracy" in h]
            info["embeddings"][set_name] = {
                "train_accuracy": acc, "epochs": emb.n_epochs_, "best_epoch": emb.best_epoch_,
                "held_out_accuracy": max(held) if held else None,
                "classes": emb.classes_.tolist()}
            say(f"embedding {set_name}: train accuracy {acc:.4f} after {emb.n_epochs_} epochs"
                + (f" (best held-out {max(held):.4f} at epoch {emb.best_epoch_})" if held else ""))
            continue
        spec = MODEL_SPECS[step]
        rows = sets[spec.training_set]
        model = make_model(step, params, embeddings[spec.training_set] if spec.embedded else None, seed)
        model.fit(feats.adrs[rows], feats.subject[rows], feats.session[rows])
        if novelty:
            if spec.training_set not in novelties:
                _, yi = encode_labels(feats.subject[rows])
                novelties[spec.training_set] = novelty_calibration(params, seed).fit(
                    feats.adrs[rows], yi, len(model.classes_), feats.session[rows])
            model.novelty = novelties[spec.training_set]
        models[step] = model
        acc = model.score(feats.adrs[rows], feats.subject[rows])
        info["models"][step] = {"train_accuracy": acc, "classes": model.classes_.tolist()}
        say(f"{step}: train accuracy {acc:.4f}")
    bar.close()
    return embeddings, models, info


def calibration_folds(feats: FeatureSet, params: PaperParams) -> tuple[str, list]:
    """How the decisions are calibrated: ``(basis, [(train_rows, held_rows), ...])``.

    Two or more sessions: leave one session out (at most
    ``identify.calibration_folds`` folds, sessions spread over the list).
    One session: nothing can measure a session shift; the last quarter of
    every person's frames (in recording order) is held out instead — a
    within-session calibration, flagged as such.
    """
    sessions = np.unique(feats.session)
    if len(sessions) >= 2:
        k = min(len(sessions), max(1, params.identify.calibration_folds))
        # evenly spaced from the first: with set-ups filmed in turn (``diverid synth``'s six days
        # cycle near / farther / lower) three folds hold out one day of each
        chosen = sessions[np.arange(k) * len(sessions) // k]
        return "cross-session", [(np.flatnonzero(feats.session != s), np.flatnonzero(feats.session == s))
                                 for s in chosen]
    held = np.zeros(len(feats), dtype=bool)
    for subject in np.unique(feats.subject):
        rows = np.flatnonzero(feats.subject == subject)
        rows = rows[np.argsort(feats.frame[rows], kind="stable")]
        held[rows[len(rows) - len(rows) // 4:]] = True
    return "within-session", [(np.flatnonzero(~held), np.flatnonzero(held))]


def _subsample(feats: FeatureSet, rows: np.ndarray, per_subject: int, rng) -> np.ndarray:
    keep = []
    for subject in np.unique(feats.subject[rows]):
        mine = rows[feats.subject[rows] == subject]
        keep.append(mine if len(mine) <= per_subject else np.sort(rng.choice(mine, per_subject, replace=False)))
    return np.concatenate(keep)


def calibrate_decisions(feats: FeatureSet, models: dict[str, ADRClassifier], params: PaperParams,
                        schedule, seed: int = 0, epochs: int | None = None, progress: bool = False,
                        say=lambda _line: None) -> dict:
    """Calibrate every model's confidences and choose its decision method on held-out sessions.

    Each fold trains the embeddings and models afresh without its held-out
    rows (on at most ``identify.calibration_frames_per_subject`` frames per
    person), scores random windows of the held-out rows with every method —
    F-frame windows, and windows of every longer length a sequential decision
    may reach (:func:`perception.novelty.window_lengths` up to
    ``identify.max_frames``) — and the pooled scores fit one temperature per
    model, method and window length
    (:class:`~perception.calibration.TemperatureScaling`); ``"combined"`` is
    then made from its parts' held-out logits at their fitted temperatures
    and gets a temperature of its own. A model's method is
    :data:`ADVANTAGE_REFERENCE` unless others beat it on the held-out F-frame
    windows by more than ``identify.method_choice_margin`` standard errors
    over the held-out (session, person) units (:func:`method_advantages`);
    then the most often right of those (:func:`choose_method`). The report
    gives every method's edge over the reference with its standard error. Sets ``temperatures``, ``temperature_lengths``,
    ``length_temperatures`` and ``method`` of every model in ``models``;
    returns the report stored in the models directory.
    """
    ident = params.identify
    basis, folds = calibration_folds(feats, params)
    lengths = window_lengths(ident.frames, ident.max_frames)
    # Longer windows draw from their own stream, so the F-frame calibration is
    # the same whatever max_frames is.
    streams = np.random.SeedSequence(seed).spawn(3)
    rng, long_rng = np.random.default_rng(streams[1]), np.random.default_rng(streams[2])
    pooled: dict[str, dict[str, dict[int, list]]] = {name: {} for name in models}
    truths: dict[str, dict[int, list]] = {name: {n: [] for n in lengths} for name in models}
    # the F-frame windows' independent units: a (held-out fold, person) pair shares that day's posture and camera
    units: dict[str, list] = {name: [] for name in models}
    for k, (train_rows, held_rows) in enumerate(folds):
        train_rows = _subsample(feats, train_rows, ident.calibration_frames_per_subject, rng)
        fold = feats.select(train_rows)
        _, fold_models, _ = _fit_models(fold, params, schedule, seed, epochs, progress, lambda _line: None,
                                        novelty=False, desc=f"calibration fold {k + 1}/{len(folds)}")
        held = feats.select(held_rows)
        draws = {n: random_windows(held.subject, n, ident.calibration_windows_per_subject,
                                   rng if n == ident.frames else long_rng) for n in lengths}
        for name, model in fold_models.items():
            known = {n: np.isin(owner, model.classes_) for n, (_, owner) in draws.items()}
            scored = [n for n in lengths if known[n].any()]
            # "combined" is made from its parts' calibrated logits below, once their temperatures are known
            logits = indexed_method_logits(model, held.adrs, [draws[n][0][known[n]] for n in scored],
                                           [m for m in METHODS if m != COMBINED])
            if known[ident.frames].any():
                units[name].append(np.char.add(f"{k}:", draws[ident.frames][1][known[ident.frames]].astype(str)))
            for n, by_method in zip(scored, logits):
                truths[name][n].append(np.searchsorted(model.classes_, draws[n][1][known[n]]))
                for method, values in by_method.items():
                    pooled[name].setdefault(method, {}).setdefault(n, []).append(values)
        say(f"calibration fold {k + 1}/{len(folds)} ({basis}): held out {len(held_rows)} frames"
            + (f" of session {held.session[0]}" if basis == "cross-session" else ""))
    report = {"basis": basis, "folds": len(folds), "frames": ident.frames, "lengths": list(lengths),
              "models": {}}
    for name, model in models.items():
        if not truths[name][ident.frames]:
            continue
        scores = dict(pooled[name])
        rows = {method: {n: _calibrated(by_length[n], truths[name][n]) for n in lengths}
                for method, by_length in scores.items()}
        if all(part in rows for part in COMBINED_OF):
            scores[COMBINED] = {n: [combine(model, {part: pooled[name][part][n][k] for part in COMBINED_OF}, n,
                                            {part: rows[part][n]["temperature"] for part in COMBINED_OF})
                                    for k in range(len(truths[name][n]))] for n in lengths}
            rows[COMBINED] = {n: _calibrated(scores[COMBINED][n], truths[name][n]) for n in lengths}
        advantages = method_advantages({m: v[ident.frames] for m, v in scores.items()},
                                       truths[name][ident.frames], units[name])
        table = {}
        for method, row in rows.items():
            at_f = row[ident.frames]
            table[method] = {**{key: at_f[key] for key in ("accuracy", "temperature", "fold_temperatures",
                                                           "nll", "ece")},
                             **({"advantage_over_" + ADVANTAGE_REFERENCE: advantages[method]}
                                if method in advantages else {}),
                             "by_length": {str(n): {key: v[key] for key in ("accuracy", "temperature", "ece")}
                                           for n, v in row.items()}}
        chosen = choose_method(table, advantages, ident.method_choice_margin)
        model.temperatures = {m: v["temperature"] for m, v in table.items()}
        model.temperature_lengths = tuple(lengths)
        model.length_temperatures = {m: tuple(v["by_length"][str(n)]["temperature"] for n in lengths)
                                     for m, v in table.items()}
        model.method = chosen
        windows = int(sum(len(t) for t in truths[name][ident.frames]))
        report["models"][name] = {"method": chosen, "windows": windows, "methods": table}
        longest = table[chosen]["by_length"][str(lengths[-1])]
        edge = advantages.get(chosen) if chosen != ADVANTAGE_REFERENCE else None
        say(f"{name}: decision method {chosen} ({100 * table[chosen]['accuracy']:.1f} % of "
            f"{windows} held-out windows, temperature {table[chosen]['temperature']:.2f}"
            + (f"; {100 * edge['mean']:+.1f} ± {100 * edge['se']:.1f} points over {ADVANTAGE_REFERENCE} "
               f"across {edge['units']} held-out (session, person) units" if edge else "")
            + (f"; {100 * longest['accuracy']:.1f} % at {lengths[-1]} frames, temperature "
               f"{longest['temperature']:.2f})" if len(lengths) > 1 else ")"))
    return report


def most_accurate_method(figures: dict[str, dict]) -> str:
    """The method ``auto`` takes from held-out ``{method: {"accuracy", "nll", ...}}``:
    the most often right, ties broken by the lowest negative log-likelihood."""
    return min(figures, key=lambda m: (-figures[m]["accuracy"], figures[m]["nll"]))


ADVANTAGE_REFERENCE = "gaussian"
"""The method every other must beat to be chosen, and is compared with in the
calibration report (the plain reference's own decision, the steadiest across
sessions in the README's measurements): ``advantage_over_gaussian`` tells
whether a method beats it by more than chance (``benchmarks/bench_method_choice.py``)."""


def choose_method(figures: dict[str, dict], advantages: dict[str, dict], margin: float) -> str:
    """The method ``auto`` takes: :data:`ADVANTAGE_REFERENCE` unless some methods
    beat it by more than ``margin`` standard errors (``advantages``, from
    :func:`method_advantages`); then the most accurate of those
    (:func:`most_accurate_method`). Without the reference's figures, the most
    accurate method."""
    if ADVANTAGE_REFERENCE not in figures or ADVANTAGE_REFERENCE not in advantages:
        return most_accurate_method(figures)
    beating = {m: figures[m] for m, edge in advantages.items()
               if m != ADVANTAGE_REFERENCE and m in figures and edge["mean"] > margin * edge["se"]}
    return most_accurate_method(beating) if beating else ADVANTAGE_REFERENCE


def method_advantages(logits: dict[str, list[np.ndarray]], fold_truths: list[np.ndarray],
                      fold_units: list[np.ndarray]) -> dict[str, dict]:
    """Each method's held-out accuracy minus :data:`ADVANTAGE_REFERENCE`'s, ``{method:
    {"mean", "se", "units"}}``: averaged over the independent units (``fold_units``,
    one label per window), with its standard error over them (0 with one unit).
    Empty when the reference was not scored."""
    if ADVANTAGE_REFERENCE not in logits or not fold_truths:
        return {}
    truth, unit = np.concatenate(fold_truths), np.concatenate(fold_units)
    names, inverse = np.unique(unit, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(names))

    def per_unit(method):
        right = np.argmax(np.concatenate(logits[method]), axis=1) == truth
        return np.bincount(inverse, weights=right, minlength=len(names)) / counts

    reference = per_unit(ADVANTAGE_REFERENCE)
    out = {}
    for method in logits:
        diff = per_unit(method) - reference
        se = float(diff.std(ddof=1) / np.sqrt(len(diff))) if len(diff) > 1 else 0.0
        out[method] = {"mean": float(diff.mean()), "se": se, "units": int(len(diff))}
    return out


def _calibrated(parts: list[np.ndarray], fold_truths: list[np.ndarray]) -> dict:
    """One method's temperature and figures at one window length, from its held-out logits per fold."""
    logits, truth = np.concatenate(parts), np.concatenate(fold_truths)
    scaling = TemperatureScaling().fit(logits, truth)
    posterior = scaling.predict_proba(logits)
    correct = np.argmax(posterior, axis=1) == truth
    return {"accuracy": float(correct.mean()), "temperature": scaling.temperature_,
            "nll": negative_log_likelihood(logits, truth, scaling.temperature_),
            "ece": expected_calibration_error(posterior.max(axis=1), correct),
            "windows": int(len(truth)),
            "fold_temperatures": [TemperatureScaling().fit(part, t).temperature_
                                  for part, t in zip(parts, fold_truths)]}


def train_all(train: KeypointDataset, params: PaperParams = PaperParams(),
              schedule: TrainingSchedule | str = "fast", seed: int = 0, epochs: int | None = None,
              progress: bool = True, log=None, calibrate: bool = True) -> ModelSet:
    """Train both embeddings and all 10 models on a labelled keypoint dataset.

    Args:
        train: the training set (divers and swimmers; ``role`` tells which;
            ``session`` which recording each frame is from).
        params: every paper parameter (filter, embedding, classifiers, identify).
        schedule: the embedding's training schedule or its name.
        seed: reproducibility of every random step.
        epochs: override the schedule's epoch count.
        progress: show tqdm progress bars on stderr.
        log: optional ``callable(str)`` receiving one line per finished step.
        calibrate: calibrate the decisions across sessions
            (:func:`calibrate_decisions`); False leaves every model on the
            documented fallbacks of :mod:`perception.identify`.

    Raises:
        InputError: fewer than 2 subjects or 2 divers, or a subject with too
            few poses left after filtering.
    """
    say = log or (lambda _line: None)
    feats = extract_features(train, params)
    say(feats.report.summary())
    _check_subjects(feats, train, MIN_FRAMES_PER_SUBJECT)
    roles = feats.roles
    divers = sorted(s for s, r in roles.items() if r == "diver")
    if len(roles) < 2:
        raise InputError(f"only one subject {sorted(roles)} (expected at least 2 to tell apart)", train.source)
    if len(divers) < 2:
        raise InputError(f"{len(divers)} diver(s) {divers} (expected at least 2 subjects with role "
                         "'diver' for the Diver models)", train.source)
    embeddings, models, fitted = _fit_models(feats, params, schedule, seed, epochs, progress, say)
    info: dict = {"train_data": train.source, "filter": feats.report.to_dict(), "subjects": roles,
                  "seed": seed, "schedule": schedule if isinstance(schedule, str) else schedule.name,
                  "sessions": sorted(set(feats.session.tolist())), **fitted}
    novelty = calibration_of(next(iter(models.values())))
    if novelty is not None:
        twins = getattr(novelty, "twins_", {})
        info["novelty"] = {"cross_session": novelty.cross_session_, "sessions": novelty.sessions_, "twins": twins}
        if not novelty.cross_session_:
            say(f"open-set radius: one session only: in-session radius x {SINGLE_SESSION_MARGIN}")
        else:
            say(f"open-set radius: cross-session (leave one of {novelty.sessions_} sessions out"
                + (", each with its twin, the session filmed most alike: "
                   + ", ".join(f"{a} with {b}" for a, b in twins.items()) if twins else "") + ")")
    if calibrate:
        info["calibration"] = calibrate_decisions(feats, models, params, schedule, seed, epochs, progress, say)
        if info["calibration"]["basis"] != "cross-session":
            say("warning: the training data has one session; confidences and the decision method were "
                "calibrated within it and may be optimistic on a new dive")
    return ModelSet(embeddings, models, params, info)


def train_online_models(adrs, labels, pretrained: ModelSet, params: PaperParams | None = None,
                        seed: int = 0) -> ModelSet:
    """Train Table II's six on-line models on features collected in the water.

    Every model gets its window head too. One session of a few dozen frames
    per diver cannot calibrate anything, so each model takes from the
    pre-trained model of the same name its decision method, its temperatures (per window length),
    its open-set covariance and radius (:meth:`WindowNovelty.with_centroids`) and the
    shared precision of its linear-Gaussian likelihood
    (:meth:`~perception.gaussian.LinearGaussian.with_means`), with centroids and means
    from the divers in the water.

    Args:
        adrs: ``(M, 45)`` filtered ADRs of the divers present (e.g. 3 × F rows).
        labels: ``(M,)`` the label given to each diver during collection.
        pretrained: supplies the pre-trained All and Diver embeddings and calibrations.
        params: classifier parameters (default: those of ``pretrained``).

    Returns:
        A :class:`ModelSet` with Diver_KNN, Diver_SVM, All_NN_KNN,
        Diver_NN_KNN, All_NN_SVM and Diver_NN_SVM, all over these divers.

    Raises:
        ValueError: bad shapes, non-finite values, fewer than 2 divers or a
            diver with fewer than 2 frames.
    """
    params = params or pretrained.params
    X = check_features(adrs, NUM_ADRS, "ADRs")
    y = np.asarray(labels).astype(str)
    if y.shape != (len(X),):
        raise ValueError(f"labels must have shape ({len(X)},), got {y.shape}")
    missing = [s for s in ("All", "Diver") if s not in pretrained.embeddings]
    if missing:
        raise ValueError(f"pretrained models lack the {missing} embedding(s)")
    models = {}
    for name in ONLINE_MODEL_NAMES:
        spec = MODEL_SPECS[name]
        emb = pretrained.embeddings[spec.training_set] if spec.embedded else None
        source = pretrained.models.get(name)
        model = make_model(name, params, emb, seed)
        keeps_precision = source is not None and getattr(source.gaussian, "precision_", None) is not None
        if keeps_precision:
            model.gaussian = None  # not fitted on the dive: its precision is the pre-trained one, below
        model.fit(X, y)
        if keeps_precision:
            model.gaussian = source.gaussian.with_means(X, y)
        prior = calibration_of(source) if source is not None else None
        if prior is not None:
            _, yi = encode_labels(y)
            model.novelty = prior.with_centroids(X, yi, len(model.classes_))
        if source is not None:
            model.temperatures = dict(source.temperatures)
            model.temperature_lengths = tuple(source.temperature_lengths)
            model.length_temperatures = dict(source.length_temperatures)
            model.method = source.method
        models[name] = model
    info = {"online": True, "subjects": {s: "diver" for s in np.unique(y).tolist()},
            "frames": {s: int(n) for s, n in zip(*np.unique(y, return_counts=True))}}
    return ModelSet(pretrained.embeddings, models, params, info)
