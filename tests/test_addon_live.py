"""Live in Blender: the rig found again through undo, renames and deletion, the modal operator,
and every way a session ends: Stop, Escape, the end of a replay (the take keyed on whole
frames), a failed tick, a deleted or replaced rig, a file load; undo around a recorded take.
(The session's own logic is tested without Blender: test_live_session.py.)"""

from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_support import remove_addon_temp_dir  # noqa: E402,F401  (session fixture)
from addon_support import Clock, cmu_rig, empty_scene, import_addon, small_model_files, \
    temp_dir  # noqa: E402

addon = import_addon()

from lowcost_mocap.addon import keying, rig, runtime  # noqa: E402
from lowcost_mocap.addon.operators import common  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.mocap_core import (BackgroundSource, BoneMap, LiveEnded, LiveSession,  # noqa
                                      ReplaySource, SimulatedSource, load_model,
                                      read_sensor_csv, synthesis_of)


@pytest.fixture
def setup():
    empty_scene()
    model_path, csv_path, _ = small_model_files()
    package = load_model(model_path)
    obj = cmu_rig()
    bone_map = BoneMap.auto_fill(package.joint_names, [b.name for b in obj.data.bones])
    clock = Clock()
    source = ReplaySource(str(csv_path), layout=package.layout, realtime=True, clock=clock)
    session = LiveSession(source, synthesis_of(package), rig.RigHandle(obj),
                          rig.rig_setup(package, bone_map), clock=clock)
    recording = read_sensor_csv(csv_path, layout=package.layout)
    return SimpleNamespace(package=package, obj=obj, clock=clock, session=session,
                           bone_map=bone_map, recording=recording, csv_path=csv_path)


def pose_of(obj, bone_names):
    return np.array([tuple(obj.pose.bones[b].rotation_quaternion) for b in bone_names])


def test_a_tick_writes_the_pose_onto_the_armature(setup):
    s = setup
    s.session.start()
    assert s.session.tick()
    retargeter = s.session.retargeter
    expected = retargeter.local_rotations(s.package.model.synthesizer().step(
        s.recording.frames[0]))[0]
    assert np.allclose(pose_of(s.obj, retargeter.bone_names), expected, atol=1e-6)
    s.session.stop()


def test_a_renamed_armature_keeps_being_driven(setup):
    s = setup
    s.session.start()
    s.session.tick()
    s.obj.name = "Renamed"
    s.clock.now += 1 / 60.0 + 1e-5
    assert s.session.tick() and s.session.rig.name == "Renamed"
    s.session.stop()


def test_a_deleted_or_replaced_armature_ends_the_tick_with_its_name(setup):
    s = setup
    s.session.start()
    s.session.tick()
    bpy.data.objects.remove(s.obj)
    with pytest.raises(LiveEnded, match="the armature 'Rig' was deleted"):
        s.session.tick()
    cmu_rig()  # another object of the same name is not the rig
    with pytest.raises(LiveEnded, match="'Rig' was deleted"):
        s.session.tick()
    s.session.stop()


def test_after_undo_the_rig_is_set_up_again_from_the_scene(setup):
    s = setup
    calls = []

    def setup_rig(obj):
        calls.append(obj.name)
        return rig.rig_setup(s.package, s.bone_map)(obj)

    session = LiveSession(s.session.source, synthesis_of(s.package), rig.RigHandle(s.obj),
                          setup_rig, clock=s.clock)
    session.start()
    session.tick()
    first = session.retargeter
    session.rig_changed()  # what the undo_post / redo_post handler does
    s.clock.now += 1 / 60.0 + 1e-5
    assert session.tick() and session.retargeter is not first and calls == ["Rig", "Rig"]
    session.stop()


def test_a_simulated_source_is_simulated_in_the_background(setup):
    _, _, bvh_path = small_model_files()
    settings = SimpleNamespace(kind='SIMULATED', take='FILE', bvh_file=str(bvh_path), seed=4,
                               strapping='MODEL', loop=False)
    source = common.open_source(settings, setup.package)
    assert isinstance(source, BackgroundSource)
    source.start()
    source._thread.join(600)
    direct = SimulatedSource(str(bvh_path), layout=setup.package.layout, seed=4,
                             fps=setup.package.fps, realtime=False)
    direct.start()
    assert np.array_equal(source._source._frames, direct._frames)
    source.stop()


def register_with_settings(setup):
    addon.register()
    settings = bpy.context.scene.lowcost_mocap
    settings.model.filepath = str(small_model_files()[0])
    settings.source.kind = 'FILE'
    settings.source.sensor_file = str(setup.csv_path)
    settings.rig.armature = setup.obj
    settings.live.take_dir = str(temp_dir() / "takes")
    assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}
    assert len(settings.rig.bone_map) == len(setup.package.joint_names)
    return settings


@pytest.fixture
def live_addon(setup):
    """The add-on registered with the setup's model, replay and rig; unregistered after."""
    settings = register_with_settings(setup)
    yield settings
    addon.unregister()


def modal_stand_in(session):
    """What ``self`` of the running modal operator holds (modal() is never called in
    background mode, so the tests call it)."""
    return SimpleNamespace(_session=session, report=lambda *args: None)


def start_live():
    """Start Live through its operator; returns the session and the modal's stand-in."""
    assert bpy.ops.lowcost_mocap.live() == {'RUNNING_MODAL'}
    return runtime.state.live, modal_stand_in(runtime.state.live)


MODAL = live_operators.LOWCOST_MOCAP_OT_live.modal
TIMER = SimpleNamespace(type='TIMER')


def test_modal_operator_ticks_on_timer_events_and_stops_on_escape(setup, live_addon):
    settings = live_addon
    session, operator = start_live()
    assert session.timer is not None
    assert MODAL(operator, bpy.context, TIMER) == {'PASS_THROUGH'}
    assert session.stats.frames_shown == 1 and session.stats.tick_ms > 0
    assert [row.name for row in settings.source.sensors] == list(setup.package.layout.names)
    status = runtime.state.sensor_status
    assert list(status) == [row.name for row in settings.source.sensors]
    assert all(s.connected and abs(s.rate_hz - 60.0) < 0.1 for s in status.values())
    assert MODAL(operator, bpy.context, SimpleNamespace(type='MOUSEMOVE')) == {'PASS_THROUGH'}
    assert MODAL(operator, bpy.context, SimpleNamespace(type='ESC')) == {'FINISHED'}
    assert runtime.state.live is None and session.timer is None
    assert "Esc" in runtime.state.ended.message and not runtime.state.ended.error
    assert setup.obj.pose.bones["mixamorig:LeftArm"].rotation_mode == 'QUATERNION'
    assert bpy.ops.lowcost_mocap.live.poll()  # and it can start again


def test_stop_ends_the_session_even_when_no_modal_event_comes(setup, live_addon):
    session, operator = start_live()
    assert bpy.ops.lowcost_mocap.live_stop() == {'FINISHED'}
    assert runtime.state.live is None and session.timer is None
    assert session.source.latest_frame() is None  # stopped
    assert MODAL(operator, bpy.context, TIMER) == {'FINISHED'}  # the modal just leaves


def test_a_failing_tick_ends_the_session_and_the_add_on_stays_usable(setup, live_addon):
    session, operator = start_live()

    def removed():
        raise ReferenceError("StructRNA of type Object has been removed")

    session.tick = removed
    assert MODAL(operator, bpy.context, TIMER) == {'CANCELLED'}
    assert runtime.state.live is None and session.timer is None
    assert runtime.state.ended.error and "has been removed" in runtime.state.ended.message
    assert bpy.ops.lowcost_mocap.live.poll() and not bpy.ops.lowcost_mocap.live_stop.poll()
    start_live()
    assert runtime.state.live is not session


def test_deleting_the_armature_during_live_stops_it_with_a_message(setup, live_addon):
    session, operator = start_live()
    assert MODAL(operator, bpy.context, TIMER) == {'PASS_THROUGH'}
    bpy.data.objects.remove(setup.obj)
    assert MODAL(operator, bpy.context, TIMER) == {'CANCELLED'}
    assert runtime.state.live is None
    assert runtime.state.ended.message == "the armature 'Rig' was deleted"


def test_loading_a_file_ends_live_and_keeps_the_take_csv(setup):
    settings = register_with_settings(setup)
    try:
        session, operator = start_live()
        MODAL(operator, bpy.context, TIMER)
        settings.live.take_name = "Lost"
        assert bpy.ops.lowcost_mocap.record_start() == {'FINISHED'}
        csv_path = session.recorder.csv_path
        setup.clock.now += 1.0
        bpy.ops.wm.read_homefile(use_empty=True)  # load_pre runs the add-on's handler
        assert runtime.state.live is None and session.timer is None
        ended = runtime.state.ended
        assert ended.error and ended.message.startswith("another file was opened")
        assert "no action was keyed" in ended.message and str(csv_path) in ended.message
        assert csv_path.is_file()
        assert live_operators.file_loading_handler in bpy.app.handlers.load_pre  # persistent
    finally:
        addon.unregister()
    assert live_operators.file_loading_handler not in bpy.app.handlers.load_pre


def test_the_end_of_a_replay_is_an_ended_state_and_keys_the_take(setup, live_addon):
    settings = live_addon
    session, operator = start_live()
    clock = Clock()
    session.source.clock = clock
    session.source.start()  # replay from the test's clock
    MODAL(operator, bpy.context, TIMER)
    settings.live.take_name = "Whole"
    assert bpy.ops.lowcost_mocap.record_start() == {'FINISHED'}
    settings.live.take_name = "Renamed meanwhile"  # the take keeps the name it started with
    clock.now += 100.0  # past the end of the take
    MODAL(operator, bpy.context, TIMER)  # shows the last frame
    assert runtime.state.live is session
    assert MODAL(operator, bpy.context, TIMER) == {'PASS_THROUGH'}  # nothing new: ended
    assert runtime.state.live is None
    ended = runtime.state.ended
    assert ended.ended and not ended.error
    assert ended.message == "the replay ended; recorded action 'Whole'"
    n = len(setup.recording.frames)
    assert ended.stats.frames_shown == 2 and ended.stats.frames_skipped == n - 2
    # every frame after the one shown when Record was pressed, keyed on the whole frames of
    # the 24 fps scene from frame 1 (Record was pressed at frame 1)
    keys, _ = keying.read_rotation_keys(bpy.data.actions["Whole"], "mixamorig:LeftArm")
    covered = int(np.floor((n - 2) / 60.0 * 24.0 + 1e-3)) + 1
    assert np.array_equal(keys, 1 + np.arange(covered))
    assert bpy.context.scene.frame_end == max(250, covered)
    assert [t.name for t in setup.obj.animation_data.nla_tracks] == ["Whole"]
    assert not any(a.name.startswith("Renamed") for a in bpy.data.actions)


def test_start_live_is_greyed_out_saying_what_is_missing(setup):
    addon.register()
    try:
        settings = bpy.context.scene.lowcost_mocap
        assert runtime.state.bundled_model is None  # a checkout has no pretrained model
        with pytest.raises(RuntimeError, match="No model yet: choose a model file or Train"):
            bpy.ops.lowcost_mocap.live()
        settings.model.filepath = str(small_model_files()[0])  # loaded when chosen
        with pytest.raises(RuntimeError, match="Choose the armature to drive"):
            bpy.ops.lowcost_mocap.live()
        settings.source.kind = 'FILE'
        settings.rig.armature = setup.obj  # its bone map is filled when chosen
        assert len([item for item in settings.rig.bone_map if item.bone]) == 21
        with pytest.raises(RuntimeError, match="Choose a sensor file to replay"):
            bpy.ops.lowcost_mocap.live()
        settings.source.sensor_file = str(setup.csv_path)
        assert bpy.ops.lowcost_mocap.live.poll() and runtime.state.live is None
    finally:
        addon.unregister()


def test_live_operator_starts_a_session_and_unregister_stops_it(setup):
    register_with_settings(setup)
    try:
        session, _ = start_live()
        assert not bpy.ops.lowcost_mocap.live.poll()  # one live session at a time
        assert session.source.latest_frame() is not None  # the replay was started
    finally:
        addon.unregister()
    assert runtime.state.live is None
    assert session.source.latest_frame() is None  # stopped
