"""The README's Python example runs exactly as written (from the repository
root: the shipped models/ and mission files, a synthetic frames.csv)."""

import os
import re
from pathlib import Path

import pytest

from perception.datasets import write_keypoint_csv
from perception.synth import SynthConfig, generate

ROOT = Path(__file__).resolve().parents[1]


def readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("### The Python API", 1)[1].split("\n#", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1, "the Python API section shows one python block"
    return blocks[0]


@pytest.mark.slow
def test_the_readme_python_example_runs_as_written(tmp_path, monkeypatch, capsys):
    # A root-like directory: the shipped models and missions (read-only, linked) and a
    # frames.csv of the people the shipped models were trained on (seed 0's synthetic set).
    os.symlink(ROOT / "models", tmp_path / "models")
    os.symlink(ROOT / "mission", tmp_path / "mission")
    _, frames = generate(SynthConfig(train_frames=0, test_frames=80))
    write_keypoint_csv(tmp_path / "frames.csv", frames)
    monkeypatch.chdir(tmp_path)

    namespace: dict = {}
    exec(compile(readme_example(), "README.md (Python API)", "exec"), namespace)

    assert namespace["result"].label == "diver_2"
    assert namespace["run"].outcome == "success"
    assert namespace["run"].states[0] == "INIT" and namespace["run"].states[-1] == "CONCLUSION"
    records = namespace["records"]
    assert records[-1]["event"] == "summary" and records[-1]["target"] == "diver_C"
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("diver_2 ") and out[1].startswith("success ")
