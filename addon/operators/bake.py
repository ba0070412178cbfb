"""The Bake operator: a sensor file synthesized straight into an action on the target rig."""

import bpy

from ..bake import bake_sensor_file
from .common import (REPORTED_ERRORS, armature, bone_map, existing_file, model_package,
                     scene_fps, settings)


class MOCAP_OT_bake(bpy.types.Operator):
    """Synthesize the sensor file into a new action on the armature (own NLA track)"""

    bl_idname = "mocap.bake"
    bl_label = "Bake"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        scene = context.scene
        bake_settings = settings(context).bake
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            action = bake_sensor_file(
                armature(context), model_package(context), bone_map(context),
                existing_file(bake_settings.sensor_file, "sensor file"),
                bake_settings.action_name, scene.frame_start, scene_fps(scene),
                progress=wm.progress_update)
        except REPORTED_ERRORS as error:
            self.report({'ERROR'}, str(error))
            return {'CANCELLED'}
        finally:
            wm.progress_end()
        self.report({'INFO'}, f"baked action {action.name!r}")
        return {'FINISHED'}


CLASSES = (MOCAP_OT_bake,)
