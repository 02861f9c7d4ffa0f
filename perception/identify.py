"""Deciding who a person is from F filtered frames (paper §III-B, DATA COLLECTION → IDENTIFICATION).

Seven ways to turn F per-frame ADR vectors into one decision (:data:`METHODS`),
all vectorised over windows for evaluation. Each gives window *logits* (one
per known person); the confidence is their calibrated softmax
(:mod:`perception.calibration`), the probability that the decision is right:

- ``"vote"``: classify every frame, the most frequent label wins (logits:
  log vote shares) — the paper's reading;
- ``"mean_proba"``: average the per-frame class probabilities;
- ``"aggregate"``: the element-wise median ADR of the F frames, classified
  once (a per-frame classifier applied to a vector it never saw);
- ``"likelihood"``: the per-frame log-probabilities summed over the window —
  the normalised product of temperature-scaled per-frame probabilities, the
  evidence of every frame kept;
- ``"window"``: a head of the model's own kind (KNN, SVM, net) trained on
  window statistics — median and spread of the model's features over random
  F-frame windows of the training frames (:mod:`perception.windows`);
- ``"gaussian"``: a linear-Gaussian likelihood of the frames' log-ADRs (one
  mean per person, one shared covariance: LDA, :mod:`perception.gaussian`)
  fitted on the model's training frames, summed over the window. It does not
  use the model's head: a model that chooses it decides as the plain
  reference of its training set does;
- ``"combined"``: the calibrated posteriors of ``"likelihood"`` (the model's
  head) and ``"gaussian"`` (the log-ADRs) multiplied, as two experts that
  see the frames differently, then calibrated once more.

``diverid train`` calibrates a temperature per method on held-out sessions
and picks each model's method by cross-session accuracy
(:mod:`perception.training`); :attr:`IdentifyParams.method` ``"auto"`` (the
default) uses that choice. A model without that calibration falls back to
:data:`FALLBACK_METHOD`, temperature 1, and for the summed methods (:data:`SUMMED_METHODS`) a
temperature of F (the window weighs as one frame: conservative).

For the mission, :meth:`Identifier.evidence` accumulates frames as they are
collected (per-frame work done on arrival), so the decision itself takes
microseconds even with the 0.7 M multiply-add embedding per frame.

Open-set rejection: the answer is "none of the known people"
(``label=None``) when the confidence is below
``IdentifyParams.reject_threshold``, or when the window lies farther than
``IdentifyParams.reject_novelty`` cross-session radii from every known
person (:mod:`perception.novelty`; for models calibrated at training).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .calibration import log_scores, log_softmax, softmax, temperature_at
from .embedding import check_features
from .features import NUM_ADRS
from .novelty import calibration_of
from .params import IdentifyParams

METHODS: tuple[str, ...] = ("vote", "mean_proba", "aggregate", "likelihood", "window", "gaussian", "combined")
"""The decision methods, the paper's reading first (new ones go last: model files store
one temperature per method in this order)."""
SUMMED_METHODS: tuple[str, ...] = ("likelihood", "gaussian")
"""Methods whose logits are a sum over frames (their temperature grows with the window)."""
COMBINED = "combined"
COMBINED_OF: tuple[str, ...] = ("likelihood", "gaussian")
"""The methods whose calibrated posteriors ``"combined"`` multiplies."""
_PARTS = {"window": ("window_head", "window heads"), "gaussian": ("gaussian", "a linear-Gaussian likelihood"),
          COMBINED: ("gaussian", "a linear-Gaussian likelihood")}
"""The methods that need a part of the model besides its head: that part's attribute and name."""
_NO_FRAME_PROBA = ("aggregate", "gaussian")
"""Methods computed from the ADRs themselves, without per-frame probabilities."""
AUTO = "auto"
"""Method name meaning "the one chosen for this model at training"."""
FALLBACK_METHOD = "mean_proba"
"""Used by ``"auto"`` for a model trained without the cross-session choice."""


@dataclass(frozen=True)
class Identification:
    """The outcome of one identification.

    Attributes:
        label: the identified subject, or None for "none of the known people".
        confidence: in [0, 1]; the calibrated probability that ``best`` is
            right (see :data:`METHODS`). Reported even when ``label`` is None.
        probabilities: calibrated posterior of every known label (sums to 1).
        method: the decision method used.
        best: the best-scoring known label, even when rejected.
        novelty: distance of the frames to the nearest known person, in
            calibration radii (None for a model without the calibration).
        frames: how many frames the decision took.
        decisive: False while more frames could settle a decision too close to
            call (:attr:`perception.params.IdentifyParams.decisive_margin`),
            until ``max_frames``; a collector keeps collecting then.
    """

    label: str | None
    confidence: float
    probabilities: dict[str, float] = field(default_factory=dict)
    method: str = ""
    best: str | None = None
    novelty: float | None = None
    frames: int = 0
    decisive: bool = True

    @property
    def known(self) -> bool:
        """True when the frames matched one of the known people."""
        return self.label is not None


def available(model, method: str) -> bool:
    """Whether ``model`` has what ``method`` needs (a window head, a linear-Gaussian likelihood)."""
    part = _PARTS.get(method)
    return part is None or getattr(model, part[0], None) is not None


def available_methods(model, methods=METHODS) -> list[str]:
    """The methods of ``methods`` that ``model`` can use, in order."""
    return [m for m in methods if available(model, m)]


def resolve_method(model, method: str) -> str:
    """The concrete method ``method`` names for ``model`` (``"auto"`` → its chosen one)."""
    if method == AUTO:
        method = getattr(model, "method", None) or FALLBACK_METHOD
    if method not in METHODS:
        raise ValueError(f"unknown identification method {method!r}; expected {AUTO!r} or one of {METHODS}")
    if not available(model, method):
        raise ValueError(f"method {method!r} needs a model trained with {_PARTS[method][1]} "
                         "(retrain with 'diverid train')")
    return method


def temperature_of(model, method: str, frames: int) -> float:
    """The temperature of ``method``'s logits for a window of ``frames`` frames.

    The model's calibration per window length (``temperature_lengths`` and
    ``length_temperatures``, :func:`perception.calibration.temperature_at`),
    else its one temperature at F (models trained before the per-length
    calibration), else the fallback."""
    lengths = getattr(model, "temperature_lengths", ()) or ()
    curve = (getattr(model, "length_temperatures", None) or {}).get(method)
    if curve is not None and len(lengths):
        return temperature_at(lengths, curve, frames, additive=method in SUMMED_METHODS)
    temperatures = getattr(model, "temperatures", None) or {}
    if method in temperatures:
        return float(temperatures[method])
    return float(frames) if method in SUMMED_METHODS else 1.0


def frame_parts(model, windows: np.ndarray, method: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per-frame probabilities ``(W, F, C)`` and features ``(W, F, d)`` a method needs (else None)."""
    if method in _NO_FRAME_PROBA:
        return None, None
    w, f, _ = windows.shape
    flat = windows.reshape(w * f, NUM_ADRS)
    if method == "window":
        proba, features = model.predict_proba_and_features(flat)
        return proba.reshape(w, f, -1), features.reshape(w, f, -1)
    return model.predict_proba(flat).reshape(w, f, -1), None


def method_logits(model, method: str, windows: np.ndarray, proba=None, features=None) -> np.ndarray:
    """Window logits ``(W, C)`` of ``method`` from ``windows`` ``(W, F, 45)`` ADRs and, when
    already computed, their per-frame probabilities ``(W, F, C)`` and features ``(W, F, d)``."""
    if method == "aggregate":
        return log_scores(model.predict_proba(np.median(windows, axis=1)))
    if method == "gaussian":
        return model.gaussian_window_logits(windows)
    if method == COMBINED:
        return combine(model, {m: method_logits(model, m, windows, proba, features) for m in COMBINED_OF},
                       windows.shape[1])
    if method == "window":
        if features is None:
            _, features = frame_parts(model, windows, method)
        return log_scores(model.predict_window_proba(features))
    if proba is None:
        proba, _ = frame_parts(model, windows, method)
    if method == "mean_proba":
        return log_scores(proba.mean(axis=1))
    if method == "likelihood":
        return log_scores(proba).sum(axis=1)
    winners = np.argmax(proba, axis=2)  # vote
    return log_scores((winners[..., None] == np.arange(proba.shape[2])).mean(axis=1))


def combine(model, logits: dict[str, np.ndarray], frames: int, temperatures: dict[str, float] | None = None):
    """``"combined"``'s logits: the sum of the log-posteriors of :data:`COMBINED_OF`'s
    logits ``{method: (W, C)}``, each at its temperature for ``frames`` frames
    (the model's calibration unless ``temperatures`` gives them)."""
    return sum(log_softmax(logits[m] / (temperatures[m] if temperatures is not None
                                        else temperature_of(model, m, frames))) for m in COMBINED_OF)


def all_method_logits(model, windows: np.ndarray, methods=METHODS) -> dict[str, np.ndarray]:
    """``{method: (W, C) logits}``, the per-frame work done once for all methods."""
    windows = _check_windows(windows)
    methods = available_methods(model, methods)
    needs_features = "window" in methods
    proba = features = None
    if any(m not in _NO_FRAME_PROBA for m in methods):
        proba, features = frame_parts(model, windows, "window" if needs_features else "mean_proba")
    return {m: method_logits(model, m, windows, proba, features) for m in methods}


def indexed_method_logits(model, adrs, windows, methods=METHODS) -> list[dict[str, np.ndarray]]:
    """:func:`all_method_logits` for several sets of windows given as row indices into
    ``adrs`` ``(N, 45)`` (each an ``(W, n)`` int array; the lengths ``n`` may differ):
    the per-frame work is done once per row, however many windows draw on it.

    Returns one ``{method: (W, C) logits}`` per set of windows, in order."""
    adrs = check_features(adrs, NUM_ADRS, "ADRs")
    windows = [np.asarray(idx, dtype=np.int64) for idx in windows]
    for idx in windows:
        if idx.ndim != 2 or idx.shape[1] < 1:
            raise ValueError(f"window indices must have shape (W, n>=1), got {idx.shape}")
    methods = available_methods(model, methods)
    rows_proba = rows_features = None
    if any(m not in _NO_FRAME_PROBA for m in methods):
        rows_proba, rows_features = frame_parts(model, adrs[None], "window" if "window" in methods
                                                else "mean_proba")
    out = []
    for idx in windows:
        proba = None if rows_proba is None else rows_proba[0][idx]
        features = None if rows_features is None else rows_features[0][idx]
        out.append({m: method_logits(model, m, adrs[idx], proba, features) for m in methods})
    return out


def _check_windows(windows) -> np.ndarray:
    windows = np.asarray(windows, dtype=float)
    if windows.ndim != 3 or windows.shape[2] != NUM_ADRS or windows.shape[1] < 1:
        raise ValueError(f"windows must have shape (W, F>=1, {NUM_ADRS}), got {windows.shape}")
    return windows


def window_posterior(model, windows, method: str) -> np.ndarray:
    """Calibrated posterior ``(W, C)`` of each window of frames ``(W, F, 45)`` under ``method``."""
    windows = _check_windows(windows)
    method = resolve_method(model, method)
    logits = method_logits(model, method, windows)
    return softmax(logits / temperature_of(model, method, windows.shape[1]))


class Identifier:
    """Identifies a person from a batch of frames with one trained model.

    Args:
        model: a fitted model (e.g. an :class:`~perception.classifiers.ADRClassifier`).
        params: F, the rejection thresholds and the default method.
        method: overrides ``params.method``.
    """

    def __init__(self, model, params: IdentifyParams = IdentifyParams(), method: str | None = None):
        self.model = model
        self.params = params
        self.method = resolve_method(model, method or params.method)
        self._labels = tuple(str(c) for c in model.classes_)

    @property
    def labels(self) -> tuple[str, ...]:
        """The people this identifier knows."""
        return self._labels

    @property
    def _novelty(self):
        return calibration_of(self.model) if self.params.reject_novelty is not None else None

    def identify(self, adrs) -> Identification:
        """Decide from ``adrs`` ``(F, 45)``: the F filtered frames of one person.

        Raises:
            ValueError: wrong shape, no frames, or NaN/inf values.
        """
        adrs = check_features(adrs, NUM_ADRS, "ADRs")
        if len(adrs) == 0:
            raise ValueError("need at least one frame to identify")
        best, confidence, accepted, posterior, novelty = self._decide(adrs[None])
        return self._identification(posterior[0], None if novelty is None else float(novelty[0]), len(adrs))

    def evidence(self) -> "Evidence":
        """An empty :class:`Evidence` to feed frames into as they are collected."""
        return Evidence(self)

    def _accepted(self, confidence, novelty):
        accepted = np.asarray(confidence) >= self.params.reject_threshold
        if novelty is not None and self.params.reject_novelty is not None:
            accepted &= np.asarray(novelty) <= self.params.reject_novelty
        return accepted

    def _posterior(self, logits: np.ndarray, frames: int) -> np.ndarray:
        return softmax(logits / temperature_of(self.model, self.method, frames))

    @property
    def sequential(self) -> bool:
        """True when a decision may gather more than F frames (``max_frames`` > ``frames``)."""
        return self.params.max_frames > self.params.frames

    def _clear(self, confidence, novelty):
        """``(clearly known, clearly nobody known)`` for arrays of confidences and novelties."""
        p = self.params
        confidence = np.asarray(confidence, dtype=np.float64)
        confident = confidence >= p.reject_threshold
        if novelty is None or p.reject_novelty is None:
            return confident, np.zeros(confidence.shape, dtype=bool)
        novelty = np.asarray(novelty, dtype=np.float64)
        inside = novelty <= (1 - p.decisive_margin) * p.reject_novelty
        beyond = novelty >= (1 + p.decisive_margin) * p.reject_novelty  # whatever the confidence
        return confident & inside & ~beyond, beyond

    def decisive(self, confidence, novelty, frames):
        """Whether a decision on ``frames`` frames should stand, or more frames be gathered.

        Decisive at ``max_frames``, or when clear: clearly known (confidence at
        least ``reject_threshold`` and novelty at most ``1 - decisive_margin``
        times ``reject_novelty``) or clearly nobody known (novelty at least
        ``1 + decisive_margin`` times it). Scalars give a bool; arrays a boolean array."""
        known, nobody = self._clear(confidence, novelty)
        done = known | nobody | (np.asarray(frames) >= self.params.max_frames)
        return bool(done) if np.ndim(done) == 0 else done

    def accepts(self, confidence, novelty):
        """Whether :meth:`identify` names the best label (arrays allowed). A
        sequential decision names someone only when clearly known: one that
        stays too close to call up to ``max_frames`` is "nobody known" (it must
        never make the robot follow a stranger)."""
        if not self.sequential:
            return self._accepted(confidence, novelty)
        return self._clear(confidence, novelty)[0]

    def _identification(self, posterior: np.ndarray, novelty: float | None, frames: int) -> Identification:
        best = int(np.argmax(posterior))
        confidence = float(posterior[best])
        label = self._labels[best]
        return Identification(label=label if self.accepts(confidence, novelty) else None,
                              confidence=confidence,
                              probabilities=dict(zip(self._labels, posterior.tolist())),
                              method=self.method, best=label, novelty=novelty, frames=int(frames),
                              decisive=bool(self.decisive(confidence, novelty, frames)))

    def _decide(self, windows, proba=None, features=None):
        windows = _check_windows(windows)
        posterior = self._posterior(method_logits(self.model, self.method, windows, proba, features),
                                    windows.shape[1])
        novelty = self._novelty.score(windows) if self._novelty is not None else None
        best = np.argmax(posterior, axis=1)
        confidence = posterior[np.arange(len(posterior)), best]
        return best, confidence, self._accepted(confidence, novelty), posterior, novelty

    def decide(self, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised decisions for ``(W, F, 45)`` windows.

        Returns:
            ``(best (W,) int index into labels, confidence (W,), accepted (W,) bool)``.
        """
        best, confidence, accepted, _, _ = self._decide(windows)
        return best, confidence, accepted

    def decide_with_novelty(self, windows, proba=None, features=None):
        """:meth:`decide` plus the windows' novelty ``(W,)`` (None for an uncalibrated model).

        ``proba`` ``(W, F, C)`` and ``features`` ``(W, F, d)``: the frames'
        per-frame probabilities and head features when already computed (an
        evaluation scoring many windows of the same frames).
        """
        best, confidence, accepted, _, novelty = self._decide(windows, proba, features)
        return best, confidence, accepted, novelty


class Evidence:
    """Frames of one person accumulated during DATA COLLECTION.

    :meth:`add` does the per-frame work (embedding, classification) as each
    frame arrives, so the final :meth:`identify` only combines stored
    results — microseconds for every method but ``aggregate`` (one more
    classification; ``"gaussian"`` is one product of the frames' summed
    log-ADRs). Same decision as :meth:`Identifier.identify` on all the
    added frames.
    """

    def __init__(self, identifier: Identifier):
        self.identifier = identifier
        self._adrs: list[np.ndarray] = []
        self._proba: list[np.ndarray] = []
        self._features: list[np.ndarray] = []
        self._count = 0

    def __len__(self) -> int:
        """Frames added so far."""
        return self._count

    def add(self, adrs) -> None:
        """Add one ``(45,)`` or several ``(n, 45)`` filtered frames."""
        adrs = check_features(adrs, NUM_ADRS, "ADRs")
        method, model = self.identifier.method, self.identifier.model
        if method == "window":
            proba, features = model.predict_proba_and_features(adrs)
            self._features.append(features)
            self._proba.append(proba)
        elif method not in _NO_FRAME_PROBA:
            self._proba.append(model.predict_proba(adrs))
        self._adrs.append(adrs)
        self._count += len(adrs)

    def clear(self) -> None:
        for parts in (self._adrs, self._proba, self._features):
            parts.clear()
        self._count = 0

    @staticmethod
    def _stacked(parts: list[np.ndarray]) -> np.ndarray | None:
        if not parts:
            return None
        if len(parts) > 1:
            parts[:] = [np.concatenate(parts)]
        return parts[0][None]

    def identify(self) -> Identification:
        """Decide from every frame added so far."""
        if not self._count:
            raise ValueError("no frames added yet")
        ident = self.identifier
        adrs = self._stacked(self._adrs)
        logits = method_logits(ident.model, ident.method, adrs, self._stacked(self._proba),
                               self._stacked(self._features))
        novelty = ident._novelty
        score = None if novelty is None else float(novelty.score(adrs)[0])
        return ident._identification(ident._posterior(logits, self._count)[0], score, self._count)
