"""make_backend: names, lazy imports, options, colour correction in front."""

import importlib.util
import subprocess
import sys

import numpy as np
import pytest

from perception.errors import InputError
from perception.pose import registry
from perception.pose.base import Frame, PersonDetection
from perception.pose.color import ColorCorrection
from perception.pose.registry import (ColorCorrectedBackend, available_backends, backend_takes_images,
                                      make_backend, register_backend)


class RecordingBackend:
    """Remembers the pixels it was given."""

    name = "recording"

    def __init__(self, threshold: int = 0):
        self.threshold = threshold
        self.seen = []
        self.closed = False

    def detect(self, frame):
        self.seen.append(frame.image.copy() if frame.image is not None else None)
        return [PersonDetection((0, 0, 1, 1), 1.0, None, frame.timestamp, (frame.width, frame.height))]

    def close(self):
        self.closed = True


@pytest.fixture
def restore_registry():
    saved = dict(registry._BACKENDS)
    yield
    registry._BACKENDS.clear()
    registry._BACKENDS.update(saved)


def cast_frame():
    img = np.zeros((20, 30, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 200, 120, 40  # blue-green, little red
    img[::2, ::2] = (150, 90, 30)
    return Frame(0.5, 30, 20, img, index=3)


def test_builtin_names():
    names = available_backends()
    assert {"mediapipe", "onnx", "sim"} <= set(names)
    assert all(names.values())
    assert backend_takes_images("mediapipe") and backend_takes_images("onnx")
    assert not backend_takes_images("sim")


def test_unknown_backend_is_an_input_error():
    with pytest.raises(InputError, match="unknown pose backend 'hrnet'.*mediapipe"):
        make_backend("hrnet")


def test_registered_image_backend_gets_colour_correction_in_front(restore_registry):
    register_backend("recording", RecordingBackend, description="test double")
    backend = make_backend("recording", threshold=2)
    assert isinstance(backend, ColorCorrectedBackend) and backend.name == "recording"
    frame = cast_frame()
    original = frame.image.copy()
    dets = backend.detect(frame)
    assert len(dets) == 1
    seen = backend.backend.seen[0]
    means = seen.reshape(-1, 3).mean(axis=0)
    assert np.ptp(means) < 0.1 * means.mean()          # balanced
    assert np.array_equal(frame.image, original)        # caller's frame untouched
    backend.close()
    assert backend.backend.closed


def test_colour_correction_can_be_off_or_custom(restore_registry):
    register_backend("recording", RecordingBackend)
    plain = make_backend("recording", color_correction=False)
    assert isinstance(plain, RecordingBackend)
    plain.detect(cast_frame())
    assert np.array_equal(plain.seen[0], cast_frame().image)
    custom = make_backend("recording", color_correction={"method": "stretch"})
    assert custom.correction == ColorCorrection(method="stretch")


def test_backend_taking_color_correction_gets_it_as_an_option(restore_registry):
    received = {}

    def factory(*, color_correction=None, size=1):
        received["color_correction"] = color_correction
        return RecordingBackend()

    register_backend("direct", factory)
    backend = make_backend("direct", size=2)
    assert isinstance(backend, RecordingBackend)
    assert received["color_correction"] == "auto"


def test_backend_without_pixels_gets_no_correction(restore_registry):
    received = {}

    def factory(**options):
        received.update(options)
        return RecordingBackend()

    register_backend("scene", factory, images=False)
    make_backend("scene", seed=1)
    assert received == {"seed": 1}


def test_bad_options_are_an_input_error(restore_registry):
    register_backend("recording", RecordingBackend)
    with pytest.raises(InputError, match="bad options.*thresold"):
        make_backend("recording", thresold=3)


def test_string_targets_import_lazily(restore_registry):
    register_backend("lazy", "tests_nonexistent_module:Backend")
    with pytest.raises(InputError, match="not available"):
        make_backend("lazy")
    register_backend("lazy2", "perception.pose.color:NoSuchBackend")
    with pytest.raises(InputError, match="has no NoSuchBackend"):
        make_backend("lazy2")
    with pytest.raises(ValueError):
        register_backend("", RecordingBackend)


def test_importing_perception_pose_does_not_import_drivers_or_heavy_backends():
    code = ("import sys, perception.pose.registry, perception.pose.color, perception.annotate;"
            "bad = [m for m in ('drivers', 'mission', 'mediapipe', 'onnxruntime') if m in sys.modules];"
            "print(bad); sys.exit(1 if bad else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.skipif(importlib.util.find_spec("drivers.sim.camera") is None, reason="simulator not present")
def test_sim_backend_is_built_from_drivers():
    backend = make_backend("sim", seed=7, color_correction=True)
    assert backend.name == "sim"
    assert type(backend).__module__ == "drivers.sim.camera"
