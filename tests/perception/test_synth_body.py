"""Joint-centre bodies from ANSUR II: geometry, body frame, posture sampling."""

import dataclasses

import numpy as np
import pytest

from perception.body import (ANSUR_COLUMNS, Body, JointCentreModel, PoseAngles, PostureParams,
                             load_ansur, pose_keypoints, sample_pose_angles, sample_subjects,
                             stack_bodies)
from perception.errors import InputError
from perception.keypoints import KP


@pytest.fixture(scope="module")
def table():
    return load_ansur()


@pytest.fixture(scope="module")
def all_rest(table):
    """Rest-pose keypoints of every ANSUR person, (6068, 17, 3)."""
    bodies = [Body.from_ansur(row) for row in table]
    angles = PoseAngles.zeros(len(bodies))
    return pose_keypoints(stack_bodies(bodies), angles)


def dist(p, a, b):
    return np.linalg.norm(p[..., KP[a], :] - p[..., KP[b], :], axis=-1)


def test_bundled_table_has_everyone_and_the_documented_columns(table):
    assert len(table) == 6068
    assert tuple(table.dtype.names) == ANSUR_COLUMNS
    assert (table["sex"] == "M").sum() == 4082 and (table["sex"] == "F").sum() == 1986
    # README means: men's stature 1756 mm, women's 1629 mm.
    assert table["stature"][table["sex"] == "M"].mean() == pytest.approx(1756, abs=3)
    assert table["stature"][table["sex"] == "F"].mean() == pytest.approx(1629, abs=3)


def test_joint_centre_widths_sit_inside_the_surface_breadths(table, all_rest):
    mm = 1e-3
    shoulder = dist(all_rest, "left_shoulder", "right_shoulder")
    hip = dist(all_rest, "left_hip", "right_hip")
    assert (shoulder < table["biacromialbreadth"] * mm).all()
    assert (shoulder < table["bideltoidbreadth"] * mm).all()
    assert np.median(shoulder / (table["biacromialbreadth"] * mm)) == pytest.approx(0.86, abs=0.01)
    ratio = hip / (table["hipbreadth"] * mm)
    assert (ratio >= 0.45).all() and (ratio <= 0.5).all()
    assert (hip < table["bicristalbreadth"] * mm).all()  # joint centres inside the iliac crests


def test_joint_centre_lengths_match_the_segment_measurements(table, all_rest):
    mm = 1e-3
    upper = dist(all_rest, "left_shoulder", "left_elbow")
    fore = dist(all_rest, "left_elbow", "left_wrist")
    thigh = dist(all_rest, "left_hip", "left_knee")
    assert np.allclose(upper / (table["acromionradialelength"] * mm), 0.90, atol=0.005)
    # Elbow axis 3 % of the upper arm below radiale, wrist 3 % of the forearm above stylion.
    arl, rsl = table["acromionradialelength"] * mm, table["radialestylionlength"] * mm
    assert np.allclose(fore, 0.97 * rsl - 0.03 * arl)
    expected_thigh = (table["trochanterionheight"] - table["lateralfemoralepicondyleheight"]) * mm
    assert np.allclose(thigh, expected_thigh)
    # Upper arm slightly longer than the forearm, for everyone.
    assert ((upper / fore > 1.0) & (upper / fore < 1.5)).all()
    # Modelled standing wrist height vs the measured one (stylion height).
    wrist_y = all_rest[:, KP["left_wrist"], 1]
    err = wrist_y - table["wristheight"] * mm
    assert abs(np.median(err)) < 0.03 and np.percentile(np.abs(err), 95) < 0.06
    # Knee joint centre between the tibial plateau and 6 cm above it (ANSUR
    # has a few odd records, hence 99 %).
    knee_y = all_rest[:, KP["left_knee"], 1]
    above = knee_y - table["tibialheight"] * mm
    assert ((above >= 0) & (above < 0.06)).mean() > 0.99


def test_rest_pose_is_upright_and_ordered_in_the_body_frame(all_rest):
    y = all_rest[..., 1]
    assert (y[:, KP["nose"]] > y[:, KP["left_shoulder"]]).all()
    assert (y[:, KP["left_shoulder"]] > y[:, KP["left_elbow"]]).all()
    assert (y[:, KP["left_elbow"]] > y[:, KP["left_wrist"]]).all()
    assert (y[:, KP["left_hip"]] > y[:, KP["left_knee"]]).all()
    assert (y[:, KP["left_knee"]] > y[:, KP["left_ankle"]]).all()
    assert (y[:, KP["left_ankle"]] > 0).all()  # above the ground
    # x toward the person's left; origin between the feet; face toward +z.
    x = all_rest[..., 0]
    for joint in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle", "eye", "ear"):
        assert (x[:, KP[f"left_{joint}"]] > x[:, KP[f"right_{joint}"]]).all()
    ankles = all_rest[:, [KP["left_ankle"], KP["right_ankle"]]]
    assert np.allclose(ankles[:, :, [0, 2]].mean(1), 0.0)
    assert (all_rest[:, KP["nose"], 2] > all_rest[:, KP["left_ear"], 2]).all()


def test_from_ansur_accepts_mappings_and_rejects_bad_values(table):
    row = {name: table[0][name] for name in table.dtype.names}
    assert Body.from_ansur(row) == Body.from_ansur(table[0])
    with pytest.raises(InputError, match="stature"):
        Body.from_ansur({**row, "stature": -5})
    with pytest.raises(InputError, match="hipbreadth"):
        Body.from_ansur({k: v for k, v in row.items() if k != "hipbreadth"})
    wider = Body.from_ansur(row, JointCentreModel(hip_width_fraction=0.5))
    assert wider.hip_width > Body.from_ansur(row).hip_width


def test_sample_subjects_by_sex_and_seed():
    a = sample_subjects(8, np.random.default_rng(3))
    b = sample_subjects(8, np.random.default_rng(3))
    assert (a["subject_id"] == b["subject_id"]).all() and len(set(a["subject_id"])) == 8
    assert (sample_subjects(20, np.random.default_rng(0), sex="female")["sex"] == "F").all()
    assert (sample_subjects(20, np.random.default_rng(0), sex="M")["sex"] == "M").all()
    with pytest.raises(InputError, match="sex"):
        sample_subjects(2, np.random.default_rng(0), sex="robot")
    with pytest.raises(InputError):
        sample_subjects(10_000, np.random.default_rng(0))


def test_sampled_poses_vary_naturally_but_keep_the_bones(table):
    body = Body.from_ansur(table[100])
    rng = np.random.default_rng(0)
    poses = body.sample_poses(2000, rng, PostureParams())
    assert poses.shape == (2000, 17, 3) and np.isfinite(poses).all()
    # Rigid segments keep their lengths whatever the posture.
    assert np.allclose(dist(poses, "left_shoulder", "left_elbow"), body.upper_arm)
    assert np.allclose(dist(poses, "right_elbow", "right_wrist"), body.forearm)
    assert np.allclose(dist(poses, "left_hip", "left_knee"), body.thigh)
    assert np.allclose(dist(poses, "left_knee", "left_ankle"), body.shank)
    # Feet on the ground: the lower ankle at its height.
    ankle_y = poses[:, [KP["left_ankle"], KP["right_ankle"]], 1].min(1)
    assert np.allclose(ankle_y, body.ankle_height)
    # Arms hang out by the sampled abduction (mean 10 deg): wrists outside the shoulders.
    spread = poses[:, KP["left_wrist"], 0] - poses[:, KP["left_shoulder"], 0]
    assert 0.03 < np.median(spread) < 0.15 and spread.std() > 0.01
    # Still upright and front-facing.
    assert (poses[:, KP["nose"], 1] > poses[:, KP["left_hip"], 1] + 0.5).all()
    assert (poses[:, KP["left_shoulder"], 0] > poses[:, KP["right_shoulder"], 0]).all()


def test_gear_widens_the_shoulder_keypoints_only(table):
    body = Body.from_ansur(table[7])
    plain = body.sample_poses(50, np.random.default_rng(1), gear=False)
    geared = body.sample_poses(50, np.random.default_rng(1), gear=True)
    widening = dist(geared, "left_shoulder", "right_shoulder") - dist(plain, "left_shoulder", "right_shoulder")
    assert np.allclose(widening, 2 * PostureParams().gear_shoulder_widening, atol=1e-3)
    assert np.allclose(geared[:, KP["left_hip"]], plain[:, KP["left_hip"]])


def test_roles_have_their_own_posture_and_unknown_roles_are_refused():
    assert PostureParams.for_role("diver").arm_abduction_mean > PostureParams.for_role("swimmer").arm_abduction_mean
    with pytest.raises(InputError, match="role"):
        PostureParams.for_role("pilot")


def test_habits_shift_the_posture_means():
    posture = PostureParams()
    base = sample_pose_angles(4000, np.random.default_rng(0), posture)
    shifted = sample_pose_angles(4000, np.random.default_rng(0), posture, {"arm_abduction": 10.0})
    diff = np.rad2deg(shifted.abduction_left - base.abduction_left).mean()
    assert diff == pytest.approx(10.0, abs=0.5)


def test_clean_poses_pass_the_paper_filter_for_nearly_everyone(table, all_rest):
    """Noise-free keypoints of all 6,068 people, seen frontally, pass the
    paper's rules with the default FilterParams (rest pose: all; natural
    posture: >= 99 %)."""
    filtering = pytest.importorskip("perception.filtering")
    from perception.camera import CAMERA_PRESETS, body_to_camera

    camera = CAMERA_PRESETS["1080p"]

    def keypoints(points):
        px = camera.project(body_to_camera(points, 4.0, 0.0, 1.0, target_height=1.0))
        return np.concatenate([px, np.ones(px.shape[:2] + (1,))], -1)

    assert filtering.PoseFilter().mask(keypoints(all_rest)).all()
    bodies = [Body.from_ansur(row) for row in table]
    rng = np.random.default_rng(0)
    for role in ("diver", "swimmer"):
        posture = PostureParams.for_role(role)
        angles = sample_pose_angles(len(bodies), rng, posture)
        poses = pose_keypoints(stack_bodies(bodies), angles, gear=np.full(len(bodies), role == "diver"),
                               posture=posture)
        assert filtering.PoseFilter().mask(keypoints(poses)).mean() >= 0.99


def test_pose_angles_zeros_is_the_rest_pose(table):
    body = Body.from_ansur(table[5])
    zero = dataclasses.replace(PoseAngles.zeros(1))
    assert np.allclose(pose_keypoints(stack_bodies([body]), zero)[0], body.rest_keypoints())
