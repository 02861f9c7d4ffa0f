"""The simulated world: divers from ANSUR II, placement, natural motion."""

import math

import numpy as np
import pytest

from drivers.sim.world import Diver, DiverMotion, World, body_for_subject
from perception.body import Body, PostureParams, load_ansur, sample_subjects
from perception.errors import InputError
from perception.keypoints import KP

HFOV_1080P = math.radians(75.0)


def bearing_from(start, position):
    return math.atan2(position[1] - start[1], position[0] - start[0])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_default_world_three_divers_to_search_for():
    for seed in range(8):
        world = World.generate(seed=seed)
        assert world.labels == ("diver_1", "diver_2", "diver_3")
        pos = np.array([d.position for d in world.divers])
        horizontal = np.hypot(pos[:, 0], pos[:, 1])
        assert np.all((horizontal >= 3.0) & (horizontal <= 8.0))
        bearings = np.array([bearing_from((0, 0), p) for p in pos])
        gaps = np.abs([wrap(a - b) for i, a in enumerate(bearings) for b in bearings[i + 1:]])
        assert gaps.min() > math.radians(80)      # spread: never two in one 75° view
        in_view = np.abs([wrap(b) for b in bearings]) < HFOV_1080P / 2
        assert in_view.sum() <= 1                  # so the vehicle must search
        for d in world.divers:                    # each faces the vehicle's start
            towards_start = bearing_from(d.position, (0, 0))
            assert abs(wrap(d.heading - towards_start)) <= math.radians(15) + 1e-9
            assert 2.0 <= d.depth <= 3.0


def test_seeded_and_repeatable():
    a, b, c = World.generate(seed=5), World.generate(seed=5), World.generate(seed=6)
    assert [d.subject_id for d in a.divers] == [d.subject_id for d in b.divers]
    np.testing.assert_array_equal(a.state(3.3).points, b.state(3.3).points)
    assert [d.subject_id for d in a.divers] != [d.subject_id for d in c.divers]


def test_state_is_a_pure_function_of_time():
    world = World.generate(seed=2)
    first = world.state(7.25).points.copy()
    for t in (100.0, 0.0, -3.0, 7.3):
        world.state(t)
    fresh = World.generate(seed=2)
    np.testing.assert_array_equal(world.state(7.25).points, first)
    np.testing.assert_array_equal(fresh.state(7.25).points, first)


def test_explicit_subjects_and_labels():
    table = load_ansur()
    ids = [int(table["subject_id"][10]), int(table["subject_id"][5000])]
    body = Body.from_ansur(table[42])
    world = World.generate(subjects=ids + [body], labels=["alice", "bob", "carol"], seed=1)
    assert world.labels == ("alice", "bob", "carol")
    assert world.diver("alice").body == Body.from_ansur(table[10])
    assert world.diver("bob").subject_id == ids[1]
    assert world.diver("carol").body is body
    assert body_for_subject(ids[0]) == Body.from_ansur(table[10])


def test_subjects_of_a_synthetic_training_set_are_usable():
    # A training set draws its people with perception.body.sample_subjects;
    # the same rows (or their ids) make the world's divers.
    rows = sample_subjects(4, np.random.default_rng(11))
    world = World.generate(subjects=[int(r["subject_id"]) for r in rows], seed=0)
    assert len(world) == 4
    assert [d.body for d in world.divers] == [Body.from_ansur(r) for r in rows]


def test_divers_of_a_synthetic_training_set():
    synth = pytest.importorskip("perception.synth")
    chosen = [s for s in synth.choose_subjects(synth.SynthConfig(seed=3)) if s.role == "diver"]
    world = World.generate(subjects=chosen, seed=0)
    assert world.labels == tuple(s.label for s in chosen)
    assert [d.body for d in world.divers] == [s.body for s in chosen]


@pytest.mark.parametrize("kwargs,field", [
    (dict(subjects=[123]), "subject 123"),
    (dict(subjects=["nobody"]), "subjects"),
    (dict(subjects=None, n_divers=2, labels=["a"]), "labels"),
    (dict(distance_range=(5.0, 2.0)), "distance_range"),
    (dict(vehicle_start=(0, 0, 0)), "vehicle_start"),
    (dict(depth=0.5), "depth"),
])
def test_bad_world_input(kwargs, field):
    with pytest.raises(InputError, match=field):
        World.generate(**kwargs)


def test_duplicate_labels_rejected():
    body = body_for_subject(int(load_ansur()["subject_id"][0]))
    with pytest.raises(InputError, match="unique"):
        World([Diver("x", body, (3, 0, 2), 0.0), Diver("x", body, (0, 3, 2), 0.0)])


def test_bodies_keep_their_measurements_while_moving():
    world = World.generate(seed=4)
    ls, rs, le, lh, lk = (KP[k] for k in ("left_shoulder", "right_shoulder", "left_elbow",
                                          "left_hip", "left_knee"))
    gear = PostureParams.for_role("diver").gear_shoulder_widening
    for t in np.linspace(0.0, 20.0, 41):
        kps = world.state(t).keypoints
        for i, d in enumerate(world.divers):
            b = d.body
            upper_arm = np.linalg.norm(kps[i, ls] - kps[i, le])
            thigh = np.linalg.norm(kps[i, lh] - kps[i, lk])
            shoulders = np.linalg.norm(kps[i, ls] - kps[i, rs])
            assert upper_arm == pytest.approx(b.upper_arm, rel=0.01)
            assert thigh == pytest.approx(b.thigh, rel=0.01)
            assert shoulders == pytest.approx(b.shoulder_width + 2 * gear, rel=0.01)


def test_upright_facing_heading_with_left_on_the_left():
    body = body_for_subject(int(load_ansur()["subject_id"][3]))
    world = World([Diver("d", body, (5.0, 0.0, 3.0), heading=0.0)], motion=DiverMotion.still())
    state = world.state(0.0)
    kps = state.keypoints[0]
    # NED: up is -z. Head above shoulders above hips above ankles.
    assert kps[KP["nose"], 2] < kps[KP["left_shoulder"], 2] < kps[KP["left_hip"], 2] \
        < kps[KP["left_ankle"], 2]
    # Facing north: the diver's left is west (negative east), nose ahead (north).
    assert kps[KP["left_shoulder"], 1] < kps[KP["right_shoulder"], 1]
    assert kps[KP["nose"], 0] > kps[KP["left_ear"], 0]
    # The torso centre is the diver's position.
    torso = kps[[KP["left_shoulder"], KP["right_shoulder"], KP["left_hip"], KP["right_hip"]]]
    np.testing.assert_allclose(torso.mean(0), (5.0, 0.0, 3.0), atol=0.05)
    # Head top about one stature above the soles (posture bends it a little).
    head_top, left_sole = state.extent[0, 0], state.extent[0, 1]
    assert left_sole[2] - head_top[2] == pytest.approx(body.stature, rel=0.02)


def test_natural_motion_is_small_and_alive():
    world = World.generate(seed=9)
    motion = world.motion
    times = np.linspace(0.0, 60.0, 301)
    rest = np.array([d.position for d in world.divers])
    positions = np.array([world.centres(t)[0] for t in times])
    headings = np.array([world.centres(t)[1] for t in times])
    sway = np.abs(positions - rest[None])
    assert sway[..., :2].max() <= motion.sway_amplitude_m + 1e-9
    assert sway[..., 2].max() <= motion.bob_amplitude_m + 1e-9
    assert sway[..., :2].max() > 0.5 * motion.sway_amplitude_m   # it does move
    wander = np.abs(headings - np.array([d.heading for d in world.divers])[None])
    assert wander.max() <= motion.heading_wander_rad + 1e-9
    # Arms move: the wrist relative to the shoulder changes over time.
    kps = np.array([world.state(t).keypoints[0] for t in times[:50]])
    wrist = kps[:, KP["left_wrist"]] - kps[:, KP["left_shoulder"]]
    assert wrist.std(axis=0).max() > 0.01
    # ...smoothly: consecutive 0.2 s apart differ far less than the range.
    step = np.linalg.norm(np.diff(wrist, axis=0), axis=1)
    assert step.max() < 0.5 * np.ptp(wrist, axis=0).max() + 0.02


def test_state_subset_matches_full():
    world = World.generate(seed=1)
    full, sub = world.state(4.0), world.state(4.0, [2, 0])
    assert sub.labels == ("diver_3", "diver_1")
    np.testing.assert_allclose(sub.points, full.points[[2, 0]])
    assert len(World([]).state(1.0).labels) == 0
