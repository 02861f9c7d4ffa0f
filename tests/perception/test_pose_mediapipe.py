"""The mediapipe backend: every person of real photos (ultralytics' bus.jpg and
zidane.jpg), with and without a water cast, at several scales; people cut by
the frame's edge; tracking mode; install errors.

Skipped when the models are unavailable: mediapipe's wheel (model files),
ai-edge-litert, and the person detector built by
``python -m perception.pose.build_models`` (CI does all three), or the photos
(tests/data/fetch_photos.sh).
"""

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
from perception.pose.blazepose import BLAZEPOSE_TO_COCO, DETECTOR_FILE, LANDMARK_FILES, find_model, ssd_anchors
from perception.pose.build_models import PERSON_DETECTOR, built_model
from perception.pose.color import underwater_cast

HAVE_MODELS = (importlib.util.find_spec("mediapipe") is not None
               and importlib.util.find_spec("ai_edge_litert") is not None and built_model(PERSON_DETECTOR) is not None)
needs_models = pytest.mark.skipif(not HAVE_MODELS, reason="mediapipe's models, ai-edge-litert or the built person "
                                                           "detector missing (python -m perception.pose.build_models)")


def photo(name):
    path = photos.cached_photo(name)
    if path is None:
        pytest.skip(f"tests/data/.cache/{name} missing: run tests/data/fetch_photos.sh")
    return cv2.imread(str(path))


@pytest.fixture(scope="module")
def bus():
    return photo("bus.jpg")


@pytest.fixture(scope="module")
def zidane():
    return photo("zidane.jpg")


@pytest.fixture(scope="module")
def static_backend():
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=True)
    yield backend
    backend.close()


def frame_of(image, index=0, fps=30.0):
    return Frame(index / fps, image.shape[1], image.shape[0], image, index=index)


def scaled(image, factor):
    return cv2.resize(image, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA if factor < 1 else
                      cv2.INTER_LINEAR)


def test_mapping_has_one_blazepose_landmark_per_coco_keypoint():
    assert BLAZEPOSE_TO_COCO.shape == (17,) and len(set(BLAZEPOSE_TO_COCO.tolist())) == 17
    assert BLAZEPOSE_TO_COCO.tolist() == [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28]


@pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None, reason="mediapipe is not installed")
def test_mapping_matches_mediapipe_landmark_names():
    from mediapipe.python.solutions.pose import PoseLandmark

    for k, name in enumerate(COCO_KEYPOINTS):
        assert PoseLandmark[name.upper()].value == BLAZEPOSE_TO_COCO[k], name


def test_blazepose_detector_anchors_are_mediapipes_2254():
    anchors = ssd_anchors()
    assert anchors.shape == (2254, 2)
    # 28 x 28 cells x 2, 14 x 14 x 2, then 7 x 7 x 6 (three stride-32 layers share the grid).
    assert np.allclose(anchors[0], (0.5 / 28, 0.5 / 28)) and np.allclose(anchors[1], anchors[0])
    assert np.allclose(anchors[1568], (0.5 / 14, 0.5 / 14)) and np.allclose(anchors[-1], (6.5 / 7, 6.5 / 7))


def test_missing_mediapipe_is_an_input_error_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "mediapipe", None)
    with pytest.raises(InputError, match=r"pip install --no-deps mediapipe==0\.10\.14"):
        find_model(DETECTOR_FILE)
    from perception.pose.mediapipe_backend import MediaPipePoseBackend
    with pytest.raises(InputError, match="BlazePose models of the mediapipe package"):
        MediaPipePoseBackend()


def test_mediapipe_release_without_pose_models_is_an_input_error(tmp_path, monkeypatch):
    fake = types.SimpleNamespace(submodule_search_locations=[str(tmp_path / "mediapipe")])
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: fake)
    with pytest.raises(InputError, match=r"0\.10\.14 … 0\.10\.21"):
        find_model(LANDMARK_FILES[1])


@needs_models
def test_options_are_checked():
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    for options, field in ((dict(min_visibility=1.5), "min_visibility"), (dict(max_input_side=10), "max_input_side"),
                           (dict(model_complexity=3), "model_complexity"), (dict(num_threads=0), "num_threads")):
        with pytest.raises(InputError, match=field):
            MediaPipePoseBackend(**options)


def test_missing_person_detector_says_how_to_build_it(tmp_path, monkeypatch):
    monkeypatch.setenv("DIVERID_MODEL_DIR", str(tmp_path))
    if importlib.util.find_spec("onnxruntime") is None:
        pytest.skip("onnxruntime is not installed")
    from perception.pose.person_detector import PersonDetector
    with pytest.raises(InputError, match=r"python -m perception\.pose\.build_models"):
        PersonDetector()


def _pose_filling(x0, y0, x1, y1):
    """33 seen landmarks spread over the box ``(x0, y0, x1, y1)``: ``(landmarks, presence, roi)``."""
    t = np.linspace(0.0, 1.0, 33)
    return np.stack([x0 + (x1 - x0) * t, y0 + (y1 - y0) * t[::-1], np.ones(33)], axis=1), 0.9, None


@pytest.mark.parametrize("again, people", [((130, 30, 230, 180), 2), ((60, 30, 190, 180), 1)],
                         ids=["inside the box: someone new", "half outside: no one new"])
def test_a_box_read_again_gives_someone_new_only_inside_it(monkeypatch, again, people):
    """A detector box whose pose is someone already found is read again with them hidden;
    the pose then read is a new person only if it lies inside the box (more than
    DUPLICATE_INSIDE of it): with OpenCV 4.x zidane.jpg's box around both heads gave a
    pose half outside it, on the uncovered back of a man found already."""
    from perception.pose import mediapipe_backend as mb

    backend = object.__new__(mb.MediaPipePoseBackend)
    backend.min_presence, backend.min_visibility, backend._pool = 0.2, 0.5, None

    def in_box(rgb, box):  # both boxes give the same man; the re-read sees blacked-out pixels
        return _pose_filling(*again) if (rgb == 0).any() else _pose_filling(260, 20, 380, 190)

    monkeypatch.setattr(backend, "_in_box", in_box)
    rgb = np.full((200, 400, 3), 100, np.uint8)
    boxes = np.array([[250.0, 20, 390, 190], [120, 20, 300, 190]])
    assert len(backend._people(rgb, boxes, [])) == people


@needs_models
def test_blank_frame_has_nobody(static_backend):
    assert static_backend.detect(frame_of(np.full((240, 320, 3), 90, np.uint8))) == []
    with pytest.raises(InputError, match="no pixels"):
        static_backend.detect(Frame(0.0, 10, 10))


def front_men(dets):
    """The detections of bus.jpg's two fully visible men, by their known boxes."""
    found = {}
    for name, (x0, y0, x1, y1) in photos.BUS_PEOPLE.items():
        for det in dets:
            hips = det.keypoints[[KP["left_hip"], KP["right_hip"]], :2].mean(axis=0)
            if x0 < hips[0] < x1 and y0 < hips[1] < y1:
                found[name] = det
    return found


@needs_models
@pytest.mark.parametrize("factor", [0.5, 1.0, 1.5])
def test_every_person_of_zidane_is_found_at_several_scales_with_and_without_a_cast(zidane, static_backend, factor):
    for image in (scaled(zidane, factor), underwater_cast(scaled(zidane, factor))):
        dets = static_backend.detect(frame_of(image))
        assert len(dets) == photos.PEOPLE_COUNT["zidane.jpg"]
        left, right = sorted(dets, key=lambda d: d.box[0])
        assert left.box[2] < right.box[2] and right.box[0] > 0.5 * image.shape[1]
        for det in dets:
            # Both men are cut by the bottom edge: their legs are missing, not invented.
            assert np.isnan(det.keypoints[[KP["left_ankle"], KP["right_ankle"]], 0]).all()
            assert (det.keypoints[[KP["left_ankle"], KP["right_ankle"]], 2] == 0).all()
            assert np.isfinite(det.keypoints[[KP["nose"], KP["left_shoulder"], KP["right_shoulder"]], 0]).all()


@needs_models
@pytest.mark.parametrize("factor", [0.5, 1.0, 1.5])
def test_all_four_people_of_bus_are_found_at_several_scales_with_and_without_a_cast(bus, static_backend, factor):
    for image in (scaled(bus, factor), underwater_cast(scaled(bus, factor))):
        dets = static_backend.detect(frame_of(image))
        assert len(dets) == photos.PEOPLE_COUNT["bus.jpg"]
        width = image.shape[1]
        men = front_men([scaled_back(d, factor) for d in dets])
        assert set(men) == set(photos.BUS_PEOPLE)
        by_x = sorted(dets, key=lambda d: d.box[0])
        # The man cut by the right edge, and the woman cut by the left one (an
        # arm, a coat and legs): reported, with the joints that are in view.
        right, left = by_x[-1], by_x[0]
        assert right.box[0] > 0.75 * width and right.box[2] >= 0.97 * width
        assert left.box[0] < 0.04 * width and left.box[2] < 0.15 * width
        for det in (left, right):
            seen = np.isfinite(det.keypoints[:, 0])
            assert seen.sum() >= 5
            x0, y0, x1, y1 = det.box
            assert (det.keypoints[seen, 0] >= x0).all() and (det.keypoints[seen, 0] <= x1).all()
        # Nobody found twice: the four boxes are four places.
        centres = np.array([0.5 * (d.box[0] + d.box[2]) for d in by_x])
        assert (np.diff(centres) > 0.05 * width).all()


def scaled_back(det, factor):
    """A detection of a scaled photo, in the original photo's pixels."""
    kps = det.keypoints.copy()
    kps[:, :2] /= factor
    return type(det)(box=tuple(v / factor for v in det.box), score=det.score, keypoints=kps,
                     timestamp=det.timestamp, image_size=det.image_size, extras=det.extras)


@needs_models
def test_people_on_a_plain_water_coloured_background_are_found(bus, static_backend):
    """Most of the frame one colour (open water): the detector's equalised
    copy must not stretch the people's few tones apart."""
    canvas = np.full((720, 1280, 3), (120, 100, 60), np.uint8)   # BGR: blue-green, a cast
    for k, (x0, y0, x1, y1) in enumerate(photos.BUS_PEOPLE.values()):
        person = bus[int(y0) - 20:int(y1) + 20, int(x0):int(x1)]
        person = cv2.resize(person, None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA)
        x = 250 + 550 * k
        canvas[100:100 + person.shape[0], x:x + person.shape[1]] = person
    assert static_backend.color_correction.needed(canvas)
    dets = static_backend.detect(frame_of(canvas))
    assert len(dets) == 2
    assert sorted(round(d.box[0] / 550) for d in dets) == [0, 1]


@needs_models
def test_the_front_people_of_bus_keep_all_identification_keypoints_under_a_cast(bus, static_backend):
    for image in (bus, underwater_cast(bus)):
        men = front_men(static_backend.detect(frame_of(image)))
        assert set(men) == set(photos.BUS_PEOPLE)
        # The black-coat man shows all 10 identification keypoints; the cream-coat
        # man's folded left arm and a knee are uncertain (visibility near 0.5).
        assert np.isfinite(men["black_coat"].keypoints[ID_INDICES, :2]).all()
        for det in men.values():
            kps = det.keypoints
            assert np.isfinite(kps[ID_INDICES, 0]).sum() >= 7
        for det in (men["black_coat"],):
            kps = det.keypoints
            y = {name: kps[KP[name], 1] for name in COCO_KEYPOINTS}
            assert y["nose"] < y["left_shoulder"] < y["left_hip"] < y["left_knee"] < y["left_ankle"]
            # Facing the camera: the person's left is on the image's right.
            assert kps[KP["left_hip"], 0] > kps[KP["right_hip"], 0]
        for det in men.values():
            kps = det.keypoints
            x0, y0, x1, y1 = det.box
            seen = np.isfinite(kps[:, 0])
            assert (kps[seen, 0] >= x0).all() and (kps[seen, 0] <= x1).all()


@needs_models
def test_detect_in_given_boxes(bus, static_backend):
    boxes = list(photos.BUS_PEOPLE.values())
    dets = static_backend.detect_in_boxes(frame_of(bus), boxes)
    assert len(dets) == 2
    for det, (x0, y0, x1, y1) in zip(dets, boxes):
        assert np.isfinite(det.keypoints[ID_INDICES, 0]).sum() >= 7
        hips = det.keypoints[[KP["left_hip"], KP["right_hip"]], :2].mean(axis=0)
        assert x0 < hips[0] < x1 and y0 < hips[1] < y1


@needs_models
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


@needs_models
def test_tracking_mode_follows_moving_people_with_few_detector_runs(bus):
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    backend = MediaPipePoseBackend(static_image_mode=False, pipelined=False, smooth_landmarks=False)
    x0, y0, x1, y1 = photos.BUS_PEOPLE["cream_coat"]
    person = bus[int(y0) - 20:int(y1) + 20, :int(x1) - 30]  # one man (plus a sliver at the edge)
    hips = []
    for i in range(12):
        canvas = np.full((720, 1280, 3), 80, np.uint8)
        x = 300 + 20 * i
        canvas[30:30 + person.shape[0], x:x + person.shape[1]] = person
        [det] = backend.detect(frame_of(canvas, i))
        hips.append(det.keypoints[[KP["left_hip"], KP["right_hip"]], 0].mean())
    # 12 frames at 30 fps: the detector ran for the first frame only (its
    # interval is 1 s), the landmarks followed the man.
    assert backend.detector_runs == 1
    backend.reset()  # a new, unrelated video: the person is found again from scratch
    assert len(backend.detect(frame_of(canvas, 0))) == 1 and backend.detector_runs == 2
    backend.close()
    slope, _ = np.polyfit(np.arange(12), hips, 1)
    assert slope == pytest.approx(20, abs=2)
    assert np.abs(np.diff(hips) - 20).max() < 8


def test_landmark_filter_steadies_a_still_person_and_follows_a_moving_one():
    from perception.pose.mediapipe_backend import LandmarkFilter

    rng = np.random.default_rng(0)
    base = np.column_stack([rng.uniform(0, 500, (39, 2)), np.full(39, 0.9)])
    still = LandmarkFilter(base, 0.0)
    out = [still(base + np.column_stack([rng.normal(0, 3, (39, 2)), np.zeros(39)]), i / 30, 500.0)
           for i in range(1, 60)]
    jitter = np.std([o[:, :2] - base[:, :2] for o in out[20:]], axis=0).mean()
    assert jitter < 1.5  # the input jitters by 3 px
    moving = LandmarkFilter(base, 0.0)
    for i in range(1, 30):  # 10 px a frame = 0.6 region sizes a second
        shifted = base.copy()
        shifted[:, 0] += 10 * i
        result = moving(shifted, i / 30, 500.0)
    assert np.abs(result[:, 0] - shifted[:, 0]).max() < 10  # lags by less than a frame's motion
    assert moving(shifted, 29 / 30, 500.0)[0, 0] == result[0, 0]  # the same frame again: unchanged
