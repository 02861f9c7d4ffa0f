"""The paper's 11 pose-filter rules and the completeness check, one by one."""

import numpy as np
import pytest

from perception.features import adr
from perception.filtering import RULES, PoseFilter
from perception.keypoints import KP, empty_keypoints
from perception.params import FilterParams


def pose(sw=120.0, hw=70.0, torso_h=180.0, upper=(116.0, 116.0), fore=(90.0, 90.0),
         thigh=(160.0, 160.0), knee_gap=80.0, origin=(200.0, 100.0)):
    """One frontal pose with arms hanging straight down; y grows downward.

    The subject's left side is on the image's right (they face the camera).
    Defaults pass every rule: torso side ≈ 181.7, upper/forearm ≈ 1.29,
    torso/shoulder ≈ 1.51, torso/thigh ≈ 1.14.
    """
    kps = empty_keypoints(1)[0]
    ox, oy = origin
    for side, sign, k in (("left", 1.0, 0), ("right", -1.0, 1)):
        sh = np.array([ox + sign * sw / 2, oy])
        el = sh + [0.0, upper[k]]
        wr = el + [0.0, fore[k]]
        hip = np.array([ox + sign * hw / 2, oy + torso_h])
        dx = sign * (knee_gap - hw) / 2
        kn = hip + [dx, np.sqrt(thigh[k] ** 2 - dx ** 2)]
        for name, xy in (("shoulder", sh), ("elbow", el), ("wrist", wr), ("hip", hip), ("knee", kn)):
            kps[KP[f"{side}_{name}"]] = (*xy, 0.9)
    kps[KP["nose"]] = (ox, oy - 60, 0.9)
    return kps


def failed_rules(kps, params=FilterParams()):
    report = PoseFilter(params).evaluate(np.asarray(kps)[None] if np.ndim(kps) == 2 else kps)
    return {name for name, ok in zip(report.rules, report.passed[0]) if not ok}


def test_rules_are_the_papers_eleven_plus_completeness():
    assert len(RULES) == 12 and RULES[0] == "missing_keypoint"
    assert len(set(RULES)) == 12


def test_clean_pose_passes_every_rule():
    assert failed_rules(pose()) == set()


@pytest.mark.parametrize("kwargs, rule", [
    (dict(thigh=(160.0, 100.0)), "thighs_similar"),
    (dict(fore=(75.0, 110.0)), "forearms_similar"),
    (dict(fore=(135.0, 135.0)), "upper_arm_longer_than_forearm"),
    (dict(upper=(116.0, 116.0), fore=(60.0, 60.0)), "upper_arm_longer_than_forearm"),
    (dict(thigh=(85.0, 85.0)), "torso_under_twice_thigh"),
    (dict(upper=(190.0, 190.0), fore=(150.0, 150.0)), "torso_longer_than_arm"),
    (dict(sw=200.0), "torso_longer_than_shoulder_width"),
])
def test_each_geometric_rule_rejects_alone(kwargs, rule):
    assert failed_rules(pose(**kwargs)) == {rule}


@pytest.mark.parametrize("params, rule", [
    (FilterParams(hw_min=80.0), "hip_width_min"),
    (FilterParams(k_th=90.0), "knee_distance_min"),
    (FilterParams(sw_min=130.0), "shoulder_width_min"),
    (FilterParams(torso_to_shoulder_min=1.6), "torso_longer_than_shoulder_width"),
    (FilterParams(torso_to_thigh_max=1.1), "torso_under_twice_thigh"),
    (FilterParams(similar_tolerance=0.0), "thighs_similar"),
])
def test_thresholds_come_from_filter_params(params, rule):
    kps = pose(thigh=(160.0, 159.0))
    assert rule in failed_rules(kps, params)
    assert failed_rules(kps) == set()


def test_default_pixel_thresholds_are_the_papers():
    p = FilterParams()
    assert (p.hw_min, p.k_th, p.sw_min) == (10.0, 10.0, 10.0)
    # a tiny (far) person: hip width 7 px, knee gap 8 px, shoulder width 12 px
    small = pose(sw=12.0, hw=7.0, torso_h=18.0, upper=(11.6, 11.6), fore=(9.0, 9.0),
                 thigh=(16.0, 16.0), knee_gap=8.0)
    assert failed_rules(small) == {"hip_width_min", "knee_distance_min"}


def test_upside_down_pose_fails_the_ordering_rules_only():
    kps = pose()
    flipped = kps.copy()
    flipped[:, 1] = 1000.0 - flipped[:, 1]  # y grows downward: hips now above shoulders
    assert failed_rules(flipped) == {"hips_below_shoulders", "knees_below_hips"}


def test_one_hip_above_its_shoulder_is_rejected():
    kps = pose()
    kps[KP["right_hip"], 1] = kps[KP["right_shoulder"], 1] - 1.0
    assert "hips_below_shoulders" in failed_rules(kps)


def test_one_knee_above_its_hip_is_rejected():
    kps = pose()
    kps[KP["left_knee"], 1] = kps[KP["left_hip"], 1] - 5.0
    assert "knees_below_hips" in failed_rules(kps)


@pytest.mark.parametrize("joint", ["left_shoulder", "right_elbow", "left_wrist", "right_hip", "left_knee"])
def test_missing_id_keypoint_rejects(joint):
    kps = pose()
    kps[KP[joint]] = (np.nan, np.nan, 0.0)
    report = PoseFilter().evaluate(kps[None])
    assert not report.mask[0]
    assert report.rejections["missing_keypoint"] == 1
    # geometric rules are not counted for an incomplete pose
    assert sum(v for k, v in report.rejections.items() if k != "missing_keypoint") == 0
    assert report.sole_rejections["missing_keypoint"] == 1


def test_zero_score_counts_as_missing():
    kps = pose()
    kps[KP["left_elbow"], 2] = 0.0
    assert failed_rules(kps) == set(RULES)  # unverifiable: every rule recorded failed


def test_face_and_ankles_are_not_needed():
    kps = pose()
    kps[KP["nose"]] = (np.nan, np.nan, 0.0)
    assert failed_rules(kps) == set()


def test_batch_report_counts_and_mask():
    batch = np.stack([pose(), pose(thigh=(160.0, 100.0)), pose(thigh=(85.0, 85.0)), pose()])
    batch[3, KP["left_knee"]] = (np.nan, np.nan, 0.0)
    f = PoseFilter()
    report = f.evaluate(batch)
    assert report.mask.tolist() == [True, False, False, False]
    assert np.array_equal(f.mask(batch), report.mask)
    assert report.n_total == 4 and report.n_kept == 1
    assert report.rejections["thighs_similar"] == 1
    assert report.rejections["torso_under_twice_thigh"] == 1
    assert report.rejections["missing_keypoint"] == 1
    assert report.passed.shape == (4, len(RULES))
    text = report.summary()
    assert "kept 1 of 4" in text and "thighs_similar" in text
    assert report.to_dict()["rejected_by_rule"]["missing_keypoint"] == 1


def test_kept_poses_always_give_finite_adrs():
    rng = np.random.default_rng(3)
    batch = np.repeat(pose()[None], 2000, axis=0)
    batch[..., :2] += rng.normal(0, 40, size=batch[..., :2].shape)  # wild noise
    batch[rng.random(2000) < 0.1, KP["left_wrist"]] = (np.nan, np.nan, 0.0)
    batch[:5, :, :2] = 50.0  # degenerate: all points on one spot
    mask = PoseFilter().mask(batch)
    assert 0 < mask.sum() < 2000
    assert not mask[:5].any()
    assert np.isfinite(adr(batch[mask])).all()
