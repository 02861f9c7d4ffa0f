"""Adding a part is one module plus one registration: a vehicle driver and a
pose backend of the user's, named in YAML once the catalog has them, run by
the real engine and camera pipeline."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mission.builtins import default_catalog
from mission.engine import Engine
from mission.log import MissionLog
from mission.spec import load_mission_text
from mission.wiring import build_parts
from perception.errors import InputErrors

REPO = Path(__file__).resolve().parents[2]
SCRIPTED = REPO / "mission" / "missions" / "offline_scripted.yaml"


@pytest.fixture
def user_modules(tmp_path):
    """A folder on sys.path for the user's modules (removed afterwards)."""
    sys.path.insert(0, str(tmp_path))
    names = set(sys.modules)
    yield tmp_path
    sys.path.remove(str(tmp_path))
    for name in set(sys.modules) - names:
        if name.startswith("user_"):
            del sys.modules[name]


def test_a_vehicle_driver_added_by_one_registration(user_modules):
    (user_modules / "user_rov.py").write_text(textwrap.dedent("""\
        from mission.scripted import ScriptedVehicle, ScriptedWorld

        BUILT = []

        def build_vehicle(spec, clock, shared):
            world = shared.setdefault("scripted_world", ScriptedWorld.from_spec(
                spec, start_time=clock.now()))
            BUILT.append(spec.vehicle.connection)
            return ScriptedVehicle(world, clock)
        """))
    catalog = default_catalog().copy()
    catalog.add_vehicle("user_rov", "user_rov:build_vehicle", clock="simulated")
    text = SCRIPTED.read_text().replace("driver: scripted", "driver: user_rov")
    assert "driver: user_rov" in text
    with pytest.raises(InputErrors, match="found 'user_rov', expected one of mavlink, scripted"):
        load_mission_text(text, base_dir=SCRIPTED.parent)  # the installation's catalog
    spec = load_mission_text(text, base_dir=SCRIPTED.parent, catalog=catalog)
    parts = build_parts(spec)
    engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception, clock=parts.clock,
                    models=parts.models, trainer=parts.trainer, log=MissionLog(None))
    engine.run()
    parts.close()
    assert sys.modules["user_rov"].BUILT == [spec.vehicle.connection]
    assert engine.result.outcome == "success"
    assert engine.state_sequence()[:3] == ["INIT", "SEARCH", "APPROACH"]


def test_a_pose_backend_added_by_one_registration(user_modules):
    cv2 = pytest.importorskip("cv2")
    (user_modules / "user_pose.py").write_text(textwrap.dedent("""\
        import numpy as np
        from perception.pose.base import PersonDetection

        class CentredPerson:
            '''One person standing at the image centre.'''
            name = "user_pose"
            frames = 0

            def detect(self, frame):
                CentredPerson.frames += 1
                cx, cy = frame.width / 2, frame.height / 2
                xy = np.array([[0, -260], [-8, -270], [8, -270], [-20, -262], [20, -262],
                               [-60, -200], [60, -200], [-70, -110], [70, -110], [-72, -30],
                               [72, -30], [-40, 0], [40, 0], [-42, 150], [42, 150],
                               [-44, 290], [44, 290]], float) + [cx, cy]
                kps = np.column_stack([xy, np.full(17, 0.9)])
                box = (*xy.min(axis=0), *xy.max(axis=0))
                return [PersonDetection(box, 0.9, kps, frame.timestamp,
                                        (frame.width, frame.height))]

            def close(self):
                pass
        """))
    frames = user_modules / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"{i:03d}.png"), np.full((720, 1280, 3), 90, np.uint8))
    catalog = default_catalog().copy()
    catalog.add_pose_backend("user_pose", "user_pose:CentredPerson", doc="a person at the centre")
    text = SCRIPTED.read_text()
    for old, new in (("backend: scripted", "backend: user_pose"),
                     ("camera: sim", f"camera: {frames}"),
                     ("models_dir: ../../models", f"models_dir: {REPO / 'models'}"),
                     ("target: diver_B", "target: diver_1")):
        assert old in text, old
        text = text.replace(old, new)
    spec = load_mission_text(text, base_dir=SCRIPTED.parent, catalog=catalog)
    assert spec.perception.backend == "user_pose"
    parts = build_parts(spec)
    try:
        port = parts.perception
        for _ in range(6):
            parts.clock.advance(0.2)
            port.update(parts.clock.now())
        assert sys.modules["user_pose"].CentredPerson.frames >= 1
        assert port.frames >= 1
    finally:
        parts.close()


def readme_blocks() -> list[str]:
    """The Python blocks of mission/README.md's "Plugging in hardware"."""
    import re

    text = (REPO / "mission" / "README.md").read_text()
    section = text[text.index("## Plugging in hardware"):]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_parts_run_as_written(tmp_path, monkeypatch):
    *modules, registration = readme_blocks()
    assert len(modules) == 3
    package = tmp_path / "my_parts"
    package.mkdir()
    (package / "__init__.py").write_text("")
    for block in modules:
        name = block.splitlines()[0].split()[1]  # "# my_parts/hover.py — ..."
        assert name.startswith("my_parts/")
        (tmp_path / name).write_text(block)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(REPO)
    scope: dict = {}
    try:
        exec(compile(registration, "mission/README.md", "exec"), scope)
        spec = scope["spec"]
        parts = build_parts(spec)
        engine = Engine(spec, vehicle=parts.vehicle, perception=parts.perception,
                        clock=parts.clock, models=parts.models, trainer=parts.trainer,
                        log=MissionLog(None))
        engine.run()
        parts.close()
        assert engine.state_sequence()[:3] == ["INIT", "HOLD", "SEARCH"]
        assert engine.result.outcome == "success"
        assert scope["catalog"].backends["centred"].pose == "my_parts.pose:CentredPersonBackend"
    finally:
        for name in [m for m in sys.modules if m == "my_parts" or m.startswith("my_parts.")]:
            del sys.modules[name]


def test_the_readmes_first_commands_run_as_written(tmp_path, monkeypatch, capsys):
    """``diverid validate``, ``graph`` and ``schema`` as mission/README.md opens with them
    (``run`` of the simulator mission is flown by tests/integration/)."""
    import re
    import shlex

    from mission.cli import main

    text = (REPO / "mission" / "README.md").read_text()
    block = re.search(r"```sh\n(.*?)```", text, re.S).group(1)
    commands = [shlex.split(line.split("#")[0]) for line in block.splitlines() if line.strip()]
    assert [c[1] for c in commands] == ["validate", "graph", "run", "schema"]
    monkeypatch.chdir(REPO)
    validate, graph, _, schema = commands
    assert main(validate[1:]) == 0
    assert main(graph[1:-1] + [str(tmp_path / graph[-1])]) == 0
    assert "```mermaid" in (tmp_path / "m.md").read_text()
    capsys.readouterr()
    assert main(schema[1:schema.index(">")]) == 0
    assert '"title": "diverid mission"' in capsys.readouterr().out


def test_a_driver_declares_its_own_vehicle_keys(user_modules):
    """The catalog says which keys ``vehicle:`` takes: the common ones and each
    registered driver's own (the mavlink driver's connection, gcs_system_id,
    signing_key; a new driver's by its registration)."""
    from mission.builtins import register_builtins
    from mission.catalog import Catalog

    (user_modules / "user_tether.py").write_text(textwrap.dedent("""\
        from dataclasses import dataclass
        from mission.fields import Float, param
        from mission.scripted import build_vehicle

        @dataclass(frozen=True)
        class TetherSettings:
            tether_length: float = param(Float(exclusive_minimum=0, unit="m"), 50.0,
                                         "Cable paid out at most.")
        """))
    text = SCRIPTED.read_text()
    mavlink_keys = ("connection", "gcs_system_id", "signing_key")
    spec = load_mission_text(text, base_dir=SCRIPTED.parent)
    assert spec.vehicle.connection == "udpin:0.0.0.0:14550"
    catalog = register_builtins(Catalog())
    catalog.add_vehicle("tether", "user_tether:build_vehicle", clock="simulated",
                        config="user_tether:TetherSettings")
    tethered = text.replace("driver: scripted", "driver: tether\n  tether_length: 12")
    spec = load_mission_text(tethered, base_dir=SCRIPTED.parent, catalog=catalog)
    assert (spec.vehicle.driver, spec.vehicle.tether_length) == ("tether", 12.0)
    with pytest.raises(InputErrors, match="found the unknown key 'tether_length'"):
        load_mission_text(tethered, base_dir=SCRIPTED.parent)  # no such driver installed
    without_mavlink = Catalog()
    register_builtins(without_mavlink)
    del without_mavlink.vehicles["mavlink"]
    for key in mavlink_keys:
        with pytest.raises(InputErrors, match=f"found the unknown key '{key}'"):
            load_mission_text(f"{text}\n".replace("  gcs_system_id: 255\n", "")
                              .replace("  connection: udpin:0.0.0.0:14550\n", "")
                              .replace("vehicle:\n", f"vehicle:\n  {key}: x\n"),
                              base_dir=SCRIPTED.parent, catalog=without_mavlink)
