"""A user's own top-down 2D pose model (ONNX), run with onnxruntime.

Top-down means: find person boxes first, crop each box to the model's input
size with an affine warp, run the model on the batch of crops, decode each
crop's output into keypoints and map them back through the inverse warp.

Output types (chosen from the model's outputs, or by ``output_type``):

- ``heatmap`` — one output ``(N, 17, h, w)`` (HRNet, ViTPose, SimpleBaseline):
  the argmax of each map, refined to sub-pixel precision by fitting a
  parabola to the log-heatmap around the peak in x and y (exact for the
  Gaussian peaks these models are trained to produce), times the stride
  ``input / heatmap`` (heatmap cell ``i`` is input pixel ``i * stride``, the
  mmpose convention). Score = peak value.
- ``simcc`` — two outputs ``(N, 17, Wx)`` and ``(N, 17, Hy)`` (RTMPose): the
  argmax of each vector divided by the split ratio ``Wx / input_width``.
  Score = the smaller of the two peaks.

Scores are clipped to [0, 1]; a keypoint below ``min_score`` is missing.

Person boxes come from a box the caller gives (``box=`` for every frame, or
:meth:`OnnxPoseBackend.detect_in_boxes`), from the SSDLite person detector
(``detector="ssdlite"``, :mod:`perception.pose.person_detector`), or are the
whole frame (``detector="none"``).

A real network for it: ``python -m perception.pose.build_models`` converts
BlazePose's landmark network into ``blazepose_heatmap_coco17.onnx``
(17 COCO heatmaps of 64 x 64; ``mean=(0, 0, 0), std=(255, 255, 255)``).

Install: ``pip install "diverid[pose]"`` (onnxruntime).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..keypoints import NUM_KEYPOINTS
from .base import Frame, PersonDetection
from .color import ColorCorrection, resolve_color_correction

OUTPUT_TYPES = ("auto", "heatmap", "simcc")
DETECTORS = ("ssdlite", "none")

#: ImageNet mean and std in 0–255 pixel units (what mmpose's models expect).
IMAGENET_MEAN = (123.675, 116.28, 103.53)
IMAGENET_STD = (58.395, 57.12, 57.375)


def decode_heatmaps(heatmaps: np.ndarray) -> np.ndarray:
    """Keypoints from heatmaps, in heatmap cells.

    Args:
        heatmaps: ``(N, K, h, w)``.

    Returns:
        ``(N, K, 3)``: x, y (sub-pixel, in heatmap cells) and the peak value.
    """
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n, k, h * w)
    index = flat.argmax(axis=2)
    peak = np.take_along_axis(flat, index[..., None], axis=2)[..., 0]
    iy, ix = np.divmod(index, w)
    log = np.log(np.maximum(heatmaps, 1e-10)).reshape(n, k, h * w)

    def at(y, x):
        return np.take_along_axis(log, (y * w + x)[..., None], axis=2)[..., 0]

    def offset(before, centre, after, inside):
        # Vertex of the parabola through (-1, before), (0, centre), (1, after).
        curvature = before - 2.0 * centre + after
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(inside & (curvature < 0), 0.5 * (before - after) / curvature, 0.0)
        return np.clip(np.nan_to_num(delta), -0.5, 0.5)

    centre = at(iy, ix)
    inside_x = (ix > 0) & (ix < w - 1)
    inside_y = (iy > 0) & (iy < h - 1)
    dx = offset(at(iy, np.maximum(ix - 1, 0)), centre, at(iy, np.minimum(ix + 1, w - 1)), inside_x)
    dy = offset(at(np.maximum(iy - 1, 0), ix), centre, at(np.minimum(iy + 1, h - 1), ix), inside_y)
    return np.stack([ix + dx, iy + dy, peak], axis=-1).astype(float)


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, split_ratio: float) -> np.ndarray:
    """Keypoints from SimCC vectors, in input pixels.

    Args:
        simcc_x: ``(N, K, Wx)``; simcc_y: ``(N, K, Hy)``.
        split_ratio: bins per input pixel (RTMPose: 2.0).

    Returns:
        ``(N, K, 3)``: x, y in input pixels and min(peak_x, peak_y).
    """
    ix = simcc_x.argmax(axis=2)
    iy = simcc_y.argmax(axis=2)
    peak = np.minimum(np.take_along_axis(simcc_x, ix[..., None], axis=2)[..., 0],
                      np.take_along_axis(simcc_y, iy[..., None], axis=2)[..., 0])
    return np.stack([ix / split_ratio, iy / split_ratio, peak], axis=-1).astype(float)


def box_to_affine(box, input_size: tuple[int, int], padding: float) -> np.ndarray:
    """The ``(2, 3)`` warp taking a person box to the model input.

    The box is widened or heightened to the input's aspect ratio around its
    centre, then enlarged by ``padding`` (so the whole body fits).

    Args:
        box: ``(x0, y0, x1, y1)`` pixels.
        input_size: ``(width, height)`` of the model input.
        padding: enlargement factor (mmpose: 1.25).
    """
    x0, y0, x1, y1 = (float(v) for v in box)
    in_w, in_h = input_size
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    aspect = in_w / in_h
    if w > h * aspect:
        h = w / aspect
    else:
        w = h * aspect
    w *= padding
    s = in_w / w
    return np.array([[s, 0.0, -s * (cx - 0.5 * w)], [0.0, s, -s * (cy - 0.5 * w / aspect)]])


class OnnxPoseBackend:
    """Top-down pose estimation with an ONNX model of COCO-17 keypoints.

    Args:
        model: path of the ``.onnx`` file.
        output_type: ``"auto"`` (from the outputs: one 4-D → heatmap, two
            3-D → SimCC), ``"heatmap"`` or ``"simcc"``.
        input_size: ``(width, height)`` of the model input; read from the
            model when its input shape is fixed (must then agree).
        mean, std: per-channel normalisation in 0–255 pixel units, in the
            model's channel order (default: ImageNet's, as mmpose).
        rgb: the model takes RGB (True, mmpose) or BGR channels.
        box: a fixed person box ``(x0, y0, x1, y1)`` used for every frame.
        detector: where boxes come from when ``box`` is not given:
            ``"ssdlite"`` (the person detector) or ``"none"`` (the whole frame
            is one person).
        box_padding: crop enlargement around each box.
        min_score: keypoints scoring below this are missing.
        min_box_score: detector boxes scoring below this are dropped.
        color_correction: ``"auto"`` (default: frames with a colour cast),
            ``"on"``, ``"off"``, or a :class:`~perception.pose.color.ColorCorrection`.
        num_threads: onnxruntime intra-op threads.
        max_persons: at most this many (largest) boxes per frame.
    """

    name = "onnx"

    def __init__(self, model: str | os.PathLike, *, output_type: str = "auto",
                 input_size: tuple[int, int] | None = None,
                 mean: tuple[float, float, float] = IMAGENET_MEAN,
                 std: tuple[float, float, float] = IMAGENET_STD, rgb: bool = True,
                 box: tuple[float, float, float, float] | None = None, detector: str = "ssdlite",
                 box_padding: float = 1.25, min_score: float = 0.3, min_box_score: float = 0.5,
                 color_correction: str | bool | ColorCorrection | dict | None = "auto",
                 num_threads: int = 1, max_persons: int | None = None):
        where = f"backend 'onnx' model {model}"
        try:
            import onnxruntime as ort
        except ImportError:
            raise InputError("the onnx pose backend needs onnxruntime; install it with: "
                             "pip install 'diverid[pose]'", "backend 'onnx'") from None
        path = Path(model)
        if not path.is_file():
            raise InputError("no such model file (expected an .onnx pose model)", where)
        if output_type not in OUTPUT_TYPES:
            raise InputError(f"output_type is {output_type!r} (expected one of {OUTPUT_TYPES})",
                             "backend 'onnx' option output_type")
        if box is None and detector not in DETECTORS:
            raise InputError(f"detector is {detector!r} (expected one of {DETECTORS}, or give a box)",
                             "backend 'onnx' option detector")
        if box is not None:
            box = tuple(float(v) for v in box)
            if len(box) != 4 or not (box[2] > box[0] and box[3] > box[1]):
                raise InputError(f"box is {box!r} (expected x0, y0, x1, y1 with x1 > x0 and y1 > y0)",
                                 "backend 'onnx' option box")
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(num_threads)
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for bad files
            raise InputError(f"cannot load the model ({type(exc).__name__}: {str(exc).splitlines()[0]})"
                             " (expected an ONNX model file)", where) from None
        inputs = self._session.get_inputs()
        if len(inputs) != 1 or len(inputs[0].shape) != 4:
            shapes = [i.shape for i in inputs]
            raise InputError(f"model inputs are {shapes} (expected one image input (N, 3, H, W))", where)
        self._input_name = inputs[0].name
        self._batch_of_one = inputs[0].shape[0] == 1
        self.input_size = self._resolve_input_size(inputs[0].shape, input_size, where)
        self._outputs = self._session.get_outputs()
        self.output_type = self._resolve_output_type(output_type, where)
        self.mean = np.asarray(mean, dtype=np.float32).reshape(1, 1, 1, 3)
        self.std = np.asarray(std, dtype=np.float32).reshape(1, 1, 1, 3)
        if self.mean.size != 3 or self.std.size != 3 or np.any(self.std.ravel() <= 0):
            raise InputError(f"mean {mean!r} / std {std!r} (expected three numbers each, std > 0)",
                             "backend 'onnx' options mean/std")
        self.rgb = rgb
        self.box = box
        self.detector_name = detector
        self.box_padding = box_padding
        self.min_score = min_score
        self.min_box_score = min_box_score
        self.max_persons = max_persons
        self.color_correction = resolve_color_correction(color_correction)
        self.model_path = str(path)
        self._detector = None
        if box is None and detector == "ssdlite":
            from .person_detector import PersonDetector
            self._detector = PersonDetector(min_score=min_box_score)
        w, h = self.input_size
        self._corrected: np.ndarray | None = None
        self._crops = np.empty((0, h, w, 3), np.uint8)

    # -- configuration ----------------------------------------------------
    @staticmethod
    def _resolve_input_size(shape, input_size, where) -> tuple[int, int]:
        channels, model_h, model_w = shape[1], shape[2], shape[3]
        if isinstance(channels, int) and channels != 3:
            raise InputError(f"model input has {channels} channels (expected 3)", where)
        fixed = isinstance(model_h, int) and isinstance(model_w, int)
        if input_size is None:
            if not fixed:
                raise InputError(f"model input shape {shape} has no fixed height/width; give input_size "
                                 "(width, height)", where)
            return int(model_w), int(model_h)
        size = tuple(int(v) for v in input_size)
        if len(size) != 2 or min(size) < 8:
            raise InputError(f"input_size is {input_size!r} (expected (width, height) in pixels)",
                             "backend 'onnx' option input_size")
        if fixed and size != (model_w, model_h):
            raise InputError(f"input_size {size} disagrees with the model's input (width {model_w}, "
                             f"height {model_h})", where)
        return size

    def _resolve_output_type(self, output_type: str, where: str) -> str:
        ranks = [len(o.shape) for o in self._outputs]
        if output_type == "auto":
            if ranks and ranks[0] == 4:
                output_type = "heatmap"
            elif len(ranks) >= 2 and ranks[0] == 3 and ranks[1] == 3:
                output_type = "simcc"
            else:
                raise InputError(f"cannot tell the model's output type from output shapes "
                                 f"{[o.shape for o in self._outputs]} (expected (N, 17, h, w) heatmaps or "
                                 "two SimCC outputs (N, 17, Wx), (N, 17, Hy))", where)
        need = {"heatmap": (1, [4]), "simcc": (2, [3, 3])}[output_type]
        if len(ranks) < need[0] or ranks[:need[0]] != need[1]:
            raise InputError(f"output shapes {[o.shape for o in self._outputs]} do not fit output_type "
                             f"{output_type!r}", where)
        if output_type == "simcc":
            names = [o.name.lower() for o in self._outputs[:2]]
            # RTMPose names them simcc_x / simcc_y; otherwise x comes first.
            self._simcc_order = (1, 0) if names[0].endswith("y") and names[1].endswith("x") else (0, 1)
        for o in self._outputs[:need[0]]:
            k = o.shape[1]
            if isinstance(k, int) and k != NUM_KEYPOINTS:
                raise InputError(f"output {o.name!r} has {k} keypoints (expected the 17 COCO keypoints)",
                                 where)
        return output_type

    # -- public API -------------------------------------------------------
    def detect(self, frame: Frame) -> list[PersonDetection]:
        """Every person in ``frame`` (boxes from ``box``, the detector, or the whole frame)."""
        image = self._prepare(frame)
        h, w = image.shape[:2]
        if self.box is not None:
            boxes, scores = np.array([self.box]), None
        elif self._detector is not None:
            found = self._detector.detect(np.ascontiguousarray(image[..., ::-1]))
            boxes, scores = found[:, :4], found[:, 4]
        else:
            boxes, scores = np.array([[0.0, 0.0, float(w), float(h)]]), None
        return self._estimate(frame, image, boxes, scores)

    def detect_in_boxes(self, frame: Frame, boxes) -> list[PersonDetection]:
        """One pose per given person box ``(x0, y0, x1, y1)`` in pixels."""
        image = self._prepare(frame)
        return self._estimate(frame, image, np.asarray(boxes, dtype=float).reshape(-1, 4), None)

    def close(self) -> None:
        self._session = None
        if self._detector is not None:
            self._detector.close()
            self._detector = None

    # -- internals ----------------------------------------------------------
    def _prepare(self, frame: Frame) -> np.ndarray:
        image = frame.image
        if image is None:
            raise InputError("frame has no pixels (expected a camera/video frame; simulated frames "
                             "need the 'sim' backend)", f"frame {frame.index}")
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise InputError(f"frame image is {image.dtype} {image.shape} (expected BGR uint8 (H, W, 3))",
                             f"frame {frame.index}")
        if self.color_correction is None:
            return image
        if self._corrected is None or self._corrected.shape != image.shape:
            self._corrected = np.empty_like(image)
        return self.color_correction.apply(image, out=self._corrected)

    def _estimate(self, frame: Frame, image: np.ndarray, boxes: np.ndarray,
                  scores: np.ndarray | None) -> list[PersonDetection]:
        if len(boxes) == 0:
            return []
        if self.max_persons is not None and len(boxes) > self.max_persons:
            area = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
            keep = np.argsort(-area)[:self.max_persons]
            boxes = boxes[keep]
            scores = None if scores is None else scores[keep]
        in_w, in_h = self.input_size
        n = len(boxes)
        if self._crops.shape[0] < n:
            self._crops = np.empty((n, in_h, in_w, 3), np.uint8)
        warps = np.empty((n, 2, 3))
        for i, box in enumerate(boxes):  # one warp per person; the model then runs once on the batch
            warps[i] = box_to_affine(box, (in_w, in_h), self.box_padding)
            cv2.warpAffine(image, warps[i], (in_w, in_h), dst=self._crops[i], flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        crops = self._crops[:n]
        if self.rgb:
            crops = crops[..., ::-1]
        batch = ((crops.astype(np.float32) - self.mean) / self.std).transpose(0, 3, 1, 2)
        batch = np.ascontiguousarray(batch)
        if self._batch_of_one:  # a network exported for one image at a time
            runs = [self._session.run(None, {self._input_name: batch[i:i + 1]}) for i in range(n)]
            outputs = [np.concatenate(parts) for parts in zip(*runs)]
        else:
            outputs = self._session.run(None, {self._input_name: batch})
        kps = self._decode(outputs)
        # Inverse warp: input pixels → image pixels (the warp is scale + shift).
        scale = warps[:, 0, 0][:, None]
        kps[..., 0] = (kps[..., 0] - warps[:, 0, 2][:, None]) / scale
        kps[..., 1] = (kps[..., 1] - warps[:, 1, 2][:, None]) / scale
        kps[..., 2] = kps[..., 2].clip(0.0, 1.0)
        missing = kps[..., 2] < self.min_score
        kps[missing] = (np.nan, np.nan, 0.0)
        h, w = image.shape[:2]
        out = []
        for i in range(n):
            person_score = float(scores[i]) if scores is not None else float(kps[i, :, 2].mean())
            out.append(PersonDetection(box=tuple(float(v) for v in boxes[i]), score=person_score,
                                       keypoints=kps[i], timestamp=frame.timestamp, image_size=(w, h),
                                       extras={"backend": self.name}))
        return out

    def _decode(self, outputs: list[np.ndarray]) -> np.ndarray:
        in_w, in_h = self.input_size
        where = f"backend 'onnx' model {self.model_path}"
        if self.output_type == "heatmap":
            heatmaps = np.asarray(outputs[0], dtype=np.float32)
            if heatmaps.ndim != 4 or heatmaps.shape[1] != NUM_KEYPOINTS:
                raise InputError(f"model returned heatmaps of shape {heatmaps.shape} (expected (N, 17, h, w))",
                                 where)
            kps = decode_heatmaps(heatmaps)
            kps[..., 0] *= in_w / heatmaps.shape[3]
            kps[..., 1] *= in_h / heatmaps.shape[2]
            return kps
        sx, sy = (np.asarray(outputs[i], dtype=np.float32) for i in self._simcc_order)
        if sx.ndim != 3 or sy.ndim != 3 or sx.shape[1] != NUM_KEYPOINTS or sy.shape[1] != NUM_KEYPOINTS:
            raise InputError(f"model returned SimCC outputs {sx.shape}, {sy.shape} "
                             "(expected (N, 17, Wx) and (N, 17, Hy))", where)
        ratio_x, ratio_y = sx.shape[2] / in_w, sy.shape[2] / in_h
        if not np.isclose(ratio_x, ratio_y, rtol=1e-3):
            raise InputError(f"SimCC split ratios differ: x {ratio_x:g}, y {ratio_y:g} (expected the same "
                             "bins per pixel in x and y)", where)
        return decode_simcc(sx, sy, ratio_x)
