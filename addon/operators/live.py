"""Live driving and recording: a modal operator polls the source on a timer (modal, so Esc
stops it).

The per-tick work is the core's :class:`~mocap_core.live.session.LiveSession`; the operator
only starts it, calls ``tick()`` on TIMER events and ends on Escape. Every way a session ends
goes through :func:`end_live` (Stop, Escape, the end of a replay, a failed tick, a deleted rig, a
file load, disabling the add-on): it keys a running take, stops the source, removes the timer
and leaves an :class:`~mocap_core.live.session.EndedRun` for the Live panel, so no half state
survives. A take is keyed on whole scene frames onto an NLA track of its own, in an undo step of
its own (Ctrl+Z afterwards undoes what came after, never past the take). Undo and redo
(``bpy.app.handlers``) only make the session set its rig up again; a file load ends it.
Stopping leaves the pose as it is (nothing the user did not ask for is restored).
"""

import time

import bpy
from bpy.app.handlers import persistent

from ...mocap_core import EndedRun, LiveEnded, LiveSession, resample_keys, synthesis_of
from .. import keying, runtime, scene_setup
from ..rig import RigHandle, rig_setup
from .common import (REPORTED_ERRORS, armature, busy, first_missing, live_mounting,
                     missing_model, missing_rig, missing_source, model_package, needs_running,
                     open_source, poll_needs, push_undo, redraw_sidebar, reports_errors, scene_bone_map,
                     scene_fps, settings, show_sensor_status, take_folder)

#: Timer interval of the live loop, s (faster than the 60 Hz sensor frames).
TICK_INTERVAL_S = 1.0 / 120.0
#: How often the per-sensor status rows are refreshed, s.
STATUS_INTERVAL_S = 0.5


def build_session(context):
    """A LiveSession for the scene's settings: model, source, armature, bone map (read from the
    scene again whenever the rig is set up anew, e.g. after an undo) and the mounts
    (:func:`~.common.live_mounting`)."""
    package = model_package(context)
    setup = rig_setup(package, lambda: scene_bone_map(bpy.context.scene))
    source_settings = settings(context).source
    scene_setup.check_files(settings(context))  # the panels say which mounts it uses
    in_place = settings(context).rig.in_place
    return LiveSession(open_source(source_settings, package), synthesis_of(package, in_place),
                       RigHandle(armature(context)), setup,
                       mounting=live_mounting(source_settings, package))


def tick(context):
    """One timer event: advance the session, refresh the sensor rows now and then, and end the
    session when its replay has ended."""
    session = runtime.state.live
    if session.tick():
        runtime.state.live_ran = True
        now = time.monotonic()
        if now - runtime.state.status_shown_at >= STATUS_INTERVAL_S:
            runtime.state.status_shown_at = now
            show_sensor_status(session.source.status())
        redraw_sidebar(context)
    elif session.ended:
        end_live("the replay ended", ended=True)


def key_recorded_take(obj, take, scene):
    """Key a :class:`~mocap_core.live.recorder.RecordedTake` onto ``obj``: whole scene frames
    from its start frame, on an NLA track of its own; the scene's end frame moves out to the
    take's end if it was before. Returns the action."""
    keys = resample_keys(take.times, take.rotations, take.scene_fps, take.start_frame,
                         take.locations)
    action = keying.key_take(obj, keys, take.action_name, take.bone_names, take.root_bone)
    if scene is not None and scene.frame_end < keys.frames[-1]:
        scene.frame_end = int(keys.frames[-1])
    return action


def stop_recording(session):
    """End the session's take and key it onto its rig -> the action, or None (no frames)."""
    take = session.stop_recording()
    if take is None:
        return None
    return key_recorded_take(session.rig.require(), take, bpy.context.scene)


def end_live(reason, ended=False, error=False, key_take=True, undo=True):
    """End the running session, if any: key a running take onto the rig (if it is still
    there and ``key_take``; in an undo step of its own if ``undo``: the operator ending it
    pushes its own otherwise), stop the source, remove the timer, and leave an EndedRun saying
    ``reason`` for the Live panel. Returns that EndedRun (None if nothing was running)."""
    session = runtime.state.live
    if session is None:
        return None
    runtime.state.live = None
    notes = [reason]
    if session.recorder is not None and not key_take:
        notes.append(f"no action was keyed (the take's sensor CSV is kept: "
                     f"{session.recorder.csv_path}; Bake turns it into an action)")
    elif session.recorder is not None:
        try:
            action = stop_recording(session)
            if action is not None:
                notes.append(f"recorded action {action.name!r}")
                if undo:
                    push_undo(f"Record {action.name}")
        except REPORTED_ERRORS as problem:
            notes.append(str(problem))
            error = True
    session.stop()
    if session.timer is not None:
        bpy.context.window_manager.event_timer_remove(session.timer)
        session.timer = None
    run = EndedRun("; ".join(notes), session.stats, ended=ended, error=error,
                           mounting=session.mounting)
    runtime.state.ended = run
    print(f"Low-Cost Mocap: live {'ended' if ended else 'stopped'}: {run.message}", flush=True)
    redraw_sidebar(bpy.context)
    return run


@persistent
def rig_changed_handler(*_args):
    """``undo_post`` / ``redo_post``: the data was replaced; the session re-finds its rig."""
    if runtime.state.live is not None:
        runtime.state.live.rig_changed()


#: What ``load_pre`` ended, for ``load_post`` to say in the new file's panels.
_ENDED_BY_LOAD = {}


@persistent
def file_loading_handler(*_args):
    """``load_pre``: another file replaces this one: end the session before its rig goes, a
    calibration under way (its mounts belong to this file's sensor rows), a bake (its action
    would land in this file) and a training (its model would be loaded into this file's
    settings); what was ended is said again once the new file is open."""
    state = runtime.state
    training, bake = state.training is not None, state.bake is not None
    run = end_live("another file was opened", error=True, key_take=False)
    state.cancel_calibration()
    state.cancel_bake("bake cancelled: another file was opened")
    state.cancel_training("training cancelled: another file was opened")
    _ENDED_BY_LOAD.update(ended=run, model_status=state.model_status if training else None,
                          bake_status=state.bake_status if bake else None)


@persistent
def file_loaded_handler(*_args):
    """``load_post``: the new file's scene gets its model and the old file's messages go, but
    for what the load itself ended (a live take not keyed, a training cancelled)."""
    scene_setup.file_loaded(bpy.context.scene)
    for name, value in _ENDED_BY_LOAD.items():
        if value is not None:
            setattr(runtime.state, name, value)
    _ENDED_BY_LOAD.clear()


#: ``bpy.app.handlers`` list name -> handler, added by :func:`add_handlers`.
HANDLERS = {"undo_post": rig_changed_handler, "redo_post": rig_changed_handler,
            "load_pre": file_loading_handler, "load_post": file_loaded_handler}


def add_handlers():
    """Add :data:`HANDLERS` (once)."""
    for name, handler in HANDLERS.items():
        handlers = getattr(bpy.app.handlers, name)
        if handler not in handlers:
            handlers.append(handler)


def remove_handlers():
    """Remove :data:`HANDLERS`."""
    for name, handler in HANDLERS.items():
        handlers = getattr(bpy.app.handlers, name)
        while handler in handlers:
            handlers.remove(handler)


def missing_for_live(context):
    """What Start Live needs before it can run (None: nothing)."""
    if runtime.state.live is not None:
        return "Live is running"
    return first_missing(context, missing_model, missing_source, missing_rig, busy)


class LOWCOST_MOCAP_OT_live(bpy.types.Operator):
    """Drive the armature live from the sensor source (Esc or Stop ends)"""

    bl_idname = "lowcost_mocap.live"
    bl_label = "Start Live"
    bl_options = {'REGISTER'}

    _session = None

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_for_live)

    @reports_errors
    def execute(self, context):
        session = build_session(context)
        session.start()
        runtime.state.live = session
        runtime.state.ended = None
        self._session = session
        wm = context.window_manager
        session.timer = wm.event_timer_add(TICK_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if runtime.state.live is not self._session:  # ended elsewhere (Stop, file load, ...)
            return {'FINISHED'}
        if event.type == 'ESC':
            end_live("Esc was pressed")
            return {'FINISHED'}
        if event.type == 'TIMER':
            try:
                tick(context)
            except Exception as problem:  # whatever it is, never leave a half-running session
                text = str(problem) if isinstance(problem, REPORTED_ERRORS) \
                    else f"{type(problem).__name__}: {problem}"
                end_live(text, error=True)
                self.report({'ERROR'}, f"live stopped: {text}")
                return {'CANCELLED'}
        return {'PASS_THROUGH'}

    def cancel(self, context):
        if runtime.state.live is self._session:
            end_live("cancelled")


#: The poll check of the buttons that need Live running.
LIVE_RUNNING = needs_running("live", "Live is not running")


class LOWCOST_MOCAP_OT_live_stop(bpy.types.Operator):
    """Stop driving the armature (a take being recorded is keyed)"""

    bl_idname = "lowcost_mocap.live_stop"
    bl_label = "Stop Live"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, LIVE_RUNNING)

    def execute(self, context):
        run = end_live("Stop Live was pressed", undo=False)  # this operator's own undo step
        self.report({'WARNING'} if run.error else {'INFO'}, f"live stopped: {run.message}")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_record_start(bpy.types.Operator):
    """Record the live take: its sensor CSV is written as it goes, its keys on Stop Recording"""

    bl_idname = "lowcost_mocap.record_start"
    bl_label = "Record"

    @classmethod
    def poll(cls, context):
        live = runtime.state.live
        if live is None:
            cls.poll_message_set("Start Live first: Record keeps what Live shows")
            return False
        if live.recorder is not None:
            cls.poll_message_set("Already recording")
            return False
        return True

    @reports_errors
    def execute(self, context):
        live = settings(context).live
        name = live.take_name or "Take"
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = take_folder(live) / f"{bpy.path.clean_name(name)}-{stamp}.csv"
        runtime.state.live.start_recording(path, name, scene_fps(context.scene),
                                           context.scene.frame_current)
        self.report({'INFO'}, f"recording to {path}")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_record_stop(bpy.types.Operator):
    """End the take and key it on whole scene frames into a new action on its own NLA track"""

    bl_idname = "lowcost_mocap.record_stop"
    bl_label = "Stop Recording"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        live = runtime.state.live
        if live is None or live.recorder is None:
            cls.poll_message_set("Not recording")
            return False
        return True

    def execute(self, context):
        try:
            action = stop_recording(runtime.state.live)
        except LiveEnded as problem:
            self.report({'ERROR'}, str(problem))
            return {'CANCELLED'}
        if action is not None:
            self.report({'INFO'}, f"recorded action {action.name!r}")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_live_back_to_origin(bpy.types.Operator):
    """Bring the live armature back to its origin, facing forward (the performer's travel so
    far is forgotten; a take being recorded keeps its own)"""

    bl_idname = "lowcost_mocap.live_back_to_origin"
    bl_label = "Back to Origin"

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, LIVE_RUNNING)

    def execute(self, context):
        runtime.state.live.back_to_origin()
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_live, LOWCOST_MOCAP_OT_live_stop, LOWCOST_MOCAP_OT_record_start,
           LOWCOST_MOCAP_OT_record_stop, LOWCOST_MOCAP_OT_live_back_to_origin)
