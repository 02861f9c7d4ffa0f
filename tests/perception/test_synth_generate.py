"""The synthetic dataset generator and the ``synth`` command."""

import dataclasses

import numpy as np
import pytest

from perception.datasets import read_keypoint_csv
from perception.errors import InputError
from perception.keypoints import ID_INDICES, KP
from perception.synth import (PRESETS, TRAIN_SETUPS, SynthConfig, choose_subjects, generate, preset_config,
                              training_sessions, with_noise)

SMALL = SynthConfig(train_frames=300, test_frames=150)


@pytest.fixture(scope="module")
def small():
    return generate(SMALL)


def test_same_seed_same_data_other_seed_other_data(small):
    again = generate(SMALL)
    for a, b in zip(small, again):
        assert np.array_equal(a.keypoints, b.keypoints, equal_nan=True)
        assert (a.subject == b.subject).all() and (a.session == b.session).all()
    other, _ = generate(dataclasses.replace(SMALL, seed=1))
    assert not np.array_equal(other.keypoints, small[0].keypoints, equal_nan=True)


def test_changing_one_split_leaves_the_other_unchanged(small):
    train, test = generate(dataclasses.replace(SMALL, test_frames=20))
    assert np.array_equal(train.keypoints, small[0].keypoints, equal_nan=True)
    assert len(test) == 8 * 20


def test_subjects_roles_labels_and_ansur_ids(small):
    train, test = small
    assert len(train) == 8 * 300 and len(test) == 8 * 150
    expected = [f"diver_{i}" for i in range(1, 5)] + [f"swimmer_{i}" for i in range(1, 5)]
    assert train.subjects == test.subjects == sorted(expected)
    assert set(train.role[np.char.startswith(train.subject, "diver")]) == {"diver"}
    assert set(train.role[np.char.startswith(train.subject, "swimmer")]) == {"swimmer"}
    people = choose_subjects(SMALL)
    assert [p.label for p in people] == expected
    ids = {p.label: p.body.subject_id for p in people}
    assert len(set(ids.values())) == 8
    for data in small:
        for label, sid in ids.items():
            assert set(data.extra["ansur_subject_id"][data.subject == label]) == {sid}
    frames = train.frame[train.subject == "diver_1"]  # counted within each of the 6 sessions (days)
    assert (frames == np.concatenate([np.arange(50)] * 6)).all()


def test_train_and_test_come_from_different_sessions(small):
    train, test = small
    assert set(train.session) == {f"train{day}-720p-{band}m" for day, band in
                                  enumerate(["1-2.5", "2-3.5", "1.5-3.5"] * 2, start=1)}
    assert set(test.session) == {"test-1080p-3-6m"}
    assert set(train.width) == {1280} and set(test.width) == {1920}
    # Farther away, people fill less of the image despite the narrower lens.
    def torso_fraction(d):
        k = d.keypoints
        torso = np.nanmean(np.abs(k[:, KP["left_hip"], 1] - k[:, KP["left_shoulder"], 1]))
        return torso / d.height[0]
    assert torso_fraction(train) > 1.4 * torso_fraction(test)


def test_keypoints_lie_in_the_image_and_scores_are_valid(small):
    for d in small:
        k = d.keypoints
        seen = np.isfinite(k[..., 0])
        assert ((k[..., 2] > 0) == seen).all()
        assert (k[seen, 2] <= 1).all()
        # Noise may push a point a little past the border, never far.
        assert (k[seen, 0] > -0.05 * d.width[0]).all() and (k[seen, 0] < 1.05 * d.width[0]).all()
        # Upright people: the shoulders above the hips in nearly every frame.
        above = k[:, KP["left_shoulder"], 1] < k[:, KP["left_hip"], 1]
        assert np.nanmean(above) > 0.9


def test_a_sensible_filter_rejects_a_noticeable_share_and_failures_drive_it(small):
    filtering = pytest.importorskip("perception.filtering")
    pose_filter = filtering.PoseFilter()
    train, _ = small
    kept = pose_filter.mask(train.keypoints).mean()
    assert 0.6 < kept < 0.92
    clean_config = with_noise(SMALL, noise_scale=0.0, failure_scale=0.0)
    clean_config = dataclasses.replace(
        clean_config, observation=dataclasses.replace(clean_config.observation, pixel_noise=0.0))
    clean, clean_test = generate(clean_config)
    # Only the camera's field of view (close-up frames lose the knees) stops clean poses.
    complete = np.isfinite(clean.keypoints[:, ID_INDICES, 0]).all(1)
    assert pose_filter.mask(clean.keypoints)[complete].mean() > 0.97
    assert pose_filter.mask(clean_test.keypoints).mean() > 0.97


def test_single_frames_are_ambiguous_but_fifty_frames_decide():
    """Per-frame identification clearly below 100 %, a 50-frame vote right."""
    filtering = pytest.importorskip("perception.filtering")
    features = pytest.importorskip("perception.features")
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    train, test = generate(SynthConfig(train_frames=600, test_frames=200))
    pose_filter = filtering.PoseFilter()
    ad_pairs = np.array(features.ADR_PAIRS)

    def adrs(d):
        keep = pose_filter.mask(d.keypoints)
        ad = features.anthropometric_distances(d.keypoints[keep])
        return ad[:, ad_pairs[:, 0]] / ad[:, ad_pairs[:, 1]], d.subject[keep]

    x_train, y_train = adrs(train)
    x_test, y_test = adrs(test)
    scaler = StandardScaler().fit(x_train)
    predicted = SVC().fit(scaler.transform(x_train), y_train).predict(scaler.transform(x_test))
    frame_accuracy = (predicted == y_test).mean()
    assert 0.4 < frame_accuracy < 0.95
    for label in np.unique(y_test):
        votes = predicted[y_test == label][:50]
        values, counts = np.unique(votes, return_counts=True)
        assert values[counts.argmax()] == label


def test_bad_configurations_raise_input_errors():
    with pytest.raises(InputError, match="train_frames"):
        generate(dataclasses.replace(SMALL, train_frames=-1))
    with pytest.raises(InputError, match="n_divers"):
        generate(dataclasses.replace(SMALL, n_divers=0, n_swimmers=0))
    with pytest.raises(InputError, match="test.distance"):
        generate(dataclasses.replace(SMALL, test=(dataclasses.replace(SMALL.test[0], distance=(6.0, 3.0)),)))
    with pytest.raises(InputError, match="camera"):
        generate(dataclasses.replace(SMALL, train=(dataclasses.replace(SMALL.train[0], camera="8k"),)))
    with pytest.raises(InputError, match=r"train\[1\].distance"):
        generate(dataclasses.replace(SMALL, train=(SMALL.train[0], dataclasses.replace(SMALL.train[1], distance=(2, 1)))))
    with pytest.raises(InputError, match="no session"):
        generate(dataclasses.replace(SMALL, test=()))
    with pytest.raises(InputError, match="unknown preset 'murky'"):
        preset_config("murky")
    with pytest.raises(InputError, match="noise"):
        with_noise(SMALL, noise_scale=-1)
    with pytest.raises(InputError, match="failures"):
        with_noise(SMALL, failure_scale=100)


def test_no_failures_and_no_noise_means_no_missing_points_at_range():
    config = with_noise(dataclasses.replace(SMALL, train_frames=10, test_frames=100),
                        noise_scale=0.0, failure_scale=0.0)
    _, test = generate(config)
    assert np.isfinite(test.keypoints[:, ID_INDICES]).all()


def test_synth_command_writes_both_files_and_summarises(tmp_path, capsys):
    from mission.cli import main

    out = tmp_path / "data"
    code = main(["synth", "--out", str(out), "--divers", "2", "--swimmers", "1",
                 "--train-frames", "40", "--test-frames", "10", "--seed", "3", "--noise", "0.2"])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and "train.csv: 120 rows, 3 subjects" in lines[0]
    assert "test.csv: 30 rows" in lines[1] and "test-1080p-3-6m" in lines[1]
    train = read_keypoint_csv(out / "train.csv", min_subjects=3)
    test = read_keypoint_csv(out / "test.csv", min_subjects=3)
    assert train.subjects == ["diver_1", "diver_2", "swimmer_1"] and len(test) == 30
    assert "ansur_subject_id" in train.extra


def test_synth_command_reports_bad_options_without_traceback(tmp_path, capsys):
    from mission.cli import main

    for option, value in (("--train-frames", "-5"), ("--divers", "-1"), ("--noise", "-1"),
                          ("--failures", "-2"), ("--train-sessions", "0")):
        assert main(["synth", "--out", str(tmp_path), option, value]) == 2
        err = capsys.readouterr().err
        assert f"error: {option}: " in err and "Traceback" not in err  # names the option itself
    assert main(["synth", "--out", str(tmp_path), "--train-distance", "5", "1"]) == 2
    assert "--train-distance: is 5.0..1.0" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert main(["synth", "--out", str(tmp_path / "file"), "--train-frames", "2",
                 "--test-frames", "2"]) == 2
    err = capsys.readouterr().err
    assert "not a directory" in err and "Traceback" not in err


def test_presets_differ_only_in_the_estimator_and_get_harder_in_order():
    configs = [preset_config(name, train_frames=60, test_frames=30) for name in PRESETS]
    assert [c.observation.noise_scale for c in configs] == sorted(c.observation.noise_scale for c in configs)
    assert len({c.train for c in configs}) == 1 and len({c.test for c in configs}) == 1
    from perception.filtering import PoseFilter

    kept = [PoseFilter().mask(generate(c)[0].keypoints).mean() for c in configs]
    assert kept == sorted(kept, reverse=True) and kept[0] - kept[-1] > 0.3


def test_synth_command_preset_and_session_options(tmp_path, capsys):
    from mission.cli import main

    out = tmp_path / "data"
    assert main(["synth", "--out", str(out), "--preset", "harsh", "--divers", "2", "--swimmers", "0",
                 "--train-frames", "9", "--test-frames", "3", "--train-distance", "2", "3"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert "preset harsh" in lines[0] and "train1-720p-2-3m,train2-720p-2-3m,train3-720p-2-3m" in lines[0]
    with pytest.raises(SystemExit) as exit_info:  # argparse's own choice check
        main(["synth", "--out", str(out), "--preset", "murky"])
    assert exit_info.value.code == 2 and "invalid choice: 'murky'" in capsys.readouterr().err


def test_more_training_sessions_share_the_same_frames_over_more_days(tmp_path, capsys):
    from mission.cli import main

    from perception.synth import TRAIN_DAYS

    assert training_sessions(3) == TRAIN_SETUPS
    assert training_sessions(5) == TRAIN_SETUPS + TRAIN_SETUPS[:2]
    assert SynthConfig().train == training_sessions() == training_sessions(TRAIN_DAYS)
    config = preset_config("clean", n_divers=1, n_swimmers=1, train_frames=60, test_frames=6,
                           train=training_sessions(6))
    train, _ = generate(config)
    sessions = np.unique(train.session)
    assert len(sessions) == 6 and len(train) == 2 * 60  # the same footage, over six days
    counts = {s: int(np.sum(train.session == s)) for s in sessions}
    assert set(counts.values()) == {20}  # 10 frames per person per session
    out = tmp_path / "data"
    assert main(["synth", "--out", str(out), "--divers", "1", "--swimmers", "0", "--train-frames", "8",
                 "--test-frames", "2", "--train-sessions", "4"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert "train4-720p-1-2.5m" in first and "train5" not in first


def test_three_calibration_folds_of_six_days_hold_out_one_day_of_each_set_up():
    from perception.params import PaperParams
    from perception.training import calibration_folds, extract_features

    config = preset_config("clean", n_divers=2, n_swimmers=0, train_frames=60, test_frames=6,
                           train=training_sessions(6))
    feats = extract_features(generate(config)[0])
    basis, folds = calibration_folds(feats, PaperParams())
    held = [np.unique(feats.session[rows]).tolist() for _, rows in folds]
    assert basis == "cross-session" and all(len(h) == 1 for h in held)
    # train1 near, train3 lower, train5 farther: the held-out days cover all three set-ups
    assert {h[0].split("-", 1)[1] for h in held} == {s.label("x").split("-", 1)[1] for s in TRAIN_SETUPS}
