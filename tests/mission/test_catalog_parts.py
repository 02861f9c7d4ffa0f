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


def located(text: str, needle: str, nth: int = 0) -> str:
    """``line:column`` of the ``nth`` occurrence of ``needle`` in ``text``."""
    at = -1
    for _ in range(nth + 1):
        at = text.index(needle, at + 1)
    line = text.count("\n", 0, at) + 1
    return f"{line}:{at - text.rfind(chr(10), 0, at)}"


def test_the_world_and_simulator_sections_keep_their_rules_and_locations():
    """``world:`` and ``simulator:`` come with their parts' registrations; their rules
    across fields (mission.world_settings, mission.simulator_settings) still say
    file:line:column, at the deepest key the file has."""
    text = SCRIPTED.read_text()
    old = "    - {label: diver_C, bearing_deg: 260, distance: 6.5}\n"
    assert old in text
    bad = text.replace(old, "    - {label: diver_A, bearing_deg: 260, distance: 6.5, "
                            "appears_as: diver_Z,\n       hidden: [{start: 5, end: 2}]}\n"
                            "  known: [diver_A, diver_B]\nsimulator: {distance_min: 9}\n")
    with pytest.raises(InputErrors) as caught:
        load_mission_text(bad, source="m.yaml", base_dir=SCRIPTED.parent)
    assert [str(e) for e in caught.value.errors] == [
        f"m.yaml:{located(bad, 'diver_A', 1)}: world.divers[2].label: found 'diver_A' a second "
        "time, expected each diver's label once",
        f"m.yaml:{located(bad, 'diver_Z')}: world.divers[2].appears_as: found 'diver_Z', "
        "expected one of the divers' or known labels: diver_A, diver_B",
        f"m.yaml:{located(bad, '{start: 5')}: world.divers[2].hidden[0]: found end 2 s before "
        "start 5 s, expected end after start",
        # distance_max is not in the file: the error is at its section
        f"m.yaml:{located(bad, '{distance_min: 9}')}: simulator.distance_max: found 6 m, "
        "expected at least simulator.distance_min (9 m)"]
    spec = load_mission_text(text, base_dir=SCRIPTED.parent)
    assert [d.label for d in spec.world.divers] == ["diver_A", "diver_B", "diver_C"]
    assert (spec.simulator.distance_min, spec.simulator.distance_max) == (3.0, 6.0)  # defaults
    assert list(spec.sections) == ["world", "simulator"]


def test_a_section_is_an_unknown_key_without_a_part_that_declares_it():
    """An installation with the scripted parts only: ``world:`` is theirs, and
    ``simulator:`` is refused as any unknown key (and absent from the schema)."""
    import dataclasses

    from mission.catalog import Catalog
    from mission.schema import mission_schema

    full = default_catalog()
    scripted = Catalog()
    for name, cls in full.states.items():
        scripted.add_state(name, cls)
    scripted.vehicles["scripted"] = full.vehicles["scripted"]
    scripted.backends["scripted"] = full.backends["scripted"]
    scripted_only = (SCRIPTED.read_text().replace("  gcs_system_id: 255\n", "")
                     .replace("  connection: udpin:0.0.0.0:14550\n", ""))  # mavlink's keys
    text = scripted_only.replace("world:\n", "simulator: {depth: 3}\nworld:\n")
    with pytest.raises(InputErrors) as caught:
        load_mission_text(text, source="m.yaml", base_dir=SCRIPTED.parent, catalog=scripted)
    assert [str(e) for e in caught.value.errors] == [
        f"m.yaml:{located(text, 'simulator:')}: simulator: found the unknown key 'simulator', "
        "expected one of version, mission, framework, description, parameters, vehicle, "
        "perception, control, world, events, initial, guards, transitions, states"]
    assert load_mission_text(text, base_dir=SCRIPTED.parent).simulator.depth == 3.0
    spec = load_mission_text(scripted_only, base_dir=SCRIPTED.parent, catalog=scripted)
    assert list(spec.sections) == ["world"] and len(spec.world.divers) == 3
    with pytest.raises(AttributeError, match="the sections its catalog's parts declare: world"):
        spec.simulator
    properties = mission_schema(scripted)["properties"]
    assert "world" in properties and "simulator" not in properties
    assert mission_schema()["properties"]["simulator"]["properties"]["depth"]["default"] == 2.5
    # no part declaring it at all: world: is unknown too
    bare = scripted.copy()
    bare.vehicles = {n: dataclasses.replace(d, sections=()) for n, d in bare.vehicles.items()}
    bare.backends = {n: dataclasses.replace(b, sections=()) for n, b in bare.backends.items()}
    with pytest.raises(InputErrors, match="found the unknown key 'world', expected one of "
                                          "version, .*, control, events, initial"):
        load_mission_text(scripted_only, base_dir=SCRIPTED.parent, catalog=bare)


def test_a_driver_declares_its_own_section(user_modules):
    """A new driver's top-level section comes with its registration (``sections=``):
    validated with its defaults and its own rules, located, in the schema, read as
    ``spec.KEY``; an installation without the driver refuses the key."""
    from mission.catalog import Catalog
    from mission.builtins import register_builtins
    from mission.schema import mission_schema

    (user_modules / "user_winch.py").write_text(textwrap.dedent("""\
        from dataclasses import dataclass
        from mission.fields import Float, param

        @dataclass(frozen=True)
        class Tether:
            '''The winch's cable.'''
            length: float = param(Float(exclusive_minimum=0, unit="m"), 50.0, "Cable on the drum.")
            slack: float = param(Float(minimum=0, unit="m"), 2.0, "Cable kept slack.")

            def problems(self, where):
                if self.slack >= self.length:
                    yield ("slack",), f"{self.slack:g} m", f"less than {where}.length"

        @dataclass(frozen=True)
        class OtherTether:
            length: float = param(Float(), 1.0)
        """))
    catalog = register_builtins(Catalog())
    catalog.add_vehicle("winch", "mission.scripted:build_vehicle", clock="simulated",
                        sections={"tether": "user_winch:Tether"})
    text = SCRIPTED.read_text().replace("driver: scripted", "driver: winch")
    spec = load_mission_text(text, base_dir=SCRIPTED.parent, catalog=catalog)
    assert (spec.tether.length, spec.tether.slack) == (50.0, 2.0)
    tethered = text + "tether: {length: 12, slack: 20}\n"
    with pytest.raises(InputErrors) as caught:
        load_mission_text(tethered, source="m.yaml", base_dir=SCRIPTED.parent, catalog=catalog)
    assert [str(e) for e in caught.value.errors] == [
        f"m.yaml:{located(tethered, '20}')}: tether.slack: found 20 m, expected less than "
        "tether.length"]
    schema = mission_schema(catalog)["properties"]
    assert list(schema).index("tether") == list(schema).index("simulator") + 1
    assert schema["tether"]["properties"]["length"] == {
        "type": "number", "exclusiveMinimum": 0, "description": "Cable on the drum. [m]",
        "default": 50.0}
    with pytest.raises(InputErrors, match="found the unknown key 'tether'"):
        load_mission_text(tethered, base_dir=SCRIPTED.parent)  # the installation's catalog
    catalog.add_perception("winch_camera", "mission.scripted:build_perception",
                           sections={"tether": "user_winch:OtherTether"})
    with pytest.raises(ValueError, match="the mission section 'tether' is Tether for the "
                                         "vehicle driver 'winch' and OtherTether"):
        load_mission_text(text, base_dir=SCRIPTED.parent, catalog=catalog)
