"""What ``diverid trials`` shows: each row once on a terminal (progress rows on
stderr, the rest of the table on stdout), the whole table when piped, JSON
alone with ``--json -``; an online row names the target's true ANSUR id."""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
from pathlib import Path

import pytest

from mission.trials import Instance, TrialResult, format_table, table_head, trial_line

ROOT = Path(__file__).resolve().parents[2]
TRIALS = [sys.executable, "-m", "mission.cli", "trials", "--n", "2", "--seed", "3"]


def run_in_terminal(argv: list[str], stdout_pipe: bool = False) -> tuple[str, str]:
    """Run ``argv`` with stderr (and stdout unless ``stdout_pipe``) on one pseudo-terminal."""
    master, slave = pty.openpty()
    proc = subprocess.Popen(argv, cwd=ROOT, stdin=subprocess.DEVNULL, stderr=slave,
                            stdout=subprocess.PIPE if stdout_pipe else slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    piped = proc.stdout.read().decode() if stdout_pipe else ""
    assert proc.wait(timeout=300) == 0
    os.close(master)
    return b"".join(chunks).decode().replace("\r\n", "\n"), piped


@pytest.mark.slow
def test_a_terminal_shows_every_row_once_and_a_pipe_gets_the_whole_table():
    screen, _ = run_in_terminal(TRIALS)
    rows = [line for line in screen.splitlines() if line[:5].strip() in ("1", "2")]
    assert [r[:5].strip() for r in rows] == ["1", "2"], screen
    assert screen.count("divers in the water") == 1 and screen.count("prediction accuracy") == 1
    assert screen.index(rows[1]) < screen.index("  sum ")

    piped = subprocess.run(TRIALS, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert piped.returncode == 0
    for stream in (piped.stdout, piped.stderr):  # the table on stdout, progress on stderr
        assert [line for line in stream.splitlines() if line[:5].strip() in ("1", "2")] == rows
    assert "prediction accuracy" in piped.stdout and "prediction accuracy" not in piped.stderr

    progress, out = run_in_terminal([*TRIALS, "--json", "-"], stdout_pipe=True)
    report = json.loads(out)  # stdout: the JSON alone
    assert [t["trial"] for t in report["trials"]] == [1, 2]
    assert [line for line in progress.splitlines() if line[:5].strip() in ("1", "2")] == rows


def online_trial(target_truth: str | None) -> TrialResult:
    scene = ["ansur_10027", "ansur_20115", "ansur_10403"]
    return TrialResult(1, 7, scene, "diver_B", target_truth, target_truth in scene, "success",
                       "target found", 61.0,
                       [Instance("diver_B", target_truth, "diver_B", 0.9, True, "TP")])


def test_an_online_row_names_the_targets_true_ansur_id():
    line = trial_line(online_trial("ansur_20115"))
    assert "diver_B = ansur_20115 " in line and "(absent)" not in line
    assert "diver_B (absent)" in trial_line(online_trial(None))  # the robot never met its target
    offline = TrialResult(1, 7, ["diver_1", "diver_2"], "diver_2", "diver_2", True, "success", "", 30.0)
    assert " diver_2 " in trial_line(offline) and "=" not in trial_line(offline)
    head = table_head().splitlines()[0]
    tp = head.index("  TP")
    assert line[tp:tp + 4] == "   1"  # the TP cell lines up under its head


def test_the_table_without_head_and_rows_is_what_follows_the_rows():
    report = {"trials": [online_trial("ansur_20115").to_dict()], "totals": {"TP": 1, "TN": 0, "FP": 0, "FN": 0},
              "prediction_accuracy": 1.0, "framework": "online", "model": "All_NN_SVM", "F": 50, "seed": 0}
    whole, tail = format_table(report), format_table(report, head=False, rows=False)
    assert whole == table_head() + "\n" + trial_line(report["trials"][0]) + "\n" + tail


def test_a_framework_mismatch_says_an_offline_mission(capsys):
    from mission.cli import main

    assert main(["trials", "--n", "1", "--framework", "online", "--mission",
                 str(ROOT / "mission/missions/offline.yaml")]) == 2
    assert "found an offline mission, expected an online one (--framework)" in capsys.readouterr().err
