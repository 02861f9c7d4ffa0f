"""A linear-Gaussian per-frame likelihood of the log-ADRs (the ``"gaussian"`` decision method).

Each known person's log-ADRs are modelled as a Gaussian with their own mean
and a covariance shared by everyone — linear discriminant analysis, fitted by
scikit-learn (:class:`~sklearn.discriminant_analysis.LinearDiscriminantAnalysis`,
least-squares solver, Ledoit–Wolf shrinkage of the covariance so a few dozen
frames per diver on-line still give a well-conditioned one) with equal
priors: a decision must not favour whoever the training footage filmed most.

A frame's class log-likelihood is then linear in its log-ADRs,
``log p(x | c) = x·w_c + b_c`` up to a term the classes share, so a window's
summed log-likelihood is ``(Σ_f x_f)·w_c + F·b_c``: the evidence of every
frame, kept, at the cost of one product per decision. Frames of one person
are not independent (their posture and the camera stay the same through a
window), so the sum is overconfident by a factor that
:func:`perception.training.calibrate_decisions` measures across sessions as
the method's temperature.

Why log-ADRs rather than a model's own features: identity lives there and
nothing was learned away (as for the open set, :mod:`perception.novelty`).
On the realistic preset (six training days, the robot's test session; seeds
0–2, medians) scikit-learn's LDA summed over 50 frames decided 98.6 % of the
windows right on log-ADRs and 95.9 % on the All embedding's 16-d output.

Why equal priors: scikit-learn's default prior is each person's share of the
training frames, and summed over F frames it counts F times, favouring the
people whose poses passed the filter most often in training — nothing to do
with who stands before the robot. Against equal priors it was worth 1.4 and
3.4 points to the reference on seeds 1 and 2 of the realistic preset (none
on seed 0), and cost it 5 points on the harsh preset (88.3 against 93.5 %,
seeds 0–2; ``benchmarks/bench_perception.py`` prints both).

Stored as plain arrays (``coef``, ``intercept``, ``classes`` and the shared
``precision`` Σ⁻¹): inference is numpy, and a model file loads without
executing code.

On-line (:func:`perception.training.train_online_models`) the divers in the
water get their means from the frames of their one visit, and keep the
pre-trained precision (:meth:`LinearGaussian.with_means`), as the open set
keeps its covariance: a few seconds of one visit show neither the spread
between visits (another heading, another posture) nor enough frames for a
45 × 45 covariance, and the pre-trained temperatures were calibrated with the
pre-trained one. Fitted on the visit alone, the covariance is too narrow and
the summed evidence overconfident: in ``diverid trials --framework online``
(seeds 0–2, 144 missions) it took a diver for the target in four missions
where the ``window`` head had not, in the one logged with confidence 0.99
and 1.0; with the pre-trained covariance in three, there with 0.76 and
0.9997 (README, "What the trials give").
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin

from .calibration import softmax
from .embedding import check_features, check_labels
from .features import NUM_ADRS, log_adrs

ARRAY_KINDS = {"coef": "f", "intercept": "f", "classes": "U", "precision": "f"}
"""The arrays :meth:`LinearGaussian.to_arrays` writes, with their numpy dtype kinds
(``precision`` is absent from model files of format version 3 and older)."""


class LinearGaussian(ClassifierMixin, BaseEstimator):
    """Shared-covariance Gaussian class model of log-ADRs (LDA with equal priors).

    Takes ADRs ``(N, 45)`` (their logs are taken inside), like every model.

    Attributes:
        classes_: the known people, sorted.
        coef_: ``(C, 45)`` ``Σ⁻¹ μ_c``.
        intercept_: ``(C,)`` ``-½ μ_cᵀ Σ⁻¹ μ_c``.
        precision_: ``(45, 45)`` ``Σ⁻¹``, or None (loaded from a file that
            lacks it: :meth:`with_means` is then unavailable).
    """

    def fit(self, X, y) -> "LinearGaussian":
        from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

        X = check_features(X, NUM_ADRS, "ADRs")
        self.classes_, yi = check_labels(y, len(X))
        c = len(self.classes_)
        if np.bincount(yi, minlength=c).min() < 2:
            raise ValueError("every class needs at least 2 samples to estimate its mean and spread")
        lda = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto", priors=np.full(c, 1.0 / c))
        lda.fit(log_adrs(X), yi)
        # sklearn keeps a single discriminant for two classes; the per-class form serves any number
        means = lda.means_
        self.coef_ = np.linalg.lstsq(lda.covariance_, means.T, rcond=None)[0].T
        self.intercept_ = -0.5 * np.sum(means * self.coef_, axis=1)
        precision = np.linalg.inv(lda.covariance_)
        self.precision_ = 0.5 * (precision + precision.T)
        self.n_features_in_ = X.shape[1]
        return self

    def with_means(self, X, y) -> "LinearGaussian":
        """A copy knowing the people of ``(X, y)``: their means from these ADRs,
        this model's shared precision (for the on-line models: see the module)."""
        if getattr(self, "precision_", None) is None:
            raise ValueError("this linear-Gaussian likelihood has no stored precision (models of format "
                             "version 3 or older): retrain with 'diverid train'")
        X = check_features(X, NUM_ADRS, "ADRs")
        classes, yi = check_labels(y, len(X))
        members = np.eye(len(classes))[yi]  # every class has rows: the classes are y's own labels
        means = members.T @ log_adrs(X) / members.sum(axis=0)[:, None]
        other = LinearGaussian()
        other.classes_ = classes
        other.precision_ = self.precision_
        other.coef_ = means @ self.precision_
        other.intercept_ = -0.5 * np.sum(means * other.coef_, axis=1)
        other.n_features_in_ = NUM_ADRS
        return other

    def frame_log_likelihood(self, X) -> np.ndarray:
        """``(N, C)`` class log-likelihoods of each frame, up to a constant the classes share."""
        X = check_features(X, NUM_ADRS, "ADRs")
        return log_adrs(X) @ self.coef_.T + self.intercept_

    def window_log_likelihood(self, windows) -> np.ndarray:
        """``(W, C)`` log-likelihoods of windows of frames ``(W, F, 45)``, summed over the frames."""
        windows = np.asarray(windows, dtype=np.float64)
        frames = windows.shape[1]
        return log_adrs(windows).sum(axis=1) @ self.coef_.T + frames * self.intercept_

    def predict_proba(self, X) -> np.ndarray:
        """Per-frame posterior with equal priors (scikit-learn's ``predict_proba``)."""
        return softmax(self.frame_log_likelihood(X))

    def predict(self, X) -> np.ndarray:
        return self.classes_[np.argmax(self.frame_log_likelihood(X), axis=1)]

    def to_arrays(self) -> dict[str, np.ndarray]:
        arrays = {"coef": self.coef_, "intercept": self.intercept_, "classes": self.classes_.astype(str)}
        if getattr(self, "precision_", None) is not None:
            arrays["precision"] = self.precision_
        return arrays

    @classmethod
    def from_arrays(cls, arrays: dict, need_precision: bool = True) -> "LinearGaussian":
        """The model :meth:`to_arrays` wrote; ``need_precision`` False accepts one without
        ``precision`` (files of format version 3 and older). ValueError names a bad array."""
        for key in ARRAY_KINDS:
            if key not in arrays and (key != "precision" or need_precision):
                raise ValueError(f"missing array {key!r}")
        classes = np.asarray(arrays["classes"]).astype(str)
        coef, intercept = np.asarray(arrays["coef"]), np.asarray(arrays["intercept"])
        c = len(classes)
        if classes.ndim != 1 or c < 2:
            raise ValueError(f"array 'classes' has shape {classes.shape} (expected at least 2 labels)")
        if coef.shape != (c, NUM_ADRS):
            raise ValueError(f"array 'coef' has shape {coef.shape} (expected ({c}, {NUM_ADRS}))")
        if intercept.shape != (c,):
            raise ValueError(f"array 'intercept' has shape {intercept.shape} (expected ({c},))")
        precision = np.asarray(arrays["precision"]) if "precision" in arrays else None
        if precision is not None and precision.shape != (NUM_ADRS, NUM_ADRS):
            raise ValueError(f"array 'precision' has shape {precision.shape} (expected ({NUM_ADRS}, {NUM_ADRS}))")
        for key, values in (("coef", coef), ("intercept", intercept), ("precision", precision)):
            if values is not None and (values.dtype.kind != "f" or not np.isfinite(values).all()):
                raise ValueError(f"array {key!r} must hold finite floats")
        if precision is not None and not np.allclose(precision, precision.T, rtol=1e-9, atol=0):
            raise ValueError("array 'precision' is not symmetric (expected the inverse of a covariance)")
        model = cls()
        model.precision_ = None if precision is None else precision.astype(np.float64)
        model.classes_ = classes
        model.coef_ = coef.astype(np.float64)
        model.intercept_ = intercept.astype(np.float64)
        model.n_features_in_ = NUM_ADRS
        return model
