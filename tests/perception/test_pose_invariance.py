"""The paper's invariance claims on a real photo, through the real pose backend.

ADRs of one person must stay close when the image is rescaled (distance
invariance) and when brightness, contrast and a blue-green underwater cast
change (photometric invariance, with colour correction on), and must differ
between two people more than one person's ADRs vary.

Photo: ``bus.jpg`` from the ultralytics wheel (two fully visible standing
men), fetched by tests/data/fetch_photos.sh. Each man is estimated on a
crop around his known box (``detect_in_boxes``).
As the robot does with a batch of frames, each condition takes the median
over a few slightly shifted crops (the same person in consecutive frames).

Distances are mean absolute differences of log-ADRs: 0.1 means the 45
ratios differ by about 10 % on average.
"""

import importlib.util

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)

from perception.features import adr
from perception.keypoints import ID_INDICES
from perception.pose.base import Frame
from perception.pose.color import underwater_cast

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(importlib.util.find_spec("mediapipe") is None,
                                 reason="mediapipe is not installed (optional pose extra)")]

#: A person's ADRs "stay close": within this log-ADR distance of the original.
INTRA_TOLERANCE = 0.12

#: Shifts of each crop's (x0, y0, x1, y1), as fractions of the box size.
CROP_JITTER = ((0, 0, 0, 0), (-0.04, -0.02, 0.04, 0.02), (0.03, 0.02, -0.03, -0.02),
               (-0.03, 0.03, 0, 0), (0, -0.03, 0.03, 0))


def _contrast(image, gain):
    """Contrast change about mid-gray."""
    return cv2.convertScaleAbs(image, alpha=gain, beta=128 * (1 - gain))


#: name → (image transform, the factor it scales the image by).
SCALES = {f"scale {s}": (lambda im, s=s: cv2.resize(im, None, fx=s, fy=s, interpolation=cv2.INTER_AREA), s)
          for s in (0.5, 0.75)}
PHOTOMETRIC = {
    "brighter": (lambda im: cv2.convertScaleAbs(im, alpha=1.0, beta=30), 1.0),
    "darker": (lambda im: cv2.convertScaleAbs(im, alpha=1.0, beta=-30), 1.0),
    "low contrast": (lambda im: _contrast(im, 0.7), 1.0),
    "high contrast": (lambda im: _contrast(im, 1.3), 1.0),
    "underwater cast": (underwater_cast, 1.0),
}
CONDITIONS = {"original": (lambda im: im, 1.0), **SCALES, **PHOTOMETRIC}


def distance(a, b):
    return float(np.mean(np.abs(a - b)))


@pytest.fixture(scope="module")
def log_adrs():
    """{(person, condition): median log-ADR (45,)} over the jittered crops."""
    path = photos.cached_photo("bus.jpg")
    if path is None:
        pytest.skip("tests/data/.cache/bus.jpg missing: run tests/data/fetch_photos.sh")
    from perception.pose.mediapipe_backend import MediaPipePoseBackend

    photo = cv2.imread(str(path))
    # The cream-coat man's folded arm scores about 0.5 visibility: keypoints
    # from 0.3 on count, as the pose filter's own keypoint threshold does.
    backend = MediaPipePoseBackend(static_image_mode=True, min_visibility=0.3)
    out = {}
    try:
        for condition, (transform, scale) in CONDITIONS.items():
            image = transform(photo)
            frame = Frame(0.0, image.shape[1], image.shape[0], image)
            for person, box in photos.BUS_PEOPLE.items():
                box = np.array(box) * scale
                size = np.tile(box[2:] - box[:2], 2)
                detections = backend.detect_in_boxes(frame, [box + np.array(j) * size for j in CROP_JITTER])
                kps = np.stack([d.keypoints for d in detections]) if detections else np.empty((0, 17, 3))
                complete = np.isfinite(kps[:, ID_INDICES, :2]).all(axis=(1, 2))
                assert complete.sum() >= 3, f"{person}, {condition}: all 10 keypoints in only " \
                                            f"{complete.sum()} of {len(CROP_JITTER)} crops"
                out[person, condition] = np.median(np.log(adr(kps[complete])), axis=0)
    finally:
        backend.close()
    return out


PEOPLE = ("cream_coat", "black_coat")


@pytest.mark.parametrize("condition", list(SCALES))
@pytest.mark.parametrize("person", PEOPLE)
def test_adrs_are_distance_invariant(log_adrs, person, condition):
    assert distance(log_adrs[person, condition], log_adrs[person, "original"]) < INTRA_TOLERANCE


@pytest.mark.parametrize("condition", list(PHOTOMETRIC))
@pytest.mark.parametrize("person", PEOPLE)
def test_adrs_are_photometry_invariant_with_colour_correction(log_adrs, person, condition):
    assert distance(log_adrs[person, condition], log_adrs[person, "original"]) < INTRA_TOLERANCE


def test_two_people_differ_more_than_one_person_varies(log_adrs):
    between = distance(log_adrs["cream_coat", "original"], log_adrs["black_coat", "original"])
    within = max(distance(log_adrs[p, c], log_adrs[p, "original"]) for p in PEOPLE for c in CONDITIONS)
    assert between > within
    # And every condition of each man is nearer his own original than the other man's.
    for person, other in (PEOPLE, PEOPLE[::-1]):
        for condition in CONDITIONS:
            own = distance(log_adrs[person, condition], log_adrs[person, "original"])
            cross = distance(log_adrs[person, condition], log_adrs[other, "original"])
            assert own < cross, (person, condition, own, cross)
