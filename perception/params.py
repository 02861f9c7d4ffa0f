"""Every number the paper fixes, named once, with the paper's value as default.

These dataclasses are the single source of the defaults: the library's
estimators take them, the CLI exposes them as options and a mission YAML's
``parameters`` section overrides them by field name. Change a default here
and it changes everywhere.

Reference: Hong, Enan & Sattar, "Diver Identification Using Anthropometric
Data Ratios for Underwater Multi-Human-Robot Collaboration" (the paper).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


@dataclass(frozen=True)
class FilterParams:
    """Anthropometric pose-filter thresholds (paper §III-A-1).

    Pixel thresholds are the paper's (``hw_min = k_th = sw_min = 10``). The
    paper leaves "similar" and "slightly" unquantified; the tolerances below
    make them explicit. They were chosen from ANSUR II: the 1st–99th
    percentile of each ratio over 6,068 people, widened for keypoint noise.
    """

    hw_min: float = 10.0
    """Minimum hip width in pixels."""
    k_th: float = 10.0
    """Minimum distance between the knees in pixels."""
    sw_min: float = 10.0
    """Minimum shoulder width in pixels."""
    similar_tolerance: float = 0.25
    """Left and right limb segments are "similar" when
    ``|a - b| <= similar_tolerance * max(a, b)``."""
    upper_to_lower_arm_min: float = 0.9
    upper_to_lower_arm_max: float = 1.8
    """"Upper arm slightly longer than the lower arm": the ratio upper/lower
    must lie in [min, max]. ANSUR II acromion–radiale / radiale–stylion is
    1.14–1.41 (1st–99th percentile, median 1.26); in 2-D keypoints pose noise
    and a forearm bent towards the camera widen it: clean synthetic poses
    (``diverid synth --failures 0``) span 0.95–1.72. The band [0.9, 1.8] keeps
    those (the earlier [0.95, 1.6] dropped 9 % of clean poses, at equal
    accuracy) and still rejects arms thrown off by fast motion."""
    torso_to_shoulder_min: float = 1.0
    torso_to_shoulder_max: float = 2.5
    """"Shoulder-to-hip slightly longer than shoulder width": ratio of the
    mean torso side to shoulder width in [min, max]."""
    torso_to_thigh_max: float = 2.0
    """"Shoulder-to-hip cannot be twice the hip-to-knee distance": the ratio
    must stay below this."""


@dataclass(frozen=True)
class EmbeddingParams:
    """Embedding network and its triplet-loss training (paper Table I, §IV-B)."""

    input_dim: int = 45
    hidden_dims: tuple[int, ...] = (1024, 512, 256)
    """Linear → LeakyReLU → BatchNorm blocks, in order."""
    output_dim: int = 16
    margin: float = 0.3
    """Triplet margin m in max(0, D(A,P) − D(A,N) + m), D = cosine distance."""
    learning_rate: float = 5e-4
    batch_size: int = 512
    epochs: int = 1000
    """The paper's schedule. The fast default schedule stops earlier (see
    :class:`TrainingSchedule`)."""
    leaky_relu_slope: float = 0.01


@dataclass(frozen=True)
class TrainingSchedule:
    """How the embedding network is trained (optimiser, triplets, stopping).

    Two presets: :meth:`paper` is the paper's schedule exactly as published
    (plain SGD, lr 5e-4, batch 512, 1,000 epochs, one random positive and
    negative per anchor, raw ADR inputs); :meth:`fast`, the default, reaches
    the same accuracy in a fraction of the time (``benchmarks/bench_perception.py``
    measures both). The loss (triplet, cosine distance, margin from
    :class:`EmbeddingParams`) and the network are the same in both.
    """

    name: str = "fast"
    epochs: int = 60
    """Upper bound on passes over the training set."""
    optimizer: str = "adam"
    """``"sgd"`` or ``"adam"``."""
    learning_rate: float = 1e-3
    momentum: float = 0.0
    """SGD momentum (ignored by Adam)."""
    batch_size: int = 512
    mining: str = "semi_hard"
    """Triplet selection within each batch: ``"random"`` (one random positive
    and negative per anchor, the paper's plain reading), ``"batch_hard"``
    (hardest positive and hardest negative per anchor) or ``"semi_hard"``
    (a random positive and FaceNet's semi-hard negative: the closest one
    still farther than the positive). Mined schedules use class-balanced
    batches so every anchor has positives and negatives."""
    standardize: bool = True
    """Scale each ADR to zero mean and unit variance (learned on the training
    set, folded into the first layer so inference is unchanged)."""
    validation_fraction: float = 0.1
    """Share of the training set held out (stratified) for early stopping;
    0 trains on everything and keeps the last epoch."""
    patience: int = 8
    """Stop after this many epochs without a better held-out accuracy
    (0: never stop early)."""
    min_delta: float = 1e-3
    """Smallest held-out accuracy gain that counts as better."""
    threads: int = 1
    """torch CPU threads while training. One: on this project's shared 2-core
    machine a step of the paper network took 120 ms on one thread and 590 ms
    on two when the other core was busy (spin-waiting workers)."""

    @classmethod
    def paper(cls, embedding: EmbeddingParams = EmbeddingParams()) -> "TrainingSchedule":
        """The paper's published schedule (§IV-B)."""
        return cls(name="paper", epochs=embedding.epochs, optimizer="sgd",
                   learning_rate=embedding.learning_rate, momentum=0.0,
                   batch_size=embedding.batch_size, mining="random", standardize=False,
                   validation_fraction=0.0, patience=0, threads=1)

    @classmethod
    def fast(cls) -> "TrainingSchedule":
        """The default: class-balanced batches, semi-hard mining, Adam, early stopping."""
        return cls()

    @classmethod
    def named(cls, name: str, embedding: EmbeddingParams = EmbeddingParams()) -> "TrainingSchedule":
        """``"fast"`` or ``"paper"``."""
        if name == "paper":
            return cls.paper(embedding)
        if name == "fast":
            return cls.fast()
        raise KeyError(f"unknown training schedule {name!r}; expected 'fast' or 'paper'")


@dataclass(frozen=True)
class ClassifierParams:
    """Classifiers on ADRs or embeddings (paper §IV-B)."""

    knn_k: int = 5
    """Neighbours of the KNN models."""
    classifier_hidden: int = 64
    """Hidden width of the two-layer *_NN classification net."""
    classifier_epochs: int = 30
    """Passes over the training set for the *_NN classification net."""
    classifier_learning_rate: float = 1e-2
    """Adam learning rate of the *_NN classification net."""
    classifier_batch_size: int = 256
    svm_c: float = 1.0
    """SVM regularisation (scikit-learn's default, the paper used its defaults)."""
    svm_gamma: str | float = "scale"
    """RBF kernel width; ``"scale"`` = 1 / (n_features * X.var()) as in scikit-learn."""


@dataclass(frozen=True)
class IdentifyParams:
    """Deciding a diver's identity from a batch of frames (paper §III-B)."""

    frames: int = 50
    """F: filtered poses collected per diver before deciding."""
    reject_threshold: float = 0.5
    """Open-set rejection: below this confidence the answer is "none of the
    known divers"."""
    reject_novelty: float | None = 1.0
    """Open-set rejection by distance (:mod:`perception.novelty`): a window
    whose median log-ADRs lie farther than this many calibration radii from
    every known person's centroid is "none of the known divers" too; None
    turns it off. One radius = the ``novelty_quantile`` of known people's
    windows from a session held out of the calibration (leave one session
    out), so 1 keeps ~99 % of known people's windows from a new session."""
    novelty_quantile: float = 0.99
    """Calibration radius of the distance rejection: this quantile of the
    nearest-centroid distances of held-out F-frame windows."""
    method: str = "auto"
    """How the F frames become one decision (:data:`perception.identify.METHODS`):
    ``"vote"`` (the paper's majority of per-frame predictions),
    ``"mean_proba"``, ``"aggregate"`` (median ADR classified once),
    ``"likelihood"`` (summed calibrated per-frame log-probabilities) or
    ``"window"`` (a head on window statistics); ``"auto"`` takes each model's
    method chosen by cross-session accuracy at training (recorded in the
    models directory)."""
    window_samples: int = 100
    """Random F-frame windows drawn per person and session to train the
    window heads and to calibrate the open-set radius."""
    calibration_folds: int = 3
    """Sessions held out in turn (leave one session out, at most this many
    folds) to calibrate the confidences and choose the method at training."""
    calibration_frames_per_subject: int = 300
    """Training frames per person kept (at random) in each calibration fold's
    models: the folds only measure, and smaller folds train several times
    faster."""
    calibration_windows_per_subject: int = 40
    """Random held-out windows per person and fold the calibration scores."""


@dataclass(frozen=True)
class PaperParams:
    """All of the above, as one object a mission or CLI can override."""

    filter: FilterParams = field(default_factory=FilterParams)
    embedding: EmbeddingParams = field(default_factory=EmbeddingParams)
    classifier: ClassifierParams = field(default_factory=ClassifierParams)
    identify: IdentifyParams = field(default_factory=IdentifyParams)


def replace(params, **changes):
    """``dataclasses.replace`` that names the offending field on a typo."""
    names = {f.name for f in dataclasses.fields(params)}
    unknown = sorted(set(changes) - names)
    if unknown:
        raise KeyError(f"{type(params).__name__} has no field {unknown[0]!r}; "
                       f"expected one of {sorted(names)}")
    return dataclasses.replace(params, **changes)


def _convert(text: str, current, where: str):
    """Parse ``text`` like the field's current value (int, float, tuple, str)."""
    from .errors import InputError

    try:
        if isinstance(current, bool):
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return text.lower() in ("true", "1", "yes")
        if isinstance(current, int):
            return int(text)
        if isinstance(current, float):
            value = float(text)
            if value != value or value in (float("inf"), float("-inf")):
                raise ValueError
            return value
        if isinstance(current, tuple):
            return tuple(int(v) for v in text.strip("()[] ").split(",") if v.strip())
    except ValueError:
        kind = {bool: "true or false", int: "an integer", float: "a finite number",
                tuple: "comma-separated integers"}[type(current)]
        raise InputError(f"found {text!r}, expected {kind} (the default is {current!r})",
                         where) from None
    if isinstance(current, str) and not isinstance(current, bool):
        try:  # fields typed "str | float" (svm_gamma) accept numbers too
            return float(text)
        except ValueError:
            return text
    return text


def override(params: PaperParams, assignments, option: str = "--param") -> PaperParams:
    """Apply ``section.field=value`` assignments (e.g. ``filter.hw_min=12``,
    ``embedding.margin=0.2``, ``classifier.knn_k=7``, ``identify.frames=25``).

    Raises:
        InputError: naming the assignment, for an unknown section or field or
            a value of the wrong type.
    """
    from .errors import InputError

    sections = {f.name: f for f in dataclasses.fields(params)}
    for assignment in assignments:
        where = f"{option} {assignment}"
        key, sep, text = assignment.partition("=")
        section, dot, name = key.strip().partition(".")
        if not sep or not dot:
            raise InputError("expected SECTION.FIELD=VALUE, e.g. filter.hw_min=12", where)
        if section not in sections:
            raise InputError(f"unknown section {section!r}, expected one of {sorted(sections)}", where)
        part = getattr(params, section)
        fields = {f.name: f for f in dataclasses.fields(part)}
        if name not in fields:
            raise InputError(f"unknown field {name!r} of {section}, expected one of {sorted(fields)}", where)
        current, text = getattr(part, name), text.strip()
        if "None" in str(fields[name].type) and text.lower() == "none":  # optional fields: "none" turns off
            value = None
        else:
            value = _convert(text, 0.0 if current is None else current, where)
        params = dataclasses.replace(params, **{section: dataclasses.replace(part, **{name: value})})
    return params
