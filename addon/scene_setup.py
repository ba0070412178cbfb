"""What follows a setting's change or a file load: the model loaded and its sensors and bone map
shown, a new rig's bone map filled, the files the panels mention looked up once (the panels
never read the disk while drawing).

The properties' update callbacks call the ``*_changed`` functions; the operators call
:func:`load_scene_model` and :func:`show_model`; the add-on's ``load_post`` handler calls
:func:`file_loaded`.
"""

from pathlib import Path

import bpy

from ..mocap_core import BoneMap, MocapError, SensorAssignment, mounts_path
from . import runtime

#: Errors of a model file that a panel reports instead of a traceback.
MODEL_ERRORS = (MocapError, OSError, ValueError)


def absolute(path):
    """``path`` with Blender's ``//`` (relative to the .blend) resolved."""
    return Path(bpy.path.abspath(path)) if path else Path()


def model_path(scene_settings):
    """The model the scene uses: its Model File, else the pretrained model the extension ships
    (None when there is neither)."""
    path = scene_settings.model.filepath
    return str(absolute(path)) if path else runtime.state.bundled_model


def current_model(scene_settings):
    """The scene's model package if it is loaded, else None (never reads a file)."""
    path = model_path(scene_settings)
    return runtime.state.loaded_model(path) if path else None


def load_scene_model(scene_settings):
    """The scene's model package, read now if need be; a MocapError naming what is missing."""
    path = model_path(scene_settings)
    if path is None:
        raise MocapError("no model: this installation has no pretrained model; choose a model "
                         "file or Train Default Model (Model panel)")
    return runtime.state.model(path)


def model_summary(package, pretrained=False):
    """One line about a loaded model."""
    kind = "pretrained " if pretrained else ""
    return (f"{kind}{package.method} model, {len(package.joint_names)} joints, "
            f"{len(package.layout.names)} sensors")


def show_default_assignment(source_settings, layout):
    """Reset the Source panel's rows to ``layout``'s sensors with the default assignment."""
    source_settings.sensors.clear()
    for entry in SensorAssignment.default(layout).entries:
        row = source_settings.sensors.add()
        row.name = entry.sensor
        row.remote = entry.remote
        row.accelerometer = entry.accelerometer


def show_bone_map(rig_settings, bone_map, joint_names):
    """Replace the Rig panel's rows by ``joint_names`` with their bones from ``bone_map``."""
    rig_settings.bone_map.clear()
    for joint in joint_names:
        item = rig_settings.bone_map.add()
        item.name = joint
        item.bone = bone_map.mapping.get(joint, "")


def fill_bone_map(scene_settings, package):
    """Fill the Rig panel's bone map for the chosen armature from its bone names (every joint
    of ``package`` its row); returns the BoneMap (None without an armature)."""
    obj = scene_settings.rig.armature
    if obj is None:
        return None
    bone_map = BoneMap.auto_fill(package.joint_names, [bone.name for bone in obj.data.bones])
    show_bone_map(scene_settings.rig, bone_map, package.joint_names)
    return bone_map


def show_model(scene_settings, package, pretrained=False):
    """After a model is loaded: show its sensors (the rows are kept when they are the model's
    sensors already), fill the bone map if a rig is chosen and its map does not fit the
    model's joints, and say what was loaded."""
    if [row.name for row in scene_settings.source.sensors] != list(package.layout.names):
        show_default_assignment(scene_settings.source, package.layout)
    joints = [item.name for item in scene_settings.rig.bone_map]
    if joints != list(package.joint_names):
        fill_bone_map(scene_settings, package)
    runtime.state.model_status = model_summary(package, pretrained)


def model_file_changed(model_settings, context):
    """The Model File changed: load it (or the pretrained one when emptied) and show it; a
    file that cannot be read is said in the Model panel."""
    scene_settings = context.scene.lowcost_mocap
    try:
        package = load_scene_model(scene_settings)
    except MODEL_ERRORS as error:
        runtime.state.model_status = str(error)
        return
    show_model(scene_settings, package, pretrained=not model_settings.filepath)


def source_changed(source_settings, context):
    """The Source changed: Wii Remotes need a row per sensor of the model."""
    package = current_model(context.scene.lowcost_mocap)
    if source_settings.kind == 'WII' and package is not None and \
            [row.name for row in source_settings.sensors] != list(package.layout.names):
        show_default_assignment(source_settings, package.layout)


def armature_changed(rig_settings, context):
    """Another armature was chosen: fill its bone map from its bone names (the model loaded)."""
    package = current_model(context.scene.lowcost_mocap)
    if package is not None:
        fill_bone_map(context.scene.lowcost_mocap, package)


def check_files(scene_settings):
    """Look up the files the panels mention (a sensor file's own mounts beside it), so drawing
    reads :meth:`~.runtime.RuntimeState.file_exists` instead of the disk."""
    for path in (scene_settings.source.sensor_file, scene_settings.bake.sensor_file):
        if path:
            runtime.state.check_file(str(mounts_path(absolute(path))))


def sensor_file_changed(_settings, context):
    """A sensor file was chosen: look up its own mounts for the panels."""
    check_files(context.scene.lowcost_mocap)


def load_bundled_model():
    """Read the pretrained model into the cache (if the extension ships one); its failure is
    said in the Model panel. Returns the package or None."""
    path = runtime.state.bundled_model
    if path is None:
        return None
    try:
        return runtime.state.model(path)
    except MODEL_ERRORS as error:
        runtime.state.model_status = f"the pretrained model cannot be read: {error}"
        return None


def file_loaded(scene):
    """A file was opened (or the add-on enabled): forget the last file's messages, load the
    scene's model (the pretrained one unless it names a file) and look up its files."""
    runtime.state.clear_messages()
    settings = scene.lowcost_mocap
    if settings.model.filepath:
        try:
            package = load_scene_model(settings)
        except MODEL_ERRORS as error:
            runtime.state.model_status = str(error)
            package = None
    else:
        package = load_bundled_model()
    if package is not None:
        runtime.state.model_status = model_summary(package, not settings.model.filepath)
    check_files(settings)
