"""Every person's BlazePose keypoints, as COCO-17: the ``mediapipe`` backend.

A top-down pipeline from weights packages ship (nothing fetched at run time):

1. **Person boxes** — :class:`~perception.pose.person_detector.PersonDetector`
   (SSDLite, COCO persons; built once by :mod:`perception.pose.build_models`)
   on the whole frame and on tiles.
2. **Landmarks per person** — BlazePose's landmark network
   (:class:`~perception.pose.blazepose.Landmarker`, the model inside the
   mediapipe 0.10.14 wheel, run with ai-edge-litert) on a crop around each
   box, then once more on the region its own alignment landmarks give
   (hip centre and body circle: the person centred, upright and at the
   network's scale).

Video (``static_image_mode=False``): each person's region in the next frame
comes from this frame's alignment landmarks, as in MediaPipe's own tracking,
so the detector is not needed frame to frame. It runs when nobody is
tracked, when a track is lost (pose presence below
``min_tracking_confidence``) and every ``detect_interval`` seconds for
people who just came into view — in the background, on the other core,
its boxes joining the tracked people a frame or two later
(``pipelined``). The landmark network of several people runs on
``num_threads`` threads (its TFLite ``invoke`` releases the GIL).
Following people the frame's edge cuts, beside others: a region reaching
past the side edge is filled with the frame mirrored (:data:`EDGE_BORDER`);
a pose that drifted onto someone else (:data:`DRIFT_IOU`) or was not found
is read again with the others hidden; someone lost is looked for in their
last region for :data:`LOST_PATIENCE` seconds and, found again there by the
detector, keeps their number; two regions on one person are merged, the one
whose history fits staying. Each detection's ``extras["followed"]`` is that
number (the same while the person is followed), which
:class:`~perception.tracking.PersonTracker` trusts over box overlap.

Landmarks outside the image or below ``min_visibility`` are missing (NaN,
score 0): a person cut by the frame's edge is reported with the joints that
are in view.

Install: ``pip install --no-deps mediapipe==0.10.14`` (for its model files
only; mediapipe itself is never imported), ``pip install 'diverid[pose]'``
(ai-edge-litert, onnxruntime), then ``python -m perception.pose.build_models``.
"""

from __future__ import annotations

import math
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import InputError
from .base import Frame, PersonDetection
from ..boxes import box_inside, box_iou
from .blazepose import (ALIGNMENT_LANDMARKS, BLAZEPOSE_TO_COCO, INSTALL_HINT, LANDMARK_FILES,
                        SUPPORTED_VERSIONS, Landmarker, Roi, find_model)
from .color import ColorCorrection, resolve_color_correction

__all__ = ["BLAZEPOSE_TO_COCO", "INSTALL_HINT", "SUPPORTED_VERSIONS", "MediaPipePoseBackend"]

#: A person box's region is this many times its long side (BlazePose's
#: regions are 1.25 x the body's enclosing circle, a bit more than the box).
BOX_TO_ROI = 1.25
#: Side (pixels) of the crop around a person box that BlazePose's detector aligns.
ALIGNMENT_CROP = 224
#: Video: landmark smoothing, a one-euro filter per coordinate (as MediaPipe
#: smooths tracked landmarks: the landmark network jitters from crop to crop,
#: and the next region comes from the smoothed alignment landmarks). Cut-off
#: frequencies in Hz; the speed in region sizes per second.
SMOOTHING_MIN_CUTOFF = 0.5
SMOOTHING_BETA = 20.0
SMOOTHING_DERIVATIVE_CUTOFF = 1.0
#: ...and visibility's low-pass weight of a new frame (MediaPipe: 0.1).
VISIBILITY_ALPHA = 0.1
#: A box showing only head and torso is about this share of the body's height, inverted.
UPPER_BODY_EXTENT = 2.2
#: A detector box overlapping a tracked person's box by more than this (IoU),
#: or lying inside it by more than DUPLICATE_INSIDE, is that person.
SAME_PERSON_IOU = 0.3
#: Two poses whose keypoint boxes overlap more than this (IoU), or one box
#: lying inside the other by more than DUPLICATE_INSIDE of its area, are one
#: person (the less present pose is dropped).
DUPLICATE_IOU = 0.35
DUPLICATE_INSIDE = 0.7
#: ...or when DUPLICATE_LANDMARKS of their landmarks lie within this share of
#: the smaller pose's size of each other.
DUPLICATE_LANDMARKS = 4
DUPLICATE_LANDMARK_DISTANCE = 0.08
#: A box that gave someone already found is read again with the people found
#: hidden: their pose boxes, this share of their size larger on each side.
HIDE_MARGIN = 0.1
#: ...and its new pose is taken when at least this share of its seen
#: landmarks lie on pixels left in view, and its pose box lies inside the
#: detector box by more than DUPLICATE_INSIDE: the detector saw someone in
#: that box. (With OpenCV 4.x's resize, zidane.jpg's box around both men's
#: heads, read again with both hidden, gave a pose half outside it on the back
#: of the man bent forward, whose own pose had been read short of his hips:
#: 93 % of its landmarks in view, half its box inside.)
REREAD_IN_VIEW = 0.8
#: Video: a followed person's new pose has drifted onto someone else when its
#: box overlaps the person's last pose box less than this (IoU), or less than
#: it overlaps another followed person's last box (the landmark network reads
#: the most salient body in the region: a person cut by the frame's edge
#: beside someone whole becomes that someone). The person is then read again
#: with the others hidden, or lost.
DRIFT_IOU = 0.2
#: Video: a person lost while followed is looked for again in their last region
#: for this long (seconds) before being forgotten: someone cut by the frame's
#: edge scores low for a frame or two, and the detector (run once when a track
#: is lost) seldom finds people that far out of view.
LOST_PATIENCE = 0.5
#: Video: a followed region reaching past the frame's left or right edge is
#: filled there with the frame mirrored (as the person detector's edge run
#: does), not black: a body the edge cuts stays a body to the landmark network
#: (bus.jpg's man at the right edge, panned: presence 0.9-1.0 mirrored,
#: 0.1-1.0 on black).
EDGE_BORDER = cv2.BORDER_REFLECT
#: BlazePose's own alignment of a box is taken when its pose's presence times
#: the share of its seen landmarks inside the box reaches this; else the box's
#: own regions are tried. (At 0.3, zidane.jpg's left man took a pose half
#: outside his box, reaching into the other man.)
ALIGNED_FIT = 0.6


_POOL_PREFIX = "blazepose"


class _Resizer:
    """Downscale BGR frames to at most ``max_side`` pixels, colour-correct and
    convert to RGB, reusing the same buffers frame after frame.

    A frame with a cast is corrected for the landmark network and, when the
    person detector runs on it (:meth:`detector_rgb`: every frame in static
    mode, about once a second in video), once more for the detector
    (``ColorCorrection.detector_method``)."""

    def __init__(self, max_side: int | None, color: ColorCorrection | None):
        self.max_side = max_side
        self.color = color
        self._small: np.ndarray | None = None
        self._rgb: np.ndarray | None = None
        self._detector_rgb: np.ndarray | None = None
        self._bgr: np.ndarray | None = None   # this frame, downscaled, before correction
        self._cast = False
        self._detector_ready = False

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """The RGB model input and the factor from input to original pixels."""
        h, w = image.shape[:2]
        if self.max_side and max(h, w) > self.max_side:
            scale = self.max_side / max(h, w)
            size = (max(1, round(w * scale)), max(1, round(h * scale)))
            if self._small is None or self._small.shape[:2] != (size[1], size[0]):
                self._small = np.empty((size[1], size[0], 3), np.uint8)
            image = cv2.resize(image, size, dst=self._small, interpolation=cv2.INTER_AREA)
        if self._rgb is None or self._rgb.shape != image.shape:
            self._rgb = np.empty(image.shape, np.uint8)
            self._detector_rgb = np.empty(image.shape, np.uint8)
        self._bgr, self._detector_ready = image, False
        self._cast = self.color is not None and self.color.needed(image)
        if self._cast:
            image = self.color.apply(image, out=self._rgb, cast=True)
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB, dst=self._rgb)
        return rgb, w / rgb.shape[1]

    def detector_rgb(self) -> np.ndarray:
        """This frame as the person detector sees it (the landmark network's
        image when the frame has no cast or both use one method)."""
        if not self._cast or self.color.detector_method == self.color.method:
            return self._rgb
        if not self._detector_ready:
            corrected = self.color.apply(self._bgr, out=self._detector_rgb, for_detector=True, cast=True)
            cv2.cvtColor(corrected, cv2.COLOR_BGR2RGB, dst=self._detector_rgb)
            self._detector_ready = True
        return self._detector_rgb


def _frame_image(frame: Frame) -> np.ndarray:
    image = frame.image
    if image is None:
        raise InputError("frame has no pixels (expected a camera/video frame; simulated frames "
                         "need the 'sim' backend)", f"frame {frame.index}")
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InputError(f"frame image is {image.dtype} {image.shape} (expected BGR uint8 (H, W, 3))",
                         f"frame {frame.index}")
    return image


def _check_unit(option: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise InputError(f"{option} is {value!r} (expected a number in [0, 1])",
                         f"backend 'mediapipe' option {option}")


def _alpha(dt: float, cutoff):
    return 1.0 / (1.0 + 1.0 / (2.0 * math.pi * np.asarray(cutoff) * dt))


class LandmarkFilter:
    """One-euro smoothing of one tracked person's ``(39, 3)`` landmarks
    (positions; visibility low-passed), in units of the person's region size."""

    def __init__(self, landmarks: np.ndarray, timestamp: float):
        self.xy = landmarks[:, :2].copy()
        self.speed = np.zeros_like(self.xy)
        self.visibility = landmarks[:, 2].copy()
        self.timestamp = timestamp

    def __call__(self, landmarks: np.ndarray, timestamp: float, scale: float) -> np.ndarray:
        dt = timestamp - self.timestamp
        if not dt > 0:  # the same (or an older) frame: nothing to smooth over
            return np.column_stack([self.xy, self.visibility])
        speed = (landmarks[:, :2] - self.xy) / (dt * max(scale, 1.0))
        self.speed += _alpha(dt, SMOOTHING_DERIVATIVE_CUTOFF) * (speed - self.speed)
        alpha = _alpha(dt, SMOOTHING_MIN_CUTOFF + SMOOTHING_BETA * np.abs(self.speed))
        self.xy += alpha * (landmarks[:, :2] - self.xy)
        self.visibility += VISIBILITY_ALPHA * (landmarks[:, 2] - self.visibility)
        self.timestamp = timestamp
        return np.column_stack([self.xy, self.visibility])


@dataclass
class _Followed:
    """Video: one person followed from frame to frame.

    Attributes:
        roi: the region to read them in next (input pixels).
        smoother: their landmark filter.
        box: the box of their last pose's landmarks ``(x0, y0, x1, y1)``,
            those past the frame's edge too (input pixels; :func:`_body_box`).
        seen: when they were last found.
        number: which person followed this is (reported as the detection's
            ``extras["followed"]``: the same number while followed).
        missing: they were not found in the last frame (looked for again in
            ``roi`` until :data:`LOST_PATIENCE` has passed).
    """

    roi: Roi
    smoother: LandmarkFilter
    box: tuple[float, float, float, float]
    seen: float
    number: int
    missing: bool = False


def _body_box(landmarks: np.ndarray) -> tuple[float, float, float, float]:
    """The box of a pose's 33 body landmarks, seen or not (the network
    places those past the frame's edge too)."""
    (x0, y0), (x1, y1) = landmarks[:33, :2].min(axis=0), landmarks[:33, :2].max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def _same_body(a, b) -> bool:
    """Whether two body boxes (:func:`_body_box`) are one person's: they
    overlap more than :data:`DUPLICATE_IOU`, or one lies inside the other by
    more than :data:`DUPLICATE_INSIDE` (a pose the frame's edge squeezed to a
    sliver inside the whole one)."""
    return bool(box_iou([a], [b])[0, 0] > DUPLICATE_IOU or box_inside([a], [b])[0, 0] > DUPLICATE_INSIDE
                or box_inside([b], [a])[0, 0] > DUPLICATE_INSIDE)


def box_roi(box) -> Roi:
    """The upright region around a person box (before BlazePose refines it)."""
    x0, y0, x1, y1 = (float(v) for v in box[:4])
    return Roi(0.5 * (x0 + x1), 0.5 * (y0 + y1), BOX_TO_ROI * max(x1 - x0, y1 - y0, 1.0), 0.0)


def upper_body_roi(box) -> Roi:
    """The region of a whole person whose box shows only the upper body (the
    detector often boxes head and torso, or the frame cuts the legs off): the
    body taken as :data:`UPPER_BODY_EXTENT` times the box's height."""
    x0, y0, x1, y1 = (float(v) for v in box[:4])
    h = max(y1 - y0, 1.0)
    return Roi(0.5 * (x0 + x1), y0 + 0.5 * UPPER_BODY_EXTENT * h, BOX_TO_ROI * UPPER_BODY_EXTENT * h, 0.0)


class MediaPipePoseBackend:
    """Every person's BlazePose keypoints, mapped onto COCO-17.

    Args:
        static_image_mode: True for unrelated images (detector on each);
            False for video (people tracked, see the module docstring).
        model_complexity: 1 (``pose_landmark_full``, what the wheel ships).
        min_detection_confidence: person boxes scoring below this are dropped.
        min_tracking_confidence: video: a tracked person whose pose presence
            (the landmark network's own score) falls below this is lost
            (lower than MediaPipe's 0.5: people cut by the frame's edge score
            0.4–0.5 and would be lost and found again frame after frame).
        min_presence: a detected person's pose is reported when its presence
            is at least this (lower than ``min_tracking_confidence``: people
            cut by the frame's edge score low but are there).
        min_visibility: a landmark whose visibility is below this is missing.
        color_correction: ``"auto"`` (default: frames with a colour cast),
            ``"on"``, ``"off"``, or a :class:`~perception.pose.color.ColorCorrection`.
        max_input_side: frames are downscaled to at most this long side first
            (the networks see 300 and 256 px; smaller input costs less to
            correct and warp).
        max_persons: at most this many people (the largest) per frame.
        detect_interval: video: seconds between detector runs while people
            are tracked (new people are found within about this long).
        detector_tiles: also run the detector on tiles (smaller people).
        num_threads: threads for the landmark network — people read in
            parallel, one thread each, or one person's network on this many
            threads — the machine's two cores by default.
        pipelined: video: the detector runs in the background and its boxes
            are used when ready (False: wait for it, same frame).
        smooth_landmarks: video: smooth each tracked person's landmarks over
            time (one-euro filter, see :class:`LandmarkFilter`).
        box_margin: the person box returned is the seen landmarks' extent
            enlarged by this fraction on each side.
        detector_model: the person detector's ONNX file (default: the built one).
    """

    name = "mediapipe"

    def __init__(self, *, static_image_mode: bool = False, model_complexity: int = 1,
                 min_detection_confidence: float = 0.4, min_tracking_confidence: float = 0.3,
                 min_presence: float = 0.2,
                 min_visibility: float = 0.5, color_correction: str | bool | ColorCorrection | dict | None = "auto",
                 max_input_side: int | None = 640, max_persons: int | None = None,
                 detect_interval: float = 1.0, detector_tiles: bool = True, num_threads: int = 2,
                 pipelined: bool = True, smooth_landmarks: bool = True, box_margin: float = 0.1,
                 detector_model=None):
        for option, value in (("min_detection_confidence", min_detection_confidence),
                              ("min_tracking_confidence", min_tracking_confidence),
                              ("min_presence", min_presence),
                              ("min_visibility", min_visibility)):
            _check_unit(option, value)
        if max_input_side is not None and max_input_side < 64:
            raise InputError(f"max_input_side is {max_input_side!r} (expected at least 64 pixels, or none)",
                             "backend 'mediapipe' option max_input_side")
        if model_complexity not in LANDMARK_FILES:
            raise InputError(f"model_complexity is {model_complexity!r} (expected 0, 1 or 2; only 1 ships "
                             "with mediapipe)", "backend 'mediapipe' option model_complexity")
        if num_threads < 1 or (max_persons is not None and max_persons < 1) or not detect_interval > 0:
            raise InputError(f"num_threads {num_threads!r}, max_persons {max_persons!r}, detect_interval "
                             f"{detect_interval!r} (expected at least 1, at least 1 or none, above 0)",
                             "backend 'mediapipe' options")
        find_model(LANDMARK_FILES[model_complexity])  # a clear error now, not in a worker thread
        from .person_detector import PersonDetector

        self.static_image_mode = static_image_mode
        self.model_complexity = model_complexity
        self.min_tracking_confidence = min_tracking_confidence
        self.min_presence = min_presence
        self.min_visibility = min_visibility
        self.max_persons = max_persons
        self.detect_interval = float(detect_interval)
        self.pipelined = pipelined
        self.smooth_landmarks = smooth_landmarks
        self.box_margin = box_margin
        self.color_correction = resolve_color_correction(color_correction)
        self._detector = PersonDetector(detector_model, min_score=min_detection_confidence,
                                        tiles=detector_tiles)
        self._local = threading.local()
        self._landmarkers: list[Landmarker] = []
        self._landmarker_lock = threading.Lock()
        self.num_threads = int(num_threads)
        self._landmarker()  # the model loads here, where errors are the caller's
        self._pool = ThreadPoolExecutor(max_workers=num_threads, thread_name_prefix=_POOL_PREFIX)
        self._detector_thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="person-detector")
        self._resize = _Resizer(max_input_side, self.color_correction)
        self._tracked: list[_Followed] = []
        self._pending: Future | None = None  # a detector run in the background
        self._last_detect: float | None = None
        self._followed_count = 0
        self.detector_runs = 0
        """How many times the person detector ran (tracking keeps it low)."""

    # -- public API -------------------------------------------------------
    def detect(self, frame: Frame) -> list[PersonDetection]:
        """Every person in ``frame``."""
        image = _frame_image(frame)
        rgb, factor = self._resize(image)
        if self.static_image_mode:
            poses = self._from_boxes(rgb, self._boxes(self._resize.detector_rgb()))
        else:
            poses = self._track(rgb, float(frame.timestamp))
        return self._detections(poses, frame, factor)

    def detect_in_boxes(self, frame: Frame, boxes) -> list[PersonDetection]:
        """One pose per given person box ``(x0, y0, x1, y1)`` in pixels; boxes
        where the network finds nobody are left out."""
        image = _frame_image(frame)
        rgb, factor = self._resize(image)
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4) / factor
        return self._detections(self._from_boxes(rgb, boxes, dedupe=False), frame, factor)

    def reset(self) -> None:
        """Forget the tracked people (call between unrelated videos)."""
        self._collect_pending(wait=True)
        self._tracked = []
        self._last_detect = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._detector_thread.shutdown(wait=True)
            self._pool = self._detector_thread = None
        for landmarker in self._landmarkers:
            landmarker.close()
        self._landmarkers.clear()
        self._detector.close()

    # -- internals ----------------------------------------------------------
    def _landmarker(self) -> Landmarker:
        landmarker = getattr(self._local, "landmarker", None)
        if landmarker is None:
            # Several people: one per pool thread, one TFLite thread each. One
            # person is read in the caller's thread by an interpreter of
            # num_threads threads, so one person uses both cores too.
            pooled = threading.current_thread().name.startswith(_POOL_PREFIX)
            landmarker = self._local.landmarker = Landmarker(model_complexity=self.model_complexity,
                                                             num_threads=1 if pooled else self.num_threads)
            with self._landmarker_lock:
                self._landmarkers.append(landmarker)
        return landmarker

    def _boxes(self, rgb: np.ndarray) -> np.ndarray:
        self.detector_runs += 1
        # Unclipped: regions of people cut by the frame's edge centre on the whole body.
        return self._detector.detect(rgb, clip=False)

    def _refine(self, rgb: np.ndarray, roi: Roi, passes: int, *, edge: bool = False) -> tuple[np.ndarray, float, Roi]:
        """Landmarks on ``roi``, re-run ``passes - 1`` times on the region
        they give; returns the landmarks, presence and the next region.
        ``edge``: a region past the frame's side edge is filled with the frame
        mirrored (:data:`EDGE_BORDER`)."""
        landmarker = self._landmarker()
        for _ in range(passes):
            x0, _, x1, _ = roi.box()
            border = EDGE_BORDER if edge and (x0 < 0 or x1 > rgb.shape[1]) else cv2.BORDER_CONSTANT
            landmarks, presence = landmarker.run(rgb, roi, border=border)
            a, b = ALIGNMENT_LANDMARKS
            roi = Roi.from_alignment(landmarks[a, :2], landmarks[b, :2])
        return landmarks, presence, roi

    def _aligned_rois(self, rgb: np.ndarray, box) -> list[Roi]:
        """BlazePose's own alignment of the person in ``box``: its detector
        (hip centre, body circle) on a square crop around the box — the
        region MediaPipe would track. Empty when it finds no face there."""
        roi = box_roi(box)
        side = ALIGNMENT_CROP
        to_frame = roi.crop_to_frame(side)
        crop = cv2.warpAffine(rgb, to_frame, (side, side), flags=cv2.INTER_AREA | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        _, keypoints, scores = self._aligner().detect(crop)
        if not len(scores):
            return []
        points = keypoints[:, :2] @ to_frame[:, :2].T + to_frame[:, 2]   # (M, 2 points, xy) in the frame
        x0, y0, x1, y1 = (float(v) for v in box[:4])
        hips = points[:, 0]
        inside = (hips[:, 0] >= x0) & (hips[:, 0] <= x1) & (hips[:, 1] >= y0) & (hips[:, 1] <= y1)
        if not inside.any():
            return []  # the faces found belong to someone else in the crop
        # The person whose hip centre is nearest the box's centre.
        offset = np.hypot(hips[:, 0] - 0.5 * (x0 + x1), hips[:, 1] - 0.5 * (y0 + y1))
        i = int(np.argmin(np.where(inside, offset, np.inf)))
        return [Roi.from_alignment(points[i, 0], points[i, 1])]

    def _aligner(self):
        aligner = getattr(self._local, "aligner", None)
        if aligner is None:
            from .blazepose import PersonDetector as BlazePoseDetector

            aligner = self._local.aligner = BlazePoseDetector(min_score=0.5)
        return aligner

    def _in_box(self, rgb: np.ndarray, box) -> tuple[np.ndarray, float, Roi]:
        """The pose of the person in a detector box.

        First BlazePose's own alignment of the box's crop (what MediaPipe
        does: one landmark pass on the aligned region). When that finds no
        face, or a pose outside the box, the box's region and its upper-body
        reading, each refined once: the most present pose whose landmarks lie
        in the box."""
        x0, y0, x1, y1 = (float(v) for v in box[:4])
        mx, my = 0.15 * (x1 - x0), 0.15 * (y1 - y0)

        def fit(landmarks, presence):
            seen = self._seen(landmarks[:33], rgb.shape)
            pts = landmarks[:33][seen, :2] if seen.any() else landmarks[:33, :2]
            inside = np.mean((pts[:, 0] >= x0 - mx) & (pts[:, 0] <= x1 + mx)
                             & (pts[:, 1] >= y0 - my) & (pts[:, 1] <= y1 + my))
            return presence * inside

        for roi in self._aligned_rois(rgb, box):
            pose = self._refine(rgb, roi, 1)
            if fit(*pose[:2]) >= ALIGNED_FIT:
                return pose
        best, best_value = None, -1.0
        for roi in (box_roi(box), upper_body_roi(box)):
            for passes in (1, 2):
                pose = self._refine(rgb, roi, passes)
                value = fit(*pose[:2])
                if value > best_value:
                    best, best_value = pose, value
        return best

    def _run_all(self, rgb: np.ndarray, rois: list[Roi], passes: int, *,
                 edge: bool = False) -> list[tuple[np.ndarray, float, Roi]]:
        if len(rois) <= 1 or self._pool is None:
            return [self._refine(rgb, roi, passes, edge=edge) for roi in rois]
        return list(self._pool.map(lambda roi: self._refine(rgb, roi, passes, edge=edge), rois))

    def _poses_in_boxes(self, rgb: np.ndarray, boxes: np.ndarray):
        if len(boxes) <= 1 or self._pool is None:
            return [self._in_box(rgb, b) for b in boxes]
        return list(self._pool.map(lambda b: self._in_box(rgb, b), boxes))

    def _from_boxes(self, rgb: np.ndarray, boxes: np.ndarray, *, dedupe: bool = True):
        boxes = np.asarray(boxes, dtype=float)
        boxes = self._largest(boxes.reshape(-1, boxes.shape[-1]) if boxes.size else np.empty((0, 4)))
        if not dedupe:  # boxes the caller gave: one pose each
            return [p for p in self._poses_in_boxes(rgb, boxes) if p[1] >= self.min_presence]
        return self._people(rgb, boxes, [])

    def _people(self, rgb: np.ndarray, boxes: np.ndarray, known: list) -> list:
        """The people in detector ``boxes`` who are not among ``known`` (poses
        already found).

        A box around two people (or one beside another) gives the landmark
        network both, and it reads the more salient one — often someone
        already found. Such a box is read again with the people found so far
        hidden (their pose boxes, :data:`HIDE_MARGIN` larger, blacked out as
        the crop's border is): the detector is sure someone is there, and
        what is left is that someone (zidane.jpg under a water cast: the box
        around both men gives the right one twice, then the left one). The
        pose read again must lie in view and inside the box
        (:data:`REREAD_IN_VIEW`): what the network draws around blacked-out
        pixels, or on the uncovered rest of someone found, is no one new."""
        poses = self._poses_in_boxes(rgb, boxes)
        people = self._unique(list(known) + self._unique([p for p in poses if p[1] >= self.min_presence],
                                                         rgb.shape), rgb.shape, ordered=True)
        for box, pose in zip(boxes, poses):
            if any(pose is p for p in people) or not people:
                continue
            hidden = self._hidden(rgb.shape, [self._pose_box(person[0], rgb.shape) for person in people])
            again = self._in_box(np.where(hidden[:, :, None], np.uint8(0), rgb), box)
            if (again[1] >= self.min_presence and self._in_view(again[0], hidden) >= REREAD_IN_VIEW
                    and box_inside([box[:4]], [self._pose_box(again[0], rgb.shape)])[0, 0] > DUPLICATE_INSIDE):
                grown = self._unique(people + [again], rgb.shape, ordered=True)
                if len(grown) > len(people):
                    people = grown
        return people[len(known):]

    @staticmethod
    def _hidden(shape, boxes) -> np.ndarray:
        """``(H, W)`` True on the people in ``boxes`` (pose boxes,
        :data:`HIDE_MARGIN` larger on each side)."""
        hidden = np.zeros(shape[:2], bool)
        for x0, y0, x1, y1 in boxes:
            mx, my = HIDE_MARGIN * (x1 - x0), HIDE_MARGIN * (y1 - y0)
            hidden[max(0, int(y0 - my)):max(0, int(y1 + my) + 1), max(0, int(x0 - mx)):max(0, int(x1 + mx) + 1)] = True
        return hidden

    def _in_view(self, landmarks: np.ndarray, hidden: np.ndarray) -> float:
        """The share of a pose's seen landmarks on pixels ``hidden`` leaves in
        view (a pose drawn on blacked-out pixels is the network's guess, not a
        person)."""
        seen = self._seen(landmarks[:33], hidden.shape)
        xy = landmarks[:33][seen, :2].astype(int)
        if not len(xy):
            return 0.0
        return float((~hidden[xy[:, 1].clip(0, hidden.shape[0] - 1), xy[:, 0].clip(0, hidden.shape[1] - 1)]).mean())

    def _largest(self, boxes: np.ndarray) -> np.ndarray:
        if self.max_persons is None or len(boxes) <= self.max_persons:
            return boxes
        area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
        return boxes[np.argsort(-area)[:self.max_persons]]

    def _track(self, rgb: np.ndarray, now: float):
        """Video: the people followed first (each read in the region their
        last pose gives), detector boxes for anyone new.

        A followed person's pose that drifted onto someone else (see
        :data:`DRIFT_IOU`), or that was not found, is read once more with the
        people found hidden. A person not found is looked for in their last
        region for :data:`LOST_PATIENCE` seconds (not reported meanwhile);
        losing someone runs the detector once."""
        followed = self._tracked
        reads = self._run_all(rgb, [f.roi for f in followed], passes=1, edge=True)
        found = np.array([presence >= self.min_tracking_confidence for _, presence, _ in reads], bool)
        # Whole bodies (the landmarks the network puts past the frame's edge
        # too): a person the edge cuts to a sliver still has a body's extent.
        bodies = np.array([_body_box(landmarks) for landmarks, *_ in reads]).reshape(-1, 4)
        last = np.array([f.box for f in followed]).reshape(-1, 4)
        overlap = box_iou(bodies, last)   # each new pose x each person's last body
        own = np.diagonal(overlap).copy()
        np.fill_diagonal(overlap, -1.0)
        drifted = found & ((own < DRIFT_IOU) | (overlap.max(axis=1, initial=-1.0) > own))
        # Whoever drifted or was not found is read once more, in the same
        # region with the people found hidden (as _people does).
        settled = found & ~drifted
        hidden = None
        if settled.any():
            hidden = self._hidden(rgb.shape, [self._pose_box(reads[k][0], rgb.shape) for k in np.flatnonzero(settled)])
        image = rgb if hidden is None else np.where(hidden[:, :, None], np.uint8(0), rgb)
        for k in np.flatnonzero(~settled):
            if hidden is None:
                found[k] = False
                continue  # it would be the same read again
            reads[k] = self._refine(image, followed[k].roi, 1, edge=True)
            bodies[k] = _body_box(reads[k][0])
            own[k] = box_iou(bodies[k:k + 1], last[k:k + 1])[0, 0]
            found[k] = (reads[k][1] >= self.min_tracking_confidence
                        and self._in_view(reads[k][0], hidden) >= REREAD_IN_VIEW)
        # The person whose own last body fits best comes first: of two poses
        # of one person, the one following that person's history stays.
        order = [k for k in np.argsort(-own, kind="stable") if found[k]]
        kept = [self._follow(reads[k][0], reads[k][1], followed[k].smoother if self.smooth_landmarks else None,
                             now, followed[k].roi.size) + (followed[k].number,) for k in order]
        followed_poses, kept = kept, []
        for p in self._unique(followed_poses, rgb.shape, ordered=True):
            if not any(_same_body(_body_box(p[0]), _body_box(q[0])) for q in kept):
                kept.append(p)
        # Two regions that came to follow one person are one: the other is
        # forgotten (not looked for again, to come back and take over).
        merged = {p[4] for p in followed_poses} - {p[4] for p in kept}
        numbers = {p[4] for p in kept} | merged
        lost = any(not f.missing and f.number not in numbers for f in followed)
        missing = [f for f in followed if f.number not in numbers and now - f.seen <= LOST_PATIENCE]
        pending = self._collect_pending(wait=not kept or not self.pipelined)
        due = (not kept or lost or self._last_detect is None or now - self._last_detect >= self.detect_interval)
        if pending is None and due and self._pending is None:
            self._last_detect = now
            if kept and self.pipelined:
                self._pending = self._detector_thread.submit(self._boxes, self._resize.detector_rgb().copy())
            else:
                pending = self._boxes(self._resize.detector_rgb())
        if pending is not None and len(pending):
            if len(kept):
                # A box mostly inside a tracked person's is that person; one
                # only partly inside may be someone beside or behind them
                # (their poses decide: _unique drops the same person twice).
                known = np.array([self._pose_box(p[0], rgb.shape) for p in kept])
                bodies_kept = np.array([_body_box(p[0]) for p in kept])
                # ...and a box around what is seen of someone the frame's edge
                # cuts is them (read mirrored, their pose may show a sliver).
                cut = (bodies_kept[:, 0] < 0) | (bodies_kept[:, 2] > rgb.shape[1])
                same = ((box_iou(pending[:, :4], known) > SAME_PERSON_IOU)
                        | (box_inside(known, pending[:, :4]).T > DUPLICATE_INSIDE)
                        | ((box_inside(pending[:, :4], known) > DUPLICATE_INSIDE) & cut[None, :]))
                fresh = pending[~same.any(axis=1)]
            else:
                fresh = pending
            if self.max_persons is not None:
                fresh = self._largest(fresh)[:max(0, self.max_persons - len(kept))]
            if len(fresh):
                followed_now = len(kept)
                for lm, p, roi, *_ in self._people(rgb, fresh, kept[:followed_now]):
                    body = _body_box(lm)
                    # The body of someone followed is that person, whose pose
                    # had gone awry: the new pose takes over, same number.
                    same = [k for k in range(followed_now) if _same_body(body, _body_box(kept[k][0]))]
                    if same:
                        kept[same[0]] = (lm, p, roi, LandmarkFilter(lm, now), kept[same[0]][4])
                    else:
                        kept.append((lm, p, roi, LandmarkFilter(lm, now), self._found_again(body, missing)))
        self._tracked = [_Followed(p[2], p[3] or LandmarkFilter(p[0], now), _body_box(p[0]), now, p[4])
                         for p in kept]
        for f in missing:
            f.missing = True
        self._tracked += missing
        return kept

    def _found_again(self, body, missing: list[_Followed]) -> int:
        """The number of a person the detector just found: that of the person
        missing in whose region they stand (found again, no longer missing),
        else a new one. (The region, not the last pose: a person cut by the
        frame's edge may have been lost on a pose gone awry.)"""
        cx, cy = 0.5 * (body[0] + body[2]), 0.5 * (body[1] + body[3])
        best, distance = None, math.inf
        for k, f in enumerate(missing):
            x0, y0, x1, y1 = f.roi.box()
            d = math.hypot(cx - f.roi.cx, cy - f.roi.cy)
            if x0 <= cx <= x1 and y0 <= cy <= y1 and d < distance:
                best, distance = k, d
        if best is not None:
            return missing.pop(best).number
        self._followed_count += 1
        return self._followed_count

    @staticmethod
    def _follow(landmarks, presence, smoother: LandmarkFilter | None, now: float, size: float):
        """A tracked person's (smoothed) landmarks and the region they give."""
        smoothed = landmarks if smoother is None else smoother(landmarks, now, size)
        a, b = ALIGNMENT_LANDMARKS
        return smoothed, presence, Roi.from_alignment(smoothed[a, :2], smoothed[b, :2]), smoother

    def _collect_pending(self, wait: bool) -> np.ndarray | None:
        pending = self._pending
        if pending is None or not (wait or pending.done()):
            return None
        self._pending = None
        return pending.result()

    def _pose_box(self, landmarks: np.ndarray, shape) -> tuple[float, float, float, float]:
        seen = self._seen(landmarks, shape)
        pts = landmarks[:33][seen[:33], :2] if seen[:33].any() else landmarks[:33, :2]
        (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
        return float(x0), float(y0), float(x1), float(y1)

    def _unique(self, poses, shape, *, ordered: bool = False):
        """Drop poses of a person already found (keypoint boxes overlapping):
        of two, the more present stays (``ordered``: the earlier)."""
        if len(poses) <= 1:
            return poses
        if not ordered:
            poses = sorted(poses, key=lambda p: -p[1])
        boxes = np.array([self._pose_box(p[0], shape) for p in poses])
        iou = box_iou(boxes, boxes)
        inside = box_inside(boxes, boxes)
        points = np.stack([p[0][:33] for p in poses])
        seen = np.stack([self._seen(p[0][:33], shape) for p in poses])
        size = np.maximum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])

        def same(i, k):
            if iou[i, k] > DUPLICATE_IOU or inside[k, i] > DUPLICATE_INSIDE or inside[i, k] > DUPLICATE_INSIDE:
                return True
            # Or several of the same landmarks in the same places: one body seen twice.
            both = seen[i] & seen[k]
            close = np.linalg.norm(points[i, :, :2] - points[k, :, :2], axis=1) < \
                DUPLICATE_LANDMARK_DISTANCE * min(size[i], size[k])
            return int((both & close).sum()) >= DUPLICATE_LANDMARKS

        keep: list[int] = []
        for i in range(len(poses)):
            if not any(same(i, k) for k in keep):
                keep.append(i)
        return [poses[i] for i in keep]

    def _seen(self, landmarks: np.ndarray, shape) -> np.ndarray:
        h, w = shape[:2]
        return ((landmarks[:, 2] >= self.min_visibility) & (landmarks[:, 0] >= 0) & (landmarks[:, 0] <= w)
                & (landmarks[:, 1] >= 0) & (landmarks[:, 1] <= h))

    def _detections(self, poses, frame: Frame, factor: float) -> list[PersonDetection]:
        out = []
        h, w = frame.image.shape[:2]
        for landmarks, presence, *rest in poses:
            seen = self._seen(landmarks, (h / factor, w / factor))
            coco = landmarks[BLAZEPOSE_TO_COCO].copy()
            coco[:, :2] *= factor
            coco[~seen[BLAZEPOSE_TO_COCO]] = (np.nan, np.nan, 0.0)
            coco[:, 2] = coco[:, 2].clip(0.0, 1.0)
            x0, y0, x1, y1 = (v * factor for v in self._pose_box(landmarks, (h / factor, w / factor)))
            mx, my = (x1 - x0) * self.box_margin, (y1 - y0) * self.box_margin
            box = (float(max(0.0, x0 - mx)), float(max(0.0, y0 - my)),
                   float(min(w, x1 + mx)), float(min(h, y1 + my)))
            score = float(np.clip(landmarks[BLAZEPOSE_TO_COCO, 2].mean(), 0.0, 1.0))
            out.append(PersonDetection(box=box, score=score, keypoints=coco, timestamp=frame.timestamp,
                                       image_size=(w, h),
                                       extras={"backend": self.name, "presence": float(presence),
                                               **({"followed": rest[2]} if len(rest) > 2 else {})}))
        return out
