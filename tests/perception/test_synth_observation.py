"""The pose-estimator observation model: noise scale, failure rates, boxes."""

import dataclasses

import numpy as np
import pytest

from perception.keypoints import COCO_OKS_SIGMAS, FLIP_INDEX, KP
from perception.observation import ObservationModel, SWAP_PAIRS, person_box, person_scale_px

QUIET = ObservationModel(noise_scale=0.2, pixel_noise=0.0, fast_arm_rate=0, swap_rate=0,
                         pair_swap_rate=0, miss_rate=0, garbage_rate=0)


def standing_pixels(n, scale=1.0, rng=None):
    """A crude upright person, ``scale`` pixels per 'unit', jittered per pose."""
    rng = rng or np.random.default_rng(0)
    base = np.array([
        [0, -80], [4, -83], [-4, -83], [8, -81], [-8, -81], [20, -60], [-20, -60],
        [24, -30], [-24, -30], [26, -5], [-26, -5], [10, 0], [-10, 0], [11, 45], [-11, 45],
        [12, 90], [-12, 90]], dtype=float)
    return 500 + scale * base[None] + rng.normal(0, 0.01, (n, 17, 2))


def test_noise_sd_follows_oks_sigmas_and_scales_with_person_size():
    rng = np.random.default_rng(0)
    n = 20000
    small, large = standing_pixels(n, 1.0), standing_pixels(n, 4.0)
    s_small, s_large = np.full(n, 50.0), np.full(n, 200.0)
    err_small = QUIET.observe(small, s_small, rng)[..., :2] - small
    err_large = QUIET.observe(large, s_large, rng)[..., :2] - large
    sd_small, sd_large = err_small.std(axis=(0, 2)), err_large.std(axis=(0, 2))
    assert np.allclose(sd_large / sd_small, 4.0, rtol=0.05)
    assert np.allclose(sd_small, 0.2 * 2 * COCO_OKS_SIGMAS * 50.0, rtol=0.05)
    # Hips are noisier than eyes, as annotators are.
    assert sd_small[KP["left_hip"]] > 3 * sd_small[KP["left_eye"]]


def test_pixel_noise_floor_adds_in_quadrature():
    model = dataclasses.replace(QUIET, noise_scale=0.0, pixel_noise=2.0)
    px = standing_pixels(20000)
    err = model.observe(px, np.full(len(px), 100.0), np.random.default_rng(1))[..., :2] - px
    assert err.std() == pytest.approx(2.0, rel=0.03)


def test_failures_occur_at_their_configured_rates():
    model = ObservationModel(fast_arm_rate=0.1, swap_rate=0.05, pair_swap_rate=0.08,
                             miss_rate=0.03, garbage_rate=0.04)
    n = 40000
    px = standing_pixels(n)
    kps, ev = model.observe(px, np.full(n, 60.0), np.random.default_rng(2), return_events=True)
    assert ev["fast_arm"].mean() == pytest.approx(0.1, abs=0.006)
    assert ev["swap"].mean() == pytest.approx(0.05, abs=0.005)
    assert (ev["swapped_pair"] >= 0).mean() == pytest.approx(0.08, abs=0.005)
    assert ev["garbage"].mean() == pytest.approx(0.04, abs=0.005)
    missing = np.isnan(kps[..., 0])
    assert missing.mean() == pytest.approx(0.03, abs=0.003)
    assert (kps[missing, 2] == 0).all() and np.isnan(kps[missing, 1]).all()
    assert (missing == ev["missed"]).all()
    # A fast arm throws the wrist far off; its score drops.
    rows = ev["fast_arm"][:, 0] & ~ev["garbage"] & ~ev["swap"] & (ev["swapped_pair"] < 0) \
        & ~missing[:, KP["left_wrist"]]
    thrown = np.linalg.norm(kps[rows, KP["left_wrist"], :2] - px[rows, KP["left_wrist"]], axis=-1)
    assert (thrown > 0.1 * 60).mean() > 0.95
    calm = ~ev["fast_arm"][:, 0] & ~ev["garbage"] & ~ev["swap"] & (ev["swapped_pair"] < 0) \
        & ~missing[:, KP["left_wrist"]]
    assert kps[rows, KP["left_wrist"], 2].mean() < kps[calm, KP["left_wrist"], 2].mean() - 0.2


def test_a_whole_body_swap_mirrors_the_labels():
    model = dataclasses.replace(QUIET, noise_scale=0.0, swap_rate=1.0)
    px = standing_pixels(3)
    kps = model.observe(px, np.full(3, 60.0), np.random.default_rng(0))
    assert np.allclose(kps[..., :2], px[:, FLIP_INDEX])
    assert kps[0, KP["left_shoulder"], 0] < kps[0, KP["right_shoulder"], 0]


def test_a_pair_swap_exchanges_one_left_right_pair():
    model = dataclasses.replace(QUIET, noise_scale=0.0, pair_swap_rate=1.0)
    px = standing_pixels(200)
    kps, ev = model.observe(px, np.full(200, 60.0), np.random.default_rng(0), return_events=True)
    changed = ~np.isclose(kps[..., 0], px[..., 0])
    assert (changed.sum(1) == 2).all()
    for i in range(20):
        left, right = SWAP_PAIRS[ev["swapped_pair"][i]]
        assert changed[i, left] and changed[i, right]
    assert len(set(ev["swapped_pair"].tolist())) == len(SWAP_PAIRS)


def test_invisible_points_stay_missing_and_garbage_stays_in_the_box():
    model = dataclasses.replace(QUIET, garbage_rate=1.0)
    px = standing_pixels(100)
    px[:, KP["left_ankle"]] = np.nan  # out of the image
    kps = model.observe(px, np.full(100, 60.0), np.random.default_rng(0))
    assert np.isnan(kps[:, KP["left_ankle"], :2]).all() and (kps[:, KP["left_ankle"], 2] == 0).all()
    box = person_box(px)
    inside = (kps[..., 0] >= box[:, None, 0]) & (kps[..., 0] <= box[:, None, 2])
    assert inside[:, [k for k in range(17) if k != KP["left_ankle"]]].all()
    assert np.nanmean(kps[..., 2]) < 0.5  # scattered points get low scores


def test_observe_is_deterministic_for_a_seed_and_checks_its_input():
    px = standing_pixels(50)
    model = ObservationModel()
    a = model.observe(px, np.full(50, 60.0), np.random.default_rng(5))
    b = model.observe(px, np.full(50, 60.0), np.random.default_rng(5))
    assert np.array_equal(a, b, equal_nan=True)
    with pytest.raises(ValueError, match="17, 2"):
        model.observe(px[:, :10], np.full(50, 60.0), np.random.default_rng(0))
    with pytest.raises(ValueError, match="miss_rate"):
        ObservationModel(miss_rate=1.5)


def test_person_box_and_scale():
    kps = np.full((2, 17, 3), np.nan)
    kps[0, :3] = [[10, 20, 0.9], [30, 5, 0.8], [20, 40, 0.0]]  # the last has score 0: ignored
    assert np.allclose(person_box(kps)[0], [10, 5, 30, 20])
    assert np.isnan(person_box(kps)[1]).all()
    assert np.allclose(person_box(kps[..., :2])[0], [10, 5, 30, 40])
    assert np.allclose(person_box(kps, margin=0.5)[0], [0, -2.5, 40, 27.5])
    s = person_scale_px(1.75, np.array([2.0, 4.0]), 1000.0)
    assert s[0] == pytest.approx(2 * s[1]) and s[0] == pytest.approx(np.sqrt(0.18) * 875)
