"""The classifiers follow scikit-learn's estimator contract: parameters via
get_params/set_params, ``sklearn.base.clone`` gives an unfitted copy with the
same parameters, and the heads work inside a Pipeline and GridSearchCV."""

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import GridSearchCV
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.validation import check_is_fitted

from perception.classifiers import ADRClassifier, KNNClassifier, SVMClassifier, SoftmaxNetClassifier
from perception.features import NUM_ADRS
from perception.novelty import WindowNovelty


def synthetic_adrs(people: int = 3, frames: int = 40, spread: float = 0.05, seed: int = 0):
    """``(people * frames, 45)`` ADRs around one random centre per person."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.5, 1.5, size=(people, NUM_ADRS))
    X = np.concatenate([c + spread * rng.standard_normal((frames, NUM_ADRS)) for c in centres])
    y = np.repeat([f"diver{i}" for i in range(people)], frames)
    return X, y


HEADS = [KNNClassifier(k=3), SVMClassifier(C=2.0, gamma=0.5, seed=1),
         SoftmaxNetClassifier(hidden=8, epochs=3, learning_rate=0.05, batch_size=16, seed=2)]


@pytest.mark.parametrize("head", HEADS, ids=lambda h: h.kind)
def test_clone_of_a_fitted_head_is_unfitted_with_the_same_params(head):
    X, y = synthetic_adrs()
    fitted = clone(head).fit(X, y)
    copy = clone(fitted)
    assert copy is not fitted and copy.get_params() == fitted.get_params() == head.get_params()
    with pytest.raises(NotFittedError):
        check_is_fitted(copy)
    check_is_fitted(fitted)
    np.testing.assert_array_equal(copy.fit(X, y).predict(X), fitted.predict(X))


def test_set_params_changes_what_fit_uses():
    X, y = synthetic_adrs()
    svm = SVMClassifier(gamma=0.5).fit(X, y)
    assert svm.gamma_ == 0.5
    svm.set_params(gamma=0.25, C=3.0).fit(X, y)  # a refit uses the new gamma, not the last fit's
    assert (svm.gamma_, svm.get_params()["C"]) == (0.25, 3.0)
    knn = KNNClassifier().set_params(k=7)
    assert knn.get_params() == {"k": 7}
    with pytest.raises(ValueError):
        knn.set_params(neighbours=3)


def test_clone_of_an_adr_classifier_clones_its_heads_and_drops_its_calibration():
    X, y = synthetic_adrs()
    model = ADRClassifier(KNNClassifier(k=3), name="Diver_KNN", novelty=WindowNovelty(),
                          window_head=KNNClassifier(k=3), window_frames=10, window_samples=5)
    model.fit(X, y)
    model.temperatures, model.method = {"frame": 1.5}, "frame"
    copy = clone(model)
    params = copy.get_params(deep=False)
    assert params["name"] == "Diver_KNN" and params["window_frames"] == 10
    assert params["head"] is not model.head and params["head"].get_params() == {"k": 3}
    assert not hasattr(params["head"], "classes_") and not hasattr(params["window_head"], "classes_")
    assert copy.get_params()["head__k"] == 3  # nested parameters, as in a grid search
    assert dict(copy.temperatures) == {} and copy.method is None  # learned state, not a parameter
    copy.fit(X, y)
    np.testing.assert_array_equal(copy.predict(X), model.predict(X))
    model.fit(X, y)
    assert dict(model.temperatures) == {} and model.method is None  # a refit is uncalibrated again


def test_grid_search_over_the_knn_heads_k_in_a_pipeline():
    X, y = synthetic_adrs(people=4, frames=30, spread=0.3, seed=3)
    search = GridSearchCV(Pipeline([("scale", StandardScaler()), ("knn", KNNClassifier())]),
                          {"knn__k": [1, 3, 5, 9]}, cv=3)
    search.fit(X, y)
    assert search.best_params_["knn__k"] in (1, 3, 5, 9)
    assert set(search.cv_results_["param_knn__k"]) == {1, 3, 5, 9}
    assert search.best_score_ > 0.9  # four well separated people
    assert set(search.predict(X)) <= set(y)
    direct = GridSearchCV(KNNClassifier(), {"k": [1, 15]}, cv=3).fit(X, y)
    assert direct.best_estimator_.k in (1, 15) and hasattr(direct.best_estimator_, "classes_")


def test_grid_search_over_an_adr_classifiers_nested_head_parameter():
    X, y = synthetic_adrs(people=3, frames=30, spread=0.2, seed=4)
    search = GridSearchCV(ADRClassifier(KNNClassifier()), {"head__k": [1, 5]}, cv=3).fit(X, y)
    assert search.best_estimator_.head.k == search.best_params_["head__k"]
