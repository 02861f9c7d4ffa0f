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

Open-set rejection: when the confidence is below
``IdentifyParams.reject_threshold`` the answer is "none of the known
people" (``label=None``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .embedding import check_features
from .features import NUM_ADRS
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
    """

    label: str | None
    confidence: float
    probabilities: dict[str, float] = field(default_factory=dict)
    method: str = ""
    best: str | None = None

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
    windows = np.asarray(windows, dtype=float)
    if windows.ndim != 3 or windows.shape[2] != NUM_ADRS or windows.shape[1] < 1:
        raise ValueError(f"windows must have shape (W, F>=1, {NUM_ADRS}), got {windows.shape}")
    w, f, _ = windows.shape
    if method == "aggregate":
        return model.predict_proba(np.median(windows, axis=1))
    proba = model.predict_proba(windows.reshape(w * f, NUM_ADRS)).reshape(w, f, -1)
    if method == "mean_proba":
        return proba.mean(axis=1)
    if method == "vote":
        winners = np.argmax(proba, axis=2)
        return (winners[..., None] == np.arange(proba.shape[2])).mean(axis=1)
    raise ValueError(f"unknown identification method {method!r}; expected one of {METHODS}")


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
        return self._identification(window_scores(self.model, adrs[None], self.method)[0])

    def evidence(self) -> "Evidence":
        """An empty :class:`Evidence` to feed frames into as they are collected."""
        return Evidence(self)

    def _identification(self, scores: np.ndarray) -> Identification:
        best = int(np.argmax(scores))
        confidence = float(scores[best])
        label = self._labels[best]
        return Identification(label=label if confidence >= self.params.reject_threshold else None,
                              confidence=confidence,
                              probabilities=dict(zip(self._labels, scores.tolist())),
                              method=self.method, best=label)

    def decide(self, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised decisions for ``(W, F, 45)`` windows.

        Returns:
            ``(best (W,) int index into labels, confidence (W,), accepted (W,) bool)``.
        """
        scores = window_scores(self.model, windows, self.method)
        best = np.argmax(scores, axis=1)
        confidence = scores[np.arange(len(scores)), best]
        return best, confidence, confidence >= self.params.reject_threshold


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

    def __len__(self) -> int:
        """Frames added so far."""
        return self._count

    def add(self, adrs) -> None:
        """Add one ``(45,)`` or several ``(n, 45)`` filtered frames."""
        adrs = check_features(adrs, NUM_ADRS, "ADRs")
        if self.identifier.method == "aggregate":
            self._parts.append(adrs)  # aggregated at decision time
        else:
            proba = self.identifier.model.predict_proba(adrs)
            if self.identifier.method == "vote":
                proba = (np.argmax(proba, axis=1)[:, None] == np.arange(proba.shape[1])).astype(float)
            self._parts.append(proba)
        self._count += len(adrs)

    def clear(self) -> None:
        self._parts.clear()
        self._count = 0

    def identify(self) -> Identification:
        """Decide from every frame added so far."""
        if not self._count:
            raise ValueError("no frames added yet")
        if len(self._parts) > 1:
            self._parts = [np.concatenate(self._parts)]
        stacked = self._parts[0]
        if self.identifier.method == "aggregate":
            scores = self.identifier.model.predict_proba(np.median(stacked, axis=0)[None])[0]
        else:
            scores = stacked.mean(axis=0)
        return self.identifier._identification(scores)
