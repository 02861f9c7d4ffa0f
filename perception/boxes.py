"""Overlap of axis-aligned boxes ``(x0, y0, x1, y1)``, vectorised over every pair.

Shared by the person detector and the pose backends (duplicate and reflection
removal) and the tracker (assignment by overlap).
"""

from __future__ import annotations

import numpy as np


def _pairs(a, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(a (N, 4), b (M, 4), intersection area (N, M))``."""
    a = np.asarray(a, dtype=float).reshape(-1, 4)
    b = np.asarray(b, dtype=float).reshape(-1, 4)
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    return a, b, np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)


def box_area(boxes: np.ndarray) -> np.ndarray:
    return (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])


def box_iou(a, b) -> np.ndarray:
    """IoU ``(N, M)`` of boxes ``(N, 4)`` and ``(M, 4)`` (0 where both are empty)."""
    a, b, inter = _pairs(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.nan_to_num(inter / (box_area(a)[:, None] + box_area(b)[None, :] - inter))


def box_inside(a, b) -> np.ndarray:
    """``(N, M)``: the share of each box of ``b`` that lies inside each box of ``a``."""
    _, b, inter = _pairs(a, b)
    return inter / np.maximum(box_area(b), 1e-9)[None, :]
