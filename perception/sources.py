"""Frame sources: video files, image folders and camera devices, through OpenCV.

They live in perception (not drivers) because both read frames: ``diverid
extract`` and ``annotate`` here, the mission runtime through
:mod:`drivers.camera`, which re-exports them (drivers may use perception,
never the reverse).

Every source yields :class:`perception.pose.base.Frame` objects (BGR uint8
pixels, a timestamp in seconds and the frame's index in its source) and
counts what it read and what it had to skip. A broken or unreadable frame is
skipped and counted — never an exception; only a source that cannot be
opened at all raises :class:`~perception.errors.InputError`.

Timestamps:

- video file: the container's presentation time of each frame (falling back
  to ``index / fps`` when the container gives none), from 0;
- image folder: ``index / fps`` with a nominal ``fps`` (default 30), files in
  natural order (``img2`` before ``img10``);
- camera device: the injected clock's ``now()`` when the frame arrived.

The mission runtime takes a source by config through :func:`open_source`::

    camera: {type: video, path: dive3.mp4, underwater: true}
    camera: {type: folder, path: frames/, fps: 15}
    camera: {type: camera, device: 0, width: 1280, height: 720}

``underwater`` (default True) tells the pose backend to colour-correct.
"""

from __future__ import annotations

import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np

from .errors import InputError
from .pose.base import Frame

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".mpg", ".mpeg", ".webm", ".wmv")
SOURCE_TYPES = ("video", "folder", "camera")

#: A run of this many failed reads ends a video or camera stream.
MAX_CONSECUTIVE_FAILURES = 25

#: Skipped items remembered by name/index for reports (the count is exact).
_MAX_SKIPPED_LISTED = 100


@dataclass
class SourceStats:
    """What a source delivered so far.

    Attributes:
        read: frames delivered.
        skipped: broken or unreadable frames skipped.
        skipped_items: the first skipped frames, by file name or index.
    """

    read: int = 0
    skipped: int = 0
    skipped_items: list[str] = field(default_factory=list)

    def skip(self, item: str, count: int = 1) -> None:
        self.skipped += count
        if len(self.skipped_items) < _MAX_SKIPPED_LISTED:
            self.skipped_items.append(item)


class Clock(Protocol):
    """Anything that tells the time in seconds (the mission's injected clock,
    :class:`drivers.clock.Clock`, is one)."""

    def now(self) -> float: ...


class _MonotonicClock:
    def now(self) -> float:
        return time.monotonic()


class FrameSource(Protocol):
    """Frames in order; ``stats`` counts them; ``close`` releases the device/file."""

    name: str
    underwater: bool
    fps: float
    stats: SourceStats

    def __iter__(self) -> Iterator[Frame]: ...

    def close(self) -> None: ...


def as_bgr(image: np.ndarray | None) -> np.ndarray | None:
    """A decoded image as BGR uint8 ``(H, W, 3)``, or None if it is not one.

    Gray images are expanded, an alpha channel dropped and 16-bit images
    scaled down, so every backend sees the same layout.
    """
    if image is None or not isinstance(image, np.ndarray) or image.size == 0:
        return None
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        return None
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        return None
    if image.shape[2] == 3:
        return image
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if image.shape[2] == 1:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    return None


def _natural_key(name: str) -> list:
    # re.split with a group alternates text and digit runs, so keys compare safely.
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", name)]


class ImageFolderSource:
    """The images of a folder, in natural file-name order.

    Args:
        path: the folder.
        fps: nominal frame rate for timestamps (``index / fps``).
        underwater: colour-correct these frames (see module docstring).
        recursive: include images in sub-folders (ordered by relative path).
        max_frames: stop after this many delivered frames.

    Raises:
        InputError: the folder does not exist, is a file, or holds no images.
    """

    def __init__(self, path: str | os.PathLike, *, fps: float = 30.0, underwater: bool = True,
                 recursive: bool = False, max_frames: int | None = None):
        self.path = Path(path)
        where = str(self.path)
        if not self.path.exists():
            raise InputError("no such folder (expected a folder of images or a video file)", where)
        if not self.path.is_dir():
            raise InputError("is not a folder (expected a folder of images)", where)
        if not fps > 0:
            raise InputError(f"fps is {fps!r} (expected a positive frame rate)", f"{where} fps")
        pattern = "**/*" if recursive else "*"
        self.files = sorted((p for p in self.path.glob(pattern)
                             if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS),
                            key=lambda p: [_natural_key(part) for part in p.relative_to(self.path).parts])
        if not self.files:
            raise InputError(f"holds no images (expected files ending in {', '.join(IMAGE_EXTENSIONS)})", where)
        self.name = where
        self.fps = float(fps)
        self.underwater = underwater
        self.max_frames = max_frames
        self.stats = SourceStats()

    def __len__(self) -> int:
        return len(self.files)

    def __iter__(self) -> Iterator[Frame]:
        for index, file in enumerate(self.files):
            if self.max_frames is not None and self.stats.read >= self.max_frames:
                return
            image = as_bgr(cv2.imread(str(file), cv2.IMREAD_UNCHANGED))
            if image is None:
                self.stats.skip(file.name)
                continue
            self.stats.read += 1
            yield Frame(timestamp=index / self.fps, width=image.shape[1], height=image.shape[0],
                        image=image, index=index)

    def close(self) -> None:
        """Nothing to release (files are opened one at a time)."""


class _CaptureSource:
    """Shared reading loop of videos and cameras: skip failed reads, end after a run of them."""

    max_consecutive_failures: int
    max_frames: int | None
    stats: SourceStats

    def _read_loop(self, capture, timestamp: Callable[[int], float],
                   known_length: int | None) -> Iterator[Frame]:
        index = 0
        failures = 0
        first_failure = 0
        while self.max_frames is None or self.stats.read < self.max_frames:
            ok, raw = capture.read()
            image = as_bgr(raw) if ok else None
            if image is None:
                if failures == 0:
                    first_failure = index
                failures += 1
                index += 1
                if failures >= self.max_consecutive_failures:
                    break
                continue
            if failures:  # frames were broken, not the end: the stream went on
                self.stats.skip(f"frames {first_failure}-{index - 1}" if failures > 1 else f"frame {first_failure}",
                                failures)
                failures = 0
            self.stats.read += 1
            yield Frame(timestamp=timestamp(index), width=image.shape[1], height=image.shape[0],
                        image=image, index=index)
            index += 1
        if failures and known_length:
            # A failed run at the end is the end of the stream, except for
            # frames the container says exist.
            broken = max(0, min(failures, known_length - first_failure))
            if broken:
                self.stats.skip(f"frames {first_failure}-{first_failure + broken - 1}", broken)


class VideoFileSource(_CaptureSource):
    """Frames of a video file.

    Args:
        path: the file (anything OpenCV's FFmpeg backend reads).
        underwater: colour-correct these frames.
        max_frames: stop after this many delivered frames.
        max_consecutive_failures: a run of this many failed reads is the end.

    Raises:
        InputError: the file does not exist or cannot be opened as a video.
    """

    def __init__(self, path: str | os.PathLike, *, underwater: bool = True, max_frames: int | None = None,
                 max_consecutive_failures: int = MAX_CONSECUTIVE_FAILURES):
        self.path = Path(path)
        where = str(self.path)
        if not self.path.exists():
            raise InputError("no such file (expected a video file or a folder of images)", where)
        if self.path.is_dir():
            raise InputError("is a folder (expected a video file)", where)
        self._capture = cv2.VideoCapture(str(self.path))
        if not self._capture.isOpened():
            self._capture.release()
            raise InputError("cannot open it as a video (expected a video file OpenCV can decode, "
                             f"e.g. {', '.join(VIDEO_EXTENSIONS[:4])})", where)
        fps = self._capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if np.isfinite(fps) and 0 < fps < 1000 else 30.0
        count = self._capture.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(count) if np.isfinite(count) and count > 0 else None
        self.name = where
        self.underwater = underwater
        self.max_frames = max_frames
        self.max_consecutive_failures = max(1, int(max_consecutive_failures))
        self.stats = SourceStats()
        self._started = False

    def __len__(self) -> int:
        """Frames the container announces (0 when unknown)."""
        return self.frame_count or 0

    def _timestamp(self, index: int) -> float:
        msec = self._capture.get(cv2.CAP_PROP_POS_MSEC)
        if index > 0 and not (np.isfinite(msec) and msec > 0):
            return index / self.fps
        return float(msec) / 1000.0 if np.isfinite(msec) else index / self.fps

    def __iter__(self) -> Iterator[Frame]:
        if self._capture is None:
            raise ValueError(f"{self.name}: source is closed")
        if self._started:  # a second pass starts from the beginning
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self.stats = SourceStats()
        self._started = True
        yield from self._read_loop(self._capture, self._timestamp, self.frame_count)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


class CameraDeviceSource(_CaptureSource):
    """Live frames from a camera device.

    Args:
        device: OpenCV device index (0, 1 …) or path/URL (``/dev/video0``).
        clock: stamps each frame with ``clock.now()`` (default: the monotonic wall clock).
        width, height, fps: requested capture mode (the driver may differ).
        underwater: colour-correct these frames.
        max_frames: stop after this many delivered frames.
        max_consecutive_failures: a run of this many failed reads ends the
            stream (camera unplugged); single failures are skipped.
        capture_factory: builds the capture from ``device`` (tests inject
            fakes; default ``cv2.VideoCapture``).

    Raises:
        InputError: the device cannot be opened.
    """

    def __init__(self, device: int | str = 0, *, clock: Clock | None = None, width: int | None = None,
                 height: int | None = None, fps: float | None = None, underwater: bool = True,
                 max_frames: int | None = None, max_consecutive_failures: int = MAX_CONSECUTIVE_FAILURES,
                 capture_factory: Callable[[Any], Any] = cv2.VideoCapture):
        self.device = device
        self.name = f"camera {device}"
        self._capture = capture_factory(device)
        if not self._capture.isOpened():
            self._capture.release()
            raise InputError("cannot open the camera device (expected a connected camera: an index such "
                             "as 0 or a device path such as /dev/video0)", self.name)
        for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, width), (cv2.CAP_PROP_FRAME_HEIGHT, height),
                            (cv2.CAP_PROP_FPS, fps)):
            if value is not None:
                self._capture.set(prop, float(value))
        actual = self._capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(actual) if actual and np.isfinite(actual) and 0 < actual < 1000 else float(fps or 30.0)
        self.clock = clock or _MonotonicClock()
        self.underwater = underwater
        self.max_frames = max_frames
        self.max_consecutive_failures = max(1, int(max_consecutive_failures))
        self.stats = SourceStats()

    def __iter__(self) -> Iterator[Frame]:
        if self._capture is None:
            raise ValueError(f"{self.name}: source is closed")
        yield from self._read_loop(self._capture, lambda index: self.clock.now(), None)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def parse_device(text: str) -> int | str | None:
    """``"camera:0"``/``"cam:1"`` → 0/1, ``/dev/videoN`` → the path, else None."""
    match = re.fullmatch(r"(?:camera|cam|device):(.+)", text.strip())
    if match:
        value = match.group(1)
        return int(value) if value.isdigit() else value
    if text.startswith("/dev/video"):
        return text
    return None


def open_source(spec: str | os.PathLike | int | dict, *, clock: Clock | None = None) -> FrameSource:
    """Open a frame source from a path, a device or a config mapping.

    Args:
        spec: a folder (images), a file (video), an int or ``"camera:N"`` /
            ``/dev/videoN`` (camera), or a mapping ``{type: video|folder|camera,
            path|device: ..., <options of that source>}`` as in a mission YAML.
        clock: for camera timestamps.

    Raises:
        InputError: unknown type or option, missing path, source unopenable.
    """
    if isinstance(spec, dict):
        config = dict(spec)
        where = "camera"
        kind = config.pop("type", None)
        if kind is None:
            kind = "camera" if "device" in config else (
                "folder" if "path" in config and Path(config["path"]).is_dir() else "video")
        if kind not in SOURCE_TYPES:
            raise InputError(f"type is {kind!r} (expected one of {', '.join(SOURCE_TYPES)})", f"{where}.type")
        allowed = {"video": {"path", "underwater", "max_frames", "max_consecutive_failures"},
                   "folder": {"path", "underwater", "fps", "recursive", "max_frames"},
                   "camera": {"device", "width", "height", "fps", "underwater", "max_frames",
                              "max_consecutive_failures"}}[kind]
        unknown = sorted(set(config) - allowed)
        if unknown:
            raise InputError(f"unknown option {unknown[0]!r} for a {kind} source (expected {', '.join(sorted(allowed))})",
                             f"{where}.{unknown[0]}")
        if kind == "camera":
            return CameraDeviceSource(config.pop("device", 0), clock=clock, **config)
        if "path" not in config:
            raise InputError(f"a {kind} source needs a path", f"{where}.path")
        path = config.pop("path")
        return (VideoFileSource if kind == "video" else ImageFolderSource)(path, **config)
    if isinstance(spec, bool):
        raise InputError(f"source is {spec!r} (expected a path, a device index or a mapping)", "camera")
    if isinstance(spec, int):
        return CameraDeviceSource(spec, clock=clock)
    text = os.fspath(spec)
    device = parse_device(text)
    if device is not None:
        return CameraDeviceSource(device, clock=clock)
    path = Path(text)
    if path.is_dir():
        return ImageFolderSource(path)
    if not path.exists():
        raise InputError("no such file or folder (expected a video file, a folder of images or a camera)", text)
    return VideoFileSource(path)
