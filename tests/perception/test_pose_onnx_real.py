"""The onnx backend on a real network: BlazePose's landmark network converted
on this machine (python -m perception.pose.build_models) into an ONNX model
of 17 COCO heatmaps, decoded by the backend's own heatmap decoding, over the
real photos. Skipped when the model or the photos are missing."""

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)

from perception.keypoints import ID_INDICES, KP
from perception.pose.base import Frame
from perception.pose.build_models import HEATMAP_ONNX, PERSON_DETECTOR, built_model

pytest.importorskip("onnxruntime")


@pytest.fixture(scope="module")
def backend():
    model = built_model(HEATMAP_ONNX)
    if model is None or built_model(PERSON_DETECTOR) is None:
        pytest.skip("the ONNX pose models are not built: python -m perception.pose.build_models")
    from perception.pose.onnx_backend import OnnxPoseBackend

    # The network takes RGB in 0–1: mean 0, std 255 in pixel units.
    backend = OnnxPoseBackend(model, mean=(0, 0, 0), std=(255, 255, 255), color_correction="off")
    yield backend
    backend.close()


def photo(name):
    path = photos.cached_photo(name)
    if path is None:
        pytest.skip(f"tests/data/.cache/{name} missing: run tests/data/fetch_photos.sh")
    return cv2.imread(str(path))


def frame_of(image):
    return Frame(0.0, image.shape[1], image.shape[0], image)


def test_the_converted_network_is_read_as_a_heatmap_model(backend):
    assert backend.output_type == "heatmap" and backend.input_size == (256, 256)


def test_real_poses_of_the_bus_men_from_the_converted_network(backend):
    bus = photo("bus.jpg")
    boxes = list(photos.BUS_PEOPLE.values())
    dets = backend.detect_in_boxes(frame_of(bus), boxes)
    assert len(dets) == 2
    for det, (x0, y0, x1, y1) in zip(dets, boxes):
        kps = det.keypoints
        assert np.isfinite(kps[ID_INDICES, :2]).all()
        hips = kps[[KP["left_hip"], KP["right_hip"]], :2].mean(axis=0)
        assert x0 < hips[0] < x1 and y0 < hips[1] < y1
        for side in ("left", "right"):  # upright: head, shoulders, hips, knees top to bottom
            ys = [kps[KP[f"{side}_{part}"], 1] for part in ("shoulder", "hip", "knee")]
            assert kps[KP["nose"], 1] < ys[0] < ys[1] < ys[2]
        # Facing the camera: the person's left is on the image's right.
        assert kps[KP["left_shoulder"], 0] > kps[KP["right_shoulder"], 0]


def test_the_onnx_backend_agrees_with_the_mediapipe_backend_on_the_same_network(backend):
    import importlib.util

    if importlib.util.find_spec("ai_edge_litert") is None or importlib.util.find_spec("mediapipe") is None:
        pytest.skip("the mediapipe backend's runtime or models are missing")
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    bus = photo("bus.jpg")
    box = [photos.BUS_PEOPLE["black_coat"]]
    reference = MediaPipePoseBackend(static_image_mode=True, color_correction="off")
    [expected] = reference.detect_in_boxes(frame_of(bus), box)
    reference.close()
    [got] = backend.detect_in_boxes(frame_of(bus), box)
    both = np.isfinite(expected.keypoints[:, 0]) & np.isfinite(got.keypoints[:, 0])
    assert both[ID_INDICES].all()
    height = box[0][3] - box[0][1]
    # Heatmap peaks (stride 4) vs regressed landmarks on another crop: a few % of the height.
    error = np.linalg.norm(expected.keypoints[both, :2] - got.keypoints[both, :2], axis=1)
    assert np.median(error) < 0.03 * height and error.max() < 0.1 * height


def test_every_person_of_zidane_through_the_detector_and_the_converted_network(backend):
    zidane = photo("zidane.jpg")
    dets = backend.detect(frame_of(zidane))
    assert len(dets) == photos.PEOPLE_COUNT["zidane.jpg"]
    for det in dets:  # both cut at the waist by the bottom edge: head and shoulders in view
        assert np.isfinite(det.keypoints[[KP["nose"], KP["left_shoulder"], KP["right_shoulder"]], 0]).sum() >= 2
        assert np.isfinite(det.keypoints[:, 0]).sum() >= 5
