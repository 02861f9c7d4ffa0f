"""Anthropometric distances and ratios: order, names, invariance."""

import numpy as np
import pytest

from perception.features import ADR_NAMES, ADR_PAIRS, AD_NAMES, NUM_ADRS, adr, anthropometric_distances
from perception.keypoints import KP

import learning_fakes as fakes


def test_ad_order_is_documented_order():
    assert AD_NAMES == ("shoulder_width", "hip_width", "left_upper_arm", "right_upper_arm",
                        "left_forearm", "right_forearm", "left_thigh", "right_thigh",
                        "left_shoulder_to_hip", "right_shoulder_to_hip")


def test_45_unique_pairs_named():
    assert NUM_ADRS == 45 and len(ADR_PAIRS) == 45 and len(set(ADR_PAIRS)) == 45
    assert all(i < j for i, j in ADR_PAIRS)
    assert ADR_NAMES[0] == "shoulder_width/hip_width"
    assert ADR_NAMES[-1] == "left_shoulder_to_hip/right_shoulder_to_hip"
    assert len(set(ADR_NAMES)) == 45


def test_distances_measure_the_right_segments():
    kps = np.zeros((1, 17, 3))
    kps[..., 2] = 1.0
    kps[0, KP["left_shoulder"], :2] = (10, 0)
    kps[0, KP["right_shoulder"], :2] = (-10, 0)
    kps[0, KP["left_elbow"], :2] = (10, 30)
    kps[0, KP["left_wrist"], :2] = (13, 34)
    kps[0, KP["left_hip"], :2] = (5, 50)
    kps[0, KP["right_hip"], :2] = (-5, 50)
    kps[0, KP["left_knee"], :2] = (5, 90)
    ad = anthropometric_distances(kps)[0]
    assert ad[AD_NAMES.index("shoulder_width")] == pytest.approx(20)
    assert ad[AD_NAMES.index("hip_width")] == pytest.approx(10)
    assert ad[AD_NAMES.index("left_upper_arm")] == pytest.approx(30)
    assert ad[AD_NAMES.index("left_forearm")] == pytest.approx(5)
    assert ad[AD_NAMES.index("left_thigh")] == pytest.approx(40)
    assert ad[AD_NAMES.index("left_shoulder_to_hip")] == pytest.approx(np.hypot(5, 50))


def test_adr_from_keypoints_equals_adr_from_distances():
    kps = fakes.poses(fakes.subject_bodies(1, np.random.default_rng(0))[0], 20, np.random.default_rng(1))
    ads = anthropometric_distances(kps)
    ratios = adr(kps)
    assert ratios.shape == (20, 45)
    np.testing.assert_array_equal(ratios, adr(ads))
    for col, (i, j) in enumerate(ADR_PAIRS):
        np.testing.assert_allclose(ratios[:, col], ads[:, i] / ads[:, j])


@pytest.mark.parametrize("scale", [0.1, 0.37, 1.0, 3.0, 250.0])
def test_adrs_invariant_to_image_scale_and_translation(scale):
    rng = np.random.default_rng(7)
    kps = fakes.poses(fakes.subject_bodies(1, rng)[0], 50, rng)
    moved = kps.copy()
    shift = rng.uniform(-5000, 5000, size=(50, 1, 2))
    moved[..., :2] = kps[..., :2] * scale + shift
    np.testing.assert_allclose(adr(moved), adr(kps), rtol=1e-9, atol=0)


def test_adrs_change_with_body_proportions():
    rng = np.random.default_rng(0)
    a, b = fakes.subject_bodies(2, rng)
    assert not np.allclose(adr(fakes.poses(a, 1, rng, noise=0.0)), adr(fakes.poses(b, 1, rng, noise=0.0)))


def test_single_pose_and_bad_shapes():
    kps = fakes.poses(fakes.subject_bodies(1, np.random.default_rng(0))[0], 1, np.random.default_rng(0))
    assert adr(kps[0]).shape == (1, 45)
    assert anthropometric_distances(kps[0]).shape == (1, 10)
    with pytest.raises(ValueError):
        adr(np.zeros((3, 12)))
    with pytest.raises(ValueError):
        anthropometric_distances(np.zeros((3, 16, 3)))


def test_missing_keypoint_gives_nan_not_a_number():
    kps = fakes.poses(fakes.subject_bodies(1, np.random.default_rng(0))[0], 2, np.random.default_rng(0))
    kps[0, KP["left_wrist"]] = (np.nan, np.nan, 0.0)
    ratios = adr(kps)
    assert np.isnan(ratios[0]).any() and np.isfinite(ratios[1]).all()
