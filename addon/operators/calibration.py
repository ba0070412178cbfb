"""Calibrate: measure how each sensor sits on its limb, from the Source panel's source.

The operator starts a :class:`~..calibration.CalibrationRun` and a ``bpy.app.timers``
function polls it (the interface stays responsive and Blender keeps autosaving; the Source
panel shows the countdown and a Cancel button): the Wii Remotes, or a
simulated routine (``calibration.guided_routine`` on the model's skeleton, strapped as the
Source panel's Strapping says, for demos and tests), guided in real time; a recorded routine
(Sensor File source: its Calibration Recording) solved at once. At the end the mounts go into
the sensor rows, each for the device that feeds it (:func:`~.common.mount_key`; the Wii rows are
pinned to the serials of the remotes measured), where Live, recording and Save Assignment take
them from, in an undo step of their own. The run and its report are runtime state, never saved
in the .blend.
"""

import time

import bpy

from ...mocap_core import (BackgroundSource, CalibrationRun, ReplaySource, SimulatedSource,
                           WiiSource, guided_routine, routine_motion)
from .. import runtime
from ..scene_setup import show_default_assignment
from .common import (busy, calibrated_rows, existing_file, missing_model, missing_source,
                     model_package, poll_needs, push_undo, redraw_sidebar, reports_errors,
                     sensor_assignment, set_row_mount, settings, source_key, strapping_layout)

#: How often the Calibrate operator polls its run, s.
POLL_INTERVAL_S = 0.1


def calibration_run(context, clock=time.monotonic):
    """A new (not started) CalibrationRun of the Source panel's source and the model; ``clock``
    (s) times the run and a simulated routine alike."""
    source_settings = settings(context).source
    package = model_package(context)
    key = source_key(source_settings)
    if source_settings.kind == 'WII':
        source = WiiSource(assignment=sensor_assignment(source_settings), layout=package.layout)
        return CalibrationRun(source, package, serials=source.sensor_serials,
                              label="the Wii Remotes", key=key, clock=clock)
    if source_settings.kind == 'SIMULATED':
        layout, seed = strapping_layout(source_settings, package), source_settings.seed

        def simulate():
            motion = routine_motion(package.skeleton, fps=package.fps, routine=guided_routine())
            return SimulatedSource(motion=motion, layout=layout, seed=seed, fps=package.fps,
                                   clock=clock)

        return CalibrationRun(BackgroundSource(simulate, layout, package.fps), package,
                              label="the simulated routine", key=key, clock=clock)
    path = existing_file(source_settings.calibration_file, "calibration recording")
    return CalibrationRun(ReplaySource(str(path), layout=package.layout, realtime=False),
                          package, guided=False, label=str(path), key=key)


def start_calibration(context, clock=time.monotonic):
    """Start a run of the Source panel's source and keep it in the runtime state (the sensor
    rows, which keep the mounts, made first if they are not the model's)."""
    source_settings = settings(context).source
    layout = model_package(context).layout
    if [row.name for row in source_settings.sensors] != list(layout.names):
        show_default_assignment(source_settings, layout)
    run = calibration_run(context, clock).start()
    runtime.state.calibration = run
    return run


def finish_calibration(scene, run):
    """Keep a finished run's mounts in ``scene``'s sensor rows (the Wii rows pinned to the
    remotes measured) -> ``(report type, one line)`` for the report."""
    if run.state != "done":
        return {'ERROR'}, f"calibration: {run.error}"
    source_settings = scene.lowcost_mocap.source
    for row in source_settings.sensors:
        if row.name in run.serials:
            row.serial = run.serials[row.name]
        set_row_mount(source_settings, row, run.result.mounts.get(row.name))
    result = run.result
    worst = max((fit.residual_deg for fit in result.fits if fit.usable), default=0.0)
    text = f"calibrated {len(result.mounts)} of {len(result.fits)} sensors (largest residual " \
           f"{worst:.1f}°)"
    if result.warnings:
        return {'WARNING'}, f"{text}; {result.warnings[0]}"
    return {'INFO'}, text


def poll_calibration(run, scene_name):
    """The calibration's timer: advance the run; when it is over keep its mounts (an undo step
    of their own). Returns the next interval, or None to stop (over, or cancelled: Cancel, a
    file load, the add-on disabled)."""
    if runtime.state.calibration is not run:
        return None
    if run.poll() in ("waiting", "running"):
        redraw_sidebar(sidebar_only=True)
        return POLL_INTERVAL_S
    scene = bpy.data.scenes.get(scene_name) or bpy.context.scene
    kind, text = finish_calibration(scene, run)
    print(f"Low-Cost Mocap: {text}", flush=True)
    if run.state == "done":
        push_undo("Calibrate")
    redraw_sidebar()
    return None


class LOWCOST_MOCAP_OT_calibrate(bpy.types.Operator):
    """Measure how each sensor sits on its limb: follow the countdown's poses (about 20 s). A
    sensor file source reads its Calibration Recording at once"""

    bl_idname = "lowcost_mocap.calibrate"
    bl_label = "Calibrate"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if runtime.state.live is not None:
            cls.poll_message_set("Stop Live first: a calibration needs the sensors alone")
            return False
        source = settings(context).source
        if source.kind == 'FILE' and not source.calibration_file:
            cls.poll_message_set("Choose the Calibration Recording of the sensor files first")
            return False
        return poll_needs(cls, context, missing_model, busy, calibration_source_missing)

    @reports_errors
    def execute(self, context):
        run = start_calibration(context)
        if run.poll() in ("waiting", "running"):
            scene_name = context.scene.name
            runtime.state.start_timer(lambda: poll_calibration(run, scene_name),
                                    first_interval=POLL_INTERVAL_S)
            return {'FINISHED'}
        kind, text = finish_calibration(context.scene, run)
        self.report(kind, text)
        redraw_sidebar(context)
        return {'FINISHED'} if run.state == "done" else {'CANCELLED'}


def calibration_source_missing(context):
    """What the source lacks for a calibration (None: nothing): a simulated routine needs only
    its strapping, Wii Remotes their rows; a Sensor File source calibrates from its own
    recording."""
    source = settings(context).source
    if source.kind == 'SIMULATED' and source.strapping == 'LAYOUT' and not source.strapping_file:
        return "Choose the strapping layout file (Source panel)"
    if source.kind == 'WII':
        return missing_source(context)
    return None


class LOWCOST_MOCAP_OT_calibrate_cancel(bpy.types.Operator):
    """Stop the calibration under way (the mounts stay as they were)"""

    bl_idname = "lowcost_mocap.calibrate_cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        run = runtime.state.calibration
        if run is None or run.finished:
            cls.poll_message_set("No calibration is running")
            return False
        return True

    def execute(self, context):
        runtime.state.cancel_calibration()
        redraw_sidebar(context)
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_calibration_forget(bpy.types.Operator):
    """Forget the calibration of the sensors under the Source panel's source: their readings are
    used as if strapped as recommended"""

    bl_idname = "lowcost_mocap.calibration_forget"
    bl_label = "Forget"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if runtime.state.live is not None:
            cls.poll_message_set("Stop Live first")
            return False
        if not calibrated_rows(settings(context).source):
            cls.poll_message_set("Nothing is calibrated for this source")
            return False
        return poll_needs(cls, context, busy)

    def execute(self, context):
        source_settings = settings(context).source
        for row in source_settings.sensors:
            set_row_mount(source_settings, row, None)
        runtime.state.calibration = None
        redraw_sidebar(context)
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_calibrate, LOWCOST_MOCAP_OT_calibrate_cancel,
           LOWCOST_MOCAP_OT_calibration_forget)
