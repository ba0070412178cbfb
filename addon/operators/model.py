"""Model operators: load a model file, train one in a child process (from the panel's data and
method, or the default method on the embedded CMU takes with one click), cancel a training."""

from pathlib import Path

import bpy
from bpy.props import StringProperty

from ...mocap_core import DEFAULT_METHOD, default_takes
from .. import runtime
from ..rig import BoneMap
from ..training import TrainingJob, panel_params
from .common import (REPORTED_ERRORS, UserError, absolute, model_package, redraw_sidebar,
                     reports_errors, settings, show_bone_map, show_default_assignment)

#: How often the Train operators poll their background job, s.
POLL_INTERVAL_S = 0.25
#: File name of the default model in the add-on's user data folder.
DEFAULT_MODEL_FILE = "default_model.npz"
#: The add-on's top package (``bl_ext.<repository>.lowcost_mocap`` when installed as an
#: extension): this module is ``<top>.addon.operators.model``.
ADDON_PACKAGE = __package__.rsplit(".", 2)[0]


def model_loaded(context, package):
    """After a model is loaded: show its sensors (the rows are kept when they are the model's
    sensors already), and fill the bone map if a rig is chosen."""
    scene_settings = settings(context)
    if [row.name for row in scene_settings.source.sensors] != list(package.layout.names):
        show_default_assignment(scene_settings.source, package.layout)
    obj = scene_settings.rig.armature
    if obj is not None:
        bones = [bone.name for bone in obj.data.bones]
        show_bone_map(scene_settings.rig, BoneMap.auto_fill(package.joint_names, bones),
                      package.joint_names)
    runtime.state.model_status = (f"{package.method} model, {len(package.joint_names)} joints, "
                                  f"{len(package.layout.names)} sensors")


class MOCAP_OT_load_model(bpy.types.Operator):
    """Load the model file and show its sensors and joints"""

    bl_idname = "mocap.load_model"
    bl_label = "Load Model"

    def execute(self, context):
        try:
            package = model_package(context)
        except REPORTED_ERRORS as error:
            runtime.state.model_status = str(error)
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        model_loaded(context, package)
        self.report({'INFO'}, runtime.state.model_status)
        return {'FINISHED'}


def panel_training_job(context, output_path):
    """A TrainingJob from the Model panel's data, method and that method's own parameters,
    writing ``output_path``."""
    model = settings(context).model
    if not model.train_input:
        raise UserError("choose the training data first (a database .npz or a BVH folder)")
    fields = getattr(model.train_params, model.method)
    return TrainingJob(absolute(model.train_input), model.method,
                       panel_params(model.method, fields), absolute(output_path),
                       seed=model.seed, replace=True)  # the file the panel names, as before


def user_data_folder():
    """The add-on's folder in Blender's user data (created): the extension's user folder when
    installed as an extension, else ``<user datafiles>/lowcost_mocap``."""
    if ADDON_PACKAGE.startswith("bl_ext."):
        return Path(bpy.utils.extension_path_user(ADDON_PACKAGE, create=True))
    return Path(bpy.utils.user_resource('DATAFILES', path=ADDON_PACKAGE.rpartition(".")[2],
                                        create=True))


def default_model_path(model_settings):
    """Where Train Default Model writes: the panel's Default Model File, else
    :data:`DEFAULT_MODEL_FILE` in :func:`user_data_folder`."""
    if model_settings.default_output:
        return absolute(model_settings.default_output)
    return user_data_folder() / DEFAULT_MODEL_FILE


def default_training_job(context):
    """A TrainingJob of :data:`DEFAULT_METHOD` (its default parameters) on the embedded CMU
    takes, writing :func:`default_model_path`."""
    model = settings(context).model
    return TrainingJob(default_takes(), DEFAULT_METHOD, {}, default_model_path(model),
                       seed=model.seed, replace=True)  # the default model file, as before


def start_training(context, output_path):
    """Start a TrainingJob from the Model panel's settings, writing ``output_path``."""
    return start_job(context, panel_training_job(context, output_path))


def start_job(context, job):
    """Start the TrainingJob ``job`` and show it in the Model panel."""
    job.output_path.parent.mkdir(parents=True, exist_ok=True)
    job.start()
    runtime.state.training = job
    runtime.state.training_progress = 0.0
    runtime.state.model_status = f"training: {job.poll()[2]}"
    return job


def show_training_progress():
    """Show the running training job's progress; when it ends, forget it (saying so if it
    failed) -> True when it has ended."""
    state = runtime.state
    job = state.training
    finished, state.training_progress, doing = job.poll()
    state.model_status = f"training: {doing}"
    if finished:
        state.training = None
        if job.error is not None:
            state.model_status = f"training failed: {job.error}"
    return finished


def poll_training(context):
    """Show the training job's progress; when it ends, load the new model. True when done.

    While it runs only the sidebar is redrawn, and only when what it shows changed (redrawing
    the 3D Viewport at every poll cost Blender under Xvfb half a core, taken from the
    training)."""
    state = runtime.state
    job = state.training
    shown = (state.training_progress, state.model_status)
    finished = show_training_progress()
    if finished and job.error is None:
        settings(context).model.filepath = str(job.output_path)
        model_loaded(context, state.model(str(job.output_path)))
    if finished:
        redraw_sidebar(context)  # the model's sensors and bone map may show in other panels
    elif shown != (state.training_progress, state.model_status):
        redraw_sidebar(context, sidebar_only=True)
    return finished


def remove_timer(operator, context):
    """Remove a Train operator's polling timer (if it has one)."""
    if operator._timer is not None:
        context.window_manager.event_timer_remove(operator._timer)
        operator._timer = None


class TrainingOperator:
    """What both Train operators share: start a job (``job(context)``), poll it on a timer,
    load the model when it is done. The job runs in a child process; Blender data is only
    touched here, on the main thread. A job cancelled meanwhile (Cancel Training, a file load,
    the add-on disabled) ends the operator."""

    _timer = None
    _job = None

    @classmethod
    def poll(cls, context):
        return runtime.state.training is None

    @reports_errors
    def execute(self, context):
        self._job = start_job(context, self.job(context))
        wm = context.window_manager
        self._timer = wm.event_timer_add(POLL_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if runtime.state.training is not self._job:  # cancelled
            remove_timer(self, context)
            return {'CANCELLED'}
        if not poll_training(context):
            return {'PASS_THROUGH'}
        remove_timer(self, context)
        status = runtime.state.model_status
        self.report({'ERROR'} if status.startswith("training failed") else {'INFO'}, status)
        return {'FINISHED'}

    def cancel(self, context):
        """Blender cancels the operator when another file is opened: the training stops too
        (its model file stays as it was)."""
        remove_timer(self, context)
        runtime.state.cancel_training()


class MOCAP_OT_train_model(TrainingOperator, bpy.types.Operator):
    """Train a model from a database or a folder of BVH takes, in the background"""

    bl_idname = "mocap.train_model"
    bl_label = "Train Model"

    filepath: StringProperty(subtype='FILE_PATH', description="Model file to write")
    filter_glob: StringProperty(default="*.npz", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = "model.npz"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def job(self, context):
        return panel_training_job(context, self.filepath)


class MOCAP_OT_train_default_model(TrainingOperator, bpy.types.Operator):
    """Train the default method on the embedded CMU takes, save the model (Default Model File,
    else the add-on's user data folder) and load it"""

    bl_idname = "mocap.train_default_model"
    bl_label = "Train Default Model"

    def job(self, context):
        return default_training_job(context)


class MOCAP_OT_train_cancel(bpy.types.Operator):
    """Stop the training under way (the model file stays as it was)"""

    bl_idname = "mocap.train_cancel"
    bl_label = "Cancel Training"

    @classmethod
    def poll(cls, context):
        return runtime.state.training is not None

    def execute(self, context):
        runtime.state.cancel_training()
        redraw_sidebar(context)
        self.report({'INFO'}, runtime.state.model_status)
        return {'FINISHED'}


CLASSES = (MOCAP_OT_load_model, MOCAP_OT_train_model, MOCAP_OT_train_default_model,
           MOCAP_OT_train_cancel)
