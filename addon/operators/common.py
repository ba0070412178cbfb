"""What the operators share: the settings, the loaded model, the bone map, the source, and what
each button needs before it can run (its poll and the tooltip saying what is missing)."""

import functools
import os
from pathlib import Path

import bpy

from ...mocap_core import (BackgroundSource, BoneMap, MocapError, Mount, Mounting, Mounts,
                           ReplaySource, SensorAssignment, SensorLayout, SimulatedSource,
                           WiiSource, default_takes, take_mounts, turned_about_limbs)
from .. import runtime
from ..scene_setup import absolute, current_model, load_scene_model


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


def model_package(context):
    """The scene's model package (its Model File, else the pretrained one), read if need be;
    UserError if there is none."""
    try:
        return load_scene_model(settings(context))
    except MocapError as error:
        raise UserError(str(error)) from None


def armature(context):
    """The target armature object; UserError if none is chosen."""
    obj = settings(context).rig.armature
    if obj is None or obj.type != 'ARMATURE':
        raise UserError("choose the target armature first (Rig panel)")
    return obj


def bone_map(context):
    """The bone map of the Rig panel as a BoneMap; UserError if empty."""
    return scene_bone_map(context.scene)


def scene_bone_map(scene):
    """The bone map of ``scene``'s Rig panel (see :func:`bone_map`)."""
    items = scene.lowcost_mocap.rig.bone_map
    result = BoneMap({item.name: item.bone for item in items}, source="the Rig panel's bone map")
    if not len(result):
        raise UserError("the bone map is empty: fill it in (Rig panel, Auto-Fill)")
    return result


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
    """The folder for take CSVs (created): the Takes Folder, or, while it is relative to a
    .blend never saved, ``takes`` in the add-on's folder of Blender's user data (a first take
    needs no saving first)."""
    if live_settings.take_dir.startswith("//") and not bpy.data.filepath:
        folder = user_data_folder() / "takes"
    else:
        folder = absolute(live_settings.take_dir)
    os.makedirs(folder, exist_ok=True)
    return folder


#: The add-on's top package (``bl_ext.<repository>.lowcost_mocap`` when installed as an
#: extension): this module is ``<top>.addon.operators.common``.
ADDON_PACKAGE = __package__.rsplit(".", 2)[0]


def user_data_folder():
    """The add-on's folder in Blender's user data (created): the extension's user folder when
    installed as an extension, else ``<user datafiles>/lowcost_mocap``."""
    if ADDON_PACKAGE.startswith("bl_ext."):
        return Path(bpy.utils.extension_path_user(ADDON_PACKAGE, create=True))
    return Path(bpy.utils.user_resource('DATAFILES', path=ADDON_PACKAGE.rpartition(".")[2],
                                        create=True))


def redraw_sidebar(context=None, sidebar_only=False):
    """Ask every 3D Viewport to redraw (the panels show live figures); ``sidebar_only``: only
    their sidebars (the scene did not change; a viewport drawn in software costs much more)."""
    window_manager = (context or bpy.context).window_manager
    for window in window_manager.windows:
        for area in window.screen.areas:
            if area.type != 'VIEW_3D':
                continue
            if not sidebar_only:
                area.tag_redraw()
                continue
            for region in area.regions:
                if region.type == 'UI':
                    region.tag_redraw()


def push_undo(message):
    """An undo step named ``message`` for a change made outside an operator's own step (from a
    timer or a modal operator's event): Ctrl+Z then undoes it alone, never past it. Does
    nothing without a window (background mode)."""
    window_manager = bpy.context.window_manager
    if window_manager is None or not window_manager.windows:
        return
    window = window_manager.windows[0]
    with bpy.context.temp_override(window=window, screen=window.screen):
        if bpy.ops.ed.undo_push.poll():
            bpy.ops.ed.undo_push(message=message)


# ----------------------------------------------------------------------------- the take

def embedded_take(clip_id):
    """The path of the embedded CMU take ``clip_id``."""
    return next(path for path in default_takes() if path.name.startswith(clip_id + "."))


def simulated_take(source_settings):
    """The BVH take a Simulated source plays: an embedded take or the user's file (checked)."""
    if source_settings.take == 'FILE':
        return existing_file(source_settings.bvh_file, "BVH take")
    return embedded_take(source_settings.take)


#: Strapping choice of a Simulated source -> degrees every sensor is turned about its limb.
STRAPPING_TURNS = {'TURNED_90': 90.0, 'TURNED_180': 180.0}


def strapping_layout(source_settings, package):
    """The layout a Simulated source straps its sensors on as (the Source panel's Strapping):
    the model's, the model's turned about the limbs, or a layout file's sensors in the model's
    order (UserError naming the file when it lacks one of them)."""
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


def simulated_source(source_settings, package):
    """A Simulated source of the Source panel's take (looping if it says so), simulated on a
    thread once started (seconds for a long take), so the interface never waits for it."""
    path, seed = simulated_take(source_settings), source_settings.seed
    layout, loop = strapping_layout(source_settings, package), source_settings.loop
    return BackgroundSource(lambda: SimulatedSource(str(path), layout=layout, seed=seed,
                                                    fps=package.fps, loop=loop),
                            layout, package.fps)


def open_source(source_settings, package):
    """A new (not started) SensorSource for the Source panel's choice, in the model's layout."""
    if source_settings.kind == 'FILE':
        path = existing_file(source_settings.sensor_file, "sensor file")
        return ReplaySource(str(path), layout=package.layout, realtime=True)
    if source_settings.kind == 'SIMULATED':
        return simulated_source(source_settings, package)
    return WiiSource(assignment=sensor_assignment(source_settings), layout=package.layout)


# ------------------------------------------------------------------------ calibration rows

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
    """The Mount of a sensor row, if it was calibrated for the device that feeds it now
    (:func:`mount_key`), else None."""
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


def calibrated_rows(source_settings):
    """The sensor rows calibrated for the devices feeding them now."""
    return [row for row in source_settings.sensors if row_mount(source_settings, row)]


def panel_mounts(source_settings, layout, kind=None):
    """The mounts of the sensor rows calibrated for the devices feeding them now and sitting
    on ``layout``'s bones -> Mounts, or None when there are none."""
    bones = {spec.name: spec.bone for spec in layout.sensors}
    mounts = [mount for row in source_settings.sensors
              if (mount := row_mount(source_settings, row, kind)) is not None
              and bones.get(mount.sensor) == mount.bone]
    return Mounts(mounts) if mounts else None


def live_mounting(source_settings, package):
    """The Mounting of a live session: a replayed file's own mounts (beside it) when it has
    them, else the Source panel's calibration of the devices feeding the sensors."""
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
    from ...mocap_core import AssignmentEntry

    if not len(source_settings.sensors):
        raise UserError("no sensors to assign: load a model, then Scan (Source panel)")
    return SensorAssignment(AssignmentEntry(row.name, row.serial or row.remote, row.accelerometer,
                                            row_mount(source_settings, row, 'WII'))
                            for row in source_settings.sensors)


def show_sensor_status(statuses):
    """Keep the live source's ``SensorStatus`` objects for the Source panel's sensor rows of
    the same names (runtime state, never saved)."""
    runtime.state.sensor_status = {status.name: status for status in statuses}


# ---------------------------------------------------------- what a button needs (its poll)

def missing_model(context):
    """What is missing for a button that needs the model (None: nothing)."""
    scene_settings = settings(context)
    if current_model(scene_settings) is not None:
        return None
    if scene_settings.model.filepath:
        return "Load the model file first (Model panel: Load Model)"
    if runtime.state.bundled_model is None:
        return "No model yet: choose a model file or Train Default Model (Model panel)"
    return "The pretrained model is not loaded yet (Model panel: Load Model)"


def missing_source(context):
    """What the Source panel's source lacks before it can run (None: nothing)."""
    source = settings(context).source
    if source.kind == 'SIMULATED' and source.take == 'FILE' and not source.bvh_file:
        return "Choose a BVH take for the Simulated source (Source panel)"
    if source.kind == 'SIMULATED' and source.strapping == 'LAYOUT' and not source.strapping_file:
        return "Choose the strapping layout file (Source panel)"
    if source.kind == 'FILE' and not source.sensor_file:
        return "Choose a sensor file to replay (Source panel)"
    if source.kind == 'WII' and not len(source.sensors):
        return "Scan for the Wii Remotes first (Source panel)"
    return None


def missing_rig(context):
    """What the rig lacks for driving or baking (None: nothing)."""
    rig_settings = settings(context).rig
    obj = rig_settings.armature
    if obj is None or obj.type != 'ARMATURE':
        return "Choose the armature to drive (Rig panel), or Add Model Armature"
    if not any(item.bone for item in rig_settings.bone_map):
        return "The bone map is empty: Auto-Fill it (Rig panel)"
    return None


def busy(context):
    """What is running that a button must wait for (None: nothing)."""
    state = runtime.state
    if state.bake is not None:
        return "A bake is running (Esc or Cancel Bake stops it)"
    if state.calibration is not None and not state.calibration.finished:
        return "A calibration is running (Source panel: Cancel)"
    return None


def needs_running(what, message):
    """A check for :func:`poll_needs`: ``message`` while nothing of the kind ``what`` runs
    (``runtime.state.<what>`` is None: "live", "bake", "training")."""
    return lambda context: message if getattr(runtime.state, what) is None else None


def first_missing(context, *checks):
    """The first of ``checks``' answers that names something missing, or None."""
    for check in checks:
        missing = check(context)
        if missing is not None:
            return missing
    return None


def poll_needs(cls, context, *checks):
    """A poll: True when none of ``checks`` finds anything missing; else the tooltip of the
    greyed-out button says the first thing that is."""
    missing = first_missing(context, *checks)
    if missing is not None:
        cls.poll_message_set(missing)
    return missing is None
