"""The mediapipe backend: landmark mapping, install errors, and real poses on a
real photo (skipped when mediapipe or the photo is unavailable; CI installs
mediapipe and runs tests/data/fetch_photos.sh)."""

import importlib.util
import sys
import types

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)

from perception.errors import InputError
from perception.keypoints import COCO_KEYPOINTS, ID_INDICES, KP
from perception.pose.base import Frame
from perception.pose.color import underwater_cast
from perception.pose.mediapipe_backend import BLAZEPOSE_TO_COCO, _check_model_present, import_mediapipe

HAVE_MEDIAPIPE = importlib.util.find_spec("mediapipe") is not None
needs_mediapipe = pytest.mark.skipif(not HAVE_MEDIAPIPE, reason="mediapipe is not installed (optional pose extra)")


@pytest.fixture(scope="module")
def bus():
    path = photos.cached_photo("bus.jpg")
    if path is None:
        pytest.skip("tests/data/.cache/bus.jpg missing: run tests/data/fetch_photos.sh")
    return cv2.imread(str(path))


@pytest.fixture(scope="module")
def static_backend():
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=True)
    yield backend
    backend.close()


def frame_of(image, index=0, fps=30.0):
    return Frame(index / fps, image.shape[1], image.shape[0], image, index=index)


def test_mapping_has_one_blazepose_landmark_per_coco_keypoint():
    assert BLAZEPOSE_TO_COCO.shape == (17,) and len(set(BLAZEPOSE_TO_COCO.tolist())) == 17
    assert BLAZEPOSE_TO_COCO.tolist() == [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28]


@needs_mediapipe
def test_mapping_matches_mediapipe_landmark_names():
    from mediapipe.python.solutions.pose import PoseLandmark

    for k, name in enumerate(COCO_KEYPOINTS):
        assert PoseLandmark[name.upper()].value == BLAZEPOSE_TO_COCO[k], name


def test_missing_mediapipe_is_an_input_error_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(InputError, match=r"pip install --no-deps mediapipe==0\.10\.14"):
        import_mediapipe()
    from perception.pose.mediapipe_backend import MediaPipePoseBackend
    with pytest.raises(InputError, match="needs the mediapipe package"):
        MediaPipePoseBackend()


def test_mediapipe_release_without_pose_models_is_an_input_error(tmp_path):
    fake = types.SimpleNamespace(__file__=str(tmp_path / "mediapipe" / "__init__.py"), __version__="0.10.30")
    with pytest.raises(InputError, match=r"0\.10\.14 … 0\.10\.21"):
        _check_model_present(fake, 1)
    with pytest.raises(InputError, match="model_complexity"):
        _check_model_present(fake, 3)


@needs_mediapipe
def test_options_are_checked():
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    with pytest.raises(InputError, match="min_visibility"):
        MediaPipePoseBackend(min_visibility=1.5)
    with pytest.raises(InputError, match="max_input_side"):
        MediaPipePoseBackend(max_input_side=10)


@needs_mediapipe
def test_blank_frame_has_nobody(static_backend):
    assert static_backend.detect(frame_of(np.full((240, 320, 3), 90, np.uint8))) == []
    with pytest.raises(InputError, match="no pixels"):
        static_backend.detect(Frame(0.0, 10, 10))


@needs_mediapipe
def test_real_photo_gives_an_upright_frontal_coco_pose(bus, static_backend):
    [det] = static_backend.detect(frame_of(bus))
    kps = det.keypoints
    assert kps.shape == (17, 3) and det.image_size == (810, 1080)
    assert np.isfinite(kps[ID_INDICES, :2]).all() and (kps[ID_INDICES, 2] >= 0.5).all()
    y = {name: kps[KP[name], 1] for name in COCO_KEYPOINTS}
    assert y["nose"] < y["left_shoulder"] < y["left_hip"] < y["left_knee"] < y["left_ankle"]
    assert y["nose"] < y["right_shoulder"] < y["right_hip"] < y["right_knee"] < y["right_ankle"]
    # Facing the camera: the person's left is on the image's right.
    assert kps[KP["left_shoulder"], 0] > kps[KP["right_shoulder"], 0]
    assert kps[KP["left_hip"], 0] > kps[KP["right_hip"], 0]
    x0, y0, x1, y1 = det.box
    seen = np.isfinite(kps[:, 0])
    assert (kps[seen, 0] >= x0).all() and (kps[seen, 0] <= x1).all()
    assert (kps[seen, 1] >= y0).all() and (kps[seen, 1] <= y1).all()
    assert 0.5 < det.score <= 1.0


@needs_mediapipe
def test_both_people_are_found_in_their_boxes(bus, static_backend):
    boxes = list(photos.BUS_PEOPLE.values())
    dets = static_backend.detect_in_boxes(frame_of(bus), boxes)
    assert len(dets) == 2
    for det, (x0, y0, x1, y1) in zip(dets, boxes):
        assert np.isfinite(det.keypoints[ID_INDICES, 0]).all()
        hips = det.keypoints[[KP["left_hip"], KP["right_hip"]], :2].mean(axis=0)
        assert x0 < hips[0] < x1 and y0 < hips[1] < y1


@needs_mediapipe
def test_low_visibility_landmarks_are_missing(bus):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    box = [photos.BUS_PEOPLE["cream_coat"]]
    loose = MediaPipePoseBackend(static_image_mode=True, min_visibility=0.0)
    strict = MediaPipePoseBackend(static_image_mode=True, min_visibility=0.9)
    [a] = loose.detect_in_boxes(frame_of(bus), box)
    [b] = strict.detect_in_boxes(frame_of(bus), box)
    loose.close()
    strict.close()
    low = a.keypoints[:, 2] < 0.9
    assert low.any(), "the folded arm of the cream-coat man is expected to be uncertain"
    assert np.isnan(b.keypoints[low, :2]).all() and (b.keypoints[low, 2] == 0).all()
    np.testing.assert_allclose(b.keypoints[~low], a.keypoints[~low])


@needs_mediapipe
def test_person_detector_finds_a_person(bus):
    from perception.pose.mediapipe_backend import MediaPipePersonDetector

    detector = MediaPipePersonDetector()
    boxes = detector.detect(bus)
    detector.close()
    assert boxes.shape[1] == 5 and len(boxes) >= 1
    x0, y0, x1, y1, score = boxes[0]
    assert 0 <= x0 < x1 <= 810 and 0 <= y0 < y1 <= 1080 and score >= 0.5
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    assert any(bx0 < cx < bx1 and by0 < cy < by1 for bx0, by0, bx1, by1 in photos.BUS_PEOPLE.values())


@needs_mediapipe
def test_tracking_mode_follows_a_moving_person(bus):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=False, smooth_landmarks=False)
    x0, y0, x1, y1 = photos.BUS_PEOPLE["cream_coat"]
    person = bus[int(y0) - 20:int(y1) + 20, :int(x1) - 30]  # one man (plus a sliver at the edge)
    hips = []
    for i in range(8):
        canvas = np.full((720, 1280, 3), 80, np.uint8)
        x = 300 + 20 * i
        canvas[30:30 + person.shape[0], x:x + person.shape[1]] = person
        [det] = backend.detect(frame_of(canvas, i))
        hips.append(det.keypoints[[KP["left_hip"], KP["right_hip"]], 0].mean())
    backend.reset()  # a new, unrelated video: the person is found again from scratch
    assert len(backend.detect(frame_of(canvas, 0))) == 1
    backend.close()
    slope, offset = np.polyfit(np.arange(8), hips, 1)
    assert slope == pytest.approx(20, abs=2)
    assert np.abs(np.diff(hips) - 20).max() < 8


@needs_mediapipe
def test_colour_correction_recovers_a_person_hidden_by_a_cast(bus):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    cast = underwater_cast(bus)
    box = [photos.BUS_PEOPLE["black_coat"]]
    found = {}
    for correct in (False, True):
        backend = MediaPipePoseBackend(static_image_mode=True, color_correction=correct)
        dets = backend.detect_in_boxes(frame_of(cast), box)
        backend.close()
        found[correct] = 0 if not dets else int(np.isfinite(dets[0].keypoints[ID_INDICES, 0]).sum())
    assert found[True] == 10
    assert found[True] >= found[False]


@needs_mediapipe
def test_multi_person_mode_finds_people_with_the_detector(bus):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=True, multi_person=True)
    dets = backend.detect(frame_of(bus))
    backend.close()
    assert len(dets) >= 1
    for det in dets:
        assert det.keypoints.shape == (17, 3)
        assert np.isfinite(det.keypoints[ID_INDICES, 0]).sum() >= 8
