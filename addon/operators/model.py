"""Model operators: load a model file, train one in the background."""

import bpy
from bpy.props import StringProperty

from .. import runtime
from ..rig import BoneMap
from ..training import TrainingJob, method_params
from .common import (REPORTED_ERRORS, UserError, absolute, model_package, redraw_sidebar,
                     reports_errors, settings, show_bone_map, show_default_assignment)

#: How often the Train operator polls its background job, s.
POLL_INTERVAL_S = 0.25


def model_loaded(context, package):
    """After a model is loaded: show its sensors, and fill the bone map if a rig is chosen."""
    scene_settings = settings(context)
    show_default_assignment(scene_settings.source, package.layout)
    obj = scene_settings.rig.armature
    if obj is not None:
        bones = [bone.name for bone in obj.data.bones]
        show_bone_map(scene_settings.rig, BoneMap.auto_fill(package.joint_names, bones),
                      package.joint_names)
    scene_settings.model.status = (f"{package.method} model, {len(package.joint_names)} joints, "
                                   f"{len(package.layout.names)} sensors")


class MOCAP_OT_load_model(bpy.types.Operator):
    """Load the model file and show its sensors and joints"""

    bl_idname = "mocap.load_model"
    bl_label = "Load Model"

    def execute(self, context):
        try:
            package = model_package(context)
        except REPORTED_ERRORS as error:
            settings(context).model.status = str(error)
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        model_loaded(context, package)
        self.report({'INFO'}, settings(context).model.status)
        return {'FINISHED'}


def start_training(context, output_path):
    """Start a TrainingJob from the Model panel's settings, writing ``output_path``."""
    model = settings(context).model
    if not model.train_input:
        raise UserError("choose the training data first (a database .npz or a BVH folder)")
    candidates = {"n_components": model.n_components, "n_neighbors": model.n_neighbors,
                  "n_clusters": model.n_clusters or None, "rbf_centers": model.rbf_centers}
    job = TrainingJob(absolute(model.train_input), model.method,
                      method_params(model.method, candidates), absolute(output_path),
                      seed=model.seed)
    job.start()
    runtime.state.training = job
    model.training = True
    model.progress = 0.0
    model.status = f"training: {job.stage}"
    return job


def poll_training(context):
    """Show the training job's progress; when it ends, load the new model. True when done."""
    job = runtime.state.training
    model = settings(context).model
    finished, fraction, stage = job.poll()
    model.progress = fraction
    model.status = f"training: {stage}"
    if finished:
        runtime.state.training = None
        model.training = False
        if job.error is not None:
            model.status = f"training failed: {job.error}"
        else:
            model.filepath = str(job.output_path)
            model_loaded(context, runtime.state.model(str(job.output_path)))
    redraw_sidebar(context)
    return finished


class MOCAP_OT_train_model(bpy.types.Operator):
    """Train a model from a database or a folder of BVH takes, in the background"""

    bl_idname = "mocap.train_model"
    bl_label = "Train Model"

    filepath: StringProperty(subtype='FILE_PATH', description="Model file to write")
    filter_glob: StringProperty(default="*.npz", options={'HIDDEN'})

    _timer = None

    @classmethod
    def poll(cls, context):
        return runtime.state.training is None

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = "model.npz"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    @reports_errors
    def execute(self, context):
        start_training(context, self.filepath)
        wm = context.window_manager
        self._timer = wm.event_timer_add(POLL_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type != 'TIMER' or not poll_training(context):
            return {'PASS_THROUGH'}
        context.window_manager.event_timer_remove(self._timer)
        self._timer = None
        model = settings(context).model
        self.report({'ERROR'} if model.status.startswith("training failed") else {'INFO'},
                    model.status)
        return {'FINISHED'}


CLASSES = (MOCAP_OT_load_model, MOCAP_OT_train_model)
