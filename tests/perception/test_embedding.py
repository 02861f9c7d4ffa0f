"""The triplet-loss embedding network: structure, training, determinism, numpy inference."""

import numpy as np
import pytest
import torch

from perception.embedding import EmbeddingModel, _build_network, _triplet_loss, state_shapes
from perception.features import adr
from perception.filtering import PoseFilter
from perception.params import EmbeddingParams, TrainingSchedule

import learning_fakes as fakes

TINY = EmbeddingParams(hidden_dims=(32, 16))


@pytest.fixture(scope="module")
def data():
    d = fakes.dataset(n_divers=3, n_swimmers=1, n_per=80, seed=1, noise=0.003)
    keep = PoseFilter().mask(d.keypoints)
    return adr(d.keypoints[keep]), d.subject[keep]


def test_paper_network_sizes():
    shapes = state_shapes(EmbeddingParams())
    assert shapes["linear0.weight"] == (1024, 45)
    assert shapes["linear1.weight"] == (512, 1024)
    assert shapes["linear2.weight"] == (256, 512)
    assert shapes["linear3.weight"] == (16, 256)
    assert shapes["bn2.running_var"] == (256,)
    net = _build_network(EmbeddingParams())
    assert {k: tuple(v.shape) for k, v in net.state_dict().items() if "num_batches" not in k} == shapes


def test_paper_schedule_is_the_papers():
    s = TrainingSchedule.paper()
    assert (s.optimizer, s.learning_rate, s.batch_size, s.epochs) == ("sgd", 5e-4, 512, 1000)
    assert s.mining == "random" and s.patience == 0 and not s.standardize
    assert EmbeddingParams().margin == 0.3
    assert TrainingSchedule.named("fast") == TrainingSchedule.fast()
    with pytest.raises(KeyError):
        TrainingSchedule.named("slow")


def test_fit_transform_learns_separable_embedding(data):
    X, y = data
    m = EmbeddingModel(TINY, schedule=TrainingSchedule(epochs=25, patience=0, batch_size=128), seed=0).fit(X, y)
    Z = m.transform(X)
    assert Z.shape == (len(X), 16) and Z.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(Z, axis=1), 1.0, rtol=1e-5)
    assert list(m.classes_) == sorted(set(y))
    assert m.score(X, y) > 0.9
    assert m.n_epochs_ == 25 and len(m.history_) == 25


def test_same_seed_same_model_other_seed_other_model(data):
    X, y = data
    sched = TrainingSchedule(epochs=3, batch_size=64)
    a = EmbeddingModel(TINY, sched, seed=5).fit(X, y)
    b = EmbeddingModel(TINY, sched, seed=5).fit(X, y)
    c = EmbeddingModel(TINY, sched, seed=6).fit(X, y)
    for k in a.state_:
        np.testing.assert_array_equal(a.state_[k], b.state_[k])
    np.testing.assert_array_equal(a.transform(X), b.transform(X))
    assert not np.allclose(a.transform(X), c.transform(X))


def test_numpy_inference_equals_torch_eval_forward(data):
    X, y = data
    m = EmbeddingModel(TINY, TrainingSchedule(epochs=2, batch_size=64), seed=0).fit(X, y)
    net = _build_network(TINY)
    net.load_state_dict({k: torch.from_numpy(v) for k, v in m.state_.items()}, strict=False)
    net.eval()
    with torch.no_grad():
        ref = net(torch.from_numpy(((X - m.mean_) / m.scale_).astype(np.float32)))
        ref = torch.nn.functional.normalize(ref, dim=1).numpy()
    np.testing.assert_allclose(m.transform(X), ref, atol=2e-5)


def test_paper_schedule_runs_with_sgd_and_raw_inputs(data):
    X, y = data
    m = EmbeddingModel(TINY, "paper", seed=0, epochs=2).fit(X, y)
    assert m.n_epochs_ == 2
    np.testing.assert_array_equal(m.mean_, 0.0)
    np.testing.assert_array_equal(m.scale_, 1.0)
    assert "val_accuracy" not in m.history_[0]


def test_early_stopping_keeps_best_epoch(data):
    X, y = data
    records = []
    sched = TrainingSchedule(epochs=50, patience=2, min_delta=1.0, batch_size=64)  # no epoch can beat 1.0 gain
    m = EmbeddingModel(TINY, sched, seed=0, callback=lambda e, r: records.append(e)).fit(X, y)
    assert m.n_epochs_ == 3 and records == [1, 2, 3]
    assert m.best_epoch_ == 1


def test_explicit_validation_set(data):
    X, y = data
    m = EmbeddingModel(TINY, TrainingSchedule(epochs=2, batch_size=64), seed=0).fit(X[::2], y[::2],
                                                                                validation=(X[1::2], y[1::2]))
    assert all("val_accuracy" in h for h in m.history_)
    with pytest.raises(ValueError, match="not in the training set"):
        EmbeddingModel(TINY, TrainingSchedule(epochs=1)).fit(X, y, validation=(X[:3], ["nobody"] * 3))


def test_arrays_round_trip(data):
    X, y = data
    m = EmbeddingModel(TINY, TrainingSchedule(epochs=2, batch_size=64), seed=0).fit(X, y)
    arrays = m.to_arrays()
    back = EmbeddingModel.from_arrays(arrays, TINY)
    np.testing.assert_array_equal(back.transform(X), m.transform(X))
    np.testing.assert_array_equal(back.predict(X), m.predict(X))
    bad = dict(arrays)
    bad["state/linear1.weight"] = bad["state/linear1.weight"][:, :5]
    with pytest.raises(ValueError, match="linear1.weight"):
        EmbeddingModel.from_arrays(bad, TINY)
    with pytest.raises(ValueError, match="shape"):
        EmbeddingModel.from_arrays(arrays, EmbeddingParams())  # other network sizes
    bad = {k: v for k, v in arrays.items() if k != "mean"}
    with pytest.raises(ValueError, match="missing array 'mean'"):
        EmbeddingModel.from_arrays(bad, TINY)


def test_nan_and_bad_shapes_never_reach_the_network(data):
    X, y = data
    m = EmbeddingModel(TINY, TrainingSchedule(epochs=1, batch_size=64), seed=0).fit(X, y)
    bad = X[:4].copy()
    bad[1, 3] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        m.transform(bad)
    with pytest.raises(ValueError, match="NaN"):
        EmbeddingModel(TINY).fit(bad, y[:4])
    with pytest.raises(ValueError, match="shape"):
        m.transform(X[:, :40])
    with pytest.raises(ValueError, match="at least 2"):
        EmbeddingModel(TINY).fit(X[:10], ["a"] * 10)


@pytest.mark.parametrize("mining", ["random", "semi_hard", "batch_hard"])
def test_triplet_loss_zero_when_classes_are_margin_apart(mining):
    emb = torch.tensor([[1.0, 0.0], [1.0, 0.01], [0.0, 1.0], [0.01, 1.0]], requires_grad=True)
    labels = torch.tensor([0, 0, 1, 1])
    loss, active = _triplet_loss(emb, labels, 0.3, mining, torch.Generator().manual_seed(0))
    assert float(loss.detach()) == pytest.approx(0.0, abs=1e-6) and active == 0.0


def test_triplet_loss_is_cosine_hinge():
    # anchor (1,0); positive at 90 degrees (D=1); negative at 0 degrees (D=0): loss = 1 - 0 + 0.3
    emb = torch.tensor([[1.0, 0.0], [0.0, 2.0], [3.0, 0.0]])
    labels = torch.tensor([0, 0, 1])
    loss, _ = _triplet_loss(emb, labels, 0.3, "batch_hard", torch.Generator())
    # anchors: 0 -> (1 - 0 + .3) = 1.3; 1 -> pos 0 (D=1), neg 2 (D=1): 0.3; 2 has no positive
    assert float(loss) == pytest.approx((1.3 + 0.3) / 2)
