"""ReturnToStart: the vehicle heads back to where the mission started, then a
Surface state brings it up there (scripted world, real engine)."""

from __future__ import annotations

import math

from language_missions import run, write

STATES = """\
INIT: {class: Init, transitions: {ready: AWAY}}
AWAY:
  class: lang_states.py:Wait
  params: {seconds: 8, surge: 0.6, yaw: 0.25}
  transitions: {done: HOME}
HOME:
  class: ReturnToStart
  params: {tolerance: 0.5}
  timeout: {after: 60, outcome: lost}
  transitions: {arrived: UP, no_position: UP, lost: UP}
UP: {class: Surface, transitions: {surfaced: DONE}}
DONE: {class: Conclusion, params: {outcome: success}}
"""


def test_return_to_start_then_surface(tmp_path):
    farthest = []

    def watch(ctx):
        if ctx.position is not None and ctx.start_position is not None:
            farthest.append(math.dist(ctx.position, ctx.start_position))

    ran = run(write(tmp_path, STATES), "world.start_depth=4", on_tick=watch)
    assert ran.states == ["INIT", "AWAY", "HOME", "UP", "DONE"]
    assert ran.outcomes == ["ready", "done", "arrived", "surfaced", "success"]
    ctx = ran.engine.ctx
    assert max(farthest) > 3.0  # it did go away (about 4 m on a curve)
    assert math.dist(ctx.position, ctx.start_position) <= 0.5  # and came back
    assert ctx.telemetry.depth <= 0.3  # then up
    back = ran.when("HOME") - ran.when("AWAY")
    assert 2.0 < back < 60.0


def test_return_to_start_is_a_documented_builtin():
    from mission.schema import mission_schema

    schema = mission_schema()
    clauses = schema["properties"]["states"]["additionalProperties"]["allOf"]
    home, = [c for c in clauses if c["if"]["properties"]["class"]["const"] == "ReturnToStart"]
    params = home["then"]["properties"]["params"]["anyOf"][0]["properties"]
    assert set(params) == {"tolerance", "surge", "yaw_gain", "heading_tolerance_deg",
                           "slow_within"}
