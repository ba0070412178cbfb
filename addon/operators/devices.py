"""Device operators: look for Wii Remotes, reset the sensor-to-remote assignment."""

import bpy

from .common import model_package, reports_errors, settings, show_default_assignment


class MOCAP_OT_devices_scan(bpy.types.Operator):
    """Look for paired Wii Remotes (Bluetooth HID)"""

    bl_idname = "mocap.devices_scan"
    bl_label = "Scan"

    @reports_errors
    def execute(self, context):
        from ...mocap_core.devices.hid_transport import enumerate_hid, find_remotes, \
            no_remotes_message

        source = settings(context).source
        entries = enumerate_hid()
        if not len(source.sensors):
            show_default_assignment(source, model_package(context).layout)
        remotes = find_remotes(entries)
        source.remotes_found = len(remotes)
        if not remotes:
            self.report({'WARNING'}, no_remotes_message(entries).splitlines()[0])
        else:
            self.report({'INFO'}, f"found {len(remotes)} Wii Remote(s)")
        return {'FINISHED'}


class MOCAP_OT_devices_default_assignment(bpy.types.Operator):
    """Assign player k+1's remote to sensors 2k (its own accelerometer) and 2k+1 (Nunchuk)"""

    bl_idname = "mocap.devices_default_assignment"
    bl_label = "Default Assignment"

    @reports_errors
    def execute(self, context):
        show_default_assignment(settings(context).source, model_package(context).layout)
        return {'FINISHED'}


CLASSES = (MOCAP_OT_devices_scan, MOCAP_OT_devices_default_assignment)
