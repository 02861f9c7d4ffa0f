"""Confidence calibration: temperature scaling, its cap, ECE; the window statistics and heads."""

import numpy as np
import pytest

from perception.calibration import (TemperatureScaling, expected_calibration_error, negative_log_likelihood,
                                    reliability, softmax, temperature_at)
from perception.windows import random_windows, window_statistics


def calibrated_case(n: int, classes: int, rng, scale: float = 1.0):
    """Logits whose softmax is the true class probability (labels drawn from it), then scaled."""
    logits = rng.normal(0, 2.0, (n, classes))
    p = softmax(logits)
    truth = (rng.random(n)[:, None] > np.cumsum(p, axis=1)).sum(axis=1)
    return scale * logits, truth


def test_a_perfectly_calibrated_case_keeps_temperature_one_and_a_low_ece():
    rng = np.random.default_rng(0)
    logits, truth = calibrated_case(20000, 5, rng)
    scaling = TemperatureScaling().fit(logits, truth)
    assert scaling.temperature_ == pytest.approx(1.0, abs=0.05)
    posterior = scaling.predict_proba(logits)
    ece = expected_calibration_error(posterior.max(axis=1), posterior.argmax(axis=1) == truth)
    assert ece < 0.02


def test_an_overconfident_case_is_cooled_to_its_true_temperature():
    rng = np.random.default_rng(1)
    logits, truth = calibrated_case(20000, 5, rng, scale=3.0)  # three times too sharp
    raw = softmax(logits)
    before = expected_calibration_error(raw.max(axis=1), raw.argmax(axis=1) == truth)
    scaling = TemperatureScaling().fit(logits, truth)
    assert scaling.temperature_ == pytest.approx(3.0, rel=0.05)
    after = scaling.predict_proba(logits)
    assert before > 0.15
    assert expected_calibration_error(after.max(axis=1), after.argmax(axis=1) == truth) < 0.02
    assert negative_log_likelihood(logits, truth, scaling.temperature_) < negative_log_likelihood(logits, truth)


def test_all_right_windows_cannot_certify_confidence_one():
    rng = np.random.default_rng(2)
    logits = rng.normal(0, 1, (98, 3))
    truth = logits.argmax(axis=1)  # every window right: the NLL alone would send T to 0
    scaling = TemperatureScaling().fit(logits, truth)
    mean_confidence = scaling.predict_proba(logits).max(axis=1).mean()
    assert mean_confidence == pytest.approx(99 / 100, abs=1e-6)  # Laplace: (98 + 1) / (98 + 2)


def shared_offset_windows(n_windows: int, frames: int, rng, classes: int = 4, offset_sd: float = 0.6):
    """Summed per-frame Gaussian log-likelihoods of windows whose frames share one offset.

    Class means 1 apart on a line, unit frame noise, and per window an offset
    common to all its frames (a person's posture of the day): the naive sum
    treats the frames as independent, so its confidence outgrows its accuracy
    as the window lengthens."""
    means = np.arange(classes, dtype=float)
    truth = rng.integers(0, classes, n_windows)
    x = (means[truth] + rng.normal(0, offset_sd, n_windows))[:, None] + rng.normal(0, 1, (n_windows, frames))
    logits = -0.5 * ((x[:, :, None] - means) ** 2).sum(axis=1)
    return logits, truth


def test_temperatures_fitted_per_window_length_keep_long_windows_calibrated():
    rng = np.random.default_rng(5)
    fitted, held = {}, {}
    for n in (50, 100, 200):
        fitted[n] = TemperatureScaling().fit(*shared_offset_windows(4000, n, rng)).temperature_
        held[n] = shared_offset_windows(4000, n, rng)
    # shared offsets: the evidence of n frames grows more slowly than n, so the temperature grows
    assert fitted[50] < fitted[100] < fitted[200]

    def ece(n, temperature):
        logits, truth = held[n]
        posterior = softmax(logits / temperature)
        return expected_calibration_error(posterior.max(axis=1), posterior.argmax(axis=1) == truth)

    assert ece(200, fitted[50]) > 0.05  # F's temperature on 4F frames: over-confident
    assert ece(200, fitted[200]) < 0.03
    # between calibrated lengths, the interpolated temperature is calibrated too
    lengths, temps = (50, 200), (fitted[50], fitted[200])
    assert ece(100, temperature_at(lengths, temps, 100)) < 0.03


def test_temperature_at_interpolates_in_log_and_extrapolates_sums():
    lengths, temps = (50, 100, 200), (2.0, 4.0, 16.0)
    assert temperature_at(lengths, temps, 100) == pytest.approx(4.0)
    assert temperature_at(lengths, temps, 50 * 2 ** 0.5) == pytest.approx(2.0 * 2 ** 0.5)  # log-log line
    assert temperature_at(lengths, temps, 150) == pytest.approx(4.0 * 4 ** (np.log(1.5) / np.log(2)))
    assert temperature_at(lengths, temps, 10) == pytest.approx(2.0)  # shorter: the first length's
    assert temperature_at(lengths, temps, 400) == pytest.approx(16.0)  # longer: the last length's ...
    assert temperature_at(lengths, temps, 400, additive=True) == pytest.approx(32.0)  # ... grown for a sum
    assert temperature_at((50,), (3.0,), 120) == pytest.approx(3.0)
    with pytest.raises(ValueError, match="equal-length"):
        temperature_at((50, 100), (1.0,), 60)


def test_reliability_bins_and_ece_of_known_cases():
    confidence = np.array([0.95] * 10 + [0.55] * 10)
    correct = np.array([True] * 5 + [False] * 5 + [True] * 10)
    table = reliability(confidence, correct, bins=10)
    assert [(r["count"], r["accuracy"]) for r in table] == [(10, 1.0), (10, 0.5)]
    assert expected_calibration_error(confidence, correct) == pytest.approx((10 * 0.45 + 10 * 0.45) / 20)
    with pytest.raises(ValueError, match="logits"):
        TemperatureScaling().fit(np.zeros((3, 2)), np.zeros(4, dtype=int))


def test_window_statistics_are_median_and_scaled_mad():
    rng = np.random.default_rng(3)
    frames = rng.normal(5.0, 2.0, (4, 4000, 3))
    stats = window_statistics(frames)
    assert stats.shape == (4, 6)
    np.testing.assert_allclose(stats[:, :3], 5.0, atol=0.15)
    np.testing.assert_allclose(stats[:, 3:], 2.0, atol=0.15)  # MAD x 1.4826 estimates the SD
    frames[:, :100] = 1e6  # 2.5 % wild frames barely move either
    np.testing.assert_allclose(window_statistics(frames)[:, :3], 5.0, atol=0.3)


def test_random_windows_stay_in_their_group_and_bootstrap_by_default():
    rng = np.random.default_rng(4)
    groups = np.repeat(["a", "b", "c"], [80, 30, 60])
    idx, owner = random_windows(groups, 50, 7, rng)
    assert idx.shape == (21, 50) and list(owner) == ["a"] * 7 + ["b"] * 7 + ["c"] * 7
    assert (groups[idx] == owner[:, None]).all()
    distinct, _ = random_windows(groups, 50, 7, rng, replace=False)
    a_rows = distinct[:7]
    assert all(len(set(row)) == 50 for row in a_rows)  # "a" has 80 rows: 50 distinct each


def test_window_head_matches_scikit_learn_on_the_same_windows():
    """The ``window`` method's KNN head is scikit-learn's KNN on the same window statistics."""
    from sklearn.neighbors import KNeighborsClassifier

    from perception.classifiers import ADRClassifier, KNNClassifier
    from perception.identify import window_posterior

    rng = np.random.default_rng(5)
    centres = rng.uniform(0.5, 2.0, (3, 45))
    X = np.concatenate([c * np.exp(0.2 * rng.normal(size=(120, 45))) for c in centres])
    y = np.repeat(["a", "b", "c"], 120)
    model = ADRClassifier(KNNClassifier(5), name="Diver_KNN", window_head=KNNClassifier(5),
                          window_frames=20, window_samples=30, seed=7).fit(X, y)
    idx, owner = random_windows(np.char.add(y, "\x1f0"), 20, 30, np.random.default_rng(7))
    reference = KNeighborsClassifier(5).fit(window_statistics(X[idx]), y[idx[:, 0]])
    test = np.stack([c * np.exp(0.2 * rng.normal(size=(20, 45))) for c in centres for _ in range(4)])
    model.temperatures = {"window": 1.0}
    got = window_posterior(model, test, "window")
    want = np.maximum(reference.predict_proba(window_statistics(test)), 1e-4)
    np.testing.assert_allclose(got, want / want.sum(axis=1, keepdims=True), rtol=1e-6)
    assert (model.classes_[got.argmax(axis=1)] == np.repeat(["a", "b", "c"], 4)).all()
