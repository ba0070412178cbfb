"""Retargeting onto real armatures (bpy): Blender's own pose evaluation turns the bones as the
model's joints turn, on rigs whose names, rest axes and rolls differ, and the root bone goes
where the model's root goes. (The math alone, and the bone maps: test_retarget.py.)"""

import numpy as np
import pytest

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import (empty_scene, import_addon, make_armature, random_unit_quaternions,
                           temp_dir, world_rotations)

addon = import_addon()
from lowcost_mocap.addon import rig  # noqa: E402
from lowcost_mocap.mocap_core import (BoneMap, BoneMapError, Retargeter, Skeleton,  # noqa: E402
                                      core_to_blender, quat)
from lowcost_mocap.mocap_core.retarget import Y_UP_TO_Z_UP  # noqa: E402

JOINTS = ["Hips", "LowerBack", "Spine", "LeftArm", "LeftForeArm", "RightUpLeg", "RightLeg"]


def small_skeleton():
    """A 7-joint CMU-named skeleton (Y up, metres)."""
    parents = [-1, 0, 1, 2, 3, 0, 5]
    offsets = [[0, 1, 0], [0, 0.1, 0], [0, 0.2, 0], [0.2, 0.2, 0], [0.3, 0, 0],
               [-0.1, -0.05, 0], [0, -0.45, 0]]
    return Skeleton(JOINTS, parents, offsets, end_sites={4: [0.25, 0, 0], 6: [0, -0.4, 0]})


def other_rig():
    """A rig with Rigify/.L-style names, an extra unmapped bone, odd rolls and axes, rotated."""
    bones = [
        ("pelvis", None, (0, 0, 1), (0, 0.2, 1.0), 0.7),
        ("spine_01", "pelvis", (0, 0, 1.1), (0.05, 0, 1.3), -1.1),
        ("chest_twist", "spine_01", (0, 0, 1.3), (0, -0.05, 1.45), 2.0),
        ("upper_arm.L", "chest_twist", (0.2, 0, 1.5), (0.5, 0.1, 1.4), 0.4),
        ("forearm.L", "upper_arm.L", (0.5, 0.1, 1.4), (0.7, 0.0, 1.1), -2.5),
        ("thigh_r", "pelvis", (-0.1, 0, 0.95), (-0.1, 0.1, 0.5), 1.3),
        ("shin_r", "thigh_r", (-0.1, 0.1, 0.5), (-0.12, 0.0, 0.1), 0.2),
    ]
    obj = make_armature("Other", bones)
    obj.rotation_mode = 'XYZ'
    obj.rotation_euler = (0.3, -0.2, 1.0)
    obj.pose.bones["chest_twist"].rotation_mode = 'XYZ'
    obj.pose.bones["chest_twist"].rotation_euler = (0.2, 0.4, -0.3)
    return obj


def expected_world_deltas(skeleton, joint_names, q, mapped_joints):
    """Source world deltas in Blender's frame: C W C^-1 (rest world orientations are identity)."""
    rotations = quat.identity((1, skeleton.n_joints))
    rotations[0, skeleton.subset_indices(joint_names)] = q.reshape(-1, 4)
    _, world = skeleton.forward_kinematics(np.zeros((1, 3)), rotations)
    c = Y_UP_TO_Z_UP
    w = world[0, skeleton.subset_indices(mapped_joints)]
    return quat.multiply(quat.multiply(c, w), quat.conjugate(c))


def test_retarget_matches_world_orientations_on_a_rig_with_other_axes():
    empty_scene()
    skeleton = small_skeleton()
    target = other_rig()
    bone_map = BoneMap.auto_fill(JOINTS, [b.name for b in target.data.bones])
    assert bone_map.mapping == {"Hips": "pelvis", "LeftArm": "upper_arm.L",
                                "LeftForeArm": "forearm.L", "RightUpLeg": "thigh_r",
                                "RightLeg": "shin_r"}
    bone_map.mapping["Spine"] = "spine_01"
    predicted = ["Hips", "Spine", "LeftArm", "LeftForeArm", "RightUpLeg", "RightLeg"]
    retargeter = Retargeter(skeleton, predicted, bone_map, rig.rig_rest(target))
    writer = rig.PoseWriter(target, retargeter.bone_names)
    rng = np.random.default_rng(3)
    mapped_joints = [next(j for j, b in bone_map.mapping.items() if b == name)
                     for name in retargeter.bone_names]
    for _ in range(3):
        q = random_unit_quaternions(rng, (len(predicted),)).reshape(-1)
        writer.write(target, retargeter.local_rotations(q)[0])
        posed, rest = world_rotations(target, retargeter.bone_names)
        deltas = quat.multiply(posed, quat.conjugate(rest))
        expected = expected_world_deltas(skeleton, predicted, q, mapped_joints)
        assert np.max(quat.angle_between(deltas, expected)) < 1e-4
    # the unmapped bone keeps the user's own rotation (Euler mode, untouched)
    assert target.pose.bones["chest_twist"].rotation_mode == 'XYZ'
    assert tuple(target.pose.bones["chest_twist"].rotation_euler) == pytest.approx((0.2, 0.4, -0.3))


def test_model_armature_follows_the_source_world_orientations():
    empty_scene()
    import bpy

    skeleton = small_skeleton()
    obj = rig.build_armature(skeleton, "Model", bpy.context.scene.collection)
    assert [b.name for b in obj.data.bones] == JOINTS
    head = np.array(obj.data.bones["LeftForeArm"].head_local)
    assert head == pytest.approx(core_to_blender([0.5, 1.5, 0.0]))
    retargeter = Retargeter(skeleton, JOINTS, BoneMap({j: j for j in JOINTS}),
                                rig.rig_rest(obj))
    q = random_unit_quaternions(np.random.default_rng(5), (len(JOINTS),)).reshape(-1)
    rig.PoseWriter(obj, retargeter.bone_names).write(obj, retargeter.local_rotations(q)[0])
    posed, rest = world_rotations(obj, JOINTS)
    deltas = quat.multiply(posed, quat.conjugate(rest))
    expected = expected_world_deltas(skeleton, JOINTS, q, JOINTS)
    assert np.max(quat.angle_between(deltas, expected)) < 1e-4


def test_retargeter_refuses_a_map_that_fits_nothing():
    empty_scene()
    target = other_rig()
    with pytest.raises(BoneMapError, match="maps no joint"):
        Retargeter(small_skeleton(), JOINTS, BoneMap({"Hips": "nope"}),
                       rig.rig_rest(target))


def test_the_root_bone_goes_where_the_models_root_goes_scaled_by_the_legs():
    import bpy

    empty_scene()
    from addon_support import cmu_rig, small_model_files
    from lowcost_mocap.mocap_core import load_model
    from lowcost_mocap.mocap_core import leg_length

    package = load_model(small_model_files()[0])
    target = cmu_rig("Big")
    target.scale = (2.0, 2.0, 2.0)  # object scale: armature units are the rig's own
    target.rotation_euler = (0.0, 0.0, 0.7)  # the take is not turned with it
    target.location = (1.0, -2.0, 0.5)
    bone_map = BoneMap.auto_fill(package.joint_names, [b.name for b in target.data.bones])
    retargeter = rig.retargeter_for(target, package, bone_map)
    assert retargeter.root_bone == "mixamorig:Hips"
    assert retargeter.scale == pytest.approx(1.0, rel=1e-6)  # the same skeleton's legs
    writer = rig.PoseWriter(target, retargeter.bone_names, retargeter.root_bone)
    root = np.array([[0.3, 0.9, -0.4]])  # core frame: 0.9 m up, 0.4 m back, 0.3 m across
    q = quat.identity((1, len(package.joint_names))).reshape(1, -1)
    writer.write(target, retargeter.local_rotations(q)[0], retargeter.root_locations(root)[0])
    bpy.context.view_layer.update()
    # the root's position is in Blender's world as the poses' turns are (the object's turn
    # does not turn the take), at the rig's own size in the world (twice the model's here)
    head = target.matrix_world @ target.pose.bones["mixamorig:Hips"].head
    expected = np.array(target.location) + 2.0 * core_to_blender(root[0])
    assert np.allclose(np.array(head), expected, atol=1e-5)
    assert leg_length(package.skeleton) > 0.5


def bpy_scene_collection():
    import bpy

    return bpy.context.scene.collection
