"""Underwater colour correction in front of every image pose backend.

Water absorbs red light first, then green, and scatters ambient light into a
blue-green haze. Pose networks trained on land photos can then miss a person
entirely; balancing the colours brings them back (a gray-world white balance
alone restores all 10 identification keypoints on a test photo where an
uncorrected cast hides the person).

The correction is a per-channel look-up table (cheap: one ``cv2.LUT`` pass
over an already downscaled image) plus, optionally, CLAHE on the lightness
channel of LAB for contrast lost to haze. :func:`underwater_cast` makes the
synthetic cast the tests and the benchmark measure the correction on.

Correcting a frame that has no cast costs detections (a gray-world balance
of a warm indoor photo turns it blue), so by default (``mode="auto"``) the
frame is corrected only when it has a cast: when :func:`channel_imbalance`,
the largest channel mean over the smallest, reaches
:data:`CAST_THRESHOLD`. Measured (tests/perception/test_pose_color.py):
bus.jpg 1.02, zidane.jpg (warm indoor light) 1.35, brightness changes the
same; their blue-green water casts 1.8 (mild: red 0.5) to 9.6 (red 0.05).
``mode="on"`` corrects every frame, ``"off"`` none.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

#: Balancing methods :class:`ColorCorrection` knows.
METHODS = ("equalize", "gray_world", "stretch", "none")

#: When to correct: ``auto`` (only frames with a cast), ``on`` (always), ``off``.
MODES = ("auto", "on", "off")

#: ``equalize`` limits each level's share of the histogram to this many
#: times a flat histogram's (see :meth:`ColorCorrection._equalized`).
#: Measured: 16-32 find everyone of bus.jpg and zidane.jpg under the test
#: cast at 0.5x/1x/1.5x and of frames of people on a plain water-coloured
#: background; 8 and 12 lose zidane's left man, no limit loses people on the
#: plain background.
EQUALIZE_CLIP = 24.0

#: ``auto`` corrects a frame whose largest channel mean is at least this many
#: times its smallest (see the module docstring for the measured values).
CAST_THRESHOLD = 1.6


def channel_imbalance(image: np.ndarray, stride: int = 4) -> float:
    """Largest over smallest channel mean of a BGR uint8 image (1 = gray on
    average; water's red loss makes it large), on every ``stride``-th pixel."""
    means = image[::stride, ::stride].reshape(-1, 3).mean(axis=0, dtype=np.float64)
    return float(means.max() / max(means.min(), 1.0))


@dataclass(frozen=True)
class ColorCorrection:
    """A white balance, optionally followed by CLAHE, for BGR uint8 images.

    Attributes:
        mode: ``"auto"`` corrects only frames with a colour cast
            (:func:`channel_imbalance` at least ``cast_threshold``), ``"on"``
            every frame. (``"off"`` is no :class:`ColorCorrection` at all:
            see :func:`resolve_color_correction`.)
        cast_threshold: the imbalance from which ``auto`` corrects.
        method: how the frame the landmark network reads is balanced:
            ``"gray_world"`` scales each channel so that its mean equals
            the mean over channels (the scene is assumed gray on average);
            ``"stretch"`` maps each channel's ``[low, high]`` percentiles onto
            0–255, which removes an additive haze as well as the cast;
            ``"none"`` leaves colours alone (useful with ``clahe`` only);
            ``"equalize"`` equalises each channel's histogram.
        detector_method: how the copy the person detector sees is balanced
            (one of the same methods). ``"equalize"`` by default: besides
            balancing the channels it spreads the range that haze and
            absorption squeezed, and the detector looks for a body's outline
            — a dark diver against dark water. (bus.jpg under the simulated
            cast: the man in a dark coat at the right edge is found with it
            and missed with gray world; but the landmark network, reading
            limbs, invents a leg for zidane.jpg's bent man on an equalised
            frame and not on a gray-world one — hence two methods.)
        max_gain: largest factor gray world or stretch may amplify a channel by. Red can be
            almost gone at depth; unbounded gains would turn sensor noise
            into the image.
        stretch_percentiles: the ``(low, high)`` percentiles of ``stretch``.
        clahe: also equalise contrast with CLAHE on L of LAB.
        clahe_clip_limit: CLAHE's contrast limit (OpenCV's ``clipLimit``).
        clahe_tiles: CLAHE's tile grid is ``clahe_tiles x clahe_tiles``.
        statistics_stride: channel statistics are taken on every n-th pixel
            of every n-th row; the image is smooth enough for that to change
            nothing and it keeps the cost per frame small.
    """

    mode: str = "auto"
    cast_threshold: float = CAST_THRESHOLD
    method: str = "gray_world"
    detector_method: str = "equalize"
    equalize_clip: float = EQUALIZE_CLIP
    max_gain: float = 4.0
    stretch_percentiles: tuple[float, float] = (1.0, 99.0)
    clahe: bool = False
    clahe_clip_limit: float = 2.0
    clahe_tiles: int = 8
    statistics_stride: int = 4

    def __post_init__(self):
        if self.mode not in ("auto", "on"):
            raise ValueError(f"unknown colour-correction mode {self.mode!r}; expected 'auto' or 'on' "
                             "('off' is no correction)")
        if not self.cast_threshold >= 1.0:
            raise ValueError(f"cast_threshold must be >= 1, got {self.cast_threshold}")
        for method in (self.method, self.detector_method):
            if method not in METHODS:
                raise ValueError(f"unknown colour-correction method {method!r}; expected one of {METHODS}")
        if self.max_gain < 1.0:
            raise ValueError(f"max_gain must be >= 1, got {self.max_gain}")
        low, high = self.stretch_percentiles
        if not 0.0 <= low < high <= 100.0:
            raise ValueError(f"stretch_percentiles must satisfy 0 <= low < high <= 100, got {self.stretch_percentiles}")
        if self.clahe_tiles < 1 or self.statistics_stride < 1:
            raise ValueError("clahe_tiles and statistics_stride must be >= 1")

    def needed(self, image: np.ndarray) -> bool:
        """Whether this image gets corrected (always in ``on`` mode)."""
        return self.mode == "on" or channel_imbalance(image, self.statistics_stride) >= self.cast_threshold

    def lookup_table(self, image: np.ndarray) -> np.ndarray | None:
        """The ``(256, 1, 3)`` uint8 per-channel table the balance applies, or
        None (method ``none``, or no cast in ``auto`` mode)."""
        if self.method == "none" or not self.needed(image):
            return None
        return self._table(image)

    def _table(self, image: np.ndarray, method: str | None = None) -> np.ndarray | None:
        method = method or self.method
        if method == "none":
            return None
        s = self.statistics_stride
        sample = image[::s, ::s].reshape(-1, 3)
        levels = np.arange(256, dtype=np.float32)[:, None]
        if method == "equalize":
            table = self._equalized(sample)
        elif method == "gray_world":
            means = sample.mean(axis=0, dtype=np.float64)
            gains = means.mean() / np.maximum(means, 1e-3)
            gains = np.clip(gains, 1.0 / self.max_gain, self.max_gain)
            table = levels * gains[None, :].astype(np.float32)
        else:
            low, high = np.percentile(sample, self.stretch_percentiles, axis=0)
            span = np.maximum(high - low, 255.0 / self.max_gain)
            table = (levels - low[None, :]) * (255.0 / span[None, :])
        return np.clip(table + 0.5, 0, 255).astype(np.uint8).reshape(256, 1, 3)

    def _equalized(self, sample: np.ndarray) -> np.ndarray:
        """``(256, 3)`` float tables: each channel's cumulative histogram,
        each level's count clipped to ``equalize_clip`` times a flat
        histogram's and the excess spread over all levels (CLAHE's limit,
        over the whole frame): the table's slope, the gain, stays below
        ``equalize_clip``, so a frame mostly of one colour — open water, a
        plain wall — does not have its few other tones stretched apart."""
        counts = np.stack([np.bincount(sample[:, c], minlength=256) for c in range(3)], axis=1).astype(np.float64)
        darkest = np.argmax(counts > 0, axis=0)       # the darkest level present maps to 0
        limit = self.equalize_clip * counts.sum(axis=0) / 256.0
        excess = np.clip(counts - limit, 0.0, None).sum(axis=0)
        counts = np.minimum(counts, limit) + excess / 256.0
        cdf = np.cumsum(counts, axis=0)
        low = cdf[darkest, np.arange(3)]
        return ((cdf - low) / np.maximum(cdf[-1] - low, 1e-9) * 255.0).clip(0.0, 255.0).astype(np.float32)

    def apply(self, image: np.ndarray, out: np.ndarray | None = None, *,
              for_detector: bool = False, cast: bool | None = None) -> np.ndarray:
        """Correct a BGR uint8 ``(H, W, 3)`` image.

        Args:
            image: the input; not modified unless it is also ``out``.
            out: optional preallocated result buffer of the same shape (lets a
                video loop avoid an allocation per frame).
            for_detector: balance with ``detector_method`` instead of ``method``.
            cast: whether the image has a cast, when the caller has measured
                it already (:meth:`needed`); None: measured here.
        """
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"expected a BGR uint8 (H, W, 3) image, got {image.dtype} {image.shape}")
        if not (self.needed(image) if cast is None else cast):
            if out is None:
                return image.copy()
            if out is not image:
                np.copyto(out, image)
            return out
        table = self._table(image, self.detector_method if for_detector else None)
        if table is None:
            if out is None:
                out = image.copy()
            elif out is not image:
                np.copyto(out, image)
        else:
            out = cv2.LUT(image, table, dst=out)
        if self.clahe:
            out = _clahe_lightness(out, self.clahe_clip_limit, self.clahe_tiles, out)
        return out

    __call__ = apply


def _clahe_lightness(image: np.ndarray, clip_limit: float, tiles: int, out: np.ndarray) -> np.ndarray:
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB)
    clahe = cv2.createCLAHE(clipLimit=clip_limit, tileGridSize=(tiles, tiles))
    lab[..., 0] = clahe.apply(np.ascontiguousarray(lab[..., 0]))
    return cv2.cvtColor(lab, cv2.COLOR_LAB2BGR, dst=out)


def resolve_color_correction(value) -> ColorCorrection | None:
    """Normalise a backend's ``color_correction`` option.

    ``"auto"`` → the default :class:`ColorCorrection` (frames with a cast),
    ``"on"``/``True`` → every frame, ``"off"``/``False``/``None`` → no
    correction, a :class:`ColorCorrection` as given, a dict →
    ``ColorCorrection(**value)`` (from a YAML config).
    """
    if value == "auto":
        return ColorCorrection()
    if value is True or value == "on":
        return ColorCorrection(mode="on")
    if value is False or value is None or value == "off":
        return None
    if isinstance(value, ColorCorrection):
        return value
    if isinstance(value, dict):
        return ColorCorrection(**value)
    raise TypeError(f"color_correction must be 'auto', 'on', 'off', a bool, a dict or a ColorCorrection, "
                    f"got {value!r}")


def underwater_cast(image: np.ndarray, *, red: float = 0.15, green: float = 0.65, blue: float = 0.9,
                    haze: float = 0.25, haze_bgr: tuple[float, float, float] = (170.0, 130.0, 20.0)) -> np.ndarray:
    """A synthetic blue-green underwater look, for tests and benchmarks.

    Each channel is attenuated (red most), then a blue-green veiling light is
    mixed in: ``out = (1 - haze) * gain * image + haze * haze_bgr``.

    Args:
        image: BGR uint8 image.
        red, green, blue: transmission of each channel in [0, 1].
        haze: weight of the veiling light in [0, 1].
        haze_bgr: colour of the veiling light, BGR.
    """
    gains = np.array([blue, green, red], dtype=np.float32) * (1.0 - haze)
    offset = np.asarray(haze_bgr, dtype=np.float32) * haze
    levels = np.arange(256, dtype=np.float32)[:, None]
    table = np.clip(levels * gains[None, :] + offset[None, :] + 0.5, 0, 255).astype(np.uint8)
    return cv2.LUT(image, table.reshape(256, 1, 3))
