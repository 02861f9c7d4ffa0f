"""The one interface every pose backend implements.

A backend turns a :class:`Frame` into a list of :class:`PersonDetection`:
each the 17 COCO keypoints with scores (missing = NaN, score 0) and a person
box. Far or small people may come as a box only (``keypoints is None``);
the DRP estimator still uses them.

Backends: ``mediapipe`` (BlazePose), ``onnx`` (a user's top-down model) and
the simulator's (``drivers.sim``), whose frames carry the simulated scene
instead of pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass
class Frame:
    """One camera frame.

    Attributes:
        timestamp: seconds on the mission clock.
        width, height: image size in pixels.
        image: ``(H, W, 3)`` uint8 BGR pixels, or None for simulated frames.
        scene: backend-specific payload (the simulator puts its ground truth
            here); None for real cameras.
        index: frame counter within its source.
    """

    timestamp: float
    width: int
    height: int
    image: np.ndarray | None = None
    scene: Any = None
    index: int = 0


@dataclass
class PersonDetection:
    """A person found in a frame.

    Attributes:
        box: ``(x0, y0, x1, y1)`` pixels.
        score: detection confidence in [0, 1].
        keypoints: ``(17, 3)`` x, y, score in pixels, or None when only a box
            is available (person too far or too small for a pose).
        timestamp: of the frame it came from.
        image_size: ``(width, height)`` of that frame.
        track_id: optional identity of the track (the simulator gives the
            true diver id for evaluation only; decisions must not use it).
        track: the number :class:`perception.tracking.PersonTracker` gave
            this person (stable across frames; None before tracking).
    """

    box: tuple[float, float, float, float]
    score: float
    keypoints: np.ndarray | None
    timestamp: float
    image_size: tuple[int, int]
    track_id: str | None = None
    track: int | None = None
    extras: dict = field(default_factory=dict)


class PoseBackend(Protocol):
    """Frames in, detections out. ``close`` releases models or devices."""

    name: str

    def detect(self, frame: Frame) -> list[PersonDetection]: ...

    def close(self) -> None: ...
