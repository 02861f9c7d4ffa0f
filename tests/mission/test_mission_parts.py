"""Small parts of the runtime: angles, PID signs, heading tracking, the
scripted world and its nearest-centroid models, the status line."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from drivers.clock import SimClock
from drivers.vehicle import Setpoint
from mission.control import DiverFollower, ErrorPid, HeadingTracker, angle_difference, wrap_angle
from mission.ports import DRP
from mission.scripted import (CentroidModels, CentroidTrainer, ScriptedPerception,
                              ScriptedVehicle, ScriptedWorld, default_divers, diver_centroid)
from mission.spec import ControlSpec, DiverSpec, Interval, PidGains, WorldSpec


def test_wrap_angle_and_difference():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == math.pi
    assert math.isnan(wrap_angle(math.nan))
    assert angle_difference(math.radians(10), math.radians(350)) == pytest.approx(math.radians(20))


def test_pid_output_grows_with_the_error_and_is_clamped():
    pid = ErrorPid(PidGains(kp=0.5, ki=0.0, kd=0.0, limit=0.4))
    assert pid(0.2, 0.05) == pytest.approx(0.1)
    assert pid(5.0, 0.05) == pytest.approx(0.4)
    assert pid(-5.0, 0.05) == pytest.approx(-0.4)
    assert pid(math.nan, 0.05) == 0.0


def test_follower_signs():
    follower = DiverFollower(ControlSpec())
    far_right_above = follower.setpoint(DRP(distance=5.0, bearing=0.3, elevation=0.2), 2.0, 0.05)
    assert far_right_above.surge > 0 and far_right_above.yaw > 0 and far_right_above.heave > 0
    follower.reset()
    close_left_below = follower.setpoint(DRP(distance=1.0, bearing=-0.3, elevation=-0.2), 2.0,
                                         0.05)
    assert close_left_below.surge < 0 and close_left_below.yaw < 0 and close_left_below.heave < 0


def test_heading_tracker_unwraps():
    tracker = HeadingTracker()
    tracker.reset(math.radians(170))
    for deg in (-170, -100, 0, 90, 180):
        tracker.update(math.radians(deg))
    assert math.degrees(tracker.turned) == pytest.approx(370)
    tracker.update(math.nan)  # no heading: unchanged
    assert math.degrees(tracker.turned) == pytest.approx(370)


def test_scripted_vehicle_moves_only_when_armed():
    clock = SimClock()
    world = ScriptedWorld(WorldSpec(), 3, seed=0)
    vehicle = ScriptedVehicle(world, clock)
    vehicle.connect()
    vehicle.send_setpoint(Setpoint(surge=1.0, yaw=0.5))
    clock.advance(1.0)
    vehicle.update()
    assert world.position.tolist() == [0.0, 0.0] and world.heading == 0.0
    vehicle.arm()
    vehicle.send_setpoint(Setpoint(surge=1.0))
    clock.advance(2.0)
    telemetry = vehicle.update()
    assert telemetry.position[0] == pytest.approx(2.0)  # 1 m/s north for 2 s
    vehicle.send_setpoint(Setpoint(yaw=0.5))
    clock.advance(1.0)
    assert math.degrees(vehicle.update().yaw) == pytest.approx(30.0)  # 0.5 × 60 deg/s
    assert telemetry.age("position", clock.now()) == 0.0


def test_scripted_camera_tracks_the_diver_in_view_and_goes_stale_when_hidden():
    clock = SimClock()
    world = ScriptedWorld(WorldSpec(divers=(
        DiverSpec(label="a", bearing_deg=20, distance=4.0, depth=1.0,
                  hidden=(Interval(start=2.0, end=3.0),)),
        DiverSpec(label="b", bearing_deg=180, distance=4.0))), 2, seed=1)
    camera = ScriptedPerception(world, clock, camera_rate=10.0, stale_after=0.5)
    camera.update(0.0)
    drp = camera.drp(0.0)
    assert drp.track == "a" and drp.source == "pose"  # b is behind the vehicle
    assert drp.distance == pytest.approx(math.hypot(4.0, 1.0), rel=0.1)
    assert math.degrees(drp.bearing) == pytest.approx(20, abs=2)
    assert drp.elevation < 0  # deeper than the vehicle: below
    assert camera.drp(0.4).age == pytest.approx(0.4)
    assert camera.drp(0.6) is None  # stale
    seen = []
    while clock.now() < 4.0:
        clock.advance(0.05)
        camera.update(clock.now())
        seen.append((round(clock.now(), 2), camera.drp(clock.now()) is not None))
    assert all(ok for t, ok in seen if t < 2.0)
    assert not any(ok for t, ok in seen if 2.6 <= t < 3.0)  # hidden, then stale
    assert all(ok for t, ok in seen if t >= 3.05)
    features = camera.take_features()
    assert features.shape[1] == 45 and 20 <= len(features) <= 30  # 0.8 of ~30 frames
    assert camera.take_features().shape == (0, 45)


def test_centroid_models_vote_and_reject():
    centroids = np.stack([diver_centroid(label, 0) for label in ("x", "y")])
    models = CentroidModels(["x", "y"], centroids, reject_threshold=0.7)
    rng = np.random.default_rng(0)
    batch = centroids[1] + rng.normal(0, 0.01, size=(20, 45))
    result = models.identify(batch)
    assert result.label == "y" and result.confidence == 1.0
    assert result.probabilities == {"x": 0.0, "y": 1.0}
    mixed = np.concatenate([centroids[0] + np.zeros((12, 45)), centroids[1] + np.zeros((8, 45))])
    rejected = models.identify(mixed)
    assert rejected.label is None and rejected.confidence == pytest.approx(0.6)
    with pytest.raises(ValueError, match=r"\(F, 45\)"):
        models.identify(np.zeros((3, 17)))


def test_centroid_trainer_learns_the_divers_met():
    rng = np.random.default_rng(0)
    a, b = diver_centroid("p", 3), diver_centroid("q", 3)
    models = CentroidTrainer().train_online({
        "diver_A": a + rng.normal(0, 0.02, (50, 45)), "diver_B": b + rng.normal(0, 0.02, (50, 45))})
    assert models.labels == ["diver_A", "diver_B"]
    assert models.identify(b + rng.normal(0, 0.02, (50, 45))).label == "diver_B"


def test_default_divers_are_spread_and_seeded():
    divers = default_divers(3, seed=5)
    assert [d.label for d in divers] == ["diver_A", "diver_B", "diver_C"]
    assert default_divers(3, seed=5) == divers and default_divers(3, seed=6) != divers
    bearings = sorted(d.bearing_deg for d in divers)
    gaps = np.diff(bearings + [bearings[0] + 360])
    assert gaps.min() > 90


def test_status_line_renders_state_distance_identity(run_mission):
    from mission.status import StatusLine

    stream = io.StringIO()
    status = StatusLine(stream, enabled=True)
    lines = []

    def on_tick(ctx):
        lines.append(StatusLine.render(ctx))
        status.update(ctx)

    run_mission("offline", "parameters.target=diver_A", on_tick=on_tick)
    status.close()
    assert any("APPROACH" in line and "distance" in line and " m " in line for line in lines)
    assert any("identity diver_A (1.00)" in line for line in lines)
    assert stream.getvalue().startswith("\r[")
    assert StatusLine(io.StringIO()).enabled is False  # not a TTY: silent
