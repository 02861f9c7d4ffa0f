"""DRP estimator: geometry on noise-free projections, regimes, staleness, tracking."""

import math

import numpy as np
import pytest

from perception.drp import (BBOX_AIM_FRACTION, DRP, PERSON_HEIGHT_PRIOR_M, SHOULDER_WIDTH_PRIOR_M,
                            TORSO_LENGTH_PRIOR_M, DRPEstimator, wrap_angle)
from perception.errors import InputError
from perception.keypoints import KP, empty_keypoints
from perception.pose.base import PersonDetection

W, H = 1920, 1080
FX = FY = 1000.0
CX, CY = W / 2, H / 2


def estimator(**kw):
    kw.setdefault("smoothing", 0.0)
    return DRPEstimator(FX, FY, CX, CY, W, H, **kw)


def project(points_cam):
    """Pinhole projection of camera-frame points (x right, y down, z forward)."""
    p = np.asarray(points_cam, float)
    return np.stack([FX * p[..., 0] / p[..., 2] + CX, FY * p[..., 1] / p[..., 2] + CY], axis=-1)


def diver(distance, bearing=0.0, elevation=0.0, turn=0.0, t=0.0, keypoints=True,
          drop=(), track_id=None):
    """A detection of an upright diver whose torso centre is at the given
    range/angles, facing the camera, turned by ``turn`` about its vertical axis."""
    centre = distance * np.array([math.cos(elevation) * math.sin(bearing), -math.sin(elevation),
                                  math.cos(elevation) * math.cos(bearing)])
    face = bearing + math.pi + turn           # facing direction (towards the camera when turn=0)
    right = np.array([math.cos(face), 0.0, -math.sin(face)])  # diver's left→right axis... any horizontal ⟂
    half_w = SHOULDER_WIDTH_PRIOR_M / 2
    # Hips narrower than shoulders; each torso side is exactly the prior long.
    half_t = math.sqrt(TORSO_LENGTH_PRIOR_M ** 2 - (0.4 * half_w) ** 2) / 2
    up = np.array([0.0, -1.0, 0.0])
    pts = {
        "left_shoulder": centre - half_w * right + half_t * up,
        "right_shoulder": centre + half_w * right + half_t * up,
        "left_hip": centre - 0.6 * half_w * right - half_t * up,
        "right_hip": centre + 0.6 * half_w * right - half_t * up,
    }
    kps = empty_keypoints(1)[0]
    for name, p in pts.items():
        if name not in drop:
            kps[KP[name], :2] = project(p)
            kps[KP[name], 2] = 0.9
    # Box: top of the head to the feet, on the torso centre's vertical line.
    torso_from_top = BBOX_AIM_FRACTION * PERSON_HEIGHT_PRIOR_M
    top = project(centre + torso_from_top * up)
    bottom = project(centre - (PERSON_HEIGHT_PRIOR_M - torso_from_top) * up)
    half_box = FX * 0.25 / centre[2]
    box = (top[0] - half_box, top[1], top[0] + half_box, bottom[1])
    return PersonDetection(box=box, score=0.9, keypoints=kps if keypoints else None,
                           timestamp=t, image_size=(W, H), track_id=track_id)


@pytest.mark.parametrize("distance", [1.0, 2.0, 3.0, 5.0, 8.0])
@pytest.mark.parametrize("bearing", [0.0, 0.35, -0.5])
def test_pose_distance_and_angles_exact(distance, bearing):
    est = estimator()
    drp = est.update([diver(distance, bearing, elevation=0.1)], now=0.0)
    assert drp.source == "pose"
    assert drp.distance == pytest.approx(distance, rel=0.03)
    # The mean of projected keypoints is not quite the projected mean (perspective).
    assert drp.bearing == pytest.approx(bearing, abs=0.02)
    assert drp.elevation == pytest.approx(0.1, abs=0.02)


def test_signs_right_and_up():
    est = estimator()
    assert est.update([diver(4.0, bearing=0.3)], 0.0).bearing > 0
    est = estimator()
    assert est.update([diver(4.0, bearing=-0.3)], 0.0).bearing < 0
    est = estimator()
    assert est.update([diver(4.0, elevation=0.2)], 0.0).elevation > 0
    est = estimator()
    assert est.update([diver(4.0, elevation=-0.2)], 0.0).elevation < 0


@pytest.mark.parametrize("missing", ["left_shoulder", "right_shoulder"])
def test_missing_shoulder_still_pose(missing):
    drp = estimator().update([diver(3.0, drop=(missing,))], 0.0)
    assert drp.source == "pose"
    assert drp.distance == pytest.approx(3.0, rel=0.03)


def test_turned_diver_uses_unforeshortened_cue():
    # Turned 50°: shoulders look 36 % narrower; the torso keeps the distance.
    drp = estimator().update([diver(3.0, turn=math.radians(50))], 0.0)
    assert drp.distance == pytest.approx(3.0, rel=0.03)


@pytest.mark.parametrize("distance", [4.0, 8.0, 15.0])
def test_box_only_distance(distance):
    drp = estimator().update([diver(distance, bearing=0.2, keypoints=False)], 0.0)
    assert drp.source == "bbox"
    assert drp.distance == pytest.approx(distance, rel=0.03)
    assert drp.bearing == pytest.approx(0.2, abs=0.01)


def test_far_small_pose_falls_back_to_box():
    # At 30 m shoulders (11 px) and torso (17 px) are under pose_min_px: the box decides.
    drp = estimator().update([diver(30.0)], 0.0)
    assert drp.source == "bbox"
    assert drp.distance == pytest.approx(30.0, rel=0.03)
    assert estimator(pose_min_px=5.0).update([diver(30.0)], 0.0).source == "pose"


def test_mount_pitch_turns_camera_angles_into_vehicle_angles():
    pitch = math.radians(15)
    # A diver on the camera's optical axis is 15° above the vehicle's horizon.
    drp = estimator(mount_pitch_rad=pitch).update([diver(3.0)], 0.0)
    assert drp.elevation == pytest.approx(pitch, abs=0.01)
    assert drp.bearing == pytest.approx(0.0, abs=1e-9)


def test_staleness():
    est = estimator(stale_after_s=0.5)
    assert est.latest(0.0) is None
    est.update([diver(3.0, t=10.0)], now=10.0)
    assert est.latest(10.2).age == pytest.approx(0.2)
    assert est.latest(10.5) is not None
    assert est.latest(10.51) is None
    # Empty frames do not refresh it.
    assert est.update([], now=10.6) is None


def test_track_continuity_and_switch():
    est = estimator(stale_after_s=1.0)
    a = lambda d, t: diver(d, bearing=-0.4, t=t, track_id="a")
    b = lambda d, t: diver(d, bearing=0.4, t=t, track_id="b")
    first = est.update([a(3.0, 0.0), b(4.0, 0.0)], 0.0)
    assert first.detection.track_id == "a"        # the nearest starts the track
    # b comes nearer than a, but the track continues on a.
    later = est.update([b(2.0, 0.1), a(3.1, 0.1)], 0.1)
    assert later.detection.track_id == "a" and later.track == first.track
    # a disappears: the estimate ages but does not jump to b...
    held = est.update([b(2.0, 0.5)], 0.5)
    assert held.detection.track_id == "a" and held.age == pytest.approx(0.4)
    # ...until the track is stale, then b becomes a new track.
    switched = est.update([b(2.0, 1.2)], 1.2)
    assert switched.detection.track_id == "b" and switched.track == first.track + 1


def test_track_follows_world_bearing_while_vehicle_turns():
    est = estimator()
    est.update([diver(3.0, bearing=0.0, track_id="a"), diver(3.5, bearing=0.5, track_id="b")],
               0.0, vehicle_yaw=0.0)
    # The vehicle yawed right by 0.5 rad: a is now at -0.5, b dead ahead.
    drp = est.update([diver(3.0, bearing=-0.5, t=0.1, track_id="a"),
                      diver(3.5, bearing=0.0, t=0.1, track_id="b")], 0.1, vehicle_yaw=0.5)
    assert drp.detection.track_id == "a"
    assert drp.bearing == pytest.approx(-0.5, abs=0.01)
    assert drp.world_bearing == pytest.approx(0.0, abs=0.01)


def test_exclusion():
    est = estimator()
    dets = [diver(3.0, bearing=-0.4, track_id="a"), diver(4.0, bearing=0.4, track_id="b")]
    assert est.update(dets, 0.0).detection.track_id == "a"
    est.exclude()                                   # done with a
    assert est.latest(0.0) is None
    assert est.update(dets, 0.1).detection.track_id == "b"
    preset = estimator(excluded_bearings=[0.4])
    assert preset.update(dets, 0.0).detection.track_id == "a"
    only_b = estimator(excluded_bearings=[-0.4])
    assert only_b.update(dets, 0.0).detection.track_id == "b"
    cleared = estimator(excluded_bearings=[-0.4])
    cleared.clear_exclusions()
    assert cleared.update(dets, 0.0).detection.track_id == "a"


def test_smoothing_damps_jumps_by_time_constant():
    est = estimator(smoothing=0.5)
    est.update([diver(3.0, t=0.0)], 0.0)
    drp = est.update([diver(4.0, t=0.1)], 0.1)
    gain = 1 - math.exp(-0.1 / 0.5)
    assert drp.distance == pytest.approx(3.0 + gain * 1.0, rel=0.02)


def test_older_frames_do_not_overwrite_newer_estimates():
    est = estimator()
    est.update([diver(3.0, t=1.0)], 1.0)
    drp = est.update([diver(5.0, t=0.5)], 1.1)
    assert drp.timestamp == 1.0 and drp.distance == pytest.approx(3.0, rel=0.03)


def test_low_score_detections_ignored():
    det = diver(3.0)
    det.score = 0.1
    assert estimator().update([det], 0.0) is None


def test_vectorised_measure_matches_single():
    est = estimator()
    dets = [diver(d, b) for d, b in [(2.0, 0.1), (5.0, -0.3), (7.0, 0.4)]]
    batch = est.measure(dets)
    for i, det in enumerate(dets):
        one = est.measure([det])
        assert one.distance[0] == pytest.approx(batch.distance[i])
        assert one.bearing[0] == pytest.approx(batch.bearing[i])
    assert est.measure([]).distance.shape == (0,)


def test_offset_and_wrap():
    drp = DRP(2.0, math.pi / 2, 0.0, "pose", 0.0, 0.0, 1, math.pi / 2)
    np.testing.assert_allclose(drp.offset(), [0.0, 2.0, 0.0], atol=1e-12)
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-3.5) == pytest.approx(-3.5 + 2 * math.pi)


@pytest.mark.parametrize("field,value", [("fx", 0.0), ("stale_after_s", -1.0),
                                         ("smoothing", float("nan")),
                                         ("excluded_bearings", ["north"])])
def test_bad_params_raise_input_error(field, value):
    kw = dict(fx=FX, fy=FY, cx=CX, cy=CY, width=W, height=H)
    kw[field] = value
    with pytest.raises(InputError, match=field):
        DRPEstimator(**kw)


def test_priors_are_the_body_models_population_means():
    """The defaults are what perception.body generates for divers in gear."""
    import dataclasses

    from perception.body import Body, PoseAngles, load_ansur, pose_keypoints, stack_bodies

    table = load_ansur()
    dims = stack_bodies([Body.from_ansur(row) for row in table])
    n = len(table)
    rest = dataclasses.replace(PoseAngles.zeros(n), stance_left=np.zeros(n), stance_right=np.zeros(n))
    kps = pose_keypoints(dims, rest, gear=np.ones(n, bool))
    shoulder = np.linalg.norm(kps[:, KP["left_shoulder"]] - kps[:, KP["right_shoulder"]], axis=1)
    side = (np.linalg.norm(kps[:, KP["left_shoulder"]] - kps[:, KP["left_hip"]], axis=1)
            + np.linalg.norm(kps[:, KP["right_shoulder"]] - kps[:, KP["right_hip"]], axis=1)) / 2
    centre_y = kps[:, [KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]], 1].mean(1)
    assert shoulder.mean() == pytest.approx(SHOULDER_WIDTH_PRIOR_M, rel=0.005)
    assert side.mean() == pytest.approx(TORSO_LENGTH_PRIOR_M, rel=0.005)
    assert dims["stature"].mean() == pytest.approx(PERSON_HEIGHT_PRIOR_M, rel=0.005)
    assert ((dims["stature"] - centre_y) / dims["stature"]).mean() == pytest.approx(
        BBOX_AIM_FRACTION, abs=0.003)
