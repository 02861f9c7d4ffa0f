"""One hand-made upright frontal pose that passes every rule of the pose filter.

``import pose_fakes`` works from any test (pyproject.toml puts this folder on
pytest's ``pythonpath``).
"""

from __future__ import annotations

import numpy as np

from perception.keypoints import KP, empty_keypoints

GOOD_POSE = {
    "nose": (100, 60), "left_eye": (105, 55), "right_eye": (95, 55), "left_ear": (110, 58),
    "right_ear": (90, 58), "left_shoulder": (120, 100), "right_shoulder": (80, 100),
    "left_elbow": (125, 145), "right_elbow": (75, 145), "left_wrist": (127, 182),
    "right_wrist": (73, 182), "left_hip": (112, 180), "right_hip": (88, 180),
    "left_knee": (110, 250), "right_knee": (90, 250), "left_ankle": (110, 320), "right_ankle": (90, 320),
}
"""Pixel (x, y) of the 17 COCO keypoints of a person facing the camera, ~300 px tall."""


def pose(drop=(), shift=(0.0, 0.0), scale=1.0) -> np.ndarray:
    """``(17, 3)`` keypoints of :data:`GOOD_POSE` scaled, then shifted; ``drop``
    names keypoints left missing; every score 0.9."""
    kps = empty_keypoints(1)[0]
    for name, (x, y) in GOOD_POSE.items():
        if name not in drop:
            kps[KP[name]] = (x * scale + shift[0], y * scale + shift[1], 0.9)
    return kps
