"""The Bake operator: a sensor file synthesized straight into an action on the target rig, its
readings turned into the model's mounting with the Bake panel's Mounts file, else the take's own
(beside it)."""

import bpy

from ...mocap_core.mounts import take_mounts
from ..bake import bake_sensor_file
from .common import armature, bone_map, existing_file, model_package, reports_errors, \
    scene_fps, settings


def bake_mounts(bake_settings, sensor_file, layout):
    """``(Mounts or None, path or None)`` for baking ``sensor_file`` (a resolved path): the Bake
    panel's Mounts file, else the take's own beside it."""
    chosen = existing_file(bake_settings.mounts_file, "mounts file") \
        if bake_settings.mounts_file else None
    return take_mounts(sensor_file, layout, chosen)


class LOWCOST_MOCAP_OT_bake(bpy.types.Operator):
    """Synthesize the sensor file into a new action on the armature (own NLA track)"""

    bl_idname = "lowcost_mocap.bake"
    bl_label = "Bake"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        scene = context.scene
        bake_settings = settings(context).bake
        obj, package, mapping = armature(context), model_package(context), bone_map(context)
        path = existing_file(bake_settings.sensor_file, "sensor file")
        mounts, mounts_path = bake_mounts(bake_settings, path, package.layout)
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            action = bake_sensor_file(obj, package, mapping, path, bake_settings.action_name,
                                      scene.frame_start, scene_fps(scene),
                                      progress=wm.progress_update, mounts=mounts)
        finally:
            wm.progress_end()
        self.report({'INFO'}, f"baked action {action.name!r}"
                    + (f" (mounts: {mounts_path.name})" if mounts_path else ""))
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_bake,)
