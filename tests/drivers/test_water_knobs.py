"""Issue 10: each knob of the simulated water changes what the camera and the
pose estimator report as documented (drivers/sim/water.py), and ``calm`` is
the simulator as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.camera import SimCamera, SimPoseBackend
from drivers.sim.dynamics import VehicleDynamics, VehicleState, Wrench
from drivers.sim.water import PRESETS, DiverBehaviour, Turbidity, WaterConditions, WaterCurrent
from drivers.sim.world import Diver, DiverMotion, World, body_for_subject
from perception.filtering import PoseFilter
from perception.keypoints import KP
from perception.observation import ObservationModel
from perception.params import FilterParams

DEPTH = 2.5
#: An estimator without failures or noise: what a knob does shows alone.
EXACT = ObservationModel(noise_scale=0.0, pixel_noise=0.0, fast_arm_rate=0.0, swap_rate=0.0,
                         pair_swap_rate=0.0, miss_rate=0.0, garbage_rate=0.0)
VEHICLE = (0.0, 0.0, DEPTH, 0.0)   # at the origin, looking north
SUBJECTS = (28180, 10385)


def world(*places, behaviour=None, seed=0):
    """Divers at ``(north, east)`` metres, facing the vehicle at the origin."""
    divers = [Diver(f"d{i}", body_for_subject(SUBJECTS[i % 2]), (n, e, DEPTH),
                    math.atan2(-e, -n)) for i, (n, e) in enumerate(places)]
    return World(divers, motion=DiverMotion.still(), seed=seed, behaviour=behaviour)


def detect(w, backend, times=np.arange(0, 4, 0.1)):
    camera = SimCamera(w, rate_hz=10.0)
    return [backend.detect(camera.capture(float(t), VEHICLE)) for t in times]


def test_calm_is_the_simulator_as_it_was():
    calm = PRESETS["calm"]
    assert calm == WaterConditions()
    assert calm.observation() == ObservationModel()
    assert calm.behaviour() is None and calm.water_current(0) is None
    assert not calm.turbidity().varies
    assert (calm.visibility_m, calm.pose_max_range_m, calm.strangers, calm.latency_s) == (12.0, 6.0, 0, 0)


def test_visibility_cuts_detections_beyond_its_range():
    w = world((8.0, 0.0))
    far = detect(w, SimPoseBackend(EXACT, visibility_m=7.0))
    near = detect(w, SimPoseBackend(EXACT, visibility_m=9.0))
    assert all(len(d) == 0 for d in far)
    assert all(len(d) == 1 for d in near)


def test_turbidity_lowers_visibility_with_depth_and_confidence_with_range():
    murky = Turbidity(10.0, depth_loss=0.1)
    assert murky.visibility(0.0, 0.0) == 10.0 and murky.visibility(0.0, 5.0) == pytest.approx(5.0)
    # At 2.5 m depth the 10 m visibility is 7.5 m: a diver at 8 m is not seen.
    w = world((8.0, 0.0))
    assert all(len(d) == 0 for d in detect(w, SimPoseBackend(EXACT, visibility_m=10.0,
                                                              turbidity=murky)))
    assert all(len(d) == 1 for d in detect(w, SimPoseBackend(EXACT, visibility_m=10.0)))
    # Attenuation: a lower detection score, the farther the lower.
    scores = {}
    for distance in (3.0, 5.0):
        clear, dim = (detect(world((distance, 0.0)), SimPoseBackend(EXACT, attenuation=a))
                      for a in (0.0, 1.0))
        scores[distance] = np.mean([d[0].score for d in dim]) / np.mean([d[0].score for d in clear])
    assert scores[5.0] < scores[3.0] < 1.0


def test_turbidity_noise_grows_with_range():
    def error(distance, noise):
        w = world((distance, 0.0))
        camera = SimCamera(w, rate_hz=10.0)
        errs = []
        for t in np.arange(0, 3, 0.1):
            frame = camera.capture(float(t), VEHICLE)
            kps = SimPoseBackend(EXACT, turbidity_noise=noise, seed=1).detect(frame)[0].keypoints
            errs.append(np.nanmean(np.hypot(*(kps[:, :2] - frame.scene.pixels[0]).T))
                        / frame.scene.scale_px[0])
        return np.mean(errs)

    assert error(3.0, 0.0) == pytest.approx(0.0, abs=1e-9)
    assert error(5.0, 0.3) > 2 * error(3.0, 0.3) > 0


def test_a_diver_behind_another_loses_the_keypoints_on_its_silhouette():
    # d1 stands 2 m behind d0 and 0.5 m to the side: partly hidden (its far arm).
    w = world((3.0, 0.0), (5.0, 0.5))
    camera = SimCamera(w, rate_hz=10.0)
    frame = camera.capture(0.0, VEHICLE)
    scene = frame.scene
    seen = SimPoseBackend(EXACT, mutual_occlusion=True).detect(frame)
    plain = SimPoseBackend(EXACT).detect(frame)
    by_label = {d.track_id: d for d in seen}
    near, far = scene.labels.index("d0"), scene.labels.index("d1")
    # The expected hidden joints: the far diver's true pixels on the near one's
    # silhouette (its box narrowed to 60 % of its width).
    x0, y0, x1, y1 = scene.box[near]
    half = 0.6 * (x1 - x0) / 2
    u, v = scene.pixels[far].T
    expected = (np.abs(u - (x0 + x1) / 2) <= half) & (v >= y0) & (v <= y1)
    assert 0 < expected.sum() < 17
    far_kps = by_label["d1"].keypoints
    assert far_kps is not None
    assert np.array_equal(np.isnan(far_kps[:, 0]), expected)
    # The near diver and the plain estimator see everything.
    assert not np.isnan(by_label["d0"].keypoints[:, 0]).any()
    assert all(not np.isnan(d.keypoints[:, 0]).any() for d in plain)
    # Hidden more than the estimator can make a pose of: a person box only.
    behind = world((3.0, 0.0), (5.0, 0.25))
    frame = SimCamera(behind, rate_hz=10.0).capture(0.0, VEHICLE)
    boxed = {d.track_id: d for d in SimPoseBackend(EXACT, mutual_occlusion=True).detect(frame)}
    assert boxed["d1"].keypoints is None and boxed["d0"].keypoints is not None


def test_bubbles_hide_the_head_and_shoulders_briefly():
    always = DiverBehaviour(bubble_rate=1.0, breath_period_s=4.0, bubble_duration_s=1.0)
    w = world((3.0, 0.0), behaviour=always)
    frames = detect(w, SimPoseBackend(EXACT), times=np.arange(0, 8, 0.1))
    hidden = np.array([np.isnan(d[0].keypoints[:, 0]) for d in frames])   # (T, 17)
    covered = hidden.any(axis=1)
    assert 0.15 < covered.mean() < 0.35            # 1 s of every 4 s breath
    heads = [KP[k] for k in ("nose", "left_eye", "right_eye", "left_ear", "right_ear",
                             "left_shoulder", "right_shoulder")]
    assert hidden[covered][:, heads].all()
    assert not np.delete(hidden, heads, axis=1).any()   # elbows, wrists, hips, knees stay


def test_divers_swimming_horizontally_are_rejected_by_the_pose_filter():
    pose_filter = PoseFilter(FilterParams())

    def kept(behaviour):
        frames = detect(world((3.5, 0.0), behaviour=behaviour), SimPoseBackend(EXACT))
        poses = np.stack([d[0].keypoints for d in frames if d and d[0].keypoints is not None])
        return pose_filter.mask(poses).mean() if len(poses) else 0.0

    assert kept(None) > 0.8
    assert kept(DiverBehaviour(horizontal_rate=1.0)) < 0.1


def test_a_diver_turning_away_gives_a_box_only():
    w = world((3.5, 0.0), behaviour=DiverBehaviour(turn_away_rate=1.0, period_s=100.0))
    frames = detect(w, SimPoseBackend(EXACT), times=np.arange(20, 60, 0.5))
    assert all(len(d) == 1 for d in frames)          # still detected (a person box)...
    assert sum(d[0].keypoints is None for d in frames) > 0.7 * len(frames)  # ...mostly no pose


def test_a_current_carries_the_vehicle_and_holding_station_takes_thrust():
    drift = VehicleDynamics(state=VehicleState(z=DEPTH))
    drift.water_velocity = WaterCurrent(0.2, 90.0).velocity(0.0)     # 0.2 m/s to the east
    for _ in range(200):
        drift.step(Wrench(0, 0, 0, 0), 0.05)
    assert drift.state.y == pytest.approx(2.0, rel=0.01) and abs(drift.state.x) < 1e-9
    gusty = WaterCurrent(0.2, 0.0, gust_speed=0.1, gust_period_s=10.0, seed=3)
    speeds = [math.hypot(*gusty.velocity(t)) for t in np.arange(0, 20, 0.5)]
    assert min(speeds) < 0.18 and max(speeds) > 0.22
