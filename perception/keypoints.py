"""COCO-17 keypoint conventions shared by every backend, dataset and feature.

Keypoints travel as float arrays of shape ``(N, 17, 3)``: ``x, y`` in pixels
(image origin top-left, y down) and a confidence ``score`` in [0, 1]. A
missing keypoint is ``x = y = NaN`` with ``score = 0``; code downstream must
treat NaN as "not seen", never as a number.
"""

from __future__ import annotations

import numpy as np

COCO_KEYPOINTS: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)
NUM_KEYPOINTS = len(COCO_KEYPOINTS)
KP = {name: i for i, name in enumerate(COCO_KEYPOINTS)}

#: The 10 keypoints the paper identifies divers from (shoulders, elbows,
#: wrists, hips, knees); face and ankles are too unstable across frames.
ID_KEYPOINTS: tuple[str, ...] = (
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee",
)
ID_INDICES = np.array([KP[n] for n in ID_KEYPOINTS])

#: Left/right partner of every keypoint (a left/right swap maps i -> FLIP[i]).
FLIP_INDEX = np.array([KP[n.replace("left_", "§").replace("right_", "left_").replace("§", "right_")]
                       for n in COCO_KEYPOINTS])

#: COCO OKS per-keypoint sigmas (Ruggero Ronchi & Perona 2017, cocoapi):
#: the spread of human annotators relative to object scale, used as the
#: reference for how noisy each keypoint's estimate is.
COCO_OKS_SIGMAS = np.array([
    0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072,
    0.062, 0.062, 0.107, 0.107, 0.087, 0.087, 0.089, 0.089,
])

#: Skeleton edges for drawing, as index pairs.
SKELETON = tuple((KP[a], KP[b]) for a, b in (
    ("left_shoulder", "right_shoulder"), ("left_hip", "right_hip"),
    ("left_shoulder", "left_elbow"), ("left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow"), ("right_elbow", "right_wrist"),
    ("left_shoulder", "left_hip"), ("right_shoulder", "right_hip"),
    ("left_hip", "left_knee"), ("left_knee", "left_ankle"),
    ("right_hip", "right_knee"), ("right_knee", "right_ankle"),
    ("nose", "left_eye"), ("nose", "right_eye"),
    ("left_eye", "left_ear"), ("right_eye", "right_ear"),
))


def empty_keypoints(n: int) -> np.ndarray:
    """``(n, 17, 3)`` array with every keypoint missing."""
    out = np.full((n, NUM_KEYPOINTS, 3), np.nan)
    out[..., 2] = 0.0
    return out


def as_keypoints(array, *, name: str = "keypoints") -> np.ndarray:
    """Check and return ``array`` as float ``(N, 17, 3)`` keypoints.

    A single pose ``(17, 3)`` is promoted to ``(1, 17, 3)``.
    """
    kps = np.asarray(array, dtype=float)
    if kps.ndim == 2:
        kps = kps[None]
    if kps.ndim != 3 or kps.shape[1:] != (NUM_KEYPOINTS, 3):
        raise ValueError(f"{name} must have shape (N, 17, 3), got {kps.shape}")
    return kps


def visible(kps: np.ndarray, min_score: float = 0.0) -> np.ndarray:
    """Boolean ``(N, 17)``: keypoint has finite coordinates and score > min_score."""
    return np.isfinite(kps[..., 0]) & np.isfinite(kps[..., 1]) & (kps[..., 2] > min_score)
