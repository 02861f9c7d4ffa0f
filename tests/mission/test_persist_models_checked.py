"""``diverid validate`` checks a mission's models directory exactly as ``run``
loads it (issue 12): every file's SHA-256 included, so a damaged or edited
``.npz`` is refused by both with the same one line and exit 2, nothing run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission.cli import main

REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "mission" / "missions"


@pytest.fixture
def models_copy(tmp_path) -> Path:
    return Path(shutil.copytree(REPO / "models", tmp_path / "models"))


def swap_two_labels(directory: Path) -> None:
    """Swap people 0 and 1 inside All_KNN.npz without touching the manifest."""
    path = directory / "All_KNN.npz"
    arrays = dict(np.load(path))
    labels = arrays["labels"].copy()
    labels[arrays["labels"] == 0], labels[arrays["labels"] == 1] = 1, 0
    arrays["labels"] = labels
    np.savez_compressed(path, **arrays)


def validate_and_run(mission: Path, models: Path, tmp_path: Path, capsys) -> tuple[str, str]:
    override = ["--set", f"parameters.models_dir={models}"]
    assert main(["validate", str(mission), *override]) == 2
    validate_err = capsys.readouterr().err
    log = tmp_path / "run.jsonl"
    assert main(["run", str(mission), "--quiet", "--log", str(log), *override]) == 2
    run_err = capsys.readouterr().err
    assert not log.exists()
    assert "Traceback" not in validate_err + run_err
    return validate_err, run_err


@pytest.mark.parametrize("mission", ["offline.yaml", "online.yaml"])
def test_a_label_swap_behind_the_manifest_is_refused_by_validate_as_by_run(
        mission, models_copy, tmp_path, capsys):
    swap_two_labels(models_copy)
    validate_err, run_err = validate_and_run(MISSIONS / mission, models_copy, tmp_path, capsys)
    (line, total) = validate_err.strip().splitlines()
    assert line.startswith(f"--set parameters.models_dir={models_copy}: parameters.models_dir: "
                           f"found a models directory that does not load ({models_copy / 'All_KNN.npz'}"
                           ": its SHA-256 is ")
    assert "damaged or changed after training" in line
    assert total == f"{MISSIONS / mission}: 1 error"
    assert line in run_err


def test_a_manifest_without_hashes_is_refused_by_validate_with_the_way_out(
        models_copy, tmp_path, capsys):
    manifest = json.loads((models_copy / "manifest.json").read_text())
    for entry in [*manifest["models"].values(), *manifest["embeddings"].values()]:
        entry.pop("sha256")
    (models_copy / "manifest.json").write_text(json.dumps(manifest))
    validate_err, run_err = validate_and_run(MISSIONS / "offline.yaml", models_copy, tmp_path, capsys)
    line = validate_err.strip().splitlines()[0]
    assert "records no sha256" in line and f"python -m perception.models hash {models_copy}" in line
    assert line in run_err


def test_the_shipped_models_still_validate(capsys):
    for mission in ("offline.yaml", "online.yaml"):
        assert main(["validate", str(MISSIONS / mission)]) == 0
    assert capsys.readouterr().out.count(": OK") == 2
