"""Half-turn twist flips in captured takes, turned back (a step of the database build).

Some captures turn a joint half a turn about its own bone from one frame to the next, and back
later: the CMU conversion does it to feet (over the 89 embedded takes, 3.0 % of the left foot's
frames and 1.6 % of the right foot's, in 01_12, the dances 05_05 and 05_06 and others) and to a
few thighs (05_05, 05_19). The child joint stays where it was, so the positions look right, but
the joint's rotation is about 180° off: a database holding it teaches the models a foot upside
down and shows it on a rig.

A joint's *twist* is the angle (0-180°) of its local rotation about its bone, the direction of
its first child's nonzero offset (joints without one, such as CMU's hands, whose children sit at
their origin, are left alone). A joint's track is cut where its twist jumps by more than
:data:`FLIP_JUMP_DEG` from one frame to the next (a flip, not a turn); a piece twisted more than
:data:`FLIPPED_DEG` from the rest pose, its bone within :data:`MAX_SWING_DEG` of its rest
direction, gets half a turn about the bone (``q * (0, axis)``): the same child position, the
twist nearer the rest pose's. A track without such a jump is kept as captured.
"""

import numpy as np

from . import quat

#: A change of twist between two consecutive frames above this (deg) cuts a joint's track (at
#: the edges of the pieces turned back in the 89 embedded takes the twist jumps 83-178°; the
#: fastest change of a joint never turned back, the right upper arm's, is 59°).
FLIP_JUMP_DEG = 60.0
#: A piece of a track twisted more than this (deg) from the rest pose is flipped ...
FLIPPED_DEG = 90.0
#: ... when its bone is turned less than this (deg) from its rest direction (near a half turn of
#: the bone itself, twist is ill defined).
MAX_SWING_DEG = 60.0


def bone_axes(skeleton):
    """``{joint index: unit axis (3,)}``: each joint's bone, the direction of its first child's
    nonzero offset in the joint's own frame (joints without one are left out)."""
    offsets = np.asarray(skeleton.offsets, dtype=np.float64)
    axes = {}
    for child, parent in enumerate(skeleton.parents):
        length = float(np.linalg.norm(offsets[child]))
        if parent >= 0 and parent not in axes and length > 1e-6:
            axes[parent] = offsets[child] / length
    return axes


def twist_deg(rotations, axis):
    """Twist (deg, 0-180) of the local rotations ``rotations (n, 4)`` about ``axis (3,)``."""
    along = np.abs(rotations[:, 1:] @ axis)
    return np.degrees(2.0 * np.arctan2(along, np.abs(rotations[:, 0])))


def swing_deg(rotations, axis):
    """Angle (deg) by which the local rotations ``rotations (n, 4)`` turn the bone ``axis (3,)``
    away from itself (where it is small, the twist about it is well defined)."""
    moved = quat.rotate(rotations, axis)
    return np.degrees(np.arccos(np.clip(moved @ axis, -1.0, 1.0)))


def flipped_frames(rotations, axis):
    """``(n,) bool``: the frames of one joint's track ``rotations (n, 4)`` that are half-turn
    twist flips about its bone ``axis``: the track is cut where its twist jumps by more than
    :data:`FLIP_JUMP_DEG` between two frames, and a piece is flipped when its median twist is
    over :data:`FLIPPED_DEG` while its median swing is under :data:`MAX_SWING_DEG`."""
    twist = twist_deg(rotations, axis)
    cuts = np.flatnonzero(np.abs(np.diff(twist)) > FLIP_JUMP_DEG) + 1
    out = np.zeros(len(rotations), dtype=bool)
    if not len(cuts):
        return out
    swing = swing_deg(rotations, axis)
    for piece in np.split(np.arange(len(rotations)), cuts):
        if np.median(twist[piece]) > FLIPPED_DEG and np.median(swing[piece]) < MAX_SWING_DEG:
            out[piece] = True
    return out


def repair_twist_flips(motion):
    """``(motion, repaired)``: ``motion`` with its half-turn twist flips turned back (the same
    object when there is none) and ``{joint name: frames turned}`` for the joints that had
    some."""
    rotations = np.array(motion.rotations)
    repaired = {}
    for joint, axis in bone_axes(motion.skeleton).items():
        flipped = flipped_frames(rotations[:, joint], axis)
        if flipped.any():
            half_turn = np.concatenate([[0.0], axis])
            rotations[flipped, joint] = quat.multiply(rotations[flipped, joint], half_turn)
            repaired[motion.skeleton.names[joint]] = int(flipped.sum())
    if not repaired:
        return motion, repaired
    return motion.with_rotations(rotations), repaired
