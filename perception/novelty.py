"""Open-set evidence from distances: is a window of frames anyone the model knows?

A classifier's confidence says which known person a window looks *most*
like, not whether it looks like any of them: on the default synthetic set
the Diver models give swimmers they never saw about the same confidence as
divers (rejection by confidence alone: 26 % of unknown windows). Distances
do better. :class:`CentroidNovelty` standardises the model's features
(z-scores over the training rows), takes each known person's centroid, and
scores a window by how far the mean of its frames lies from the nearest
centroid, in units of a *calibration radius*: the ``quantile`` of the same
distance over bootstrapped ``frames``-frame windows of the training data. A
novelty above :attr:`perception.params.IdentifyParams.reject_novelty` (2 by
default) means "none of the known people". Windows of another session sit
farther out than the training ones (other distance, other camera): on the
default synthetic set (``diverid evaluate``, F = 50) known people's test
windows reach 1.9 radii, and the Diver models reject 70 % (embedded) to
100 % (raw ADRs) of the swimmers' windows and none of the divers'. In the
simulated water, ANSUR people the models never saw score 1.3–5.4 radii
against 0.6–1.8 for the divers.

The calibration holds for windows of ``frames`` frames: a shorter window's
mean is noisier and scores higher.
"""

from __future__ import annotations

import numpy as np

ARRAY_KEYS = ("novelty_mean", "novelty_scale", "novelty_centroids", "novelty_radius", "novelty_frames")
"""Names of the arrays :meth:`CentroidNovelty.to_arrays` writes (stored beside a model's head)."""


def calibration_of(model) -> "CentroidNovelty | None":
    """``model``'s fitted open-set calibration (its ``novelty`` attribute), or None."""
    novelty = getattr(model, "novelty", None)
    return novelty if novelty is not None and hasattr(novelty, "radius_") else None


class CentroidNovelty:
    """Distance of a window's mean feature to the nearest known centroid, in calibration radii.

    Args:
        frames: frames per calibration window (F of the decision).
        quantile: the calibration radius is this quantile of the training
            windows' distances.
        windows_per_class: random calibration windows drawn per person.
        seed: of the window draw.
    """

    def __init__(self, frames: int = 50, quantile: float = 0.99, windows_per_class: int = 200, seed: int = 0):
        self.frames = int(frames)
        self.quantile = float(quantile)
        self.windows_per_class = int(windows_per_class)
        self.seed = seed

    def fit(self, features: np.ndarray, labels: np.ndarray, n_classes: int) -> "CentroidNovelty":
        """Calibrate on training ``features`` ``(N, d)`` with class indices ``labels`` ``(N,)``."""
        Z = np.asarray(features, dtype=np.float64)
        self.mean_ = Z.mean(axis=0)
        scale = Z.std(axis=0)
        self.scale_ = np.where(scale > 0, scale, 1.0)
        Z = (Z - self.mean_) / self.scale_
        labels = np.asarray(labels)
        counts = np.bincount(labels, minlength=n_classes)
        sums = np.zeros((n_classes, Z.shape[1]))
        np.add.at(sums, labels, Z)
        self.centroids_ = sums / np.maximum(counts, 1)[:, None]
        # Calibration windows: F frames of one person drawn with replacement (a
        # bootstrap of that person's frames: also right for the 50-odd frames
        # an online model is trained on).
        rng = np.random.default_rng(self.seed)
        picks = np.concatenate([rows[rng.integers(0, len(rows), (self.windows_per_class, self.frames))]
                                for rows in (np.flatnonzero(labels == c) for c in range(n_classes))
                                if len(rows)])                            # (W, frames)
        self.radius_ = float(np.quantile(self._distance(Z[picks].mean(axis=1)), self.quantile))
        if not self.radius_ > 0:
            self.radius_ = 1.0  # one frame per person: no spread to calibrate on, distances stay absolute
        self.frames_ = self.frames
        return self

    def _distance(self, window_means_z: np.ndarray) -> np.ndarray:
        """Root-mean-square distance per dimension to the nearest centroid ``(W,)``."""
        diff = window_means_z[:, None, :] - self.centroids_[None]
        return np.sqrt(np.einsum("wcd,wcd->wc", diff, diff).min(axis=1) / diff.shape[2])

    def score_means(self, window_means: np.ndarray) -> np.ndarray:
        """Novelty ``(W,)`` of windows given the mean of their frames' features ``(W, d)``."""
        means = np.atleast_2d(np.asarray(window_means, dtype=np.float64))
        return self._distance((means - self.mean_) / self.scale_) / self.radius_

    def score(self, features: np.ndarray) -> np.ndarray:
        """Novelty ``(W,)`` of windows of frame features ``(W, F, d)``."""
        return self.score_means(np.asarray(features, dtype=np.float64).mean(axis=1))

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {"novelty_mean": self.mean_, "novelty_scale": self.scale_, "novelty_centroids": self.centroids_,
                "novelty_radius": np.array(self.radius_), "novelty_frames": np.array(self.frames_)}

    @classmethod
    def from_arrays(cls, arrays: dict, n_features: int, n_classes: int) -> "CentroidNovelty":
        """Rebuild from :meth:`to_arrays`; ValueError names a missing or misshapen array."""
        shapes = {"novelty_mean": (n_features,), "novelty_scale": (n_features,),
                  "novelty_centroids": (n_classes, n_features), "novelty_radius": (), "novelty_frames": ()}
        for key, shape in shapes.items():
            if key not in arrays:
                raise ValueError(f"missing array {key!r}")
            if tuple(np.shape(arrays[key])) != shape:
                raise ValueError(f"array {key!r} has shape {tuple(np.shape(arrays[key]))} (expected {shape})")
            if not np.isfinite(arrays[key]).all():
                raise ValueError(f"array {key!r} contains NaN or infinite values")
        if float(arrays["novelty_radius"]) <= 0 or (np.asarray(arrays["novelty_scale"]) <= 0).any():
            raise ValueError("arrays 'novelty_radius' and 'novelty_scale' must be positive")
        model = cls(frames=int(arrays["novelty_frames"]))
        model.mean_ = np.asarray(arrays["novelty_mean"], dtype=np.float64)
        model.scale_ = np.asarray(arrays["novelty_scale"], dtype=np.float64)
        model.centroids_ = np.asarray(arrays["novelty_centroids"], dtype=np.float64)
        model.radius_ = float(arrays["novelty_radius"])
        model.frames_ = int(arrays["novelty_frames"])
        return model
