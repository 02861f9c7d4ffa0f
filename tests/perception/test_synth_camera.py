"""Pinhole camera, presets and placing the camera in front of a body."""

import numpy as np
import pytest

from perception.body import Body, load_ansur
from perception.camera import CAMERA_PRESETS, PinholeCamera, aim_at, body_to_camera, camera_preset
from perception.errors import InputError
from perception.keypoints import KP


def test_a_point_at_known_depth_projects_to_the_expected_pixel():
    cam = PinholeCamera(640, 480, fx=500.0, fy=400.0, cx=320.0, cy=240.0)
    uv = cam.project(np.array([[0.2, -0.1, 2.0], [0.0, 0.0, 5.0]]))
    assert np.allclose(uv, [[320 + 500 * 0.1, 240 - 400 * 0.05], [320, 240]])


def test_image_scale_is_inverse_to_distance():
    cam = CAMERA_PRESETS["1080p"]
    segment = np.array([[-0.2, 0.0, 0.0], [0.2, 0.0, 0.0]])
    lengths = []
    for depth in (1.0, 2.0, 4.0, 8.0):
        uv = cam.project(segment + [0, 0, depth])
        lengths.append(np.linalg.norm(uv[1] - uv[0]))
    lengths = np.array(lengths)
    assert np.allclose(lengths * [1, 2, 4, 8], lengths[0])
    assert lengths[0] == pytest.approx(0.4 * cam.fx)


def test_points_behind_the_camera_are_nan_and_in_image_checks_bounds():
    cam = PinholeCamera(100, 50, 50.0, 50.0, 50.0, 25.0)
    uv = cam.project(np.array([[0, 0, -1.0], [0, 0, 0.0], [0, 0, 1.0], [10, 0, 1.0]]))
    assert np.isnan(uv[:2]).all()
    assert cam.in_image(uv).tolist() == [False, False, True, False]
    assert cam.in_image(np.array([[99.9, 49.9], [100.0, 10.0], [-0.1, 10.0]])).tolist() == [True, False, False]


def test_presets_are_the_papers_two_cameras():
    gopro, robot = CAMERA_PRESETS["720p"], CAMERA_PRESETS["1080p"]
    assert (gopro.width, gopro.height) == (1280, 720) and gopro.megapixels == pytest.approx(0.9, abs=0.05)
    assert (robot.width, robot.height) == (1920, 1080) and robot.megapixels == pytest.approx(2.0, abs=0.1)
    for cam in (gopro, robot):
        assert 60 < cam.horizontal_fov_deg < 110  # underwater, behind a flat port
        assert cam.horizontal_fov_deg > cam.vertical_fov_deg
    assert camera_preset("720p") is gopro
    with pytest.raises(InputError, match="camera"):
        camera_preset("4k")


def test_frontal_view_puts_the_persons_left_on_the_image_right():
    body = Body.from_ansur(load_ansur()[0])
    pts = body_to_camera(body.rest_keypoints(), distance=3.0, height=1.0, target_height=1.0)
    uv = CAMERA_PRESETS["720p"].project(pts)[0]
    assert uv[KP["left_shoulder"], 0] > uv[KP["right_shoulder"], 0]
    assert uv[KP["nose"], 1] < uv[KP["left_hip"], 1] < uv[KP["left_ankle"], 1]  # head up in the image
    assert np.allclose(pts[0, :, 2].mean(), 3.0, atol=0.1)  # depth ~ distance


def test_aiming_centres_the_target_whatever_the_placement():
    cam = CAMERA_PRESETS["1080p"]
    n = 50
    rng = np.random.default_rng(0)
    distance, lateral = rng.uniform(1, 6, n), rng.uniform(-2, 2, n)
    height, target = rng.uniform(0.3, 2.0, n), rng.uniform(0.5, 1.5, n)
    target_point = np.zeros((n, 1, 3))
    target_point[:, 0, 1] = target
    pts = body_to_camera(target_point, distance, lateral, height, target_height=target)
    assert np.allclose(cam.project(pts)[:, 0], [cam.cx, cam.cy], atol=1e-6)
    pitch, yaw = aim_at(distance, lateral, height, target)
    # A camera above its target pitches down; one to the person's left yaws right.
    assert ((pitch > 0) == (height > target)).all() and ((yaw > 0) == (lateral > 0)).all()


def test_camera_axes_are_a_rotation_and_roll_turns_the_image():
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(1, 10, 3))
    a = body_to_camera(pts, 3.0, 0.5, 1.2, pitch=0.1, yaw=0.2, roll=0.3)
    b = body_to_camera(pts, 3.0, 0.5, 1.2, pitch=0.1, yaw=0.2, roll=0.0)
    pairwise = lambda p: np.linalg.norm(p[0, :, None] - p[0, None], axis=-1)
    assert np.allclose(pairwise(a), pairwise(pts))  # rigid
    assert np.allclose(a[..., 2], b[..., 2]) and not np.allclose(a[..., 0], b[..., 0])
    theta = np.arctan2(a[0, :, 1], a[0, :, 0]) - np.arctan2(b[0, :, 1], b[0, :, 0])
    assert np.allclose(np.angle(np.exp(1j * theta)), -0.3)
