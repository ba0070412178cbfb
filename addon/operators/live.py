"""Live driving and recording: a modal operator polls the source on a timer.

The per-tick work is :class:`~..live.LiveSession`'s; the operator only starts it, calls
``tick()`` on TIMER events, shows the figures and ends on Escape or Stop. Stopping leaves the
pose as it is (nothing the user did not ask for is restored).
"""

import time

import bpy

from .. import runtime
from ..bake import retargeter_for
from ..live import LiveSession
from ..rig import PoseWriter
from .common import (REPORTED_ERRORS, armature, bone_map, model_package, open_source,
                     redraw_sidebar, reports_errors, scene_fps, settings, show_sensor_status,
                     take_folder)

#: Timer interval of the live loop, s (faster than the 60 Hz sensor frames).
TICK_INTERVAL_S = 1.0 / 120.0
#: How often the per-sensor status rows are refreshed, s.
STATUS_INTERVAL_S = 0.5


def build_session(context):
    """A LiveSession for the scene's settings: model, source, armature and bone map."""
    package = model_package(context)
    obj = armature(context)
    retargeter = retargeter_for(obj, package, bone_map(context))
    source = open_source(settings(context).source, package)
    synthesizer = package.model.synthesizer()
    return LiveSession(source, synthesizer, retargeter, PoseWriter(obj, retargeter.bone_names))


def tick(context):
    """One timer event: advance the session, copy its figures to the Live panel."""
    session = runtime.state.live
    live = settings(context).live
    if session.tick():
        live.rate_hz = session.stats.rate_hz
        live.tick_ms = session.stats.tick_ms
        now = time.monotonic()
        if now - runtime.state.status_shown_at >= STATUS_INTERVAL_S:
            runtime.state.status_shown_at = now
            show_sensor_status(settings(context).source, session.source.status())
        redraw_sidebar(context)


def finish(operator, context):
    """End the live loop: remove the timer, key a running take, stop the source."""
    state = runtime.state
    if operator._timer is not None:
        context.window_manager.event_timer_remove(operator._timer)
        operator._timer = None
    live = settings(context).live
    if state.live is not None:
        if state.live.recorder is not None:
            stop_recording(context, operator)
        state.live.stop()
    state.live = None
    state.stop_requested = False
    live.running = False
    live.recording = False
    redraw_sidebar(context)


def stop_recording(context, operator):
    """Key the running take onto the armature and report its action."""
    live = settings(context).live
    scene = context.scene
    action = runtime.state.live.stop_recording(armature(context), live.take_name,
                                               scene_fps(scene), runtime.state.record_start_frame)
    live.recording = False
    if action is not None:
        operator.report({'INFO'}, f"recorded action {action.name!r}")
    return action


class MOCAP_OT_live(bpy.types.Operator):
    """Drive the armature live from the sensor source (Esc or Stop ends)"""

    bl_idname = "mocap.live"
    bl_label = "Start Live"
    bl_options = {'REGISTER'}

    _timer = None

    @classmethod
    def poll(cls, context):
        return runtime.state.live is None

    @reports_errors
    def execute(self, context):
        session = build_session(context)
        session.start()
        runtime.state.live = session
        runtime.state.stop_requested = False
        settings(context).live.running = True
        wm = context.window_manager
        self._timer = wm.event_timer_add(TICK_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type == 'ESC' or runtime.state.stop_requested or runtime.state.live is None:
            finish(self, context)
            return {'FINISHED'}
        if event.type == 'TIMER':
            try:
                tick(context)
            except REPORTED_ERRORS as error:
                self.report({'ERROR'}, f"live stopped: {error}")
                finish(self, context)
                return {'CANCELLED'}
        return {'PASS_THROUGH'}

    def cancel(self, context):
        finish(self, context)


class MOCAP_OT_live_stop(bpy.types.Operator):
    """Stop driving the armature (a take being recorded is keyed)"""

    bl_idname = "mocap.live_stop"
    bl_label = "Stop Live"

    @classmethod
    def poll(cls, context):
        return runtime.state.live is not None

    def execute(self, context):
        runtime.state.stop_requested = True
        return {'FINISHED'}


class MOCAP_OT_record_start(bpy.types.Operator):
    """Record the live take: its sensor CSV is written as it goes, its keys on Stop Recording"""

    bl_idname = "mocap.record_start"
    bl_label = "Record"

    @classmethod
    def poll(cls, context):
        return runtime.state.live is not None and runtime.state.live.recorder is None

    @reports_errors
    def execute(self, context):
        live = settings(context).live
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = take_folder(live) / f"{bpy.path.clean_name(live.take_name)}-{stamp}.csv"
        runtime.state.live.start_recording(path)
        runtime.state.record_start_frame = context.scene.frame_current
        live.recording = True
        self.report({'INFO'}, f"recording to {path}")
        return {'FINISHED'}


class MOCAP_OT_record_stop(bpy.types.Operator):
    """End the take and key it into a new action on its own NLA track"""

    bl_idname = "mocap.record_stop"
    bl_label = "Stop Recording"

    @classmethod
    def poll(cls, context):
        return runtime.state.live is not None and runtime.state.live.recorder is not None

    @reports_errors
    def execute(self, context):
        stop_recording(context, self)
        return {'FINISHED'}


CLASSES = (MOCAP_OT_live, MOCAP_OT_live_stop, MOCAP_OT_record_start, MOCAP_OT_record_stop)
