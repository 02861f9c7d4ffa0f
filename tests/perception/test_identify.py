"""Deciding an identity from F frames: the three methods, confidence, open-set rejection."""

import numpy as np
import pytest

from perception.identify import METHODS, Identification, Identifier, window_scores
from perception.params import IdentifyParams


class TableModel:
    """A fake model: the class probabilities of a frame are stored in its first columns."""

    classes_ = np.array(["alice", "bob", "carol"])

    def __init__(self):
        self.calls = []

    def predict_proba(self, X):
        X = np.asarray(X)
        self.calls.append(len(X))
        return X[:, :3] / X[:, :3].sum(axis=1, keepdims=True)


def frames(*probas):
    X = np.ones((len(probas), 45))
    X[:, :3] = probas
    return X


def test_methods_and_default():
    assert METHODS == ("vote", "mean_proba", "aggregate")
    assert IdentifyParams().method in METHODS
    assert IdentifyParams().frames == 50


def test_vote_counts_frame_winners():
    adrs = frames([0.5, 0.4, 0.1], [0.5, 0.4, 0.1], [0.1, 0.9, 0.0])
    out = Identifier(TableModel(), method="vote").identify(adrs)
    assert out.label == "alice" and out.confidence == pytest.approx(2 / 3)
    assert out.probabilities == pytest.approx({"alice": 2 / 3, "bob": 1 / 3, "carol": 0.0})
    assert out.method == "vote"


def test_mean_proba_can_disagree_with_vote():
    adrs = frames([0.5, 0.4, 0.1], [0.5, 0.4, 0.1], [0.1, 0.9, 0.0])
    out = Identifier(TableModel(), method="mean_proba").identify(adrs)
    assert out.label == "bob" and out.confidence == pytest.approx(1.7 / 3)


def test_aggregate_classifies_the_median_frame_once():
    model = TableModel()
    adrs = frames([0.6, 0.3, 0.1], [0.7, 0.2, 0.1], [0.0, 0.0, 1.0])
    out = Identifier(model, method="aggregate").identify(adrs)
    assert model.calls == [1]
    assert out.label == "alice"  # median (0.6, 0.2, 0.1) normalised
    assert out.confidence == pytest.approx(0.6 / 0.9)


def test_open_set_rejection_below_threshold():
    adrs = frames([0.4, 0.35, 0.25])
    ident = Identifier(TableModel(), IdentifyParams(reject_threshold=0.5), method="mean_proba")
    out = ident.identify(adrs)
    assert out.label is None and not out.known
    assert out.best == "alice" and out.confidence == pytest.approx(0.4)
    strict = Identifier(TableModel(), IdentifyParams(reject_threshold=0.3), method="mean_proba")
    assert strict.identify(adrs).label == "alice"


def test_labels_and_identification_type():
    ident = Identifier(TableModel())
    assert ident.labels == ("alice", "bob", "carol")
    out = ident.identify(frames([0.8, 0.1, 0.1]))
    assert isinstance(out, Identification) and out.known
    assert sum(out.probabilities.values()) == pytest.approx(1.0)


@pytest.mark.parametrize("method", METHODS)
def test_evidence_accumulated_frame_by_frame_decides_the_same(method):
    rng = np.random.default_rng(0)
    adrs = frames(*rng.dirichlet([1, 1, 1], size=50))
    ident = Identifier(TableModel(), method=method)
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


@pytest.mark.parametrize("method", METHODS)
def test_windows_are_vectorised_like_single_calls(method):
    rng = np.random.default_rng(1)
    windows = np.stack([frames(*rng.dirichlet([1, 1, 1], size=10)) for _ in range(4)])
    ident = Identifier(TableModel(), method=method)
    best, conf, accepted = ident.decide(windows)
    for w in range(4):
        single = ident.identify(windows[w])
        assert ident.labels[best[w]] == single.best
        assert conf[w] == pytest.approx(single.confidence)
        assert accepted[w] == single.known
    scores = window_scores(TableModel(), windows, method)
    np.testing.assert_allclose(scores.sum(axis=1), 1.0)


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
