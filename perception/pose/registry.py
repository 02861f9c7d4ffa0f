"""Pose backends by name: ``make_backend("mediapipe" | "onnx" | "sim", **options)``.

Built-in backends are named here by import path and imported only when
asked for, so ``import perception`` needs neither mediapipe, onnxruntime nor
the simulator. The ``sim`` backend lives in ``drivers.sim.camera`` (it reads
the simulated scene, not pixels); naming it by a string keeps
``perception`` free of any import of ``drivers`` until a caller actually asks
for ``"sim"`` — and ``perception`` never imports ``mission`` at all.
(The alternative, having ``drivers`` register ``sim`` on import, would make
``make_backend("sim")`` work or fail depending on what happened to be
imported before.)

Other backends can be added with :func:`register_backend`.

Colour correction sits in front of every image backend: the built-in ones
take a ``color_correction`` option (``"auto"`` by default: only frames with
a colour cast are corrected); a registered image backend that does not is
wrapped in :class:`ColorCorrectedBackend`. Backends without pixels
(``sim``) get no correction.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass, replace

from ..errors import InputError
from .base import Frame, PersonDetection, PoseBackend
from .color import ColorCorrection, resolve_color_correction


@dataclass(frozen=True)
class BackendEntry:
    """How to build one backend.

    Attributes:
        target: ``"package.module:Class"`` imported on first use, or a callable.
        images: the backend reads ``frame.image`` (so colour correction applies).
        description: one line for ``--help`` texts and error messages.
    """

    target: str | Callable[..., PoseBackend]
    images: bool = True
    description: str = ""


_BACKENDS: dict[str, BackendEntry] = {
    "mediapipe": BackendEntry("perception.pose.mediapipe_backend:MediaPipePoseBackend", True,
                              "every person: SSDLite person boxes + BlazePose landmarks (mediapipe's models)"),
    "onnx": BackendEntry("perception.pose.onnx_backend:OnnxPoseBackend", True,
                         "your own top-down ONNX model (HRNet / ViTPose heatmaps, RTMPose SimCC)"),
    "sim": BackendEntry("drivers.sim.camera:SimPoseBackend", False,
                        "the simulator's pose estimator (simulated frames only)"),
}


def register_backend(name: str, target: str | Callable[..., PoseBackend], *, images: bool = True,
                     description: str = "") -> None:
    """Make ``make_backend(name, ...)`` build ``target(**options)``.

    Args:
        name: the backend's name (replaces an existing one of that name).
        target: a callable returning a :class:`PoseBackend`, or its
            ``"module:attribute"`` import path (imported on first use).
        images: whether the backend reads pixels (then colour correction is
            put in front of it).
        description: one line shown in help and error texts.
    """
    if not name or not isinstance(name, str):
        raise ValueError(f"backend name must be a non-empty string, got {name!r}")
    _BACKENDS[name] = BackendEntry(target, images, description)


def available_backends() -> dict[str, str]:
    """Registered backend names and their one-line descriptions."""
    return {name: entry.description for name, entry in sorted(_BACKENDS.items())}


def backend_takes_images(name: str) -> bool:
    """Whether backend ``name`` reads pixels (so needs a real frame source)."""
    return _entry(name).images


def _entry(name: str) -> BackendEntry:
    try:
        return _BACKENDS[name]
    except KeyError:
        raise InputError(f"unknown pose backend {name!r} (expected one of {', '.join(sorted(_BACKENDS))})",
                         "backend") from None


def _resolve(name: str, entry: BackendEntry) -> Callable[..., PoseBackend]:
    if callable(entry.target):
        return entry.target
    module_name, _, attribute = entry.target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(f"the {name!r} pose backend is not available ({exc})", f"backend {name!r}") from None
    factory = getattr(module, attribute, None)
    if factory is None:
        raise InputError(f"{module_name} has no {attribute} (the {name!r} backend is not installed)",
                         f"backend {name!r}")
    _BACKENDS[name] = replace(entry, target=factory)
    return factory


def _accepts(factory: Callable, option: str) -> bool:
    try:
        parameters = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == option or p.kind is p.VAR_KEYWORD for p in parameters)


def make_backend(name: str, *, color_correction: str | bool | ColorCorrection | dict | None = "auto",
                 **options) -> PoseBackend:
    """Build the pose backend ``name`` with its ``options``.

    Args:
        name: ``"mediapipe"``, ``"onnx"``, ``"sim"`` or a registered name.
        color_correction: for image backends: ``"auto"`` (default: frames
            with a colour cast), ``"on"``/True, ``"off"``/False/None, a dict of
            :class:`~perception.pose.color.ColorCorrection` fields or one.
            Ignored by backends without pixels.
        **options: passed to the backend's constructor.

    Raises:
        InputError: unknown name, backend not installed, or bad options.
    """
    entry = _entry(name)
    factory = _resolve(name, entry)
    if not entry.images:
        return _call(name, factory, options)
    if _accepts(factory, "color_correction"):
        return _call(name, factory, dict(options, color_correction=color_correction))
    backend = _call(name, factory, options)
    correction = resolve_color_correction(color_correction)
    return ColorCorrectedBackend(backend, correction) if correction is not None else backend


def _call(name: str, factory: Callable, options: dict) -> PoseBackend:
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        signature = None
    if signature is not None:
        try:
            signature.bind(**options)
        except TypeError as exc:
            # A wrong option name or a missing required one: the user's config.
            raise InputError(f"bad options {sorted(options)} for the {name!r} backend ({exc}; "
                             f"it takes {', '.join(signature.parameters)})", f"backend {name!r}") from None
    return factory(**options)


class ColorCorrectedBackend:
    """Colour-correct each frame's pixels before handing it to ``backend``."""

    def __init__(self, backend: PoseBackend, correction: ColorCorrection):
        self.backend = backend
        self.correction = correction
        self.name = backend.name
        self._buffer = None

    def detect(self, frame: Frame) -> list[PersonDetection]:
        if frame.image is None:
            return self.backend.detect(frame)
        if self._buffer is None or self._buffer.shape != frame.image.shape:
            self._buffer = frame.image.copy()
        corrected = self.correction.apply(frame.image, out=self._buffer)
        return self.backend.detect(replace(frame, image=corrected))

    def close(self) -> None:
        self.backend.close()
