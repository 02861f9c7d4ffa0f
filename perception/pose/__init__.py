"""Pose backends: camera frames in, COCO-17 person detections out."""

from .base import Frame, PersonDetection, PoseBackend

__all__ = ["Frame", "PersonDetection", "PoseBackend"]
