"""BlazePose through MediaPipe's legacy ``solutions.pose`` API, as COCO-17.

Only mediapipe 0.10.14 … 0.10.21 ship the pose models inside the wheel
(``pose_detection.tflite`` and ``pose_landmark_full.tflite``), so only
``model_complexity=1`` works without a network. Install it without its heavy
dependencies (a plain install drags in opencv-contrib-python, which fights
opencv-python-headless over ``cv2``, and jax)::

    pip install --no-deps mediapipe==0.10.14
    pip install absl-py attrs flatbuffers "protobuf>=4.25.3,<5" matplotlib

MediaPipe's legacy Pose follows one person. This module offers:

- :class:`MediaPipePoseBackend` — the pose backend. By default it follows
  the most prominent person of the whole frame (tracking mode for video:
  the person detector runs only when the track is lost). With
  ``multi_person=True`` it finds people with :class:`MediaPipePersonDetector`
  and runs the landmark model on a crop around each; :meth:`detect_in_boxes`
  does the same for boxes the caller knows.
- :class:`MediaPipePersonDetector` — BlazePose's own person detector (the
  first stage of the pose pipeline) as person boxes, also used by the
  ``onnx`` backend.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from .base import Frame, PersonDetection
from .color import ColorCorrection, resolve_color_correction

#: Versions whose wheel ships the pose models (checked, see module docstring).
SUPPORTED_VERSIONS = "0.10.14 … 0.10.21"

INSTALL_HINT = ("install it with: pip install --no-deps mediapipe==0.10.14 && "
                "pip install absl-py attrs flatbuffers 'protobuf>=4.25.3,<5' matplotlib")

#: BlazePose landmark index for each COCO-17 keypoint, in COCO order
#: (nose, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles). Both
#: use the person's own left/right. Checked against
#: ``mediapipe.solutions.pose.PoseLandmark`` in the tests.
BLAZEPOSE_TO_COCO = np.array([0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28])

_LANDMARK_MODELS = {0: "pose_landmark_lite.tflite", 1: "pose_landmark_full.tflite",
                    2: "pose_landmark_heavy.tflite"}

_DEPRECATION_NOISE = r"SymbolDatabase\.GetPrototype\(\) is deprecated"


def _process(graph, data):
    """Run a MediaPipe graph on one input.

    mediapipe 0.10.x calls a protobuf API that protobuf 4.25 flags as
    deprecated on every result; the call works, the warning is noise.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_DEPRECATION_NOISE)
        return graph.process(data)


def import_mediapipe():
    """Import mediapipe (quietly) or raise an :class:`InputError` saying how to install it."""
    os.environ.setdefault("GLOG_minloglevel", "2")  # keep TFLite's start-up chatter off the console
    try:
        import mediapipe  # noqa: F401
        from mediapipe.python.solutions import pose  # noqa: F401
    except ImportError as exc:
        raise InputError(f"the mediapipe pose backend needs the mediapipe package ({exc}); "
                         + INSTALL_HINT, "backend 'mediapipe'") from None
    return mediapipe


@contextlib.contextmanager
def _native_logs_silenced():
    """Hide what MediaPipe's C++ side prints on stderr (TFLite delegate notes,
    absl start-up warnings) while graphs start; Python errors still raise."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no real stderr (embedded interpreter): nothing to hide
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _start(factory, warm_up_input):
    """Build a MediaPipe graph and run it once on a blank input, quietly: the
    first run is when TFLite creates its delegates and logs about it."""
    with _native_logs_silenced():
        graph = factory()
        _process(graph, warm_up_input)
    return graph


_BLANK = np.zeros((64, 64, 3), np.uint8)


def _check_model_present(mediapipe, model_complexity: int) -> None:
    if model_complexity not in _LANDMARK_MODELS:
        raise InputError(f"model_complexity is {model_complexity!r} (expected 0, 1 or 2; only 1 "
                         "ships with mediapipe)", "backend 'mediapipe' option model_complexity")
    root = Path(mediapipe.__file__).parent / "modules"
    needed = [root / "pose_detection" / "pose_detection.tflite",
              root / "pose_landmark" / _LANDMARK_MODELS[model_complexity]]
    missing = [p.name for p in needed if not p.exists()]
    if missing:
        raise InputError(f"mediapipe {mediapipe.__version__} lacks the pose model(s) {', '.join(missing)} "
                         f"and would download them (no network here); only releases {SUPPORTED_VERSIONS} "
                         "ship pose_landmark_full.tflite, i.e. model_complexity=1; " + INSTALL_HINT,
                         "backend 'mediapipe'")


class _Resizer:
    """Downscale BGR frames to at most ``max_side`` pixels, colour-correct and
    convert to RGB, reusing the same buffers frame after frame."""

    def __init__(self, max_side: int | None, color: ColorCorrection | None):
        self.max_side = max_side
        self.color = color
        self._small: np.ndarray | None = None
        self._rgb: np.ndarray | None = None

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """Return the RGB model input and the factor from input to original pixels."""
        h, w = image.shape[:2]
        scale = 1.0
        if self.max_side and max(h, w) > self.max_side:
            scale = self.max_side / max(h, w)
            size = (max(1, round(w * scale)), max(1, round(h * scale)))
            if self._small is None or self._small.shape[:2] != (size[1], size[0]):
                self._small = np.empty((size[1], size[0], 3), np.uint8)
            image = cv2.resize(image, size, dst=self._small, interpolation=cv2.INTER_AREA)
        if self._rgb is None or self._rgb.shape != image.shape:
            self._rgb = np.empty(image.shape, np.uint8)
        if self.color is not None:
            image = self.color.apply(image, out=self._rgb)
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB, dst=self._rgb)
        return rgb, (w / rgb.shape[1])


def _frame_image(frame: Frame) -> np.ndarray:
    image = frame.image
    if image is None:
        raise InputError("frame has no pixels (expected a camera/video frame; simulated frames "
                         "need the 'sim' backend)", f"frame {frame.index}")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InputError(f"frame image is {image.dtype} {image.shape} (expected BGR uint8 (H, W, 3))",
                         f"frame {frame.index}")
    return image


class MediaPipePersonDetector:
    """BlazePose's person detector: people in an image as boxes.

    The detector finds a face and two body keypoints per person: the hip
    centre and a point on the circle enclosing the whole body. The person box
    is the square around that circle (what MediaPipe crops for the landmark
    model), clipped to the image.

    Args:
        min_score: detections below this confidence are dropped.
        max_input_side: images are downscaled to at most this many pixels on
            their long side first (the model sees 224 x 224 anyway).
        box_scale: the box's half side is ``box_scale`` times the circle's
            radius (MediaPipe itself enlarges its crop by 1.25).
    """

    def __init__(self, *, min_score: float = 0.5, max_input_side: int | None = 640, box_scale: float = 1.0):
        mediapipe = import_mediapipe()
        _check_model_present(mediapipe, 1)
        from google.protobuf import text_format
        from mediapipe.framework import calculator_pb2
        from mediapipe.python.solution_base import SolutionBase

        config = text_format.Parse(
            'input_stream: "image" output_stream: "detections" '
            'node { calculator: "PoseDetectionCpu" input_stream: "IMAGE:image" '
            'output_stream: "DETECTIONS:detections" }', calculator_pb2.CalculatorGraphConfig())
        self.min_score = min_score
        self.box_scale = box_scale
        self._graph = _start(lambda: SolutionBase(graph_config=config, calculator_params={
            "posedetectioncpu__TensorsToDetectionsCalculator.min_score_thresh": min_score}),
            {"image": _BLANK})
        self._resize = _Resizer(max_input_side, None)

    def detect(self, image: np.ndarray) -> np.ndarray:
        """Person boxes ``(M, 5)``: ``x0, y0, x1, y1, score`` in pixels of ``image``
        (BGR uint8, colour-corrected already if it needs to be)."""
        rgb, _ = self._resize(image)
        return self.detect_rgb(rgb, image.shape[1], image.shape[0])

    def detect_rgb(self, rgb: np.ndarray, width: int, height: int) -> np.ndarray:
        """Like :meth:`detect` for an RGB image already prepared at any scale,
        returning boxes in a ``width`` x ``height`` frame."""
        result = _process(self._graph, {"image": rgb})
        detections = result.detections or []
        boxes = np.zeros((len(detections), 5))
        for i, det in enumerate(detections):
            kp = det.location_data.relative_keypoints
            cx, cy = kp[0].x * width, kp[0].y * height
            radius = np.hypot(kp[1].x * width - cx, kp[1].y * height - cy) * self.box_scale
            boxes[i] = (cx - radius, cy - radius, cx + radius, cy + radius, det.score[0])
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, width)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, height)
        return boxes[boxes[:, 4] >= self.min_score]

    def close(self) -> None:
        if self._graph is not None:
            self._graph.close()
            self._graph = None


class MediaPipePoseBackend:
    """BlazePose keypoints, mapped onto COCO-17.

    Args:
        static_image_mode: False for video (the person is tracked from frame
            to frame, the detector runs only when the track is lost); True for
            unrelated images (detector on every image).
        model_complexity: 1 (the model the wheel ships; see module docstring).
        min_detection_confidence: MediaPipe's person-detection threshold.
        min_tracking_confidence: MediaPipe's threshold to keep a track.
        min_visibility: a landmark whose visibility is below this is missing
            (NaN, score 0). Landmarks outside the image are missing too.
        smooth_landmarks: MediaPipe's temporal smoothing (video only).
        color_correction: ``True`` (default, for underwater footage), False,
            or a :class:`~perception.pose.color.ColorCorrection`.
        max_input_side: frames are downscaled to at most this long side before
            anything else (the models see 224–256 px crops; smaller input
            costs less to convert, correct and copy).
        multi_person: find every person with :class:`MediaPipePersonDetector`
            and estimate each pose on its crop (static mode per crop).
        box_margin: crops around person boxes are enlarged by this fraction
            of the box size on each side; the person box returned from a pose
            is the landmarks' extent enlarged by the same fraction.
    """

    name = "mediapipe"

    def __init__(self, *, static_image_mode: bool = False, model_complexity: int = 1,
                 min_detection_confidence: float = 0.5, min_tracking_confidence: float = 0.5,
                 min_visibility: float = 0.5, smooth_landmarks: bool = True,
                 color_correction: bool | ColorCorrection | dict | None = True,
                 max_input_side: int | None = 640, multi_person: bool = False, box_margin: float = 0.1):
        mediapipe = import_mediapipe()
        _check_model_present(mediapipe, model_complexity)
        for option, value in (("min_detection_confidence", min_detection_confidence),
                              ("min_tracking_confidence", min_tracking_confidence),
                              ("min_visibility", min_visibility)):
            if not 0.0 <= value <= 1.0:
                raise InputError(f"{option} is {value!r} (expected a number in [0, 1])",
                                 f"backend 'mediapipe' option {option}")
        if max_input_side is not None and max_input_side < 64:
            raise InputError(f"max_input_side is {max_input_side!r} (expected at least 64 pixels, or none)",
                             "backend 'mediapipe' option max_input_side")
        self.static_image_mode = static_image_mode
        self.model_complexity = model_complexity
        self.min_visibility = min_visibility
        self.multi_person = multi_person
        self.box_margin = box_margin
        self.color_correction = resolve_color_correction(color_correction)
        pose = mediapipe.solutions.pose
        # The whole-frame graph (tracking for video); multi-person mode uses crops instead.
        self._pose = None if multi_person else _start(
            lambda: pose.Pose(static_image_mode=static_image_mode, model_complexity=model_complexity,
                              smooth_landmarks=smooth_landmarks,
                              min_detection_confidence=min_detection_confidence,
                              min_tracking_confidence=min_tracking_confidence), _BLANK)
        # Crops of different people are unrelated images: no tracking there.
        self._crop_pose = None
        self._crop_options = dict(static_image_mode=True, model_complexity=model_complexity,
                                  min_detection_confidence=min_detection_confidence,
                                  min_tracking_confidence=min_tracking_confidence)
        self._pose_module = pose
        self._detector = MediaPipePersonDetector(min_score=min_detection_confidence,
                                                 max_input_side=max_input_side) if multi_person else None
        self._resize = _Resizer(max_input_side, self.color_correction)
        self._crop_resize = _Resizer(None, self.color_correction)

    # -- public API -------------------------------------------------------
    def detect(self, frame: Frame) -> list[PersonDetection]:
        """The person (or, with ``multi_person``, people) in ``frame``."""
        image = _frame_image(frame)
        rgb, _ = self._resize(image)
        if self.multi_person:
            boxes = self._detector.detect_rgb(rgb, image.shape[1], image.shape[0])
            return self.detect_in_boxes(frame, boxes[:, :4])
        landmarks = self._landmarks(self._pose, rgb)
        if landmarks is None:
            return []
        h, w = image.shape[:2]
        landmarks[:, 0] *= w
        landmarks[:, 1] *= h
        return [self._detection(landmarks, frame, (0.0, 0.0, float(w), float(h)))]

    def detect_in_boxes(self, frame: Frame, boxes) -> list[PersonDetection]:
        """One pose per given person box ``(x0, y0, x1, y1)`` (pixels), found on
        a crop around it; boxes where no pose is found are left out."""
        image = _frame_image(frame)
        h, w = image.shape[:2]
        if self._crop_pose is None:
            self._crop_pose = _start(lambda: self._pose_module.Pose(**self._crop_options), _BLANK)
        out = []
        for box in np.asarray(boxes, dtype=float).reshape(-1, 4):
            x0, y0, x1, y1 = box
            mx, my = (x1 - x0) * self.box_margin, (y1 - y0) * self.box_margin
            cx0, cy0 = int(max(0, np.floor(x0 - mx))), int(max(0, np.floor(y0 - my)))
            cx1, cy1 = int(min(w, np.ceil(x1 + mx))), int(min(h, np.ceil(y1 + my)))
            if cx1 - cx0 < 8 or cy1 - cy0 < 8:
                continue
            crop = np.ascontiguousarray(image[cy0:cy1, cx0:cx1])
            rgb, _ = self._crop_resize(crop)
            landmarks = self._landmarks(self._crop_pose, rgb)
            if landmarks is None:
                continue
            landmarks[:, 0] = landmarks[:, 0] * (cx1 - cx0) + cx0
            landmarks[:, 1] = landmarks[:, 1] * (cy1 - cy0) + cy0
            out.append(self._detection(landmarks, frame, (float(cx0), float(cy0), float(cx1), float(cy1))))
        return out

    def reset(self) -> None:
        """Forget the current track (call between unrelated videos)."""
        if self._pose is not None:
            self._pose.reset()

    def close(self) -> None:
        for graph in (self._pose, self._crop_pose):
            if graph is not None:
                graph.close()
        self._pose = self._crop_pose = None
        if self._detector is not None:
            self._detector.close()

    # -- internals ----------------------------------------------------------
    @staticmethod
    def _landmarks(pose, rgb: np.ndarray) -> np.ndarray | None:
        """``(33, 3)`` normalised x, y and visibility, or None when nobody is found."""
        result = _process(pose, rgb)
        if result.pose_landmarks is None:
            return None
        return np.array([(lm.x, lm.y, lm.visibility) for lm in result.pose_landmarks.landmark])

    def _detection(self, landmarks: np.ndarray, frame: Frame,
                   bounds: tuple[float, float, float, float]) -> PersonDetection:
        """COCO keypoints and box from ``(33, 3)`` landmarks in frame pixels;
        landmarks outside ``bounds`` (the image or crop) count as unseen."""
        x0, y0, x1, y1 = bounds
        seen = ((landmarks[:, 2] >= self.min_visibility)
                & (landmarks[:, 0] >= x0) & (landmarks[:, 0] <= x1)
                & (landmarks[:, 1] >= y0) & (landmarks[:, 1] <= y1))
        coco = landmarks[BLAZEPOSE_TO_COCO].copy()
        coco_seen = seen[BLAZEPOSE_TO_COCO]
        coco[~coco_seen] = (np.nan, np.nan, 0.0)
        coco[:, 2] = coco[:, 2].clip(0.0, 1.0)
        pts = landmarks[seen, :2] if seen.any() else landmarks[:, :2]
        (bx0, by0), (bx1, by1) = pts.min(axis=0), pts.max(axis=0)
        mx, my = (bx1 - bx0) * self.box_margin, (by1 - by0) * self.box_margin
        h, w = frame.image.shape[:2]
        box = (float(max(0.0, bx0 - mx)), float(max(0.0, by0 - my)),
               float(min(w, bx1 + mx)), float(min(h, by1 + my)))
        score = float(np.clip(landmarks[BLAZEPOSE_TO_COCO, 2].mean(), 0.0, 1.0))
        return PersonDetection(box=box, score=score, keypoints=coco, timestamp=frame.timestamp,
                               image_size=(w, h), extras={"backend": self.name})
