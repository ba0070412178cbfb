"""What the operators share: the settings, the loaded model, the bone map, the source."""

import functools
import os
from pathlib import Path

import bpy

from ...mocap_core.errors import MocapError
from ...mocap_core.mounts import Mount, Mounts
from .. import runtime
from ..rig import BoneMap


class UserError(MocapError):
    """Something the user has to fix (a missing file, no armature chosen...)."""


#: Errors reported in the interface (one line) instead of a traceback.
REPORTED_ERRORS = (MocapError, OSError, ValueError)


def reports_errors(execute):
    """Wrap an operator's ``execute``: a :data:`REPORTED_ERRORS` exception becomes one ERROR
    report (no traceback) and ``{'CANCELLED'}``."""

    @functools.wraps(execute)
    def wrapper(self, context):
        try:
            return execute(self, context)
        except REPORTED_ERRORS as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}

    return wrapper


def settings(context):
    """The add-on's settings of the context's scene (``Scene.lowcost_mocap``)."""
    return context.scene.lowcost_mocap


def absolute(path):
    """``path`` with Blender's ``//`` (relative to the .blend) resolved."""
    return Path(bpy.path.abspath(path)) if path else Path()


def model_package(context):
    """The ModelPackage of the model file setting; UserError if none is set."""
    path = settings(context).model.filepath
    if not path:
        raise UserError("choose a model file first (Model panel)")
    return runtime.state.model(str(absolute(path)))


def armature(context):
    """The target armature object; UserError if none is chosen."""
    obj = settings(context).rig.armature
    if obj is None or obj.type != 'ARMATURE':
        raise UserError("choose the target armature first (Rig panel)")
    return obj


def bone_map(context):
    """The bone map of the Rig panel as a :class:`~..rig.BoneMap`; UserError if empty."""
    return scene_bone_map(context.scene)


def scene_bone_map(scene):
    """The bone map of ``scene``'s Rig panel (see :func:`bone_map`)."""
    items = scene.lowcost_mocap.rig.bone_map
    result = BoneMap({item.name: item.bone for item in items}, source="the Rig panel's bone map")
    if not len(result):
        raise UserError("the bone map is empty: fill it in (Rig panel, Auto-Fill)")
    return result


def show_bone_map(rig_settings, bone_map, joint_names):
    """Replace the Rig panel's rows by ``joint_names`` with their bones from ``bone_map``."""
    rig_settings.bone_map.clear()
    for joint in joint_names:
        item = rig_settings.bone_map.add()
        item.name = joint
        item.bone = bone_map.mapping.get(joint, "")


def scene_fps(scene):
    """The scene's frame rate in Hz."""
    return scene.render.fps / scene.render.fps_base


def existing_file(path, what):
    """``path`` resolved; UserError naming ``what`` if it is empty or missing."""
    if not path:
        raise UserError(f"choose a {what} first")
    resolved = absolute(path)
    if not resolved.is_file():
        raise UserError(f"{what} not found: {resolved}")
    return resolved


def take_folder(live_settings):
    """The folder for take CSVs (created); UserError if relative to an unsaved .blend."""
    if live_settings.take_dir.startswith("//") and not bpy.data.filepath:
        raise UserError("save the .blend first, or choose an absolute Takes Folder")
    folder = absolute(live_settings.take_dir)
    os.makedirs(folder, exist_ok=True)
    return folder


def redraw_sidebar(context, sidebar_only=False):
    """Ask every 3D Viewport to redraw (the panels show live figures); ``sidebar_only``: only
    their sidebars (the scene did not change; a viewport drawn in software costs much more)."""
    for window in context.window_manager.windows:
        for area in window.screen.areas:
            if area.type != 'VIEW_3D':
                continue
            if not sidebar_only:
                area.tag_redraw()
                continue
            for region in area.regions:
                if region.type == 'UI':
                    region.tag_redraw()


def open_source(source_settings, package):
    """A new (not started) SensorSource for the Source panel's choice, in the model's layout.

    A simulated take is simulated on a thread once Live starts (about a second for a long take),
    so the interface never waits for it."""
    from ...mocap_core.devices.sources import ReplaySource, SimulatedSource, WiiSource
    from ..live import BackgroundSource

    if source_settings.kind == 'FILE':
        path = existing_file(source_settings.sensor_file, "sensor file")
        return ReplaySource(str(path), layout=package.layout, realtime=True)
    if source_settings.kind == 'SIMULATED':
        path, seed = existing_file(source_settings.bvh_file, "BVH take"), source_settings.seed
        layout = strapping_layout(source_settings, package)
        return BackgroundSource(lambda: SimulatedSource(str(path), layout=layout, seed=seed,
                                                        fps=package.fps),
                                layout, package.fps)
    return WiiSource(assignment=sensor_assignment(source_settings), layout=package.layout)


#: Strapping choice of a Simulated source -> degrees every sensor is turned about its limb.
STRAPPING_TURNS = {'TURNED_90': 90.0, 'TURNED_180': 180.0}


def strapping_layout(source_settings, package):
    """The layout a Simulated source straps its sensors on as (the Source panel's Strapping):
    the model's, the model's turned about the limbs, or a layout file's sensors in the model's
    order (UserError naming the file when it lacks one of them)."""
    from ...mocap_core.sensing.layout import turned_about_limbs
    from ...mocap_core import SensorLayout

    strapping = source_settings.strapping
    if strapping == 'MODEL':
        return package.layout
    if strapping in STRAPPING_TURNS:
        return turned_about_limbs(package.layout, STRAPPING_TURNS[strapping])
    path = existing_file(source_settings.strapping_file, "strapping layout")
    specs = {spec.name: spec for spec in SensorLayout.load(path).sensors}
    names = package.layout.names
    missing = [name for name in names if name not in specs]
    if missing:
        raise UserError(f"{path}: no sensor {missing[0]!r} (the model's sensors: "
                        f"{', '.join(names)})")
    return SensorLayout(specs[name] for name in names)


def source_key(source_settings, kind=None):
    """Which source a calibration is of: ``kind`` (default the Source panel's), with a simulated
    source's strapping."""
    kind = kind or source_settings.kind
    if kind != 'SIMULATED':
        return kind.lower()
    strapping = source_settings.strapping
    if strapping == 'LAYOUT':
        strapping += f" {absolute(source_settings.strapping_file)}"
    return f"simulated {strapping}"


def mount_key(source_settings, row, kind=None):
    """The device on a sensor row's limb, as a mount records it: with Wii Remotes (``kind``,
    default the Source panel's) the remote (serial, else player number) and its accelerometer,
    so a mount stays with its remote whatever player number it gets and is void once another
    device feeds the sensor; with a simulated source its strapping; with sensor files, any."""
    kind = kind or source_settings.kind
    if kind == 'WII':
        return f"wii {row.serial or f'player {row.remote}'} {row.accelerometer}"
    return source_key(source_settings, kind)


def row_mount(source_settings, row, kind=None):
    """The :class:`~mocap_core.mounts.Mount` of a sensor row, if it was calibrated for the
    device that feeds it now (:func:`mount_key`), else None."""
    if not row.mount_key or row.mount_key != mount_key(source_settings, row, kind):
        return None
    return Mount(row.name, row.mount_bone, tuple(row.mount_rotation), row.mount_residual)


def set_row_mount(source_settings, row, mount, kind=None):
    """Keep ``mount`` (a Mount) on a sensor row, for the device feeding it now; None forgets
    the row's mount if it is one of that device's (another source's stays)."""
    if mount is None:
        if row_mount(source_settings, row, kind) is not None:
            row.mount_key = ""
        return
    row.mount_key = mount_key(source_settings, row, kind)
    row.mount_bone = mount.bone
    row.mount_rotation = mount.rotation
    row.mount_residual = mount.residual_deg


def panel_mounts(source_settings, layout, kind=None):
    """The mounts of the sensor rows calibrated for the devices feeding them now and sitting
    on ``layout``'s bones -> :class:`~mocap_core.mounts.Mounts`, or None when there are none."""
    bones = {spec.name: spec.bone for spec in layout.sensors}
    mounts = [mount for row in source_settings.sensors
              if (mount := row_mount(source_settings, row, kind)) is not None
              and bones.get(mount.sensor) == mount.bone]
    return Mounts(mounts) if mounts else None


def live_mounting(source_settings, package):
    """The :class:`~..live.Mounting` of a live session: a replayed file's own mounts (beside it)
    when it has them, else the Source panel's calibration of the devices feeding the sensors."""
    from ...mocap_core.mounts import take_mounts
    from ..live import Mounting

    if source_settings.kind == 'FILE' and source_settings.sensor_file:
        mounts, path = take_mounts(absolute(source_settings.sensor_file), package.layout)
        if mounts is not None:
            return Mounting(package.layout, mounts, f"{path.name}, the file's own")
    mounts = panel_mounts(source_settings, package.layout)
    return Mounting(package.layout, mounts, "" if mounts is None else "the calibration")


def sensor_assignment(source_settings):
    """The Source panel's remote/accelerometer per sensor as a SensorAssignment: a row pinned to
    a serial names the serial, else its player number; a row calibrated for its remote carries
    its mount. UserError without rows."""
    from ...mocap_core.devices.assignment import AssignmentEntry, SensorAssignment

    if not len(source_settings.sensors):
        raise UserError("no sensors to assign: load a model, then Scan (Source panel)")
    return SensorAssignment(AssignmentEntry(row.name, row.serial or row.remote, row.accelerometer,
                                            row_mount(source_settings, row, 'WII'))
                            for row in source_settings.sensors)


def show_default_assignment(source_settings, layout):
    """Reset the Source panel's rows to ``layout``'s sensors with the default assignment."""
    from ...mocap_core.devices.assignment import SensorAssignment

    source_settings.sensors.clear()
    for entry in SensorAssignment.default(layout).entries:
        row = source_settings.sensors.add()
        row.name = entry.sensor
        row.remote = entry.remote
        row.accelerometer = entry.accelerometer


def show_sensor_status(statuses):
    """Keep the live source's ``SensorStatus`` objects for the Source panel's sensor rows of
    the same names (runtime state, never saved)."""
    runtime.state.sensor_status = {status.name: status for status in statuses}
