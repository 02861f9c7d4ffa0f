"""Loading and validating mission files: one test per class of error, each
located at file:line:column with the key path, what was found and what was
expected — and all of a file's errors reported at once."""

from __future__ import annotations

import textwrap

import pytest

from mission.spec import (MissionSpec, load_mission, load_mission_text, manifest_model_check,
                          online_diver_names)
from perception.errors import InputError, InputErrors

MINIMAL = """\
mission: test
framework: offline
parameters: {target: diver_A}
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


def errors(text: str, *overrides: str, model_check=None, source="m.yaml") -> list[str]:
    with pytest.raises(InputErrors) as info:
        load_mission_text(text, source=source, overrides=overrides, model_check=model_check)
    return [str(e) for e in info.value.errors]


def one_error(text: str, *overrides: str, **kw) -> str:
    found = errors(text, *overrides, **kw)
    assert len(found) == 1, found
    return found[0]


def test_shipped_missions_validate(mission_files):
    offline = load_mission(mission_files["offline"])
    online = load_mission(mission_files["online"])
    assert isinstance(offline, MissionSpec) and offline.framework == "offline"
    assert online.framework == "online" and "MODEL_TRAINING" in online.states
    assert offline.initial == "INIT" and offline.terminal_states == ["CONCLUSION"]
    assert offline.parameters.F == 50 and offline.parameters.target == "diver_B"
    assert offline.state("SEARCH").timeout.after == 120  # in the shared sub-mission
    assert offline.state("SEARCH").path == "FIND_DIVER.SEARCH"
    # the same state classes serve both frameworks
    assert {s.cls for s in offline.leaves().values()} <= {s.cls for s in online.leaves().values()}


def test_minimal_mission_gets_the_documented_defaults():
    spec = load_mission_text(MINIMAL, model_check=None)
    from perception.params import IdentifyParams
    assert spec.parameters.F == IdentifyParams.frames
    assert spec.parameters.reject_threshold == IdentifyParams.reject_threshold
    assert spec.control.search.pattern == "spin"
    assert spec.states["INIT"].params.mode == "ALT_HOLD"


def test_yaml_syntax_error_has_line_and_column():
    text = "mission: x\nframework: offline\nstates: [INIT\n  other: 1\n"
    message = one_error(text)
    assert message.startswith("m.yaml:4:8: found invalid YAML (")
    assert message.endswith("expected well-formed YAML")


def test_wrong_type():
    text = MINIMAL.replace("parameters: {target: diver_A}",
                           "parameters: {target: diver_A, F: twenty}")
    assert one_error(text) == ("m.yaml:3:34: parameters.F: found 'twenty' (a string), expected "
                               "an integer >= 1")


def test_out_of_range_value():
    text = MINIMAL.replace("vehicle: {driver: scripted}",
                           "vehicle: {driver: scripted, gcs_system_id: 256}")
    assert one_error(text) == ("m.yaml:4:44: vehicle.gcs_system_id: found 256, expected an "
                               "integer >= 1 and <= 255")


def test_unknown_key_suggests_the_right_one():
    text = MINIMAL.replace("parameters: {target: diver_A}",
                           "parameters: {target: diver_A, aproach_distance: 2}")
    message = one_error(text)
    assert message.startswith("m.yaml:3:31: parameters.aproach_distance: found the unknown key "
                              "'aproach_distance', expected one of F, approach_distance")
    assert message.endswith("(did you mean approach_distance?)")


def test_unknown_top_level_key_and_missing_required_key():
    text = MINIMAL.replace("mission: test\n", "name: test\n")
    found = errors(text)
    assert "m.yaml:1:1: name: found the unknown key 'name', expected one of version, mission" \
        in found[0]
    assert found[1] == "m.yaml:1:1: mission: found no such key, expected mission: a mission name"


def test_duplicate_key():
    text = MINIMAL.replace("  END: {class: Conclusion}\n",
                           "  END: {class: Conclusion}\n  TURN: {class: AngleYaw}\n")
    assert one_error(text) == ("m.yaml:16:3: states.TURN: found a duplicate key (first given on "
                               "line 14), expected each key once")


def test_transition_to_a_state_that_does_not_exist():
    text = MINIMAL.replace("{done: SEARCH}", "{done: SERCH}")
    assert one_error(text) == (
        "m.yaml:14:47: states.TURN.transitions.done: found a transition to 'SERCH', a state that "
        "does not exist, expected one of the states INIT, SEARCH, APPROACH, COLLECT, IDENTIFY, "
        "TURN, END (did you mean SEARCH?)")


def test_unmapped_outcome():
    text = MINIMAL.replace("{held: COLLECT, lost: SEARCH}", "{held: COLLECT}")
    assert one_error(text) == (
        "m.yaml:9:44: states.APPROACH.transitions.lost: found no transition for the outcome "
        "'lost' of Approach, expected lost: NEXT_STATE (the offline framework can raise it)")


def test_outcome_the_class_never_raises():
    text = MINIMAL.replace("{found: APPROACH}", "{found: APPROACH, fund: APPROACH}")
    message = one_error(text)
    assert message.startswith("m.yaml:8:58: states.SEARCH.transitions.fund: found the outcome "
                              "'fund', which Search never raises, expected one of found")


def test_timeout_outcome_must_be_mapped_and_may_be_new():
    text = MINIMAL.replace("SEARCH: {class: Search,",
                           "SEARCH: {class: Search, timeout: {after: 5, outcome: gave_up},")
    message = one_error(text)
    assert "states.SEARCH.transitions.gave_up: found no transition for the outcome 'gave_up'" \
        in message
    fixed = text.replace("{found: APPROACH}", "{found: APPROACH, gave_up: END}")
    spec = load_mission_text(fixed, model_check=None)
    assert spec.states["SEARCH"].outcomes("offline") == ("found", "gave_up")


def test_unreachable_state():
    text = MINIMAL + "  SPARE: {class: AngleYaw, transitions: {done: SEARCH}}\n"
    assert one_error(text) == (
        "m.yaml:16:3: states.SPARE: found a state that no transition from INIT leads to, "
        "expected every state reachable from the initial state INIT")


def test_no_path_to_conclusion():
    text = MINIMAL.replace("{done: SEARCH}", "{done: TURN}").replace(
        "not_target: TURN, all_checked: END", "not_target: TURN, all_checked: TURN").replace(
        "target_found: END", "target_found: TURN")
    found = errors(text)
    assert "m.yaml:15:3: states.END: found a state that no transition from INIT leads to" \
        in found[-1]
    assert any(e.startswith("m.yaml:14:3: states.TURN: found no path from this state to a "
                            "terminal state, expected every state to lead to END") for e in found)
    assert len(found) == 7  # every reachable state is stuck, and END is unreachable


def test_no_terminal_state():
    text = MINIMAL.replace("  END: {class: Conclusion}\n",
                           "  END: {class: AngleYaw, transitions: {done: SEARCH}}\n")
    assert "states: found no terminal state, expected a state of class Conclusion" \
        in one_error(text)


def test_terminal_state_takes_no_transitions():
    text = MINIMAL.replace("END: {class: Conclusion}",
                           "END: {class: Conclusion, transitions: {success: INIT}}")
    assert "states.END.transitions: found transitions on a terminal state, expected none" \
        in one_error(text)


def test_unknown_state_class():
    text = MINIMAL.replace("class: Search", "class: Serch")
    assert one_error(text) == (
        "m.yaml:8:19: states.SEARCH.class: found 'Serch', expected a built-in state class (Init, "
        "Search, Approach, DataCollection, AngleYaw, ModelTraining, Identification, Surface, "
        "ReturnToStart, Conclusion) "
        "or package.module:Class (did you mean Search?)")


def test_unknown_state_class_by_import_path():
    bad_module = one_error(MINIMAL.replace("class: Search", "class: no_such_pkg.states:Search"))
    assert bad_module == (
        "m.yaml:8:19: states.SEARCH.class: found 'no_such_pkg.states:Search', expected an "
        "importable module: no_such_pkg/states.py next to the mission file, or an installed "
        "module no_such_pkg.states (found neither)")
    missing = one_error(MINIMAL.replace("class: Search", "class: mission.states.search:Nope"))
    assert "expected a state class Nope defined in search.py (class Nope(State): ... at its " \
           "top level); the module was not imported" in missing
    not_a_state = one_error(MINIMAL.replace("class: Search", "class: mission.fields:Int"))
    assert "expected a subclass of mission.states.base.State (mission.fields:Int is not)" \
        in not_a_state


def test_custom_state_module_next_to_the_mission_file(tmp_path):
    (tmp_path / "sidecar_states.py").write_text(
        "from dataclasses import dataclass\n"
        "from mission.fields import Float, param\n"
        "from mission.states.base import State\n"
        "class Wait(State):\n"
        "    outcomes = ('waited',)\n"
        "    @dataclass(frozen=True)\n"
        "    class Params:\n"
        "        seconds: float = param(Float(minimum=0))\n"
        "    def step(self, ctx, dt):\n"
        "        return 'waited' if ctx.time_in_state >= self.params.seconds else None\n")
    mission = tmp_path / "m.yaml"
    mission.write_text(MINIMAL.replace("{class: AngleYaw, transitions: {done: SEARCH}}",
                                       "{class: 'sidecar_states:Wait', transitions: "
                                       "{waited: SEARCH}}"))
    with pytest.raises(InputErrors) as info:
        load_mission(mission)  # the class's required parameter is missing
    assert [str(e) for e in info.value.errors] == [
        f"{mission}:14:9: states.TURN.params.seconds: found no such key, expected seconds: a "
        "number >= 0"]
    spec = load_mission(mission, ["states.TURN.params={seconds: 2}"])
    assert spec.states["TURN"].params.seconds == 2.0


def test_empty_params_are_no_params():
    text = MINIMAL.replace("INIT: {class: Init,", "INIT: {class: Init, params: ,")
    assert load_mission_text(text, model_check=None).states["INIT"].params.arm is True


def test_state_params_are_checked_against_the_class():
    text = MINIMAL.replace("INIT: {class: Init,", "INIT: {class: Init, params: {arm: maybe},")
    assert one_error(text).startswith("m.yaml:7:37: states.INIT.params.arm: found 'maybe' "
                                      "(a string), expected true or false")


def test_a_mode_is_checked_against_the_vehicle_drivers_modes():
    """Reading the file notes where each mode is; the driver's table (ArduSub's)
    checks it before anything is built, at that place, with a hint."""
    from mission.preflight import check_vehicle
    from mission.wiring import build_vehicle

    text = MINIMAL.replace("INIT: {class: Init,", "INIT: {class: Init, params: {mode: ALT_HOLT},")
    spec = load_mission_text(text, source="m.yaml", model_check=None)
    assert spec.named_modes == (("ALT_HOLT", "m.yaml:7:38: states.INIT.params.mode"),)
    expected = ("m.yaml:7:38: states.INIT.params.mode: found 'ALT_HOLT', expected one of "
                "STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, CIRCLE, SURFACE, POSHOLD, MANUAL, "
                "MOTOR_DETECT, SURFTRAK (did you mean ALT_HOLD?)")
    for refuse in (check_vehicle, lambda s: build_vehicle(s, None)):
        with pytest.raises(InputErrors) as info:
            refuse(spec)
        assert [str(e) for e in info.value.errors] == [expected]
    good = load_mission_text(text.replace("ALT_HOLT", "POSHOLD"), model_check=None)
    check_vehicle(good)
    assert good.states["INIT"].params.mode == "POSHOLD"


def test_initial_state_must_exist():
    text = "initial: START\n" + MINIMAL
    assert one_error(text).startswith("m.yaml:1:10: initial: found 'START', expected one of the "
                                      "states INIT")


def test_offline_mission_needs_a_target():
    text = MINIMAL.replace("parameters: {target: diver_A}", "parameters: {F: 20}")
    assert one_error(text) == ("m.yaml:3:13: parameters.target: found no target, expected the "
                               "label of the target diver (offline missions pre-assign it)")


def test_online_target_and_model_are_checked():
    online = MINIMAL.replace("framework: offline", "framework: online").replace(
        "{collected: IDENTIFY, lost: SEARCH}",
        "{collected: IDENTIFY, lost: SEARCH, next_diver: TURN, all_collected: TRAIN}") + \
        "  TRAIN: {class: ModelTraining, transitions: {trained: INIT}}\n"
    online = online.replace("parameters: {target: diver_A}",
                            "parameters: {target: diver_D, model: All_SVM}")
    found = errors(online)
    assert found[0] == ("m.yaml:3:22: parameters.target: found 'diver_D', expected random or one "
                        "of diver_A, diver_B, diver_C (the names the robot gives the divers in "
                        "the order it meets them)")
    assert found[1].startswith("m.yaml:3:38: parameters.model: found 'All_SVM', expected a "
                               "model trainable online: Diver_KNN")
    ok = online.replace("target: diver_D, model: All_SVM", "target: random")
    assert load_mission_text(ok, model_check=None).framework == "online"
    assert online_diver_names(3) == ["diver_A", "diver_B", "diver_C"]


def test_switching_framework_by_config_demands_the_online_outcomes(mission_files):
    with pytest.raises(InputErrors) as info:
        load_mission(mission_files["offline"], ["framework=online"])
    messages = [str(e) for e in info.value.errors]
    assert len(messages) == 2
    assert all("states.FIND_DIVER.transitions." in m for m in messages)
    assert "next_diver" in messages[0] and "all_collected" in messages[1]


def test_tolerance_must_be_less_than_the_distance():
    text = MINIMAL.replace("parameters: {target: diver_A}",
                           "parameters: {target: diver_A, approach_distance: 1.0, "
                           "approach_tolerance: 1.5}")
    assert one_error(text) == ("m.yaml:3:75: parameters.approach_tolerance: found 1.5, expected "
                               "less than parameters.approach_distance (1 m)")


def test_events_are_checked():
    text = MINIMAL + "events:\n  - {at: -1, set: {target: diver_B}}\n  - {at: 3, set: {}}\n"
    found = errors(text)
    assert found[0] == "m.yaml:17:10: events[0].at: found -1, expected a number >= 0 (s)"
    # the second error needs a valid document first
    fixed = text.replace("at: -1", "at: 1")
    assert one_error(fixed).startswith("m.yaml:18:18: events[1].set: found no change, expected "
                                       "at least one of target")


def test_missing_model_directory_for_an_offline_mission(tmp_path):
    text = MINIMAL.replace("parameters: {target: diver_A}",
                           "parameters: {target: diver_A, models_dir: trained}")
    message = one_error(text.replace("backend: scripted", "backend: sim"),
                        model_check=manifest_model_check)
    assert message.startswith("m.yaml:3:43: parameters.models_dir: found 'trained', which is not "
                              "a directory, expected a directory of trained models with "
                              "manifest.json")
    (tmp_path / "trained").mkdir()
    mission = tmp_path / "m.yaml"
    mission.write_text(text.replace("backend: scripted", "backend: sim"))
    with pytest.raises(InputErrors, match="without manifest.json"):
        load_mission(mission)  # default check of the sim backend
    (tmp_path / "trained" / "manifest.json").write_text("{}")
    assert load_mission(mission, model_check=manifest_model_check).models_path == \
        tmp_path / "trained"
    with pytest.raises(InputErrors, match=r"parameters.models_dir: found a models directory that "
                                          r"does not load \(.*manifest.json: 'format' is None"):
        load_mission(mission)  # what running it would find: the loader refuses that manifest


def test_model_check_is_swappable():
    calls = []

    def check(models_dir, model, framework):
        calls.append((models_dir.name, model, framework))
        return ("a model of another format", "models in the new format")

    message = one_error(MINIMAL, model_check=check)
    assert calls == [("models", "All_NN_SVM", "offline")]
    assert message == ("m.yaml:3:13: parameters.models_dir: found a model of another format, "
                       "expected models in the new format")


def test_every_error_is_reported_at_once():
    text = textwrap.dedent("""\
        mission: many
        framework: offline
        parameters: {target: diver_A, F: 0, seed: -1, model: All_NN_SVN}
        vehicle: {driver: scripted, control_rate: fast}
        perception: {backend: scripted, camera_rate: 0}
        states:
          INIT: {class: Init, transitions: {ready: SEARCH}}
          SEARCH: {class: Search, params: {ignore_within_deg: 400}, transitions: {found: END}}
          END: {class: Conclusion}
        """)
    found = errors(text)
    assert [e.split(": ")[1] for e in found] == [
        "parameters.F", "parameters.seed", "parameters.model", "vehicle.control_rate",
        "perception.camera_rate", "states.SEARCH.params.ignore_within_deg"]
    assert all(e.startswith("m.yaml:") and ", expected " in e for e in found)


def test_empty_and_non_mapping_documents():
    assert one_error("") == ("m.yaml: found an empty document, expected a mission: a mapping "
                             "with mission, framework and states")
    assert one_error("- a\n- b\n") == ("m.yaml:1:1: found a list, expected a mission: a mapping "
                                       "with mission, framework and states")


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="nope.yaml: found no such file, expected a mission "
                                         "YAML file"):
        load_mission(tmp_path / "nope.yaml")
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="not UTF-8"):
        load_mission(tmp_path / "binary.yaml")


# ------------------------------------------------------------------- --set overrides

def test_set_overrides_are_typed_like_yaml(mission_files):
    spec = load_mission(mission_files["offline"],
                        ["parameters.F=20", "parameters.target=diver_C",
                         "parameters.approach_distance=2.5", "control.search.pattern=sweep",
                         "world.divers[1].distance=9", "vehicle.connection=udpin:0.0.0.0:14551"])
    assert spec.parameters.F == 20 and isinstance(spec.parameters.F, int)
    assert spec.parameters.target == "diver_C"
    assert spec.parameters.approach_distance == 2.5
    assert spec.control.search.pattern == "sweep"
    assert spec.world.divers[1].distance == 9.0
    assert spec.vehicle.connection == "udpin:0.0.0.0:14551"
    assert spec.where("parameters.F") == "--set parameters.F=20: parameters.F"
    assert spec.where("parameters.divers").startswith(str(mission_files["offline"]) + ":")


def test_set_creates_missing_sections():
    spec = load_mission_text(MINIMAL, overrides=["world.fov_deg=60", "control.yaw.kp=2"],
                             model_check=None)
    assert spec.world.fov_deg == 60.0 and spec.control.yaw.kp == 2.0


def test_set_errors_name_the_set(mission_files):
    with pytest.raises(InputErrors) as info:
        load_mission(mission_files["offline"],
                     ["parameters.F=many", "F20", "parameters.Fx=3", "world.divers[7].label=x",
                      "parameters.F.x=1", "parameters.target=[unclosed"])
    assert [str(e) for e in info.value.errors] == [
        "--set F20: found 'F20', expected key.path=value (e.g. parameters.F=20)",
        "--set world.divers[7].label=x: world.divers: found a list of 3, expected a list with an "
        "item [7]",
        "--set parameters.F.x=1: parameters.F: found 'many' (a string), expected a mapping to set "
        "'x' in",
        "--set parameters.target=[unclosed: found a value that is not valid YAML (expected ',' or "
        "']', but got '<stream end>'), expected a YAML scalar, list or mapping",
        "--set parameters.F=many: parameters.F: found 'many' (a string), expected an integer >= 1",
        "--set parameters.Fx=3: parameters.Fx: found the unknown key 'Fx', expected one of F, "
        "approach_distance, approach_tolerance, hold_time, divers, target, model, models_dir, "
        "reject_threshold, reject_novelty, tick_rate, seed, max_duration, log_rate, clock, max_attempts (did you mean F?)",
    ]
