"""Paths and scenario constants of the integration tests (loaded by file path:
pytest runs with --import-mode=importlib)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OFFLINE = REPO / "mission" / "missions" / "offline.yaml"
ONLINE = REPO / "mission" / "missions" / "online.yaml"
MODELS = REPO / "models"

#: Three of the models' divers at fixed places: diver_1 straight ahead of the
#: vehicle's start, then (turning clockwise) diver_2, then diver_3.
PLACED = ("world.divers=[{label: diver_1, bearing_deg: 0, distance: 4.5}, "
          "{label: diver_2, bearing_deg: 125, distance: 5.0}, "
          "{label: diver_3, bearing_deg: 240, distance: 4.0}]")

FIRST = ["INIT", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION"]
NEXT = ["ANGLE_YAW", "SEARCH", "APPROACH", "DATA_COLLECTION", "IDENTIFICATION"]
