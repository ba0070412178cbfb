"""The Bake operator: a take synthesized into an action on the target rig while Blender keeps
drawing (modal, so Esc stops it).

The take is the Source panel's (its simulated take, or its sensor file with the file's own
mounts) or the Bake panel's own sensor file (its Mounts file, else the take's own beside it).
The synthesis runs in a child process (:class:`~..bake.BakeRun`); the operator watches it from
a timer, shows the progress in the Bake panel and the window's progress cursor, and stops it on
Esc (nothing is keyed). At the end the keys land on whole scene frames (resampled to the
scene's rate, or the scene set to the take's), the scene's frame range is set to the take and
the action becomes the armature's active action, in one undo step.
"""

import time

import bpy

from ...mocap_core import take_mounts
from .. import runtime
from ..bake import BakeRun
from ..rig import RigHandle
from ..scene_setup import model_path
from .common import (REPORTED_ERRORS, armature, bone_map, busy, existing_file, first_missing,
                     live_mounting, missing_model, missing_rig, model_package, needs_running,
                     poll_needs, redraw_sidebar, reports_errors, scene_fps, settings,
                     simulated_take, strapping_layout)

#: How often the Bake operator looks at its thread, s.
POLL_INTERVAL_S = 0.05


def bake_mounts(bake_settings, sensor_file, layout):
    """``(Mounts or None, path or None)`` for baking ``sensor_file`` (a resolved path): the Bake
    panel's Mounts file, else the take's own beside it."""
    chosen = existing_file(bake_settings.mounts_file, "mounts file") \
        if bake_settings.mounts_file else None
    return take_mounts(sensor_file, layout, chosen)


def bake_take(context, package):
    """``(take options, label, mounts note)`` of what the Bake panel bakes (the options of a
    :class:`~mocap_core.host_synthesis.TakeJob`): the Source panel's simulated take, strapped
    as the panel says and turned by its calibration, or a sensor file with its mounts."""
    bake_settings, source = settings(context).bake, settings(context).source
    if bake_settings.input == 'SOURCE' and source.kind == 'SIMULATED':
        path = simulated_take(source)
        mounts = live_mounting(source, package).mounts
        return ({"bvh": str(path), "seed": source.seed,
                 "layout": strapping_layout(source, package).to_json(),
                 "mounts": None if mounts is None else mounts.to_json()}, path.name, "")
    if bake_settings.input == 'SOURCE':
        path = existing_file(source.sensor_file, "sensor file")
        mounts, mounts_path = take_mounts(path, package.layout)
    else:
        path = existing_file(bake_settings.sensor_file, "sensor file")
        mounts, mounts_path = bake_mounts(bake_settings, path, package.layout)
    note = f" (mounts: {mounts_path.name})" if mounts_path else ""
    return ({"sensor_file": str(path), "mounts": None if mounts is None else mounts.to_json()},
            path.name, note)


def missing_take(context):
    """What the Bake panel's take lacks (None: nothing)."""
    bake_settings, source = settings(context).bake, settings(context).source
    if bake_settings.input == 'FILE':
        return None if bake_settings.sensor_file else "Choose the sensor file to bake"
    if source.kind == 'WII':
        return "Wii Remotes are live only: record a take, or bake a sensor file"
    if source.kind == 'FILE' and not source.sensor_file:
        return "Choose the Source panel's sensor file first"
    if source.kind == 'SIMULATED' and source.take == 'FILE' and not source.bvh_file:
        return "Choose the Source panel's BVH take first"
    return None


def keying_rate(scene, bake_settings, package):
    """The scene's frame rate for the keys (Hz): its own, or with Keys: Take Rate the take's
    (the scene is set to it: ``fps`` the rate rounded, ``fps_base`` making it exact)."""
    if bake_settings.timing == 'TAKE':
        fps = max(1, round(package.fps))
        scene.render.fps, scene.render.fps_base = fps, fps / package.fps
    return scene_fps(scene)


class LOWCOST_MOCAP_OT_bake(bpy.types.Operator):
    """Synthesize the take into a new action, the armature's active action (Esc cancels)"""

    bl_idname = "lowcost_mocap.bake"
    bl_label = "Bake"
    bl_options = {'REGISTER', 'UNDO'}

    _run = None
    _timer = None
    _started = 0.0
    _note = ""

    @classmethod
    def poll(cls, context):
        if runtime.state.live is not None:
            cls.poll_message_set("Stop Live first")
            return False
        return poll_needs(cls, context, lambda c: first_missing(
            c, missing_model, missing_rig, missing_take, busy))

    @reports_errors
    def execute(self, context):
        package = model_package(context)
        take, label, self._note = bake_take(context, package)
        take.update(causal=settings(context).bake.as_live, in_place=settings(context).rig.in_place)
        run = BakeRun(package, model_path(settings(context)), take, RigHandle(armature(context)),
                      bone_map(context), settings(context).bake.action_name, label).start()
        runtime.state.bake, runtime.state.bake_status = run, ""
        self._run, self._started = run, time.monotonic()
        wm = context.window_manager
        self._timer = wm.event_timer_add(POLL_INTERVAL_S, window=context.window)
        wm.progress_begin(0.0, 1.0)
        wm.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if runtime.state.bake is not self._run:  # cancelled elsewhere (a file load, disabled)
            self._end(context)
            return {'CANCELLED'}
        if event.type == 'ESC':
            self.cancel(context)
            self.report({'INFO'}, "bake cancelled: nothing was keyed")
            return {'CANCELLED'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if not self._run.finished:
            context.window_manager.progress_update(self._run.fraction)
            redraw_sidebar(context, sidebar_only=True)
            return {'PASS_THROUGH'}
        return self._finish(context)

    def cancel(self, context):
        self._end(context)
        if runtime.state.bake is self._run:
            runtime.state.cancel_bake("bake cancelled (Esc): nothing was keyed")
        redraw_sidebar(context)

    def _finish(self, context):
        run = self._run
        self._end(context)
        runtime.state.bake = None
        if run.error is not None or run.synthesis.cancelled:
            runtime.state.bake_status = f"bake failed: {run.error or 'cancelled'}"
            self.report({'ERROR'}, runtime.state.bake_status)
            return {'CANCELLED'}
        scene, bake_settings = context.scene, settings(context).bake
        try:
            action, keys = run.key(scene.frame_start,
                                   keying_rate(scene, bake_settings, run.package))
        except REPORTED_ERRORS as error:  # the armature was deleted, its bones changed
            runtime.state.bake_status = f"bake failed: {error}"
            self.report({'ERROR'}, runtime.state.bake_status)
            return {'CANCELLED'}
        if bake_settings.set_range:
            scene.frame_start, scene.frame_end = int(keys.frames[0]), int(keys.frames[-1])
        seconds = time.monotonic() - self._started
        runtime.state.bake_status = (f"baked {run.label} into {action.name!r}: {len(keys)} "
                                     f"keys, frames {keys.frames[0]}-{keys.frames[-1]}, in "
                                     f"{seconds:.1f} s{self._note}")
        self.report({'INFO'}, runtime.state.bake_status)
        print(f"Low-Cost Mocap: {runtime.state.bake_status}", flush=True)
        redraw_sidebar(context)
        return {'FINISHED'}

    def _end(self, context):
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            context.window_manager.progress_end()
            self._timer = None


class LOWCOST_MOCAP_OT_bake_cancel(bpy.types.Operator):
    """Stop the bake under way (nothing is keyed)"""

    bl_idname = "lowcost_mocap.bake_cancel"
    bl_label = "Cancel Bake"

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, needs_running("bake", "No bake is running"))

    def execute(self, context):
        runtime.state.cancel_bake()
        redraw_sidebar(context)
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_bake, LOWCOST_MOCAP_OT_bake_cancel)
