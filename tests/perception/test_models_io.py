"""Model directories: save/load round trips, corrupt or mismatched directories, on-line training."""

import json
import shutil

import numpy as np
import pytest

from perception.classifiers import MODEL_NAMES, ONLINE_MODEL_NAMES
from perception.errors import InputError
from perception.identify import METHODS, Identification, temperature_of
from perception.models import GAUSSIAN_PREFIX, MANIFEST, ModelSet, write_hashes
from perception.training import extract_features, train_all, train_online_models

import learning_fakes as fakes

TINY = fakes.TINY_PARAMS


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return fakes.trained_set(tmp_path_factory.mktemp("models") / "set", seed=2, n_per=60)


@pytest.fixture
def copy(trained, tmp_path):
    target = tmp_path / "copy"
    shutil.copytree(trained[1], target)
    return target


def edit_manifest(directory, change):
    path = directory / MANIFEST
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))


def test_all_ten_models_and_two_embeddings(trained):
    models, directory, _ = trained
    assert models.names == MODEL_NAMES
    assert set(models.embeddings) == {"All", "Diver"}
    assert models.labels == ("D0", "D1", "D2", "S0", "S1")
    assert list(models["Diver_NN_SVM"].classes_) == ["D0", "D1", "D2"]
    assert models["All_NN_KNN"].embedding is models.embeddings["All"]
    assert models["Diver_NN"].embedding is models.embeddings["Diver"]
    assert models["All_SVM"].embedding is None
    files = sorted(p.name for p in directory.iterdir())
    assert files == sorted([MANIFEST, "embedding_All.npz", "embedding_Diver.npz"] + [f"{n}.npz" for n in MODEL_NAMES])
    assert models.info["filter"]["total"] == 300
    assert 0.0 <= models.info["models"]["All_NN_SVM"]["train_accuracy"] <= 1.0


def test_save_load_round_trip_is_exact(trained):
    models, directory, test = trained
    loaded = ModelSet.load(directory)
    assert loaded.names == models.names
    assert loaded.params == models.params
    assert loaded.info["subjects"] == models.info["subjects"]
    for name in MODEL_NAMES:
        np.testing.assert_allclose(loaded[name].predict_proba(test.adrs), models[name].predict_proba(test.adrs),
                                   rtol=1e-6, atol=1e-9)
    for set_name in ("All", "Diver"):
        np.testing.assert_array_equal(loaded.embeddings[set_name].transform(test.adrs),
                                      models.embeddings[set_name].transform(test.adrs))


def test_identifier_entry_point(trained):
    models, directory, test = trained
    ident = ModelSet.load(directory).identifier("All_NN_SVM")
    assert ident.labels == ("D0", "D1", "D2", "S0", "S1")
    out = ident.identify(test.adrs[test.subject == "D1"][:50])
    assert isinstance(out, Identification)
    assert out.best == "D1"
    with pytest.raises(KeyError, match="no model"):
        models.identifier("Best_Model")


def test_missing_directory_and_manifest(tmp_path):
    with pytest.raises(InputError, match="no such models directory") as err:
        ModelSet.load(tmp_path / "nowhere")
    assert "nowhere" in str(err.value)
    with pytest.raises(InputError, match="missing manifest.json"):
        ModelSet.load(tmp_path)


def test_bad_json_manifest(copy):
    (copy / MANIFEST).write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON") as err:
        ModelSet.load(copy)
    assert str(copy / MANIFEST) in str(err.value)


def test_gaussian_likelihood_round_trips_and_a_version_2_directory_loads_without_it(trained, copy):
    models, directory, test = trained
    loaded = ModelSet.load(directory)
    windows = test.adrs[:40].reshape(4, 10, -1)
    for name in MODEL_NAMES:
        np.testing.assert_array_equal(loaded[name].gaussian_window_logits(windows),
                                      models[name].gaussian_window_logits(windows))
    # a directory written before the linear-Gaussian likelihood: five temperatures per model, no gaussian_*
    for name in MODEL_NAMES:
        with np.load(copy / f"{name}.npz") as npz:
            arrays = {k: npz[k] for k in npz.files if not k.startswith(GAUSSIAN_PREFIX)}
        arrays["temperatures"] = arrays["temperatures"][:5]
        arrays["length_temperatures"] = arrays["length_temperatures"][:, :5]
        np.savez(copy / f"{name}.npz", **arrays)

    def version_2(manifest):
        manifest["version"] = 2
        for entry in manifest["models"].values():
            entry["method"] = None if entry["method"] in ("gaussian", "combined") else entry["method"]
    edit_manifest(copy, version_2)
    write_hashes(copy)
    old = ModelSet.load(copy)
    assert old["All_NN_SVM"].gaussian is None and "gaussian" not in old["All_NN_SVM"].temperatures
    assert "combined" not in old["All_NN_SVM"].temperatures
    assert old["All_NN_SVM"].temperatures["vote"] == models["All_NN_SVM"].temperatures["vote"]
    with pytest.raises(ValueError, match="linear-Gaussian"):
        old.identifier("All_NN_SVM", method="gaussian")
    edit_manifest(copy, lambda m: m["models"]["All_KNN"].update(method="gaussian"))
    with pytest.raises(InputError, match="decision method 'gaussian'"):
        ModelSet.load(copy)


def test_wrong_version_and_format(copy):
    edit_manifest(copy, lambda m: m.update(version=99))
    with pytest.raises(InputError, match="version 99"):
        ModelSet.load(copy)
    edit_manifest(copy, lambda m: m.update(format="something-else"))
    with pytest.raises(InputError, match="'format'"):
        ModelSet.load(copy)


def test_unknown_model_name(copy):
    edit_manifest(copy, lambda m: m["models"].update(Best_Model=m["models"]["All_KNN"]))
    with pytest.raises(InputError, match="unknown model name 'Best_Model'"):
        ModelSet.load(copy)


def test_missing_model_file_is_named(copy):
    (copy / "Diver_SVM.npz").unlink()
    with pytest.raises(InputError, match="missing model file") as err:
        ModelSet.load(copy)
    assert "Diver_SVM.npz" in str(err.value)


def test_truncated_file_is_corrupt(copy):
    path = copy / "All_NN.npz"
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(InputError, match="corrupt model file") as err:
        ModelSet.load(copy)
    assert "All_NN.npz" in str(err.value)


def test_pickled_objects_are_not_loaded(copy):
    np.savez(copy / "All_KNN.npz", X=np.array([object()], dtype=object))
    with pytest.raises(InputError) as err:
        ModelSet.load(copy)
    assert "All_KNN.npz" in str(err.value)


def test_wrong_shapes_are_named(copy):
    shutil.copy(copy / "All_SVM.npz", copy / "All_NN_SVM.npz")  # 45-d head where 16-d expected
    with pytest.raises(InputError, match="takes 45 features") as err:
        ModelSet.load(copy)
    assert "All_NN_SVM.npz" in str(err.value)


def test_array_missing_inside_file(copy):
    with np.load(copy / "Diver_KNN.npz") as npz:
        arrays = {k: npz[k] for k in npz.files if k != "labels"}
    np.savez(copy / "Diver_KNN.npz", **arrays)
    with pytest.raises(InputError, match="missing array 'labels'"):
        ModelSet.load(copy)


def test_embedding_params_mismatch(copy):
    edit_manifest(copy, lambda m: m["params"]["embedding"].update(hidden_dims=[64, 16]))
    with pytest.raises(InputError, match="shape") as err:
        ModelSet.load(copy)
    assert "embedding_" in str(err.value)


def test_unknown_params_field(copy):
    edit_manifest(copy, lambda m: m["params"]["filter"].update(magic=1))
    with pytest.raises(InputError, match="unknown field 'magic'"):
        ModelSet.load(copy)


def test_head_kind_or_embedding_mismatch(copy):
    edit_manifest(copy, lambda m: m["models"]["All_NN_SVM"].update(embedding=None))
    with pytest.raises(InputError, match="refers to embedding"):
        ModelSet.load(copy)


def test_online_gaussian_keeps_the_pretrained_precision_with_the_divers_own_means(trained):
    """One short visit per diver cannot estimate a 45 x 45 covariance nor show the spread between
    visits: the on-line linear-Gaussian likelihood keeps the pre-trained one (its temperatures were
    calibrated with it) and takes the divers' means from the water."""
    from perception.features import log_adrs

    models, _, test = trained
    divers = np.isin(test.subject, ["D0", "D1", "D2"])
    X, y = test.adrs[divers], test.subject[divers]
    online = train_online_models(X, y, models)
    for name in online.names:
        gaussian, pretrained = online[name].gaussian, models[name].gaussian
        np.testing.assert_array_equal(gaussian.precision_, pretrained.precision_)
        means = np.stack([log_adrs(X[y == d]).mean(axis=0) for d in ["D0", "D1", "D2"]])
        np.testing.assert_allclose(gaussian.coef_, means @ pretrained.precision_)
        np.testing.assert_allclose(gaussian.intercept_, -0.5 * np.einsum("cd,de,ce->c", means,
                                                                           pretrained.precision_, means))
    # with the frames it was fitted on, a model's own precision gives the model back
    fitted = type(models["All_SVM"].gaussian)().fit(X, y)
    again = fitted.with_means(X, y)
    np.testing.assert_allclose(again.coef_, fitted.coef_, rtol=1e-6)
    np.testing.assert_allclose(again.intercept_, fitted.intercept_, rtol=1e-6)


def test_a_version_3_directory_loads_without_the_gaussian_precision(trained, copy):
    models, _, test = trained
    for name in MODEL_NAMES:
        with np.load(copy / f"{name}.npz") as npz:
            arrays = {k: npz[k] for k in npz.files if k != GAUSSIAN_PREFIX + "precision"}
        np.savez(copy / f"{name}.npz", **arrays)
    edit_manifest(copy, lambda m: [entry.pop("sha256", None) for entry in m["models"].values()])
    with pytest.raises(InputError, match="missing array 'precision'") as err:
        ModelSet.load(copy)  # version 4 needs it
    assert "All_KNN" in str(err.value)
    edit_manifest(copy, lambda m: m.update(version=3))
    write_hashes(copy)
    old = ModelSet.load(copy)
    assert old["All_NN_SVM"].gaussian.precision_ is None
    windows = test.adrs[:40].reshape(4, 10, -1)
    np.testing.assert_array_equal(old["All_NN_SVM"].gaussian_window_logits(windows),
                                  models["All_NN_SVM"].gaussian_window_logits(windows))
    # its on-line models fit the covariance on the dive's frames, as version-3 models did
    divers = np.isin(test.subject, ["D0", "D1", "D2"])
    online = train_online_models(test.adrs[divers], test.subject[divers], old)
    assert online["All_NN_SVM"].gaussian.precision_ is not None
    assert not np.allclose(online["All_NN_SVM"].gaussian.precision_, models["All_NN_SVM"].gaussian.precision_)


@pytest.mark.parametrize("change, message", [
    (lambda p: p[:44], r"has shape \(44, 45\)"),
    (lambda p: np.triu(p), "not symmetric"),
    (lambda p: np.where(np.eye(45, dtype=bool), np.nan, p), "gaussian_precision. contains NaN"),
])
def test_a_bad_gaussian_precision_is_named(copy, change, message):
    with np.load(copy / "Diver_SVM.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[GAUSSIAN_PREFIX + "precision"] = change(arrays[GAUSSIAN_PREFIX + "precision"])
    np.savez(copy / "Diver_SVM.npz", **arrays)
    edit_manifest(copy, lambda m: m["models"]["Diver_SVM"].pop("sha256", None))
    with pytest.raises(InputError, match=message) as err:
        ModelSet.load(copy)
    assert "Diver_SVM" in str(err.value)


def test_file_name_outside_directory_refused(copy):
    edit_manifest(copy, lambda m: m["models"]["All_KNN"].update(file="../All_KNN.npz"))
    with pytest.raises(InputError, match="inside the directory"):
        ModelSet.load(copy)


def test_online_training_of_the_six_models(trained, tmp_path):
    models, _, test = trained
    divers = np.isin(test.subject, ["D0", "D1", "D2"])
    online = train_online_models(test.adrs[divers], test.subject[divers], models)
    assert online.names == ONLINE_MODEL_NAMES
    assert online["All_NN_SVM"].embedding is models.embeddings["All"]
    for name in online.names:
        assert list(online[name].classes_) == ["D0", "D1", "D2"]
        # the linear-Gaussian likelihood learns the divers in the water too
        assert list(online[name].gaussian.classes_) == ["D0", "D1", "D2"]
        assert online[name].method == models[name].method
    back = ModelSet.load(online.save(tmp_path / "online"))
    windows = test.adrs[divers][:30].reshape(3, 10, -1)
    np.testing.assert_allclose(back["All_NN_SVM"].gaussian_window_logits(windows),
                               online["All_NN_SVM"].gaussian_window_logits(windows))
    np.testing.assert_allclose(back["Diver_NN_KNN"].predict_proba(test.adrs[:20]),
                               online["Diver_NN_KNN"].predict_proba(test.adrs[:20]))
    with pytest.raises(ValueError, match="at least 2"):
        train_online_models(test.adrs[:30], ["D0"] * 30, models)
    with pytest.raises(ValueError, match="NaN"):
        train_online_models(np.full((30, 45), np.nan), ["D0", "D1"] * 15, models)


def test_training_refuses_too_few_divers_or_poses():
    one_diver = fakes.dataset(n_divers=1, n_swimmers=2, n_per=30)
    with pytest.raises(InputError, match="1 diver"):
        train_all(one_diver, TINY, epochs=1, progress=False)
    few = fakes.dataset(n_divers=2, n_swimmers=1, n_per=30)
    keep = (few.subject != "D1") | (few.frame < 4)
    with pytest.raises(InputError, match="too few poses") as err:
        train_all(few.select(keep), TINY, epochs=1, progress=False)
    assert "D1: 4" in str(err.value)


def test_every_pose_filtered_names_file_and_rules():
    data = fakes.dataset(n_divers=2, n_swimmers=0, n_per=10)
    data.keypoints[..., 1] *= -1.0  # upside down: hips above shoulders
    data.source = "upside_down.csv"
    with pytest.raises(InputError, match="every one of the 20 poses") as err:
        train_all(data, TINY, epochs=1, progress=False)
    assert "upside_down.csv" in str(err.value)
    assert "hips_below_shoulders: 20" in str(err.value)


def test_training_is_deterministic_for_a_seed(trained):
    models, _, test = trained
    train, _ = fakes.same_split(seed=2, n_per_train=60, n_per_test=60, noise=0.004)
    again = train_all(train, TINY, epochs=3, progress=False)
    for name in MODEL_NAMES:
        np.testing.assert_array_equal(again[name].predict_proba(test.adrs), models[name].predict_proba(test.adrs))


def test_missing_keypoints_are_filtered_before_any_model():
    data = fakes.dataset(n_divers=2, n_swimmers=1, n_per=40, seed=5, noise=0.004)
    data.keypoints[::4, 7] = (np.nan, np.nan, 0.0)  # a left elbow missing in every 4th pose
    feats = extract_features(data, TINY)
    assert feats.report.rejections["missing_keypoint"] == 30
    assert len(feats) <= 90 and np.isfinite(feats.adrs).all()
    models = train_all(data, TINY, epochs=1, progress=False)
    assert models.info["filter"]["rejected_by_rule"]["missing_keypoint"] == 30
    assert len(models["All_KNN"].head.X_) == len(feats)


def test_temperatures_per_window_length_are_calibrated_saved_and_carried_online(trained, tmp_path):
    models, directory, test = trained
    ident = models.params.identify
    model = models["All_NN_SVM"]
    assert model.temperature_lengths == (ident.frames, 2 * ident.frames, ident.max_frames)  # 50, 100, 200
    likelihood = model.length_temperatures["likelihood"]
    assert likelihood[0] == pytest.approx(model.temperatures["likelihood"])
    assert likelihood[0] < likelihood[1] < likelihood[2]  # frames of one session are not independent
    assert temperature_of(model, "likelihood", 200) == pytest.approx(likelihood[2])
    assert temperature_of(model, "likelihood", 400) == pytest.approx(2 * likelihood[2])
    table = models.info["calibration"]["models"]["All_NN_SVM"]["methods"]["likelihood"]["by_length"]
    assert sorted(table, key=int) == ["50", "100", "200"]
    # every method is calibrated at every length, "combined" too (from its parts at their temperatures)
    assert set(model.length_temperatures) == set(METHODS)
    assert all(t > 0 for t in model.length_temperatures["combined"])
    # the summed Gaussian's temperature grows with the length, as the head's likelihood's does
    gaussian = model.length_temperatures["gaussian"]
    assert gaussian[0] < gaussian[1] < gaussian[2]
    loaded = ModelSet.load(directory)["All_NN_SVM"]
    assert loaded.temperature_lengths == model.temperature_lengths
    assert set(loaded.length_temperatures) == set(model.length_temperatures)
    for method, curve in model.length_temperatures.items():
        assert loaded.length_temperatures[method] == pytest.approx(curve)
    divers = np.isin(test.subject, ["D0", "D1", "D2"])
    online = train_online_models(test.adrs[divers], test.subject[divers], models)
    assert online["All_NN_SVM"].length_temperatures == model.length_temperatures
    back = ModelSet.load(online.save(tmp_path / "online"))["All_NN_SVM"]
    assert back.temperature_lengths == model.temperature_lengths


def test_each_method_s_held_out_edge_over_gaussian_is_reported_with_its_standard_error(trained):
    """The report says whether a chosen method beats the plain reference's by more than chance:
    its accuracy minus gaussian's per held-out (fold, person) unit, averaged, with its standard error."""
    models = trained[0]
    report = models.info["calibration"]
    for name, entry in report["models"].items():
        methods = entry["methods"]
        people = len(models[name].classes_)
        for method, row in methods.items():
            edge = row["advantage_over_gaussian"]
            assert edge["units"] == report["folds"] * people
            # every unit holds the same number of windows, so the mean over units is the accuracy gap
            assert edge["mean"] == pytest.approx(row["accuracy"] - methods["gaussian"]["accuracy"], abs=1e-9)
            assert edge["se"] >= 0
        assert methods["gaussian"]["advantage_over_gaussian"] == {"mean": 0.0, "se": 0.0,
                                                                   "units": report["folds"] * people}
        # the chosen method is gaussian unless it beats gaussian by more than the margin's standard errors
        margin = models.params.identify.method_choice_margin
        beating = {m for m, row in methods.items() if m != "gaussian"
                   and row["advantage_over_gaussian"]["mean"] > margin * row["advantage_over_gaussian"]["se"]}
        assert entry["method"] == "gaussian" if not beating else entry["method"] in beating


def test_the_advantage_is_averaged_over_units_with_the_standard_error_between_them():
    from perception.training import method_advantages

    truth = [np.zeros(8, dtype=int)]
    units = [np.array(["a"] * 4 + ["b"] * 4)]
    right, wrong = np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])
    reference = np.concatenate([right, right, wrong, wrong, right, right, wrong, wrong])  # half of each unit
    better = np.concatenate([right] * 4 + [right, right, wrong, wrong])  # all of a, half of b
    edge = method_advantages({"gaussian": [reference], "window": [better]}, truth, units)
    assert edge["window"] == {"mean": pytest.approx(0.25), "se": pytest.approx(0.25), "units": 2}
    assert edge["gaussian"] == {"mean": 0.0, "se": 0.0, "units": 2}
    assert method_advantages({"window": [better]}, truth, units) == {}  # no reference scored, nothing to compare


def test_another_method_replaces_gaussian_only_beyond_the_margin_of_standard_errors():
    from perception.training import choose_method

    figures = {"gaussian": {"accuracy": 0.90, "nll": 0.3}, "window": {"accuracy": 0.93, "nll": 0.4},
               "likelihood": {"accuracy": 0.95, "nll": 0.2}}
    edges = {"gaussian": {"mean": 0.0, "se": 0.0}, "window": {"mean": 0.03, "se": 0.01},
             "likelihood": {"mean": 0.05, "se": 0.06}}
    assert choose_method(figures, edges, 1.0) == "window"  # likelihood's larger edge is within its noise
    assert choose_method(figures, edges, 3.0) == "gaussian"  # window's edge is exactly 3 SE: not more
    assert choose_method(figures, edges, 0.0) == "likelihood"  # margin 0: the most accurate
    assert choose_method(figures, {}, 1.0) == "likelihood"  # nothing to compare with: the most accurate
    del figures["gaussian"]
    assert choose_method(figures, edges, 1.0) == "likelihood"


@pytest.mark.parametrize("change, message", [
    (lambda a: a.pop("temperature_lengths"), "only one of the arrays"),
    (lambda a: a.update(temperature_lengths=np.array([100, 50, 200])), "increasing window lengths"),
    (lambda a: a.update(length_temperatures=np.ones((2, len(METHODS)))), f"expected 3 x {len(METHODS)} floats"),
    (lambda a: a.update(length_temperatures=-np.ones((3, len(METHODS)))), "positive numbers"),
])
def test_bad_temperatures_per_length_are_named(copy, change, message):
    with np.load(copy / "Diver_SVM.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    change(arrays)
    np.savez(copy / "Diver_SVM.npz", **arrays)
    edit_manifest(copy, lambda m: m["models"]["Diver_SVM"].pop("sha256", None))
    with pytest.raises(InputError, match=message) as err:
        ModelSet.load(copy)
    assert "Diver_SVM" in str(err.value)
