"""Calibrate: measure how each sensor sits on its limb, from the Source panel's source.

The operator starts a :class:`~..calibration.CalibrationRun` and polls it from a timer (the
interface stays responsive; the Source panel shows the countdown): the Wii Remotes, or a
simulated routine (``calibration.guided_routine`` on the model's skeleton, strapped as the
Source panel's Strapping says, for demos and tests), guided in real time; a recorded routine
(Sensor File source: its Calibration Recording) solved at once. At the end the mounts go into
the sensor rows, each for the device that feeds it (:func:`~.common.mount_key`; the Wii rows are
pinned to the serials of the remotes measured), where Live, recording and Save Assignment take
them from. The run and its report are runtime state, never saved in the .blend.
"""

import time

import bpy

from .. import runtime
from ..calibration import CalibrationRun
from .common import (existing_file, model_package, redraw_sidebar, reports_errors,
                     sensor_assignment, set_row_mount, settings, source_key, strapping_layout)

#: How often the Calibrate operator polls its run, s.
POLL_INTERVAL_S = 0.1


def calibration_run(context, clock=time.monotonic):
    """A new (not started) CalibrationRun of the Source panel's source and the model; ``clock``
    (s) times the run and a simulated routine alike."""
    from ...mocap_core.calibration.routine import guided_routine, routine_motion
    from ...mocap_core.devices.sources import ReplaySource, SimulatedSource, WiiSource
    from ..live import BackgroundSource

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
    """Start a run of the Source panel's source and keep it in the runtime state."""
    run = calibration_run(context, clock).start()
    runtime.state.calibration = run
    return run


def finish_calibration(context, run):
    """Keep a finished run's mounts in the sensor rows (the Wii rows pinned to the remotes
    measured) -> ``(report type, one line)`` for the operator's report."""
    if run.state != "done":
        return {'ERROR'}, f"calibration: {run.error}"
    source_settings = settings(context).source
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


class MOCAP_OT_calibrate(bpy.types.Operator):
    """Measure how each sensor sits on its limb: follow the countdown's poses (about 20 s). A
    sensor file source reads its Calibration Recording at once"""

    bl_idname = "mocap.calibrate"
    bl_label = "Calibrate"

    _run = None
    _timer = None

    @classmethod
    def poll(cls, context):
        run = runtime.state.calibration
        return runtime.state.live is None and (run is None or run.finished)

    @reports_errors
    def execute(self, context):
        self._run = start_calibration(context)
        if self._run.poll() in ("waiting", "running"):
            wm = context.window_manager
            self._timer = wm.event_timer_add(POLL_INTERVAL_S, window=context.window)
            wm.modal_handler_add(self)
            return {'RUNNING_MODAL'}
        return self._finish(context)

    def modal(self, context, event):
        if runtime.state.calibration is not self._run:  # cancelled, or a file was loaded
            self._end(context)
            return {'CANCELLED'}
        if event.type == 'ESC':
            self.cancel(context)
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if self._run.poll() in ("waiting", "running"):
            redraw_sidebar(context)
            return {'PASS_THROUGH'}
        self._end(context)
        return self._finish(context)

    def cancel(self, context):
        self._end(context)
        if runtime.state.calibration is self._run:
            runtime.state.cancel_calibration()

    def _finish(self, context):
        kind, text = finish_calibration(context, self._run)
        self.report(kind, text)
        redraw_sidebar(context)
        return {'FINISHED'} if self._run.state == "done" else {'CANCELLED'}

    def _end(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None


class MOCAP_OT_calibrate_cancel(bpy.types.Operator):
    """Stop the calibration under way (the mounts stay as they were)"""

    bl_idname = "mocap.calibrate_cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        run = runtime.state.calibration
        return run is not None and not run.finished

    def execute(self, context):
        runtime.state.cancel_calibration()
        redraw_sidebar(context)
        return {'FINISHED'}


class MOCAP_OT_calibration_forget(bpy.types.Operator):
    """Forget the calibration of the sensors under the Source panel's source: their readings are
    used as if strapped as recommended"""

    bl_idname = "mocap.calibration_forget"
    bl_label = "Forget"

    @classmethod
    def poll(cls, context):
        return MOCAP_OT_calibrate.poll(context)

    def execute(self, context):
        source_settings = settings(context).source
        for row in source_settings.sensors:
            set_row_mount(source_settings, row, None)
        runtime.state.calibration = None
        redraw_sidebar(context)
        return {'FINISHED'}


CLASSES = (MOCAP_OT_calibrate, MOCAP_OT_calibrate_cancel, MOCAP_OT_calibration_forget)
