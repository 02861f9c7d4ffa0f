"""The 10 named models and their inference heads."""

import numpy as np
import pytest
from sklearn.neighbors import KNeighborsClassifier
from sklearn.svm import SVC

from perception.classifiers import (MODEL_NAMES, MODEL_SPECS, ONLINE_MODEL_NAMES, ADRClassifier,
                                    KNNClassifier, SVMClassifier, SoftmaxNetClassifier, fit_platt, make_head)
from perception.embedding import EmbeddingModel
from perception.kernels import SMALL_BATCH
from perception.params import ClassifierParams, EmbeddingParams, TrainingSchedule


def blobs(n_classes=3, n=60, d=5, seed=0, spread=1.0):
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(n_classes), n)
    X = rng.normal(size=(len(y), d)) * spread
    X[:, 0] += 1.2 * y
    X[:, 1] -= 0.8 * (y % 2)
    return X, np.array([f"c{v}" for v in y])


def test_the_ten_names_exactly():
    assert MODEL_NAMES == ("All_KNN", "Diver_KNN", "All_SVM", "Diver_SVM", "All_NN_KNN", "Diver_NN_KNN",
                           "All_NN_SVM", "Diver_NN_SVM", "All_NN", "Diver_NN")
    assert set(ONLINE_MODEL_NAMES) == {"Diver_KNN", "Diver_SVM", "All_NN_KNN", "Diver_NN_KNN",
                                       "All_NN_SVM", "Diver_NN_SVM"}
    for name, spec in MODEL_SPECS.items():
        assert name.startswith(spec.training_set + "_")
        assert spec.embedded == ("_NN" in name)
        assert spec.head == {"KNN": "knn", "SVM": "svm", "NN": "net"}[name.rsplit("_", 1)[1]]


def test_the_names_are_declared_once_without_the_learning_libraries():
    """perception.model_names is the one table (the classifiers build on it; a mission
    file is checked against it) and needs neither scikit-learn nor torch."""
    import subprocess
    import sys

    from perception import classifiers, model_names

    assert classifiers.MODEL_SPECS is model_names.MODEL_SPECS
    assert classifiers.ONLINE_MODEL_NAMES is model_names.ONLINE_MODEL_NAMES
    assert tuple(classifiers.HEAD_TYPES) == model_names.HEAD_KINDS
    assert {s.head for s in MODEL_SPECS.values()} == set(model_names.HEAD_KINDS)
    assert {s.training_set for s in MODEL_SPECS.values()} == set(model_names.TRAINING_SETS)
    probe = ("import sys, perception.model_names as m; assert len(m.MODEL_NAMES) == 10; "
             "print(sorted(n for n in ('sklearn', 'torch', 'numpy') if n in sys.modules))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# 80 query rows take the numpy path, SMALL_BATCH + 200 the batched torch one
QUERY_SIZES = [80, SMALL_BATCH + 200]


@pytest.mark.parametrize("n_queries", QUERY_SIZES)
def test_knn_matches_scikit_learn(n_queries):
    X, y = blobs(4, n=150, seed=1)
    Xq = np.random.default_rng(2).normal(size=(n_queries, 5)) * 2
    ours = KNNClassifier(5).fit(X, y)
    ref = KNeighborsClassifier(5).fit(X, y)
    np.testing.assert_allclose(ours.predict_proba(Xq), ref.predict_proba(Xq))
    np.testing.assert_array_equal(ours.predict(Xq), ref.predict(Xq))
    assert list(ours.classes_) == list(ref.classes_)


@pytest.mark.parametrize("n_queries", QUERY_SIZES)
@pytest.mark.parametrize("n_classes", [2, 3, 5])
def test_svm_decision_values_match_libsvm(n_classes, n_queries):
    X, y = blobs(n_classes, seed=n_classes)
    Xq = np.random.default_rng(9).normal(size=(n_queries, 5)) * 2
    ours = SVMClassifier(seed=0).fit(X, y)
    ref = SVC(decision_function_shape="ovo").fit(X, y)
    dec = ref.decision_function(Xq).reshape(len(Xq), -1)
    if n_classes == 2:
        dec = -dec  # scikit-learn flips libsvm's binary sign
    np.testing.assert_allclose(ours.decision_function(Xq), dec, atol=1e-4)


@pytest.mark.parametrize("n_classes", [2, 4])
def test_svm_probabilities_are_calibrated_and_consistent(n_classes):
    X, y = blobs(n_classes, n=80, seed=3)
    m = SVMClassifier(seed=0).fit(X, y)
    P = m.predict_proba(X)
    assert P.shape == (len(X), n_classes)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert (P >= 0).all()
    np.testing.assert_array_equal(m.predict(X), m.classes_[P.argmax(axis=1)])
    # calibration: the mean confidence is close to the accuracy on training data
    acc = np.mean(m.predict(X) == y)
    assert abs(P.max(axis=1).mean() - acc) < 0.15
    # far from every class centre the winning class is still a probability, not 1.0 exactly
    assert P[0].max() < 1.0


def test_platt_fit_recovers_a_known_sigmoid():
    rng = np.random.default_rng(0)
    f = rng.normal(size=20000) * 2
    p_true = 1 / (1 + np.exp(-1.5 * f + 0.3))  # A = -1.5, B = 0.3
    A, B = fit_platt(f, rng.random(20000) < p_true)
    assert A == pytest.approx(-1.5, abs=0.1) and B == pytest.approx(0.3, abs=0.1)


def test_softmax_net_learns_and_normalises():
    X, y = blobs(3, seed=4, spread=0.3)
    m = SoftmaxNetClassifier(hidden=16, epochs=40, learning_rate=1e-2, seed=0).fit(X, y)
    P = m.predict_proba(X)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert m.score(X, y) > 0.9
    again = SoftmaxNetClassifier(hidden=16, epochs=40, learning_rate=1e-2, seed=0).fit(X, y)
    np.testing.assert_array_equal(again.predict_proba(X), P)


@pytest.mark.parametrize("kind", ["knn", "svm", "net"])
def test_head_arrays_round_trip(kind):
    X, y = blobs(3, seed=5)
    head = make_head(kind, ClassifierParams(classifier_epochs=5), seed=0).fit(X, y)
    back = type(head).from_arrays(head.to_arrays())
    np.testing.assert_allclose(back.predict_proba(X), head.predict_proba(X), rtol=1e-6, atol=1e-9)
    assert list(back.classes_) == list(head.classes_)


@pytest.mark.parametrize("kind, key", [("knn", "labels"), ("svm", "dual_coef"), ("net", "W2")])
def test_head_arrays_shape_mismatch_is_named(kind, key):
    X, y = blobs(3, seed=5)
    arrays = make_head(kind, ClassifierParams(classifier_epochs=2)).fit(X, y).to_arrays()
    arrays[key] = arrays[key][:-1]
    with pytest.raises(ValueError, match=key):
        type(make_head(kind)).from_arrays(arrays)


def test_knn_k_comes_from_params():
    assert ClassifierParams().knn_k == 5
    assert make_head("knn", ClassifierParams(knn_k=3)).k == 3
    with pytest.raises(ValueError):
        make_head("tree")


def test_pipeline_with_embedding_and_nan_guard():
    rng = np.random.default_rng(0)
    y = np.repeat(["a", "b", "c"], 40)
    X = rng.normal(size=(120, 45)) * 0.1 + 1.0
    X[:, :3] += np.repeat(np.eye(3), 40, axis=0)
    emb = EmbeddingModel(EmbeddingParams(hidden_dims=(16,)), TrainingSchedule(epochs=40, batch_size=30, patience=0)).fit(X, y)
    model = ADRClassifier(make_head("svm"), emb, "All_NN_SVM").fit(X, y)
    assert model.predict_proba(X).shape == (120, 3)
    assert model.score(X, y) > 0.8
    assert model.head.n_features_in_ == 16
    bad = X[:2].copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        model.predict_proba(bad)
    with pytest.raises(ValueError, match="NaN or infinite"):
        ADRClassifier(make_head("knn")).fit(bad, ["a", "b"])


def test_single_class_refused():
    X, _ = blobs(1)
    for kind in ("knn", "svm", "net"):
        with pytest.raises(ValueError, match="at least 2 classes"):
            make_head(kind).fit(X, ["only"] * len(X))
