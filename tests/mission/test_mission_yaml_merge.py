"""YAML's merge key (``<<: *anchor``) in mission files: merged as PyYAML merges
(the mapping's own keys win, then the first mapping listed); a bad one is one
error at its line."""

from __future__ import annotations

import pytest

from mission.cli import main
from mission.spec import load_mission_text
from perception.errors import InputErrors

HEAD = """\
mission: m
framework: offline
parameters: {target: diver_A}
vehicle: {driver: scripted}
perception: {backend: scripted}
"""


def test_merge_keys_are_merged():
    spec = load_mission_text(HEAD + """\
states:
  INIT:
    <<: &common {class: Init, transitions: {ready: SEARCH}}
  SEARCH:
    <<: [{timeout: {after: 5, outcome: timeout}, class: Approach}, *common]
    class: Search
    transitions: {found: DONE, timeout: DONE}
  DONE: {class: Conclusion}
""", model_check=None)
    search = spec.states["SEARCH"]
    assert (spec.states["INIT"].class_name, search.class_name) == ("Init", "Search")
    assert search.timeout.after == 5 and search.transitions == {"found": "DONE",
                                                                  "timeout": "DONE"}


def test_a_bad_merge_is_one_error(tmp_path, capsys):
    path = tmp_path / "m.yaml"
    path.write_text(HEAD + """\
states:
  INIT: {<<: 3, class: Init, transitions: {ready: DONE}}
  DONE: {class: Conclusion}
""")
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}:7:14: states.INIT.<<: found 3 (an integer), expected a mapping (or a list " \
           "of mappings) to merge" in err
    assert err.endswith(": 1 error\n")
    assert "Traceback" not in err
    with pytest.raises(InputErrors, match="<< only as a key"):
        load_mission_text(HEAD + "description: <<\nstates: {DONE: {class: Conclusion}}\n",
                          model_check=None)
