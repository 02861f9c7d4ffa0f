"""Divers who turn to face the vehicle (DiverMotion.face_vehicle)."""

import math

import numpy as np
import pytest

from drivers.sim.world import Diver, DiverMotion, World, body_for_subject
from perception.errors import InputError


def facing_world(**options) -> World:
    motion = DiverMotion.still(face_vehicle=True, turn_rate_rad=math.radians(20.0),
                               attention_range_m=8.0, **options)
    return World([Diver("a", body_for_subject(10385), (0.0, 0.0, 2.5), 0.0),
                  Diver("b", body_for_subject(28180), (30.0, 0.0, 2.5), 0.0)],
                 seed=0, motion=motion)


def test_divers_turn_to_face_the_vehicle_when_it_comes_near():
    world = facing_world()
    world.tell_vehicle(0.0, (0.0, 5.0, 2.5, 0.0))  # due east of a, far from b
    assert world.centres(0.5)[1][0] == pytest.approx(math.radians(10.0))  # 20 °/s for 0.5 s
    headings = world.centres(10.0)[1]
    assert headings[0] == pytest.approx(math.pi / 2)  # now facing the vehicle
    assert headings[1] == pytest.approx(0.0)          # b: the vehicle is too far
    assert world.state(10.0).heading == pytest.approx(headings)


def test_facing_is_a_pure_function_of_time_and_the_positions_told():
    told = [(0.0, (0.0, 5.0)), (2.0, (5.0, 0.0)), (3.0, (-5.0, 0.0)), (6.0, (0.0, -4.0))]
    dense, sparse = facing_world(), facing_world()
    for t, where in told:
        dense.tell_vehicle(t, where)
        sparse.tell_vehicle(t, where)
    times = np.arange(0.0, 9.0, 0.25)
    forward = np.array([dense.centres(t)[1] for t in times])
    # Another order and other times asked for do not change the answers.
    backward = np.array([sparse.centres(t)[1] for t in times[::-1]])[::-1]
    np.testing.assert_allclose(backward, forward)
    assert sparse.centres(2.0)[1] == pytest.approx(dense.centres(2.0)[1])
    # Continuous at the times told; turning at no more than the turn rate.
    steps = np.abs(np.diff(forward[:, 0]))
    assert steps.max() <= math.radians(20.0) * 0.25 + 1e-9


def test_before_the_vehicle_is_told_and_with_facing_off_divers_keep_their_heading():
    world = facing_world()
    assert world.centres(4.0)[1] == pytest.approx([0.0, 0.0])
    world.tell_vehicle(5.0, (0.0, 5.0))
    assert world.centres(4.0)[1] == pytest.approx([0.0, 0.0])  # before the first time told
    plain = World(world.divers, seed=0, motion=DiverMotion.still())
    plain.tell_vehicle(0.0, (0.0, 5.0))
    assert plain.centres(10.0)[1] == pytest.approx([0.0, 0.0])


def test_told_times_must_not_go_back_and_positions_must_be_finite():
    world = facing_world()
    world.tell_vehicle(1.0, (0.0, 5.0))
    world.tell_vehicle(1.0, (0.0, -5.0))  # the same time: replaces the position
    assert world.centres(1.5)[1][0] == pytest.approx(-math.radians(10.0))
    with pytest.raises(InputError, match="tell_vehicle t"):
        world.tell_vehicle(0.5, (0.0, 5.0))
    with pytest.raises(InputError, match="tell_vehicle position"):
        world.tell_vehicle(2.0, (math.nan, 5.0))
    with pytest.raises(InputError, match="turn_rate_rad"):
        DiverMotion(face_vehicle=True, turn_rate_rad=0.0)
