"""Device operators: scan for Wii Remotes, assign their accelerometers to the model's sensors,
save and load the assignment.

A Scan (the core's :class:`~mocap_core.devices.scan.RemoteScan`) opens every remote found on a
short-lived reader to learn its extension and battery; a ``bpy.app.timers`` function waits for
the handshakes (the interface stays responsive); while live from Wii Remotes it shows the live
reader's remotes instead. Sensor rows are pinned to the serial number of the remote at their
player number when the Scan saw one (:meth:`SensorAssignment.pinned`), so the assignment
survives another connection order.
"""

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ...mocap_core import (RemoteScan, SensorAssignment, WiiSource, live_remotes,
                           scanned_remotes)
from .. import runtime
from ..scene_setup import absolute, current_model, show_default_assignment
from .common import (UserError, missing_model, model_package, poll_needs, push_undo,
                     redraw_sidebar, reports_errors, sensor_assignment, set_row_mount, settings)

#: How often a Scan checks the handshakes, s.
SCAN_POLL_INTERVAL_S = 0.1


def missing_rows(context):
    """The tooltip of a button that needs the model's sensor rows (None: there are some)."""
    if not len(settings(context).source.sensors):
        return "No sensors to assign yet: Scan, or Default Assignment (the model's sensors)"
    return None


def show_remotes(remotes, message):
    """Keep what a Scan found for the Source panel (runtime state): ``remotes`` (the
    ScannedRemote list) and ``message`` (text, "" for none)."""
    runtime.state.remotes = remotes
    runtime.state.scan_message = message


def apply_assignment(source_settings, assignment):
    """Set the sensor rows named by ``assignment``'s entries: a serial entry takes the player
    number the last Scan gave that serial (its row keeps the serial either way); a player entry
    is pinned to that player's serial when known; an entry's mount is kept on its row for that
    remote (a row without one keeps its own, void if another device feeds it now). Every entry
    must name a row."""
    rows = {row.name: row for row in source_settings.sensors}
    players = runtime.state.scanned_players()
    for entry in assignment.entries:
        row = rows[entry.sensor]
        row.accelerometer = entry.accelerometer
        if isinstance(entry.remote, str):
            row.remote = players.get(entry.remote, row.remote)
            row.serial = entry.remote
        else:
            row.remote = entry.remote
        if entry.mount is not None:
            set_row_mount(source_settings, row, entry.mount, 'WII')


def pin_to_serials(source_settings):
    """Pin every sensor row to the serial of the remote at its player number (last Scan); a row
    already pinned to a serial the Scan saw follows that remote to its new player number."""
    serials_by_slot = {player - 1: serial for serial, player in
                       runtime.state.scanned_players().items()}
    apply_assignment(source_settings, sensor_assignment(source_settings).pinned(serials_by_slot))


def start_scan(context):
    """Begin a Scan for the Source panel; returns the RemoteScan, or None when it is complete
    already (live from Wii Remotes, or nothing found)."""
    source_settings = settings(context).source
    live = runtime.state.live
    if live is not None and isinstance(live.source, WiiSource):
        show_remotes(*live_remotes(live.source))
        return None
    if not len(source_settings.sensors):
        show_default_assignment(source_settings, model_package(context).layout)
    scan = RemoteScan().start()
    if not scan.found:
        show_remotes([], scan.message())
        return None
    runtime.state.scan = scan
    return scan


def finish_scan(scene, scan):
    """Close the Scan's remotes, list them and pin the sensor rows to their serials."""
    source_settings = scene.lowcost_mocap.source
    statuses = scan.stop()
    runtime.state.scan = None
    show_remotes(scanned_remotes(scan.found, statuses), scan.message())
    if len(source_settings.sensors):
        pin_to_serials(source_settings)


def poll_scan(scan, scene_name):
    """The Scan's timer: when the handshakes are done, list the remotes. Returns the next
    interval, or None to stop."""
    if runtime.state.scan is not scan:  # stopped meanwhile (a file load, disabled)
        return None
    if not scan.finished:
        return SCAN_POLL_INTERVAL_S
    scene = bpy.data.scenes.get(scene_name) or bpy.context.scene
    finish_scan(scene, scan)
    print(f"Low-Cost Mocap: scan: {scan_report()[1]}", flush=True)
    push_undo("Scan")  # the rows were pinned to the serials found: a step of their own
    redraw_sidebar()
    return None


def scan_report():
    """``(report type, one line)`` for the operator's report after a Scan: what was found and
    the first line of the Scan's message (the Source panel copies the whole of it)."""
    found = len(runtime.state.remotes or ())
    message = runtime.state.scan_message.strip()
    first = message.splitlines()[0] if message else ""
    more = " (Source panel: Copy Setup Steps)" if len(message.splitlines()) > 1 else ""
    if not found:
        return {'WARNING'}, first + more
    text = f"found {found} Wii Remote(s)"
    if first:
        return {'WARNING'}, f"{text}: {first}{more}"
    return {'INFO'}, text


class LOWCOST_MOCAP_OT_devices_scan(bpy.types.Operator):
    """Look for paired Wii Remotes (Bluetooth HID) and read their extension and battery"""

    bl_idname = "lowcost_mocap.devices_scan"
    bl_label = "Scan"

    @classmethod
    def poll(cls, context):
        if runtime.state.scanning:
            cls.poll_message_set("A Scan is running")
            return False
        return poll_needs(cls, context, missing_model)

    @reports_errors
    def execute(self, context):
        scan = start_scan(context)
        if scan is None:
            self.report(*scan_report())
            return {'FINISHED'}
        scene_name = context.scene.name
        runtime.state.start_timer(lambda: poll_scan(scan, scene_name),
                                first_interval=SCAN_POLL_INTERVAL_S)
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_devices_default_assignment(bpy.types.Operator):
    """Assign player k+1's remote to sensors 2k (its own accelerometer) and 2k+1 (Nunchuk)"""

    bl_idname = "lowcost_mocap.devices_default_assignment"
    bl_label = "Default Assignment"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_model)

    @reports_errors
    def execute(self, context):
        show_default_assignment(settings(context).source, model_package(context).layout)
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_assignment_save(bpy.types.Operator, ExportHelper):
    """Save which remote and accelerometer feeds each sensor (.json, pinned by serial when known)"""

    bl_idname = "lowcost_mocap.assignment_save"
    bl_label = "Save Assignment"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_rows)

    def invoke(self, context, event):
        self.filepath = settings(context).source.assignment_path or "sensor_assignment.json"
        return super().invoke(context, event)

    @reports_errors
    def execute(self, context):
        source_settings = settings(context).source
        assignment = sensor_assignment(source_settings)
        assignment.sensor_index([row.name for row in source_settings.sensors])
        path = absolute(self.filepath)
        assignment.save(path)
        source_settings.assignment_path = self.filepath
        self.report({'INFO'}, f"saved the sensor assignment to {path}")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_assignment_load(bpy.types.Operator, ImportHelper):
    """Load a sensor assignment (.json) onto the model's sensors"""

    bl_idname = "lowcost_mocap.assignment_load"
    bl_label = "Load Assignment"
    bl_options = {'REGISTER', 'UNDO'}

    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_rows)

    @reports_errors
    def execute(self, context):
        source_settings = settings(context).source
        names = [row.name for row in source_settings.sensors]
        if not names:
            raise UserError("no sensors to assign: load a model first (Model panel)")
        path = absolute(self.filepath)
        package = current_model(settings(context))  # with a model, its bones check the mounts
        layout = package.layout if package is not None else names
        apply_assignment(source_settings, SensorAssignment.load(path, layout))
        source_settings.assignment_path = self.filepath
        self.report({'INFO'}, f"loaded the sensor assignment {path}")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_copy_text(bpy.types.Operator):
    """Copy the whole message, with its setup steps and commands, to the clipboard"""

    bl_idname = "lowcost_mocap.copy_text"
    bl_label = "Copy Setup Steps"
    bl_options = {'INTERNAL'}

    text: StringProperty(name="Text", description="What is copied", options={'SKIP_SAVE'})

    def execute(self, context):
        context.window_manager.clipboard = self.text
        self.report({'INFO'}, f"copied {len(self.text.splitlines())} lines to the clipboard")
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_devices_scan, LOWCOST_MOCAP_OT_copy_text,
           LOWCOST_MOCAP_OT_devices_default_assignment, LOWCOST_MOCAP_OT_assignment_save,
           LOWCOST_MOCAP_OT_assignment_load)
