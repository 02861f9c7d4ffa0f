"""Drawing what the robot saw and decided onto frames, and writing them out.

- :func:`draw_skeleton` — COCO-17 keypoints and limbs.
- :func:`draw_person` — a detection's box, skeleton and the pose filter's
  verdict (kept, or rejected with the first rule that failed).
- :func:`draw_drp` — the diver-relative position estimate.
- :func:`draw_mission_overlay` — the mission's current state and identity;
  the mission runtime calls it on its camera frames.
- :class:`FrameAnnotator` — all of the above for one frame's detections,
  running the pose filter and (optionally) a DRP estimator.
- :class:`AnnotatedWriter` — a video file or a folder of PNGs. ``.mp4``,
  ``.mov``, ``.m4v`` and ``.mkv`` are H.264 (yuv420p, PyAV's libx264), which
  browsers and Foxglove play; ``.avi`` is MJPG.

Line widths, markers and text scale with the frame's size (:func:`_scale`:
1 at 720 lines). The person's left limbs are drawn in one colour and the
right ones in another, over the verdict's colour for the rest.
Colours are BGR. Every function draws in place and returns the image.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .errors import InputError
from .keypoints import COCO_KEYPOINTS, ID_INDICES, SKELETON
from .pose.base import Frame, PersonDetection

KEPT_COLOR = (60, 200, 60)
REJECTED_COLOR = (40, 40, 230)
BOX_ONLY_COLOR = (170, 170, 170)
DRP_COLOR = (0, 215, 255)
TEXT_COLOR = (255, 255, 255)
PANEL_COLOR = (30, 30, 30)

LEFT_COLOR = (255, 160, 40)    # the person's left limbs: blue
RIGHT_COLOR = (40, 160, 255)   # the person's right limbs: orange

#: File suffixes written as video (others are folders of PNG frames): H.264
#: through PyAV, or MJPG (OpenCV) for .avi.
VIDEO_SUFFIXES = {".mp4": "h264", ".mov": "h264", ".m4v": "h264", ".mkv": "h264", ".avi": "MJPG"}
#: The H.264 encoder's constant rate factor (libx264: 18 is visually lossless, 23 its default).
H264_CRF = 20

_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class PoseVerdict:
    """What the pose filter said about one pose.

    Attributes:
        kept: the pose passed every rule.
        failed_rule: the first rule (in the filter's order) it failed, or None.
    """

    kept: bool
    failed_rule: str | None = None
    missing: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        if self.kept:
            return "kept"
        if self.missing:
            return f"rejected: {self.failed_rule} ({', '.join(self.missing)})"
        return f"rejected: {self.failed_rule}"


def filter_verdicts(detections: Sequence[PersonDetection], pose_filter) -> list[PoseVerdict | None]:
    """The filter's verdict on each detection (None for box-only detections).

    Args:
        detections: one frame's detections.
        pose_filter: a :class:`perception.filtering.PoseFilter` (anything with
            ``evaluate(kps)`` returning ``rules`` and a ``passed`` (N, R) array).
    """
    with_pose = [i for i, d in enumerate(detections) if d.keypoints is not None]
    verdicts: list[PoseVerdict | None] = [None] * len(detections)
    if not with_pose:
        return verdicts
    stacked = np.stack([detections[i].keypoints for i in with_pose])
    report = pose_filter.evaluate(stacked)
    failed = ~np.asarray(report.passed, dtype=bool)
    first = failed.argmax(axis=1)
    absent = ~(np.isfinite(stacked[:, ID_INDICES, :2]).all(axis=2) & (stacked[:, ID_INDICES, 2] > 0))
    for row, i in enumerate(with_pose):
        kept = not failed[row].any()
        rule = None if kept else report.rules[int(first[row])]
        missing = tuple(COCO_KEYPOINTS[ID_INDICES[k]] for k in np.flatnonzero(absent[row])) \
            if rule == "missing_keypoint" else ()
        verdicts[i] = PoseVerdict(kept, rule, missing)
    return verdicts


def _scale(image: np.ndarray) -> float:
    """Font/line scale for the image size (1 at 720 lines)."""
    return max(0.5, min(image.shape[0], image.shape[1] * 9 / 16) / 720.0)


def _text(image: np.ndarray, text: str, origin: tuple[int, int], *, color=TEXT_COLOR,
          background=PANEL_COLOR, scale: float | None = None) -> int:
    """Text with a filled background box at ``origin`` (top-left); returns the line height."""
    s = _scale(image) if scale is None else scale
    font_scale, thickness = 0.6 * s, max(1, round(1.5 * s))
    (w, h), baseline = cv2.getTextSize(text, _FONT, font_scale, thickness)
    x, y = int(origin[0]), int(origin[1])
    pad = max(2, round(4 * s))
    height, width = image.shape[:2]
    x = min(max(0, x), max(0, width - w - 2 * pad))
    y = min(max(0, y), max(0, height - h - baseline - 2 * pad))
    if background is not None:
        cv2.rectangle(image, (x, y), (x + w + 2 * pad, y + h + baseline + 2 * pad), background, cv2.FILLED)
    cv2.putText(image, text, (x + pad, y + pad + h), _FONT, font_scale, color, thickness, cv2.LINE_AA)
    return h + baseline + 2 * pad


def _side(a: int, b: int) -> str | None:
    """``left``/``right`` for a limb of one side of the body, None across it."""
    names = COCO_KEYPOINTS[a], COCO_KEYPOINTS[b]
    for side in ("left", "right"):
        if all(n.startswith(side) for n in names) and not any(n.endswith(("eye", "ear")) for n in names):
            return side
    return None


def draw_skeleton(image: np.ndarray, keypoints: np.ndarray, color=KEPT_COLOR, *,
                  min_score: float = 0.0, thickness: int | None = None, sides: bool = True) -> np.ndarray:
    """Limbs and joints of one ``(17, 3)`` pose; missing keypoints are skipped.

    With ``sides`` the person's left arm and leg are drawn in
    :data:`LEFT_COLOR`, the right ones in :data:`RIGHT_COLOR`, the rest
    (shoulders, hips, face, the joints' rims) in ``color``.
    """
    kps = np.asarray(keypoints, dtype=float)
    seen = np.isfinite(kps[:, 0]) & np.isfinite(kps[:, 1]) & (kps[:, 2] > min_score)
    t = thickness or max(2, round(3 * _scale(image)))
    pts = np.where(seen[:, None], kps[:, :2], 0).round().astype(int)
    limb_colors = {"left": LEFT_COLOR, "right": RIGHT_COLOR, None: color}
    for a, b in SKELETON:
        if seen[a] and seen[b]:
            side = _side(a, b) if sides else None
            cv2.line(image, tuple(pts[a]), tuple(pts[b]), limb_colors[side], t, cv2.LINE_AA)
    radius = t + max(1, t // 2)
    for k in np.flatnonzero(seen):
        cv2.circle(image, tuple(pts[k]), radius, color, cv2.FILLED, cv2.LINE_AA)
        cv2.circle(image, tuple(pts[k]), radius, (0, 0, 0), max(1, t // 3), cv2.LINE_AA)
    return image


#: Written for a tracked person the mission has not identified yet.
UNDECIDED = "?"


def person_label(detection: PersonDetection, verdict: PoseVerdict | None = None,
                 identity: str | None = None) -> str:
    """The text drawn beside a person: track number, identity, then the
    verdict (``#2 diver_a: kept``, ``#1 ?: rejected: missing keypoint
    (left_ankle)``) or, without a verdict, the score or ``box only``."""
    text = verdict.label if verdict is not None else (
        "box only" if detection.keypoints is None else f"score {detection.score:.2f}")
    who = " ".join(part for part in (f"#{detection.track}" if detection.track is not None else None,
                                     identity) if part)
    return f"{who}: {text}" if who else text


def track_identities(decisions) -> dict[int, str]:
    """Each track's identity from a mission's identification decisions
    (:class:`mission.context.IdentityDecision`: ``track`` and ``label``),
    the latest per track: the diver's name, or ``"unknown"`` when the
    identification named nobody known. Decisions without a track number are
    left out."""
    out: dict[int, str] = {}
    for decision in decisions:
        track = getattr(decision, "track", None)
        try:
            number = int(track)
        except (TypeError, ValueError):
            continue
        out[number] = decision.label if decision.label is not None else "unknown"
    return out


def draw_person(image: np.ndarray, detection: PersonDetection, verdict: PoseVerdict | None = None,
                *, label: str | None = None, identity: str | None = None) -> np.ndarray:
    """Box, skeleton and verdict of one detection.

    Green: kept by the filter; red: rejected (the first failed rule is
    written, and for a missing keypoint which ones); gray: no verdict (box
    only, or no filter run). The label (:func:`person_label`) starts with
    the track number and the identity when known (``#2 diver_a: kept``).
    """
    if verdict is None:
        color = BOX_ONLY_COLOR
    else:
        color = KEPT_COLOR if verdict.kept else REJECTED_COLOR
    x0, y0, x1, y1 = (int(round(v)) for v in detection.box)
    cv2.rectangle(image, (x0, y0), (x1, y1), color, max(1, round(2 * _scale(image))))
    if detection.keypoints is not None:
        draw_skeleton(image, detection.keypoints, color)
    text = label if label is not None else person_label(detection, verdict, identity)
    _text(image, text, (x0, y0), color=TEXT_COLOR, background=color)
    return image


def draw_drp(image: np.ndarray, drp) -> np.ndarray:
    """The DRP estimate: a marker on the tracked person and a line of figures.

    Args:
        drp: a :class:`perception.drp.DRP`, or None ("no diver").
    """
    height = image.shape[0]
    s = _scale(image)
    if drp is None:
        _text(image, "DRP: no diver", (8, height), color=DRP_COLOR)
        return image
    if drp.detection is not None:
        x0, y0, x1, y1 = drp.detection.box
        centre = (int(round((x0 + x1) / 2)), int(round((y0 + y1) / 2)))
        cv2.drawMarker(image, centre, DRP_COLOR, cv2.MARKER_CROSS, int(24 * s), max(1, round(2 * s)))
    text = (f"DRP {drp.distance:.2f} m  bearing {np.degrees(drp.bearing):+.1f} deg  "
            f"elevation {np.degrees(drp.elevation):+.1f} deg  ({drp.source}, track {drp.track}, "
            f"age {drp.age:.2f} s)")
    _text(image, text, (8, height), color=DRP_COLOR)
    return image


def draw_mission_overlay(image: np.ndarray, state: str | None, identity: str | None,
                         confidence: float | None = None) -> np.ndarray:
    """The mission's current state and identity decision, top-left.

    Args:
        image: BGR frame, drawn on in place.
        state: the state machine's current state name (e.g. ``"APPROACH"``).
        identity: the identified diver, or None while undecided / unknown.
        confidence: the identification's confidence in [0, 1], if any.
    """
    y = 8
    y += _text(image, f"state: {state if state is not None else '-'}", (8, y))
    who = identity if identity is not None else "-"
    if confidence is not None and np.isfinite(confidence):
        who = f"{who} ({confidence:.2f})"
    _text(image, f"identity: {who}", (8, y + 2))
    return image


class FrameAnnotator:
    """Draws one frame's detections with the filter's verdicts and the DRP.

    Args:
        pose_filter: the pose filter to judge poses with (default:
            :class:`perception.filtering.PoseFilter` with the paper's params);
            False to draw without verdicts.
        drp_estimator: a :class:`perception.drp.DRPEstimator` updated with
            every frame (None: no DRP drawn, unless ``horizontal_fov_deg``).
        horizontal_fov_deg: without an estimator, build one for a pinhole
            camera of this horizontal field of view and the frames' size
            (rebuilt when the size changes, e.g. in a mixed image folder).
    """

    def __init__(self, pose_filter=None, drp_estimator=None, *, horizontal_fov_deg: float | None = None):
        if pose_filter is None:
            from .filtering import PoseFilter
            pose_filter = PoseFilter()
        self.pose_filter = pose_filter or None
        self.drp_estimator = drp_estimator
        self.horizontal_fov_deg = horizontal_fov_deg
        self._drp_size: tuple[int, int] | None = None
        self.last_verdicts: list[PoseVerdict | None] = []
        self.last_labels: list[str] = []
        """The text written beside each person of the last frame (:func:`person_label`)."""
        self.last_drp = None

    def _estimator_for(self, frame: Frame):
        if self.horizontal_fov_deg is not None and (frame.width, frame.height) != self._drp_size:
            from .camera import PinholeCamera
            from .drp import DRPEstimator

            self._drp_size = (frame.width, frame.height)
            camera = PinholeCamera.from_fov(frame.width, frame.height, self.horizontal_fov_deg)
            self.drp_estimator = DRPEstimator.from_camera(camera)
        return self.drp_estimator

    def annotate(self, frame: Frame, detections: Sequence[PersonDetection], *,
                 verdicts: Sequence[PoseVerdict | None] | None = None, mission: tuple | None = None,
                 identities: dict[int, str] | None = None, out: np.ndarray | None = None) -> np.ndarray:
        """A copy of ``frame.image`` with everything drawn.

        Args:
            frame: the frame (must carry pixels).
            detections: its detections.
            verdicts: precomputed filter verdicts (else the filter is run).
            mission: optional ``(state, identity, confidence)`` to overlay.
            identities: optional identity by track number, written beside
                each tracked person's number (a tracked person without one
                is :data:`UNDECIDED`; None: no identities written).
            out: optional buffer for the result (same shape as the image).
        """
        if frame.image is None:
            raise ValueError("cannot annotate a frame without pixels")
        if out is None or out.shape != frame.image.shape:
            out = frame.image.copy()
        else:
            np.copyto(out, frame.image)
        if verdicts is None:
            verdicts = (filter_verdicts(detections, self.pose_filter) if self.pose_filter is not None
                        else [None] * len(detections))
        self.last_verdicts = list(verdicts)
        self.last_labels = []
        for detection, verdict in zip(detections, verdicts):
            identity = None
            if identities is not None and detection.track is not None:
                identity = identities.get(detection.track, UNDECIDED)
            draw_person(out, detection, verdict, identity=identity)
            self.last_labels.append(person_label(detection, verdict, identity))
        estimator = self._estimator_for(frame)
        if estimator is not None:
            self.last_drp = estimator.update(list(detections), frame.timestamp)
            draw_drp(out, self.last_drp)
        if mission is not None:
            draw_mission_overlay(out, *mission)
        _text(out, f"frame {frame.index}  t={frame.timestamp:.2f} s", (out.shape[1], 8), scale=_scale(out) * 0.8)
        return out


class AnnotatedWriter:
    """Writes annotated frames to a video file or a folder of PNG frames.

    ``out`` ending in ``.mp4``, ``.mov``, ``.m4v`` or ``.mkv`` is an H.264
    video (yuv420p, PyAV's libx264 — what browsers and Foxglove play),
    ``.avi`` an MJPG one (OpenCV); anything else is a folder that receives
    ``frame_000000.png`` … named by frame index. A video takes its size from
    the first frame (H.264 needs even sides: an odd one is cut by a pixel);
    later frames of another size are resized.

    Args:
        out: the video file or folder.
        fps: the video's frame rate.

    Raises:
        InputError: the path is an existing file but not a video name, or the
            video cannot be created (PyAV missing for H.264).
    """

    def __init__(self, out: str | os.PathLike, fps: float = 30.0):
        self.path = Path(out)
        self.fps = float(fps) if fps and math.isfinite(fps) and fps > 0 else 30.0
        suffix = self.path.suffix.lower()
        self.is_video = suffix in VIDEO_SUFFIXES
        self.codec = VIDEO_SUFFIXES.get(suffix)
        self.written = 0
        self._writer = None
        self._container = None
        self._stream = None
        self._size: tuple[int, int] | None = None
        if self.is_video:
            if self.path.is_dir():
                raise InputError("is a folder (expected a video file name to write)", str(self.path))
            if self.codec == "h264":
                try:
                    import av  # noqa: F401
                except ImportError:
                    raise InputError("writing H.264 video needs PyAV (pip install 'diverid[pose]'); or write "
                                     ".avi (MJPG) or a folder of PNG frames", str(self.path)) from None
        else:
            if self.path.exists() and not self.path.is_dir():
                raise InputError("is an existing file but not a video name (expected a folder for PNG frames "
                                 f"or a name ending in {', '.join(VIDEO_SUFFIXES)})", str(self.path))
            if suffix and not self.path.is_dir():  # "out.mpg": a typo'd video, not a folder to create
                raise InputError(f"has the unknown extension {self.path.suffix!r} (expected a video ending in "
                                 f"{', '.join(VIDEO_SUFFIXES)}, or a folder name without an extension for PNG "
                                 "frames)", str(self.path))
        try:
            (self.path.parent if self.is_video else self.path).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot be created ({exc.strerror or exc}; expected a writable place for the "
                             f"{'video' if self.is_video else 'PNG frames'})", str(self.path)) from None

    def _open(self, image: np.ndarray) -> None:
        h, w = image.shape[:2]
        if self.codec == "h264":
            import av
            from fractions import Fraction

            self._size = (w - w % 2, h - h % 2)
            # mp4/mov: moov atom first ("faststart"), so a browser plays before the whole file is loaded.
            options = {"movflags": "+faststart"} if self.path.suffix.lower() in (".mp4", ".mov", ".m4v") else {}
            try:
                self._container = av.open(str(self.path), mode="w", options=options)
                self._stream = self._container.add_stream("libx264", rate=Fraction(self.fps).limit_denominator(1001))
            except (OSError, ValueError, av.FFmpegError) as exc:
                raise InputError(f"cannot create the video ({exc})", str(self.path)) from None
            self._stream.width, self._stream.height = self._size
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": str(H264_CRF), "preset": "veryfast"}
            return
        self._size = (w, h)
        fourcc = cv2.VideoWriter_fourcc(*self.codec)
        self._writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, self._size)
        if not self._writer.isOpened():
            raise InputError("cannot create the video (OpenCV has no writer for it; try .mp4 or "
                             ".avi, or a folder for PNG frames)", str(self.path))

    def write(self, image: np.ndarray, index: int | None = None) -> None:
        """Append one BGR frame (``index`` names the PNG; default: a counter)."""
        if self.is_video:
            if self._size is None:
                self._open(image)
            if (image.shape[1], image.shape[0]) != self._size:
                if image.shape[1] - self._size[0] in (0, 1) and image.shape[0] - self._size[1] in (0, 1):
                    image = image[:self._size[1], :self._size[0]]
                else:
                    image = cv2.resize(image, self._size, interpolation=cv2.INTER_AREA)
            if self._stream is not None:
                import av

                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="bgr24")
                for packet in self._stream.encode(frame):
                    self._container.mux(packet)
            else:
                self._writer.write(image)
        else:
            number = self.written if index is None else index
            cv2.imwrite(str(self.path / f"frame_{number:06d}.png"), image)
        self.written += 1

    def close(self) -> None:
        if self._stream is not None:
            for packet in self._stream.encode(None):  # flush the encoder's delayed frames
                self._container.mux(packet)
            self._container.close()
            self._stream = self._container = None
        if self._writer is not None:
            self._writer.release()
            self._writer = None

    def __enter__(self) -> "AnnotatedWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
