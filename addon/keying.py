"""Fast quaternion keyframes on pose bones, across Blender's action APIs.

Blender 4.2/4.3 keep F-curves on ``Action.fcurves`` (legacy actions); 4.4/4.5 have slotted
(layered) actions with a compatibility ``Action.fcurves``; 5.0 removed ``Action.fcurves``. The
write path here builds the curves explicitly for the version at hand (slot -> layer -> keyframe
strip -> channelbag on 4.4+, ``Action.fcurves.new`` before), then fills each curve in one go with
``keyframe_points.add(n)`` + ``foreach_set("co", ...)`` (about 0.02 s per 1000 frames x 20 bones,
against 5.7 s through ``keyframe_insert``). One take is one action, pushed down to its own NLA
track.
"""

import bpy
import numpy as np

#: Channels of one quaternion F-curve set, in ``rotation_quaternion`` index order.
QUATERNION_CHANNELS = 4


def is_layered(action):
    """True for a slotted (layered) action, Blender 4.4 and later."""
    return hasattr(action, "layers")


def rotation_path(bone_name):
    """F-curve data path of a pose bone's ``rotation_quaternion``."""
    return f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"].rotation_quaternion'


def action_fcurves(action, slot=None):
    """The F-curves of ``action`` (of ``slot``, default its first one, on layered actions)."""
    if not is_layered(action):
        return action.fcurves
    from bpy_extras import anim_utils

    if slot is None:
        if not action.slots:
            return []
        slot = action.slots[0]
    channelbag = anim_utils.action_get_channelbag_for_slot(action, slot)
    return channelbag.fcurves if channelbag is not None else []


def read_rotation_keys(action, bone_name):
    """Keys of one bone's quaternion curves: ``frames (n,)`` and ``values (n, 4)`` float64.

    Raises KeyError naming the bone if the action has no rotation curves for it.
    """
    path = rotation_path(bone_name)
    curves = {fc.array_index: fc for fc in action_fcurves(action) if fc.data_path == path}
    if len(curves) != QUATERNION_CHANNELS:
        raise KeyError(f"action {action.name!r} has no rotation keys for bone {bone_name!r}")
    n = len(curves[0].keyframe_points)
    values = np.empty((n, QUATERNION_CHANNELS))
    frames = np.empty(n)
    for index, fc in curves.items():
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        frames = co[0::2].astype(np.float64)
        values[:, index] = co[1::2]
    return frames, values


def _new_curves(action, obj, bone_names):
    """Create the quaternion curves of ``bone_names``; returns ``(curves per bone, slot)``.

    On layered actions: one slot for ``obj``, one layer, one keyframe strip, one channelbag,
    with a group per bone. The curves are created before the action is assigned anywhere
    (assigning first sends legacy-style curves to a stray "Legacy Slot" on 4.5).
    """
    if is_layered(action):
        slot = action.slots.new(id_type='OBJECT', name=obj.name)
        strip = action.layers.new("Mocap").strips.new(type='KEYFRAME')
        channelbag = strip.channelbag(slot, ensure=True)
        curves = []
        for name in bone_names:
            group = channelbag.groups.new(name)
            bone_curves = []
            for index in range(QUATERNION_CHANNELS):
                fc = channelbag.fcurves.new(rotation_path(name), index=index)
                fc.group = group
                bone_curves.append(fc)
            curves.append(bone_curves)
        return curves, slot
    curves = [[action.fcurves.new(rotation_path(name), index=index, action_group=name)
               for index in range(QUATERNION_CHANNELS)] for name in bone_names]
    return curves, None


def _fill_curve(fc, frames, values):
    """Give ``fc`` one key per frame: ``frames (n,)`` scene frames, ``values (n,)``."""
    co = np.empty(2 * len(frames), dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    fc.keyframe_points.add(len(frames))
    fc.keyframe_points.foreach_set("co", co)
    fc.update()


def push_to_nla(obj, action, slot, start_frame):
    """Put ``action`` on a new NLA track of ``obj`` named after it, starting at ``start_frame``.

    The object's active action is left as it was. Returns the new strip.
    """
    animation_data = obj.animation_data or obj.animation_data_create()
    track = animation_data.nla_tracks.new()
    track.name = action.name
    strip = track.strips.new(action.name, int(round(start_frame)), action)
    if slot is not None and hasattr(strip, "action_slot"):
        strip.action_slot = slot
    return strip


def bake_rotations(obj, action_name, bone_names, frames, rotations):
    """Key ``rotations`` onto ``obj``'s pose bones as a new action on its own NLA track.

    ``bone_names``: B pose-bone names; ``frames (F,)`` scene frame numbers (may be fractional,
    increasing); ``rotations (F, B, 4)`` local pose-bone quaternions wxyz. The mapped bones'
    rotation mode becomes QUATERNION so the keys drive them. Returns the new action (Blender may
    suffix its name if ``action_name`` is taken).
    """
    frames = np.asarray(frames, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape != (len(frames), len(bone_names), QUATERNION_CHANNELS):
        raise ValueError(f"expected rotations ({len(frames)}, {len(bone_names)}, 4), "
                         f"got {rotations.shape}")
    if len(frames) == 0:
        raise ValueError("nothing to bake: no frames")
    for name in bone_names:
        obj.pose.bones[name].rotation_mode = 'QUATERNION'
    action = bpy.data.actions.new(action_name)
    action.use_fake_user = True
    curves, slot = _new_curves(action, obj, bone_names)
    for b, bone_curves in enumerate(curves):
        for index, fc in enumerate(bone_curves):
            _fill_curve(fc, frames, rotations[:, b, index])
    push_to_nla(obj, action, slot, frames[0])
    return action
