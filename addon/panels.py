"""The 3D Viewport sidebar tab "Mocap": Model, Source (with Calibration and the Recommended
Strapping, a collapsible part of it), Rig, Live, Bake."""

import textwrap

import bpy

from ..mocap_core import DEFAULT_METHOD, METHODS, SensorLayout
from ..mocap_core.calibration.wording import strapping_words
from ..mocap_core.devices.sources import WiiSource
from ..mocap_core.mounts import mounts_path
from . import runtime
from .calibration import step_text
from .training import none_toggle
from .operators.common import absolute, row_mount, source_key

#: Width of a character of the interface font at a UI scale of 1, px (for wrapping; generous,
#: since the font is proportional).
CHAR_WIDTH_PX = 7.5
#: What a wrapped line cannot use of the region's width at a UI scale of 1: the panel's and a
#: box's margins and a leading icon, px (checked on screenshots at the default sidebar width).
LINE_MARGIN_PX = 70
#: Characters per line when the region's width is unknown (background drawing).
DEFAULT_LINE_CHARS = 48
#: Share of a bone map row taken by the joint's name (the rest is the bone field).
BONE_LABEL_SHARE = 0.42
#: Share of a sensor row taken by the sensor's name (the rest: remote and accelerometer).
SENSOR_LABEL_SHARE = 0.5
#: Share of a training parameter's row taken by its None toggle ("Auto (BIC)"; the rest: the
#: number with its label, "Components 40", uncut at the default sidebar width).
NONE_TOGGLE_SHARE = 0.4
#: Share of a calibration row taken by the sensor's name (the rest: its status, or the status
#: goes on a line of its own when it is longer than that share holds).
CALIBRATION_LABEL_SHARE = 0.6


def line_chars(context):
    """How many characters fit on a line of the context's region."""
    region = getattr(context, "region", None)
    if region is None or region.width <= 1:
        return DEFAULT_LINE_CHARS
    scale = context.preferences.system.ui_scale
    return max(16, int((region.width - LINE_MARGIN_PX * scale) / (CHAR_WIDTH_PX * scale)))


def wrapped_lines(text, width):
    """``text`` cut into lines of at most ``width`` characters; each line keeps its indentation
    (the setup hints indent commands), blank lines are dropped."""
    lines = []
    for line in text.splitlines():
        indent = line[:len(line) - len(line.lstrip())]
        lines += textwrap.wrap(line.strip(), width=max(width, len(indent) + 8),
                               initial_indent=indent, subsequent_indent=indent + "  ",
                               break_on_hyphens=False)
    return lines


def draw_lines(layout, context, text, icon='NONE'):
    """``text`` as wrapped labels, the first one with ``icon``."""
    column = layout.column(align=True)
    for index, line in enumerate(wrapped_lines(text, line_chars(context))):
        column.label(text=line, icon=icon if index == 0 else ('BLANK1' if icon != 'NONE'
                                                               else 'NONE'))


def draw_problem(layout, context, text, icon='INFO'):
    """A message in a box as a short status, its first line; when there is more (setup steps,
    commands), a button copies the whole text to the clipboard."""
    lines = text.strip().splitlines()
    if not lines:
        return
    box = layout.box()
    draw_lines(box, context, lines[0], icon)
    if len(lines) > 1:
        box.operator("mocap.copy_text", text="Copy Setup Steps", icon='COPYDOWN').text = text


def draw_path(layout, data, name):
    """A file or folder field under its own label (a label beside it would be cut short)."""
    column = layout.column(align=True)
    column.label(text=data.bl_rna.properties[name].name)
    column.prop(data, name, text="")


def live_wii_source():
    """The running live session's WiiSource, or None."""
    session = runtime.state.live
    source = None if session is None else session.source
    return source if isinstance(source, WiiSource) else None


def battery_text(battery):
    """A battery fraction as text ("?" when unknown: None)."""
    return "battery ?" if battery is None else f"battery {battery:.0%}"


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
        draw_path(layout, model, "filepath")
        layout.operator("mocap.load_model", icon='FILE_REFRESH')
        if runtime.state.model_status:
            draw_lines(layout, context, runtime.state.model_status)
        box = layout.box()
        box.label(text="Train", icon='MODIFIER')
        draw_path(box, model, "train_input")
        box.prop(model, "method")
        column = box.column(align=True)
        fields = getattr(model.train_params, model.method)
        for option in METHODS[model.method].options():
            draw_training_field(column, fields, option)
        box.prop(model, "seed")
        box.operator("mocap.train_model", icon='PLAY')
        box = layout.box()
        box.label(text="Default Model", icon='ARMATURE_DATA')
        draw_lines(box, context, f"{DEFAULT_METHOD} on the embedded CMU takes")
        draw_path(box, model, "default_output")
        box.operator("mocap.train_default_model", icon='PLAY')
        if runtime.state.training is not None:
            done = runtime.state.training_progress
            layout.progress(factor=done, text=f"Training {done:.0%}")
            layout.operator("mocap.train_cancel", icon='CANCEL')


def draw_training_field(layout, fields, option):
    """A training parameter's field; an optional integer's None toggle beside it ("Auto
    (BIC)" | "Clusters 2"), the number greyed out and unused while the toggle is on."""
    toggle = none_toggle(option)
    if toggle is None:
        layout.prop(fields, option.name)
        return
    row = layout.split(factor=NONE_TOGGLE_SHARE, align=True)
    row.prop(fields, toggle, toggle=True)
    number = row.row(align=True)
    number.enabled = not getattr(fields, toggle)
    number.prop(fields, option.name)


class VIEW3D_PT_mocap_source(MocapPanel, bpy.types.Panel):
    bl_label = "Source"

    def draw(self, context):
        source = context.scene.lowcost_mocap.source
        layout = self.layout
        layout.prop(source, "kind", expand=True)
        if source.kind == 'FILE':
            draw_path(layout, source, "sensor_file")
        elif source.kind == 'SIMULATED':
            draw_path(layout, source, "bvh_file")
            layout.prop(source, "seed")
            layout.prop(source, "strapping")
            if source.strapping == 'LAYOUT':
                draw_path(layout, source, "strapping_file")
        else:
            draw_wii(layout, context, source)
        draw_calibration(layout, context, source)
        draw_strapping(layout, context, context.scene.lowcost_mocap)


def draw_calibration(layout, context, source):
    """The Calibration box: a run under way (its countdown and progress), else Calibrate and
    the last report for this source (one row per sensor, then the warnings), or the mounts the
    sensor rows keep for it."""
    box = layout.box()
    box.label(text="Calibration", icon='ORIENTATION_GIMBAL')
    run = runtime.state.calibration
    if run is not None and not run.finished:
        draw_run(box, context, run)
        return
    if source.kind == 'FILE':
        draw_path(box, source, "calibration_file")
    calibrated = [row for row in source.sensors if row_mount(source, row) is not None]
    buttons = box.row(align=True)
    buttons.operator("mocap.calibrate", text="Recalibrate" if calibrated else "Calibrate",
                     icon='PLAY')
    if calibrated:
        buttons.operator("mocap.calibration_forget", icon='X')
    if run is not None and run.key == source_key(source):
        draw_report(box, context, run)
    elif calibrated:
        box.label(text="Calibrated (kept with the sensors):")
        column = box.column(align=True)
        for row in calibrated:
            draw_calibration_row(column, context, row.name, True,
                                 f"ok, {row.mount_residual:.1f}°")
    else:
        draw_lines(box, context, "Not calibrated: the readings are used as if strapped as "
                   "recommended (see Recommended Strapping)", 'INFO')
    if source.kind == 'FILE' and source.sensor_file:
        own = mounts_path(absolute(source.sensor_file))
        if own.is_file():
            draw_lines(box, context, f"Live uses {own.name}, the sensor file's own mounts")


def draw_run(box, context, run):
    """A calibration under way: the step and what to do, the progress bar, Cancel."""
    title, details = step_text(run)
    draw_lines(box, context, title, 'TIME' if run.state == "waiting" else 'PLAY')
    for detail in details:
        draw_lines(box, context, detail)
    if run.state == "running":
        box.progress(factor=run.progress,
                     text=f"{run.elapsed_s:.0f} of {run.duration_s:.0f} s")
    box.operator("mocap.calibrate_cancel", icon='CANCEL')


def draw_report(box, context, run):
    """A finished run: why it failed, or one row per sensor and the warnings in full."""
    if run.state != "done":
        draw_lines(box, context, f"Failed: {run.error}", 'ERROR')
        return
    result = run.result
    column = box.column(align=True)
    for fit in result.fits:
        draw_calibration_row(column, context, fit.name, *result.status(fit))
    for warning in result.warnings:
        draw_lines(box, context, warning, 'ERROR')


def draw_calibration_row(layout, context, name, ok, status):
    """One sensor's calibration: its name (a check or a warning icon) and ``status``, beside
    it when that fits, else on the line below."""
    icon = 'CHECKMARK' if ok else 'ERROR'
    if len(status) > line_chars(context) * (1.0 - CALIBRATION_LABEL_SHARE):
        layout.label(text=name, icon=icon)
        layout.label(text=status, icon='BLANK1')
        return
    split = layout.split(factor=CALIBRATION_LABEL_SHARE, align=True)
    split.label(text=name, icon=icon)
    split.label(text=status)


def draw_strapping(layout, context, scene_settings):
    """The Recommended Strapping (the one the model is trained with) as a collapsible part of
    the Source panel (its open state is the source settings' ``show_strapping``): per sensor,
    the remote carrying it, the device and where and which way it is strapped."""
    header, body = layout.panel_prop(scene_settings.source, "show_strapping")
    header.label(text="Recommended Strapping", icon='ARMATURE_DATA')
    if body is None:
        return
    draw_lines(body, context, "Straps about 4 cm wide. Nunchuk cables run over the elbow or "
               "knee to their remote's port.")
    package = runtime.state.loaded_model(absolute(scene_settings.model.filepath))
    remotes = {row.name: row.remote for row in scene_settings.source.sensors}
    for index, spec in enumerate((package.layout if package else SensorLayout.default()).sensors):
        column = body.column(align=True)
        column.label(text=f"{spec.name}: remote {remotes.get(spec.name, index // 2 + 1)}",
                     icon='DOT')
        words = strapping_words(spec.bone, spec.device)
        if words is None:
            column.label(text="as the model's layout says", icon='BLANK1')
            continue
        device, where, how = words
        draw_lines(column, context, f"{device} on the {where}", 'BLANK1')
        draw_lines(column, context, how, 'BLANK1')


def draw_wii(layout, context, source):
    """The Wii Remotes part of the Source panel: scan, the remotes found, the sensor rows and
    the live warnings."""
    live_source = live_wii_source()
    column = layout.column(align=True)
    column.operator("mocap.devices_scan", icon='VIEWZOOM',
                    text="Scanning..." if runtime.state.scanning else "Scan")
    column.operator("mocap.devices_default_assignment", icon='LOOP_BACK')
    remotes = runtime.state.remotes
    draw_remotes(layout, remotes)
    if runtime.state.scan_message and live_source is None:
        draw_problem(layout, context, runtime.state.scan_message,
                     icon='ERROR' if not remotes else 'INFO')
    row = layout.row(align=True)
    row.label(text="Assignment")
    row.operator("mocap.assignment_load", text="Load", icon='FILEBROWSER')
    row.operator("mocap.assignment_save", text="Save", icon='FILE_TICK')
    if not len(source.sensors):
        layout.label(text="Load a model to assign its sensors", icon='INFO')
    players = runtime.state.scanned_players()
    status = runtime.state.sensor_status if live_source is not None else None
    for sensor in source.sensors:
        draw_sensor(layout, sensor, players, None if status is None else status.get(sensor.name))
    if live_source is not None:
        for message in live_source.messages():
            draw_problem(layout, context, message, icon='ERROR')


def draw_remotes(layout, remotes):
    """A box listing the remotes found by the last Scan (None: no Scan yet), two lines each."""
    if remotes is None:
        return
    box = layout.box()
    box.label(text=f"Wii Remotes found: {len(remotes)}")
    for remote in remotes:
        column = box.column(align=True)
        player = f"Player {remote.player}" if remote.player else "Not opened"
        column.label(text=f"{player}: {remote.serial or '(no serial)'}",
                     icon='LINKED' if remote.connected else 'UNLINKED')
        extension = "Nunchuk" if remote.extension == "nunchuk" else (remote.extension or "?")
        low = " (low)" if remote.battery_low else ""
        column.label(text=f"{remote.path}, {extension}, {battery_text(remote.battery)}{low}",
                     icon='BLANK1')


def draw_sensor(layout, sensor, players, status):
    """One sensor's assignment row, and below it its serial pin (``players``: ``{serial:
    player}`` of the last Scan) and, while live from Wii Remotes, its ``status`` (the source's
    SensorStatus; None when not live)."""
    column = layout.column(align=True)
    split = column.split(factor=SENSOR_LABEL_SHARE, align=True)
    if status is None:
        icon = 'DOT'
    elif not status.connected:
        icon = 'UNLINKED'
    else:
        icon = 'TIME' if status.stale else 'CHECKMARK'
    split.label(text=sensor.name, icon=icon)
    fields = split.split(factor=0.3, align=True)
    fields.prop(sensor, "remote", text="")
    fields.prop(sensor, "accelerometer", text="")
    details = []
    if sensor.serial:
        found = sensor.serial in players
        details.append(sensor.serial if found else f"{sensor.serial} (not found)")
    if status is not None:
        state = "stale" if status.stale else "fresh"
        details.append((f"{state}, " if status.connected else "not connected, ")
                       + f"{status.rate_hz:.0f} Hz, {battery_text(status.battery)}")
    for detail in details:
        column.label(text=detail, icon='BLANK1')


class VIEW3D_PT_mocap_rig(MocapPanel, bpy.types.Panel):
    bl_label = "Rig"

    def draw(self, context):
        rig = context.scene.lowcost_mocap.rig
        layout = self.layout
        layout.prop(rig, "armature")
        column = layout.column(align=True)
        column.operator("mocap.create_armature", icon='ARMATURE_DATA')
        column.operator("mocap.bone_map_auto", icon='AUTO')
        row = layout.row(align=True)
        row.operator("mocap.bone_map_load", text="Load Map", icon='FILEBROWSER')
        row.operator("mocap.bone_map_save", text="Save Map", icon='FILE_TICK')
        obj = rig.armature
        column = layout.column(align=True)
        for item in rig.bone_map:
            split = column.split(factor=BONE_LABEL_SHARE, align=True)
            split.label(text=item.name)
            if obj is not None:
                split.prop_search(item, "bone", obj.data, "bones", text="")
            else:
                split.prop(item, "bone", text="")


class VIEW3D_PT_mocap_live(MocapPanel, bpy.types.Panel):
    bl_label = "Live"

    def draw(self, context):
        live = context.scene.lowcost_mocap.live
        layout = self.layout
        session = runtime.state.live
        if session is None:
            layout.operator("mocap.live", icon='PLAY')
            ended = runtime.state.ended
            if ended is not None:
                box = layout.box()
                icon = 'ERROR' if ended.error else ('CHECKMARK' if ended.ended else 'INFO')
                draw_lines(box, context, ("Ended: " if ended.ended else "Stopped: ")
                           + ended.message, icon)
                draw_stats(box, ended.stats)
                draw_mounting(box, context, ended.mounting)
        else:
            layout.operator("mocap.live_stop", icon='PAUSE')
            box = layout.box()
            if not getattr(session.source, "ready", True):
                box.label(text="Preparing the source...", icon='TIME')
            draw_stats(box, session.stats)
            draw_mounting(box, context, session.mounting)
        draw_path(layout, live, "take_dir")
        recorder = None if session is None else session.recorder
        if recorder is None:
            layout.prop(live, "take_name")
            layout.operator("mocap.record_start", icon='REC')
        else:
            layout.operator("mocap.record_stop", icon='CANCEL')
            column = layout.box().column(align=True)
            column.label(text=f"Recording: {recorder.action_name}", icon='REC')
            column.label(text=f"{recorder.duration_s:.1f} s, {recorder.n_frames} frames",
                         icon='BLANK1')


def draw_mounting(layout, context, mounting):
    """Which mounts a live session turns (or turned) its readings with."""
    origin = None if mounting is None else mounting.origin
    draw_lines(layout, context, "Mounts: " + (origin or "none (used as strapped)"))


def draw_stats(layout, stats):
    """The live figures under their own labels: achieved frame rate, tick time, frames."""
    column = layout.column(align=True)
    rate = stats.rate_hz
    column.label(text="Frame rate: " + ("measuring..." if rate is None else f"{rate:.1f} fps"))
    tick = stats.tick_ms
    column.label(text="Tick time: " + ("-" if tick is None
                                       else f"{tick:.2f} ms (max {stats.tick_max_ms:.1f})"))
    column.label(text=f"Frames: {stats.frames_shown} shown, {stats.frames_skipped} skipped")


class VIEW3D_PT_mocap_bake(MocapPanel, bpy.types.Panel):
    bl_label = "Bake"

    def draw(self, context):
        bake = context.scene.lowcost_mocap.bake
        layout = self.layout
        draw_path(layout, bake, "sensor_file")
        draw_path(layout, bake, "mounts_file")
        if not bake.mounts_file and bake.sensor_file:
            own = mounts_path(absolute(bake.sensor_file))
            draw_lines(layout, context, f"Mounts: {own.name}, the take's own" if own.is_file()
                       else "Mounts: none beside the take (used as strapped)")
        layout.prop(bake, "action_name")
        layout.operator("mocap.bake", icon='ACTION')


CLASSES = (VIEW3D_PT_mocap_model, VIEW3D_PT_mocap_source, VIEW3D_PT_mocap_rig,
           VIEW3D_PT_mocap_live, VIEW3D_PT_mocap_bake)
