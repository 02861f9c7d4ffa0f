"""Deciding an identity from F frames: the seven methods, confidence, open-set rejection."""

import numpy as np
import pytest

from perception.gaussian import LinearGaussian
from perception.identify import (AUTO, COMBINED, FALLBACK_METHOD, METHODS, Identification, Identifier,
                                  window_posterior)
from perception.params import IdentifyParams


class TableModel:
    """A fake model: the class probabilities of a frame are stored in its first columns.

    ``gaussian``: a linear-Gaussian likelihood fitted on random table frames (the
    ``"gaussian"`` method's part), when made with ``gaussian=True``."""

    classes_ = np.array(["alice", "bob", "carol"])

    def __init__(self, gaussian: bool = False):
        self.calls = []
        self.gaussian = None
        if gaussian:
            rng = np.random.default_rng(9)
            X = np.exp(rng.normal(0, 0.1, (90, 45)) + np.repeat(rng.normal(0, 0.2, (3, 45)), 30, axis=0))
            self.gaussian = LinearGaussian().fit(X, np.repeat(self.classes_, 30))

    def predict_proba(self, X):
        X = np.asarray(X)
        self.calls.append(len(X))
        return X[:, :3] / X[:, :3].sum(axis=1, keepdims=True)

    def gaussian_window_logits(self, windows):
        return self.gaussian.window_log_likelihood(windows)


def frames(*probas):
    X = np.ones((len(probas), 45))
    X[:, :3] = probas
    return X


FRAME_METHODS = tuple(m for m in METHODS if m != "window")  # the fake model has no window head


def table_model(method: str) -> TableModel:
    """The fake model, with the part ``method`` needs."""
    return TableModel(gaussian=method in ("gaussian", COMBINED))


def test_methods_and_default():
    assert METHODS == ("vote", "mean_proba", "aggregate", "likelihood", "window", "gaussian", "combined")
    assert IdentifyParams().method == AUTO and IdentifyParams().frames == 50
    # a model without a chosen method falls back; one with a choice uses it
    assert Identifier(TableModel()).method == FALLBACK_METHOD
    chosen = TableModel()
    chosen.method = "likelihood"
    assert Identifier(chosen).method == "likelihood"
    with pytest.raises(ValueError, match="window heads"):
        Identifier(TableModel(), method="window")
    for needs_gaussian in ("gaussian", COMBINED):
        with pytest.raises(ValueError, match="linear-Gaussian"):
            Identifier(TableModel(), method=needs_gaussian)


def test_likelihood_is_the_normalised_product_tempered_by_the_calibration():
    adrs = frames([0.5, 0.4, 0.1], [0.5, 0.4, 0.1], [0.1, 0.9, 0.0])
    product = np.array([0.5 * 0.5 * 0.1, 0.4 * 0.4 * 0.9, 0.1 * 0.1 * 1e-4])  # 0 clipped to the log floor
    model = TableModel()
    model.temperatures = {"likelihood": 1.0}
    out = Identifier(model, method="likelihood").identify(adrs)
    assert out.label == "bob"
    assert out.confidence == pytest.approx(product[1] / product.sum(), rel=1e-6)
    model.temperatures = {"likelihood": 2.0}  # a temperature of 2: the square root of each frame's probability
    tempered = np.sqrt(product) / np.sqrt(product).sum()
    assert Identifier(model, method="likelihood").identify(adrs).confidence == pytest.approx(tempered[1])
    # uncalibrated: the F frames weigh as one (temperature F), a conservative confidence
    uncalibrated = Identifier(TableModel(), method="likelihood").identify(adrs)
    geometric = product ** (1 / 3) / (product ** (1 / 3)).sum()
    assert uncalibrated.confidence == pytest.approx(geometric[1])


def test_vote_counts_frame_winners():
    adrs = frames([0.5, 0.4, 0.1], [0.5, 0.4, 0.1], [0.1, 0.9, 0.0])
    out = Identifier(TableModel(), method="vote").identify(adrs)
    assert out.label == "alice" and out.confidence == pytest.approx(2 / 3, rel=1e-3)
    assert out.probabilities == pytest.approx({"alice": 2 / 3, "bob": 1 / 3, "carol": 0.0}, rel=1e-3, abs=1e-3)
    assert out.method == "vote"


def test_mean_proba_can_disagree_with_vote():
    adrs = frames([0.5, 0.4, 0.1], [0.5, 0.4, 0.1], [0.1, 0.9, 0.0])
    out = Identifier(TableModel(), method="mean_proba").identify(adrs)
    assert out.label == "bob" and out.confidence == pytest.approx(1.7 / 3, rel=1e-3)


def test_aggregate_classifies_the_median_frame_once():
    model = TableModel()
    adrs = frames([0.6, 0.3, 0.1], [0.7, 0.2, 0.1], [0.0, 0.0, 1.0])
    out = Identifier(model, method="aggregate").identify(adrs)
    assert model.calls == [1]
    assert out.label == "alice"  # median (0.6, 0.2, 0.1) normalised
    assert out.confidence == pytest.approx(0.6 / 0.9, rel=1e-3)


def test_open_set_rejection_below_threshold():
    adrs = frames([0.4, 0.35, 0.25])
    ident = Identifier(TableModel(), IdentifyParams(reject_threshold=0.5), method="mean_proba")
    out = ident.identify(adrs)
    assert out.label is None and not out.known
    assert out.best == "alice" and out.confidence == pytest.approx(0.4, rel=1e-3)
    strict = Identifier(TableModel(), IdentifyParams(reject_threshold=0.3), method="mean_proba")
    assert strict.identify(adrs).label == "alice"


def test_labels_and_identification_type():
    ident = Identifier(TableModel())
    assert ident.labels == ("alice", "bob", "carol")
    out = ident.identify(frames([0.8, 0.1, 0.1]))
    assert isinstance(out, Identification) and out.known
    assert sum(out.probabilities.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("method", FRAME_METHODS)
def test_evidence_accumulated_frame_by_frame_decides_the_same(method):
    rng = np.random.default_rng(0)
    adrs = frames(*rng.dirichlet([1, 1, 1], size=50))
    ident = Identifier(table_model(method), method=method)
    ev = ident.evidence()
    for row in adrs[:20]:
        ev.add(row)
    ev.add(adrs[20:])
    assert len(ev) == 50
    a, b = ev.identify(), ident.identify(adrs)
    assert a.label == b.label and a.confidence == pytest.approx(b.confidence)
    ev.clear()
    with pytest.raises(ValueError, match="no frames"):
        ev.identify()


@pytest.mark.parametrize("method", FRAME_METHODS)
def test_windows_are_vectorised_like_single_calls(method):
    rng = np.random.default_rng(1)
    windows = np.stack([frames(*rng.dirichlet([1, 1, 1], size=10)) for _ in range(4)])
    ident = Identifier(table_model(method), method=method)
    best, conf, accepted = ident.decide(windows)
    for w in range(4):
        single = ident.identify(windows[w])
        assert ident.labels[best[w]] == single.best
        assert conf[w] == pytest.approx(single.confidence)
        assert accepted[w] == single.known
    posterior = window_posterior(ident.model, windows, method)
    np.testing.assert_allclose(posterior.sum(axis=1), 1.0)
    np.testing.assert_allclose(posterior.max(axis=1), conf)


def test_bad_input_is_refused():
    ident = Identifier(TableModel())
    with pytest.raises(ValueError, match="NaN"):
        ident.identify(np.full((5, 45), np.nan))
    with pytest.raises(ValueError, match="shape"):
        ident.identify(np.ones((5, 44)))
    with pytest.raises(ValueError, match="at least one frame"):
        ident.identify(np.ones((0, 45)))
    with pytest.raises(ValueError, match="unknown identification method"):
        Identifier(TableModel(), method="psychic")


class SklearnModel:
    """A scikit-learn classifier on ADRs in the model interface (what the methods are checked against)."""

    def __init__(self, estimator):
        self.estimator = estimator
        self.classes_ = estimator.classes_

    def predict_proba(self, X):
        return self.estimator.predict_proba(np.asarray(X))


@pytest.mark.parametrize("method", tuple(m for m in FRAME_METHODS if m not in ("gaussian", COMBINED)))
def test_each_frame_method_against_a_scikit_learn_reference(method):
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(4)
    centres = rng.normal(0, 1, (3, 45))
    X = np.concatenate([c + 1.5 * rng.normal(size=(100, 45)) for c in centres])
    y = np.repeat(["a", "b", "c"], 100)
    reference = LogisticRegression(max_iter=500).fit(X, y)
    windows = np.stack([c + 1.5 * rng.normal(size=(12, 45)) for c in centres for _ in range(3)])
    P = reference.predict_proba(windows.reshape(-1, 45)).reshape(9, 12, 3)
    expected = {"vote": np.stack([(P.argmax(2) == c).mean(1) for c in range(3)], axis=1),
                "mean_proba": P.mean(1),
                "aggregate": reference.predict_proba(np.median(windows, axis=1)),
                "likelihood": np.exp(np.log(np.maximum(P, 1e-4)).sum(1))}
    model = SklearnModel(reference)
    model.temperatures = {method: 1.0}
    got = window_posterior(model, windows, method)
    want = np.maximum(expected[method], 1e-4) if method != "likelihood" else expected[method]
    np.testing.assert_allclose(got, want / want.sum(axis=1, keepdims=True), rtol=1e-6, atol=1e-12)


def positive_clusters(rng, centres, n, spread=0.15):
    """ADR-like positive data: log-normal around each centre (log-space centres ``(C, 45)``)."""
    return np.exp(np.concatenate([c + spread * rng.normal(size=(n, 45)) for c in centres]))


@pytest.mark.parametrize("people", [2, 4])
def test_gaussian_is_scikit_learns_lda_on_log_adrs_summed_over_the_window(people):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    rng = np.random.default_rng(5)
    centres = rng.normal(0, 0.05, (people, 45))
    X = positive_clusters(rng, centres, 60)
    y = np.repeat([f"p{i}" for i in range(people)], 60)
    reference = LinearDiscriminantAnalysis(solver="lsqr", shrinkage="auto",
                                           priors=np.full(people, 1 / people)).fit(np.log(X), y)
    gaussian = LinearGaussian().fit(X, y)
    test = positive_clusters(rng, centres, 20)
    np.testing.assert_allclose(gaussian.predict_proba(test), reference.predict_proba(np.log(test)),
                               rtol=1e-6, atol=1e-9)
    assert (gaussian.predict(test) == reference.predict(np.log(test))).all()
    # the window posterior at temperature 1: the normalised product of the frames' posteriors
    windows = np.stack([positive_clusters(rng, centres[i:i + 1], 8) for i in range(people)])
    model = TableModel()
    model.classes_, model.gaussian, model.temperatures = gaussian.classes_, gaussian, {"gaussian": 1.0}
    product = reference.predict_log_proba(np.log(windows).reshape(-1, 45)).reshape(people, 8, -1).sum(1)
    want = np.exp(product - product.max(1, keepdims=True))
    np.testing.assert_allclose(window_posterior(model, windows, "gaussian"), want / want.sum(1, keepdims=True),
                               rtol=1e-6, atol=1e-12)
    # stored as arrays and read back: the same likelihood
    again = LinearGaussian.from_arrays(gaussian.to_arrays())
    np.testing.assert_allclose(again.window_log_likelihood(windows), gaussian.window_log_likelihood(windows))


def test_combined_multiplies_the_calibrated_posteriors_of_the_head_and_the_gaussian():
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(7)
    centres = rng.normal(0, 0.05, (3, 45))
    X = positive_clusters(rng, centres, 60)
    y = np.repeat(["a", "b", "c"], 60)
    model = SklearnModel(LogisticRegression(max_iter=500).fit(np.log(X), y))
    model.predict_proba = lambda A: model.estimator.predict_proba(np.log(np.asarray(A)))
    model.gaussian = LinearGaussian().fit(X, y)
    model.gaussian_window_logits = model.gaussian.window_log_likelihood
    windows = np.stack([positive_clusters(rng, centres[i % 3:i % 3 + 1], 10) for i in range(6)])
    model.temperatures = {"likelihood": 4.0, "gaussian": 2.5, COMBINED: 1.5}
    head = window_posterior(model, windows, "likelihood")
    gauss = window_posterior(model, windows, "gaussian")
    want = (head * gauss) ** (1 / 1.5)
    np.testing.assert_allclose(window_posterior(model, windows, COMBINED), want / want.sum(1, keepdims=True),
                               rtol=1e-6, atol=1e-12)


def test_gaussian_refuses_what_it_cannot_learn():
    rng = np.random.default_rng(6)
    X = positive_clusters(rng, rng.normal(0, 0.05, (2, 45)), 5)
    with pytest.raises(ValueError, match="at least 2 classes"):
        LinearGaussian().fit(X, ["a"] * 10)
    with pytest.raises(ValueError, match="at least 2 samples"):
        LinearGaussian().fit(X, ["a"] * 9 + ["b"])
    fitted = LinearGaussian().fit(X, ["a"] * 5 + ["b"] * 5)
    bad = X.copy()
    bad[3, 7] = 0.0  # a zero distance: no log
    with pytest.raises(ValueError, match="positive"):
        fitted.window_log_likelihood(bad[None])
    with pytest.raises(ValueError, match="positive"):
        LinearGaussian().fit(bad, ["a"] * 5 + ["b"] * 5)
    arrays = fitted.to_arrays()
    with pytest.raises(ValueError, match="'coef' has shape"):
        LinearGaussian.from_arrays({**arrays, "coef": arrays["coef"][:, :44]})
    with pytest.raises(ValueError, match="finite"):
        LinearGaussian.from_arrays({**arrays, "intercept": np.array([np.nan, 0.0])})


@pytest.mark.parametrize("confidence, novelty, frames, decisive", [
    (0.9, 0.5, 50, True),    # clearly known
    (0.9, 1.5, 50, True),    # clearly nobody known
    (0.3, 1.5, 50, True),    # clearly nobody known, whatever the confidence
    (0.9, 0.9, 50, False),   # too close to the radius to call
    (0.9, 1.1, 50, False),
    (0.3, 0.5, 50, False),   # low confidence: more frames may settle it
    (0.9, 0.9, 200, True),   # max_frames reached: decide
    (0.3, 0.5, 250, True),
    (0.9, None, 50, True),   # no distance calibration: confidence only
    (0.3, None, 50, False),
])
def test_a_decision_is_undecided_near_the_radius_or_below_the_threshold(confidence, novelty, frames, decisive):
    ident = Identifier(TableModel(), IdentifyParams(reject_threshold=0.5, reject_novelty=1.0, max_frames=200,
                                                    decisive_margin=0.2), method="mean_proba")
    assert ident.decisive(confidence, novelty, frames) is decisive


def test_max_frames_equal_to_f_is_always_decisive_and_below_f_is_refused():
    ident = Identifier(TableModel(), IdentifyParams(frames=50, max_frames=50), method="mean_proba")
    assert ident.decisive(0.1, 1.0, 50)
    out = ident.identify(frames(*[[0.4, 0.35, 0.25]] * 50))
    assert out.frames == 50 and out.decisive and out.label is None
    undecided = Identifier(TableModel(), IdentifyParams(frames=50, max_frames=100), method="mean_proba")
    assert not undecided.identify(frames(*[[0.4, 0.35, 0.25]] * 50)).decisive
    with pytest.raises(ValueError, match="max_frames"):
        IdentifyParams(frames=50, max_frames=49)
