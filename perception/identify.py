"""Deciding who a person is from F filtered frames (paper §III-B, DATA COLLECTION → IDENTIFICATION).

Three ways to turn F per-frame ADR vectors into one decision
(:data:`METHODS`), all vectorised over windows for evaluation:

- ``"vote"``: classify every frame, the most frequent label wins;
  confidence = its share of the votes.
- ``"mean_proba"``: average the per-frame class probabilities; confidence =
  the winner's mean probability.
- ``"aggregate"``: aggregate the features first — the element-wise median
  ADR over the F frames (robust to the odd bad pose that slipped through the
  filter) — and classify that one vector; confidence = its probability.

``diverid evaluate`` and ``benchmarks/bench_perception.py`` measure all three;
the default (:attr:`perception.params.IdentifyParams.method`) is the best
measured. For the mission, :meth:`Identifier.evidence` accumulates frames as
they are collected (per-frame work done on arrival), so the decision itself
takes microseconds even with the 0.7 M multiply-add embedding per frame.

Open-set rejection: the answer is "none of the known people"
(``label=None``) when the confidence is below
``IdentifyParams.reject_threshold``, or when the window lies farther than
``IdentifyParams.reject_novelty`` calibration radii from every known
person (:mod:`perception.novelty`; for models calibrated at training).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .embedding import check_features
from .features import NUM_ADRS
from .novelty import calibration_of
from .params import IdentifyParams

METHODS: tuple[str, ...] = ("vote", "mean_proba", "aggregate")


@dataclass(frozen=True)
class Identification:
    """The outcome of one identification.

    Attributes:
        label: the identified subject, or None for "none of the known people".
        confidence: in [0, 1]; how strongly the frames support the best label
            (see :data:`METHODS`). Reported even when ``label`` is None.
        probabilities: score of every known label (sums to 1).
        method: the decision method used.
        best: the best-scoring known label, even when rejected.
        novelty: distance of the frames to the nearest known person, in
            calibration radii (None for a model without the calibration).
    """

    label: str | None
    confidence: float
    probabilities: dict[str, float] = field(default_factory=dict)
    method: str = ""
    best: str | None = None
    novelty: float | None = None

    @property
    def known(self) -> bool:
        """True when the frames matched one of the known people."""
        return self.label is not None


def window_scores(model, windows, method: str) -> np.ndarray:
    """Class scores ``(W, C)`` of each window of frames.

    Args:
        model: anything with ``predict_proba`` on ``(N, 45)`` ADRs and ``classes_``.
        windows: ``(W, F, 45)`` ADRs, F frames per decision.
        method: one of :data:`METHODS`.
    """
    return _window_scores(model, windows, method, with_novelty=False)[0]


def _window_scores(model, windows, method: str, with_novelty: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Class scores ``(W, C)`` and, if asked and the model is calibrated, novelty ``(W,)``."""
    windows = np.asarray(windows, dtype=float)
    if windows.ndim != 3 or windows.shape[2] != NUM_ADRS or windows.shape[1] < 1:
        raise ValueError(f"windows must have shape (W, F>=1, {NUM_ADRS}), got {windows.shape}")
    if method not in METHODS:
        raise ValueError(f"unknown identification method {method!r}; expected one of {METHODS}")
    w, f, _ = windows.shape
    novelty = calibration_of(model) if with_novelty else None
    if method == "aggregate":
        if novelty is None:
            return model.predict_proba(np.median(windows, axis=1)), None
        proba, features = model.predict_proba_and_features(np.median(windows, axis=1))
        return proba, novelty.score_means(features)
    flat = windows.reshape(w * f, NUM_ADRS)
    if novelty is None:
        proba, scores = model.predict_proba(flat).reshape(w, f, -1), None
    else:
        proba, features = model.predict_proba_and_features(flat)
        proba, scores = proba.reshape(w, f, -1), novelty.score(features.reshape(w, f, -1))
    if method == "mean_proba":
        return proba.mean(axis=1), scores
    winners = np.argmax(proba, axis=2)
    return (winners[..., None] == np.arange(proba.shape[2])).mean(axis=1), scores


class Identifier:
    """Identifies a person from a batch of frames with one trained model.

    Args:
        model: a fitted model (e.g. an :class:`~perception.classifiers.ADRClassifier`).
        params: F, the rejection threshold and the default method.
        method: overrides ``params.method``.
    """

    def __init__(self, model, params: IdentifyParams = IdentifyParams(), method: str | None = None):
        self.model = model
        self.params = params
        self.method = method or params.method
        if self.method not in METHODS:
            raise ValueError(f"unknown identification method {self.method!r}; expected one of {METHODS}")
        self._labels = tuple(str(c) for c in model.classes_)

    @property
    def labels(self) -> tuple[str, ...]:
        """The people this identifier knows."""
        return self._labels

    def identify(self, adrs) -> Identification:
        """Decide from ``adrs`` ``(F, 45)``: the F filtered frames of one person.

        Raises:
            ValueError: wrong shape, no frames, or NaN/inf values.
        """
        adrs = check_features(adrs, NUM_ADRS, "ADRs")
        if len(adrs) == 0:
            raise ValueError("need at least one frame to identify")
        scores, novelty = _window_scores(self.model, adrs[None], self.method, self._uses_novelty)
        return self._identification(scores[0], None if novelty is None else float(novelty[0]))

    @property
    def _uses_novelty(self) -> bool:
        return self.params.reject_novelty is not None and calibration_of(self.model) is not None

    def evidence(self) -> "Evidence":
        """An empty :class:`Evidence` to feed frames into as they are collected."""
        return Evidence(self)

    def _accepted(self, confidence, novelty):
        accepted = np.asarray(confidence) >= self.params.reject_threshold
        if novelty is not None and self.params.reject_novelty is not None:
            accepted &= np.asarray(novelty) <= self.params.reject_novelty
        return accepted

    def _identification(self, scores: np.ndarray, novelty: float | None = None) -> Identification:
        best = int(np.argmax(scores))
        confidence = float(scores[best])
        label = self._labels[best]
        return Identification(label=label if self._accepted(confidence, novelty) else None,
                              confidence=confidence,
                              probabilities=dict(zip(self._labels, scores.tolist())),
                              method=self.method, best=label, novelty=novelty)

    def decide(self, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised decisions for ``(W, F, 45)`` windows.

        Returns:
            ``(best (W,) int index into labels, confidence (W,), accepted (W,) bool)``.
        """
        best, confidence, accepted, _ = self.decide_with_novelty(windows)
        return best, confidence, accepted

    def decide_with_novelty(self, windows):
        """:meth:`decide` plus the windows' novelty ``(W,)`` (None for an uncalibrated model)."""
        scores, novelty = _window_scores(self.model, windows, self.method, self._uses_novelty)
        best = np.argmax(scores, axis=1)
        confidence = scores[np.arange(len(scores)), best]
        return best, confidence, self._accepted(confidence, novelty), novelty


class Evidence:
    """Frames of one person accumulated during DATA COLLECTION.

    :meth:`add` does the per-frame work (embedding, classification) as each
    frame arrives, so the final :meth:`identify` only combines stored
    scores — microseconds, whatever the model. Same decision as
    :meth:`Identifier.identify` on all the added frames.
    """

    def __init__(self, identifier: Identifier):
        self.identifier = identifier
        self._parts: list[np.ndarray] = []
        self._count = 0
        self._novelty = calibration_of(identifier.model) if identifier._uses_novelty else None
        self._feature_sum = None  # running sum of the frames' features (their mean gives the novelty)

    def __len__(self) -> int:
        """Frames added so far."""
        return self._count

    def add(self, adrs) -> None:
        """Add one ``(45,)`` or several ``(n, 45)`` filtered frames."""
        adrs = check_features(adrs, NUM_ADRS, "ADRs")
        if self.identifier.method == "aggregate":
            self._parts.append(adrs)  # aggregated at decision time
        else:
            if self._novelty is None:
                proba = self.identifier.model.predict_proba(adrs)
            else:
                proba, features = self.identifier.model.predict_proba_and_features(adrs)
                total = features.sum(axis=0)
                self._feature_sum = total if self._feature_sum is None else self._feature_sum + total
            if self.identifier.method == "vote":
                proba = (np.argmax(proba, axis=1)[:, None] == np.arange(proba.shape[1])).astype(float)
            self._parts.append(proba)
        self._count += len(adrs)

    def clear(self) -> None:
        self._parts.clear()
        self._count = 0
        self._feature_sum = None

    def identify(self) -> Identification:
        """Decide from every frame added so far."""
        if not self._count:
            raise ValueError("no frames added yet")
        if len(self._parts) > 1:
            self._parts = [np.concatenate(self._parts)]
        stacked = self._parts[0]
        novelty = None
        if self.identifier.method == "aggregate":
            if self._novelty is None:
                scores = self.identifier.model.predict_proba(np.median(stacked, axis=0)[None])[0]
            else:
                proba, features = self.identifier.model.predict_proba_and_features(np.median(stacked, axis=0)[None])
                scores, novelty = proba[0], float(self._novelty.score_means(features)[0])
        else:
            scores = stacked.mean(axis=0)
            if self._novelty is not None:
                novelty = float(self._novelty.score_means(self._feature_sum / self._count)[0])
        return self.identifier._identification(scores, novelty)
