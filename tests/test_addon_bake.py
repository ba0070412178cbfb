"""The Bake operator through the registered add-on: the take synthesized in a child process while
the modal operator watches, keys on whole scene frames (resampled, or the scene set to the
take's rate), the frame range and the active action set, Esc cancelling with nothing keyed; the
Source panel's simulated take baked; the rig operators.
"""

import time
import types
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import cmu_rig, empty_scene, import_addon, small_model_files, temp_dir

addon = import_addon()
from lowcost_mocap.addon import keying, rig, runtime  # noqa: E402
from lowcost_mocap.addon.operators import bake as bake_operators  # noqa: E402
from lowcost_mocap.mocap_core import (BoneMap, load_model, quat, read_sensor_csv,  # noqa: E402
                                      read_take, simulate_readings, synthesize_take)

BAKE = bake_operators.LOWCOST_MOCAP_OT_bake
TIMER = SimpleNamespace(type='TIMER')


@pytest.fixture
def registered():
    empty_scene()
    addon.register()
    yield bpy.context.scene.lowcost_mocap
    runtime.state.cancel_bake()
    addon.unregister()


@pytest.fixture
def baking(registered):
    """The add-on with the small ``match`` model (a matcher: its root moves), a Mixamo-named
    rig and the small take to bake."""
    model_path, csv_path, _ = small_model_files("match")
    registered.model.filepath = str(model_path)
    obj = cmu_rig("Hero")
    registered.rig.armature = obj
    registered.bake.input = 'FILE'
    registered.bake.sensor_file = str(csv_path)
    registered.bake.action_name = "Baked"
    return SimpleNamespace(settings=registered, obj=obj, package=load_model(model_path),
                           csv_path=csv_path)


def stand_in():
    """What ``self`` of the running Bake operator holds (modal() is never called in background
    mode, so the tests call it), its methods bound to it."""
    operator = SimpleNamespace(_run=runtime.state.bake, _timer=None, _started=time.monotonic(),
                               _note="", reports=[])
    operator.report = lambda kind, text: operator.reports.append((kind, text))
    for name in ("cancel", "_finish", "_end"):
        setattr(operator, name, types.MethodType(getattr(BAKE, name), operator))
    return operator


def run_bake(timeout=600.0):
    """Start Bake and drive its modal with TIMER events until it ends -> (result, operator)."""
    assert bpy.ops.lowcost_mocap.bake() == {'RUNNING_MODAL'}
    operator = stand_in()
    deadline = time.monotonic() + timeout
    while (result := BAKE.modal(operator, bpy.context, TIMER)) == {'PASS_THROUGH'}:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    return result, operator


def expected_keys(package, obj, bone_map, frames, causal=True, in_place=False):
    """``(retargeter, rotations (n, B, 4), root locations (n, 3), root positions (n, 3) m)`` of
    the take's frames as the core solves them (``synthesize_take``), one per sensor frame."""
    retargeter = rig.retargeter_for(obj, package, bone_map)
    track = synthesize_take(package, frames, causal=causal, in_place=in_place)
    return (retargeter, quat.make_continuous(retargeter.local_rotations(track.poses)),
            retargeter.root_locations(track.root_positions), track.root_positions)


def covered_frames(recording, scene_fps=24.0):
    """Whole scene frames the take covers."""
    return int(np.floor((recording.times[-1] - recording.times[0]) * scene_fps + 1e-3)) + 1


def test_bake_keys_whole_scene_frames_sets_the_range_and_the_active_action(baking):
    scene = bpy.context.scene
    scene.frame_start = 5
    baking.settings.rig.bone_map["LeftLeg"].bone = ""  # the user unmapped one joint
    baking.settings.bake.as_live = True  # compared with the live step loop below
    result, operator = run_bake()
    assert result == {'FINISHED'} and runtime.state.bake is None
    job = operator._run.synthesis.spec
    assert job.causal and not job.in_place
    action = bpy.data.actions["Baked"]
    assert baking.obj.animation_data.action == action  # the armature's active action
    assert action[keying.TAKE_PROPERTY]
    recording = read_sensor_csv(baking.csv_path, layout=baking.package.layout)
    bone_map = BoneMap({i.name: i.bone for i in baking.settings.rig.bone_map})
    retargeter, expected, roots, _ = expected_keys(baking.package, baking.obj, bone_map,
                                                   recording.frames)
    keyed = {fc.data_path for fc in keying.action_fcurves(action)}
    root = {keying.bone_path(retargeter.root_bone, "location")}
    assert keyed == {keying.rotation_path(name) for name in retargeter.bone_names} | root
    frames, locations = keying.read_keys(action, retargeter.root_bone, "location", 3)
    assert len(frames) == covered_frames(recording)
    assert np.allclose(locations[::2], roots[::5], atol=1e-5)  # the root as Live solves it
    n, covered = len(recording.frames), covered_frames(recording)
    for b, name in enumerate(retargeter.bone_names):
        frames, values = keying.read_rotation_keys(action, name)
        assert np.array_equal(frames, 5 + np.arange(covered))  # every whole frame of 24 fps
        # every 2nd scene frame is on a 60 Hz sample (2 / 24 s = 5 / 60 s): that sample
        assert np.all(np.abs(np.sum(values[::2] * expected[::5, b], axis=-1)) > 1 - 1e-5)
    assert (scene.frame_start, scene.frame_end) == (5, 5 + covered - 1) and n > covered
    assert operator.reports[-1][0] == {'INFO'} and "Baked" in operator.reports[-1][1]


def test_bake_solves_the_whole_take_offline_by_default_and_the_root_travels(baking):
    baking.settings.bake.timing = 'TAKE'
    result, operator = run_bake()
    assert result == {'FINISHED'} and not operator._run.synthesis.spec.causal
    recording = read_sensor_csv(baking.csv_path, layout=baking.package.layout)
    bone_map = BoneMap({i.name: i.bone for i in baking.settings.rig.bone_map})
    retargeter, offline, roots, positions = expected_keys(baking.package, baking.obj, bone_map,
                                                          recording.frames, causal=False)
    _, as_live, _, _ = expected_keys(baking.package, baking.obj, bone_map, recording.frames)
    action = bpy.data.actions["Baked"]
    for b, name in enumerate(retargeter.bone_names):
        _, values = keying.read_rotation_keys(action, name)
        assert np.all(np.abs(np.sum(values * offline[:, b], axis=-1)) > 1 - 1e-5)
    assert not np.allclose(np.abs(np.sum(offline * as_live, axis=-1)), 1.0, atol=1e-4)
    _, locations = keying.read_keys(action, retargeter.root_bone, "location", 3)
    assert np.allclose(locations, roots, atol=1e-5)
    assert np.linalg.norm(np.ptp(positions[:, [0, 2]], axis=0)) > 0.05  # it travels, m


def test_bake_at_the_takes_rate_sets_the_scene_to_it_and_keys_every_sensor_frame(baking):
    baking.settings.bake.timing = 'TAKE'
    baking.settings.bake.set_range = False
    scene = bpy.context.scene
    assert run_bake()[0] == {'FINISHED'}
    assert (scene.render.fps, scene.render.fps_base) == (60, 1.0)
    assert (scene.frame_start, scene.frame_end) == (1, 250)  # left as it was
    recording = read_sensor_csv(baking.csv_path, layout=baking.package.layout)
    frames, _ = keying.read_rotation_keys(bpy.data.actions["Baked"], "mixamorig:LeftArm")
    assert np.array_equal(frames, 1 + np.arange(len(recording.frames)))


def test_esc_cancels_the_bake_and_keys_nothing(baking):
    assert bpy.ops.lowcost_mocap.bake() == {'RUNNING_MODAL'}
    operator = stand_in()
    assert not bpy.ops.lowcost_mocap.bake.poll()  # one bake at a time; Live waits too
    assert not bpy.ops.lowcost_mocap.live.poll()
    assert BAKE.modal(operator, bpy.context, SimpleNamespace(type='ESC')) == {'CANCELLED'}
    assert runtime.state.bake is None and "Baked" not in bpy.data.actions
    assert runtime.state.bake_status == "bake cancelled (Esc): nothing was keyed"
    assert operator._run.finished and bpy.ops.lowcost_mocap.bake.poll()


def test_the_source_panels_simulated_take_is_baked(baking):
    source = baking.settings.source
    _, _, bvh_path = small_model_files("match")
    source.kind, source.take, source.bvh_file, source.seed = 'SIMULATED', 'FILE', \
        str(bvh_path), 4
    baking.settings.bake.input = 'SOURCE'
    baking.settings.bake.timing = 'TAKE'
    baking.settings.bake.as_live = True
    baking.settings.rig.in_place = True
    result, operator = run_bake()
    assert result == {'FINISHED'} and operator._run.synthesis.spec.in_place
    motion, _ = read_take(bvh_path)
    frames = simulate_readings(motion, baking.package.layout, seed=4, fps=baking.package.fps)
    retargeter, expected, roots, positions = expected_keys(
        baking.package, baking.obj, BoneMap({i.name: i.bone for i in
                                             baking.settings.rig.bone_map}), frames,
        in_place=True)
    action = bpy.data.actions["Baked"]
    keys, values = keying.read_rotation_keys(action, retargeter.bone_names[0])
    assert len(keys) == len(frames)
    assert np.all(np.abs(np.sum(values * expected[:, 0], axis=-1)) > 1 - 1e-5)
    _, locations = keying.read_keys(action, retargeter.root_bone, "location", 3)
    assert np.allclose(locations, roots, atol=1e-5)
    assert np.all(positions[:, [0, 2]] == 0.0)  # in place: over the origin


def test_bake_names_a_missing_sensor_file_and_says_what_is_missing(registered):
    registered.model.filepath = str(small_model_files()[0])
    with pytest.raises(RuntimeError, match="Choose the armature to drive"):
        bpy.ops.lowcost_mocap.bake()
    registered.rig.armature = cmu_rig("Hero")
    registered.source.kind = 'WII'
    with pytest.raises(RuntimeError, match="Wii Remotes are live only"):
        bpy.ops.lowcost_mocap.bake()
    registered.bake.input = 'FILE'
    registered.bake.sensor_file = str(temp_dir() / "missing.csv")
    with pytest.raises(RuntimeError, match="sensor file not found: .*missing.csv"):
        bpy.ops.lowcost_mocap.bake()
    assert runtime.state.bake is None


def test_create_armature_operator_maps_every_joint(registered):
    registered.model.filepath = str(small_model_files()[0])
    assert bpy.ops.lowcost_mocap.create_armature() == {'FINISHED'}
    obj = registered.rig.armature
    package = load_model(small_model_files()[0])
    assert [b.name for b in obj.data.bones] == package.skeleton.names
    assert {i.name: i.bone for i in registered.rig.bone_map} == {
        j: j for j in package.joint_names}


def test_bone_map_preset_save_and_load_operators(registered):
    registered.model.filepath = str(small_model_files()[0])
    registered.rig.armature = cmu_rig("Hero")
    bpy.ops.lowcost_mocap.load_model()
    registered.rig.bone_map["Neck1"].bone = ""
    registered.rig.bone_map["Head"].bone = "mixamorig:Neck1"
    path = temp_dir() / "preset.json"
    assert bpy.ops.lowcost_mocap.bone_map_save(filepath=str(path)) == {'FINISHED'}
    assert BoneMap.load(path).mapping["Head"] == "mixamorig:Neck1"
    registered.rig.bone_map["Head"].bone = ""
    assert bpy.ops.lowcost_mocap.bone_map_load(filepath=str(path)) == {'FINISHED'}
    assert registered.rig.bone_map["Head"].bone == "mixamorig:Neck1"
    path.write_text("{}")
    with pytest.raises(RuntimeError, match="preset.json: not a bone map"):
        bpy.ops.lowcost_mocap.bone_map_load(filepath=str(path))


def test_two_joints_on_one_bone_is_a_clear_error_never_a_silent_map(registered):
    registered.model.filepath = str(small_model_files()[0])
    registered.rig.armature = cmu_rig("Hero")
    bpy.ops.lowcost_mocap.load_model()
    path = temp_dir() / "shared-bone.json"
    path.write_text('{"format": "mocap-bone-map", "version": 1, "bones": '
                    '{"Head": "mixamorig:Neck1", "Neck1": "mixamorig:Neck1"}}')
    before = {item.name: item.bone for item in registered.rig.bone_map}
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.lowcost_mocap.bone_map_load(filepath=str(path))
    message = str(raised.value).strip().splitlines()[-1]
    assert "shared-bone.json: bone 'mixamorig:Neck1' is driven by more than one joint" in message
    assert "Head" in message and "Neck1" in message
    assert {item.name: item.bone for item in registered.rig.bone_map} == before  # untouched
    registered.rig.bone_map["Head"].bone = "mixamorig:Neck1"  # the same made in the panel
    registered.source.kind = 'FILE'
    registered.bake.input = 'FILE'
    registered.source.sensor_file = registered.bake.sensor_file = str(small_model_files()[1])
    attempts = (bpy.ops.lowcost_mocap.bake, bpy.ops.lowcost_mocap.live,
                lambda: bpy.ops.lowcost_mocap.bone_map_save(
                    filepath=str(temp_dir() / "never.json")))
    for attempt in attempts:
        with pytest.raises(RuntimeError, match="the Rig panel's bone map: bone 'mixamorig:Neck1'"):
            attempt()
    assert not (temp_dir() / "never.json").exists()
