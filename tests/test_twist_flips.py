"""Half-turn twist flips of captured feet, turned back in the database build, on real CMU takes:
01_12's left foot (flipped for 2,388 of its 4,109 frames; its right hand, turned far, has no bone
in the skeleton to twist about and is kept) and 05_05's feet; a take without flips is left as it
is."""

import numpy as np
import pytest

from conftest import embedded_takes
from mocap_core.build import read_take
from mocap_core.twist_flips import (FLIP_JUMP_DEG, bone_axes, repair_twist_flips, twist_deg)


@pytest.fixture(scope="module")
def playground():
    """01_12 as read (the playground take whose left foot flips), and repaired."""
    motion, _ = read_take(embedded_takes("01_12")[0])
    return motion, *repair_twist_flips(motion)


def test_the_flipped_left_foot_is_turned_back_without_a_jump_left(playground):
    motion, repaired, turned = playground
    foot = motion.skeleton.names.index("LeftFoot")
    axis = bone_axes(motion.skeleton)[foot]
    assert turned == {"LeftFoot": 2388}
    assert (np.abs(np.diff(twist_deg(motion.rotations[:, foot], axis))) > FLIP_JUMP_DEG).any()
    after = twist_deg(repaired.rotations[:, foot], axis)
    assert not (np.abs(np.diff(after)) > FLIP_JUMP_DEG).any()
    assert after.max() < 45.0  # deg: every frame near the rest pose's twist


def test_turning_back_moves_no_joint(playground):
    """The half turn is about the foot's bone, on which its child (the toe) sits: every joint
    stays where the capture put it."""
    motion, repaired, _ = playground
    before, _ = motion.forward_kinematics()
    after, _ = repaired.forward_kinematics()
    assert np.linalg.norm(after - before, axis=-1).max() * 100.0 < 1e-6  # cm


def test_joints_without_a_bone_and_takes_without_flips_are_kept(playground):
    motion, repaired, _ = playground
    hand = motion.skeleton.names.index("RightHand")
    np.testing.assert_array_equal(repaired.rotations[:, hand], motion.rotations[:, hand])
    walk, _ = read_take(embedded_takes("08_03")[0])
    same, turned = repair_twist_flips(walk)
    assert same is walk and turned == {}


def test_both_feet_of_a_dance_are_repaired_and_recorded_in_the_database(take_database):
    database = take_database("05_05")
    turned = database.metadata["takes"][0]["twist_flips_repaired"]
    assert turned["LeftFoot"] == 364 and turned["RightFoot"] > 500
