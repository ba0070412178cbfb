"""The 3D Viewport sidebar tab "Mocap": Model, Source, Rig, Live, Bake."""

import bpy

from . import runtime


class MocapPanel:
    """Shared placement of the add-on's panels."""

    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "Mocap"


class VIEW3D_PT_mocap_model(MocapPanel, bpy.types.Panel):
    bl_label = "Model"

    def draw(self, context):
        model = context.scene.lowcost_mocap.model
        layout = self.layout
        layout.prop(model, "filepath")
        layout.operator("mocap.load_model", icon='FILE_REFRESH')
        if model.status:
            layout.label(text=model.status)
        box = layout.box()
        box.label(text="Train", icon='MODIFIER')
        box.prop(model, "train_input")
        box.prop(model, "method")
        column = box.column(align=True)
        if model.method in {'lle', 'pca'}:
            for name in ("n_components", "n_neighbors", "n_clusters", "rbf_centers"):
                column.prop(model, name)
        elif model.method == 'knn':
            column.prop(model, "n_neighbors")
        box.prop(model, "seed")
        if model.training:
            box.progress(factor=model.progress, text=model.status)
        box.operator("mocap.train_model", icon='PLAY')


class VIEW3D_PT_mocap_source(MocapPanel, bpy.types.Panel):
    bl_label = "Source"

    def draw(self, context):
        source = context.scene.lowcost_mocap.source
        layout = self.layout
        layout.prop(source, "kind", expand=True)
        if source.kind == 'FILE':
            layout.prop(source, "sensor_file")
        elif source.kind == 'SIMULATED':
            layout.prop(source, "bvh_file")
            layout.prop(source, "seed")
        else:
            row = layout.row(align=True)
            row.operator("mocap.devices_scan", icon='VIEWZOOM')
            row.operator("mocap.devices_default_assignment", icon='LOOP_BACK')
            layout.label(text=f"Remotes found: {source.remotes_found}")
            for sensor in source.sensors:
                row = layout.row(align=True)
                row.label(text=sensor.name,
                          icon='CHECKMARK' if sensor.connected and not sensor.stale else 'ERROR')
                row.prop(sensor, "remote", text="")
                row.prop(sensor, "accelerometer", text="")
                battery = "?" if sensor.battery < 0 else f"{sensor.battery:.0%}"
                row.label(text=f"{sensor.rate_hz:.0f} Hz  {battery}")


class VIEW3D_PT_mocap_rig(MocapPanel, bpy.types.Panel):
    bl_label = "Rig"

    def draw(self, context):
        rig = context.scene.lowcost_mocap.rig
        layout = self.layout
        layout.prop(rig, "armature")
        row = layout.row(align=True)
        row.operator("mocap.bone_map_auto", icon='AUTO')
        row.operator("mocap.create_armature", icon='ARMATURE_DATA')
        row = layout.row(align=True)
        row.operator("mocap.bone_map_load", icon='FILEBROWSER')
        row.operator("mocap.bone_map_save", icon='FILE_TICK')
        obj = rig.armature
        for item in rig.bone_map:
            row = layout.row(align=True)
            row.label(text=item.name)
            if obj is not None:
                row.prop_search(item, "bone", obj.data, "bones", text="")
            else:
                row.prop(item, "bone", text="")


class VIEW3D_PT_mocap_live(MocapPanel, bpy.types.Panel):
    bl_label = "Live"

    def draw(self, context):
        live = context.scene.lowcost_mocap.live
        layout = self.layout
        if runtime.state.live is None:
            layout.operator("mocap.live", icon='PLAY')
        else:
            layout.operator("mocap.live_stop", icon='PAUSE')
            layout.label(text=f"{live.rate_hz:.1f} fps, {live.tick_ms:.2f} ms per frame")
        layout.prop(live, "take_dir")
        layout.prop(live, "take_name")
        if live.recording:
            layout.operator("mocap.record_stop", icon='SNAP_FACE')
        else:
            layout.operator("mocap.record_start", icon='REC')


class VIEW3D_PT_mocap_bake(MocapPanel, bpy.types.Panel):
    bl_label = "Bake"

    def draw(self, context):
        bake = context.scene.lowcost_mocap.bake
        layout = self.layout
        layout.prop(bake, "sensor_file")
        layout.prop(bake, "action_name")
        layout.operator("mocap.bake", icon='ACTION')


CLASSES = (VIEW3D_PT_mocap_model, VIEW3D_PT_mocap_source, VIEW3D_PT_mocap_rig,
           VIEW3D_PT_mocap_live, VIEW3D_PT_mocap_bake)
