"""The live tick (LiveSession) against a real ReplaySource, recording on its own thread, the
modal operator, and every way a session ends: Stop, Escape, the end of a replay, a failed tick,
a deleted or replaced rig, a file load, undo (the rig is set up again)."""

import threading
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon_support import remove_addon_temp_dir  # noqa: E402,F401  (session fixture)
from addon_support import Clock, cmu_rig, empty_scene, import_addon, small_model_files, \
    temp_dir  # noqa: E402

addon = import_addon()

from lowcost_mocap.addon import bake, keying, live, rig, runtime  # noqa: E402
from lowcost_mocap.addon.operators import common  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.mocap_core import load_model  # noqa: E402
from lowcost_mocap.mocap_core.devices.sources import ReplaySource, SimulatedSource  # noqa: E402
from lowcost_mocap.mocap_core.sensorfile import read_sensor_csv  # noqa: E402


@pytest.fixture
def setup():
    empty_scene()
    model_path, csv_path, _ = small_model_files()
    package = load_model(model_path)
    obj = cmu_rig()
    bone_map = rig.BoneMap.auto_fill(package.joint_names, [b.name for b in obj.data.bones])
    clock = Clock()
    source = ReplaySource(str(csv_path), layout=package.layout, realtime=True, clock=clock)
    session = live.LiveSession(source, package.model, live.RigHandle(obj),
                               live.rig_setup(package, bone_map), clock=clock)
    recording = read_sensor_csv(csv_path, layout=package.layout)
    return SimpleNamespace(package=package, obj=obj, clock=clock, session=session,
                           bone_map=bone_map, recording=recording, csv_path=csv_path)


def pose_of(obj, bone_names):
    return np.array([tuple(obj.pose.bones[b].rotation_quaternion) for b in bone_names])


def test_tick_writes_the_newest_frame_and_skips_nothing_new(setup):
    s = setup
    s.session.start()
    reference = s.package.model.synthesizer()
    retargeter = s.session.retargeter
    assert s.session.tick()  # frame 0 at start
    expected = retargeter.local_rotations(reference.step(s.recording.frames[0]))[0]
    assert np.allclose(pose_of(s.obj, retargeter.bone_names), expected, atol=1e-6)
    assert not s.session.tick()  # no new frame: nothing written
    s.clock.now += 3 / 60.0  # three frames arrive; only the newest is shown
    assert s.session.tick()
    expected = retargeter.local_rotations(reference.step(s.recording.frames[3]))[0]
    assert np.allclose(pose_of(s.obj, retargeter.bone_names), expected, atol=1e-6)
    assert s.session.stats.frames_shown == 2 and s.session.stats.frames_skipped == 2
    s.session.stop()


def test_frame_rate_needs_a_window_of_ticks_and_tick_time_is_its_own_figure(setup):
    s = setup
    s.session.start()
    assert s.session.tick()
    s.clock.now = 100.0 + 1 / 60.0 + 1e-5  # CSV times are rounded to 1 us
    assert s.session.tick()
    assert s.session.stats.rate_hz is None  # two frames 17 ms apart give no rate, not 60 or 219
    for k in range(2, 62):
        s.clock.now = 100.0 + k / 60.0 + 1e-5
        assert s.session.tick()
    assert s.session.stats.rate_hz == pytest.approx(60.0, rel=1e-3)
    assert s.session.stats.tick_ms == 0.0  # the clock stood still during each tick
    s.session.stop()


def test_recording_runs_on_its_own_thread_and_keys_what_bake_gives_for_its_csv(setup):
    s = setup
    s.session.start()
    s.session.tick()
    csv_path = temp_dir() / "rec-take.csv"
    csv_path.unlink(missing_ok=True)
    recorder = s.session.start_recording(csv_path, "LiveTake", scene_fps=60.0, start_frame=10)
    assert recorder._thread.is_alive() and recorder._thread is not threading.current_thread()
    synthesizing_threads = set()
    run = recorder._synthesizer.run

    def run_and_note(frames):
        synthesizing_threads.add(threading.current_thread())
        return run(frames)

    recorder._synthesizer.run = run_and_note
    for _ in range(4):
        s.clock.now += 2 / 60.0
        s.session.tick()
    assert recorder.n_frames == 8 and recorder.duration_s == pytest.approx(7 / 60.0, abs=1e-5)
    action = s.session.stop_recording()
    assert not recorder._thread.is_alive()
    assert synthesizing_threads == {recorder._thread}  # the take's frames, never on the tick
    written = read_sensor_csv(csv_path, layout=s.package.layout)
    assert np.allclose(written.frames, s.recording.frames[1:9], atol=1e-6)
    assert np.allclose(written.times, np.arange(8) / 60.0, atol=1e-6)
    poses = bake.synthesize(s.package, written.frames)  # Bake of the take's own CSV
    expected = s.session.retargeter.local_rotations(poses)
    for b, bone in enumerate(s.session.retargeter.bone_names):
        frames, values = keying.read_rotation_keys(action, bone)
        assert np.allclose(frames, 10 + np.arange(8))
        assert np.all(np.abs(np.sum(values * expected[:, b], axis=-1)) > 1 - 1e-5)
    assert action.name == "LiveTake"
    assert [t.name for t in s.obj.animation_data.nla_tracks] == ["LiveTake"]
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
    with pytest.raises(live.LiveEnded, match="the armature 'Rig' was deleted"):
        s.session.tick()
    cmu_rig()  # another object of the same name is not the rig
    with pytest.raises(live.LiveEnded, match="'Rig' was deleted"):
        s.session.tick()
    s.session.stop()


def test_after_undo_the_rig_is_set_up_again_from_the_scene(setup):
    s = setup
    calls = []

    def setup_rig(obj):
        calls.append(obj.name)
        return live.rig_setup(s.package, s.bone_map)(obj)

    session = live.LiveSession(s.session.source, s.package.model, live.RigHandle(s.obj),
                               setup_rig, clock=s.clock)
    session.start()
    session.tick()
    first = session.retargeter
    session.rig_changed()  # what the undo_post / redo_post handler does
    s.clock.now += 1 / 60.0 + 1e-5
    assert session.tick() and session.retargeter is not first and calls == ["Rig", "Rig"]
    session.stop()


def test_background_source_has_no_frames_until_made_and_raises_its_error(setup):
    s = setup
    go = threading.Event()

    def make():
        go.wait(30)
        return ReplaySource(str(s.csv_path), layout=s.package.layout, realtime=False)

    source = live.BackgroundSource(make, s.package.layout, 60.0).start()
    assert not source.ready and source.latest_frame() is None and source.frames_after(-1) == []
    assert not any(status.connected for status in source.status()) and not source.finished
    go.set()
    source._thread.join(30)
    assert source.ready and source.latest_frame().index == len(s.recording.frames) - 1
    source.stop()

    def fail():
        raise ValueError("take.bvh: line 3: bad channel count")

    failing = live.BackgroundSource(fail, s.package.layout, 60.0).start()
    failing._thread.join(30)
    with pytest.raises(ValueError, match="take.bvh: line 3"):
        failing.latest_frame()


def test_a_simulated_source_is_simulated_in_the_background(setup):
    _, _, bvh_path = small_model_files()
    settings = SimpleNamespace(kind='SIMULATED', bvh_file=str(bvh_path), seed=4, strapping='MODEL')
    source = common.open_source(settings, setup.package)
    assert isinstance(source, live.BackgroundSource)
    source.start()
    source._thread.join(60)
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
    keys, _ = keying.read_rotation_keys(bpy.data.actions["Whole"], "mixamorig:LeftArm")
    assert len(keys) == n - 1  # every frame after the one shown when Record was pressed
    assert not any(a.name.startswith("Renamed") for a in bpy.data.actions)


def test_live_operator_reports_a_missing_model():
    empty_scene()
    addon.register()
    try:
        with pytest.raises(RuntimeError, match="choose a model file"):
            bpy.ops.lowcost_mocap.live()
        assert runtime.state.live is None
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
