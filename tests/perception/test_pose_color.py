"""Underwater colour correction: gray world, stretch, CLAHE, the synthetic cast."""

import cv2
import numpy as np
import pytest

from perception.pose.color import ColorCorrection, resolve_color_correction, underwater_cast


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


def test_stretch_removes_haze_offset():
    img = scene(3)
    hazy = underwater_cast(img, red=0.6, green=0.8, blue=0.9, haze=0.4)
    corrected = ColorCorrection(method="stretch").apply(hazy)
    for c in range(3):
        assert np.percentile(corrected[..., c], 1) <= 5
        assert np.percentile(corrected[..., c], 99) >= 250
    # Correlation with the original survives the cast and the correction.
    assert np.corrcoef(corrected.reshape(-1).astype(float), img.reshape(-1).astype(float))[0, 1] > 0.9


def test_clahe_raises_local_contrast_of_a_flat_image():
    rng = np.random.default_rng(4)
    flat = (120 + rng.integers(-6, 7, size=(96, 96, 1))).repeat(3, axis=2).astype(np.uint8)
    out = ColorCorrection(method="none", clahe=True).apply(flat)
    assert out.std() > 1.5 * flat.std()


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
    assert resolve_color_correction(True) == ColorCorrection()
    assert resolve_color_correction(False) is None
    assert resolve_color_correction(None) is None
    custom = ColorCorrection(clahe=True)
    assert resolve_color_correction(custom) is custom
    assert resolve_color_correction({"method": "stretch"}).method == "stretch"
    with pytest.raises(TypeError):
        resolve_color_correction("yes")
