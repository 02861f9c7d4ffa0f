"""Anthropometric distances (ADs) and their ratios (ADRs), the paper's features.

From the 10 identification keypoints we measure 10 distances in the image
(:data:`AD_NAMES`, in this fixed order)::

    0 shoulder_width          left_shoulder – right_shoulder
    1 hip_width               left_hip      – right_hip
    2 left_upper_arm          left_shoulder – left_elbow
    3 right_upper_arm         right_shoulder – right_elbow
    4 left_forearm            left_elbow    – left_wrist
    5 right_forearm           right_elbow   – right_wrist
    6 left_thigh              left_hip      – left_knee
    7 right_thigh             right_hip     – right_knee
    8 left_shoulder_to_hip    left_shoulder – left_hip
    9 right_shoulder_to_hip   right_shoulder – right_hip

The 45 ADRs are ``AD_i / AD_j`` for every unique pair ``i < j`` in
lexicographic order (:data:`ADR_PAIRS`, named in :data:`ADR_NAMES`). Scaling
the image (the person's distance to the camera) multiplies every AD by the
same factor and translation changes none, so ADRs are invariant to both.

Only poses that passed :class:`perception.filtering.PoseFilter` should be
turned into ADRs: the filter guarantees all 10 distances are finite and
positive, so the ratios are finite.
"""

from __future__ import annotations

import numpy as np

from .keypoints import KP, NUM_KEYPOINTS

AD_SEGMENTS: tuple[tuple[str, str, str], ...] = (
    ("shoulder_width", "left_shoulder", "right_shoulder"),
    ("hip_width", "left_hip", "right_hip"),
    ("left_upper_arm", "left_shoulder", "left_elbow"),
    ("right_upper_arm", "right_shoulder", "right_elbow"),
    ("left_forearm", "left_elbow", "left_wrist"),
    ("right_forearm", "right_elbow", "right_wrist"),
    ("left_thigh", "left_hip", "left_knee"),
    ("right_thigh", "right_hip", "right_knee"),
    ("left_shoulder_to_hip", "left_shoulder", "left_hip"),
    ("right_shoulder_to_hip", "right_shoulder", "right_hip"),
)
"""(name, keypoint a, keypoint b) of each anthropometric distance, in order."""

AD_NAMES: tuple[str, ...] = tuple(name for name, _, _ in AD_SEGMENTS)
NUM_ADS = len(AD_NAMES)
AD_INDEX = {name: i for i, name in enumerate(AD_NAMES)}

_SEG_A = np.array([KP[a] for _, a, _ in AD_SEGMENTS])
_SEG_B = np.array([KP[b] for _, _, b in AD_SEGMENTS])

ADR_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (i, j) for i in range(NUM_ADS) for j in range(i + 1, NUM_ADS))
"""Index pairs ``(i, j)``, ``i < j``, of the ratios ``AD_i / AD_j``."""
NUM_ADRS = len(ADR_PAIRS)  # 45
ADR_NAMES: tuple[str, ...] = tuple(f"{AD_NAMES[i]}/{AD_NAMES[j]}" for i, j in ADR_PAIRS)

_PAIR_I = np.array([i for i, _ in ADR_PAIRS])
_PAIR_J = np.array([j for _, j in ADR_PAIRS])


def anthropometric_distances(kps) -> np.ndarray:
    """The 10 ADs of each pose, in :data:`AD_NAMES` order.

    Args:
        kps: ``(N, 17, 3)`` keypoints (a single ``(17, 3)`` pose is promoted).

    Returns:
        ``(N, 10)`` float distances in pixels; NaN where a keypoint is missing.
    """
    kps = np.asarray(kps, dtype=float)
    if kps.ndim == 2:
        kps = kps[None]
    if kps.ndim != 3 or kps.shape[1:] != (NUM_KEYPOINTS, 3):
        raise ValueError(f"keypoints must have shape (N, 17, 3), got {kps.shape}")
    delta = kps[:, _SEG_A, :2] - kps[:, _SEG_B, :2]
    return np.sqrt(np.einsum("nsk,nsk->ns", delta, delta))


def adr(features) -> np.ndarray:
    """The 45 anthropometric data ratios of each pose.

    Args:
        features: ``(N, 17, 3)`` keypoints, or ``(N, 10)`` ADs already
            computed by :func:`anthropometric_distances`.

    Returns:
        ``(N, 45)`` float ratios ``AD_i / AD_j`` in :data:`ADR_PAIRS` order.
    """
    arr = np.asarray(features, dtype=float)
    if arr.ndim >= 2 and arr.shape[-2:] == (NUM_KEYPOINTS, 3):
        ads = anthropometric_distances(arr)
    elif arr.ndim == 2 and arr.shape[1] == NUM_ADS:
        ads = arr
    elif arr.ndim == 1 and arr.shape[0] == NUM_ADS:
        ads = arr[None]
    else:
        raise ValueError(f"expected (N, 17, 3) keypoints or (N, {NUM_ADS}) distances, got {arr.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return ads[:, _PAIR_I] / ads[:, _PAIR_J]


def log_adrs(adrs) -> np.ndarray:
    """``log`` of ADRs ``(..., 45)``, which are ratios of positive distances (where the open set
    and the linear-Gaussian likelihood measure them).

    Raises:
        ValueError: a ratio that is not positive (a zero distance: the pose
            filter removes such poses) would give an infinite log.
    """
    adrs = np.asarray(adrs, dtype=np.float64)
    if not (adrs > 0).all():
        raise ValueError("ADRs must be positive ratios of distances (a zero or negative one has no log; "
                         "filter poses with PoseFilter before computing ADRs)")
    return np.log(adrs)
