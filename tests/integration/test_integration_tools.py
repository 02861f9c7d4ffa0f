"""diverid trials (the paper's Table 4 in simulation) and diverid plot."""

from __future__ import annotations

import json

import numpy as np

import pytest

from mission.cli import main
from mission.trials import classify, plan_trials, prediction_accuracy

import integration_helpers as _helpers

PNG = b"\x89PNG\r\n\x1a\n"


def test_instances_are_scored_as_in_the_paper():
    assert classify(True, "diver_1", "diver_1") == "TP"
    assert classify(False, "diver_2", "diver_1") == "TN"
    assert classify(True, "diver_2", "diver_1") == "FP"
    assert classify(False, "diver_1", "diver_1") == "FN"
    assert classify(False, "diver_2", "diver_4") == "TN"  # target absent from the scene
    assert prediction_accuracy({"TP": 7, "TN": 11, "FP": 1, "FN": 4}) == pytest.approx(18 / 23)
    assert prediction_accuracy({"TP": 0, "TN": 0, "FP": 0, "FN": 0}) is None


def test_trial_plans_are_seeded_and_some_targets_are_absent():
    pool = ["diver_1", "diver_2", "diver_3", "diver_4"]
    plans = plan_trials(16, 0, "offline", pool, 3)
    assert plans == plan_trials(16, 0, "offline", pool, 3)
    assert plans != plan_trials(16, 1, "offline", pool, 3)
    assert all(len(set(p.divers)) == 3 and set(p.divers) <= set(pool) for p in plans)
    assert any(p.target not in p.divers for p in plans)
    assert any(p.target in p.divers for p in plans)


@pytest.mark.slow
def test_trials_json_has_the_table(tmp_path, capsys):
    out = tmp_path / "trials.json"
    assert main(["trials", "--n", "2", "--seed", "3", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert len(report["trials"]) == 2
    totals = {k: sum(t[k] for t in report["trials"]) for k in ("TP", "TN", "FP", "FN")}
    assert report["totals"] == totals and sum(totals.values()) >= 2
    assert report["prediction_accuracy"] == pytest.approx(
        (totals["TP"] + totals["TN"]) / sum(totals.values()))
    for trial in report["trials"]:
        assert {"trial", "seed", "divers", "target", "target_present", "outcome", "instances",
                "TP", "TN", "FP", "FN"} <= set(trial)
        assert len(trial["divers"]) == 3
        assert len(trial["instances"]) == trial["TP"] + trial["TN"] + trial["FP"] + trial["FN"]
        assert trial["target_present"] == (trial["target"] in trial["divers"])
        for instance in trial["instances"]:
            assert instance["truth"] in trial["divers"]
    printed = capsys.readouterr().out
    assert "prediction accuracy (TP+TN)/(TP+TN+FP+FN)" in printed
    assert main(["trials", "--n", "2", "--seed", "3", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out) == report  # seeded: the same trials again


def test_plot_writes_the_trajectory_and_the_timeline(diverid_run, tmp_path, capsys):
    run = diverid_run(_helpers.OFFLINE, _helpers.PLACED, "parameters.target=diver_2")
    assert run.of("world") and run.of("sample")
    out = tmp_path / "plots"
    assert main(["plot", str(run.log_path), "--out", str(out)]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["timeline.png", "trajectory.png"]
    for name in files:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000
    assert str(out / "trajectory.png") in capsys.readouterr().out


def test_plot_bad_log_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"event": "start", "t": 0}\nnot json\n')
    assert main(["plot", str(bad), "--out", str(tmp_path / "p")]) == 2
    assert f"{bad}:2: found text that is not JSON" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "none.jsonl")]) == 2
    assert "found no such file, expected a mission log" in capsys.readouterr().err
    bad.write_text('{"event": "start", "t": 0}\n{"event": "summary", "t": 1}\n')
    assert main(["plot", str(bad), "--out", str(tmp_path / "p")]) == 2
    assert "found no 'sample' records" in capsys.readouterr().err


def test_trials_over_seeds_report_each_seed_and_the_median(tmp_path, capsys):
    out = tmp_path / "seeds.json"
    assert main(["trials", "--n", "1", "--seeds", "3,4", "--json", str(out)]) == 0
    summary = json.loads(out.read_text())
    assert summary["seeds"] == [3, 4] and [r["seed"] for r in summary["reports"]] == [3, 4]
    accuracies = [r["prediction_accuracy"] for r in summary["reports"]]
    assert [r["prediction_accuracy"] for r in summary["per_seed"]] == accuracies
    assert summary["median"]["prediction_accuracy"] == pytest.approx(float(np.median(accuracies)))
    assert summary["min"]["prediction_accuracy"] == min(accuracies)
    assert summary["stranger_taken_for_target_total"] == sum(
        r["open_set"]["taken_for_target"] for r in summary["reports"])
    printed = capsys.readouterr().out
    assert "median" in printed and "strangers taken for the target, all seeds" in printed
    # each seed's report is the one --seed gives
    assert main(["trials", "--n", "1", "--seed", "4", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out) == summary["reports"][1]


@pytest.mark.parametrize("seeds", ["1,x", "-1", "2,2", ""])
def test_bad_seeds_exit_2(seeds, capsys):
    assert main(["trials", "--n", "1", "--seeds", seeds]) == 2
    assert "--seeds" in capsys.readouterr().err
