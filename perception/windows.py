"""Windows of F frames: how they are drawn from training data and summarised.

A decision is made on a window of F filtered frames of one person. The
window-level heads (:mod:`perception.identify`, method ``"window"``) and the
open-set calibration (:mod:`perception.novelty`) learn from windows drawn at
random from the training frames of one person in one session (a person's
posture habits, the camera and its distance change between sessions, not
within a window), and summarise each window by a robust location and spread
of its frames' features.
"""

from __future__ import annotations

import numpy as np

FRAME_COUNTS: tuple[int, ...] = (1, 10, 25, 50, 100)
"""Frames per decision ``diverid evaluate`` tabulates by default (the paper's
accuracy-against-F figure; ``--frames`` changes them). Here, not in
:mod:`perception.evaluation`, so that building the command line does not
import scikit-learn."""

MAD_TO_SD = 1.4826
"""The median absolute deviation times this estimates a normal SD."""


def median_over_frames(features: np.ndarray) -> np.ndarray:
    """``np.median(features, axis=1)`` for ``(W, F, d)``, by one sort along a contiguous frame axis.

    The same numbers; 3-4 times faster than ``np.median`` on a middle axis
    (which partitions strided data), and on-line training takes thousands.
    """
    ordered = np.sort(np.swapaxes(np.asarray(features, dtype=np.float64), 1, 2), axis=-1)
    f = ordered.shape[-1]
    return ordered[..., f // 2] if f % 2 else 0.5 * (ordered[..., f // 2 - 1] + ordered[..., f // 2])


def window_location(features: np.ndarray) -> np.ndarray:
    """Element-wise median over each window: ``(W, F, d)`` → ``(W, d)``."""
    return median_over_frames(features)


def window_statistics(features: np.ndarray) -> np.ndarray:
    """Robust location and spread of each window: ``(W, F, d)`` → ``(W, 2d)``.

    The element-wise median of the F frames, then their median absolute
    deviation from it (scaled to an SD). Both are unmoved by the odd bad
    pose that slipped through the filter.
    """
    features = np.asarray(features, dtype=np.float64)
    location = median_over_frames(features)
    spread = MAD_TO_SD * median_over_frames(np.abs(features - location[:, None, :]))
    return np.concatenate([location, spread], axis=1)


def random_windows(groups: np.ndarray, frames: int, per_group: int,
                   rng: np.random.Generator, replace: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """``per_group`` random windows of ``frames`` rows from each group of rows.

    Args:
        groups: ``(N,)`` group of every row (e.g. person and session).
        frames: rows per window.
        per_group: windows drawn per group.
        replace: draw each window's rows with replacement (a bootstrap, the
            default). A window's statistics then vary as much as those of F
            fresh frames would, whatever the group's size: F distinct rows out
            of N vary less, by the finite-population factor (N − F)/(N − 1)
            (50 of 80 frames: 0.38), and would calibrate radii and window
            heads far too tight. False: distinct rows where the group has
            enough (as a recorded window would).

    Returns:
        ``(idx (W, frames) int, group (W,))``, groups in sorted order.
    """
    groups = np.asarray(groups)
    if frames < 1 or per_group < 1:
        raise ValueError(f"frames and per_group must be >= 1, got {frames} and {per_group}")
    names, inverse = np.unique(groups, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(inverse, minlength=len(names)))])
    picks, owners = [], []
    for g, name in enumerate(names):
        rows = order[starts[g]:starts[g + 1]]
        if not replace and len(rows) >= frames:  # the first `frames` of a random permutation, per window
            choice = np.argsort(rng.random((per_group, len(rows))), axis=1)[:, :frames]
        else:
            choice = rng.integers(0, len(rows), (per_group, frames))
        picks.append(rows[choice])
        owners.append(np.full(per_group, name))
    if not picks:
        return np.zeros((0, frames), dtype=int), groups[:0]
    return np.concatenate(picks), np.concatenate(owners)


def group_keys(*columns) -> np.ndarray:
    """One string key per row from several label columns (e.g. subject and session)."""
    columns = [np.asarray(c).astype(str) for c in columns]
    key = columns[0]
    for c in columns[1:]:
        key = np.char.add(np.char.add(key, "\x1f"), c)
    return key
