"""Try the Demo: the first run in one click, no hardware and no training.

It loads the pretrained model, picks the Simulated source with an embedded take strapped as
the model was trained, and adds the model's own armature beside what the scene shows (or
reuses the one an earlier click added); Start Live then drives it.
"""

import bpy

from .. import runtime
from ..properties import DEMO_TAKE
from ..scene_setup import load_bundled_model, show_model
from .common import UserError, redraw_sidebar, reports_errors, settings
from .rig import add_model_armature, free_spot

#: The name of the armature the demo adds.
DEMO_ARMATURE = "MocapDemo"


def demo_armature(context):
    """The demo's armature of an earlier click, if it is still in the scene."""
    obj = bpy.data.objects.get(DEMO_ARMATURE)
    if obj is not None and obj.type == 'ARMATURE' and context.scene in obj.users_scene:
        return obj
    return None


def frame_in_view(context, obj):
    """Frame ``obj`` in the 3D Viewport the operator was called from (if any)."""
    area = context.area
    if area is None or area.type != 'VIEW_3D':
        return
    region = next((r for r in area.regions if r.type == 'WINDOW'), None)
    with context.temp_override(area=area, region=region, selected_objects=[obj],
                               active_object=obj):
        if bpy.ops.view3d.view_selected.poll():
            bpy.ops.view3d.view_selected()


class LOWCOST_MOCAP_OT_try_demo(bpy.types.Operator):
    """Load the pretrained model, pick the Simulated source with an embedded take and add the
    model's armature: then press Start Live"""

    bl_idname = "lowcost_mocap.try_demo"
    bl_label = "Try the Demo"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if runtime.state.bundled_model is None:
            cls.poll_message_set("This installation has no pretrained model: Train Default "
                                 "Model first (Model panel)")
            return False
        if runtime.state.live is not None or runtime.state.bake is not None:
            cls.poll_message_set("Stop Live or the bake first")
            return False
        return True

    @reports_errors
    def execute(self, context):
        package = load_bundled_model()
        if package is None:
            raise UserError(runtime.state.model_status or "the pretrained model is missing")
        scene_settings = settings(context)
        scene_settings.model.filepath = ""
        source = scene_settings.source
        source.kind, source.take, source.strapping = 'SIMULATED', DEMO_TAKE, 'MODEL'
        obj = demo_armature(context)
        if obj is None:
            obj = add_model_armature(context, package, DEMO_ARMATURE, free_spot(context))
        else:
            scene_settings.rig.armature = obj
        show_model(scene_settings, package, pretrained=True)
        frame_in_view(context, obj)
        redraw_sidebar(context)
        self.report({'INFO'}, "the demo is ready: press Start Live (Live panel)")
        return {'FINISHED'}


CLASSES = (LOWCOST_MOCAP_OT_try_demo,)
