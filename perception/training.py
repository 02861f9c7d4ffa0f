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

from .classifiers import MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES, ADRClassifier, make_head
from .datasets import KeypointDataset
from .embedding import EmbeddingModel, check_features
from .errors import InputError
from .features import NUM_ADRS, adr
from .filtering import FilterReport, PoseFilter
from .models import ModelSet
from .novelty import CentroidNovelty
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


def novelty_calibration(params: PaperParams, seed: int = 0) -> CentroidNovelty:
    """The open-set distance calibration a model is fitted with (F-frame windows)."""
    return CentroidNovelty(frames=params.identify.frames, quantile=params.identify.novelty_quantile, seed=seed)


def train_all(train: KeypointDataset, params: PaperParams = PaperParams(),
              schedule: TrainingSchedule | str = "fast", seed: int = 0, epochs: int | None = None,
              progress: bool = True, log=None) -> ModelSet:
    """Train both embeddings and all 10 models on a labelled keypoint dataset.

    Args:
        train: the training set (divers and swimmers; ``role`` tells which).
        params: every paper parameter (filter, embedding, classifiers, identify).
        schedule: the embedding's training schedule or its name.
        seed: reproducibility of every random step.
        epochs: override the schedule's epoch count.
        progress: show tqdm progress bars on stderr.
        log: optional ``callable(str)`` receiving one line per finished step.

    Raises:
        InputError: fewer than 2 subjects or 2 divers, or a subject with too
            few poses left after filtering.
    """
    from tqdm.auto import tqdm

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
    sets = {"All": np.ones(len(feats), dtype=bool), "Diver": feats.role == "diver"}
    steps = ["embedding All", "embedding Diver", *MODEL_NAMES]
    bar = tqdm(steps, desc="training", unit="step", disable=not progress)
    embeddings: dict[str, EmbeddingModel] = {}
    models: dict[str, ADRClassifier] = {}
    info: dict = {"train_data": train.source, "filter": feats.report.to_dict(), "subjects": roles,
                  "seed": seed, "schedule": schedule if isinstance(schedule, str) else schedule.name,
                  "embeddings": {}, "models": {}}
    for step in bar:
        bar.set_description(f"training {step}")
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
        model = ADRClassifier(make_head(spec.head, params.classifier, seed),
                              embeddings[spec.training_set] if spec.embedded else None, step,
                              novelty_calibration(params, seed))
        model.fit(feats.adrs[rows], feats.subject[rows])
        models[step] = model
        acc = model.score(feats.adrs[rows], feats.subject[rows])
        info["models"][step] = {"train_accuracy": acc, "classes": model.classes_.tolist()}
        say(f"{step}: train accuracy {acc:.4f}")
    bar.close()
    return ModelSet(embeddings, models, params, info)


def train_online_models(adrs, labels, pretrained: ModelSet, params: PaperParams | None = None,
                        seed: int = 0) -> ModelSet:
    """Train Table II's six on-line models on features collected in the water.

    Args:
        adrs: ``(M, 45)`` filtered ADRs of the divers present (e.g. 3 × F rows).
        labels: ``(M,)`` the label given to each diver during collection.
        pretrained: supplies the pre-trained All and Diver embeddings.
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
        models[name] = ADRClassifier(make_head(spec.head, params.classifier, seed), emb, name,
                                     novelty_calibration(params, seed)).fit(X, y)
    info = {"online": True, "subjects": {s: "diver" for s in np.unique(y).tolist()},
            "frames": {s: int(n) for s, n in zip(*np.unique(y, return_counts=True))}}
    return ModelSet(pretrained.embeddings, models, params, info)
