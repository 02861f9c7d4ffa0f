"""BlazePose's two networks, run directly with a TFLite runtime, for many people.

The mediapipe wheel (0.10.14 … 0.10.21) ships BlazePose's person detector
(``pose_detection.tflite``, 224 x 224) and full landmark model
(``pose_landmark_full.tflite``, 256 x 256). MediaPipe's own graph follows one
person; run with ``ai-edge-litert`` (the TFLite runtime on PyPI) they are a
top-down pipeline for every person in the frame:

1. :class:`PersonDetector` — the SSD detector on the letterboxed frame:
   2254 anchors, sigmoid scores, weighted non-maximum suppression. Each
   detection carries the hip centre and a point on the circle enclosing the
   body, which give the person's *region of interest* (:class:`Roi`): a
   square rotated so the body is upright, 1.25 times the circle's diameter.
2. :class:`Landmarker` — the landmark model on each region's crop: 39
   landmarks (33 body points plus two alignment points for the next frame's
   region), their visibility and a pose-presence score; positions refined
   from the network's heatmaps as MediaPipe does (:func:`refine_from_heatmap`).

Only the files are taken from the mediapipe wheel (found without importing
mediapipe); the runtime is ``ai_edge_litert.interpreter.Interpreter``, whose
``invoke`` releases the GIL, so two interpreters use both cores.
The numbers (anchors, scales, thresholds) are MediaPipe's, from the graphs
that ship beside the models (pose_detection_cpu, pose_landmark_by_roi_cpu).
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..boxes import box_iou
from ..errors import InputError

#: Versions of mediapipe whose wheel ships both models.
SUPPORTED_VERSIONS = "0.10.14 … 0.10.21"
INSTALL_HINT = ("install them with: pip install --no-deps mediapipe==0.10.14 && "
                "pip install ai-edge-litert (or: pip install 'diverid[pose]')")

DETECTOR_FILE = ("pose_detection", "pose_detection.tflite")
LANDMARK_FILES = {0: ("pose_landmark", "pose_landmark_lite.tflite"),
                  1: ("pose_landmark", "pose_landmark_full.tflite"),
                  2: ("pose_landmark", "pose_landmark_heavy.tflite")}

# -- MediaPipe's parameters (pose_detection_cpu.pbtxt, pose_landmark_by_roi_cpu.pbtxt)
DETECTOR_INPUT = 224
#: SsdAnchorsCalculator: strides of the five anchor layers (equal strides share a grid).
ANCHOR_STRIDES = (8, 16, 32, 32, 32)
#: Raw scores are clipped to this before the sigmoid.
SCORE_CLIP = 100.0
#: Weighted NMS merges detections overlapping more than this (IoU).
NMS_IOU = 0.3
#: The region is this much larger than the body's enclosing circle.
ROI_SCALE = 1.25
LANDMARK_INPUT = 256
NUM_LANDMARKS = 39
#: BlazePose landmark index for each COCO-17 keypoint, in COCO order
#: (nose, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles). Both
#: use the person's own left/right.
BLAZEPOSE_TO_COCO = np.array([0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28])
#: Landmarks 33 and 34: hip centre and body-circle point, for the next frame's region.
ALIGNMENT_LANDMARKS = (33, 34)
#: RefineLandmarksFromHeatmapCalculator: a landmark moves to the confidence-
#: weighted mean cell of a HEATMAP_KERNEL-wide window of its heatmap when the
#: window's best confidence reaches HEATMAP_MIN_CONFIDENCE.
HEATMAP_KERNEL = 7
HEATMAP_MIN_CONFIDENCE = 0.5


def refine_from_heatmap(xy: np.ndarray, heatmap: np.ndarray, input_size: int = LANDMARK_INPUT) -> np.ndarray:
    """MediaPipe's heatmap refinement of landmark positions.

    Args:
        xy: ``(L, 2)`` landmark positions in crop pixels (``input_size`` wide).
        heatmap: ``(h, w, L)`` logits.

    Returns:
        The refined ``(L, 2)`` positions (landmarks off the heatmap or with an
        unsure window keep theirs).
    """
    h, w, n = heatmap.shape
    col = np.floor(xy[:, 0] / input_size * w).astype(int)
    row = np.floor(xy[:, 1] / input_size * h).astype(int)
    on_map = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    offsets = np.arange(HEATMAP_KERNEL) - (HEATMAP_KERNEL - 1) // 2
    rows = row[:, None, None] + offsets[None, :, None]          # (L, k, 1)
    cols = col[:, None, None] + offsets[None, None, :]          # (L, 1, k)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)  # the window shrinks at the edges
    logits = heatmap[rows.clip(0, h - 1), cols.clip(0, w - 1), np.arange(n)[:, None, None]]
    confidence = np.where(inside, 1.0 / (1.0 + np.exp(-logits.astype(np.float64))), 0.0)
    total = confidence.sum(axis=(1, 2))
    refine = on_map & (confidence.max(axis=(1, 2)) >= HEATMAP_MIN_CONFIDENCE) & (total > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_col = (confidence * cols).sum(axis=(1, 2)) / total
        mean_row = (confidence * rows).sum(axis=(1, 2)) / total
    out = xy.copy()
    # MediaPipe maps the mean cell index back without a half-cell offset.
    out[refine, 0] = mean_col[refine] / w * input_size
    out[refine, 1] = mean_row[refine] / h * input_size
    return out


def find_model(parts: tuple[str, str]) -> Path:
    """Path of a model file inside the installed mediapipe wheel (not imported).

    Raises:
        InputError: mediapipe is not installed, or this release lacks the file.
    """
    try:
        spec = importlib.util.find_spec("mediapipe")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise InputError("the mediapipe pose backend needs the BlazePose models of the mediapipe package "
                         "(not installed); " + INSTALL_HINT, "backend 'mediapipe'")
    root = Path(list(spec.submodule_search_locations)[0])
    path = root.joinpath("modules", *parts)
    if not path.is_file():
        version = _installed_version()
        raise InputError(f"mediapipe {version} lacks the pose model {parts[1]} and would download it (no "
                         f"network here); only releases {SUPPORTED_VERSIONS} ship pose_detection.tflite and "
                         "pose_landmark_full.tflite (model_complexity=1); " + INSTALL_HINT,
                         "backend 'mediapipe'")
    return path


def _installed_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("mediapipe")
    except PackageNotFoundError:
        return "(unknown version)"


def make_interpreter(path: Path, num_threads: int = 1):
    """A TFLite interpreter for ``path`` (``ai_edge_litert``), tensors allocated."""
    try:
        from ai_edge_litert.interpreter import Interpreter
    except ImportError as exc:
        raise InputError(f"the mediapipe pose backend runs BlazePose with ai-edge-litert ({exc}); "
                         + INSTALL_HINT, "backend 'mediapipe'") from None
    interpreter = Interpreter(model_path=str(path), num_threads=int(num_threads))
    interpreter.allocate_tensors()
    return interpreter


def ssd_anchors(input_size: int = DETECTOR_INPUT, strides=ANCHOR_STRIDES) -> np.ndarray:
    """Anchor centres ``(A, 2)`` (x, y in [0, 1]) of BlazePose's detector.

    Fixed-size anchors: each layer puts two per grid cell (aspect ratio 1 and
    the interpolated scale); layers of the same stride share a grid, cell by
    cell, so the 7 x 7 grid of the three stride-32 layers has six per cell.
    """
    centres = []
    i = 0
    while i < len(strides):
        j = i
        while j < len(strides) and strides[j] == strides[i]:
            j += 1
        per_cell = 2 * (j - i)
        side = math.ceil(input_size / strides[i])
        grid = (np.arange(side) + 0.5) / side
        xs, ys = np.meshgrid(grid, grid)
        cells = np.stack([xs.ravel(), ys.ravel()], axis=1)
        centres.append(np.repeat(cells, per_cell, axis=0))
        i = j
    return np.concatenate(centres)


@dataclass(frozen=True)
class Roi:
    """A person's region: a square of side ``size`` centred at ``(cx, cy)``,
    turned by ``angle`` (radians) so that the body is upright in the crop.
    All in pixels of the frame."""

    cx: float
    cy: float
    size: float
    angle: float

    @classmethod
    def from_alignment(cls, centre, scale_point, scale: float = ROI_SCALE) -> "Roi":
        """From the hip centre and a point on the body's enclosing circle."""
        dx, dy = float(scale_point[0] - centre[0]), float(scale_point[1] - centre[1])
        radius = math.hypot(dx, dy)
        # The crop's "up" (0, -1) maps onto the direction hip centre → circle point.
        return cls(float(centre[0]), float(centre[1]), 2.0 * radius * scale, math.atan2(dx, -dy))

    def crop_to_frame(self, side: int) -> np.ndarray:
        """``(2, 3)`` affine map from crop pixels (``side`` x ``side``) to frame pixels."""
        s = self.size / side
        c, n = math.cos(self.angle) * s, math.sin(self.angle) * s
        # frame = centre + R(angle) @ s * (crop - side / 2)
        return np.array([[c, -n, self.cx - c * side / 2 + n * side / 2],
                         [n, c, self.cy - n * side / 2 - c * side / 2]])

    def box(self) -> tuple[float, float, float, float]:
        """The axis-aligned box around the (rotated) square."""
        half = 0.5 * self.size * (abs(math.cos(self.angle)) + abs(math.sin(self.angle)))
        return (self.cx - half, self.cy - half, self.cx + half, self.cy + half)


def weighted_nms(boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray,
                 iou: float = NMS_IOU) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MediaPipe's weighted non-maximum suppression: each cluster of
    detections overlapping the best remaining one by more than ``iou`` is
    merged into their score-weighted mean (boxes and keypoints); the cluster's
    score is its best."""
    order = np.argsort(-scores)
    boxes, keypoints, scores = boxes[order], keypoints[order], scores[order]
    remaining = np.ones(len(scores), bool)
    out_boxes, out_kps, out_scores = [], [], []
    overlaps = box_iou(boxes, boxes)
    for i in range(len(scores)):  # a handful of candidates after the score threshold
        if not remaining[i]:
            continue
        cluster = remaining & (overlaps[i] > iou)
        cluster[i] = True
        w = scores[cluster][:, None]
        out_boxes.append((boxes[cluster] * w).sum(axis=0) / w.sum())
        out_kps.append((keypoints[cluster] * w[:, :, None]).sum(axis=0) / w.sum())
        out_scores.append(scores[i])
        remaining &= ~cluster
    if not out_scores:
        return np.empty((0, 4)), np.empty((0,) + keypoints.shape[1:]), np.empty(0)
    return np.array(out_boxes), np.array(out_kps), np.array(out_scores)


class PersonDetector:
    """BlazePose's person detector on a whole frame.

    Args:
        min_score: detections below this confidence are dropped (MediaPipe: 0.5).
        num_threads: TFLite threads for this network.
    """

    def __init__(self, *, min_score: float = 0.5, num_threads: int = 1):
        self.min_score = float(min_score)
        self._interpreter = make_interpreter(find_model(DETECTOR_FILE), num_threads)
        self._input = self._interpreter.get_input_details()[0]["index"]
        outputs = sorted(self._interpreter.get_output_details(), key=lambda d: d["name"])
        self._regressors, self._scores = outputs[0]["index"], outputs[1]["index"]
        self._anchors = ssd_anchors()
        self._tensor = np.zeros((1, DETECTOR_INPUT, DETECTOR_INPUT, 3), np.float32)

    def detect(self, rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """People in an RGB uint8 image.

        Returns:
            ``boxes (M, 4)``, ``keypoints (M, 4, 2)`` (hip centre, body-circle
            point, shoulder centre, upper-body point) in image pixels, and
            ``scores (M,)``.
        """
        h, w = rgb.shape[:2]
        scale = DETECTOR_INPUT / max(h, w)
        size = (max(1, round(w * scale)), max(1, round(h * scale)))
        small = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        # Letterbox: centred, zero (black) borders, values in [-1, 1].
        ox, oy = (DETECTOR_INPUT - size[0]) // 2, (DETECTOR_INPUT - size[1]) // 2
        self._tensor.fill(0.0)
        self._tensor[0, oy:oy + size[1], ox:ox + size[0]] = small * (2.0 / 255.0) - 1.0
        self._interpreter.set_tensor(self._input, self._tensor)
        self._interpreter.invoke()
        raw = self._interpreter.get_tensor(self._regressors)[0]
        logits = self._interpreter.get_tensor(self._scores)[0, :, 0].astype(np.float64)
        scores = 1.0 / (1.0 + np.exp(-np.clip(logits, -SCORE_CLIP, SCORE_CLIP)))
        keep = scores >= self.min_score
        if not keep.any():
            return np.empty((0, 4)), np.empty((0, 4, 2)), np.empty(0)
        raw, anchors, scores = raw[keep].astype(float), self._anchors[keep], scores[keep].astype(float)
        centre = raw[:, :2] / DETECTOR_INPUT + anchors
        half = 0.5 * raw[:, 2:4] / DETECTOR_INPUT
        boxes = np.concatenate([centre - half, centre + half], axis=1)
        keypoints = raw[:, 4:12].reshape(-1, 4, 2) / DETECTOR_INPUT + anchors[:, None, :]
        boxes, keypoints, scores = weighted_nms(boxes, keypoints, scores)
        # Input units → image pixels (undo the letterbox).
        offset, factor = np.array([ox, oy]) / DETECTOR_INPUT, DETECTOR_INPUT / scale
        boxes = ((boxes.reshape(-1, 2, 2) - offset) * factor).reshape(-1, 4)
        keypoints = (keypoints - offset) * factor
        return boxes, keypoints, scores

    def regions(self, rgb: np.ndarray) -> tuple[list[Roi], np.ndarray]:
        """Each detected person's region and the detection scores."""
        _, keypoints, scores = self.detect(rgb)
        return [Roi.from_alignment(k[0], k[1]) for k in keypoints], scores

    def close(self) -> None:
        self._interpreter = None


class Landmarker:
    """BlazePose's landmark model on one region of a frame.

    Args:
        model_complexity: 1 (``pose_landmark_full``, what the wheel ships).
        num_threads: TFLite threads for this network.
    """

    def __init__(self, *, model_complexity: int = 1, num_threads: int = 1):
        if model_complexity not in LANDMARK_FILES:
            raise InputError(f"model_complexity is {model_complexity!r} (expected 0, 1 or 2; only 1 ships "
                             "with mediapipe)", "backend 'mediapipe' option model_complexity")
        self._interpreter = make_interpreter(find_model(LANDMARK_FILES[model_complexity]), num_threads)
        self._input = self._interpreter.get_input_details()[0]["index"]
        by_name = {d["name"]: d["index"] for d in self._interpreter.get_output_details()}
        # Identity: landmarks (1, 195); Identity_1: pose presence (1, 1);
        # Identity_3: heatmaps (1, 64, 64, 39).
        self._landmarks, self._presence = by_name["Identity"], by_name["Identity_1"]
        self._heatmap = by_name["Identity_3"]
        self._crop = np.empty((LANDMARK_INPUT, LANDMARK_INPUT, 3), np.uint8)
        self._tensor = np.empty((1, LANDMARK_INPUT, LANDMARK_INPUT, 3), np.float32)

    def run(self, rgb: np.ndarray, roi: Roi, *, border: int = cv2.BORDER_CONSTANT) -> tuple[np.ndarray, float]:
        """Landmarks of the person in ``roi`` of the RGB uint8 image.

        Args:
            border: how the crop is filled past the image's edges (OpenCV
                border mode): black, as MediaPipe does, or e.g. mirrored.

        Returns:
            ``(39, 3)`` x, y in image pixels and visibility in [0, 1] (landmarks
            may lie outside the image: the model extrapolates cut-off limbs),
            and the pose-presence score in [0, 1].
        """
        to_frame = roi.crop_to_frame(LANDMARK_INPUT)
        cv2.warpAffine(rgb, to_frame, (LANDMARK_INPUT, LANDMARK_INPUT), dst=self._crop,
                       flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=border, borderValue=0)
        np.multiply(self._crop, np.float32(1.0 / 255.0), out=self._tensor[0])
        self._interpreter.set_tensor(self._input, self._tensor)
        self._interpreter.invoke()
        raw = self._interpreter.get_tensor(self._landmarks).reshape(NUM_LANDMARKS, 5).astype(float)
        presence = float(self._interpreter.get_tensor(self._presence).ravel()[0])
        crop_xy = refine_from_heatmap(raw[:, :2], self._interpreter.get_tensor(self._heatmap)[0])
        xy = crop_xy @ to_frame[:, :2].T + to_frame[:, 2]
        visibility = 1.0 / (1.0 + np.exp(-np.clip(raw[:, 3], -SCORE_CLIP, SCORE_CLIP)))
        return np.column_stack([xy, visibility]), presence

    def close(self) -> None:
        self._interpreter = None
