"""The 3D Viewport sidebar tab "Mocap": Getting Started, Model (with its Training subpanel),
Source (Calibration, the Strapping Guide subpanel), Rig (the Bone Map subpanel), Live, Bake. The
subpanels are Blender's layout panels, closed at first: their open state is a setting
(``show_training``, ``show_strapping``, ``show_bone_map``), so a script can open them too.

Drawing reads the settings and the runtime state only: no file is read or looked up while a
panel draws (:mod:`.scene_setup` looks files up when they are chosen or a file is loaded).
"""

import textwrap

import bpy

from ..mocap_core import (DEFAULT_METHOD, METHODS, SensorLayout, WiiSource, mounts_path,
                          none_toggle, step_text, strapping_words)
from . import keying, runtime
from .operators.common import (calibrated_rows, missing_model, missing_rig, missing_source,
                               source_key)
from .operators.model import duration_text
from .scene_setup import absolute, current_model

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
#: The strapping picture's size in the sidebar (``template_icon`` scale: 20 px a unit), and a
#: sensor's picture's beside its text, with the share of the row it takes.
STRAPPING_SCALE = 12.0
SENSOR_PICTURE_SCALE = 3.6
SENSOR_PICTURE_SHARE = 0.28


def line_chars(context, share=1.0):
    """How many characters fit on a line of the context's region (``share`` of its width)."""
    region = getattr(context, "region", None)
    if region is None or region.width <= 1:
        return int(DEFAULT_LINE_CHARS * share)
    scale = context.preferences.system.ui_scale
    return max(16, int((region.width - LINE_MARGIN_PX * scale) * share / (CHAR_WIDTH_PX * scale)))


def wrapped_lines(text, width):
    """``text`` cut into lines of at most ``width`` characters; each line keeps its indentation
    (the setup hints indent commands), blank lines are dropped."""
    lines = []
    for line in text.splitlines():
        indent = line[:len(line) - len(line.lstrip())]
        lines += textwrap.wrap(line.strip(), width=max(width, len(indent) + 8),
                               initial_indent=indent,
                               subsequent_indent=indent + ("  " if indent else ""),
                               break_on_hyphens=False)
    return lines


def draw_lines(layout, context, text, icon='NONE', share=1.0):
    """``text`` as wrapped labels, the first one with ``icon``."""
    column = layout.column(align=True)
    for index, line in enumerate(wrapped_lines(text, line_chars(context, share))):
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
        box.operator("lowcost_mocap.copy_text", text="Copy Setup Steps",
                     icon='COPYDOWN').text = text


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


# ---------------------------------------------------------------------- getting started

def checklist(context):
    """The Getting Started steps: ``[(done, title, detail, next step or None), ...]`` of the
    scene as it is; the detail is a few words (it sits beside the title in the sidebar), the
    next step what to do when it is not done."""
    scene_settings = context.scene.lowcost_mocap
    source, rig = scene_settings.source, scene_settings.rig
    package = current_model(scene_settings)
    state = runtime.state
    pretrained = "pretrained " if not scene_settings.model.filepath else ""
    source_names = {'SIMULATED': "Simulated", 'FILE': "Sensor File", 'WII': "Wii Remotes"}
    take = f" {source.take}" if source.kind == 'SIMULATED' and source.take != 'FILE' else ""
    calibrated = calibrated_rows(source)
    needs_calibration = not (source.kind == 'SIMULATED' and source.strapping == 'MODEL')
    live_done = state.live is not None or state.live_ran
    takes = keying.keyed_takes()
    steps = [
        ("Model", missing_model(context),
         package and f"{pretrained}{package.method}", "load or train"),
        ("Source", missing_source(context), source_names[source.kind] + take, "to choose"),
        ("Rig", missing_rig(context), rig.armature and rig.armature.name, "to choose"),
        ("Calibrate", None if calibrated or not needs_calibration else
         "Calibrate the sensors (Source panel)",
         f"{len(calibrated)} sensors" if calibrated else "optional", "to do"),
        ("Live", None if live_done else "Start Live (Live panel)",
         "running" if state.live is not None else "done", "to do"),
        ("Record/Bake", None if takes else "Record while live, or Bake (Bake panel)",
         takes and f"{len(takes)}: {takes[-1].name}", "to do"),
    ]
    return [(missing is None, title, done_text if missing is None else to_do, missing)
            for title, missing, done_text, to_do in steps]


class VIEW3D_PT_mocap_start(MocapPanel, bpy.types.Panel):
    """The first-run path: what is done, what comes next, and the demo in one click."""

    bl_label = "Getting Started"

    def draw(self, context):
        layout = self.layout
        layout.operator("lowcost_mocap.try_demo", icon='PLAY')
        steps = checklist(context)
        column = layout.column(align=True)
        for done, title, detail, _ in steps:
            split = column.split(factor=0.45, align=True)
            split.label(text=title, icon='CHECKBOX_HLT' if done else 'CHECKBOX_DEHLT')
            split.label(text=detail)
        following = next((missing for done, _, _, missing in steps if not done), None)
        if following is not None:
            draw_lines(layout, context, f"Next: {following}", 'FORWARD')


# ---------------------------------------------------------------------------- the model

def draw_training_progress(layout, context):
    """A training under way: its stage (and epoch), the progress bar, the elapsed time against
    the expected one, Cancel."""
    job = runtime.state.training
    box = layout.box()
    draw_lines(box, context, runtime.state.model_status, 'TIME')
    done = runtime.state.training_progress
    estimate = runtime.state.training_estimate_s
    elapsed = duration_text(job.elapsed_s)
    box.progress(factor=done, text=f"{done:.0%}, {elapsed}" + (
        f" of about {duration_text(estimate)}" if estimate else ""))
    box.operator("lowcost_mocap.train_cancel", icon='CANCEL')


class VIEW3D_PT_mocap_model(MocapPanel, bpy.types.Panel):
    bl_label = "Model"

    def draw(self, context):
        model = context.scene.lowcost_mocap.model
        layout = self.layout
        draw_path(layout, model, "filepath")
        if not model.filepath:
            layout.label(text="Empty: the pretrained model" if runtime.state.bundled_model
                         else "No pretrained model here: train one", icon='INFO')
        layout.operator("lowcost_mocap.load_model", icon='FILE_REFRESH')
        if runtime.state.training is not None:
            draw_training_progress(layout, context)
        elif runtime.state.model_status:
            draw_lines(layout, context, runtime.state.model_status)
        header, body = layout.panel_prop(model, "show_training")
        header.label(text="Training", icon='MODIFIER')
        if body is not None:
            draw_training(body, context, model)


def draw_training(layout, context, model):
    """The Training subpanel: Train Default Model (how long it takes here) and Train with a
    method's own parameters."""
    box = layout.box()
    box.label(text="Default Model", icon='ARMATURE_DATA')
    draw_lines(box, context, f"{DEFAULT_METHOD} on the embedded CMU takes")
    estimate = runtime.state.training_estimate_s
    info = runtime.state.bundled_info or {}
    if estimate is not None:
        draw_lines(box, context, f"Takes about {duration_text(estimate)} on this computer")
    elif info.get("stage_seconds"):
        seconds = sum(info["stage_seconds"].values())
        draw_lines(box, context, f"Took {duration_text(seconds)} on the build machine; "
                   "Train Default Model says how long here before it starts")
    draw_path(box, model, "default_output")
    box.operator("lowcost_mocap.train_default_model", icon='PLAY')
    box = layout.box()
    box.label(text="Train", icon='PLAY')
    draw_path(box, model, "train_input")
    box.prop(model, "method")
    column = box.column(align=True)
    fields = getattr(model.train_params, model.method)
    for option in METHODS[model.method].options():
        draw_training_field(column, fields, option)
    box.prop(model, "seed")
    box.operator("lowcost_mocap.train_model", icon='PLAY')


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


# --------------------------------------------------------------------------- the source

class VIEW3D_PT_mocap_source(MocapPanel, bpy.types.Panel):
    bl_label = "Source"

    def draw(self, context):
        source = context.scene.lowcost_mocap.source
        layout = self.layout
        layout.prop(source, "kind", expand=True)
        if source.kind == 'FILE':
            draw_path(layout, source, "sensor_file")
        elif source.kind == 'SIMULATED':
            layout.prop(source, "take")
            if source.take == 'FILE':
                draw_path(layout, source, "bvh_file")
            row = layout.row()
            row.prop(source, "seed")
            row.prop(source, "loop")
            layout.prop(source, "strapping")
            if source.strapping == 'LAYOUT':
                draw_path(layout, source, "strapping_file")
        else:
            draw_wii(layout, context, source)
        draw_calibration(layout, context, source)
        header, body = layout.panel_prop(source, "show_strapping")
        header.label(text="Strapping Guide", icon='ARMATURE_DATA')
        if body is not None:
            draw_strapping(body, context, context.scene.lowcost_mocap)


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
    calibrated = calibrated_rows(source)
    buttons = box.row(align=True)
    buttons.operator("lowcost_mocap.calibrate", text="Recalibrate" if calibrated else "Calibrate",
                     icon='PLAY')
    if calibrated:
        buttons.operator("lowcost_mocap.calibration_forget", icon='X')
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
                   "recommended (see the Strapping Guide)", 'INFO')
    if source.kind == 'FILE' and source.sensor_file:
        own = mounts_path(absolute(source.sensor_file))
        if runtime.state.file_exists(str(own)):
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
    box.operator("lowcost_mocap.calibrate_cancel", icon='CANCEL')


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


def strapping_icon(name="strapping"):
    """The icon id of a strapping picture (``strapping``, or ``strapping-<n>`` of sensor n; 0
    when it could not be loaded)."""
    previews = runtime.state.previews
    return previews[name].icon_id if previews is not None and name in previews else 0


def draw_strapping(layout, context, scene_settings):
    """The Strapping Guide: the recommended strapping (the one the model is trained with), the
    whole of it as a picture, then per sensor its own picture beside its text: its number in
    the whole picture, the remote carrying it, the device and where and which way it is
    strapped."""
    icon = strapping_icon()
    if icon:
        layout.template_icon(icon_value=icon, scale=STRAPPING_SCALE)
    draw_lines(layout, context, "Straps about 4 cm wide. Nunchuk cables run over the elbow or "
               "knee to their remote's port.")
    package = current_model(scene_settings)
    remotes = {row.name: row.remote for row in scene_settings.source.sensors}
    sensors = (package.layout if package else SensorLayout.default()).sensors
    for index, spec in enumerate(sensors):
        row = layout.split(factor=SENSOR_PICTURE_SHARE)
        picture, text = row.column(), row.column(align=True)
        icon = strapping_icon(f"strapping-{index + 1}")
        if icon:
            picture.template_icon(icon_value=icon, scale=SENSOR_PICTURE_SCALE)
        text.label(text=f"{index + 1}. {spec.name}: remote "
                        f"{remotes.get(spec.name, index // 2 + 1)}")
        words = strapping_words(spec.bone, spec.device)
        if words is None:
            text.label(text="as the model's layout says")
            continue
        device, where, how = words
        draw_lines(text, context, f"{device} on the {where}", share=1.0 - SENSOR_PICTURE_SHARE)
        draw_lines(text, context, how, share=1.0 - SENSOR_PICTURE_SHARE)


def draw_wii(layout, context, source):
    """The Wii Remotes part of the Source panel: scan, the remotes found, the sensor rows and
    the live warnings."""
    live_source = live_wii_source()
    column = layout.column(align=True)
    column.operator("lowcost_mocap.devices_scan", icon='VIEWZOOM',
                    text="Scanning..." if runtime.state.scanning else "Scan")
    column.operator("lowcost_mocap.devices_default_assignment", icon='LOOP_BACK')
    remotes = runtime.state.remotes
    draw_remotes(layout, remotes)
    if runtime.state.scan_message and live_source is None:
        draw_problem(layout, context, runtime.state.scan_message,
                     icon='ERROR' if not remotes else 'INFO')
    row = layout.row(align=True)
    row.label(text="Assignment")
    row.operator("lowcost_mocap.assignment_load", text="Load", icon='FILEBROWSER')
    row.operator("lowcost_mocap.assignment_save", text="Save", icon='FILE_TICK')
    if not len(source.sensors):
        layout.label(text="Scan to list the model's sensors", icon='INFO')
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


# ------------------------------------------------------------------------------ the rig

class VIEW3D_PT_mocap_rig(MocapPanel, bpy.types.Panel):
    bl_label = "Rig"

    def draw(self, context):
        rig = context.scene.lowcost_mocap.rig
        layout = self.layout
        layout.prop(rig, "armature")
        column = layout.column(align=True)
        column.operator("lowcost_mocap.create_armature", icon='ARMATURE_DATA')
        column.operator("lowcost_mocap.bone_map_auto", icon='AUTO')
        mapped = sum(1 for item in rig.bone_map if item.bone)
        header, body = layout.panel_prop(rig, "show_bone_map")
        header.label(text=f"Bone Map: {mapped} of {len(rig.bone_map)} joints"
                     if len(rig.bone_map) else "Bone Map", icon='BONE_DATA')
        if body is not None:
            draw_bone_map(body, rig)


def draw_bone_map(layout, rig):
    """The Bone Map subpanel: presets, and a row per model joint with its rig bone."""
    row = layout.row(align=True)
    row.operator("lowcost_mocap.bone_map_load", text="Load Map", icon='FILEBROWSER')
    row.operator("lowcost_mocap.bone_map_save", text="Save Map", icon='FILE_TICK')
    obj = rig.armature
    column = layout.column(align=True)
    for item in rig.bone_map:
        split = column.split(factor=BONE_LABEL_SHARE, align=True)
        split.label(text=item.name)
        if obj is not None:
            split.prop_search(item, "bone", obj.data, "bones", text="")
        else:
            split.prop(item, "bone", text="")


# ----------------------------------------------------------------------------- live

class VIEW3D_PT_mocap_live(MocapPanel, bpy.types.Panel):
    bl_label = "Live"

    def draw(self, context):
        live = context.scene.lowcost_mocap.live
        layout = self.layout
        session = runtime.state.live
        if session is None:
            layout.operator("lowcost_mocap.live", icon='PLAY')
            ended = runtime.state.ended
            if ended is not None:
                box = layout.box()
                icon = 'ERROR' if ended.error else ('CHECKMARK' if ended.ended else 'INFO')
                draw_lines(box, context, ("Ended: " if ended.ended else "Stopped: ")
                           + ended.message, icon)
                draw_stats(box, ended.stats)
                draw_mounting(box, context, ended.mounting)
        else:
            layout.operator("lowcost_mocap.live_stop", icon='PAUSE')
            box = layout.box()
            if not getattr(session.source, "ready", True):
                box.label(text="Preparing the source...", icon='TIME')
            draw_stats(box, session.stats, recording=session.recorder is not None)
            draw_mounting(box, context, session.mounting)
        row = layout.row(align=True)
        row.prop(context.scene.lowcost_mocap.rig, "in_place")
        if session is not None:
            row.operator("lowcost_mocap.live_back_to_origin", text="Back to Origin",
                         icon='PIVOT_CURSOR')
        draw_path(layout, live, "take_dir")
        if live.take_dir.startswith("//") and not bpy.data.filepath:  # (Blender 5 shows it red)
            draw_lines(layout, context, "Unsaved file: takes go to the add-on's folder",
                       icon='INFO')
        recorder = None if session is None else session.recorder
        if recorder is None:
            layout.prop(live, "take_name")
            layout.operator("lowcost_mocap.record_start", icon='REC')
        else:
            layout.operator("lowcost_mocap.record_stop", icon='CANCEL')
            column = layout.box().column(align=True)
            column.label(text=f"Recording: {recorder.action_name}", icon='REC')
            column.label(text=f"{recorder.duration_s:.1f} s, {recorder.n_frames} frames",
                         icon='BLANK1')


def draw_mounting(layout, context, mounting):
    """Which mounts a live session turns (or turned) its readings with."""
    origin = None if mounting is None else mounting.origin
    draw_lines(layout, context, "Mounts: " + (origin or "none (used as strapped)"))


def draw_stats(layout, stats, recording=False):
    """The live figures, each saying what it measures: how often the rig was shown a new pose
    (the viewport's redraw rate when it redraws slower than the sensors' 60 frames a second),
    how long a tick took, and what became of the sensor frames (the ones between two redraws
    are not shown, yet a recording keeps every one)."""
    column = layout.column(align=True)
    rate = stats.rate_hz
    column.label(text="Shown: " + ("measuring..." if rate is None else
                                   f"{rate:.1f} poses/s"))
    column.label(text="(the viewport's redraw rate)", icon='BLANK1')
    tick = stats.tick_ms
    column.label(text="Tick: " + ("-" if tick is None
                                  else f"{tick:.2f} ms (max {stats.tick_max_ms:.1f})"))
    column.label(text=f"Sensor frames: {stats.frames_seen}")
    column.label(text=f"{stats.frames_shown} shown, {stats.frames_skipped} between redraws",
                 icon='BLANK1')
    if stats.frames_stepped:
        column.label(text=f"{stats.frames_stepped} solved for root travel", icon='BLANK1')
    if stats.frames_waiting:
        column.label(text=f"{stats.frames_waiting} waiting for every sensor", icon='BLANK1')
    if recording or stats.frames_skipped:
        column.label(text="A recording keeps every frame", icon='BLANK1')


# ----------------------------------------------------------------------------- bake

class VIEW3D_PT_mocap_bake(MocapPanel, bpy.types.Panel):
    bl_label = "Bake"

    def draw(self, context):
        bake = context.scene.lowcost_mocap.bake
        layout = self.layout
        layout.prop(bake, "input")
        if bake.input == 'FILE':
            draw_path(layout, bake, "sensor_file")
            draw_path(layout, bake, "mounts_file")
            if not bake.mounts_file and bake.sensor_file:
                own = mounts_path(absolute(bake.sensor_file))
                exists = runtime.state.file_exists(str(own))
                draw_lines(layout, context, f"Mounts: {own.name}, the take's own" if exists
                           else "Mounts: none beside the take (used as strapped)")
        layout.prop(bake, "action_name")
        layout.prop(bake, "timing")
        layout.prop(bake, "set_range")
        row = layout.row(align=True)
        row.prop(bake, "as_live")
        row.prop(context.scene.lowcost_mocap.rig, "in_place")
        run = runtime.state.bake
        if run is None:
            layout.operator("lowcost_mocap.bake", icon='ACTION')
            if runtime.state.bake_status:
                draw_lines(layout, context, runtime.state.bake_status)
            return
        box = layout.box()
        frames = f"{run.n_frames} frames" if run.n_frames else "making the take..."
        box.progress(factor=run.fraction, text=f"Baking {run.label}: {run.fraction:.0%}")
        box.label(text=f"{frames}; Esc cancels")
        box.operator("lowcost_mocap.bake_cancel", icon='CANCEL')


CLASSES = (VIEW3D_PT_mocap_start, VIEW3D_PT_mocap_model, VIEW3D_PT_mocap_source,
           VIEW3D_PT_mocap_rig, VIEW3D_PT_mocap_live, VIEW3D_PT_mocap_bake)
