"""Open-set rejection by distance: calibration, decisions, streaming, persistence."""

import shutil

import numpy as np
import pytest

from perception.errors import InputError
from perception.identify import METHODS
from perception.models import ModelSet, write_hashes
from perception.novelty import ARRAY_KEYS, SINGLE_SESSION_MARGIN, WindowNovelty
from perception.params import override
from perception.training import train_online_models

import learning_fakes as fakes

POPULATION_ARRAYS = ("novelty_population_mean", "novelty_population_precision")


def clusters(n_per, centres, spread, rng, shift=0.0):
    """Positive ADR-like rows: log-normal around each centre, a session ``shift`` added in log space."""
    L = np.concatenate([c + shift + spread * rng.normal(size=(n_per, len(c))) for c in centres])
    return np.exp(L), np.repeat(np.arange(len(centres)), n_per)


def sessions_of(rng, centres, n_per, spread, shifts):
    parts = [clusters(n_per, centres, spread, rng, shift) for shift in shifts]
    X = np.concatenate([p[0] for p in parts])
    y = np.concatenate([p[1] for p in parts])
    return X, y, np.repeat([f"s{i}" for i in range(len(shifts))], len(centres) * n_per)


def test_known_windows_score_low_and_a_stranger_high():
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 0.3, (3, 45))
    X, y = clusters(400, centres, 0.1, rng)
    nov = WindowNovelty(frames=20).fit(X, y, 3)
    assert not nov.cross_session_ and nov.radius_ == pytest.approx(nov.in_session_radius_ * SINGLE_SESSION_MARGIN)
    known = np.exp(np.stack([centres[1] + 0.1 * rng.normal(size=(20, 45)) for _ in range(50)]))
    stranger = np.exp(np.stack([rng.normal(0, 0.3, 45) + 0.1 * rng.normal(size=(20, 45)) for _ in range(50)]))
    assert np.quantile(nov.score(known), 0.95) < 1.0
    assert np.min(nov.score(stranger)) > 3.0


def test_the_radius_is_calibrated_across_sessions():
    """Known people from a new session (shifted) stay inside a cross-session radius, not an in-session one.

    The radius alone (no camera directions ignored): each session moves
    everyone a little, in a new direction every time."""
    rng = np.random.default_rng(5)
    centres = rng.normal(0, 0.3, (3, 45))
    shifts = [rng.normal(0, 0.02, 45) for _ in range(3)]  # each session moves everyone a little
    X, y, sessions = sessions_of(rng, centres, 150, 0.1, shifts)
    cross = WindowNovelty(frames=20).fit(X, y, 3, sessions)
    assert cross.cross_session_ and cross.sessions_ == 3
    assert cross.radius_ > 1.2 * cross.in_session_radius_
    new_dive, ny = clusters(100, centres, 0.1, rng, rng.normal(0, 0.02, 45))
    windows = np.stack([new_dive[ny == c][rng.choice(100, 20, replace=False)] for c in range(3) for _ in range(30)])
    assert np.mean(cross.score(windows) > 1.0) < 0.1
    in_session = cross.score(windows) * cross.radius_ / cross.in_session_radius_
    assert np.mean(in_session > 1.0) > 0.5  # the training session's own spread would reject them


def test_days_filmed_alike_are_held_out_with_their_twin_so_a_new_set_up_stays_inside():
    """Six days, three camera set-ups each filmed twice (a set-up's two days
    share its shift, each day adds a little of its own). Leaving one day out
    while its twin stays in the fit measures only the day: a dive filmed with
    a fourth set-up then falls outside. Leaving the twin out too measures the
    set-up, and keeps it inside; with three sessions there is no twin to leave."""
    rng = np.random.default_rng(11)
    centres = rng.normal(0, 0.3, (3, 45))
    setups = [rng.normal(0, 0.03, 45) for _ in range(3)]
    shifts = [setups[i % 3] + rng.normal(0, 0.005, 45) for i in range(6)]
    X, y, sessions = sessions_of(rng, centres, 80, 0.1, shifts)
    twin = WindowNovelty(frames=20).fit(X, y, 3, sessions)
    plain = WindowNovelty(frames=20, twin_out=False).fit(X, y, 3, sessions)
    assert twin._twins(np.log(X), y, sessions, rng) == {f"s{i}": f"s{(i + 3) % 6}" for i in range(6)}
    assert twin.radius_ > 1.15 * plain.radius_
    assert twin.twins_ == {f"s{i}": f"s{(i + 3) % 6}" for i in range(6)} and plain.twins_ == {}
    new_set_up, ny = clusters(100, centres, 0.1, rng, rng.normal(0, 0.03, 45))
    windows = np.stack([new_set_up[ny == c][rng.choice(100, 20, replace=False)] for c in range(3) for _ in range(30)])
    assert np.mean(twin.score(windows) > 1.0) < 0.1
    assert np.mean(plain.score(windows) > 1.0) > 2 * max(np.mean(twin.score(windows) > 1.0), 0.05)
    three = np.isin(sessions, ["s0", "s1", "s2"])
    assert WindowNovelty(frames=20)._twins(np.log(X[three]), y[three], sessions[three], rng) == {}
    alike = WindowNovelty(frames=20).fit(X[three], y[three], 3, sessions[three])
    unlike = WindowNovelty(frames=20, twin_out=False).fit(X[three], y[three], 3, sessions[three])
    assert alike.radius_ == unlike.radius_
    from perception.params import PaperParams
    from perception.training import novelty_calibration
    assert novelty_calibration(PaperParams()).twin_out
    assert not novelty_calibration(override(PaperParams(), ["identify.novelty_twin_out=false"])).twin_out


def test_the_cameras_common_shift_is_ignored_and_a_close_stranger_still_stands_out():
    """Sessions filmed from other distances and heights move everyone alike, along
    the camera's few directions. Ignoring them keeps a known person from a dive
    shot farther along them inside, and a stranger close to a known person —
    4 % away in other directions — outside; with them, the radius must grow to
    cover the camera, and the stranger passes for known."""
    rng = np.random.default_rng(7)
    centres = rng.normal(0, 0.3, (3, 45))
    camera = np.linalg.qr(rng.normal(size=(45, 2)))[0].T  # (2, 45) orthonormal
    shifts = [camera.T @ a for a in ([0.15, 0.0], [-0.1, 0.1], [0.0, -0.15])]
    X, y, sessions = sessions_of(rng, centres, 150, 0.1, shifts)
    ignoring = WindowNovelty(frames=20, camera_dims=2).fit(X, y, 3, sessions)
    keeping = WindowNovelty(frames=20).fit(X, y, 3, sessions)
    assert ignoring.camera_basis_.shape == (2, 45) and keeping.camera_basis_.shape == (0, 45)
    assert np.linalg.svd(ignoring.camera_basis_ @ camera.T)[1].min() > 0.95  # found the camera's directions
    dive_shift = camera.T @ np.array([0.2, 0.15])  # farther along them than any training session
    dive, owner = clusters(100, centres, 0.1, rng, dive_shift)
    known = np.stack([dive[owner == c][rng.choice(100, 20, replace=False)] for c in range(3) for _ in range(30)])
    away = rng.normal(size=45)
    away -= camera.T @ (camera @ away)
    away *= 0.04 / np.sqrt(np.mean(away ** 2))
    frames, _ = clusters(100, [centres[0] + away], 0.1, rng, dive_shift)
    stranger = np.stack([frames[rng.choice(100, 20, replace=False)] for _ in range(30)])
    assert np.mean(ignoring.score(known) > 1) < 0.05 and np.mean(ignoring.score(stranger) > 1) > 0.9
    assert keeping.radius_ > 1.5 * ignoring.radius_ and np.mean(keeping.score(stranger) > 1) < 0.5
    back = WindowNovelty.from_arrays(ignoring.to_arrays(), 45, 3)
    assert np.allclose(back.score(stranger), ignoring.score(stranger))
    online = ignoring.with_centroids(X[sessions == "s0"], y[sessions == "s0"], 3)
    assert online.camera_basis_ is ignoring.camera_basis_


def test_a_few_frames_per_person_still_calibrate_and_online_centroids_keep_the_radius():
    """Online: ~F frames per diver; the bootstrap still gives a positive radius."""
    rng = np.random.default_rng(1)
    centres = rng.normal(0, 0.3, (3, 45))
    X, y = clusters(50, centres, 0.05, rng)
    nov = WindowNovelty(frames=50).fit(X, y, 3)
    assert nov.radius_ > 0 and np.isfinite(nov.radius_)
    others = rng.normal(0, 0.3, (2, 45))
    Xo, yo = clusters(60, others, 0.05, rng)
    online = nov.with_centroids(Xo, yo, 2)
    # the larger of the pre-trained radius, widened by the centroid's own (60 frames: the radius at
    # F), and the one this dive's own frames need
    assert online.centroid_radius_ == nov.radius_at(60) == nov.radius_
    assert online.radius_ == max(np.hypot(nov.radius_, nov.radius_), online.water_radius_)
    assert online.precision_ is nov.precision_
    assert online.water_radius_ == pytest.approx(nov.radius_, rel=0.25)  # same noise, alike
    assert online.score(Xo[yo == 1][None, :50]).item() < 1.0
    assert nov.score(Xo[yo == 1][None, :50]).item() > 1.0


def test_arrays_round_trip_and_bad_arrays_are_named():
    rng = np.random.default_rng(2)
    X, y = clusters(30, rng.normal(0, 0.3, (2, 45)), 0.1, rng)
    nov = WindowNovelty(frames=10).fit(X, y, 2)
    arrays = nov.to_arrays()
    assert set(arrays) == set(ARRAY_KEYS) - set(POPULATION_ARRAYS)  # no background population asked for
    back = WindowNovelty.from_arrays(arrays, 45, 2)
    windows = X[:40].reshape(4, 10, 45)
    np.testing.assert_array_equal(back.score(windows), nov.score(windows))
    with pytest.raises(ValueError, match="novelty_centroids"):
        WindowNovelty.from_arrays(arrays, 45, 3)
    with pytest.raises(ValueError, match="positive"):
        WindowNovelty.from_arrays({**arrays, "novelty_radius": np.array(0.0)}, 45, 2)
    with pytest.raises(ValueError, match="NaN"):
        WindowNovelty.from_arrays({**arrays, "novelty_precision": np.full((45, 45), np.nan)}, 45, 2)
    zero = windows.copy()
    zero[1, 2, 3] = 0.0  # a zero distance has no log: refused by name, not scored as infinitely far
    with pytest.raises(ValueError, match="positive ratios"):
        nov.score(zero)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    return fakes.trained_set(tmp_path_factory.mktemp("models") / "set", seed=3, n_per=80)


def _frames(feats, subject, n=50):
    return feats.adrs[feats.subject == subject][:n]


@pytest.mark.parametrize("name", ["Diver_SVM", "Diver_NN_KNN"])
def test_identifier_rejects_a_stranger_by_distance_not_a_known_diver(trained, name):
    models, _, test = trained
    ident = models.identifier(name)
    swimmer, diver = _frames(test, "S0"), _frames(test, "D1")
    out = ident.identify(swimmer)
    assert out.novelty is not None and out.novelty > models.params.identify.reject_novelty
    assert out.label is None and out.best in ("D0", "D1", "D2")
    known = ident.identify(diver)
    assert known.label == "D1" and known.novelty < models.params.identify.reject_novelty
    # the rule is a parameter: off, the stranger is (wrongly) taken for its best match
    off = models.identifier(name, override(models.params, ["identify.reject_novelty=none"]).identify)
    lenient = off.identify(swimmer)
    assert lenient.novelty is None
    assert lenient.label == out.best or lenient.confidence < off.params.reject_threshold


@pytest.mark.parametrize("method", METHODS)
def test_streaming_evidence_gives_the_same_novelty(trained, method):
    models, _, test = trained
    ident = models.identifier("Diver_NN_SVM", method=method)
    frames = _frames(test, "S1")
    evidence = ident.evidence()
    for row in frames:
        evidence.add(row)
    streamed, batch = evidence.identify(), ident.identify(frames)
    assert streamed.label == batch.label
    assert streamed.novelty == pytest.approx(batch.novelty, rel=1e-6)
    assert streamed.confidence == pytest.approx(batch.confidence, rel=1e-6)


def test_decide_matches_identify_window_by_window(trained):
    """decide is the fixed-window rule; identify is the same with max_frames = F (the paper's
    decision), and names someone only when clearly known when it may gather more (sequential)."""
    models, _, test = trained
    windows = np.stack([_frames(test, s, 40) for s in ("D0", "S0", "D2", "S1")])
    fixed = override(models.params, ["identify.frames=40", "identify.max_frames=40"]).identify
    ident = models.identifier("Diver_KNN", fixed)
    best, confidence, accepted, novelty = ident.decide_with_novelty(windows)
    for w in range(len(windows)):
        one = ident.identify(windows[w])
        assert one.novelty == pytest.approx(novelty[w]) and (one.label is not None) == accepted[w]
        assert one.decisive
    assert list(accepted) == [True, False, True, False]
    sequential = models.identifier("Diver_KNN")
    assert sequential.sequential
    for w in range(len(windows)):
        one = sequential.identify(windows[w])
        clear_known = one.confidence >= 0.5 and one.novelty <= 0.8
        assert (one.label is not None) == clear_known == bool(sequential.accepts(confidence[w], novelty[w]))


def test_calibration_survives_save_and_load(trained):
    models, directory, test = trained
    loaded = ModelSet.load(directory)
    frames = _frames(test, "S0")
    for name in ("Diver_SVM", "All_NN", "Diver_NN_SVM"):
        assert loaded[name].novelty is not None
        assert loaded.identifier(name).identify(frames).novelty == pytest.approx(
            models.identifier(name).identify(frames).novelty, rel=1e-6)


def test_models_without_calibration_load_with_confidence_rejection_only(trained, tmp_path):
    models, directory, test = trained
    old = tmp_path / "old"
    shutil.copytree(directory, old)
    with np.load(old / "Diver_SVM.npz") as npz:
        arrays = {k: npz[k] for k in npz.files if k not in ARRAY_KEYS}
    np.savez(old / "Diver_SVM.npz", **arrays)
    write_hashes(old)  # an edited file is refused until its hash is recorded again
    loaded = ModelSet.load(old)
    assert loaded["Diver_SVM"].novelty is None
    out = loaded.identifier("Diver_SVM").identify(_frames(test, "D0"))
    assert out.novelty is None and out.label == "D0"


def test_corrupt_calibration_is_named(trained, tmp_path):
    _, directory, _ = trained
    bad = tmp_path / "bad"
    shutil.copytree(directory, bad)
    with np.load(bad / "All_NN.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["novelty_centroids"] = arrays["novelty_centroids"][:, :3]  # not 45 log-ADRs
    np.savez(bad / "All_NN.npz", **arrays)
    with pytest.raises(InputError, match="open-set calibration of All_NN") as err:
        ModelSet.load(bad)
    assert "All_NN.npz" in str(err.value)


def test_online_models_are_calibrated_on_the_frames_met(trained):
    models, _, test = trained
    divers = ["D0", "D1", "D2"]
    X = np.concatenate([_frames(test, d) for d in divers])
    y = np.repeat(divers, 50)
    online = train_online_models(X, y, models)
    for name in online.names:
        assert online[name].novelty is not None
        assert online.identifier(name).identify(_frames(test, "D2")).label == "D2"


def test_online_radius_grows_to_a_noisier_dive_and_still_rejects_a_stranger():
    """The water is another session: its noise, measured on the frames collected, sets the radius."""
    rng = np.random.default_rng(3)
    centres = rng.normal(0, 0.3, (3, 45))
    X, y = clusters(300, centres, 0.05, rng)
    nov = WindowNovelty(frames=50).fit(X, y, 3)
    others = rng.normal(0, 0.3, (3, 45))
    Xo, yo = clusters(60, others, 0.15, rng)  # three times the training noise
    online = nov.with_centroids(Xo, yo, 3)
    assert online.water_radius_ > 1.5 * nov.radius_ and online.radius_ == online.water_radius_
    # new windows of the divers met, from later in the same noisy dive
    later = np.stack([np.exp(others[c] + 0.15 * rng.normal(size=(50, 45))) for c in range(3) for _ in range(20)])
    assert np.mean(online.score(later) > 1.0) <= 0.05
    pretrained_units = online.score(later) * online.radius_ / nov.radius_
    assert np.mean(pretrained_units > 1.0) > 0.5  # the training noise's radius would reject them
    stranger = np.exp(rng.normal(0, 0.3, 45) + 0.15 * rng.normal(size=(20, 50, 45)))
    assert np.min(online.score(stranger)) > 1.0


def test_in_water_radius_needs_enough_frames_to_split():
    rng = np.random.default_rng(4)
    centres = rng.normal(0, 0.3, (2, 45))
    X, y = clusters(200, centres, 0.05, rng)
    nov = WindowNovelty(frames=50).fit(X, y, 2)
    few, fy = clusters(4, centres, 0.05, rng)
    assert nov.in_water_radius(np.log(few), fy) == 0.0
    assert nov.with_centroids(few, fy, 2).radius_ == pytest.approx(np.sqrt(2) * nov.radius_)


def test_a_diver_met_again_on_another_visit_stays_inside_the_online_radius():
    """The on-line centroid is one visit's window: a later visit (its own shift, like a new
    session's) lies one window from it, not one window from the person's mean."""
    rng = np.random.default_rng(6)
    centres = rng.normal(0, 0.3, (3, 45))
    shifts = [rng.normal(0, 0.02, 45) for _ in range(6)]
    X, y, sessions = sessions_of(rng, centres, 150, 0.1, shifts)
    nov = WindowNovelty(frames=50).fit(X, y, 3, sessions)
    divers = rng.normal(0, 0.3, (3, 45))

    def visit(c, frames):  # one visit: the diver's own shift for it, then the frames' noise
        return np.exp(divers[c] + rng.normal(0, 0.02, 45) + 0.1 * rng.normal(size=(frames, 45)))

    collected = np.concatenate([visit(c, 50) for c in range(3)])
    online = nov.with_centroids(collected, np.repeat(np.arange(3), 50), 3)
    later = np.stack([visit(c, 50) for c in range(3) for _ in range(40)])
    assert np.mean(online.score(later) > 1.0) <= 0.05
    # clearly known (at most 0.8 radii, IdentifyParams.decisive_margin), where the plain pre-trained
    # radius left most of them too close to call
    plain_radius = max(nov.radius_, online.water_radius_)
    assert np.median(online.score(later)) < 0.8 < np.median(online.score(later) * online.radius_ / plain_radius)
    stranger = np.exp(rng.normal(0, 0.3, (20, 1, 45)) + 0.1 * rng.normal(size=(20, 50, 45)))
    assert np.min(online.score(stranger)) > 1.0


def test_the_radius_is_calibrated_at_longer_windows_and_a_known_person_shrinks_while_a_stranger_stays():
    rng = np.random.default_rng(6)
    centres = rng.normal(0, 0.3, (3, 45))
    shifts = [rng.normal(0, 0.01, 45) for _ in range(3)]
    X, y, sessions = sessions_of(rng, centres, 400, 0.15, shifts)
    nov = WindowNovelty(frames=20, max_frames=80).fit(X, y, 3, sessions)
    assert list(nov.lengths_) == [20, 40, 80]
    assert nov.radii_[0] == nov.radius_ and np.all(np.diff(nov.radii_) <= 0) and nov.radii_[-1] < 0.8 * nov.radius_
    assert nov.radius_at(10) == nov.radius_ and nov.radius_at(1000) == nov.radii_[-1]
    assert nov.radii_[-1] < nov.radius_at(60) < nov.radii_[1]
    person = np.exp(centres[0] + 0.15 * rng.normal(size=(80, 45)))
    near = 0.6 * centres[0] + 0.4 * rng.normal(0, 0.3, 45)  # a stranger between the known and nobody
    stranger = np.exp(near + 0.15 * rng.normal(size=(80, 45)))
    raw = lambda windows: nov.score(windows) * np.array([nov.radius_at(w.shape[0]) for w in windows])
    assert raw(person[None])[0] < 0.7 * raw(person[None, :20])[0]  # the known person's distance shrinks
    assert nov.score(stranger[None])[0] > nov.score(stranger[None, :20])[0]  # the stranger's novelty grows


def test_models_without_lengths_load_with_one_radius_and_bad_lengths_are_named():
    rng = np.random.default_rng(7)
    X, y = clusters(200, rng.normal(0, 0.3, (2, 45)), 0.1, rng)
    arrays = WindowNovelty(frames=10, max_frames=40).fit(X, y, 2).to_arrays()
    old = {k: v for k, v in arrays.items() if k not in ("novelty_lengths", "novelty_radii")}
    back = WindowNovelty.from_arrays(old, 45, 2)
    assert list(back.lengths_) == [10] and back.radius_at(40) == back.radius_
    with pytest.raises(ValueError, match="comes with the other"):
        WindowNovelty.from_arrays({**old, "novelty_lengths": arrays["novelty_lengths"]}, 45, 2)
    with pytest.raises(ValueError, match="increasing"):
        WindowNovelty.from_arrays({**arrays, "novelty_lengths": arrays["novelty_lengths"][::-1].copy()}, 45, 2)
    with pytest.raises(ValueError, match="finite and positive"):
        WindowNovelty.from_arrays({**arrays, "novelty_radii": -arrays["novelty_radii"]}, 45, 2)
    with pytest.raises(ValueError, match="same one-dimensional"):
        WindowNovelty.from_arrays({**arrays, "novelty_radii": arrays["novelty_radii"][:1]}, 45, 2)


@pytest.fixture(scope="module")
def synthetic_divers():
    """Three divers and three swimmers of ``diverid synth``'s renderer over six days, and a test day."""
    from perception.synth import SynthConfig, generate
    from perception.training import extract_features

    train, test = generate(SynthConfig(n_divers=3, n_swimmers=3, train_frames=360, test_frames=300, seed=4))
    return extract_features(train), extract_features(test)


def _windows_of(feats, frames=50):
    from perception.evaluation import window_indices

    idx, owner = window_indices(feats, np.arange(len(feats)), frames)
    return feats.adrs[idx], owner


def test_a_background_population_makes_the_distance_a_likelihood_ratio(synthetic_divers):
    """With ``population`` the squared distance to the nearest known diver loses the squared
    distance to the population's mean; the radius is calibrated on that, across sessions,
    so the known divers of a new day stay inside."""
    from perception.population import background_population

    train, test = synthetic_divers
    divers = train.select(train.role == "diver")
    names, yi = np.unique(divers.subject, return_inverse=True)
    plain = WindowNovelty(frames=50, max_frames=200).fit(divers.adrs, yi, 3, divers.session)
    ratio = WindowNovelty(frames=50, max_frames=200, population=True).fit(divers.adrs, yi, 3, divers.session)
    mean, precision = background_population(50)
    np.testing.assert_array_equal(ratio.population_mean_, mean)
    assert plain.population_mean_ is None and ratio.cross_session_
    windows, owner = _windows_of(test)
    L = np.log(windows).mean(axis=1)
    diff = L[:, None, :] - ratio.centroids_[None]
    nearest = np.einsum("wcd,de,wce->wc", diff, ratio.precision_, diff).min(axis=1)
    typical = np.einsum("wd,de,we->w", L - mean, precision, L - mean)
    expected = np.sqrt(np.maximum(nearest - typical, 0.0) / 45) / ratio.radius_
    np.testing.assert_allclose(ratio.score(windows), expected, rtol=1e-9)
    known = np.isin(owner, names)
    assert np.mean(ratio.score(windows[known]) > 1.0) <= 0.1
    # the population only ever lowers a window's distance; the radius is calibrated on the lowered ones
    assert np.all(ratio.score(windows) * ratio.radius_ <= plain.score(windows) * plain.radius_ + 1e-12)


def test_a_background_population_round_trips_and_bad_population_arrays_are_named(synthetic_divers):
    train, test = synthetic_divers
    divers = train.select(train.role == "diver")
    _, yi = np.unique(divers.subject, return_inverse=True)
    nov = WindowNovelty(frames=50, population=True).fit(divers.adrs, yi, 3, divers.session)
    arrays = nov.to_arrays()
    assert set(arrays) == set(ARRAY_KEYS)
    back = WindowNovelty.from_arrays(arrays, 45, 3)
    assert back.population
    windows, _ = _windows_of(test)
    np.testing.assert_array_equal(back.score(windows), nov.score(windows))
    mean, precision = POPULATION_ARRAYS
    with pytest.raises(ValueError, match="novelty_population_precision.*comes with"):
        WindowNovelty.from_arrays({k: v for k, v in arrays.items() if k != precision}, 45, 3)
    with pytest.raises(ValueError, match="shapes"):
        WindowNovelty.from_arrays({**arrays, mean: arrays[mean][:44]}, 45, 3)
    with pytest.raises(ValueError, match="NaN"):
        WindowNovelty.from_arrays({**arrays, mean: np.full(45, np.nan)}, 45, 3)
    lopsided = arrays[precision].copy()
    lopsided[0, 1] += 1.0
    with pytest.raises(ValueError, match="not symmetric"):
        WindowNovelty.from_arrays({**arrays, precision: lopsided}, 45, 3)


def test_online_centroids_keep_the_background_population(synthetic_divers):
    train, test = synthetic_divers
    divers = train.select(train.role == "diver")
    _, yi = np.unique(divers.subject, return_inverse=True)
    nov = WindowNovelty(frames=50, population=True).fit(divers.adrs, yi, 3, divers.session)
    met = test.select(test.role == "diver")
    _, met_y = np.unique(met.subject, return_inverse=True)
    online = nov.with_centroids(met.adrs, met_y, 3)
    np.testing.assert_array_equal(online.population_mean_, nov.population_mean_)
    assert set(online.to_arrays()) == set(ARRAY_KEYS)


def test_models_carry_their_background_population_and_a_bad_one_is_named(trained, tmp_path):
    """``diverid train`` stores the population with each calibration (on by default); a
    directory without it (written before) loads with the nearest distance alone."""
    from perception.population import background_population

    models, directory, test = trained
    name = "Diver_SVM"
    assert models.params.identify.novelty_population
    loaded = ModelSet.load(directory)
    mean, precision = background_population(models[name].novelty.frames_)
    np.testing.assert_array_equal(loaded[name].novelty.population_mean_, mean)
    edited = tmp_path / "edited"
    shutil.copytree(directory, edited)
    with np.load(edited / f"{name}.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    np.savez(edited / f"{name}.npz", **{k: v for k, v in arrays.items() if k not in POPULATION_ARRAYS})
    write_hashes(edited)
    assert not ModelSet.load(edited)[name].novelty.population
    np.savez(edited / f"{name}.npz", **{**arrays, "novelty_population_mean": mean[:3]})
    with pytest.raises(InputError, match=f"open-set calibration of {name}") as err:
        ModelSet.load(edited)
    assert f"{name}.npz" in str(err.value)
