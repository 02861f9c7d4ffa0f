"""Hostile mission files: one test per class of issue 12's mission-file part.

Each class ends in one line ``file:line:column: key.path: found X, expected Y``
and exit code 2 from ``diverid validate`` and ``diverid run``, within
seconds; ``validate`` rejects everything ``run`` would; and a mission runs
no code it does not name."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mission.cli import main
from mission.spec import load_mission, load_mission_text
from perception.errors import InputErrors

REPO = Path(__file__).resolve().parents[2]

BASE = """\
mission: hostile
framework: offline
parameters:
  F: 20
  target: diver_A
vehicle: {driver: scripted}
perception: {backend: scripted}
states:
  INIT: {class: Init, transitions: {ready: SEARCH}}
  SEARCH: {class: Search, transitions: {found: APPROACH}}
  APPROACH: {class: Approach, transitions: {held: COLLECT, lost: SEARCH}}
  COLLECT: {class: DataCollection, transitions: {collected: IDENTIFY, lost: SEARCH}}
  IDENTIFY:
    class: Identification
    transitions: {target_found: END, not_target: TURN, all_checked: END}
  TURN: {class: AngleYaw, transitions: {done: SEARCH}}
  END: {class: Conclusion}
"""


def only_error(text: str, *overrides: str, base_dir: Path | str = ".") -> str:
    with pytest.raises(InputErrors) as info:
        load_mission_text(text, source="m.yaml", overrides=overrides, base_dir=base_dir)
    assert len(info.value.errors) == 1, [str(e) for e in info.value.errors]
    return str(info.value.errors[0])


def exits_2_with(tmp_path: Path, text: str, capsys, *overrides: str) -> list[str]:
    """validate and run both exit 2 with the same one-line messages, nothing run."""
    path = tmp_path / "m.yaml"
    path.write_text(text, encoding="utf-8")
    sets = [a for o in overrides for a in ("--set", o)]
    assert main(["validate", str(path), *sets]) == 2
    validate_lines = capsys.readouterr().err.strip().splitlines()
    log = tmp_path / "run.jsonl"
    assert main(["run", str(path), "--log", str(log), "--quiet", *sets]) == 2
    run_err = capsys.readouterr().err
    assert not log.exists()
    assert "Traceback" not in run_err and "Traceback" not in "\n".join(validate_lines)
    messages = validate_lines[:-1]
    assert validate_lines[-1].startswith(f"{path}: ")
    assert messages and all(line in run_err for line in messages)
    return messages


# ------------------------------------------------------------------ 1. YAML the loader must refuse

@pytest.mark.parametrize("mutation, message", [
    (("mission: hostile", "!foo mission: hostile"),
     "m.yaml:1:1: mission: found the tag !foo on 'mission', expected a plain value (no tags; "
     "quote text)"),
    (("F: 20", "F: !!int abc"),
     "m.yaml:4:6: parameters.F: found 'abc' tagged !!int, which is not an integer, expected an "
     "integer or no tag"),
    (("F: 20", "F: !!float abc"),
     "m.yaml:4:6: parameters.F: found 'abc' tagged !!float, which is not a number, expected a "
     "number or no tag"),
    (("INIT: {class: Init,", "INIT: {class: Init, params: {arm: !!bool maybe},"),
     "m.yaml:9:37: states.INIT.params.arm: found 'maybe' tagged !!bool, which is not a boolean, "
     "expected a boolean or no tag"),
    (("F: 20", "F: !!timestamp yesterday"),
     "m.yaml:4:6: parameters.F: found 'yesterday' tagged !!timestamp, which is not a date, "
     "expected a date or no tag"),
    (("F: 20", "F: !!python/object:os.system {}"),
     "m.yaml:4:6: parameters.F: found the tag !!python/object:os.system, expected a plain "
     "mapping (no tags)"),
])
def test_tags_the_loader_does_not_construct(tmp_path, capsys, mutation, message):
    text = BASE.replace(*mutation)
    assert only_error(text) == message
    assert exits_2_with(tmp_path, text, capsys) == [message.replace("m.yaml", str(tmp_path /
                                                                                   "m.yaml"))]


def test_deep_nesting_in_the_file_and_in_a_set(tmp_path, capsys):
    deep = BASE + "world: " + "[" * 2000 + "]" * 2000 + "\n"
    message = only_error(deep)
    assert message.startswith("m.yaml:18:57: world[0][0]")
    assert message.endswith(": found values nested more than 50 levels deep, expected at most "
                            "50 levels of mappings and lists")
    (line,) = exits_2_with(tmp_path, BASE, capsys, "world=" + "[" * 2000 + "]" * 2000)
    assert line.startswith("--set world=[[[[") and "nested more than 50 levels deep" in line


def test_self_referencing_alias_in_a_set(tmp_path, capsys):
    (line,) = exits_2_with(tmp_path, BASE, capsys, "world.divers=&a [*a]")
    assert line == ("--set world.divers=&a [*a]: world.divers[0]: found the alias *a inside the "
                    "value it names (a recursive alias), expected an alias of a value defined "
                    "before it")


def test_a_5000_digit_number(tmp_path, capsys):
    text = BASE.replace("F: 20", "F: " + "9" * 5000)
    message = ("m.yaml:4:6: parameters.F: found an integer of 5,000 digits (999999999999…), "
               "expected an integer between -2^63 and 2^63 - 1")
    assert only_error(text) == message
    assert len(exits_2_with(tmp_path, text, capsys)) == 1


def test_an_alias_bomb_inside_a_state_params_is_refused_at_once(tmp_path, capsys):
    bomb = ["    a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    bomb += [f"    a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]
    text = BASE.replace("  END: {class: Conclusion}\n",
                        "  END:\n    class: Conclusion\n    params:\n" + "\n".join(
                            "  " + line for line in bomb) + "\n")
    assert len(text) < 3000  # 9^10 values once expanded
    started = time.monotonic()
    message = only_error(text)
    assert time.monotonic() - started < 2
    assert message.endswith("found more than 20,000 values (with its aliases expanded: an alias "
                            "bomb?), expected a mission file of at most 20,000 values")
    assert message.startswith("m.yaml:2")
    assert len(exits_2_with(tmp_path, text, capsys)) == 1


def test_a_few_aliases_still_work():
    text = BASE.replace("perception: {backend: scripted}",
                        "perception: {backend: scripted}\ncontrol:\n  yaw: &gains {kp: 2.0}\n"
                        "  heave: *gains")
    spec = load_mission_text(text, source="m.yaml")
    assert spec.control.yaw.kp == spec.control.heave.kp == 2.0


@pytest.mark.parametrize("value, found", [
    ("1:30", "1:30, a sexagesimal (base 60) number (YAML 1.1 reads it as 90)"),
    ("0x32", "0x32, a hexadecimal integer (YAML 1.1 reads it as 50)"),
    ("010", "010, an octal integer (YAML 1.1 reads it as 8)"),
    ("0b11", "0b11, a binary integer (YAML 1.1 reads it as 3)"),
])
def test_yaml_1_1_numbers_are_refused_not_read_silently(tmp_path, capsys, value, found):
    text = BASE.replace("F: 20", f"F: {value}")
    assert only_error(text) == (f"m.yaml:4:6: parameters.F: found {found}, expected a decimal "
                                f"number (or quote it for text: '{value}')")
    assert len(exits_2_with(tmp_path, text, capsys)) == 1


def test_yes_no_on_off_where_text_is_expected_say_why():
    message = only_error(BASE.replace("target: diver_A", "target: no"))
    assert message == ("m.yaml:5:11: parameters.target: found no (which YAML reads as the "
                       "boolean false; quote it, 'no', for the text), expected a diver label")
    # where a boolean is expected they mean what they say, and YAML 1.2's 1e3 is a number
    spec = load_mission_text(BASE.replace("INIT: {class: Init,",
                                          "INIT: {class: Init, params: {arm: no},")
                             .replace("F: 20", "F: 20\n  max_duration: 1e3"), source="m.yaml")
    assert spec.states["INIT"].params.arm is False and spec.parameters.max_duration == 1000.0


def test_over_long_and_nul_paths(tmp_path, capsys):
    long_dir = BASE.replace("F: 20", "F: 20\n  models_dir: " + "a" * 5000)
    assert only_error(long_dir) == ("m.yaml:5:15: parameters.models_dir: found a text of 5,000 "
                                    "characters, expected a directory path of at most 4,096 "
                                    "characters")
    long_part = BASE.replace("F: 20", "F: 20\n  models_dir: x/" + "b" * 300)
    assert "found a path with a part of 300 characters" in only_error(long_part)
    nul = BASE.replace("F: 20", 'F: 20\n  models_dir: "mod\\0els"')
    assert only_error(nul) == ("m.yaml:5:15: parameters.models_dir: found 'mod\\x00els', with "
                               "the control character '\\x00', expected a directory path without "
                               "control characters")
    assert len(exits_2_with(tmp_path, nul, capsys)) == 1


def test_a_pipe_as_the_mission_file_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "m.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputErrors, match="found a special file \\(a pipe or a device\\), "
                                          "expected a regular mission YAML file"):
        load_mission(fifo)


# ------------------------------------------------------------------ 2. values that would hang

@pytest.mark.parametrize("key, value, expected", [
    ("tick_rate", "1e-9", "found 1.0e-09, expected a number >= 1 and <= 1000 (Hz)"),
    ("max_duration", "1e300", "found 1.0e+300, expected a number > 0 and <= 86400 (s)"),
    ("log_rate", "1e9", "found 1000000000.0, expected a number >= 0 and <= 1000 (Hz)"),
])
def test_rates_and_durations_are_bounded(tmp_path, capsys, key, value, expected):
    text = BASE.replace("F: 20", f"F: 20\n  {key}: {value}")
    assert only_error(text) == f"m.yaml:5:{len(key) + 5}: parameters.{key}: {expected}"
    assert len(exits_2_with(tmp_path, text, capsys)) == 1
    assert only_error(BASE, "perception.camera_rate=1e-9").endswith(
        "found 1.0e-09, expected a number >= 0.1 and <= 240 (Hz)")


@pytest.mark.parametrize("key, value, expected", [
    ("link_timeout", "1e300", "found 1.0e+300, expected a number > 0 and <= 60 (s)"),  # never detects a loss
    ("control_rate", "1e-9", "found 1.0e-09, expected a number >= 1 and <= 400 (Hz)"),  # one setpoint an aeon
    ("connect_timeout", "1e9", "found 1000000000.0, expected a number > 0 and <= 600 (s)"),
])
def test_vehicle_timeouts_and_rates_are_bounded(key, value, expected):
    assert only_error(BASE, f"vehicle.{key}={value}").endswith(f"vehicle.{key}: {expected}")


SIM = BASE.replace("vehicle: {driver: scripted}", "vehicle: {driver: mavlink}").replace(
    "perception: {backend: scripted}", "perception: {backend: sim}").replace(
    "  target: diver_A", "  target: diver_1\n  clock: simulated\n  models_dir: models")


@pytest.fixture(scope="module")
def small_models(tmp_path_factory) -> Path:
    """A real models directory of three divers (diver_1..3), hashes and all —
    validate loads it exactly as run does — of one model (All_NN_SVM) trained
    once for the module on a tiny fake split, with its subjects file."""
    import learning_fakes
    from mission.integration.models import SUBJECTS_FORMAT, SUBJECTS_VERSION
    from perception.models import ModelSet
    from perception.training import train_all

    labels = ("diver_1", "diver_2", "diver_3")
    data = learning_fakes.dataset(n_divers=3, n_swimmers=0, n_per=30, seed=0)
    data.subject = np.array([labels[int(s[1:])] for s in data.subject])
    data.session = np.where(data.frame % 2 == 0, "s1", "s2")
    trained = train_all(data, learning_fakes.TINY_PARAMS, epochs=1, progress=False)
    only = ModelSet({"All": trained.embeddings["All"]}, {"All_NN_SVM": trained["All_NN_SVM"]},
                    trained.params)  # one model, as a mission may ship
    directory = only.save(tmp_path_factory.mktemp("small") / "models")
    subjects = {label: {"role": "diver", "ansur_subject_id": 10027 + i}
                for i, label in enumerate(labels)}
    (directory / "subjects.json").write_text(json.dumps(
        {"format": SUBJECTS_FORMAT, "version": SUBJECTS_VERSION, "subjects": subjects}))
    return directory


def fake_models(directory: Path, small_models: Path) -> Path:
    """A copy of :func:`small_models` at ``directory``."""
    import shutil
    return Path(shutil.copytree(small_models, directory))


def test_a_models_dir_that_does_not_exist_is_a_validation_error(tmp_path, capsys):
    (line,) = exits_2_with(tmp_path, SIM, capsys)
    assert line.startswith(f"{tmp_path / 'm.yaml'}:7:15: parameters.models_dir: found "
                           f"'{tmp_path / 'models'}', which does not exist, expected a directory "
                           "of trained models: the repository's models/")
    assert "diverid train --data synth/train.csv --out DIR" in line  # how to make them
    assert not (tmp_path / "models").exists() and not (tmp_path / "models.partial").exists()
    # online too: its models are trained on the directory's embeddings
    online = tmp_path / "online"
    online.mkdir()
    text = (REPO / "mission" / "missions" / "online.yaml").read_text()
    (online / "find_diver.yaml").write_text(  # its shared sub-mission
        (REPO / "mission" / "missions" / "find_diver.yaml").read_text())
    (line,) = exits_2_with(online, text, capsys, "parameters.models_dir=nowhere")
    assert "parameters.models_dir: found" in line and "which does not exist" in line


def test_validate_rejects_a_target_the_models_do_not_know(tmp_path, capsys, small_models):
    fake_models(tmp_path / "models", small_models)
    spec = load_mission_text(SIM, source="m.yaml", base_dir=tmp_path)
    assert spec.parameters.target == "diver_1"
    lines = exits_2_with(tmp_path, SIM, capsys, "parameters.target=diver_9")
    assert lines == ["--set parameters.target=diver_9: parameters.target: found 'diver_9', "
                     "expected one of the divers the models know: diver_1, diver_2, diver_3"]
    scheduled = SIM + "events:\n  - {at: 5, set: {target: diver_7}}\n"
    assert only_error(scheduled, base_dir=tmp_path) == (
        "m.yaml:21:27: events[0].set.target: found 'diver_7', expected one of the divers the "
        "models know: diver_1, diver_2, diver_3")
    scripted = only_error(BASE.replace("target: diver_A", "target: diver_Z"))
    assert scripted == ("m.yaml:5:11: parameters.target: found 'diver_Z', expected one of the "
                        "divers the models know: diver_A, diver_B, diver_C")


def test_validate_rejects_what_building_the_parts_would(tmp_path, small_models):
    fake_models(tmp_path / "models", small_models)
    missing_model = only_error(SIM, "parameters.model=Diver_SVM", base_dir=tmp_path)
    assert missing_model.startswith("--set parameters.model=Diver_SVM: parameters.model: found "
                                    "no model Diver_SVM in ")
    stranger = only_error(SIM, "simulator.divers=[diver_1, diver_8]", base_dir=tmp_path)
    assert stranger == ("--set simulator.divers=[diver_1, diver_8]: simulator.divers[1]: found "
                        "'diver_8', expected one of the people the models were trained on: "
                        "diver_1, diver_2, diver_3 (simulator.bodies: models)")
    too_many = only_error(SIM, "parameters.divers=5", base_dir=tmp_path)
    assert "found 5 divers, expected at most the 3 divers the models know" in too_many
    camera_on_scripted = only_error(SIM, "vehicle.driver=scripted", base_dir=tmp_path)
    assert "found perception.backend sim with vehicle.driver 'scripted'" in camera_on_scripted


def test_a_custom_class_without_step_is_refused_by_validate(tmp_path, capsys):
    (tmp_path / "lazy_states.py").write_text(
        "from mission.states.base import State\n"
        "class Lazy(State):\n"
        "    outcomes = ('done',)\n")
    text = BASE.replace("{class: AngleYaw, transitions: {done: SEARCH}}",
                        "{class: 'lazy_states.py:Lazy', transitions: {done: SEARCH}}")
    (line,) = exits_2_with(tmp_path, text, capsys)
    assert line == (f"{tmp_path / 'm.yaml'}:16:17: states.TURN.class: found 'lazy_states.py:"
                    "Lazy', expected a state class that defines step() (lazy_states.py:Lazy does "
                    "not)")


# ------------------------------------------------------------------ 3. no code the mission does not name

def test_class_paths_import_nothing_that_does_not_define_the_class(tmp_path, monkeypatch,
                                                                   capsys):
    marker = tmp_path / "imported"
    (tmp_path / "side_effect_mod.py").write_text(
        f"open({str(marker)!r}, 'w').write('ran')\nprint('side effect')\n")
    monkeypatch.syspath_prepend(str(tmp_path / "elsewhere"))  # not the mission's folder
    installed = tmp_path / "elsewhere"
    installed.mkdir()
    (installed / "side_effect_mod.py").write_text((tmp_path / "side_effect_mod.py").read_text())
    (tmp_path / "side_effect_mod.py").unlink()
    for name in ("side_effect_mod:Hover", "this:x", "antigravity:Fly"):
        message = only_error(BASE, f"states.TURN.class={name}", base_dir=tmp_path)
        module, _, attr = name.partition(":")
        assert message.endswith(f"expected a state class {attr} defined in {module}.py (class "
                                f"{attr}(State): ... at its top level); the module was not "
                                "imported")
    assert "antigravity" not in sys.modules and "this" not in sys.modules
    assert only_error(BASE, "states.TURN.class=os:system", base_dir=tmp_path).endswith(
        "expected a state class defined in a Python source file (os is built into Python or "
        "compiled; it was not imported)")
    assert not marker.exists()
    assert "side_effect_mod" not in sys.modules
    assert capsys.readouterr().out == ""  # `this` prints the Zen of Python when imported


def test_a_module_beside_the_mission_shadows_no_installed_one(tmp_path):
    (tmp_path / "simple_pid.py").write_text("raise SystemExit('shadowed simple_pid ran')\n"
                                            "class PID(object): pass\n")
    mission = tmp_path / "ordinary.yaml"
    mission.write_text((REPO / "mission" / "missions" / "offline_scripted.yaml").read_text())
    (tmp_path / "find_diver.yaml").write_text(  # its shared sub-mission
        (REPO / "mission" / "missions" / "find_diver.yaml").read_text())
    # A fresh interpreter, so that the built-in states really import simple_pid now.
    code = ("import sys\nfrom mission.cli import main\n"
            f"code = main(['validate', {str(mission)!r}])\n"
            "assert 'shadowed' not in repr(sys.modules.get('simple_pid'))\n"
            "sys.exit(code)\n")
    done = subprocess.run([sys.executable, "-c", code], cwd="/", capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert "OK — offline mission" in done.stdout and "shadowed" not in done.stderr
    assert str(tmp_path) not in sys.path
    # naming it is ambiguous, and said so
    message = only_error(BASE, "states.TURN.class=simple_pid:PID", base_dir=tmp_path)
    assert message.endswith("expected one module simple_pid: both simple_pid.py next to the "
                            "mission file and the installed module simple_pid exist (write "
                            "'simple_pid.py:PID' for the file)")


def test_a_state_file_beside_the_mission_is_loaded_by_name_only(tmp_path):
    (tmp_path / "my_states.py").write_text(
        "from dataclasses import dataclass\n"
        "from mission.states.base import State\n"
        "class Hold(State):\n"
        "    outcomes = ('done',)\n"
        "    def step(self, ctx, dt):\n"
        "        return 'done'\n")
    for name in ("my_states:Hold", "my_states.py:Hold", "./my_states.py:Hold"):
        spec = load_mission_text(BASE, source="m.yaml", base_dir=tmp_path,
                                 overrides=[f"states.TURN.class={name}"])
        cls = spec.states["TURN"].cls
        assert cls.__name__ == "Hold" and cls.__module__.startswith("_diverid_mission_states_")
    assert "my_states" not in sys.modules and str(tmp_path) not in sys.path
    failing = tmp_path / "failing_states.py"
    failing.write_text("import no_such_module_here\nclass Boom(object): pass\n")
    message = only_error(BASE, "states.TURN.class=failing_states.py:Boom", base_dir=tmp_path)
    assert message.endswith("expected a module that imports (failing_states.py failed: "
                            "ModuleNotFoundError: No module named 'no_such_module_here')")


def test_a_bad_signing_key_is_one_located_error_and_a_good_key_file_loads(tmp_path):
    """``vehicle.signing_key`` (the mavlink driver's): 64 hex digits or a key file
    relative to the mission file; anything else is refused before anything moves."""
    (tmp_path / "short.key").write_text("abcd")
    (tmp_path / "vehicle.key").write_text("00" * 32)
    text = BASE.replace("vehicle: {driver: scripted}", "vehicle:\n  driver: mavlink\n  signing_key: short.key")
    message = only_error(text, base_dir=tmp_path)
    assert message == ("m.yaml:8:16: vehicle.signing_key: found 'short.key', a file of 4 bytes that is not "
                       "a key, expected 64 hex digits or 32 raw bytes")
    assert only_error(text, "vehicle.signing_key=zz", base_dir=tmp_path).endswith(
        "vehicle.signing_key: found 'zz', which does not exist, expected 64 hex digits or the path of a key file")
    assert load_mission_text(text, source="m.yaml", overrides=["vehicle.signing_key=vehicle.key"],
                             base_dir=tmp_path).vehicle.signing_key == "vehicle.key"
