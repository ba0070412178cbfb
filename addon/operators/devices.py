"""Device operators: scan for Wii Remotes, assign their accelerometers to the model's sensors,
save and load the assignment.

A Scan opens every remote found on a short-lived reader (:class:`RemoteScan`) to learn its
extension and battery, and waits for the handshakes from a timer (the interface stays
responsive); while live from Wii Remotes it shows the live reader's remotes instead. Sensor rows
are pinned to the serial number of the remote at their player number when the Scan saw one
(:meth:`SensorAssignment.pinned`), so the assignment survives another connection order.
"""

import time

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ...mocap_core.devices.assignment import SensorAssignment
from ...mocap_core.devices.hid_transport import find_remotes, no_remotes_message
from ...mocap_core.devices.reader import WiimoteReader
from ...mocap_core.devices.sources import WiiSource
from .. import runtime
from .common import (UserError, absolute, model_package, redraw_sidebar, reports_errors,
                     sensor_assignment, set_row_mount, settings, show_default_assignment)

#: How long a Scan waits for the remotes' handshakes (extension, battery), s.
SCAN_TIMEOUT_S = 3.0
#: How often the Scan operator checks the handshakes, s.
SCAN_POLL_INTERVAL_S = 0.1


class RemoteScan:
    """Find the paired Wii Remotes and learn their extension and battery.

    :meth:`start` enumerates once and opens every remote found on a new
    :class:`~mocap_core.devices.reader.WiimoteReader` (``reader_options`` go to it; the hidapi
    backend is :func:`~mocap_core.devices.hid_transport.load_backend`'s unless ``backend`` is
    given); :attr:`finished` is True once every remote it opened finished its handshake or
    dropped, or ``timeout_s`` s (by ``clock``) after the start; :meth:`stop` closes them.
    """

    def __init__(self, timeout_s=SCAN_TIMEOUT_S, clock=time.monotonic, **reader_options):
        self.reader = WiimoteReader(**reader_options)
        self.timeout_s = timeout_s
        self.clock = clock
        self.found = []
        self._deadline = None

    def start(self):
        """Enumerate and open the remotes (returns at once); :class:`DeviceError` without
        hidapi. Returns self."""
        self._deadline = self.clock() + self.timeout_s
        self.reader.start()
        self.found = find_remotes(self.reader.last_enumeration)
        if not self.found:
            self.reader.stop()
        return self

    @property
    def finished(self):
        """True when there is nothing more to wait for."""
        if not self.found or self.clock() >= self._deadline:
            return True
        return all(status.settled or not status.connected for status in self.reader.remotes())

    def stop(self):
        """Close the remotes; returns their :class:`RemoteStatus` list (slot order) as it was
        just before."""
        statuses = self.reader.remotes()
        self.reader.stop()
        return statuses

    def message(self):
        """What to tell the user: the setup hints when no remote was found, the errors of the
        remotes that could not be opened, else ""."""
        if not self.found:
            hints = no_remotes_message(self.reader.last_enumeration)
            return "\n".join(self.reader.errors + [hints])
        return "\n".join(self.reader.errors)


def show_remotes(found, statuses, message):
    """Keep what a Scan found for the Source panel (runtime state): one
    :class:`~..runtime.ScannedRemote` per RemoteInfo ``found`` (enumeration), with the
    extension, battery and player of its RemoteStatus in ``statuses`` (matched by serial, else
    path); ``message`` (text, "" for none)."""
    by_serial = {status.serial: status for status in statuses}
    by_path = {status.path: status for status in statuses}
    remotes = []
    for info in found:
        status = by_serial.get(info.serial) if info.serial else by_path.get(info.display_path)
        remote = runtime.ScannedRemote(serial=info.serial, path=info.display_path)
        if status is not None:
            remote.player = status.slot + 1
            remote.connected = status.connected
            remote.extension = status.extension
            remote.battery = status.battery
            remote.battery_low = status.battery_low
        remotes.append(remote)
    runtime.state.remotes = remotes
    runtime.state.scan_message = message


def show_live_remotes(source):
    """Fill the remote list from a running WiiSource's reader (no second opening)."""
    found = find_remotes(source.reader.last_enumeration)
    show_remotes(found, source.reader.remotes(), "\n".join(source.messages()))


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
        show_live_remotes(live.source)
        return None
    if not len(source_settings.sensors) and settings(context).model.filepath:
        show_default_assignment(source_settings, model_package(context).layout)
    scan = RemoteScan().start()
    if not scan.found:
        show_remotes([], [], scan.message())
        return None
    runtime.state.scan = scan
    return scan


def finish_scan(context, scan):
    """Close the Scan's remotes, list them and pin the sensor rows to their serials."""
    source_settings = settings(context).source
    statuses = scan.stop()
    runtime.state.scan = None
    show_remotes(scan.found, statuses, scan.message())
    if len(source_settings.sensors):
        pin_to_serials(source_settings)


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

    _scan = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return not runtime.state.scanning

    @reports_errors
    def execute(self, context):
        self._scan = start_scan(context)
        if self._scan is None:
            self.report(*scan_report())
            return {'FINISHED'}
        wm = context.window_manager
        self._timer = wm.event_timer_add(SCAN_POLL_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type != 'TIMER' or not self._scan.finished:
            return {'PASS_THROUGH'}
        self._end(context)
        finish_scan(context, self._scan)
        self.report(*scan_report())
        redraw_sidebar(context)
        return {'FINISHED'}

    def cancel(self, context):
        self._end(context)
        self._scan.stop()
        runtime.state.scan = None

    def _end(self, context):
        context.window_manager.event_timer_remove(self._timer)
        self._timer = None


class LOWCOST_MOCAP_OT_devices_default_assignment(bpy.types.Operator):
    """Assign player k+1's remote to sensors 2k (its own accelerometer) and 2k+1 (Nunchuk)"""

    bl_idname = "lowcost_mocap.devices_default_assignment"
    bl_label = "Default Assignment"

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

    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @reports_errors
    def execute(self, context):
        source_settings = settings(context).source
        names = [row.name for row in source_settings.sensors]
        if not names:
            raise UserError("no sensors to assign: load a model first (Model panel)")
        path = absolute(self.filepath)
        model = settings(context).model.filepath  # with a model, its bones check the mounts
        layout = model_package(context).layout if model else names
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


CLASSES = (LOWCOST_MOCAP_OT_devices_scan, LOWCOST_MOCAP_OT_copy_text, LOWCOST_MOCAP_OT_devices_default_assignment, LOWCOST_MOCAP_OT_assignment_save,
           LOWCOST_MOCAP_OT_assignment_load)
