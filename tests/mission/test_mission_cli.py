"""The mission commands: validate, schema, graph, run — exit codes and output."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

from mission.cli import main
from mission.log import read_log

REPO = Path(__file__).resolve().parents[2]


def test_validate_ok(mission_files, capsys):
    assert main(["validate", str(mission_files["offline"])]) == 0
    out = capsys.readouterr().out
    assert ("OK — offline mission 'offline-three-divers', 7 states (in 5 at the top level), "
            "initial INIT") in out


def test_validate_lists_every_error_and_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("mission: bad\nframework: sometimes\nparameters: {F: 0}\n"
                   "states:\n  INIT: {class: Nope}\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert lines[0] == (f"{bad}:2:12: framework: found 'sometimes', expected one of offline, "
                        "online")
    assert lines[1] == f"{bad}:3:17: parameters.F: found 0, expected an integer >= 1"
    assert lines[2].startswith(f"{bad}:5:17: states.INIT.class: found 'Nope', expected a "
                               "built-in state class")
    assert lines[-1] == f"{bad}: 3 errors"
    assert "Traceback" not in err


def test_validate_with_set_errors(mission_files, capsys):
    assert main(["validate", str(mission_files["offline"]), "--set", "parameters.F=-3"]) == 2
    assert ("--set parameters.F=-3: parameters.F: found -3, expected an integer >= 1"
            in capsys.readouterr().err)


def test_bad_input_exits_2_without_traceback(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("mission: x\n  framework: [\n")  # a YAML syntax error
    for command in ("validate", "run", "graph"):
        proc = subprocess.run([sys.executable, "-m", "mission", command, str(path)],
                              capture_output=True, text=True, cwd=tmp_path, timeout=60)
        assert proc.returncode == 2, (command, proc.stderr)
        assert f"{path}:2:12: found invalid YAML" in proc.stderr
        assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("command", ["validate", "run", "graph"])
def test_wrong_type_exits_2(tmp_path, capsys, command):
    path = tmp_path / "m.yaml"
    path.write_text("mission: x\nframework: offline\nstates: 3\n")
    assert main([command, str(path)]) == 2
    assert f"{path}:3:9: states: found 3 (an integer), expected a mapping of" \
        in capsys.readouterr().err


def test_run_missing_file_exits_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "none.yaml")]) == 2
    err = capsys.readouterr().err
    assert "none.yaml: found no such file, expected a mission YAML file" in err


def test_run_identifies_the_target_exit_0(mission_files, tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    assert main(["run", str(mission_files["offline"]), "--log", str(log)]) == 0
    out = capsys.readouterr().out
    assert "mission offline-three-divers: success — target diver_B identified" in out
    assert "divers checked: 2" in out and f"log: {log}" in out
    records = read_log(log)
    assert records[0]["event"] == "start" and records[-1]["event"] == "summary"


def test_run_without_the_target_exit_1(mission_files, tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    code = main(["run", str(mission_files["offline"]), "--log", str(log), "--quiet",
                 "--set", "parameters.target=diver_D",
                 "--set", "world.known=[diver_A, diver_B, diver_C, diver_D]"])
    assert code == 1
    assert capsys.readouterr().out == ""
    assert read_log(log)[-1]["outcome"] == "failure"


def test_run_aborted_mission_exit_1(mission_files, tmp_path):
    code = main(["run", str(mission_files["offline"]), "--quiet", "--log",
                 str(tmp_path / "l.jsonl"), "--set", "world.link_lost_at=3"])
    assert code == 1


def test_run_online_mission(mission_files, tmp_path):
    code = main(["run", str(mission_files["online"]), "--quiet", "--log",
                 str(tmp_path / "l.jsonl"), "--set", "parameters.target=diver_A"])
    assert code == 0


def test_run_target_unknown_to_the_models_exit_2(mission_files, tmp_path, capsys):
    log = tmp_path / "l.jsonl"
    code = main(["run", str(mission_files["offline"]), "--log", str(log),
                 "--set", "parameters.target=diver_Q"])
    assert code == 2
    assert ("--set parameters.target=diver_Q: parameters.target: found 'diver_Q', expected one "
            "of the divers the models know: diver_A, diver_B, diver_C") in capsys.readouterr().err
    assert not log.exists()  # nothing ran


def test_run_unavailable_driver_exit_2(mission_files, capsys, monkeypatch):
    from mission.builtins import default_catalog
    # as in an installation whose catalog has no MAVLink driver: a table without it in the
    # installation's catalog for this test (monkeypatch puts the original table back, in
    # its order; deleting and re-adding the entry would move mavlink after scripted)
    catalog = default_catalog()
    monkeypatch.setattr(catalog, "vehicles",
                        {name: d for name, d in catalog.vehicles.items() if name != "mavlink"})
    code = main(["run", str(mission_files["offline"]), "--set", "vehicle.driver=mavlink"])
    assert code == 2
    assert "vehicle.driver: found 'mavlink', expected one of scripted" in capsys.readouterr().err


def test_run_default_log_goes_to_runs(mission_files, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(mission_files["offline"]), "--quiet",
                 "--set", "parameters.target=diver_A"]) == 0
    logs = list((tmp_path / "runs").glob("offline-three-divers-*.jsonl"))
    assert len(logs) == 1


def test_graph_prints_mermaid(mission_files, capsys):
    assert main(["graph", str(mission_files["offline"])]) == 0
    out = capsys.readouterr().out
    assert "stateDiagram-v2" in out
    assert "    [*] --> INIT" in out
    assert "    INIT --> FIND_DIVER : ready" in out
    assert "    IDENTIFICATION --> CONCLUSION : target_found / all_checked" in out
    # the shared sub-mission is a nested box; its outcomes leave it
    assert '    state "FIND_DIVER (mission find_diver.yaml)" as FIND_DIVER {' in out
    assert "        [*] --> SEARCH" in out
    assert "        SEARCH --> [*] : timeout (after 120 s) → not_found" in out
    assert "    FIND_DIVER --> CONCLUSION : not_found" in out
    assert "    ANGLE_YAW --> FIND_DIVER : done (also after 20 s)" in out
    assert "    CONCLUSION --> [*] : success / failure" in out
    assert "MODEL_TRAINING" not in out


def test_graph_online_has_model_training(mission_files, capsys):
    assert main(["graph", str(mission_files["online"])]) == 0
    out = capsys.readouterr().out
    assert "        DATA_COLLECTION --> [*] : all_collected" in out
    assert "    FIND_DIVER --> MODEL_TRAINING : all_collected" in out
    assert "    MODEL_TRAINING --> INIT : trained" in out


def test_graph_writes_markdown_and_dot(mission_files, tmp_path):
    md, dot = tmp_path / "g.md", tmp_path / "g.dot"
    assert main(["graph", str(mission_files["offline"]), "--out", str(md)]) == 0
    assert main(["graph", str(mission_files["offline"]), "--out", str(dot)]) == 0
    text = md.read_text()
    assert text.startswith("# offline-three-divers\n\n```mermaid\n") and text.endswith("```\n")
    dot_text = dot.read_text()
    assert "INIT -> SEARCH [label=\"ready\", lhead=cluster_FIND_DIVER];" in dot_text
    assert "subgraph cluster_FIND_DIVER {" in dot_text
    assert "CONCLUSION [label=\"CONCLUSION\\nConclusion\", peripheries=2];" in dot_text


def test_graph_png_without_graphviz_says_so(mission_files, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("PATH", str(tmp_path))  # no dot here
    png = tmp_path / "g.png"
    assert main(["graph", str(mission_files["offline"]), "--out", str(png)]) == 2
    captured = capsys.readouterr()
    assert f"{png}: found no Graphviz `dot` on PATH, expected it to render the png image" \
        in captured.err
    assert "Traceback" not in captured.err
    assert not png.exists()


def test_graph_png_with_graphviz(mission_files, tmp_path, monkeypatch, capsys):
    fake_dot = tmp_path / "dot"
    fake_dot.write_text(f"#!{sys.executable}\n"
                        "import sys\n"
                        "src = sys.stdin.read()\n"
                        "assert src.startswith('digraph'), src\n"
                        "out = sys.argv[sys.argv.index('-o') + 1]\n"
                        "open(out, 'wb').write(b'PNG ' + sys.argv[1].encode())\n")
    fake_dot.chmod(fake_dot.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("PATH", str(tmp_path) + os.pathsep + os.environ["PATH"])
    png = tmp_path / "g.png"
    assert main(["graph", str(mission_files["offline"]), "--out", str(png)]) == 0
    assert png.read_bytes() == b"PNG -Tpng"
    assert f"wrote {png}" in capsys.readouterr().out


def test_graph_bad_suffix_exit_2(mission_files, tmp_path, capsys):
    assert main(["graph", str(mission_files["offline"]), "--out", str(tmp_path / "g.txt")]) == 2
    assert "--out: found the suffix '.txt'" in capsys.readouterr().err


def test_schema_is_valid_and_accepts_the_shipped_missions(mission_files, capsys):
    assert main(["schema"]) == 0
    schema = json.loads(capsys.readouterr().out)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for path in mission_files.values():
        document = yaml.safe_load(path.read_text())
        assert list(validator.iter_errors(document)) == [], path


def test_schema_rejects_what_validate_rejects(mission_files):
    from mission.schema import mission_schema

    validator = jsonschema.Draft202012Validator(mission_schema())
    good = yaml.safe_load(mission_files["offline"].read_text())
    for change in (lambda d: d["parameters"].update(F=0),
                   lambda d: d["parameters"].update(colour="red"),
                   lambda d: d.update(framework="sometimes"),
                   lambda d: d["states"]["INIT"]["params"].update(mode="HOVER"),
                   lambda d: d["states"]["CONCLUSION"].update(transitions={"success": "INIT"}),
                   lambda d: d.pop("states")):
        document = yaml.safe_load(yaml.safe_dump(good))
        change(document)
        assert list(validator.iter_errors(document)), change


def test_schema_out_file(tmp_path):
    out = tmp_path / "mission.schema.json"
    assert main(["schema", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["title"] == "diverid mission"


def test_console_script_is_installed():
    proc = subprocess.run(["diverid", "validate", str(REPO / "mission/missions/online.yaml")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
