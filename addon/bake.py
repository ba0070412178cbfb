"""Baking: a whole take of sensor frames synthesized straight into an action on a rig.

Used by the Bake operator, the headless batch script and the benchmark. The take is solved as a
whole (the core's ``solve_take``: offline by default, as Live with ``causal``), the poses are
retargeted in one vectorized pass and keyed through :mod:`.keying`'s fast path. A sensor file's readings are turned into the model's mounting
first (``mounts.apply_mounts``), with the mounts its caller chose (the take's own, beside it, by
default: ``mounts.take_mounts``).
"""

import numpy as np

from ..mocap_core import quat, read_sensor_csv, solve_take
from ..mocap_core.mounts import apply_mounts
from . import keying
from .rig import BoneMap, Retargeter, RigRest

def retargeter_for(obj, package, bone_map):
    """A :class:`~.rig.Retargeter` from ``package``'s model skeleton to the armature ``obj``."""
    return Retargeter(package.skeleton, package.joint_names, bone_map, RigRest.from_object(obj))


def synthesize(package, frames, progress=None, causal=False):
    """Poses ``(n, 4K)`` for sensor ``frames (n, C)`` g of one take: the core's
    :func:`~mocap_core.solve.solve_take`, offline (looking ahead over the take) or, with
    ``causal``, exactly as Live gives them.

    ``progress``: optional callable given the fraction done (0..1) now and then.
    """
    frames = np.asarray(frames, dtype=np.float32)
    return solve_take(package, frames, causal=causal, progress=progress).poses


def bake_frames(obj, package, retargeter, times, frames, action_name, start_frame, scene_fps,
                progress=None, poses=None, causal=False):
    """Synthesize ``frames (n, C)`` g at ``times (n,)`` s (:func:`synthesize`, ``causal``: as
    Live) and key them onto ``obj`` (``poses``: their synthesized poses ``(n, 4K)`` when
    already computed, e.g. by another process).

    Key ``i`` lands on scene frame ``start_frame + (t_i - t_0) * scene_fps``. Returns the new
    action (on its own NLA track of ``obj``).
    """
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 0:
        raise ValueError("the take has no frames")
    if poses is None:
        poses = synthesize(package, frames, progress, causal)
    rotations = quat.make_continuous(retargeter.local_rotations(poses))
    keys = start_frame + (times - times[0]) * scene_fps
    return keying.bake_rotations(obj, action_name, retargeter.bone_names, keys, rotations)


def bake_sensor_file(obj, package, bone_map, csv_path, action_name, start_frame, scene_fps,
                     progress=None, mounts=None, poses=None, causal=False):
    """Read the sensor CSV ``csv_path`` (in the model's layout), turn its readings into the
    model's mounting with ``mounts`` (:class:`~mocap_core.mounts.Mounts`, None: as they are)
    and bake it onto ``obj`` (``poses`` and ``causal``: as for :func:`bake_frames`).

    Raises :class:`~mocap_core.errors.SensorFileError` naming the file for a bad file or a
    missing sensor. Returns the new action.
    """
    recording = read_sensor_csv(csv_path, layout=package.layout)
    frames = apply_mounts(recording.frames, package.layout, mounts)
    retargeter = retargeter_for(obj, package, bone_map)
    return bake_frames(obj, package, retargeter, recording.times, frames, action_name,
                       start_frame, scene_fps, progress, poses, causal)


def bake_motion(obj, motion, action_name, start_frame, scene_fps):
    """Key the joint rotations of a core :class:`~mocap_core.motion.Motion` (e.g. a captured
    BVH take) onto ``obj``, an armature with a bone per joint of the motion's skeleton (as
    :func:`~.rig.build_armature` makes), through the same retargeting as synthesized poses.

    Key ``i`` lands on scene frame ``start_frame + i / motion.fps * scene_fps``. Returns the new
    action (on its own NLA track of ``obj``).
    """
    names = motion.skeleton.names
    retargeter = Retargeter(motion.skeleton, names, BoneMap({j: j for j in names}),
                            RigRest.from_object(obj))
    rotations = quat.make_continuous(retargeter.local_rotations(
        motion.rotations.reshape(motion.n_frames, -1)))
    keys = start_frame + np.arange(motion.n_frames) / motion.fps * scene_fps
    return keying.bake_rotations(obj, action_name, retargeter.bone_names, keys, rotations)
