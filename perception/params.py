"""Every number the paper fixes, named once, with the paper's value as default.

These dataclasses are the single source of the defaults: the library's
estimators take them, the CLI exposes them as options and a mission YAML's
``parameters`` section overrides them by field name. Change a default here
and it changes everywhere.

They are also the one place that says what each field accepts: every
dataclass checks its fields when it is made (``__post_init__``, one rule per
field: type, range or choices), so ``IdentifyParams(frames=0)`` raises
:class:`InvalidParameter` whoever builds it — :func:`override` (``--param``)
and the models-directory loader (:func:`perception.models.params_from_dict`)
report it as one :class:`~perception.errors.InputError` naming the
assignment or the manifest field.

Reference: Hong, Enan & Sattar, "Diver Identification Using Anthropometric
Data Ratios for Underwater Multi-Human-Robot Collaboration" (the paper).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass, field


class InvalidParameter(ValueError):
    """A parameter outside what it can mean: ``owner.name`` is ``value``, ``expected`` says what fits.

    :func:`override` reports it as an :class:`~perception.errors.InputError`
    naming the ``--param`` assignment; a models directory's manifest, naming
    the manifest and the field.
    """

    def __init__(self, owner: str, name: str, value, expected: str):
        self.owner, self.name, self.value, self.expected = owner, name, value, expected
        super().__init__(f"{owner}.{name} is {value!r} (expected {expected})")


class _Rule:
    """What one field accepts: ``check(value)`` returns it (normalised) or raises ValueError(expected)."""

    expected = ""

    def check(self, value):
        raise NotImplementedError


def _fmt(x) -> str:
    return f"{x:d}" if isinstance(x, int) else f"{x:g}"


class _Number(_Rule):
    """A finite int or float in a range (``integer``: ints only; floats are normalised to float)."""

    def __init__(self, low=None, high=None, *, integer=False, low_open=False, high_open=False):
        self.low, self.high, self.integer = low, high, integer
        self.low_open, self.high_open = low_open, high_open
        kind = "an integer" if integer else "a number"
        low, high = (None if v is None else int(v) if integer else v for v in (low, high))
        if low is not None and low == high:
            self.expected = f"{_fmt(low)}"
        elif low is not None and high is not None and not (low_open or high_open):
            self.expected = f"{kind} from {_fmt(low)} to {_fmt(high)}"
        elif low is not None and high is not None:
            self.expected = f"{kind} in {'(' if low_open else '['}{_fmt(low)}, {_fmt(high)}{')' if high_open else ']'}"
        elif low is not None:
            self.expected = f"{kind} {'>' if low_open else '>='} {_fmt(low)}"
        else:
            self.expected = f"a finite {kind[2:].lstrip()}" if not integer else kind

    def check(self, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(self.expected)
        if self.integer and not isinstance(value, int):
            raise ValueError(self.expected)
        if not math.isfinite(value):
            raise ValueError(self.expected)
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            raise ValueError(self.expected)
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            raise ValueError(self.expected)
        return value if self.integer else float(value)


class _Optional(_Rule):
    def __init__(self, rule: _Rule):
        self.rule = rule
        self.expected = f"{rule.expected}, or none"

    def check(self, value):
        return None if value is None else self.rule.check(value)


class _Choice(_Rule):
    """One of some strings (``choices`` may be a callable, for lists kept elsewhere)."""

    def __init__(self, choices):
        self._choices = choices

    @property
    def choices(self) -> tuple[str, ...]:
        return tuple(self._choices() if callable(self._choices) else self._choices)

    @property
    def expected(self):
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def check(self, value):
        if not isinstance(value, str) or value not in self.choices:
            raise ValueError(self.expected)
        return value


class _Sizes(_Rule):
    """Layer widths: a non-empty list of integers in a range."""

    def __init__(self, high: int, most: int):
        self.high, self.most = high, most
        self.expected = f"1 to {most} layer widths, integers from 1 to {high}"

    def check(self, value):
        if not isinstance(value, (tuple, list)) or not 1 <= len(value) <= self.most or any(
                isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= self.high for v in value):
            raise ValueError(self.expected)
        return tuple(value)


class _Bool(_Rule):
    expected = "true or false"

    def check(self, value):
        if not isinstance(value, bool):
            raise ValueError(self.expected)
        return value


class _Gamma(_Rule):
    expected = "'scale', 'auto' or a number > 0"

    def check(self, value):
        if isinstance(value, str) and value in ("scale", "auto"):
            return value
        try:
            return _Number(0, None, low_open=True).check(value)
        except ValueError:
            raise ValueError(self.expected) from None


def _identify_methods() -> tuple[str, ...]:
    # the one list of decision methods lives in perception.identify (which imports this module)
    identify = importlib.import_module("perception.identify")
    return (identify.AUTO, *identify.METHODS)


_WIDTH = 16384
"""Widest network layer accepted (the paper's widest is 1,024): a models
directory's manifest cannot make the loader build a network of any size."""
_COUNT = 1_000_000
"""Largest count (epochs, batch size, neighbours, frames per subject): beyond is a typo."""
MAX_FRAMES = 100_000
"""Largest number of frames per decision and of windows drawn per group (arrays
of windows × frames rows are built from them)."""


def _validate(params, rules: dict[str, _Rule], owner: str, pairs=()) -> None:
    """Check (and normalise) every field of a frozen parameter dataclass against ``rules``.

    ``pairs``: ``(low field, high field)`` that must be in order.

    Raises:
        InvalidParameter: naming the first field that does not fit.
    """
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        try:
            checked = rules[f.name].check(value)
        except ValueError as exc:
            raise InvalidParameter(owner, f.name, value, str(exc)) from None
        if checked is not value:
            object.__setattr__(params, f.name, checked)
    for low, high in pairs:
        if getattr(params, low) > getattr(params, high):
            raise InvalidParameter(owner, high, getattr(params, high),
                                   f"{low} <= {high}, found {getattr(params, low):g} > "
                                   f"{getattr(params, high):g}")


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


    def __post_init__(self):
        _validate(self, {
            "hw_min": _Number(0), "k_th": _Number(0), "sw_min": _Number(0),
            "similar_tolerance": _Number(0, 1),
            "upper_to_lower_arm_min": _Number(0, low_open=True), "upper_to_lower_arm_max": _Number(0, low_open=True),
            "torso_to_shoulder_min": _Number(0, low_open=True), "torso_to_shoulder_max": _Number(0, low_open=True),
            "torso_to_thigh_max": _Number(0, low_open=True),
        }, "filter", pairs=[("upper_to_lower_arm_min", "upper_to_lower_arm_max"),
                            ("torso_to_shoulder_min", "torso_to_shoulder_max")])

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


    def __post_init__(self):
        from .features import NUM_ADRS

        _validate(self, {
            "input_dim": _Number(NUM_ADRS, NUM_ADRS, integer=True),
            "hidden_dims": _Sizes(_WIDTH, 16), "output_dim": _Number(1, _WIDTH, integer=True),
            "margin": _Number(0, 2, low_open=True), "learning_rate": _Number(0, 10, low_open=True),
            "batch_size": _Number(1, _COUNT, integer=True), "epochs": _Number(1, _COUNT, integer=True),
            "leaky_relu_slope": _Number(0, 1, high_open=True),
        }, "embedding")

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

    def __post_init__(self):
        _validate(self, {
            "name": _Choice(("fast", "paper")), "epochs": _Number(1, _COUNT, integer=True),
            "optimizer": _Choice(("sgd", "adam")), "learning_rate": _Number(0, 10, low_open=True),
            "momentum": _Number(0, 1, high_open=True), "batch_size": _Number(1, _COUNT, integer=True),
            "mining": _Choice(("random", "batch_hard", "semi_hard")),
            "standardize": _Bool(),
            "validation_fraction": _Number(0, 1, high_open=True),
            "patience": _Number(0, _COUNT, integer=True), "min_delta": _Number(0, 1),
            "threads": _Number(1, 1024, integer=True),
        }, "schedule")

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


    def __post_init__(self):
        _validate(self, {
            "knn_k": _Number(1, _COUNT, integer=True), "classifier_hidden": _Number(1, _WIDTH, integer=True),
            "classifier_epochs": _Number(1, _COUNT, integer=True),
            "classifier_learning_rate": _Number(0, 10, low_open=True),
            "classifier_batch_size": _Number(1, _COUNT, integer=True),
            "svm_c": _Number(0, None, low_open=True), "svm_gamma": _Gamma(),
        }, "classifier")

@dataclass(frozen=True)
class IdentifyParams:
    """Deciding a diver's identity from a batch of frames (paper §III-B)."""

    frames: int = 50
    """F: filtered poses collected per diver before deciding."""
    reject_threshold: float = 0.5
    """Open-set rejection: below this confidence the answer is "none of the
    known divers". The confidence is the calibrated probability that the
    decision is right (:mod:`perception.calibration`), so 0.5 means "more
    likely wrong than right", whatever the number of people and F."""
    reject_novelty: float | None = 1.0
    """Open-set rejection by distance (:mod:`perception.novelty`): a window
    whose mean log-ADRs lie farther than this many calibration radii from
    every known person's centroid is "none of the known divers" too; None
    turns it off. One radius = the ``novelty_quantile`` of known people's
    windows from a session held out of the calibration (leave one session
    out), so 1 keeps ~99 % of known people's windows from a new session."""
    novelty_quantile: float = 0.99
    """Calibration radius of the distance rejection: this quantile of the
    nearest-centroid distances of held-out F-frame windows. 0.95 rejects more
    strangers on the synthetic test sessions (realistic, six training days:
    86.5 % of the swimmers' windows instead of 71.1 %, known divers kept),
    but in the simulator's water it puts the known divers at up to 0.79
    radii, the edge of the sequential decision's clear band, where whole
    missions miss their target more often: a radius 13 % smaller found 11
    targets of 16 instead of 13 in the offline ``calm`` trials
    (``benchmarks/bench_open_set.py``; README, "Open set across camera
    set-ups" and "Where the radius would have to be")."""
    novelty_camera_dims: int = 0
    """Directions of the training sessions' common shift (the camera's
    perspective, alike for everyone filmed in a session) the distance
    rejection ignores, at most one fewer than the sessions; 0 ignores none
    (:mod:`perception.novelty`). 0 by default: with three training days
    ignoring 2 rejected 89 % instead of 65 % of the unknown swimmers on the
    synthetic test sessions, but in the simulator's water, whose camera and
    estimator no training session shares, the known divers moved outside
    those directions (up to 1.06 radii instead of 0.80) and strangers came
    closer than them; with six days it gains nothing (86.7 % against 86.5 %)
    (``benchmarks/bench_open_set.py``; README, "Open set")."""
    novelty_twin_out: bool = True
    """With four or more training sessions, each session held out of the
    open-set calibration leaves its twin — the session filmed most alike —
    out of the fit too, so the radius covers a camera set-up the fit has not
    seen, not only a new day (:mod:`perception.novelty`); False: plain leave
    one session out, a tighter radius."""
    novelty_population: bool = True
    """Make the open-set distance a likelihood ratio against a background
    population of ANSUR II people rendered as ``diverid synth`` renders
    (:mod:`perception.population`): a window near a known diver but also
    near most people is weaker evidence of that diver. With the radius
    calibrated as before, on ``realistic`` the distance rule rejected 73.8 %
    of the unknown swimmers' windows instead of 65.3 %, and on ``harsh``
    43.9 % instead of 35.7 %, with no known diver's window rejected (medians
    over seeds 0–14; ``benchmarks/bench_open_set.py``); in the offline
    trials it found more targets in ``calm`` and took no stranger for one
    (README, "A background population"). False: the nearest distance alone."""
    max_frames: int = 200
    """Sequential decision (not in the paper, whose decision always takes F
    frames): when the first F frames leave the decision undecided (see
    ``decisive_margin``), the robot keeps collecting, F frames at a time, up
    to this many, and decides on them all. More frames shrink a known
    person's distance to their centroid while a stranger's stays, so the
    open set separates better (the radius is calibrated at each length);
    ``max_frames = frames`` gives the paper's fixed-F decision."""
    decisive_margin: float = 0.2
    """A decision on fewer than ``max_frames`` frames is undecided while its
    novelty lies within this fraction of ``reject_novelty`` on either side
    of it (0.8–1.2 radii by default), or its confidence is below
    ``reject_threshold``: too close to call, and the call that would go wrong
    — a stranger taken for the target — is the worst outcome of a dive."""
    method: str = "auto"
    """How the F frames become one decision (:data:`perception.identify.METHODS`):
    ``"vote"`` (the paper's majority of per-frame predictions),
    ``"mean_proba"``, ``"aggregate"`` (median ADR classified once),
    ``"likelihood"`` (summed calibrated per-frame log-probabilities),
    ``"window"`` (a head on window statistics), ``"gaussian"`` (a
    linear-Gaussian likelihood of the log-ADRs summed over the window, not
    using the model's head) or ``"combined"`` (the calibrated posteriors of
    ``"likelihood"`` and ``"gaussian"`` multiplied); ``"auto"`` takes each model's
    method chosen on held-out sessions at training (``method_choice_margin``;
    recorded in the models directory)."""
    method_choice_margin: float = 1.0
    """``"auto"``'s choice at training: another method replaces the reference
    (``"gaussian"``, :data:`perception.training.ADVANTAGE_REFERENCE`) only if
    its held-out accuracy beats the reference's by more than this many
    standard errors over the held-out (session, person) units; 0 takes the
    most accurate method. Not in the paper: with a few held-out days the
    standard error of a method's edge is several points, so the most
    accurate method on them is mostly chance (``benchmarks/bench_method_choice.py``;
    README, "How reliable is the method choice")."""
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


    def __post_init__(self):
        _validate(self, {
            "frames": _Number(1, MAX_FRAMES, integer=True), "reject_threshold": _Number(0, 1),
            "reject_novelty": _Optional(_Number(0, None, low_open=True)),
            "novelty_quantile": _Number(0, 1, low_open=True), "method": _Choice(_identify_methods),
            "novelty_camera_dims": _Number(0, 44, integer=True), "novelty_twin_out": _Bool(),
            "novelty_population": _Bool(),
            "max_frames": _Number(1, MAX_FRAMES, integer=True), "decisive_margin": _Number(0, 1),
            "method_choice_margin": _Number(0, None),
            "window_samples": _Number(1, MAX_FRAMES, integer=True),
            "calibration_folds": _Number(1, 1000, integer=True),
            "calibration_frames_per_subject": _Number(1, _COUNT, integer=True),
            "calibration_windows_per_subject": _Number(1, MAX_FRAMES, integer=True),
        }, "identify")
        if self.max_frames < self.frames:
            raise InvalidParameter("identify", "max_frames", self.max_frames,
                                   f"at least identify.frames ({self.frames}); equal to it for the paper's fixed-F decision")

@dataclass(frozen=True)
class PaperParams:
    """All of the above, as one object a mission or CLI can override."""

    filter: FilterParams = field(default_factory=FilterParams)
    embedding: EmbeddingParams = field(default_factory=EmbeddingParams)
    classifier: ClassifierParams = field(default_factory=ClassifierParams)
    identify: IdentifyParams = field(default_factory=IdentifyParams)

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, f.default_factory):
                raise InvalidParameter("params", f.name, value, f"a {f.default_factory.__name__}")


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
        InputError: naming the assignment, for an unknown section or field, a
            value of the wrong type or one outside the field's range or
            choices (``identify.frames=0``, ``classifier.svm_gamma=banana``,
            ``identify.method=bogus``).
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
        try:  # every field's range or choices, checked by the dataclass (see _validate)
            params = dataclasses.replace(params, **{section: dataclasses.replace(part, **{name: value})})
        except InvalidParameter as exc:
            raise InputError(f"found {text!r}, expected {exc.expected} (the default is "
                             f"{getattr(type(part)(), name)!r})", where) from None
    return params
