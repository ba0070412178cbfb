"""Runtime state stays out of the .blend: a file saved mid-training, mid-scan and live, opened
again, shows nothing running; a training whose file was replaced ends cleanly; a file load
clears the last file's messages but for what the load itself ended."""

import json
import os
import subprocess
import sys
from types import SimpleNamespace

from addon_support import registered, remove_addon_temp_dir  # noqa: F401  (fixtures)
from addon_support import (REPO_ROOT, PanelRecorder, empty_scene, import_addon, shortest_takes,
                           small_model_files, temp_dir)
from fake_wiimote import FakeHidModule, SimulatedRemote

addon = import_addon()
import bpy  # noqa: E402

from lowcost_mocap.addon import panels, properties, runtime  # noqa: E402
from lowcost_mocap.addon.operators import devices  # noqa: E402
from lowcost_mocap.addon.operators import model as model_operators  # noqa: E402
from lowcost_mocap.addon.operators.common import show_sensor_status  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.mocap_core import ScannedRemote, SensorStatus, TrainingJob  # noqa: E402
from lowcost_mocap.mocap_core.devices import hid_transport  # noqa: E402

#: What the add-on kept in the .blend before this state became runtime state.
RUNTIME_NAMES = {"training", "progress", "status", "scanning", "scanned", "scan_message",
                 "remotes", "connected", "stale", "battery", "battery_low", "rate_hz"}

#: Run in a new process: register the add-on, open the file, report what the panels show.
REOPEN = """
import json, os, sys
sys.path[:0] = [{tests!r}, {scripts!r}]
from addon_support import PanelRecorder, import_addon
addon = import_addon()
import bpy
from types import SimpleNamespace
addon.register()
bpy.ops.wm.open_mainfile(filepath={blend!r})
from lowcost_mocap.addon import panels, runtime
from lowcost_mocap.addon.operators import devices, model
recorder = PanelRecorder()
for panel in (panels.VIEW3D_PT_mocap_model, panels.VIEW3D_PT_mocap_source):
    panel.draw(SimpleNamespace(layout=recorder), bpy.context)
print(json.dumps({{"training": runtime.state.training is not None,
                   "scanning": runtime.state.scanning, "drawn": recorder.drawn,
                   "texts": recorder.operator_texts,
                   "train_poll": model.LOWCOST_MOCAP_OT_train_default_model.poll(bpy.context),
                   "scan_poll": devices.LOWCOST_MOCAP_OT_devices_scan.poll(bpy.context),
                   "kind": bpy.context.scene.lowcost_mocap.source.kind,
                   "serials": [r.serial for r in bpy.context.scene.lowcost_mocap.source.sensors]}}))
sys.stdout.flush()
addon.unregister()
os._exit(0)
"""


def test_settings_hold_no_runtime_state():
    """No settings group has a property for it, so nothing of it can be saved."""
    for group in properties.CLASSES:
        names = set(group.__annotations__)  # declared properties (no RNA: unregistered here)
        assert not names & RUNTIME_NAMES, (group.__name__, names & RUNTIME_NAMES)


def test_a_file_saved_mid_training_mid_scan_and_live_reopens_with_nothing_running(monkeypatch):
    empty_scene()
    addon.register()
    job = scan = None
    try:
        settings = bpy.context.scene.lowcost_mocap
        settings.model.filepath = str(small_model_files()[0])
        assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}
        settings.source.kind = 'WII'
        remote = SimulatedRemote(serial="00:1f:32:00:00:01", path=b"/dev/hidraw0")
        monkeypatch.setattr(hid_transport, "load_backend", lambda: FakeHidModule([remote]))
        scan = devices.start_scan(bpy.context)
        job = model_operators.start_job(bpy.context, TrainingJob(
            shortest_takes(2), "knn", {}, temp_dir() / "mid-training.npz"))
        devices_seen = [SensorStatus(row.name, True, False, 0.9, 60.0)
                        for row in settings.source.sensors]
        show_sensor_status(devices_seen)
        settings.source.sensors[0].serial = "00:1f:32:00:00:01"  # a setting: it is kept
        assert runtime.state.scanning and runtime.state.training is not None
        recorder = PanelRecorder()
        panels.VIEW3D_PT_mocap_model.draw(SimpleNamespace(layout=recorder), bpy.context)
        panels.VIEW3D_PT_mocap_source.draw(SimpleNamespace(layout=recorder), bpy.context)
        assert "progress" in recorder.drawn and "Scanning..." in recorder.operator_texts

        blend = temp_dir() / "mid-training.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blend))

        reopened = subprocess.run(
            [sys.executable, "-c", REOPEN.format(tests=str(REPO_ROOT / "tests"),
                                                 scripts=str(REPO_ROOT / "scripts"),
                                                 blend=str(blend))],
            capture_output=True, text=True, timeout=120,
            env={**os.environ, "BLENDER_USER_RESOURCES": str(temp_dir() / "reopen-user")})
        assert reopened.returncode == 0, reopened.stderr
        shown = json.loads(reopened.stdout.strip().splitlines()[-1])
        assert shown["kind"] == 'WII' and shown["serials"][0] == "00:1f:32:00:00:01"
        assert not shown["training"] and not shown["scanning"]
        assert shown["train_poll"] and shown["scan_poll"]
        assert "progress" not in shown["drawn"] and "Scanning..." not in shown["texts"]
        assert "Scan" in shown["texts"]
    finally:
        if scan is not None:
            scan.stop()
            runtime.state.scan = None
        if job is not None:
            job.join(600)
        runtime.state.training = None
        addon.unregister()


def test_opening_a_file_stops_a_training_and_frees_the_train_buttons(registered):
    """Opening another file cancels the training (its model would be loaded into the old
    file's settings): its child process is stopped, no model file is written, its timer stops,
    and the new file's Model panel says why."""
    output = temp_dir() / "unwatched.npz"
    job = model_operators.start_job(bpy.context, TrainingJob(shortest_takes(2), "knn", {},
                                                             output))
    runtime.state.model_status = "training: reading data"
    bpy.ops.wm.read_homefile(use_empty=True)
    assert job.finished and job.cancelled and job.process.returncode is not None
    assert model_operators.poll_training(job, "Scene") is None  # its timer stops
    assert runtime.state.training is None and model_operators.LOWCOST_MOCAP_OT_train_default_model.poll(
        bpy.context)
    assert runtime.state.model_status == "training cancelled: another file was opened"
    assert not output.exists() and bpy.context.scene.lowcost_mocap.model.filepath == ""


def test_a_file_load_clears_the_last_files_messages(registered):
    runtime.state.model_status = "knn model, 21 joints, 8 sensors"
    runtime.state.bake_status = "baked take.csv into 'Mocap'"
    runtime.state.live_ran = True
    runtime.state.ended = live_operators.EndedRun("Stop Live was pressed", None)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert runtime.state.model_status == "" and runtime.state.bake_status == ""
    assert runtime.state.ended is None and not runtime.state.live_ran


def test_unregister_forgets_the_runtime_state(registered):
    runtime.state.remotes = [ScannedRemote(serial="x", path="/dev/hidraw0", player=1)]
    runtime.state.scan_message = "hints"
    runtime.state.model_status = "knn model"
    runtime.state.sensor_status = {"left_forearm": SensorStatus("left_forearm", True, False,
                                                                None, 60.0)}
    runtime.state.shutdown()
    assert runtime.state.remotes is None and runtime.state.scan_message == ""
    assert runtime.state.model_status == "" and runtime.state.sensor_status == {}
