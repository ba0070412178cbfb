"""The Bake operator and the train-in-the-background job, through the registered add-on."""

from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import cmu_rig, empty_scene, import_addon, shortest_takes, small_model_files, \
    temp_dir

addon = import_addon()
from lowcost_mocap.addon import bake, keying, rig, runtime  # noqa: E402
from lowcost_mocap.addon.operators import model as model_operators  # noqa: E402
from lowcost_mocap.addon.training import TrainingJob  # noqa: E402
from lowcost_mocap.mocap_core import load_model  # noqa: E402
from lowcost_mocap.mocap_core.sensorfile import read_sensor_csv  # noqa: E402


@pytest.fixture
def registered():
    empty_scene()
    addon.register()
    yield bpy.context.scene.lowcost_mocap
    addon.unregister()


def test_bake_operator_keys_the_synthesized_take_on_the_mapped_bones(registered):
    model_path, csv_path, _ = small_model_files()
    obj = cmu_rig("Hero")
    registered.model.filepath = str(model_path)
    registered.rig.armature = obj
    assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}
    registered.rig.bone_map["LeftLeg"].bone = ""  # the user unmapped one joint
    registered.bake.sensor_file = str(csv_path)
    registered.bake.action_name = "Baked"
    assert bpy.ops.lowcost_mocap.bake() == {'FINISHED'}
    action = bpy.data.actions["Baked"]
    package = load_model(model_path)
    bone_map = rig.BoneMap({i.name: i.bone for i in registered.rig.bone_map})
    assert "LeftLeg" not in bone_map.mapping and len(bone_map) == len(package.joint_names) - 1
    retargeter = bake.retargeter_for(obj, package, bone_map)
    recording = read_sensor_csv(csv_path, layout=package.layout)
    expected = retargeter.local_rotations(package.model.synthesizer().run(recording.frames))
    keyed = {fc.data_path for fc in keying.action_fcurves(action)}
    assert keyed == {keying.rotation_path(name) for name in retargeter.bone_names}
    assert keying.rotation_path("mixamorig:LeftLeg") not in keyed
    for b, name in enumerate(retargeter.bone_names):
        _, values = keying.read_rotation_keys(action, name)
        assert np.all(np.abs(np.sum(values * expected[:, b], axis=-1)) > 1 - 1e-5)


def test_bake_operator_names_a_missing_sensor_file(registered):
    registered.model.filepath = str(small_model_files()[0])
    registered.rig.armature = cmu_rig("Hero")
    bpy.ops.lowcost_mocap.load_model()
    registered.bake.sensor_file = str(temp_dir() / "missing.csv")
    with pytest.raises(RuntimeError, match="sensor file not found: .*missing.csv"):
        bpy.ops.lowcost_mocap.bake()


def test_create_armature_operator_maps_every_joint(registered):
    registered.model.filepath = str(small_model_files()[0])
    assert bpy.ops.lowcost_mocap.create_armature() == {'FINISHED'}
    obj = registered.rig.armature
    package = load_model(small_model_files()[0])
    assert [b.name for b in obj.data.bones] == package.skeleton.names
    assert {i.name: i.bone for i in registered.rig.bone_map} == {
        j: j for j in package.joint_names}


def test_training_runs_in_the_background_and_the_modal_operator_loads_the_result(registered):
    output = temp_dir() / "trained.npz"
    registered.model.train_input = str(shortest_takes(1)[0])
    registered.model.method = 'knn'
    registered.model.train_params.knn.n_neighbors = 3
    job = model_operators.start_training(bpy.context, str(output))
    assert runtime.state.training is job and not model_operators.LOWCOST_MOCAP_OT_train_model.poll(
        bpy.context)
    job.join(120)
    operator = SimpleNamespace(_timer=None, _job=job, report=lambda *args: None)
    context = SimpleNamespace(scene=bpy.context.scene, window_manager=SimpleNamespace(
        windows=[], event_timer_remove=lambda timer: None))
    event = SimpleNamespace(type='TIMER')
    assert model_operators.LOWCOST_MOCAP_OT_train_model.modal(operator, context, event) == {'FINISHED'}
    assert job.error is None and runtime.state.training is None
    assert registered.model.filepath == str(output) and model_operators.LOWCOST_MOCAP_OT_train_model.poll(
        bpy.context)
    package = load_model(output)
    assert package.method == "knn" and package.model.n_neighbors == 3
    assert [row.name for row in registered.source.sensors] == list(package.layout.names)


def test_a_failed_training_is_reported_not_raised(registered):
    job = TrainingJob(temp_dir() / "no-such-folder", "knn", {}, temp_dir() / "never.npz")
    runtime.state.training = job
    job.start()
    job.join(60)
    assert model_operators.poll_training(bpy.context)
    assert runtime.state.model_status.startswith("training failed:")
    assert "no-such-folder" in runtime.state.model_status and runtime.state.training is None
    assert not (temp_dir() / "never.npz").exists()


def test_bone_map_preset_save_and_load_operators(registered):
    registered.model.filepath = str(small_model_files()[0])
    registered.rig.armature = cmu_rig("Hero")
    bpy.ops.lowcost_mocap.load_model()
    registered.rig.bone_map["Neck1"].bone = ""
    registered.rig.bone_map["Head"].bone = "mixamorig:Neck1"
    path = temp_dir() / "preset.json"
    assert bpy.ops.lowcost_mocap.bone_map_save(filepath=str(path)) == {'FINISHED'}
    assert rig.BoneMap.load(path).mapping["Head"] == "mixamorig:Neck1"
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
    registered.source.sensor_file = registered.bake.sensor_file = str(small_model_files()[1])
    attempts = (bpy.ops.lowcost_mocap.bake, bpy.ops.lowcost_mocap.live,
                lambda: bpy.ops.lowcost_mocap.bone_map_save(filepath=str(temp_dir() / "never.json")))
    for attempt in attempts:
        with pytest.raises(RuntimeError, match="the Rig panel's bone map: bone 'mixamorig:Neck1'"):
            attempt()
    assert not (temp_dir() / "never.json").exists()
