"""evaluate's sequential decision: decide on F frames, F more while undecided, as the mission does."""

import numpy as np

from perception.evaluation import decision_lengths, sequential_decisions
from perception.identify import Identifier
from perception.params import IdentifyParams


class TableModel:
    """Class probabilities of a frame are its first three columns (no novelty calibration)."""

    classes_ = np.array(["alice", "bob", "carol"])

    def predict_proba(self, X):
        X = np.asarray(X)
        return X[..., :3] / X[..., :3].sum(axis=-1, keepdims=True)

    def predict_proba_and_features(self, X):
        return self.predict_proba(X), np.zeros((*np.shape(X)[:-1], 1))


def rows(proba, n):
    X = np.ones((n, 45))
    X[:, :3] = proba
    return X


def test_decision_lengths_step_by_f_up_to_the_most():
    assert decision_lengths(50, 200) == [50, 100, 150, 200]
    assert decision_lengths(50, 120) == [50, 100, 120]
    assert decision_lengths(50, 50) == [50]


def test_each_block_stops_at_its_first_decisive_length():
    ambiguous, sure = [0.36, 0.34, 0.30], [0.9, 0.05, 0.05]
    # block 0 sure from the start; block 1 ambiguous for 10 frames then sure; block 2 ambiguous throughout
    adrs = np.concatenate([rows(sure, 30), rows(ambiguous, 10), rows(sure, 20), rows(ambiguous, 30)])
    blocks = np.arange(90).reshape(3, 30)
    ident = Identifier(TableModel(), IdentifyParams(frames=10, max_frames=30, reject_threshold=0.5,
                                                    reject_novelty=None), method="mean_proba")
    model = ident.model
    proba, features = model.predict_proba_and_features(adrs)
    out = sequential_decisions(ident, adrs, proba, features, blocks)
    assert list(out["frames"]) == [10, 20, 30]
    assert list(out["best"]) == [0, 0, 0]
    assert list(out["accepted"]) == [True, True, False]  # the last decided at max_frames, below the threshold
    for b, n in enumerate(out["frames"]):  # each decision is the one on that prefix
        single = ident.identify(adrs[blocks[b, :n]])
        assert np.isclose(single.confidence, out["confidence"][b])


def test_longer_windows_use_their_own_temperature():
    """A model calibrated per window length: each extension is judged with the temperature of
    its length, so a long window is not taken as surer than held-out windows of that length were."""
    ambiguous, sure = [0.36, 0.34, 0.30], [0.9, 0.05, 0.05]
    adrs = np.concatenate([rows(ambiguous, 10), rows(sure, 20)])
    blocks = np.arange(30)[None]
    params = IdentifyParams(frames=10, max_frames=30, reject_threshold=0.5, reject_novelty=None)
    one_temperature = TableModel()
    one_temperature.temperatures = {"mean_proba": 1.0}
    per_length = TableModel()
    per_length.temperatures = {"mean_proba": 1.0}
    per_length.temperature_lengths, per_length.length_temperatures = (10, 30), {"mean_proba": (1.0, 3.0)}
    outcomes = {}
    for name, model in (("one", one_temperature), ("per_length", per_length)):
        ident = Identifier(model, params, method="mean_proba")
        proba, features = model.predict_proba_and_features(adrs)
        outcomes[name] = sequential_decisions(ident, adrs, proba, features, blocks)
    # mean of 10 ambiguous + 10 sure frames is [0.63, 0.195, 0.175]: 0.63 at T = 1, 0.48 at T = 2 (20 frames)
    assert outcomes["one"]["frames"][0] == 20 and outcomes["one"]["accepted"][0]
    assert outcomes["per_length"]["frames"][0] == 30 and not outcomes["per_length"]["accepted"][0]
    assert outcomes["per_length"]["confidence"][0] < 0.5 < outcomes["one"]["confidence"][0]
