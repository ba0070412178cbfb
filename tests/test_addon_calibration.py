"""Calibrate in the Source panel with the real bpy module: a simulated routine strapped 90 deg off
(its countdown, its report rows, Live afterwards using the mounts), a recorded routine (Sensor
File source) and a recording without still poses, the Calibrate operator's modal, mounts kept per
remote serial through the assignment operators, a recorded take's mounts beside its CSV and Bake
picking them up, runtime state that is never saved into the .blend, and the Recommended Strapping
panel."""

import time
import types
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: E402,F401  (session fixture)
from addon_support import (Clock, PanelRecorder, cmu_rig, empty_scene,  # noqa: E402
                           import_addon, small_model_files, temp_dir)

addon = import_addon()

from lowcost_mocap.addon import keying, panels, rig, runtime  # noqa: E402
from lowcost_mocap.addon.operators import calibration as calibration_operators  # noqa: E402
from lowcost_mocap.addon.operators import common  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.mocap_core import (load_model, read_sensor_csv, read_take,  # noqa: E402
                                      simulate_readings, write_sensor_csv)
from lowcost_mocap.mocap_core import (CalibrationRun, Mounting, Mounts,  # noqa: E402
                                      ReplaySource, RootMotionSynthesizer, mounts_path,
                                      routine_motion, take_mounts, turned_about_limbs)

SERIALS = ("00:1f:32:00:00:01", "00:1f:32:00:00:02", "00:1f:32:00:00:03", "00:1f:32:00:00:04")


@pytest.fixture
def scene():
    """The add-on registered with the small model and a rig; unregistered after."""
    empty_scene()
    addon.register()
    settings = bpy.context.scene.lowcost_mocap
    settings.model.filepath = str(small_model_files()[0])
    settings.rig.armature = cmu_rig()
    assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}
    yield SimpleNamespace(settings=settings, source=settings.source,
                          package=load_model(small_model_files()[0]))
    addon.unregister()
    assert runtime.state.calibration is None


def same_mounts(a, b):
    """True when two Mounts name the same sensors on the same bones with the same rotations
    (the sensor rows keep them as float32, Blender's float properties)."""
    return (a is not None and b is not None and a.names == b.names
            and all(m.bone == b.get(m.sensor).bone for m in a.mounts)
            and np.allclose([m.rotation for m in a.mounts], [m.rotation for m in b.mounts],
                            atol=1e-6))


def run_bake():
    """Bake through the operator, its modal driven with TIMER events until it ends."""
    from test_addon_bake import run_bake as bake_and_wait

    return bake_and_wait()[0]


def draw_source_panel():
    recorder = PanelRecorder()
    panels.VIEW3D_PT_mocap_source.draw(SimpleNamespace(layout=recorder), bpy.context)
    return recorder


def routine_csv(package, layout, name, seed=3):
    """A recording of the routine by sensors strapped as ``layout``: a sensor CSV."""
    motion = routine_motion(package.skeleton, fps=package.fps)
    frames = simulate_readings(motion, layout, seed=seed, fps=package.fps)
    path = temp_dir() / name
    path.unlink(missing_ok=True)
    write_sensor_csv(path, np.arange(len(frames)) / package.fps, frames, layout.names)
    return path


def held_out_readings(package, layout, take=None, seed=9):
    """An embedded take (default: the small model's held-out one) read by sensors strapped as
    ``layout`` -> ``(n, 24) float32`` g."""
    motion, _ = read_take(take or small_model_files()[2])
    return simulate_readings(motion, layout, seed=seed, fps=package.fps)


def take_csv(package, layout, name, take=None):
    """:func:`held_out_readings` as a sensor CSV (no mounts beside it) -> ``(path, frames)``."""
    frames = held_out_readings(package, layout, take)
    path = temp_dir() / name
    path.unlink(missing_ok=True)
    mounts_path(path).unlink(missing_ok=True)
    write_sensor_csv(path, np.arange(len(frames)) / package.fps, frames, layout.names)
    return path, frames


def guided_run(clock):
    """Calibrate from the Source panel's source along the countdown, 0.1 s a poll of ``clock``
    (the simulation is made on its thread meanwhile); returns the run and the Source panel's
    labels and progress texts as drawn at each poll."""
    run = calibration_operators.start_calibration(bpy.context, clock)
    drawn = []
    deadline = time.monotonic() + 600.0  # a hang guard
    while not run.finished:
        assert time.monotonic() < deadline
        if run.preparing:
            time.sleep(0.02)
        else:
            clock.now += 0.1
        run.poll()
        if not run.finished:
            drawn.append(draw_source_panel().labels)
    return run, drawn


def test_a_simulated_source_strapped_90_deg_off_is_calibrated_and_live_uses_the_mounts(scene):
    source, package = scene.source, scene.package
    source.kind = 'SIMULATED'
    source.take, source.bvh_file = 'FILE', str(small_model_files()[2])
    source.strapping = 'TURNED_90'
    assert common.panel_mounts(source, package.layout) is None  # not calibrated yet
    assert "Calibrate" in draw_source_panel().operator_texts
    run, drawn = guided_run(Clock())
    assert run.state == "done", run.error

    labels = [" ".join(frame) for frame in drawn]  # the countdown names every pose in turn
    said = [next(i for i, text in enumerate(labels) if phrase in text) for phrase in (
        "Preparing the simulated routine", "Get ready: stand, arms down", "starts in 3 s",
        "1/4 Hold still: stand, arms down", "then: T-pose", "2/4 Now: T-pose",
        "raise both arms straight out to the sides", "2/4 Hold still: T-pose",
        "3/4 Now: arms forward", "3/4 Hold still: arms forward",
        "4/4 Now: sit, left leg forward, right knee up", "4/4 Hold still: sit")]
    assert said == sorted(said)
    assert any(f"10 of {run.duration_s:.0f} s" in text for text in labels)  # the progress bar

    kind, text = calibration_operators.finish_calibration(bpy.context.scene, run)
    assert kind == {'INFO'} and text.startswith("calibrated 8 of 8 sensors (largest residual ")
    assert all(abs(abs(fit.turn_deg) - 90.0) < 2.0 for fit in run.result.fits)
    rows = source.sensors
    assert {row.mount_key for row in rows} == {"simulated TURNED_90"}
    mounts = common.panel_mounts(source, package.layout)
    assert same_mounts(mounts, run.result.mounts)

    after = draw_source_panel()  # one row per sensor, then Recalibrate and Forget
    for fit in run.result.fits:
        status = after.labels[after.labels.index(fit.name) + 1]
        assert status.startswith("ok, ") and status.endswith("°"), status
    assert "Recalibrate" in after.operator_texts and "lowcost_mocap.calibration_forget" in after.operators

    session = live_operators.build_session(bpy.context)  # Live from the turned strapping
    assert session.mounting.mounts == mounts and session.mounting.origin == "the calibration"
    frames = held_out_readings(package, common.strapping_layout(source, package))
    trained = held_out_readings(package, package.layout)
    fixed = session.mounting.apply(frames)
    assert np.abs(frames - trained).max() > 0.5  # the turned sensors read something else
    assert np.percentile(np.abs(fixed - trained), 99) < 0.06  # calibrated: what training saw

    source.strapping = 'MODEL'  # another strapping: that calibration is not for it
    assert common.panel_mounts(source, package.layout) is None
    assert live_operators.build_session(bpy.context).mounting.mounts is None
    assert "Calibrate" in draw_source_panel().operator_texts
    source.strapping = 'TURNED_90'
    assert bpy.ops.lowcost_mocap.calibration_forget() == {'FINISHED'}
    assert common.panel_mounts(source, package.layout) is None


def test_a_recorded_routine_is_calibrated_at_once_and_a_files_own_mounts_win(scene):
    source, package = scene.source, scene.package
    turned = turned_about_limbs(package.layout, 180.0)
    source.kind = 'FILE'
    source.calibration_file = str(routine_csv(package, turned, "cal-180.csv"))
    assert bpy.ops.lowcost_mocap.calibrate() == {'FINISHED'}  # no countdown: solved at once
    run = runtime.state.calibration
    assert run.finished and not run.guided
    assert {row.mount_key for row in source.sensors} == {"file"}
    assert all(abs(abs(fit.turn_deg) - 180.0) < 2.0 for fit in run.result.fits)
    take, _ = take_csv(package, turned, "upside-down.csv")
    source.sensor_file = str(take)
    mounting = live_operators.build_session(bpy.context).mounting
    assert same_mounts(mounting.mounts, run.result.mounts)
    assert mounting.origin == "the calibration"
    own = Mounts([run.result.mounts.get("left_forearm")])
    own.save(mounts_path(take))  # the take's own mounts, beside it, win over the panel's
    mounting = live_operators.build_session(bpy.context).mounting
    assert same_mounts(mounting.mounts, own)
    assert mounting.origin == "upside-down.mounts.json, the file's own"
    assert any("Live uses upside-down.mounts.json" in label
               for label in draw_source_panel().labels)


def test_a_recording_without_still_poses_fails_with_one_line(scene):
    from lowcost_mocap.mocap_core.data import cmu_index

    source = scene.source
    restless = next(info.path for info in cmu_index() if info.clip_id == "02_05")
    path, _ = take_csv(scene.package, scene.package.layout, "restless.csv", restless)
    source.kind = 'FILE'
    source.calibration_file = str(path)  # 15 s of real motion, never still for a second
    with pytest.raises(RuntimeError, match=r"calibration: .*restless.csv: .*never held still"):
        bpy.ops.lowcost_mocap.calibrate()
    assert all(not row.mount_key for row in source.sensors)
    labels = draw_source_panel().labels
    assert any(label.startswith("Failed:") for label in labels)
    source.calibration_file = str(temp_dir() / "missing.csv")
    with pytest.raises(RuntimeError, match="calibration recording not found"):
        bpy.ops.lowcost_mocap.calibrate()


def test_the_calibrate_operator_is_polled_by_a_timer_and_cancel_or_a_file_load_stop_it(scene):
    """Polled by ``bpy.app.timers``, not a modal operator (Blender autosaves meanwhile); the
    timer function stops by itself once the run is cancelled."""
    scene.source.kind = 'SIMULATED'
    for stop in ("button", "file load"):
        assert bpy.ops.lowcost_mocap.calibrate() == {'FINISHED'}  # returns: the timer polls
        run = runtime.state.calibration
        assert not run.finished
        assert not bpy.ops.lowcost_mocap.calibrate.poll() and not bpy.ops.lowcost_mocap.live.poll()
        poll = calibration_operators.poll_calibration
        assert poll(run, "Scene") == calibration_operators.POLL_INTERVAL_S
        assert "lowcost_mocap.calibrate_cancel" in draw_source_panel().operators
        if stop == "button":
            assert bpy.ops.lowcost_mocap.calibrate_cancel() == {'FINISHED'}
        else:
            bpy.ops.wm.read_homefile(use_empty=True)  # load_pre ends it
        assert poll(run, "Scene") is None
        assert runtime.state.calibration is None and run.state == "cancelled"
        assert run.source._stopped  # its source (the simulation's thread) was stopped
        assert bpy.ops.lowcost_mocap.calibrate.poll() or stop == "file load"


def test_the_timer_solves_a_run_and_keeps_its_mounts(scene):
    source, package = scene.source, scene.package
    path = routine_csv(package, turned_about_limbs(package.layout, 90.0), "cal-90.csv")
    run = CalibrationRun(ReplaySource(str(path), layout=package.layout, realtime=False), package,
                         guided=False, key="file").start()
    source.kind = 'FILE'
    runtime.state.calibration = run
    assert calibration_operators.poll_calibration(run, "Scene") is None
    assert run.state == "done"
    assert same_mounts(common.panel_mounts(source, package.layout), run.result.mounts)


def wii_calibration(scene, path, serials):
    """A finished Wii Remote calibration: the routine's readings (a recording stands in for
    the remotes, which cannot do the poses) and the serials of the remotes that fed each
    sensor."""
    source, package = scene.source, scene.package
    source.kind = 'WII'
    run = CalibrationRun(ReplaySource(str(path), layout=package.layout, realtime=False), package,
                         guided=False, serials=lambda: serials, key="wii").start()
    run.poll()
    runtime.state.calibration = run
    return calibration_operators.finish_calibration(bpy.context.scene, run), run


def test_wii_mounts_are_kept_per_remote_serial_through_the_assignment(scene):
    source, package = scene.source, scene.package
    path = routine_csv(package, turned_about_limbs(package.layout, 90.0), "cal-wii.csv")
    serials = {name: SERIALS[i // 2] for i, name in enumerate(package.layout.names)}
    (kind, _), run = wii_calibration(scene, path, serials)
    assert kind == {'INFO'}
    rows = source.sensors
    assert [row.serial for row in rows] == [serials[row.name] for row in rows]  # pinned
    assert rows[0].mount_key == f"wii {SERIALS[0]} wiimote"
    assert same_mounts(common.panel_mounts(source, package.layout), run.result.mounts)

    saved = temp_dir() / "calibrated-assignment.json"
    assert bpy.ops.lowcost_mocap.assignment_save(filepath=str(saved)) == {'FINISHED'}
    assert bpy.ops.lowcost_mocap.devices_default_assignment() == {'FINISHED'}  # starts over: none
    assert common.panel_mounts(source, package.layout) is None
    assert bpy.ops.lowcost_mocap.assignment_load(filepath=str(saved)) == {'FINISHED'}
    assert same_mounts(common.panel_mounts(source, package.layout), run.result.mounts)

    rows[0].remote = 3  # the remote scanned as another player keeps its calibration ...
    rows[0].serial = SERIALS[0]
    assert common.row_mount(source, rows[0]) is not None
    rows[2].remote, rows[2].serial = 4, SERIALS[3]  # ... remotes moved to other limbs do not
    rows[6].remote, rows[6].serial = 2, SERIALS[1]
    rows[4].accelerometer, rows[5].accelerometer = 'nunchuk', 'wiimote'  # nor the Nunchuk
    mounts = common.panel_mounts(source, package.layout)
    assert mounts.names == ["left_forearm", "left_upper_arm", "right_upper_arm", "right_thigh"]
    session = live_operators.build_session(bpy.context)  # Live from the remotes: those four
    assert session.mounting.mounts == mounts

    broken = temp_dir() / "other-model-assignment.json"
    broken.write_text(saved.read_text().replace('"bone": "LeftForeArm"', '"bone": "Head"'))
    with pytest.raises(RuntimeError, match=r"other-model-assignment.json: sensor "
                                           r"'left_forearm' was calibrated on bone 'Head'"):
        bpy.ops.lowcost_mocap.assignment_load(filepath=str(broken))


def test_a_recorded_take_keeps_raw_readings_and_its_mounts_and_bake_picks_them_up(scene):
    source, package = scene.source, scene.package
    turned = turned_about_limbs(package.layout, 90.0)
    source.kind = 'FILE'
    source.calibration_file = str(routine_csv(package, turned, "cal-rec.csv"))
    assert bpy.ops.lowcost_mocap.calibrate() == {'FINISHED'}
    mounts = runtime.state.calibration.result.mounts
    take, frames = take_csv(package, turned, "rec-source.csv")
    source.sensor_file = str(take)
    clock = Clock()
    session = live_operators.build_session(bpy.context)
    session.source = ReplaySource(str(take), layout=package.layout, clock=clock)
    session.start()
    session.tick()
    csv_path = temp_dir() / "Turned-take.csv"
    csv_path.unlink(missing_ok=True)
    recorder = session.start_recording(csv_path, "Turned", scene_fps=60.0, start_frame=1)
    assert recorder.mounts_path == mounts_path(csv_path)
    assert same_mounts(Mounts.load(mounts_path(csv_path), package.layout), mounts)  # at once
    for _ in range(20):
        clock.now += 3 / 60.0
        session.tick()
    action = live_operators.stop_recording(session)
    session.stop()
    written = read_sensor_csv(csv_path, layout=package.layout)
    np.testing.assert_allclose(written.frames, frames[1:1 + len(written.frames)], atol=1e-6)

    settings = scene.settings  # Bake of the take's CSV: its own mounts, the same action
    settings.bake.input = 'FILE'
    settings.bake.sensor_file = str(csv_path)
    settings.bake.action_name = "Baked"
    bpy.context.scene.render.fps = 60  # the take was recorded at 60 fps from frame 1
    labels = PanelRecorder()
    panels.VIEW3D_PT_mocap_bake.draw(SimpleNamespace(layout=labels), bpy.context)
    assert "Mounts: Turned-take.mounts.json, the take's own" in labels.labels
    assert run_bake() == {'FINISHED'}
    baked = bpy.data.actions["Baked"]
    for bone in session.retargeter.bone_names:
        _, recorded = keying.read_rotation_keys(action, bone)
        _, from_csv = keying.read_rotation_keys(baked, bone)
        assert np.all(np.abs(np.sum(recorded * from_csv, axis=-1)) > 1 - 1e-5)

    retargeter = rig.retargeter_for(settings.rig.armature, package, common.bone_map(bpy.context))
    live = RootMotionSynthesizer(package).run(written.frames)
    unmounted = retargeter.local_rotations(live.poses)
    _, from_csv = keying.read_rotation_keys(baked, retargeter.bone_names[3])
    assert not np.allclose(np.abs(np.sum(unmounted[:, 3] * from_csv, axis=-1)), 1.0, atol=1e-3)

    chosen = temp_dir() / "chosen-mounts.json"
    Mounts([mounts.get("left_shin")]).save(chosen)  # the user's file wins over the take's
    settings.bake.mounts_file = str(chosen)
    assert take_mounts(csv_path, package.layout, chosen)[0].names == ["left_shin"]
    settings.bake.action_name = "Chosen"
    assert run_bake() == {'FINISHED'}
    settings.bake.mounts_file = str(temp_dir() / "no-such-mounts.json")
    with pytest.raises(RuntimeError, match="mounts file not found"):
        bpy.ops.lowcost_mocap.bake()


def test_calibration_runtime_state_is_never_saved_in_the_blend(scene):
    source, package = scene.source, scene.package
    source.kind = 'FILE'
    source.calibration_file = str(routine_csv(package, package.layout, "cal-trained.csv"))
    assert bpy.ops.lowcost_mocap.calibrate() == {'FINISHED'}
    assert runtime.state.calibration is not None
    blend = temp_dir() / "calibrated.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert runtime.state.calibration is None  # the run and its report are gone
    source = bpy.context.scene.lowcost_mocap.source
    assert common.panel_mounts(source, package.layout) is not None  # the mounts are settings
    labels = draw_source_panel().labels
    assert "Calibrated (kept with the sensors):" in labels and "left_forearm" in labels


def test_the_strapping_guide_names_every_sensors_place_beside_its_picture(scene):
    closed = draw_source_panel().labels
    assert "Strapping Guide" in closed and "1. left_forearm: remote 1" not in closed
    scene.source.show_strapping = True  # opened
    scene.source.sensors[4].remote = 2  # the remote the row says
    recorder = draw_source_panel()
    labels = recorder.labels
    text = " ".join(labels)
    previews = runtime.state.previews  # the pictures (drawn where there is a GPU)
    assert {"strapping"} | {f"strapping-{n}" for n in range(1, 9)} <= set(previews.keys())
    for index, name in enumerate(scene.package.layout.names):
        assert f"{index + 1}. {name}: remote {2 if index == 4 else index // 2 + 1}" in labels
    assert "Wii Remote on the back of the left forearm" in text
    assert "stick out, cable end toward the knee" in text
    assert all(len(label) <= panels.DEFAULT_LINE_CHARS for label in labels)


def test_unregistering_during_a_calibration_stops_its_source(scene):
    scene.source.kind = 'SIMULATED'
    run = calibration_operators.start_calibration(bpy.context)
    addon.unregister()
    assert run.state == "cancelled" and runtime.state.calibration is None
    addon.register()  # for the fixture's own unregister


def test_the_live_panel_says_which_mounts_live_uses(scene):
    source, package = scene.source, scene.package
    source.kind = 'FILE'
    source.sensor_file = str(small_model_files()[1])
    session = live_operators.build_session(bpy.context)
    runtime.state.live = session
    try:
        recorder = PanelRecorder()
        panels.VIEW3D_PT_mocap_live.draw(SimpleNamespace(layout=recorder), bpy.context)
        assert "Mounts: none (used as strapped)" in recorder.labels
        session.mounting = Mounting(package.layout, Mounts([]), "the calibration")
        recorder = PanelRecorder()
        panels.VIEW3D_PT_mocap_live.draw(SimpleNamespace(layout=recorder), bpy.context)
        assert "Mounts: the calibration" in recorder.labels
        live_operators.end_live("the replay ended", ended=True)  # the ended box says it too
        recorder = PanelRecorder()
        panels.VIEW3D_PT_mocap_live.draw(SimpleNamespace(layout=recorder), bpy.context)
        assert "Ended: the replay ended" in recorder.labels
        assert "Mounts: the calibration" in recorder.labels
    finally:
        runtime.state.live = None
        runtime.state.ended = None
