"""Rig operators: bone map auto-fill, presets, and the model's own skeleton as an armature."""

import bpy
from bpy.props import StringProperty
from mathutils import Vector
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ...mocap_core import BoneMap
from ..rig import build_armature
from ..scene_setup import absolute, fill_bone_map, show_bone_map
from .common import (armature, bone_map, missing_model, model_package, poll_needs,
                     reports_errors, settings)


def missing_armature(context):
    """The tooltip of a button that needs an armature chosen (None: one is)."""
    obj = settings(context).rig.armature
    if obj is None or obj.type != 'ARMATURE':
        return "Choose the armature first (Rig panel), or Add Model Armature"
    return None


def missing_bone_map(context):
    """The tooltip of a button that needs a filled bone map (None: it is)."""
    if not any(item.bone for item in settings(context).rig.bone_map):
        return "The bone map is empty: Auto-Fill it first"
    return None


class LOWCOST_MOCAP_OT_bone_map_auto(bpy.types.Operator):
    """Fill the bone map from the rig's bone names (CMU, Mixamo, Rigify, .L/.R, _l/_r, ...)"""

    bl_idname = "lowcost_mocap.bone_map_auto"
    bl_label = "Auto-Fill"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_model, missing_armature)

    @reports_errors
    def execute(self, context):
        package = model_package(context)
        armature(context)
        result = fill_bone_map(settings(context), package)
        self.report({'INFO'}, f"mapped {len(result)} of {len(package.joint_names)} joints")
        return {'FINISHED'}


class LOWCOST_MOCAP_OT_bone_map_save(bpy.types.Operator, ExportHelper):
    """Save the bone map as a preset (.json)"""

    bl_idname = "lowcost_mocap.bone_map_save"
    bl_label = "Save Preset"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_bone_map)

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
    bl_options = {'REGISTER', 'UNDO'}

    filter_glob: StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_model)

    @reports_errors
    def execute(self, context):
        rig_settings = settings(context).rig
        loaded = BoneMap.load(absolute(self.filepath))
        show_bone_map(rig_settings, loaded, model_package(context).joint_names)
        rig_settings.preset_path = self.filepath
        return {'FINISHED'}


def free_spot(context, margin=1.0):
    """A place on the ground beside what the scene shows: ``margin`` m to the right (+X) of
    its visible objects' bounds (the origin in an empty scene)."""
    right = None
    for obj in context.view_layer.objects:
        if obj.visible_get() and obj.type in {'MESH', 'ARMATURE', 'CURVE', 'SURFACE', 'META',
                                              'FONT'}:
            x = max((obj.matrix_world @ Vector(corner)).x for corner in obj.bound_box)
            right = x if right is None else max(right, x)
    return (0.0, 0.0, 0.0) if right is None else (right + margin, 0.0, 0.0)


def add_model_armature(context, package, name="MocapSkeleton", location=(0, 0, 0)):
    """The model's own skeleton as a new armature at ``location``, selected, active and chosen
    as the rig with its bone map (joint to bone of the same name). Returns the object."""
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    obj = build_armature(package.skeleton, name, context.scene.collection,
                         package.rest_root_position, location)
    for other in context.view_layer.objects.selected:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    rig_settings = settings(context).rig
    rig_settings.armature = obj
    show_bone_map(rig_settings, BoneMap.identity(package.joint_names), package.joint_names)
    return obj


class LOWCOST_MOCAP_OT_create_armature(bpy.types.Operator):
    """Add the model's own skeleton as an armature (selected and active), mapped joint to bone"""

    bl_idname = "lowcost_mocap.create_armature"
    bl_label = "Add Model Armature"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return poll_needs(cls, context, missing_model)

    @reports_errors
    def execute(self, context):
        add_model_armature(context, model_package(context),
                           location=tuple(context.scene.cursor.location))
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_bone_map_auto, LOWCOST_MOCAP_OT_bone_map_save,
           LOWCOST_MOCAP_OT_bone_map_load, LOWCOST_MOCAP_OT_create_armature)
