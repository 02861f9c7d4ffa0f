"""Loading a mission stands alone: the catalog names the drivers and the
integrations, and reading a mission file imports none of them."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mission.builtins import BUILTIN_STATES, default_catalog, register_builtins
from mission.catalog import Catalog
from mission.spec import load_mission, load_mission_text
from perception.errors import InputErrors

ROOT = Path(__file__).resolve().parents[2]
MISSIONS = ROOT / "mission" / "missions"

PROBE = """
import json, sys
from mission.spec import load_mission
names = []
for path in sys.argv[1:]:
    spec = load_mission(path)
    names.append([spec.name, spec.vehicle.driver, spec.perception.backend,
                  [mode for mode, _ in spec.named_modes]])
print(json.dumps({"missions": names, "modules": sorted(sys.modules)}))
"""


def test_loading_the_shipped_missions_imports_no_driver_or_integration():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", PROBE, str(MISSIONS / "offline.yaml"),
                           str(MISSIONS / "online.yaml")], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert [m[1:] for m in report["missions"]] == [["mavlink", "sim", ["ALT_HOLD"]]] * 2
    modules = set(report["modules"])
    assert "mission.spec" in modules and "mission.states.search" in modules  # it did load
    # not even the vehicle port's types (the states import Setpoint when they run) or
    # ArduSub's mode table (a mode: is checked against the driver's when validated or run)
    assert not {m for m in modules if m == "drivers" or m.startswith("drivers.")}
    assert not {m for m in modules if m == "mission.integration"
                or m.startswith("mission.integration.")}
    assert "pymavlink" not in modules  # no MAVLink stack, no simulator


LIGHT_PROBE = """
import json, sys
import mission.loader
imported = {"import mission.loader": sorted(sys.modules)}
from mission.spec import load_mission
for path in sys.argv[1:]:
    # the scripted missions with every check; the simulator's without the models-directory
    # checks, which load the models (estimators) as building the parts would
    checks = {} if "scripted" in path else {"model_check": None}
    load_mission(path, **checks)
    imported[path] = sorted(sys.modules)
print(json.dumps(imported))
"""


def test_loading_a_mission_imports_neither_scikit_learn_nor_torch():
    """The model names a mission is checked against are perception.model_names: reading
    and checking a mission needs no learning library until its models are loaded."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    files = [str(MISSIONS / f"{name}.yaml")
             for name in ("offline_scripted", "online_scripted", "offline", "online")]
    done = subprocess.run([sys.executable, "-c", LIGHT_PROBE, *files], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    imported = json.loads(done.stdout)
    assert list(imported) == ["import mission.loader", *files]
    for step, modules in imported.items():
        heavy = {m for m in modules if m.split(".")[0] in ("sklearn", "torch", "scipy")}
        assert not heavy, (step, sorted(heavy)[:5])
    assert "mission.states.search" in imported[files[0]]  # it did load


CLI_PROBE = """
import json, sys
from mission.cli import main
try:
    main(["graph", sys.argv[1], "--out", sys.argv[2]])
except SystemExit as stop:
    assert not stop.code, stop.code
print(json.dumps(sorted(sys.modules)))
"""


def test_the_graph_command_imports_neither_scikit_learn_nor_torch(tmp_path):
    """Building the command line (every command's arguments, ``evaluate``'s default
    frame counts included) and drawing a mission needs no learning library."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "graph.md"
    done = subprocess.run([sys.executable, "-c", CLI_PROBE, str(MISSIONS / "offline.yaml"), str(out)],
                          env=env, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    modules = json.loads(done.stdout.splitlines()[-1])
    heavy = {m for m in modules if m.split(".")[0] in ("sklearn", "torch", "scipy")}
    assert not heavy, sorted(heavy)[:5]
    assert "INIT" in out.read_text()  # it did draw


def test_a_bad_mode_is_one_error_at_validate_and_run_before_anything_is_built(tmp_path, capsys):
    """The mode check left the loader for the vehicle driver: validate, run and graph
    still give it as one located error (exit 2); run builds and writes nothing, graph
    draws nothing."""
    import shutil

    from mission.cli import main

    shutil.copytree(MISSIONS, tmp_path / "missions")  # with the sub-mission files it includes
    text = (MISSIONS / "offline_scripted.yaml").read_text()
    assert text.count("mode: ALT_HOLD") == 1
    bad = tmp_path / "missions" / "m.yaml"
    bad.write_text(text.replace("mode: ALT_HOLD", "mode: ALT_HOLT"))
    line = next(i for i, t in enumerate(bad.read_text().splitlines(), 1) if "ALT_HOLT" in t)
    column = bad.read_text().splitlines()[line - 1].index("ALT_HOLT") + 1
    where = f"{bad}:{line}:{column}: states.INIT.params.mode: found 'ALT_HOLT', expected one of "
    log = tmp_path / "run.jsonl"
    models = f"parameters.models_dir={ROOT / 'models'}"
    for command in (["validate", str(bad)], ["run", str(bad), "--log", str(log)],
                    ["graph", str(bad), "--out", str(tmp_path / "m.md")]):
        assert main(command + ["--set", models]) == 2, command
        err = capsys.readouterr().err
        assert where in err and "(did you mean ALT_HOLD?)" in err and "Traceback" not in err
        assert err.count("found 'ALT_HOLT'") == 1, err  # one error
    assert not log.exists() and not list(tmp_path.glob("run*"))
    assert not (tmp_path / "m.md").exists()  # graph drew nothing


MINIMAL = """\
mission: m
framework: offline
parameters: {target: diver_A}
vehicle: {driver: scripted}
perception: {backend: scripted}
states:
  INIT: {class: Init, transitions: {ready: DONE}}
  DONE: {class: Conclusion}
"""


def test_the_loader_knows_only_what_its_catalog_has():
    catalog = Catalog()
    catalog.add_state("Conclusion", BUILTIN_STATES["Conclusion"])
    catalog.add_vehicle("scripted", "mission.scripted:build_vehicle", clock="simulated")
    with pytest.raises(InputErrors) as raised:
        load_mission_text(MINIMAL, catalog=catalog, model_check=None)
    text = str(raised.value)
    assert "states.INIT.class: found 'Init', expected a built-in state class (Conclusion)" in text
    assert "perception.backend: found 'scripted', expected one of" in text
    spec = load_mission_text(MINIMAL, catalog=register_builtins(Catalog()), model_check=None)
    assert spec.catalog is not default_catalog() and spec.states["INIT"].cls.__name__ == "InitState"


def test_a_state_registered_once_is_named_in_yaml(tmp_path):
    """Adding a state: one module, one registration."""
    (tmp_path / "hover.py").write_text(
        "from mission.states.base import State\n"
        "class HoverState(State):\n"
        "    outcomes = ('held',)\n"
        "    def step(self, ctx):\n"
        "        return 'held'\n")
    sys.path.insert(0, str(tmp_path))
    try:
        catalog = default_catalog().copy()
        catalog.add_state("Hover", "hover:HoverState")
        text = MINIMAL.replace("{class: Init, transitions: {ready: DONE}}",
                               "{class: Hover, transitions: {held: DONE}}")
        spec = load_mission_text(text, catalog=catalog, model_check=None)
        assert spec.states["INIT"].cls.__name__ == "HoverState"
        with pytest.raises(InputErrors, match="expected a built-in state class"):
            load_mission_text(text, model_check=None)  # the installation's catalog has no Hover
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("hover", None)
