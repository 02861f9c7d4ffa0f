"""Underwater colour correction: gray world, stretch, CLAHE, the synthetic cast,
and ``auto`` mode's cast detection measured on real photos and water-cast
copies of them (skipped without the photos: tests/data/fetch_photos.sh)."""

import cv2
import numpy as np
import pytest

import photos  # tests/data (pytest pythonpath)

from perception.pose.color import (CAST_THRESHOLD, ColorCorrection, channel_imbalance, resolve_color_correction,
                                   underwater_cast)


def scene(seed=0, shape=(120, 160)):
    """A colourful, roughly gray-on-average test image (BGR uint8)."""
    rng = np.random.default_rng(seed)
    img = rng.integers(30, 226, size=(shape[0] // 8, shape[1] // 8, 3)).astype(np.uint8)
    return cv2.resize(img, (shape[1], shape[0]), interpolation=cv2.INTER_NEAREST)


def channel_means(img):
    return img.reshape(-1, 3).mean(axis=0)


def test_underwater_cast_removes_red_most_and_adds_haze():
    img = scene()
    cast = underwater_cast(img)
    b, g, r = channel_means(cast)
    assert r < g < b
    assert r < 0.35 * channel_means(img)[2]
    # Haze lifts the blacks: a black image turns blue-green, not black.
    black = underwater_cast(np.zeros((4, 4, 3), np.uint8))
    assert black[..., 0].min() > 30 and black[..., 2].max() < 10


def test_gray_world_balances_channel_means_of_a_cast_image():
    cast = underwater_cast(scene(1), haze=0.0)
    corrected = ColorCorrection().apply(cast)
    means = channel_means(corrected)
    assert np.ptp(means) < 0.05 * means.mean()
    assert np.ptp(channel_means(cast)) > 0.5 * channel_means(cast).mean()


def test_gray_world_leaves_a_balanced_image_nearly_unchanged():
    img = np.full((50, 60, 3), 128, np.uint8)
    img[::2] = 100
    out = ColorCorrection().apply(img)
    assert np.abs(out.astype(int) - img).max() <= 1


def test_gain_is_capped_so_a_missing_channel_is_not_blown_up():
    img = scene(2)
    img[..., 2] = 1  # red almost gone
    out = ColorCorrection(max_gain=4.0).apply(img)
    assert out[..., 2].max() <= 4 + 1
    table = ColorCorrection(max_gain=4.0).lookup_table(img)
    assert table.shape == (256, 1, 3) and table.dtype == np.uint8


def test_the_detector_copy_is_equalized_spreading_what_haze_squeezed():
    img = scene(3)
    cast = underwater_cast(img)
    correction = ColorCorrection(mode="on")
    assert (correction.method, correction.detector_method) == ("gray_world", "equalize")
    for_detector = correction.apply(cast, for_detector=True)
    assert not np.array_equal(for_detector, correction.apply(cast))
    means = channel_means(for_detector)
    assert np.ptp(means) < 0.08 * means.mean() < np.ptp(channel_means(cast))
    for c in range(3):
        # Each channel spans the whole range again (red came in at a tenth of it),
        # its levels in their order, so the scene is still the scene.
        assert for_detector[..., c].min() == 0 and for_detector[..., c].max() >= 250
        assert np.corrcoef(for_detector[..., c].ravel().astype(float), img[..., c].ravel().astype(float))[0, 1] > 0.9
    with pytest.raises(ValueError, match="retinex"):
        ColorCorrection(detector_method="retinex")


def test_stretch_removes_haze_offset():
    img = scene(3)
    hazy = underwater_cast(img, red=0.6, green=0.8, blue=0.9, haze=0.4)
    corrected = ColorCorrection(mode="on", method="stretch").apply(hazy)
    for c in range(3):
        assert np.percentile(corrected[..., c], 1) <= 5
        assert np.percentile(corrected[..., c], 99) >= 250
    # Correlation with the original survives the cast and the correction.
    assert np.corrcoef(corrected.reshape(-1).astype(float), img.reshape(-1).astype(float))[0, 1] > 0.9


def test_clahe_raises_local_contrast_of_a_flat_image():
    rng = np.random.default_rng(4)
    flat = (120 + rng.integers(-6, 7, size=(96, 96, 1))).repeat(3, axis=2).astype(np.uint8)
    out = ColorCorrection(mode="on", method="none", clahe=True).apply(flat)
    assert out.std() > 1.5 * flat.std()
    # auto: a gray image has no cast, so nothing (not even CLAHE) is applied.
    assert np.array_equal(ColorCorrection(method="none", clahe=True).apply(flat), flat)


def test_method_none_without_clahe_copies():
    img = scene(5)
    out = ColorCorrection(method="none").apply(img)
    assert np.array_equal(out, img) and out is not img


def test_out_buffer_is_reused_and_input_untouched():
    img = underwater_cast(scene(6))
    before = img.copy()
    buf = np.empty_like(img)
    out = ColorCorrection(clahe=True).apply(img, out=buf)
    assert out is buf
    assert np.array_equal(img, before)


@pytest.mark.parametrize("kwargs", [dict(method="retinex"), dict(max_gain=0.5),
                                    dict(stretch_percentiles=(50, 10)), dict(clahe_tiles=0)])
def test_bad_parameters_are_rejected(kwargs):
    with pytest.raises(ValueError):
        ColorCorrection(**kwargs)


def test_bad_image_is_rejected():
    with pytest.raises(ValueError, match="BGR uint8"):
        ColorCorrection().apply(np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError, match="BGR uint8"):
        ColorCorrection().apply(np.zeros((4, 4, 3), np.float32))


def test_resolve_color_correction():
    assert resolve_color_correction("auto") == ColorCorrection()
    assert resolve_color_correction(True) == ColorCorrection(mode="on") == resolve_color_correction("on")
    assert resolve_color_correction("off") is None
    assert resolve_color_correction(False) is None
    assert resolve_color_correction(None) is None
    custom = ColorCorrection(clahe=True)
    assert resolve_color_correction(custom) is custom
    assert resolve_color_correction({"method": "stretch"}).method == "stretch"
    with pytest.raises(TypeError):
        resolve_color_correction("yes")


@pytest.mark.parametrize("kwargs", [dict(mode="sometimes"), dict(mode="off"), dict(cast_threshold=0.5)])
def test_bad_modes_are_rejected(kwargs):
    with pytest.raises(ValueError):
        ColorCorrection(**kwargs)


def real_photos():
    found = {name: photos.cached_photo(name) for name in photos.PEOPLE_COUNT}
    if any(path is None for path in found.values()):
        pytest.skip("real photos missing: run tests/data/fetch_photos.sh")
    return {name: cv2.imread(str(path)) for name, path in found.items()}


#: Water casts of the real photos: the default, a mild one and strong ones.
CASTS = {"default": {}, "mild": dict(red=0.5, green=0.85, blue=0.95, haze=0.1),
         "deep": dict(red=0.05, green=0.6, blue=0.9, haze=0.3), "green": dict(red=0.3, green=0.9, blue=0.6)}


def test_auto_mode_leaves_real_photos_alone_and_corrects_their_water_casts():
    auto = ColorCorrection()
    for name, image in real_photos().items():
        # bus.jpg 1.02, zidane.jpg (warm indoor light) 1.35: no cast, no correction.
        assert channel_imbalance(image) < CAST_THRESHOLD, name
        for variant in (image, cv2.convertScaleAbs(image, alpha=0.7), cv2.convertScaleAbs(image, alpha=1.3)):
            assert not auto.needed(variant)
            assert np.array_equal(auto.apply(variant), variant)
            assert auto.lookup_table(variant) is None
        for cast_name, params in CASTS.items():
            cast = underwater_cast(image, **params)
            assert channel_imbalance(cast) >= CAST_THRESHOLD, (name, cast_name)
            assert auto.needed(cast)
            corrected = auto.apply(cast)
            # Corrected: the channel balance is much nearer gray (the gain cap
            # of 4 leaves some of a red transmission of 0.05), as "on" does.
            assert channel_imbalance(corrected) - 1 < min(1.0, 0.5 * (channel_imbalance(cast) - 1)), (name, cast_name)
            assert np.array_equal(corrected, ColorCorrection(mode="on").apply(cast))


def test_on_mode_corrects_even_a_photo_without_cast():
    image = real_photos()["zidane.jpg"]
    forced = ColorCorrection(mode="on").apply(image)
    assert not np.array_equal(forced, image)
    assert channel_imbalance(forced) < channel_imbalance(image)
