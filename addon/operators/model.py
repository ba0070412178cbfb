"""Model operators: load a model file (or the pretrained one), train one in a child process
(from the panel's data and method, or the default method on the embedded CMU takes: Train
Default Model, which says how long it will take here before it starts), cancel a training.

A training is polled by a ``bpy.app.timers`` function, never a modal operator: Blender does not
autosave while a modal operator runs, and a training can take twenty minutes.
"""

import time

import bpy
from bpy.props import BoolProperty, StringProperty

from ...mocap_core import (DEFAULT_METHOD, TrainingJob, default_takes, expected_seconds,
                           form_params, speed_probe, stage_shares)
from .. import runtime
from ..scene_setup import absolute, show_model
from .common import (UserError, model_package, needs_running, poll_needs, push_undo,
                     redraw_sidebar, reports_errors, settings, user_data_folder)

#: How often a training is polled, s.
POLL_INTERVAL_S = 0.25
#: File name of a retrained default model in the add-on's user data folder.
DEFAULT_MODEL_FILE = "default_model.npz"


class LOWCOST_MOCAP_OT_load_model(bpy.types.Operator):
    """Load the model file (empty: the pretrained model) and show its sensors and joints"""

    bl_idname = "lowcost_mocap.load_model"
    bl_label = "Load Model"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        scene_settings = settings(context)
        try:
            package = model_package(context)
        except UserError as error:
            runtime.state.model_status = str(error)
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        except (OSError, ValueError) as error:
            runtime.state.model_status = str(error)
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        show_model(scene_settings, package, pretrained=not scene_settings.model.filepath)
        self.report({'INFO'}, runtime.state.model_status)
        return {'FINISHED'}


def panel_training_job(context, output_path):
    """A TrainingJob from the Model panel's data, method and that method's own parameters,
    writing ``output_path`` (replacing it if it exists: the user picked it in the file
    browser, which marks an existing name as Save As does)."""
    model = settings(context).model
    if not model.train_input:
        raise UserError("choose the training data first (a database .npz or a BVH folder)")
    fields = getattr(model.train_params, model.method)
    return TrainingJob(absolute(model.train_input), model.method,
                       form_params(model.method, fields), absolute(output_path),
                       seed=model.seed, replace=True)


def default_model_path(model_settings):
    """Where Train Default Model writes: the panel's Default Model File, else
    :data:`DEFAULT_MODEL_FILE` in :func:`user_data_folder`."""
    if model_settings.default_output:
        return absolute(model_settings.default_output)
    return user_data_folder() / DEFAULT_MODEL_FILE


def default_training_job(context):
    """A TrainingJob of :data:`DEFAULT_METHOD` (its default parameters) on the embedded CMU
    takes, writing :func:`default_model_path` (replacing it: its dialog says so)."""
    model = settings(context).model
    info = runtime.state.bundled_info or {}
    return TrainingJob(default_takes(), DEFAULT_METHOD, {}, default_model_path(model),
                       seed=model.seed, shares=stage_shares(info.get("stage_seconds")),
                       replace=True)


def default_training_estimate():
    """How long Train Default Model takes on this machine, s: the build's stage times of the
    pretrained model scaled by this machine's speed probe against the build machine's (about
    half a second to measure); None without the build's figures."""
    info = runtime.state.bundled_info or {}
    stages, probe = info.get("stage_seconds"), info.get("probe_seconds")
    if not stages or not probe:
        return None
    return expected_seconds(stages, probe, speed_probe())


def duration_text(seconds):
    """``seconds`` in words: "45 s", "3 min", "1 h 5 min"."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    minutes = round(seconds / 60)
    return f"{minutes} min" if minutes < 60 else f"{minutes // 60} h {minutes % 60} min"


def start_job(context, job):
    """Start the TrainingJob ``job``, show it in the Model panel and poll it from a timer."""
    job.output_path.parent.mkdir(parents=True, exist_ok=True)
    job.start()
    state = runtime.state
    state.training = job
    state.training_progress = 0.0
    state.model_status = f"training: {job.poll()[2]}"
    scene_name = context.scene.name
    runtime.state.start_timer(lambda: poll_training(job, scene_name),
                            first_interval=POLL_INTERVAL_S)
    return job


def show_training_progress(job):
    """Show ``job``'s progress; when it ends, forget it (saying so if it failed) -> True when
    it has ended."""
    state = runtime.state
    finished, state.training_progress, doing = job.poll()
    state.model_status = f"training: {doing}"
    if finished:
        state.training = None
        if job.error is not None:
            state.model_status = f"training failed: {job.error}"
    return finished


def finish_training(job, scene_name):
    """A training ended well: its model becomes the Model File of the scene it was started in
    (loaded, its sensors and bone map shown), in an undo step of its own."""
    scene = bpy.data.scenes.get(scene_name) or bpy.context.scene
    scene_settings = scene.lowcost_mocap
    scene_settings.model.filepath = str(job.output_path)
    show_model(scene_settings, runtime.state.model(str(job.output_path)))
    runtime.state.model_status += f" (trained in {duration_text(job.elapsed_s)})"
    push_undo("Train Model")


def poll_training(job, scene_name):
    """The training's timer: show its progress; when it ends, load the new model. Returns the
    next interval, or None to stop (it ended, or was cancelled: a file load, Cancel Training,
    the add-on disabled).

    While it runs only the sidebar is redrawn, and only when what it shows changed (redrawing
    the 3D Viewport at every poll cost Blender under Xvfb half a core, taken from the
    training)."""
    state = runtime.state
    if state.training is not job:
        return None
    shown = (state.training_progress, state.model_status)
    if not show_training_progress(job):
        if shown != (state.training_progress, state.model_status):
            redraw_sidebar(sidebar_only=True)
        return POLL_INTERVAL_S
    if job.error is None:
        finish_training(job, scene_name)
    print(f"Low-Cost Mocap: {state.model_status}", flush=True)
    redraw_sidebar()  # the model's sensors and bone map may show in other panels
    return None


class TrainingOperator:
    """What both Train operators share: start a job (``job(context)``) in a child process,
    polled by a timer (:func:`poll_training`); Blender data is only touched on the main
    thread."""

    @classmethod
    def poll(cls, context):
        if runtime.state.training is not None:
            cls.poll_message_set("A training is running (Cancel Training stops it)")
            return False
        return True

    @reports_errors
    def execute(self, context):
        job = start_job(context, self.job(context))
        self.report({'INFO'}, f"training {job.method} in the background")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_train_model(TrainingOperator, bpy.types.Operator):
    """Train a model from a database or a folder of BVH takes, in the background"""

    bl_idname = "lowcost_mocap.train_model"
    bl_label = "Train Model"

    filepath: StringProperty(subtype='FILE_PATH', description="Model file to write")
    filter_glob: StringProperty(default="*.npz", options={'HIDDEN'})
    check_existing: BoolProperty(default=True, options={'HIDDEN'})  # an existing name in red

    @classmethod
    def poll(cls, context):
        if not settings(context).model.train_input:
            cls.poll_message_set("Choose the training data first (a database .npz or a "
                                 "folder of BVH takes)")
            return False
        return super().poll(context)

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = "model.npz"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def job(self, context):
        return panel_training_job(context, self.filepath)


class LOWCOST_MOCAP_OT_train_default_model(TrainingOperator, bpy.types.Operator):
    """Retrain the default model on the embedded CMU takes (says how long it takes here before
    it starts), save it (Default Model File, else the add-on's user data folder) and load it"""

    bl_idname = "lowcost_mocap.train_default_model"
    bl_label = "Train Default Model"

    def invoke(self, context, event):
        started = time.monotonic()
        runtime.state.training_estimate_s = default_training_estimate()
        print(f"Low-Cost Mocap: speed probe in {time.monotonic() - started:.1f} s", flush=True)
        self._replaces = default_model_path(settings(context).model)
        if not self._replaces.exists():  # asked once, here, not in draw() (no disk in draw)
            self._replaces = None
        return context.window_manager.invoke_props_dialog(self, width=360)

    def draw(self, context):
        estimate = runtime.state.training_estimate_s
        self.layout.label(text=f"{DEFAULT_METHOD} on the embedded takes: about "
                               f"{duration_text(estimate)} here" if estimate is not None
                          else f"{DEFAULT_METHOD} on the embedded takes (duration unknown)")
        self.layout.label(text="Blender stays usable; the Model panel shows the progress")
        replaces = getattr(self, "_replaces", None)
        if replaces is not None:
            self.layout.label(text=f"Replaces {replaces.name} (your retrained model)",
                              icon='ERROR')

    def job(self, context):
        return default_training_job(context)


class LOWCOST_MOCAP_OT_train_cancel(bpy.types.Operator):
    """Stop the training under way (the model file stays as it was)"""

    bl_idname = "lowcost_mocap.train_cancel"
    bl_label = "Cancel Training"

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, needs_running("training", "No training is running"))

    def execute(self, context):
        runtime.state.cancel_training()
        redraw_sidebar(context)
        self.report({'INFO'}, runtime.state.model_status)
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_load_model, LOWCOST_MOCAP_OT_train_model,
           LOWCOST_MOCAP_OT_train_default_model, LOWCOST_MOCAP_OT_train_cancel)
