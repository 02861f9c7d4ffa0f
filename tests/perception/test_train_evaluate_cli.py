"""``train`` and ``evaluate`` through the command line, including every bad-input path."""

import json
import subprocess
import sys

import numpy as np
import pytest

from perception.cli import main
from perception.classifiers import MODEL_NAMES
from perception.datasets import write_keypoint_csv
from perception.identify import METHODS

import learning_fakes as fakes


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """Small train/test CSVs and a models directory trained from them by the CLI."""
    root = tmp_path_factory.mktemp("cli")
    train, test = fakes.same_split(seed=4, n_per_train=50, n_per_test=60, noise=0.004)
    write_keypoint_csv(root / "train.csv", train)
    write_keypoint_csv(root / "test.csv", test)
    code = main(["train", "--data", str(root / "train.csv"), "--out", str(root / "models"),
                 "--epochs", "2", "--no-progress"])
    assert code == 0
    return root


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_train_writes_a_loadable_models_directory(workspace):
    manifest = json.loads((workspace / "models" / "manifest.json").read_text())
    assert sorted(manifest["models"]) == sorted(MODEL_NAMES)
    assert manifest["info"]["schedule"] == "fast"
    assert manifest["info"]["embeddings"]["All"]["epochs"] == 2


def test_evaluate_prints_tables_and_writes_json_and_plots(workspace, capsys):
    out_json, plots = workspace / "eval.json", workspace / "plots"
    code, out, err = run_cli(capsys, "evaluate", "--models", workspace / "models", "--data",
                             workspace / "test.csv", "--json", out_json, "--plots", plots,
                             "--tsne-samples", "40")
    assert code == 0, err
    assert "Embedding network" in out and "Training accuracy" in out and "Testing accuracy" in out
    for name in MODEL_NAMES:
        assert name in out
    assert "F=50" in out and "Decision methods" in out
    result = json.loads(out_json.read_text())
    for name in MODEL_NAMES:
        entry = result["models"][name]
        assert 0.0 <= entry["frame_accuracy"] <= 1.0
        assert set(entry["decision_accuracy"]) == {"1", "10", "25", "50", "100"}
        assert entry["decision_accuracy"]["50"] is not None
        assert entry["decision_accuracy"]["100"] is None  # 60 test frames per subject: no window of 100
        assert set(entry["method_accuracy"]) == set(METHODS)
        assert entry["method"] in entry["method_accuracy"]  # chosen at training ("auto")
        assert entry["decision_accuracy"] == entry["method_accuracy"][entry["method"]]
        assert 0.0 <= entry["calibration"][entry["method"]]["ece"] <= 1.0
    assert result["calibration"] == "within-session"  # the fake set has one session
    assert "Confidence calibration at F=50" in out and "AUC" in out
    roc = result["models"]["Diver_SVM"]["open_set"]["roc"]
    assert 0.0 <= roc["auc"] <= 1.0 and roc["operating_point"]["threshold"] == result["reject_novelty"]
    # Diver models only score divers; the swimmers are their open-set unknowns
    assert result["models"]["Diver_SVM"]["open_set"]["unknown_subjects"] == ["S0", "S1"]
    assert "open_set" not in result["models"]["All_SVM"]
    for png in ("accuracy_vs_frames.png", "tsne_embeddings.png"):
        data = (plots / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_evaluate_frames_option(workspace, capsys):
    code, out, err = run_cli(capsys, "evaluate", "--models", workspace / "models", "--data",
                             workspace / "test.csv", "--frames", "1,5", "--method", "vote")
    assert code == 0, err
    assert "F=5" in out and "method vote" in out


def test_malformed_csv_exits_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,subject,role\n1,a,diver\n")
    proc = subprocess.run([sys.executable, "-m", "perception", "train", "--data", str(bad),
                           "--out", str(tmp_path / "m")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(bad) in proc.stderr and "lacks column" in proc.stderr


@pytest.mark.parametrize("content, message", [
    ("", "empty file"),
    ("frame,subject\n", "lacks column"),
])
def test_other_malformed_csvs(tmp_path, capsys, content, message):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    code, _, err = run_cli(capsys, "train", "--data", bad, "--out", tmp_path / "m")
    assert code == 2 and message in err and str(bad) in err


def test_single_subject_training_set_is_refused(tmp_path, capsys):
    one = fakes.dataset(n_divers=1, n_swimmers=0, n_per=20)
    write_keypoint_csv(tmp_path / "one.csv", one)
    code, _, err = run_cli(capsys, "train", "--data", tmp_path / "one.csv", "--out", tmp_path / "m")
    assert code == 2 and "subject" in err


def test_all_poses_filtered_names_file_and_rules(tmp_path, capsys):
    data = fakes.dataset(n_divers=2, n_swimmers=1, n_per=10)
    data.keypoints[..., 1] = 2000.0 - data.keypoints[..., 1]  # upside down
    write_keypoint_csv(tmp_path / "flipped.csv", data)
    code, _, err = run_cli(capsys, "train", "--data", tmp_path / "flipped.csv", "--out", tmp_path / "m")
    assert code == 2
    assert str(tmp_path / "flipped.csv") in err
    assert "hips_below_shoulders: 30" in err and "knees_below_hips: 30" in err
    code, _, err = run_cli(capsys, "evaluate", "--models", tmp_path / "nowhere", "--data", tmp_path / "flipped.csv")
    assert code == 2 and "no such models directory" in err


def test_evaluate_all_filtered_test_set(workspace, tmp_path, capsys):
    data = fakes.dataset(n_divers=2, n_swimmers=1, n_per=10)
    data.keypoints[:, 9:11] = np.nan  # wrists missing everywhere
    data.keypoints[:, 9:11, 2] = 0.0
    write_keypoint_csv(tmp_path / "nowrists.csv", data)
    code, _, err = run_cli(capsys, "evaluate", "--models", workspace / "models", "--data", tmp_path / "nowrists.csv")
    assert code == 2 and "missing_keypoint: 30" in err and "nowrists.csv" in err


def test_evaluate_unknown_subjects(workspace, tmp_path, capsys):
    strangers = fakes.dataset(n_divers=2, n_swimmers=0, n_per=20, seed=9)
    strangers.subject = np.char.add("X", strangers.subject.astype(str))
    write_keypoint_csv(tmp_path / "strangers.csv", strangers)
    code, _, err = run_cli(capsys, "evaluate", "--models", workspace / "models", "--data", tmp_path / "strangers.csv")
    assert code == 2 and "test subject(s) ['XD0', 'XD1'] are unknown to the models" in err
    assert "np.str_" not in err  # the names as the user wrote them, not numpy's repr


def test_evaluate_corrupt_models_dir_exits_2_without_traceback(workspace, tmp_path):
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(workspace / "models", broken)
    (broken / "All_NN_SVM.npz").write_bytes(b"garbage")
    proc = subprocess.run([sys.executable, "-m", "perception", "evaluate", "--models", str(broken),
                           "--data", str(workspace / "test.csv")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "All_NN_SVM.npz" in proc.stderr and "corrupt model file" in proc.stderr


def test_bad_options(workspace, tmp_path, capsys):
    code, _, err = run_cli(capsys, "train", "--data", workspace / "train.csv", "--out", tmp_path / "m", "--epochs", "0")
    assert code == 2 and "--epochs" in err
    (tmp_path / "file").write_text("x")
    code, _, err = run_cli(capsys, "train", "--data", workspace / "train.csv", "--out", tmp_path / "file")
    assert code == 2 and "not a directory" in err


@pytest.mark.slow
def test_synth_train_evaluate_end_to_end(tmp_path, capsys):
    """The README's path on a small synthetic set: synth → train → evaluate."""
    code, _, err = run_cli(capsys, "synth", "--out", tmp_path / "data", "--train-frames", "120",
                           "--test-frames", "110", "--seed", "3")
    assert code == 0, err
    code, out, err = run_cli(capsys, "train", "--data", tmp_path / "data" / "train.csv", "--out",
                             tmp_path / "models", "--epochs", "4", "--no-progress")
    assert code == 0, err
    assert "pose filter: kept" in out and "embedding All: train accuracy" in out
    # six days filmed in three set-ups: each held-out day leaves its twin out of the open-set fit
    assert "leave one of 6 sessions out, each with its twin" in out
    twins = json.loads((tmp_path / "models" / "manifest.json").read_text())["info"]["novelty"]["twins"]
    # (which day is most alike is measured: on 20 frames a day it may be a day of another set-up)
    assert len(twins) == 6 and all(a != b and b in twins for a, b in twins.items())
    code, out, err = run_cli(capsys, "evaluate", "--models", tmp_path / "models", "--data",
                             tmp_path / "data" / "test.csv", "--json", tmp_path / "eval.json",
                             "--plots", tmp_path / "plots", "--tsne-samples", "60")
    assert code == 0, err
    result = json.loads((tmp_path / "eval.json").read_text())
    assert set(result["models"]) == set(MODEL_NAMES)
    assert result["models"]["All_NN_SVM"]["decision_accuracy"]["50"] is not None
    assert result["calibration"] == "cross-session"  # synth's six training days
    assert (tmp_path / "plots" / "tsne_embeddings.png").stat().st_size > 5000


def test_a_model_without_window_heads_loads_and_refuses_only_the_window_method(workspace, tmp_path, capsys):
    import shutil

    from perception.models import ModelSet, WINDOW_PREFIX, write_hashes

    old = tmp_path / "old"
    shutil.copytree(workspace / "models", old)
    manifest = json.loads((old / "manifest.json").read_text())
    manifest["models"]["All_NN_SVM"]["method"] = None  # as a directory written before the window heads
    (old / "manifest.json").write_text(json.dumps(manifest))
    with np.load(old / "All_NN_SVM.npz") as npz:
        arrays = {k: npz[k] for k in npz.files if not k.startswith(WINDOW_PREFIX)}
    np.savez(old / "All_NN_SVM.npz", **arrays)
    write_hashes(old)
    loaded = ModelSet.load(old)
    assert loaded["All_NN_SVM"].window_head is None
    assert loaded.identifier("All_NN_SVM").method == "mean_proba"  # auto falls back without a choice
    code, out, err = run_cli(capsys, "evaluate", "--models", old, "--data", workspace / "test.csv")
    assert code == 0, err
    code, _, err = run_cli(capsys, "evaluate", "--models", old, "--data", workspace / "test.csv",
                           "--method", "window")
    assert code == 2 and "--method" in err and "All_NN_SVM" in err and "window heads" in err
    assert "Traceback" not in err
