"""Whole missions over the simulator: the real engine, the shipped mission files,
the MAVLink driver against the in-process simulated ArduSub on 127.0.0.1 in
lock-step, the simulated divers, camera, pose backend, DRP estimator and the
shipped pre-trained models."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from mission.cli import main
from mission.log import read_log

import integration_helpers as helpers
OFFLINE = helpers.OFFLINE


@dataclass
class CliRun:
    code: int
    log_path: Path
    out: str
    err: str

    @property
    def records(self) -> list[dict]:
        return read_log(self.log_path)

    @property
    def summary(self) -> dict:
        return self.records[-1]

    @property
    def states(self) -> list[str]:
        return self.summary["states"]

    def of(self, event: str) -> list[dict]:
        return [r for r in self.records if r["event"] == event]


@pytest.fixture
def diverid_run(tmp_path, capsys):
    """``diverid_run(FILE, "key=value", ...)``: ``diverid run`` in this process."""
    counter = iter(range(1000))

    def run(path: Path = OFFLINE, *overrides: str, quiet: bool = True) -> CliRun:
        log = tmp_path / f"run-{next(counter)}.jsonl"
        argv = ["run", str(path), "--log", str(log)] + (["--quiet"] if quiet else [])
        for override in overrides:
            argv += ["--set", override]
        code = main(argv)
        captured = capsys.readouterr()
        return CliRun(code, log, captured.out, captured.err)

    return run
