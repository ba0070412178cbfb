"""Rig operators: bone map auto-fill, presets, and the model's own skeleton as an armature."""

import bpy
from bpy.props import StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..rig import BoneMap, build_armature
from .common import absolute, armature, bone_map, model_package, reports_errors, settings, \
    show_bone_map


class LOWCOST_MOCAP_OT_bone_map_auto(bpy.types.Operator):
    """Fill the bone map from the rig's bone names (CMU, Mixamo, Rigify, .L/.R, _l/_r, ...)"""

    bl_idname = "lowcost_mocap.bone_map_auto"
    bl_label = "Auto-Fill"

    @reports_errors
    def execute(self, context):
        package = model_package(context)
        obj = armature(context)
        result = BoneMap.auto_fill(package.joint_names, [bone.name for bone in obj.data.bones])
        show_bone_map(settings(context).rig, result, package.joint_names)
        self.report({'INFO'}, f"mapped {len(result)} of {len(package.joint_names)} joints")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_bone_map_save(bpy.types.Operator, ExportHelper):
    """Save the bone map as a preset (.json)"""

    bl_idname = "lowcost_mocap.bone_map_save"
    bl_label = "Save Preset"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    def invoke(self, context, event):
        self.filepath = settings(context).rig.preset_path or "bone_map.json"
        return super().invoke(context, event)

    @reports_errors
    def execute(self, context):
        bone_map(context).save(absolute(self.filepath))
        settings(context).rig.preset_path = self.filepath
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_bone_map_load(bpy.types.Operator, ImportHelper):
    """Load a bone map preset (.json)"""

    bl_idname = "lowcost_mocap.bone_map_load"
    bl_label = "Load Preset"

    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @reports_errors
    def execute(self, context):
        rig_settings = settings(context).rig
        loaded = BoneMap.load(absolute(self.filepath))
        show_bone_map(rig_settings, loaded, model_package(context).joint_names)
        rig_settings.preset_path = self.filepath
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_create_armature(bpy.types.Operator):
    """Add the model's own skeleton as an armature (selected and active), mapped joint to bone"""

    bl_idname = "lowcost_mocap.create_armature"
    bl_label = "Add Model Armature"
    bl_options = {'REGISTER', 'UNDO'}

    @reports_errors
    def execute(self, context):
        package = model_package(context)
        if context.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        obj = build_armature(package.skeleton, "MocapSkeleton", context.scene.collection,
                             package.rest_root_position)
        for other in context.view_layer.objects.selected:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        rig_settings = settings(context).rig
        rig_settings.armature = obj
        show_bone_map(rig_settings, BoneMap({j: j for j in package.joint_names}),
                      package.joint_names)
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_bone_map_auto, LOWCOST_MOCAP_OT_bone_map_save, LOWCOST_MOCAP_OT_bone_map_load,
           LOWCOST_MOCAP_OT_create_armature)
