"""The first run: the pretrained model loaded on enable, the Simulated source with an embedded
take by default, the Getting Started checklist ticking each step as it is done, and Try the
Demo making a scene ready for Start Live in one click (four clicks to a recorded take)."""

import time
from types import SimpleNamespace

import pytest

bpy = pytest.importorskip("bpy")

from addon_support import remove_addon_temp_dir  # noqa: E402,F401  (session fixture)
from addon_support import PanelRecorder, import_addon, small_model_files, temp_dir  # noqa

addon = import_addon()
from lowcost_mocap.addon import keying, panels, properties, runtime  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.addon.operators import start  # noqa: E402


@pytest.fixture
def first_run():
    """Blender's default scene (the cube) and the add-on enabled with a pretrained model, as an
    installed extension ships it; what the enabling timer does, done."""
    bpy.ops.wm.read_homefile()
    addon.register()
    runtime.state.bundled_model = str(small_model_files()[0])
    addon._set_up_scene()
    yield bpy.context.scene.lowcost_mocap
    live_operators.end_live("the test ended", undo=False)
    addon.unregister()


def ticks(context):
    """The checklist as ``{title: done}``."""
    return {title: done for done, title, _, _ in panels.checklist(context)}


def test_the_pretrained_model_and_the_simulated_take_are_there_from_the_start(first_run):
    settings = first_run
    assert runtime.state.model_status == "pretrained knn model, 21 joints, 8 sensors"
    assert settings.model.filepath == "" and settings.source.kind == 'SIMULATED'
    assert settings.source.take == properties.DEMO_TAKE
    assert ticks(bpy.context) == {"Model": True, "Source": True, "Rig": False,
                                  "Calibrate": True, "Live": False, "Record/Bake": False}
    recorder = PanelRecorder()
    panels.VIEW3D_PT_mocap_start.draw(SimpleNamespace(layout=recorder), bpy.context)
    assert recorder.operators == ["lowcost_mocap.try_demo"]
    assert ["pretrained knn", "Simulated 05_18", "to choose", "optional", "to do", "to do"] == [
        recorder.labels[recorder.labels.index(title) + 1] for title in ticks(bpy.context)]
    next_step = " ".join(recorder.labels[recorder.labels.index("Record/Bake") + 2:])
    assert next_step == "Next: Choose the armature to drive (Rig panel), or Add Model Armature"
    assert not bpy.ops.lowcost_mocap.live.poll()  # greyed out: no rig yet


def test_try_the_demo_adds_the_armature_beside_the_scene_and_live_can_start(first_run):
    cube = bpy.data.objects["Cube"]
    assert bpy.ops.lowcost_mocap.try_demo() == {'FINISHED'}
    obj = first_run.rig.armature
    assert obj.name == start.DEMO_ARMATURE and obj.type == 'ARMATURE'
    assert obj.location.x > max((cube.matrix_world @ _vector(c)).x for c in cube.bound_box)
    assert bpy.context.view_layer.objects.active == obj and obj.select_get()
    assert all(item.bone == item.name for item in first_run.rig.bone_map)
    assert ticks(bpy.context)["Rig"] and bpy.ops.lowcost_mocap.live.poll()
    assert bpy.ops.lowcost_mocap.try_demo() == {'FINISHED'}  # again: the same armature
    assert [o.name for o in bpy.data.objects if o.type == 'ARMATURE'] == [start.DEMO_ARMATURE]


def test_four_clicks_from_the_demo_to_a_recorded_take_tick_every_step(first_run):
    first_run.live.take_dir = str(temp_dir() / "first-run-takes")
    assert bpy.ops.lowcost_mocap.try_demo() == {'FINISHED'}              # click 1
    assert bpy.ops.lowcost_mocap.live() == {'RUNNING_MODAL'}             # click 2
    session = runtime.state.live
    deadline = time.monotonic() + 600.0  # a hang guard
    while not session.source.ready:  # the embedded take is simulated on its thread
        assert time.monotonic() < deadline
        time.sleep(0.05)
    modal = live_operators.LOWCOST_MOCAP_OT_live.modal
    operator = SimpleNamespace(_session=session, report=lambda *args: None)
    modal(operator, bpy.context, SimpleNamespace(type='TIMER'))
    assert ticks(bpy.context)["Live"]
    assert bpy.ops.lowcost_mocap.record_start() == {'FINISHED'}         # click 3
    time.sleep(0.5)  # half a second of the take, in real time
    modal(operator, bpy.context, SimpleNamespace(type='TIMER'))
    assert bpy.ops.lowcost_mocap.record_stop() == {'FINISHED'}          # click 4
    takes = keying.keyed_takes()
    assert [action.name for action in takes] == ["Take"]
    assert all(ticks(bpy.context).values())


def _vector(values):
    from mathutils import Vector

    return Vector(values)
