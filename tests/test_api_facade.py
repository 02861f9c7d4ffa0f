"""diverid's facade: identify from arrays and CSVs, train/save/load, read logs,
and one clear InputError for each kind of bad input."""

import json

import numpy as np
import pytest

import diverid
from perception.datasets import write_keypoint_csv
from perception.synth import SynthConfig, generate

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"


@pytest.fixture(scope="module")
def shipped():
    return diverid.load_models(MODELS)


@pytest.fixture(scope="module")
def frames():
    return generate(SynthConfig(train_frames=0, test_frames=80))[1]


def test_identify_from_an_array_and_from_a_dataset_agree(shipped, frames):
    one = frames.keypoints[frames.subject == "diver_3"]
    from_array = diverid.identify(one, shipped, model="Diver_KNN")
    from_dataset = diverid.identify(frames, shipped, model="Diver_KNN", subject="diver_3")
    assert from_array.label == from_dataset.label == "diver_3"
    assert from_array.probabilities == from_dataset.probabilities
    assert from_array.frames == shipped.params.identify.frames  # the first F kept poses decide


def test_bad_keypoints_models_and_subjects_are_one_clear_error(shipped, frames, tmp_path):
    with pytest.raises(diverid.InputError, match=r"keypoints: has shape \(5, 17\).*expected \(N, 17, 3\)"):
        diverid.identify(np.zeros((5, 17)), shipped)
    with pytest.raises(diverid.InputError, match="keypoints: has shape"):
        diverid.identify([[1, 2], [3]], shipped)
    bad = frames.keypoints[:3].copy()
    bad[0, 0, 0] = np.inf
    with pytest.raises(diverid.InputError, match="infinite"):
        diverid.identify(bad, shipped)
    with pytest.raises(diverid.InputError, match="none of the 2 poses passed the pose filter"):
        diverid.identify(np.full((2, 17, 3), 0.0), shipped)
    with pytest.raises(diverid.InputError, match="model: is 'Best'"):
        diverid.identify(frames.keypoints[:60], shipped, model="Best")
    csv = tmp_path / "frames.csv"
    write_keypoint_csv(csv, frames)
    with pytest.raises(diverid.InputError, match=rf"{csv}: holds 8 people .*pass subject="):
        diverid.identify(csv, shipped)
    with pytest.raises(diverid.InputError, match="has no subject 'diver_9'"):
        diverid.identify(csv, shipped, subject="diver_9")
    csv.write_text("frame,subject\n1,x\n")
    with pytest.raises(diverid.InputError, match=str(csv)):
        diverid.identify(csv, shipped)
    with pytest.raises(diverid.InputError, match="manifest"):
        diverid.load_models(tmp_path)


def test_read_log_names_the_bad_line(tmp_path):
    log = tmp_path / "run.jsonl"
    log.write_text(json.dumps({"event": "start", "t": 0.0}) + "\n\n" + "{oops\n")
    with pytest.raises(diverid.InputError, match=rf"{log}:3: is not JSON"):
        diverid.read_log(log)
    log.write_text("[1, 2]\n")
    with pytest.raises(diverid.InputError, match=rf"{log}:1: is not a log record"):
        diverid.read_log(log)
    with pytest.raises(diverid.InputError, match="cannot be read"):
        diverid.read_log(tmp_path / "missing.jsonl")


def test_run_mission_reports_a_bad_override_before_running(tmp_path):
    with pytest.raises(diverid.InputError, match="parameters.F"):
        diverid.run_mission(ROOT / "mission/missions/offline_scripted.yaml", ["parameters.F=-3"],
                            log=tmp_path / "run.jsonl")
    assert not (tmp_path / "run.jsonl").exists()


@pytest.mark.slow
def test_train_save_load_identify(tmp_path):
    train, test = generate(SynthConfig(n_divers=2, n_swimmers=1, train_frames=150, test_frames=60, seed=5))
    csv = tmp_path / "train.csv"
    write_keypoint_csv(csv, train)
    models = diverid.train(csv, epochs=2, save_to=tmp_path / "models")
    loaded = diverid.load_models(tmp_path / "models")
    assert loaded.names == models.names == diverid.MODEL_NAMES
    person = test.subjects[0]
    a = diverid.identify(test, models, model="Diver_KNN", subject=person)
    b = diverid.identify(test, loaded, model="Diver_KNN", subject=person)
    assert a.probabilities == b.probabilities
