"""Registering and unregistering everything (bpy 4.5.15 hangs at exit if anything stays); the
conventions: every bl_idname under the manifest's id, 'UNDO' on every operator that changes
data, background work on timers, the panels' layout (the first-run path on top, the long parts
in closed subpanels), greyed-out buttons saying what is missing."""

from types import SimpleNamespace

import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import REPO_ROOT, PanelRecorder, empty_scene, import_addon

addon = import_addon()
from lowcost_mocap.addon import operators, panels, properties, runtime  # noqa: E402
from lowcost_mocap.mocap_core import TrainingJob  # noqa: E402

#: The operators that change Blender data, each in an undo step of its own.
CHANGING_DATA = {"load_model", "try_demo", "calibrate", "calibration_forget", "bone_map_auto",
                 "bone_map_load", "create_armature", "record_stop", "live_stop", "bake",
                 "devices_default_assignment", "assignment_load"}
#: The only modal operators: where Esc matters (Blender does not autosave while one runs).
MODAL = {"live", "bake"}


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


def test_every_operator_is_under_the_manifests_id_and_changing_data_is_undoable():
    manifest = (REPO_ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    assert 'id = "lowcost_mocap"' in manifest
    names = {op.bl_idname.split(".", 1)[1]: op for op in operators.CLASSES}
    assert all(op.bl_idname.startswith("lowcost_mocap.") for op in operators.CLASSES)
    assert CHANGING_DATA <= set(names)
    for name in CHANGING_DATA:
        assert 'UNDO' in getattr(names[name], "bl_options", set()), name
    modal = {name for name, op in names.items() if hasattr(op, "modal")}
    assert modal == MODAL  # training, scan and calibration are polled by timers


def test_the_manifest_asks_for_every_permission_the_add_on_uses():
    manifest = (REPO_ROOT / "blender_manifest.toml").read_text(encoding="utf-8")
    permissions = manifest.split("[permissions]", 1)[1].split("[", 1)[0]
    assert "files =" in permissions and "clipboard =" in permissions  # Copy Setup Steps
    assert 'blender_version_min = "4.2.0"' in manifest
    assert 'blender_version_max = "5.4.0"' in manifest


def test_the_tab_opens_on_getting_started_and_the_long_parts_are_closed_subpanels():
    assert [panel.bl_label for panel in panels.CLASSES] == [
        "Getting Started", "Model", "Source", "Rig", "Live", "Bake"]
    empty_scene()
    addon.register()
    try:
        settings = bpy.context.scene.lowcost_mocap
        subpanels = {"show_training": settings.model, "show_strapping": settings.source,
                     "show_bone_map": settings.rig}
        recorder = PanelRecorder()
        for panel in panels.CLASSES:
            panel.draw(SimpleNamespace(layout=recorder), bpy.context)
        for name, data in subpanels.items():  # layout panels, closed until opened
            assert name in recorder.drawn and not getattr(data, name), name
        assert "lowcost_mocap.train_model" not in recorder.drawn  # inside Training
        assert "lowcost_mocap.bone_map_save" not in recorder.drawn  # inside Bone Map
    finally:
        addon.unregister()


def test_buttons_are_greyed_out_saying_what_is_missing():
    empty_scene()
    addon.register()
    try:
        for operator, missing in ((bpy.ops.lowcost_mocap.bake, "No model yet"),
                                  (bpy.ops.lowcost_mocap.live, "No model yet"),
                                  (bpy.ops.lowcost_mocap.bone_map_auto, "No model yet"),
                                  (bpy.ops.lowcost_mocap.create_armature, "No model yet"),
                                  (bpy.ops.lowcost_mocap.try_demo, "no pretrained model"),
                                  (bpy.ops.lowcost_mocap.record_start, "Start Live first"),
                                  (bpy.ops.lowcost_mocap.live_stop, "Live is not running"),
                                  (bpy.ops.lowcost_mocap.train_cancel, "No training")):
            assert not operator.poll()
            with pytest.raises(RuntimeError, match=missing):
                operator()
        assert bpy.ops.lowcost_mocap.train_default_model.poll()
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
        settings.model.show_training = settings.source.show_strapping = True
        settings.rig.show_bone_map = True  # every subpanel open
        recorder = PanelRecorder()
        for kind in ('WII', 'FILE', 'SIMULATED'):
            settings.source.kind = kind
            for panel in panels.CLASSES:
                panel.draw(SimpleNamespace(layout=recorder), bpy.context)
        drawn = recorder.drawn
        assert {"lowcost_mocap.live", "lowcost_mocap.bake", "lowcost_mocap.train_model",
                "lowcost_mocap.devices_scan", "lowcost_mocap.bone_map_auto",
                "lowcost_mocap.record_start", "lowcost_mocap.try_demo", "progress"} <= set(drawn)
        assert drawn.count("bone") >= 3 * 21  # one bone field per joint of the model
    finally:
        runtime.state.training = None
        addon.unregister()
