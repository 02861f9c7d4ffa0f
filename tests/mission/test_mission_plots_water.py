"""``diverid plot`` shows what the simulated water did (issue 10): who is who in the
water, visibility and current, and whether each identification was right."""

from __future__ import annotations

import json

import pytest

from mission.plots import identification_verdict, plot_log

WORLD = {"event": "world", "t": 0.0, "bodies": "models", "divers": [
    {"label": "diver_1", "position": [4.0, 1.0, 2.5], "heading": 3.0, "role": "diver"},
    {"label": "stranger_1", "position": [-3.0, 2.0, 2.5], "heading": 0.0, "role": "stranger"},
    {"label": "swimmer_1", "position": [1.0, -4.0, 2.5], "heading": 1.0, "role": "swimmer"}],
    "water": {"preset": "open_water", "visibility": 6.0, "strangers": 2, "current": [0.1, -0.2],
              "current_speed": 0.22, "gust_speed": 0.1}}


def identity(track, label):
    return {"event": "identity", "t": 10.0, "diver": "#1", "label": label, "confidence": 0.9, "track": track,
            "is_target": label == "diver_1"}


@pytest.mark.parametrize("track, label, verdict", [
    ("diver_1", "diver_1", "right"),
    ("diver_1", None, "WRONG"),          # a known diver called nobody known
    ("stranger_1", None, "right"),       # a stranger rejected
    ("stranger_1", "diver_1", "WRONG"),  # a stranger taken for a known diver: the worst outcome
    ("swimmer_1", None, "right"),
    (None, "diver_1", None),             # no truth recorded
    ("somebody", "diver_1", None),       # a person the world record does not list
])
def test_an_identification_is_judged_against_the_simulators_truth(track, label, verdict):
    assert identification_verdict(identity(track, label), WORLD) == verdict
    assert identification_verdict(identity(track, label), None) is None


def test_the_plots_of_a_log_with_water_and_strangers(tmp_path):
    records = [{"event": "start", "t": 0.0, "mission": "m", "framework": "offline", "seed": 1}, WORLD]
    records += [{"event": "sample", "t": 0.5 * i, "state": "SEARCH" if i < 10 else "APPROACH",
                 "position": [0.1 * i, 0.05 * i], "heading": 0.3, "distance": 5.0 - 0.1 * i} for i in range(20)]
    records += [{"event": "transition", "t": 5.0, "from": "SEARCH", "to": "APPROACH", "outcome": "found"},
                identity("stranger_1", "diver_1"),
                {"event": "summary", "t": 12.0, "outcome": "success",
                 "checked": [{"name": "#1", "position": [-2.8, 2.1], "label": "diver_1"}]}]
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    files = plot_log(log, tmp_path / "plots")
    assert [f.name for f in files] == ["trajectory.png", "timeline.png"]
    assert all(f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000 for f in files)
