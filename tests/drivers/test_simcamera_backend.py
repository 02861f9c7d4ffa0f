"""Simulated camera + simulated pose backend, and the DRP estimator on their output."""

import math

import numpy as np
import pytest

from drivers.sim.camera import CameraMount, SimCamera, SimPoseBackend, SimScene
from drivers.sim.world import Diver, DiverMotion, World
from perception.body import Body, PostureParams, load_ansur
from perception.camera import CAMERA_PRESETS
from perception.errors import InputError
from perception.keypoints import KP
from perception.observation import ObservationModel
from perception.pose.base import Frame, PoseBackend

EXACT = ObservationModel(noise_scale=0.0, pixel_noise=0.0, fast_arm_rate=0.0, swap_rate=0.0,
                         pair_swap_rate=0.0, miss_rate=0.0, garbage_rate=0.0, score_sd=0.0)
GEAR = PostureParams.for_role("diver").gear_shoulder_widening
DEPTH = 2.5


@pytest.fixture(scope="module")
def average_body():
    """The ANSUR person closest to the population's mean stature and shoulders."""
    table = load_ansur()
    z = (((table["stature"] - table["stature"].mean()) / table["stature"].std()) ** 2
         + ((table["biacromialbreadth"] - table["biacromialbreadth"].mean())
            / table["biacromialbreadth"].std()) ** 2)
    return Body.from_ansur(table[int(np.argmin(z))])


def ahead(body, distance, *, facing_offset=0.0, bearing=0.0, motion=None, label="d1"):
    """A world with one diver ``distance`` m from the camera (vehicle at the
    origin facing north, camera 0.2 m ahead), at ``bearing`` off the axis,
    facing the camera turned by ``facing_offset``."""
    x = 0.2 + distance * math.cos(bearing)
    y = distance * math.sin(bearing)
    diver = Diver(label, body, (x, y, DEPTH), heading=bearing + math.pi + facing_offset)
    return World([diver], motion=motion or DiverMotion.still())


POSE = (0.0, 0.0, DEPTH, 0.0)


def test_backend_is_a_pose_backend():
    backend = SimPoseBackend()
    # PoseBackend is a (non-runtime) Protocol: check its members by hand.
    for member in ("name", "detect", "close"):
        assert hasattr(PoseBackend, member) or member in PoseBackend.__annotations__
        assert hasattr(backend, member)
    assert backend.name == "sim"
    backend.close()


def test_frame_fields_and_rate(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    assert cam.intrinsics == CAMERA_PRESETS["1080p"] and cam.rate_hz == 30.0
    assert cam.due(0.0)
    f0 = cam.capture(0.0, POSE)
    assert not cam.due(0.02) and cam.due(1 / 30)
    f1 = cam.capture(1 / 30, POSE)
    assert isinstance(f0, Frame) and isinstance(f0.scene, SimScene)
    assert (f0.width, f0.height, f0.image) == (1920, 1080, None)
    assert (f0.index, f1.index, f1.timestamp) == (0, 1, pytest.approx(1 / 30))
    # A 20 Hz loop asking which 30 Hz frames are due since the last capture.
    np.testing.assert_allclose(cam.due_times(0.1), [2 / 30, 3 / 30])
    np.testing.assert_allclose(SimCamera(cam.world).due_times(0.25), [7 / 30])
    assert len(cam.due_times(100.0)) == 30


def test_shoulder_width_in_pixels_matches_pinhole(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    frame = cam.capture(0.0, POSE)
    (det,) = SimPoseBackend(EXACT).detect(frame)
    kps = det.keypoints
    width_px = np.linalg.norm(kps[KP["left_shoulder"], :2] - kps[KP["right_shoulder"], :2])
    expected = cam.intrinsics.fx * (average_body.shoulder_width + 2 * GEAR) / 3.0
    assert width_px == pytest.approx(expected, rel=0.01)
    # Frontal view: the diver's left shoulder is on the image's right.
    assert kps[KP["left_shoulder"], 0] > kps[KP["right_shoulder"], 0]
    # Centred: the torso centre projects onto the principal point.
    torso = kps[[KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]], :2]
    np.testing.assert_allclose(torso.mean(0), [cam.intrinsics.cx, cam.intrinsics.cy], atol=15)
    assert det.track_id == "d1" and det.extras["truth"]["range_m"] == pytest.approx(3.0)


def test_noisy_keypoints_scatter_around_the_truth(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    backend = SimPoseBackend(seed=3)
    widths = []
    for k in range(120):
        dets = backend.detect(cam.capture(k / 30, POSE))
        if dets and dets[0].keypoints is not None:
            kps = dets[0].keypoints
            widths.append(np.linalg.norm(kps[KP["left_shoulder"], :2] - kps[KP["right_shoulder"], :2]))
    widths = np.array(widths)
    expected = cam.intrinsics.fx * (average_body.shoulder_width + 2 * GEAR) / 3.0
    assert len(widths) > 100
    assert np.nanmedian(widths) == pytest.approx(expected, rel=0.05)
    assert np.nanstd(widths) > 0.5                           # it is noisy


def test_turning_away_removes_the_diver(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    backend = SimPoseBackend()
    assert len(backend.detect(cam.capture(0.0, POSE))) == 1
    for yaw in (math.pi / 2, math.pi, -math.pi / 2):
        frame = cam.capture(0.1, (0.0, 0.0, DEPTH, yaw))
        assert backend.detect(frame) == []
    assert cam.capture(0.2, (0.0, 0.0, DEPTH, math.pi)).scene.labels == ()


def test_diver_at_the_image_edge_is_partial_then_gone(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    backend = SimPoseBackend(EXACT)
    half_fov = math.radians(cam.intrinsics.horizontal_fov_deg) / 2
    # Yawed right so the diver sits at the left edge: a partial detection, then none.
    edge = backend.detect(cam.capture(0.0, (0.0, 0.0, DEPTH, half_fov - 0.05)))
    assert len(edge) == 1 and edge[0].box[0] == 0.0
    assert backend.detect(cam.capture(0.0, (0.0, 0.0, DEPTH, half_fov + 0.3))) == []


def test_far_diver_gives_a_box_only_and_beyond_visibility_nothing(average_body):
    backend = SimPoseBackend(seed=1)
    near = backend.detect(SimCamera(ahead(average_body, 4.0)).capture(0.0, POSE))
    assert near[0].keypoints is not None
    far = backend.detect(SimCamera(ahead(average_body, 8.0)).capture(0.0, POSE))
    assert len(far) == 1 and far[0].keypoints is None
    x0, y0, x1, y1 = far[0].box
    assert 0 < x0 < x1 and 0 < y0 < y1
    assert backend.detect(SimCamera(ahead(average_body, 14.0)).capture(0.0, POSE)) == []
    # Too small for a pose even when close enough: a low-resolution camera.
    tiny = CAMERA_PRESETS["720p"]
    small = backend.detect(SimCamera(ahead(average_body, 5.5), tiny).capture(0.0, POSE))
    assert len(small) == 1 and small[0].keypoints is None


def test_diver_facing_matters(average_body):
    backend = SimPoseBackend(seed=2)

    def missing_sides(offset, frames=60):
        cam = SimCamera(ahead(average_body, 3.0, facing_offset=offset))
        left = right = poses = boxes = 0
        for k in range(frames):
            for det in backend.detect(cam.capture(k / 30, POSE)):
                if det.keypoints is None:
                    boxes += 1
                    continue
                poses += 1
                gone = ~np.isfinite(det.keypoints[:, 0])
                left += gone[[KP["left_shoulder"], KP["left_elbow"], KP["left_hip"]]].sum()
                right += gone[[KP["right_shoulder"], KP["right_elbow"], KP["right_hip"]]].sum()
        return left, right, poses, boxes

    frontal = missing_sides(0.0)
    assert frontal[2] >= 55 and frontal[0] + frontal[1] < 10
    # Turned 80° to its right (NED yaw is clockwise): its left side faces
    # the camera, its right side is hidden behind the body.
    turned = missing_sides(math.radians(80))
    assert turned[1] > 3 * max(turned[0], 1) and turned[1] > 40
    mirrored = missing_sides(math.radians(-80))
    assert mirrored[0] > 3 * max(mirrored[1], 1) and mirrored[0] > 40
    # From behind: a box only.
    behind = missing_sides(math.pi)
    assert behind[2] == 0 and behind[3] == 60


def test_sideways_pose_is_foreshortened_and_filtered(average_body):
    filtering = pytest.importorskip("perception.filtering")
    pose_filter = filtering.PoseFilter()
    kept = {}
    for name, offset in (("frontal", 0.0), ("side", math.radians(70))):
        cam = SimCamera(ahead(average_body, 3.0, facing_offset=offset, motion=DiverMotion()))
        backend = SimPoseBackend(seed=4)
        kps = [d.keypoints for k in range(90) for d in backend.detect(cam.capture(k / 30, POSE))
               if d.keypoints is not None]
        kept[name] = pose_filter.mask(np.array(kps)).mean() if kps else 0.0
    assert kept["frontal"] > 0.6
    assert kept["side"] < 0.5 * kept["frontal"]


def test_deterministic_with_a_seed(average_body):
    world = World.generate(seed=7)

    def run(seed):
        cam = SimCamera(world)
        backend = SimPoseBackend(seed=seed)
        out = []
        for k in range(90):
            frame = cam.capture(k / 30, (0.0, 0.0, DEPTH, 0.07 * k))
            for d in backend.detect(frame):
                out.append((k, d.track_id, d.box,
                            None if d.keypoints is None else np.nan_to_num(d.keypoints).tolist()))
        return out

    first = run(5)
    assert first and first == run(5)
    assert first != run(6)


def test_labels_hidden_on_request(average_body):
    frame = SimCamera(ahead(average_body, 3.0)).capture(0.0, POSE)
    (det,) = SimPoseBackend(reveal_labels=False).detect(frame)
    assert det.track_id is None and "truth" not in det.extras


def test_bad_inputs(average_body):
    cam = SimCamera(ahead(average_body, 3.0))
    with pytest.raises(InputError, match="vehicle_pose"):
        cam.capture(0.0, (0.0, 0.0, 1.0))
    with pytest.raises(InputError, match="sim"):
        SimPoseBackend().detect(Frame(timestamp=0.0, width=10, height=10,
                                      image=np.zeros((10, 10, 3), np.uint8)))
    with pytest.raises(InputError, match="rate_hz"):
        SimCamera(cam.world, rate_hz=0)
    with pytest.raises(InputError, match="mount"):
        CameraMount(position=(0.0, 0.0))


# ------------------------------------------------------------------- DRP

@pytest.mark.parametrize("distance,source", [(1.5, "pose"), (3.0, "pose"), (5.0, "pose"),
                                             (7.0, "bbox"), (10.0, "bbox")])
def test_drp_from_sim_output(average_body, distance, source):
    cam = SimCamera(ahead(average_body, distance, motion=DiverMotion()))
    backend = SimPoseBackend(seed=11)
    drp = cam.drp_estimator()
    for k in range(60):
        t = k / 30
        est = drp.update(backend.detect(cam.capture(t, POSE)), t)
    truth = est.detection.extras["truth"]               # the diver sways a little
    assert est.source == source
    assert est.distance == pytest.approx(truth["range_m"], rel=0.10)
    assert est.distance == pytest.approx(distance, rel=0.10)
    assert est.bearing == pytest.approx(truth["bearing"], abs=0.03)
    assert est.elevation == pytest.approx(truth["elevation"], abs=0.05)


@pytest.mark.parametrize("bearing", [-0.4, 0.4])
def test_drp_bearing_sign(average_body, bearing):
    cam = SimCamera(ahead(average_body, 4.0, bearing=bearing))
    backend, drp = SimPoseBackend(seed=1), cam.drp_estimator(smoothing=0.0)
    est = drp.update(backend.detect(cam.capture(0.0, POSE)), 0.0)
    assert np.sign(est.bearing) == np.sign(bearing)
    assert est.bearing == pytest.approx(bearing, abs=0.05)


def test_drp_with_pitched_camera(average_body):
    # Camera tilted up 15°: the diver (level with it) appears low in the image,
    # yet the DRP's vehicle-frame elevation stays ≈ 0.
    mount = CameraMount(pitch_rad=math.radians(15))
    cam = SimCamera(ahead(average_body, 3.0), mount=mount)
    (det,) = SimPoseBackend(seed=0).detect(cam.capture(0.0, POSE))
    assert (det.box[1] + det.box[3]) / 2 > cam.intrinsics.cy
    est = cam.drp_estimator(smoothing=0.0).update([det], 0.0)
    assert abs(est.elevation) < 0.03 and est.distance == pytest.approx(3.0, rel=0.1)


def test_drp_tracks_one_diver_of_three_while_vehicle_turns():
    world = World.generate(seed=3)
    cam = SimCamera(world)
    backend, drp = SimPoseBackend(seed=0), cam.drp_estimator()
    labels = []
    for k in range(int(2 * math.pi / 0.4 * 30)):           # one slow turn at 0.4 rad/s
        t, yaw = k / 30, 0.4 * k / 30
        est = drp.update(backend.detect(cam.capture(t, (0.0, 0.0, DEPTH, yaw))), t, vehicle_yaw=yaw)
        if est is not None and est.age == 0.0:
            labels.append(est.detection.track_id)
            truth = est.detection.extras["truth"]
            assert est.distance == pytest.approx(truth["range_m"], rel=0.25)
    assert set(labels) == set(world.labels)                  # each one found in turn
    # One track per diver in view: no flicker between divers (the first may
    # come round again at the end of the turn).
    assert sum(a != b for a, b in zip(labels, labels[1:])) <= len(world)


def test_adrs_of_sim_keypoints_are_stable_across_distances(average_body):
    features = pytest.importorskip("perception.features")
    filtering = pytest.importorskip("perception.filtering")
    pose_filter = filtering.PoseFilter()
    medians = {}
    for distance in (2.0, 3.5, 5.0):
        cam = SimCamera(ahead(average_body, distance, motion=DiverMotion()))
        backend = SimPoseBackend(seed=21)
        kps = np.array([d.keypoints for k in range(240)
                        for d in backend.detect(cam.capture(k / 30, POSE))
                        if d.keypoints is not None])
        kps = kps[pose_filter.mask(kps)]
        assert len(kps) > 100
        medians[distance] = np.median(features.adr(kps), axis=0)
    assert np.isfinite(medians[2.0]).all()
    for distance in (3.5, 5.0):
        rel = np.abs(medians[distance] / medians[2.0] - 1)
        assert np.median(rel) < 0.015 and rel.max() < 0.06
