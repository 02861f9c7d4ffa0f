"""``diverid run FILE --resume LOG`` (issue 12): an interrupted on-line mission
continues from what it saved — its samples and the on-line models it trained,
checked by their hashes — and a bad, missing or foreign log is one clear line
and exit 2, before anything moves or any log is written."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission.cli import main
from mission.collected import models_path, samples_path
from mission.log import read_log
from perception.models import ModelSet

REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "mission" / "missions"
ONLINE = MISSIONS / "online_scripted.yaml"


def states_of(records: list[dict]) -> list[str]:
    return [records[0]["initial"]] + [r["to"] for r in records if r["event"] == "transition"]


def refused(capsys, tmp_path: Path, resume: Path, mission: Path = ONLINE, log: Path | None = None) -> str:
    log = log or tmp_path / "new.jsonl"
    before = resume.read_bytes() if resume.is_file() else None
    assert main(["run", str(mission), "--quiet", "--log", str(log), "--resume", str(resume)]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert not log.exists() if log != resume else resume.read_bytes() == before  # untouched
    assert not log.with_suffix(".mcap").exists() and not samples_path(log).exists() or log == resume
    assert err.startswith("diverid: error: ")
    return err[len("diverid: error: "):]


@pytest.fixture(scope="module")
def cut_log(tmp_path_factory) -> Path:
    """An on-line scripted mission cut by max_duration in its third collection."""
    log = tmp_path_factory.mktemp("cut") / "cut.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(log),
                 "--set", "parameters.max_duration=70"]) == 1
    return log


def test_the_resumed_mission_restarts_in_init_and_collects_only_the_diver_missing(
        cut_log, tmp_path):
    resumed = tmp_path / "resumed.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(resumed), "--resume", str(cut_log)]) == 0
    records = read_log(resumed)
    assert records[0]["event"] == "start" and records[1]["event"] == "resumed_from"
    assert records[1]["log"] == str(cut_log) and records[1]["initial"] == "INIT"
    assert states_of(records)[:3] == ["INIT", "SEARCH", "APPROACH"]
    assert states_of(records).count("MODEL_TRAINING") == 1
    # diver_A and diver_B stay checked: SEARCH passes them by, only diver_C is collected
    carried = [r["name"] for r in records if r["event"] == "checked" and r.get("carried")]
    assert carried == ["diver_A", "diver_B"]
    collected = [r["diver"] for r in records if r["event"] == "collected" and not r.get("carried")]
    assert collected == ["diver_C", "#1"]
    tracks = [r["track"] for r in records if r["event"] == "transition" and r["to"] == "DATA_COLLECTION"]
    assert tracks == ["diver_3", "diver_3"]  # the world's third diver, the one not yet met


def test_a_resumed_log_can_itself_be_resumed(cut_log, tmp_path):
    once = tmp_path / "once.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(once), "--resume", str(cut_log),
                 "--set", "parameters.max_duration=20"]) == 1  # cut again before diver_C is done
    twice = tmp_path / "twice.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(twice), "--resume", str(once)]) == 0
    records = read_log(twice)
    assert set(records[1]["collections"]) == {"diver_A", "diver_B"}
    assert [r["diver"] for r in records if r["event"] == "collected" and not r.get("carried")] == \
        ["diver_C", "#1"]


def test_bad_missing_and_foreign_resume_logs_are_one_line_and_exit_2(cut_log, tmp_path, capsys):
    missing = tmp_path / "nowhere.jsonl"
    assert refused(capsys, tmp_path, missing) == (
        f"{missing}: no such mission log (expected the .jsonl log of the interrupted mission, "
        "as `diverid run` printed it)")
    fifo = tmp_path / "fifo.jsonl"
    os.mkfifo(fifo)  # never opened: it would block
    assert refused(capsys, tmp_path, fifo).startswith(f"{fifo}: is not a regular file (expected")
    garbage = tmp_path / "garbage.jsonl"
    garbage.write_text("not json\n{}\n")
    assert refused(capsys, tmp_path, garbage) == (
        f"{garbage}: line 1 is not a JSON record (expected a mission log written by `diverid run`)")
    headless = tmp_path / "headless.jsonl"
    headless.write_text('{"event": "note", "t": 0}\n')
    assert "does not begin with a 'start' record" in refused(capsys, tmp_path, headless)
    offline = tmp_path / "offline.jsonl"
    assert main(["run", str(MISSIONS / "offline_scripted.yaml"), "--quiet", "--log", str(offline)]) == 0
    foreign = refused(capsys, tmp_path, offline)
    assert foreign.startswith(f"{offline}: is the log of offline mission ") and \
        "expected one of online mission 'online-three-divers'" in foreign
    concluded = refused(capsys, tmp_path, offline, mission=MISSIONS / "offline_scripted.yaml")
    assert "records a mission that concluded (success: target " in concluded
    assert "nothing to resume" in concluded
    assert "is also the new mission's --log" in refused(capsys, tmp_path, cut_log, log=cut_log)
    lost = tmp_path / "lost.jsonl"
    shutil.copy(cut_log, lost)  # its samples file left behind
    assert refused(capsys, tmp_path, lost) == (
        f"{lost}: records 2 completed collection(s) but their samples file is missing "
        f"(expected {samples_path(lost)})")
    short = tmp_path / "short.jsonl"
    shutil.copy(cut_log, short)
    lines = samples_path(cut_log).read_text().splitlines(keepends=True)
    samples_path(short).write_text("".join(lines[:30]))
    assert "records collection 2 of diver_A with 50 poses, but" in refused(capsys, tmp_path, short)


def test_a_log_cut_mid_line_by_a_kill_still_resumes(cut_log, tmp_path):
    killed = tmp_path / "killed.jsonl"
    killed.write_bytes(cut_log.read_bytes()[:-40])  # the summary's line cut short
    data = samples_path(cut_log).read_bytes()
    samples_path(killed).write_bytes(data[:-25])  # and the last sample's row
    resumed = tmp_path / "resumed.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(resumed), "--resume", str(killed)]) == 0
    (carried,) = [r for r in read_log(resumed) if r["event"] == "resumed_from"]
    assert carried["samples"] == data.count(b"\n") - 2  # the header and the cut row left out


# --------------------------------------------------------------------------- the simulator

@pytest.fixture(scope="module")
def trained_then_cut(tmp_path_factory) -> Path:
    """online.yaml over the simulator cut at 80 s: trained, one diver identified."""
    log = tmp_path_factory.mktemp("sim") / "sim.jsonl"
    assert main(["run", str(MISSIONS / "online.yaml"), "--quiet", "--log", str(log),
                 "--set", "parameters.max_duration=80"]) == 1
    return log


def test_the_online_models_are_saved_beside_the_log_with_their_hashes(trained_then_cut):
    records = read_log(trained_then_cut)
    (saved,) = [r for r in records if r["event"] == "models"]
    directory = models_path(trained_then_cut)
    assert saved["directory"] == directory.name
    models = ModelSet.load(directory)  # every file checked against the manifest's SHA-256
    assert models.labels == ("diver_A", "diver_B", "diver_C") and "All_NN_SVM" in models.names
    manifest = json.loads((directory / "manifest.json").read_text())
    assert all(len(e["sha256"]) == 64 for e in manifest["models"].values())
    data = samples_path(trained_then_cut)
    from perception.datasets import read_keypoint_csv
    rows = read_keypoint_csv(data)  # real poses on the simulated 1080p camera
    assert rows.width[0] == 1920 and np.isfinite(rows.keypoints[:, 5, :2]).all()


def test_a_resumed_simulated_mission_reuses_its_models_and_target(trained_then_cut, tmp_path):
    before = read_log(trained_then_cut)
    target = [r for r in before if r["event"] == "target"][-1]["target"]
    resumed = tmp_path / "resumed.jsonl"
    code = main(["run", str(MISSIONS / "online.yaml"), "--quiet", "--log", str(resumed),
                 "--resume", str(trained_then_cut)])
    records = read_log(resumed)
    assert "MODEL_TRAINING" not in states_of(records) and states_of(records)[0] == "INIT"
    assert not [r for r in records if r["event"] == "collected" and r["phase"] == "training"
                and not r.get("carried")]
    targets = [r for r in records if r["event"] == "target"]
    assert targets[0]["target"] == target and targets[0]["source"].startswith("resumed from")
    checked_before = [r["name"] for r in before if r["event"] == "checked" and r["round"] == 1]
    assert [r["name"] for r in records if r["event"] == "checked" and r.get("carried")] == checked_before
    assert code == 0 and records[-1]["identified"] == target


def test_changed_online_models_are_refused_on_resume(trained_then_cut, tmp_path, capsys):
    copy = tmp_path / "sim.jsonl"
    shutil.copy(trained_then_cut, copy)
    shutil.copy(samples_path(trained_then_cut), samples_path(copy))
    shutil.copytree(models_path(trained_then_cut), models_path(copy))
    model = models_path(copy) / "All_NN_SVM.npz"
    arrays = dict(np.load(model))
    arrays["intercept"] = arrays["intercept"] + 1.0
    np.savez_compressed(model, **arrays)
    err = refused(capsys, tmp_path, copy, mission=MISSIONS / "online.yaml")
    assert err.startswith(f"{model}: its SHA-256 is ") and "changed after training" in err
    manifest = models_path(copy) / "manifest.json"
    manifest.write_text(manifest.read_text() + " ")
    err = refused(capsys, tmp_path, copy, mission=MISSIONS / "online.yaml")
    assert err.startswith(f"{copy}: records on-line models whose manifest has SHA-256 ")


def test_damaged_records_and_a_changed_F_are_one_line(cut_log, tmp_path, capsys):
    def variant(name: str, change) -> Path:
        log = tmp_path / f"{name}.jsonl"
        records = [json.loads(line) for line in cut_log.read_text().splitlines()]
        change(records)
        log.write_text("".join(json.dumps(r) + "\n" for r in records))
        shutil.copy(samples_path(cut_log), samples_path(log))
        return log

    def collection_text(records):
        next(r for r in records if r["event"] == "collected")["collection"] = "two"

    def position_text(records):
        next(r for r in records if r["event"] == "checked")["position"] = "north"

    err = refused(capsys, tmp_path, variant("text", collection_text))
    assert "the collected record's collection is 'two' (expected a collection number)" in err
    assert err.startswith(f"{tmp_path / 'text.jsonl'}: line ")
    err = refused(capsys, tmp_path, variant("position", position_text))
    assert "the checked record's position is 'north' (expected [north, east] or null)" in err
    log = variant("same", lambda records: None)
    main_args = ["run", str(ONLINE), "--quiet", "--log", str(tmp_path / "f.jsonl"),
                 "--resume", str(log), "--set", "parameters.F=80"]
    assert main(main_args) == 2
    err = capsys.readouterr().err
    assert "with 50 poses, expected parameters.F (80) poses per diver" in err
    samples = samples_path(log)
    samples.write_text(samples.read_text().replace(",training,2,", ",training,1e99,", 1))
    assert "holds a collection number or ADR that is not a number" in refused(capsys, tmp_path, log)


def test_all_collected_but_not_trained_resumes_in_model_training(tmp_path):
    whole = tmp_path / "whole.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(whole)]) == 0
    records = [json.loads(line) for line in whole.read_text().splitlines()]
    cut = next(i for i, r in enumerate(records) if r["event"] == "transition"
               and r["to"] == "MODEL_TRAINING")
    crashed = tmp_path / "crashed.jsonl"  # killed as MODEL_TRAINING began
    crashed.write_text("".join(json.dumps(r) + "\n" for r in records[:cut + 1]))
    shutil.copy(samples_path(whole), samples_path(crashed))
    resumed = tmp_path / "resumed.jsonl"
    assert main(["run", str(ONLINE), "--quiet", "--log", str(resumed), "--resume", str(crashed)]) == 0
    after = read_log(resumed)
    assert states_of(after)[:3] == ["MODEL_TRAINING", "INIT", "SEARCH"]
    assert after[1]["checked"] == []  # identification checks everyone again with the new models
    (trained,) = [r for r in after if r["event"] == "note" and r["message"] == "trained online models"]
    assert trained["samples"] == {"diver_A": 50, "diver_B": 50, "diver_C": 50}
    assert not [r for r in after if r["event"] == "collected" and r["phase"] == "training"
                and not r.get("carried")]


def test_an_offline_mission_resumes_with_the_divers_it_had_checked(tmp_path):
    offline = MISSIONS / "offline_scripted.yaml"
    whole = tmp_path / "whole.jsonl"
    assert main(["run", str(offline), "--quiet", "--log", str(whole),
                 "--set", "parameters.target=diver_C"]) == 0
    checked = [r for r in read_log(whole) if r["event"] == "checked"]
    assert len(checked) >= 2
    cut_at = checked[1]["t"] + 0.5  # just after the second diver was checked
    cut = tmp_path / "cut.jsonl"
    assert main(["run", str(offline), "--quiet", "--log", str(cut), "--set", "parameters.target=diver_C",
                 "--set", f"parameters.max_duration={cut_at}"]) == 1
    resumed = tmp_path / "resumed.jsonl"
    assert main(["run", str(offline), "--quiet", "--log", str(resumed), "--resume", str(cut),
                 "--set", "parameters.target=diver_C"]) == 0
    after = read_log(resumed)
    assert [r["name"] for r in after if r["event"] == "checked" and r.get("carried")] == ["#1", "#2"]
    decisions = [r for r in after if r["event"] == "identity"]
    assert [d["diver"] for d in decisions] == ["#3"] and decisions[0]["label"] == "diver_C"
