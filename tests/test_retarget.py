"""Retargeting without Blender: bone maps, world-orientation retargeting onto a rig of other
axes and rolls (checked against an independent forward chain of the rig), root locations scaled
by leg length, and keys resampled to whole scene frames."""

import numpy as np
import pytest

from mocap_core import (BoneMap, BoneMapError, RigRest, Retargeter, Skeleton, armature_bones,
                        core_to_blender, resample_keys)
from mocap_core import quat
from mocap_core import leg_length
from mocap_core.retarget import Y_UP_TO_Z_UP

JOINTS = ["Hips", "LowerBack", "Spine", "LeftArm", "LeftForeArm", "LeftUpLeg", "LeftLeg",
          "LeftFoot"]


def small_skeleton():
    """An 8-joint CMU-named skeleton (Y up, metres): leg 0.45 + 0.40 m."""
    parents = [-1, 0, 1, 2, 3, 0, 5, 6]
    offsets = [[0, 1, 0], [0, 0.1, 0], [0, 0.2, 0], [0.2, 0.2, 0], [0.3, 0, 0],
               [0.1, -0.05, 0], [0, -0.45, 0], [0, -0.40, 0]]
    return Skeleton(JOINTS, parents, offsets, end_sites={4: [0.25, 0, 0], 7: [0, 0, 0.1]})


def random_rotations(rng, shape, max_angle=1.2):
    axes = rng.normal(size=tuple(shape) + (3,))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    return quat.about_axis(axes, rng.uniform(0.0, max_angle, size=tuple(shape)))


def other_rig(rng):
    """A rig with its own names, an unmapped bone in the chain (with a rotation of its own),
    random rest orientations (other bone axes and rolls) and a turned object."""
    names = ["pelvis", "spine_01", "chest_twist", "upper_arm.L", "forearm.L", "thigh.L",
             "shin.L", "foot.L"]
    parents = [-1, 0, 1, 2, 3, 0, 5, 6]
    rest = random_rotations(rng, (len(names),), max_angle=3.0)
    basis = quat.identity((len(names),))
    basis[2] = quat.about_axis(np.array([0.0, 0.0, 1.0]), 0.4)  # the user's own twist
    heads = rng.normal(size=(len(names), 3))
    lengths = np.array([0.2, 0.2, 0.15, 0.3, 0.25, 0.9, 0.8, 0.2])
    turn = quat.about_axis(np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9]), 1.0)
    return RigRest(names, parents, rest, basis, turn, heads, lengths)


def rig_posed(rig, retargeter, local):
    """The rig's posed armature-space orientations ``(F, B, 4)`` chained from its rest and the
    local rotations ``local (F, M, 4)`` of the retargeter's bones (the others at their basis):
    ``P_b = P_parent (R_parent^-1 R_b) L_b``, as Blender's pose evaluation does."""
    frames = local.shape[0]
    locals_ = np.repeat(rig.basis[None], frames, axis=0)
    locals_[:, retargeter.bone_indices] = local
    posed = np.empty_like(locals_)
    for b, parent in enumerate(rig.parents):
        if parent < 0:
            posed[:, b] = quat.multiply(rig.rest[b], locals_[:, b])
        else:
            rel = quat.multiply(quat.conjugate(rig.rest[parent]), rig.rest[b])
            posed[:, b] = quat.multiply(quat.multiply(posed[:, parent], rel), locals_[:, b])
    return posed


def test_auto_fill_cmu_mixamo_rigify():
    joints = ["Hips", "LowerBack", "Spine", "Spine1", "Neck", "Head", "LeftArm", "LeftForeArm",
              "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"]
    assert BoneMap.auto_fill(joints, joints).mapping == {j: j for j in joints}
    mixamo = [f"mixamorig:{j}" for j in ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head",
                                         "LeftArm", "LeftForeArm", "RightUpLeg", "RightLeg",
                                         "RightFoot", "RightToeBase"]]
    mapping = BoneMap.auto_fill(joints, mixamo).mapping
    assert mapping["LeftForeArm"] == "mixamorig:LeftForeArm"
    assert mapping["Spine1"] == "mixamorig:Spine1" and "LowerBack" not in mapping
    rigify = ["root", "ORG-spine", "DEF-spine", "DEF-spine.001", "DEF-spine.002", "DEF-spine.003",
              "DEF-spine.004", "DEF-spine.006", "DEF-upper_arm.L", "DEF-upper_arm.L.001",
              "DEF-forearm.L", "DEF-thigh.R", "DEF-shin.R", "DEF-foot.R", "DEF-toe.R"]
    mapping = BoneMap.auto_fill(joints, rigify).mapping
    assert mapping == {"Hips": "DEF-spine", "LowerBack": "DEF-spine.001", "Spine": "DEF-spine.002",
                       "Spine1": "DEF-spine.003", "Neck": "DEF-spine.004", "Head": "DEF-spine.006",
                       "LeftArm": "DEF-upper_arm.L", "LeftForeArm": "DEF-forearm.L",
                       "RightUpLeg": "DEF-thigh.R", "RightLeg": "DEF-shin.R",
                       "RightFoot": "DEF-foot.R", "RightToeBase": "DEF-toe.R"}


def test_bone_map_json_round_trip_and_errors(tmp_path):
    path = tmp_path / "map.json"
    original = BoneMap({"Hips": "pelvis", "LeftArm": "upper_arm.L"})
    original.save(path)
    assert BoneMap.load(path).mapping == original.mapping
    path.write_text('{"format": "mocap-bone-map", "version": 1, "bones": {"Hips": 3}}')
    with pytest.raises(BoneMapError, match=r"map\.json.*'bones'"):
        BoneMap.load(path)
    path.write_text('{"format": "something else"}')
    with pytest.raises(BoneMapError, match="not a bone map"):
        BoneMap.load(path)
    with pytest.raises(BoneMapError, match="'pelvis' is driven by more than one joint"):
        BoneMap({"Hips": "pelvis", "LowerBack": "pelvis"})


def expected_world_deltas(skeleton, joint_names, q, mapped_joints):
    """Source world deltas in Blender's frame: C W C^-1 (rest world orientations are identity)."""
    rotations = quat.identity((q.shape[0], skeleton.n_joints))
    rotations[:, skeleton.subset_indices(joint_names)] = q.reshape(q.shape[0], -1, 4)
    _, world = skeleton.forward_kinematics(np.zeros((q.shape[0], 3)), rotations)
    w = world[:, skeleton.subset_indices(mapped_joints)]
    return quat.multiply(quat.multiply(Y_UP_TO_Z_UP, w), quat.conjugate(Y_UP_TO_Z_UP))


def test_retargeted_bones_turn_in_the_world_as_the_model_joints_do():
    rng = np.random.default_rng(3)
    skeleton, rig = small_skeleton(), other_rig(rng)
    bone_map = BoneMap({"Hips": "pelvis", "Spine": "spine_01", "LeftArm": "upper_arm.L",
                        "LeftForeArm": "forearm.L", "LeftUpLeg": "thigh.L", "LeftLeg": "shin.L"})
    predicted = ["Hips", "Spine", "LeftArm", "LeftForeArm", "LeftUpLeg", "LeftLeg"]
    retargeter = Retargeter(skeleton, predicted, bone_map, rig)
    q = random_rotations(rng, (5, len(predicted))).reshape(5, -1)
    posed = rig_posed(rig, retargeter, retargeter.local_rotations(q))
    world = quat.multiply(rig.object_rotation, posed[:, retargeter.bone_indices])
    rest_world = quat.multiply(rig.object_rotation, rig.rest[retargeter.bone_indices])
    deltas = quat.multiply(world, quat.conjugate(rest_world))
    inverse = {bone: joint for joint, bone in bone_map.mapping.items()}
    mapped = [inverse[name] for name in retargeter.bone_names]
    expected = expected_world_deltas(skeleton, predicted, q, mapped)
    assert np.degrees(np.max(quat.angle_between(deltas, expected))) < 1e-6
    assert retargeter.bone_names[0] == "pelvis" and "chest_twist" not in retargeter.bone_names


def test_world_orientations_equal_the_core_forward_kinematics():
    rng = np.random.default_rng(2)
    skeleton = small_skeleton()
    names = skeleton.names
    heads, _ = armature_bones(skeleton)
    rig = RigRest(names, skeleton.parents, quat.identity((len(names),)),
                  quat.identity((len(names),)), quat.identity(), heads)
    mapped = ["LeftForeArm", "LeftLeg", "Spine"]
    joints = ["Hips", "LowerBack", "Spine", "LeftArm", "LeftForeArm", "LeftUpLeg", "LeftLeg"]
    retargeter = Retargeter(skeleton, joints, BoneMap.identity(mapped), rig)
    q = random_rotations(rng, (4, len(joints))).reshape(4, -1)
    rotations = quat.identity((4, skeleton.n_joints))
    rotations[:, skeleton.subset_indices(joints)] = q.reshape(4, -1, 4)
    _, world = skeleton.forward_kinematics(np.zeros((4, 3)), rotations)
    order = [mapped.index(name) for name in retargeter.bone_names]
    expected = world[:, skeleton.subset_indices(mapped)][:, order]
    assert np.allclose(retargeter.world_orientations(q), expected, atol=1e-12)


def test_a_map_that_fits_nothing_is_refused():
    with pytest.raises(BoneMapError, match="maps no joint"):
        Retargeter(small_skeleton(), JOINTS, BoneMap({"Hips": "nope"}),
                   other_rig(np.random.default_rng(0)))


def test_the_root_moves_the_rig_by_its_own_leg_length():
    rng = np.random.default_rng(5)
    skeleton, rig = small_skeleton(), other_rig(rng)
    assert leg_length(skeleton) == pytest.approx(0.85)
    bone_map = BoneMap({"Hips": "pelvis", "LeftUpLeg": "thigh.L", "LeftLeg": "shin.L"})
    retargeter = Retargeter(skeleton, JOINTS, bone_map, rig)
    assert retargeter.root_bone == "pelvis"
    assert retargeter.scale == pytest.approx((0.9 + 0.8) / 0.85)  # the rig's thigh + shin
    positions = rng.normal(size=(6, 3))
    locations = retargeter.root_locations(positions)
    # the posed head in armature space (its parents at rest): rest head + B location ...
    root = rig.index("pelvis")
    heads = rig.heads[root] + quat.rotate(rig.rest[root], locations)
    # ... in the world (the object's turn) is the model's position, Y-up to Z-up, scaled
    world = quat.rotate(rig.object_rotation, heads)
    assert np.allclose(world, retargeter.scale * core_to_blender(positions), atol=1e-12)
    # with the foot mapped too, the leg is measured between the heads, as the skeleton's is
    bone_map.mapping["LeftFoot"] = "foot.L"
    heads = rig.heads[[rig.index(name) for name in ("thigh.L", "shin.L", "foot.L")]]
    measured = np.linalg.norm(np.diff(heads, axis=0), axis=1).sum()
    assert Retargeter(skeleton, JOINTS, bone_map, rig).scale == pytest.approx(measured / 0.85)


def test_without_the_root_joint_mapped_nothing_moves_and_an_unknown_leg_scales_by_one():
    rig = other_rig(np.random.default_rng(1))
    retargeter = Retargeter(small_skeleton(), JOINTS, BoneMap({"LeftArm": "upper_arm.L"}), rig)
    assert retargeter.root_bone is None and retargeter.scale == 1.0
    assert retargeter.root_locations(np.zeros((2, 3))) is None


def test_armature_bones_sit_on_the_rest_joints_in_blenders_frame():
    skeleton = small_skeleton()
    heads, tails = armature_bones(skeleton, rest_root_position=[0.0, 0.9, 0.0])
    assert heads[skeleton.index("LeftForeArm")] == pytest.approx(core_to_blender([0.5, 1.4, 0]))
    assert heads[0] == pytest.approx([0.0, 0.0, 0.9])
    assert np.all(np.linalg.norm(tails - heads, axis=1) >= 0.01 - 1e-12)
    # a bone points at its child: the upper arm's tail is the forearm's head
    assert tails[skeleton.index("LeftArm")] == pytest.approx(heads[skeleton.index("LeftForeArm")])


def test_keys_land_on_every_whole_scene_frame_of_the_take():
    rng = np.random.default_rng(7)
    times = 2.0 + np.arange(121) / 60.0  # 2 s of 60 Hz frames
    rotations = quat.make_continuous(random_rotations(rng, (121, 3), max_angle=0.3))
    locations = rng.normal(size=(121, 3))
    keys = resample_keys(times, rotations, fps=24.0, start_frame=10, locations=locations)
    assert keys.frames.dtype == np.int64 and np.array_equal(keys.frames, 10 + np.arange(49))
    # frame 10 + k is at 2 + k / 24 s: every 2nd frame falls on a 60 Hz sample (k = 2m: 5m)
    assert np.allclose(keys.rotations[::2], rotations[::5], atol=1e-12)
    assert np.allclose(keys.locations[::2], locations[::5], atol=1e-12)
    # frame 11 is 2.5 samples in: halfway between samples 2 and 3
    halfway = quat.slerp(rotations[2], rotations[3], 0.5)
    assert np.degrees(quat.angle_between(keys.rotations[1], halfway)).max() < 1e-6
    assert np.allclose(keys.locations[1], 0.5 * (locations[2] + locations[3]))
    assert np.allclose(quat.norms(keys.rotations), 1.0)


def test_keys_at_the_takes_rate_are_its_samples_and_bad_takes_are_refused():
    rotations = quat.identity((5, 1))
    keys = resample_keys(np.arange(5) / 60.0, rotations, fps=60.0, start_frame=1)
    assert np.array_equal(keys.frames, [1, 2, 3, 4, 5]) and keys.locations is None
    with pytest.raises(ValueError, match="no frames"):
        resample_keys([], np.zeros((0, 1, 4)), 24.0, 1)
    with pytest.raises(ValueError, match="increase"):
        resample_keys([0.0, 0.0], quat.identity((2, 1)), 24.0, 1)
    single = resample_keys([3.0], quat.identity((1, 2)), 24.0, 5)
    assert np.array_equal(single.frames, [5]) and single.rotations.shape == (1, 2, 4)
