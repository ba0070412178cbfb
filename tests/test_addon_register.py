"""Registering and unregistering everything (bpy 4.5.15 hangs at exit if anything stays)."""

from types import SimpleNamespace

import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import PanelRecorder, empty_scene, import_addon

addon = import_addon()
from lowcost_mocap.addon import operators, panels, properties, runtime  # noqa: E402
from lowcost_mocap.addon.training import TrainingJob  # noqa: E402


def registered(cls):
    return cls.is_registered


def test_register_adds_everything_and_unregister_removes_it_all():
    empty_scene()
    for _ in range(2):  # a second cycle works too (enable, disable, enable again)
        addon.register()
        try:
            assert all(registered(cls) for cls in addon.CLASSES)
            assert hasattr(bpy.context.scene, "lowcost_mocap")
            assert {p.bl_category for p in panels.CLASSES} == {"Mocap"}
            assert {p.bl_space_type for p in panels.CLASSES} == {"VIEW_3D"}
            assert all(op.bl_idname.startswith("lowcost_mocap.") for op in operators.CLASSES)
            assert bpy.context.scene.lowcost_mocap.live.take_name == "Take"
        finally:
            addon.unregister()
        assert not any(cls.is_registered for cls in addon.CLASSES)
        assert not hasattr(bpy.types.Scene, "lowcost_mocap")


def test_every_concern_has_its_own_property_group():
    groups = {cls.__name__ for cls in properties.CLASSES}
    assert {"MocapModelSettings", "MocapSourceSettings", "MocapRigSettings",
            "MocapLiveSettings", "MocapBakeSettings"} <= groups


def test_operators_report_missing_settings_instead_of_failing():
    empty_scene()
    addon.register()
    try:
        for operator in (bpy.ops.lowcost_mocap.bake, bpy.ops.lowcost_mocap.load_model, bpy.ops.lowcost_mocap.bone_map_auto,
                         bpy.ops.lowcost_mocap.create_armature):
            with pytest.raises(RuntimeError, match="choose (a|the)"):
                operator()
        assert not bpy.ops.lowcost_mocap.live_stop.poll()
        assert not bpy.ops.lowcost_mocap.record_start.poll()
    finally:
        addon.unregister()


def test_panels_draw_existing_properties_and_operators():
    empty_scene()
    addon.register()
    try:
        from addon_support import cmu_rig, small_model_files

        settings = bpy.context.scene.lowcost_mocap
        settings.model.filepath = str(small_model_files()[0])
        settings.rig.armature = cmu_rig()
        bpy.ops.lowcost_mocap.load_model()
        runtime.state.training = TrainingJob(small_model_files()[2], "knn", {}, "unused.npz")
        recorder = PanelRecorder()
        for kind in ('WII', 'FILE', 'SIMULATED'):
            settings.source.kind = kind
            for panel in panels.CLASSES:
                panel.draw(SimpleNamespace(layout=recorder), bpy.context)
        drawn = recorder.drawn
        assert {"lowcost_mocap.live", "lowcost_mocap.bake", "lowcost_mocap.train_model", "lowcost_mocap.devices_scan",
                "lowcost_mocap.bone_map_auto", "lowcost_mocap.record_start", "progress"} <= set(drawn)
        assert drawn.count("bone") >= 3 * 21  # one bone field per joint of the model
    finally:
        runtime.state.training = None
        addon.unregister()
