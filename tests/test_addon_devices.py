"""The Source panel's Wii Remotes against simulated remotes: Scan (remote list, setup hints),
serial pinning, assignment save / load through the operators, live sensor status and warnings,
and what the panel draws."""

import json
import time
from types import SimpleNamespace

import pytest

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import PanelRecorder, cmu_rig, empty_scene, import_addon, small_model_files, \
    temp_dir
from fake_wiimote import FakeHidModule, SimulatedRemote

addon = import_addon()
import bpy  # noqa: E402

from lowcost_mocap.addon import panels, runtime  # noqa: E402
from lowcost_mocap.addon.operators import devices  # noqa: E402
from lowcost_mocap.addon.operators import live as live_operators  # noqa: E402
from lowcost_mocap.mocap_core.devices import hid_transport  # noqa: E402

SERIALS = ("00:1f:32:00:00:01", "00:1f:32:00:00:02")
RECEIVER = dict(path=b"/dev/hidraw9", vendor_id=0x046D, product_id=0xC52B,
                product_string="Receiver")


def draw_source_panel():
    recorder = PanelRecorder()
    panels.VIEW3D_PT_mocap_source.draw(SimpleNamespace(layout=recorder), bpy.context)
    return recorder


def wait_until(condition, timeout=5.0):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("condition not reached in time")
        time.sleep(0.01)


def fleet(**second_options):
    return [SimulatedRemote(serial=SERIALS[0], path=b"/dev/hidraw0", data_period=0.01),
            SimulatedRemote(serial=SERIALS[1], path=b"/dev/hidraw1", data_period=0.01,
                            **second_options)]


@pytest.fixture
def scene(monkeypatch):
    """Registered add-on with the small model loaded (8 sensor rows, source Wii Remotes);
    ``use(module)`` makes the fake hidapi module the backend. Everything is unregistered and
    stopped at the end."""
    empty_scene()
    addon.register()
    settings = bpy.context.scene.lowcost_mocap
    settings.model.filepath = str(small_model_files()[0])
    settings.source.kind = 'WII'
    assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}

    def use(module):
        monkeypatch.setattr(hid_transport, "load_backend", lambda: module)
        return module

    yield SimpleNamespace(settings=settings, source=settings.source, use=use)
    addon.unregister()
    assert not any(cls.is_registered for cls in addon.CLASSES)
    assert runtime.state.live is None


def run_scan(context):
    """Start a Scan through its operator and call its timer function (timers never fire in
    background mode) until it stops -> the Scan's report."""
    assert bpy.ops.lowcost_mocap.devices_scan() == {'FINISHED'}  # returns: a timer polls it
    scan = runtime.state.scan
    assert scan is not None and runtime.state.scanning
    assert not bpy.ops.lowcost_mocap.devices_scan.poll()
    deadline = time.monotonic() + 600.0  # a hang guard
    while devices.poll_scan(scan, context.scene.name) is not None:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert not runtime.state.scanning
    return [devices.scan_report()]


def test_scan_without_remotes_shows_the_setup_hints(scene):
    scene.use(FakeHidModule([], others=[RECEIVER]))
    assert bpy.ops.lowcost_mocap.devices_scan() == {'FINISHED'}
    message = runtime.state.scan_message
    assert message == hid_transport.no_remotes_message([RECEIVER])
    assert "046D:C52B Receiver" in message and "blacklist hid_wiimote" in message
    assert hid_transport.UDEV_RULE.splitlines()[0] in message
    assert devices.scan_report() == (
        {'WARNING'}, message.splitlines()[0] + " (Source panel: Copy Setup Steps)")
    assert runtime.state.remotes == []

    drawn = draw_source_panel()
    assert "Wii Remotes found: 0" in drawn.labels
    assert {"lowcost_mocap.devices_scan", "lowcost_mocap.assignment_save", "lowcost_mocap.assignment_load"} <= \
        set(drawn.operators)
    start = next(i for i, line in enumerate(drawn.labels) if line.startswith("No Wii Remotes"))
    status = drawn.labels[start:start + 2]  # a short status, not the 40 lines of the hints
    assert " ".join(" ".join(status).split()) == message.splitlines()[0]
    assert not any("udevadm" in line or "blacklist" in line for line in drawn.labels)
    copy = drawn.operator_properties[drawn.operators.index("lowcost_mocap.copy_text")]
    assert copy.text == message  # the button copies every setup step and command
    assert bpy.ops.lowcost_mocap.copy_text(text=message) == {'FINISHED'}


def test_wrapped_lines_keep_indentation_and_every_word():
    text = "Linux setup:\n  1. a long line " + "word " * 30 + "\n\n     echo x | sudo tee /y"
    lines = panels.wrapped_lines(text, 30)
    assert all(len(line) <= 30 for line in lines)
    assert lines[0] == "Linux setup:" and lines[1].startswith("  1. a long")
    assert all(line.startswith("  ") for line in lines[1:])
    assert lines[-1] == "     echo x | sudo tee /y"
    assert " ".join(text.split()) == " ".join(" ".join(lines).split())


def test_scan_lists_the_remotes_and_pins_the_sensor_rows_to_their_serials(scene):
    module = scene.use(FakeHidModule(fleet(nunchuk=False, battery=0x64)))
    reports = run_scan(bpy.context)
    assert reports == [({'INFO'}, "found 2 Wii Remote(s)")]
    remotes = runtime.state.remotes
    assert [r.serial for r in remotes] == list(SERIALS) and [r.player for r in remotes] == [1, 2]
    assert [r.path for r in remotes] == ["/dev/hidraw0", "/dev/hidraw1"]
    assert [r.extension for r in remotes] == ["nunchuk", "none"]
    assert remotes[0].battery == pytest.approx(0xC0 / 0xC8)
    assert remotes[1].battery == pytest.approx(0x64 / 0xC8)
    assert all(r.connected for r in remotes) and runtime.state.scan_message == ""
    assert module.opened and all(device.closed for device in module.opened)  # scan closed them

    rows = scene.source.sensors
    assert [row.remote for row in rows] == [1, 1, 2, 2, 3, 3, 4, 4]
    assert [row.serial for row in rows] == [SERIALS[0]] * 2 + [SERIALS[1]] * 2 + [""] * 4
    rows[6].remote = 2  # choosing a scanned player pins the row to its serial
    assert rows[6].serial == SERIALS[1]
    rows[6].remote = 4
    assert rows[6].serial == ""

    drawn = draw_source_panel()
    assert "Wii Remotes found: 2" in drawn.labels
    assert f"Player 1: {SERIALS[0]}" in drawn.labels and f"Player 2: {SERIALS[1]}" in drawn.labels
    assert "/dev/hidraw0, Nunchuk, battery 96%" in drawn.labels
    assert "/dev/hidraw1, none, battery 50%" in drawn.labels
    assert drawn.labels.count(SERIALS[0]) == 2  # the pinned sensor rows show their serial


def test_unregistering_during_a_scan_closes_the_remotes(scene):
    module = scene.use(FakeHidModule(fleet()))
    scan = devices.start_scan(bpy.context)
    assert runtime.state.scan is scan and module.opened
    runtime.state.shutdown()
    assert runtime.state.scan is None
    assert all(device.closed for device in module.opened)


def test_assignment_round_trip_through_the_operators_follows_the_serials(scene):
    module = scene.use(FakeHidModule(fleet()))
    run_scan(bpy.context)
    rows = scene.source.sensors
    rows[0].accelerometer, rows[1].accelerometer = 'nunchuk', 'wiimote'  # strapped the other way
    rows[5].remote, rows[7].remote = 4, 3  # the thighs' Nunchuks swapped
    saved = [(row.name, row.remote, row.serial, row.accelerometer) for row in rows]
    path = temp_dir() / "assignment.json"
    assert bpy.ops.lowcost_mocap.assignment_save(filepath=str(path)) == {'FINISHED'}
    document = json.loads(path.read_text())
    assert document["format"] == "mocap-sensor-assignment"
    assert [e["remote"] for e in document["sensors"]] == [SERIALS[0]] * 2 + [SERIALS[1]] * 2 \
        + [3, 4, 4, 3]
    assert document["sensors"][0] == {"sensor": rows[0].name, "remote": SERIALS[0],
                                      "accelerometer": "nunchuk"}

    assert bpy.ops.lowcost_mocap.devices_default_assignment() == {'FINISHED'}
    assert rows[0].accelerometer == 'wiimote' and rows[7].remote == 4
    assert bpy.ops.lowcost_mocap.assignment_load(filepath=str(path)) == {'FINISHED'}
    assert [(row.name, row.remote, row.serial, row.accelerometer) for row in rows] == saved
    assert scene.source.assignment_path == str(path)

    module.remotes.reverse()  # the remotes connect the other way round: players swap
    run_scan(bpy.context)
    assert [r.serial for r in runtime.state.remotes] == [SERIALS[1], SERIALS[0]]
    assert [row.remote for row in rows][:4] == [2, 2, 1, 1]  # the rows followed their serials
    assert [row.serial for row in rows][:4] == [SERIALS[0]] * 2 + [SERIALS[1]] * 2
    assert bpy.ops.lowcost_mocap.assignment_load(filepath=str(path)) == {'FINISHED'}
    assert [row.remote for row in rows][:4] == [2, 2, 1, 1]


def test_assignment_load_and_save_report_bad_input(scene):
    bad = temp_dir() / "bad-assignment.json"
    bad.write_text(json.dumps({"format": "mocap-sensor-assignment", "version": 1, "sensors": [
        {"sensor": scene.source.sensors[0].name, "remote": 7, "accelerometer": "wiimote"}]}))
    with pytest.raises(RuntimeError, match=r"bad-assignment.json: sensors\[0\].remote"):
        bpy.ops.lowcost_mocap.assignment_load(filepath=str(bad))
    unknown = temp_dir() / "unknown-sensor.json"
    unknown.write_text(json.dumps({"format": "mocap-sensor-assignment", "version": 1,
                                   "sensors": [{"sensor": "tail", "remote": 1,
                                                "accelerometer": "wiimote"}]}))
    with pytest.raises(RuntimeError, match="unknown-sensor.json.*'tail' is not in the layout"):
        bpy.ops.lowcost_mocap.assignment_load(filepath=str(unknown))
    scene.source.sensors[1].remote = 1
    scene.source.sensors[1].accelerometer = 'wiimote'  # the same accelerometer twice
    with pytest.raises(RuntimeError, match="assigned twice"):
        bpy.ops.lowcost_mocap.assignment_save(filepath=str(temp_dir() / "never-written.json"))
    assert not (temp_dir() / "never-written.json").exists()


def test_live_rows_show_connection_rate_battery_and_the_warnings(scene):
    scene.use(FakeHidModule(fleet(nunchuk=False, battery=0x10)))
    scene.settings.rig.armature = cmu_rig()
    assert bpy.ops.lowcost_mocap.load_model() == {'FINISHED'}  # fills the bone map
    session = runtime.state.live = live_operators.build_session(bpy.context)
    try:
        session.start()
        def rows():
            status = runtime.state.sensor_status
            return [status[row.name] for row in scene.source.sensors] if status else []

        def updated():
            runtime.state.status_shown_at = 0.0
            live_operators.tick(bpy.context)
            shown = rows()
            return (shown and shown[0].rate_hz > 50 and not shown[0].stale
                    and not shown[2].stale and shown[3].stale
                    and any("battery low" in m for m in session.source.messages()))

        wait_until(updated)
        shown = rows()
        assert all(row.connected for row in shown[:4])
        assert not any(row.connected for row in shown[4:])
        assert not shown[0].stale and not shown[1].stale and not shown[2].stale
        assert shown[0].battery == pytest.approx(0xC0 / 0xC8)
        assert shown[2].battery == pytest.approx(0x10 / 0xC8)
        assert shown[4].battery is None and shown[4].rate_hz == 0.0
        messages = session.source.messages()
        assert f"remote 2 ({SERIALS[1]}) has no Nunchuk plugged in, but the sensor layout " \
               "needs one" in messages

        drawn = draw_source_panel()
        joined = " ".join(drawn.labels)
        for message in messages:
            assert " ".join(message.split()) in " ".join(joined.split())
        assert any(label.startswith("fresh, ") and "battery 96%" in label
                   for label in drawn.labels)
        assert any("stale, " in label for label in drawn.labels)
        assert sum("not connected, 0 Hz, battery ?" in label for label in drawn.labels) == 4

        assert devices.start_scan(bpy.context) is None  # while live: the live reader's remotes
        assert [r.serial for r in runtime.state.remotes] == list(SERIALS)
        assert [r.extension for r in runtime.state.remotes] == ["nunchuk", "none"]
    finally:
        session.stop()
        runtime.state.live = None
