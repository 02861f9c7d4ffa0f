"""Turning window scores into probabilities of being right, and measuring how well they are.

A decision over F frames yields a score per known person (log-probabilities,
vote shares, a summed log-likelihood …). Its confidence is only worth a
threshold when it is *calibrated*: among decisions made with confidence 0.8,
80 % are right. :class:`TemperatureScaling` (Guo et al. 2017, "On
Calibration of Modern Neural Networks") fits one temperature ``T`` on
held-out windows so that ``softmax(logits / T)`` minimises the negative
log-likelihood of the true labels; for a sum of per-frame log-probabilities
it is per-frame temperature scaling, and ``T`` also absorbs the correlation
between frames of one window (F correlated frames carry less evidence than F
independent ones, and the naive product would be overconfident).

When every held-out window is right, the NLL keeps falling as ``T`` → 0 and
would certify every future decision at confidence 1. The fit is therefore
capped by what the held-out evidence supports: the mean confidence may not
exceed Laplace's rule of succession, ``(right + 1) / (windows + 2)`` (999 of
1,000 right windows allow at most 0.998).

A sequential decision (:attr:`perception.params.IdentifyParams.max_frames`)
may gather 2F, 4F … frames. One temperature fitted at F does not fit them:
the frames of a window share the person's posture habits of the day, so
evidence grows more slowly than the frame count, and a summed likelihood
over 200 frames would be far more confident than it is right. Training
therefore fits a temperature per window length (the lengths the open-set
radius is calibrated at), and :func:`temperature_at` reads between them.

:func:`expected_calibration_error` and :func:`reliability` report the
outcome (``diverid evaluate``).
"""

from __future__ import annotations

import numpy as np

LOG_FLOOR = 1e-4
"""Probabilities are clipped to at least this before their logarithm (a KNN's
0 of 5 neighbours, an SVM's 1e-7): one contradicting frame then costs at
most log(1e4) ≈ 9.2 nats, not infinity."""

TEMPERATURE_BOUNDS = (1e-2, 1e3)
"""Search range of the fitted temperature."""


def log_scores(scores: np.ndarray) -> np.ndarray:
    """``log(max(scores, LOG_FLOOR))``: probabilities or shares as logits."""
    return np.log(np.maximum(np.asarray(scores, dtype=np.float64), LOG_FLOOR))


def softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax of ``(N, C)`` logits (stable)."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def log_softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise log of :func:`softmax` (stable)."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))


def negative_log_likelihood(logits: np.ndarray, truth: np.ndarray, temperature: float = 1.0) -> float:
    """Mean NLL of the true class under ``softmax(logits / temperature)``."""
    log_p = log_softmax(np.asarray(logits, dtype=np.float64) / temperature)
    return float(-np.mean(log_p[np.arange(len(log_p)), truth]))


class TemperatureScaling:
    """One temperature for a decision's logits, fitted on held-out windows.

    scikit-learn's estimator contract: ``fit(logits, truth)`` learns
    ``temperature_`` and returns self; ``predict_proba(logits)``.

    Args:
        default: the temperature used before fitting, or when there is
            nothing to fit on (a documented fallback chosen by the caller).
    """

    def __init__(self, default: float = 1.0):
        self.default = default

    def fit(self, logits, truth) -> "TemperatureScaling":
        """Minimise the NLL of ``truth`` (class indices ``(N,)``) over ``T`` (bounded, on log T)."""
        from scipy.optimize import minimize_scalar

        logits = np.asarray(logits, dtype=np.float64)
        truth = np.asarray(truth, dtype=np.int64)
        if logits.ndim != 2 or len(logits) != len(truth):
            raise ValueError(f"logits (N, C) and truth (N,) expected, got {logits.shape} and {truth.shape}")
        if not len(truth):
            self.temperature_ = float(self.default)
            return self
        lo, hi = np.log(TEMPERATURE_BOUNDS)
        best = minimize_scalar(lambda log_t: negative_log_likelihood(logits, truth, float(np.exp(log_t))),
                               bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
        right = int(np.sum(np.argmax(logits, axis=1) == truth))
        supported = (right + 1) / (len(truth) + 2)
        self.temperature_ = max(float(np.exp(best.x)), self._temperature_for(logits, supported))
        return self

    @staticmethod
    def _temperature_for(logits: np.ndarray, mean_confidence: float) -> float:
        """The smallest temperature whose mean confidence is at most ``mean_confidence`` (bisection
        on log T: the confidence falls as T grows)."""
        def confidence(log_t: float) -> float:
            return float(softmax(logits / np.exp(log_t)).max(axis=1).mean())

        lo, hi = np.log(TEMPERATURE_BOUNDS)
        if confidence(lo) <= mean_confidence:
            return float(np.exp(lo))
        if confidence(hi) > mean_confidence:
            return float(np.exp(hi))
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if confidence(mid) > mean_confidence else (lo, mid)
        return float(np.exp(hi))

    @property
    def temperature(self) -> float:
        return getattr(self, "temperature_", float(self.default))

    def predict_proba(self, logits) -> np.ndarray:
        return softmax(np.asarray(logits, dtype=np.float64) / self.temperature)


def temperature_at(lengths, temperatures, frames: int, additive: bool = False) -> float:
    """The temperature for a window of ``frames`` frames, from temperatures fitted at ``lengths``.

    Linear in log T over log length between calibrated lengths (temperatures
    grow roughly as a power of the length). Shorter than the first length:
    its temperature. Longer than the last: its temperature, times
    ``frames / lengths[-1]`` when the logits are ``additive`` (a sum over
    frames, which keeps growing: the confidence then stays where the longest
    calibrated window put it instead of rising unchecked).
    """
    lengths = np.asarray(lengths, dtype=np.float64)
    temperatures = np.asarray(temperatures, dtype=np.float64)
    if lengths.ndim != 1 or lengths.shape != temperatures.shape or not len(lengths):
        raise ValueError(f"lengths and temperatures must be equal-length 1-d arrays, got "
                         f"{lengths.shape} and {temperatures.shape}")
    log_t = float(np.interp(np.log(max(frames, 1)), np.log(lengths), np.log(temperatures)))
    if additive and frames > lengths[-1]:
        log_t += float(np.log(frames / lengths[-1]))
    return float(np.exp(log_t))


def reliability(confidence, correct, bins: int = 10) -> list[dict]:
    """Per confidence bin (equal width on [0, 1]): count, mean confidence, accuracy."""
    confidence = np.asarray(confidence, dtype=np.float64)
    correct = np.asarray(correct, dtype=bool)
    which = np.minimum((confidence * bins).astype(int), bins - 1)
    out = []
    for b in range(bins):
        mask = which == b
        if mask.any():
            out.append({"low": b / bins, "high": (b + 1) / bins, "count": int(mask.sum()),
                        "confidence": float(confidence[mask].mean()), "accuracy": float(correct[mask].mean())})
    return out


def expected_calibration_error(confidence, correct, bins: int = 10) -> float:
    """ECE: the count-weighted mean of |accuracy − confidence| over confidence bins.

    0 for a perfectly calibrated confidence; a confidence of 0.95 on
    decisions right half of the time gives 0.45.
    """
    confidence = np.asarray(confidence, dtype=np.float64)
    if not len(confidence):
        return float("nan")
    return float(sum(r["count"] * abs(r["accuracy"] - r["confidence"])
                     for r in reliability(confidence, correct, bins)) / len(confidence))
