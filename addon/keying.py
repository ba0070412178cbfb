"""Fast keyframes on pose bones, across Blender's action APIs.

Blender 4.2/4.3 keep F-curves on ``Action.fcurves`` (legacy actions); 4.4/4.5 have slotted
(layered) actions with a compatibility ``Action.fcurves``; 5.0 removed ``Action.fcurves``. The
write path here builds the curves explicitly for the version at hand (slot -> layer -> keyframe
strip -> channelbag on 4.4+, ``Action.fcurves.new`` before), then fills each curve in one go with
``keyframe_points.add(n)`` + ``foreach_set("co", ...)`` (about 0.02 s per 1000 frames x 20 bones,
against 5.7 s through ``keyframe_insert``). One take is one action: the armature's active action
(Bake), or on an NLA track of its own (a take recorded while live, which the live pose must
not fight). Each take is marked with :data:`TAKE_PROPERTY`.
"""

import bpy
import numpy as np

#: Channels of one quaternion F-curve set, in ``rotation_quaternion`` index order.
QUATERNION_CHANNELS = 4
#: Channels of a location F-curve set.
LOCATION_CHANNELS = 3
#: The custom property marking the actions the add-on keyed (the Getting Started checklist).
TAKE_PROPERTY = "lowcost_mocap_take"


def is_layered(action):
    """True for a slotted (layered) action, Blender 4.4 and later."""
    return hasattr(action, "layers")


def bone_path(bone_name, prop):
    """F-curve data path of a pose bone's property ``prop`` (``rotation_quaternion``...)."""
    return f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"].{prop}'


def rotation_path(bone_name):
    """F-curve data path of a pose bone's ``rotation_quaternion``."""
    return bone_path(bone_name, "rotation_quaternion")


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


def read_keys(action, bone_name, prop="rotation_quaternion", channels=QUATERNION_CHANNELS):
    """Keys of one bone's ``prop`` curves: ``frames (n,)`` and ``values (n, channels)``
    float64. Raises KeyError naming the bone if the action has no such curves for it."""
    path = bone_path(bone_name, prop)
    curves = {fc.array_index: fc for fc in action_fcurves(action) if fc.data_path == path}
    if len(curves) != channels:
        raise KeyError(f"action {action.name!r} has no {prop} keys for bone {bone_name!r}")
    n = len(curves[0].keyframe_points)
    values = np.empty((n, channels))
    frames = np.empty(n)
    for index, fc in curves.items():
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        frames = co[0::2].astype(np.float64)
        values[:, index] = co[1::2]
    return frames, values


def read_rotation_keys(action, bone_name):
    """Keys of one bone's quaternion curves (see :func:`read_keys`)."""
    return read_keys(action, bone_name)


def _new_curves(action, obj, channels):
    """Create the curves of ``channels`` (``[(bone, prop, count), ...]``); returns ``(curves
    per channel set, slot)``.

    On layered actions: one slot for ``obj``, one layer, one keyframe strip, one channelbag,
    with a group per bone. The curves are created before the action is assigned anywhere
    (assigning first sends legacy-style curves to a stray "Legacy Slot" on 4.5).
    """
    if is_layered(action):
        slot = action.slots.new(id_type='OBJECT', name=obj.name)
        strip = action.layers.new("Mocap").strips.new(type='KEYFRAME')
        channelbag = strip.channelbag(slot, ensure=True)
        groups, curves = {}, []
        for bone, prop, count in channels:
            group = groups.get(bone) or groups.setdefault(bone, channelbag.groups.new(bone))
            bone_curves = []
            for index in range(count):
                fc = channelbag.fcurves.new(bone_path(bone, prop), index=index)
                fc.group = group
                bone_curves.append(fc)
            curves.append(bone_curves)
        return curves, slot
    curves = [[action.fcurves.new(bone_path(bone, prop), index=index, action_group=bone)
               for index in range(count)] for bone, prop, count in channels]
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


def assign_action(obj, action, slot):
    """Make ``action`` (with ``slot`` on 4.4+) the active action of ``obj``."""
    animation_data = obj.animation_data or obj.animation_data_create()
    animation_data.action = action
    if slot is not None and hasattr(animation_data, "action_slot"):
        animation_data.action_slot = slot


def bake_keys(obj, action_name, bone_names, frames, rotations, root_bone=None, locations=None,
              active=False):
    """Key ``rotations`` (and the root's ``locations``) onto ``obj``'s pose bones as a new
    action: the active action of ``obj`` if ``active``, else on its own NLA track.

    ``bone_names``: B pose-bone names; ``frames (F,)`` scene frame numbers (increasing);
    ``rotations (F, B, 4)`` local pose-bone quaternions wxyz; ``locations (F, 3)`` of the pose
    bone ``root_bone`` (None: no location keys). The keyed bones' rotation mode becomes
    QUATERNION so the keys drive them. Returns the new action (Blender may suffix its name if
    ``action_name`` is taken).
    """
    frames = np.asarray(frames, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    if rotations.shape != (len(frames), len(bone_names), QUATERNION_CHANNELS):
        raise ValueError(f"expected rotations ({len(frames)}, {len(bone_names)}, 4), "
                         f"got {rotations.shape}")
    if len(frames) == 0:
        raise ValueError("nothing to bake: no frames")
    channels = [(name, "rotation_quaternion", QUATERNION_CHANNELS) for name in bone_names]
    values = [rotations[:, b] for b in range(len(bone_names))]
    if locations is not None and root_bone is not None:
        channels.append((root_bone, "location", LOCATION_CHANNELS))
        values.append(np.asarray(locations, dtype=np.float64).reshape(len(frames), 3))
    for name in bone_names:
        obj.pose.bones[name].rotation_mode = 'QUATERNION'
    action = bpy.data.actions.new(action_name)
    action.use_fake_user = True
    action[TAKE_PROPERTY] = True
    curves, slot = _new_curves(action, obj, channels)
    for channel_curves, channel_values in zip(curves, values):
        for index, fc in enumerate(channel_curves):
            _fill_curve(fc, frames, channel_values[:, index])
    if active:
        assign_action(obj, action, slot)
    else:
        push_to_nla(obj, action, slot, frames[0])
    return action


def bake_rotations(obj, action_name, bone_names, frames, rotations):
    """Key ``rotations`` onto ``obj``'s pose bones as a new action on its own NLA track (see
    :func:`bake_keys`)."""
    return bake_keys(obj, action_name, bone_names, frames, rotations)


def key_take(obj, keys, action_name, bone_names, root_bone=None, active=False):
    """Key a :class:`~mocap_core.retarget.Keys` (whole frames) onto ``obj`` (see
    :func:`bake_keys`)."""
    return bake_keys(obj, action_name, bone_names, keys.frames, keys.rotations, root_bone,
                     keys.locations, active)


def keyed_takes():
    """The actions the add-on keyed (marked with :data:`TAKE_PROPERTY`)."""
    return [action for action in bpy.data.actions if action.get(TAKE_PROPERTY)]
