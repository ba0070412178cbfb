"""Baking: a whole take synthesized straight into an action on a rig, keyed on whole scene
frames.

The take is solved as a whole by the core's ``synthesize_take``: offline by default (looking
ahead over the take), or exactly as Live gives it (``causal``), the root's travel, height and
heading with it (``in_place``: over the origin). :class:`BakeRun` is what the Bake operator
polls: the take's synthesis runs in a child process (the core's
:class:`~mocap_core.host_synthesis.TakeSynthesis`), so Blender keeps drawing and Esc can stop
it; when it is done the poses and root positions are retargeted in one vectorized pass,
resampled to whole scene frames (:func:`~mocap_core.retarget.resample_keys`) and keyed through
:mod:`.keying`'s fast path. :func:`bake_sensor_file` and :func:`bake_motion` do the same at
once, for the headless batch script and the benchmark. A sensor file's readings are turned into
the model's mounting first (``apply_mounts``), with the mounts its caller chose (the take's own,
beside it, by default).
"""

import numpy as np

from ..mocap_core import (BoneMap, Retargeter, TakeSynthesis, apply_mounts, read_sensor_csv,
                          resample_keys, synthesize_take)
from . import keying
from .rig import retargeter_for, rig_rest


def take_keys(retargeter, times, poses, root_positions, start_frame, scene_fps):
    """The keys of a synthesized take on whole scene frames: ``poses (n, 4K)`` (and the root's
    ``root_positions (n, 3)`` m, or None) at ``times (n,)`` s, retargeted and resampled so
    time ``t`` falls on frame ``start_frame + (t - t_0) * scene_fps``."""
    locations = None if root_positions is None else retargeter.root_locations(root_positions)
    return resample_keys(times, retargeter.local_rotations(poses), scene_fps, start_frame,
                         locations)


def key_synthesized(obj, retargeter, keys, action_name, active=True):
    """Key ``keys`` onto ``obj``: the rotations of the mapped bones and, when the take moves
    its root, the root bone's location; the new action becomes the armature's active action
    (``active``) or goes on its own NLA track. Returns the action."""
    root = retargeter.root_bone if keys.locations is not None else None
    return keying.key_take(obj, keys, action_name, retargeter.bone_names, root, active)


def bake_frames(obj, package, retargeter, times, frames, action_name, start_frame, scene_fps,
                progress=None, track=None, active=True, causal=False, in_place=False):
    """Solve the take ``frames (n, C)`` g at ``times (n,)`` s (the core's ``synthesize_take``:
    offline, or as Live with ``causal``; the root over the origin with ``in_place``;
    ``progress(fraction)``) and key it onto ``obj`` on whole scene frames from
    ``start_frame``; ``track``: the take's :class:`~mocap_core.root_motion.RootTrack` when
    already solved, e.g. by another process. Returns the new action."""
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 0:
        raise ValueError("the take has no frames")
    if track is None:
        track = synthesize_take(package, np.asarray(frames, dtype=np.float32),
                                in_place=in_place, causal=causal, progress=progress)
    keys = take_keys(retargeter, times, track.poses, track.root_positions, start_frame,
                     scene_fps)
    return key_synthesized(obj, retargeter, keys, action_name, active)


def read_take_frames(csv_path, package, mounts=None):
    """``(times (n,) s, frames (n, C) g)`` of the sensor CSV ``csv_path`` in the model's layout,
    its readings turned into the model's mounting with ``mounts`` (None: as they are).

    Raises :class:`~mocap_core.errors.SensorFileError` naming the file for a bad file or a
    missing sensor."""
    recording = read_sensor_csv(csv_path, layout=package.layout)
    return recording.times, apply_mounts(recording.frames, package.layout, mounts)


def bake_sensor_file(obj, package, bone_map, csv_path, action_name, start_frame, scene_fps,
                     progress=None, mounts=None, track=None, active=True, causal=False,
                     in_place=False):
    """Read the sensor CSV ``csv_path`` (:func:`read_take_frames`) and bake it onto ``obj``
    (see :func:`bake_frames`). Returns the new action."""
    times, frames = read_take_frames(csv_path, package, mounts)
    retargeter = retargeter_for(obj, package, bone_map)
    return bake_frames(obj, package, retargeter, times, frames, action_name, start_frame,
                       scene_fps, progress, track, active, causal, in_place)


def bake_motion(obj, motion, action_name, start_frame, scene_fps, active=False):
    """Key the joint rotations of a core :class:`~mocap_core.motion.Motion` (e.g. a captured
    BVH take) onto ``obj``, an armature with a bone per joint of the motion's skeleton (as
    :func:`~.rig.build_armature` makes), through the same retargeting as synthesized poses, on
    whole scene frames from ``start_frame``, with its root's location: its travel from over the
    origin (where a synthesized take starts), its height as captured. Returns the new action
    (on its own NLA track unless ``active``)."""
    names = motion.skeleton.names
    retargeter = Retargeter(motion.skeleton, names, BoneMap.identity(names), rig_rest(obj))
    times = np.arange(motion.n_frames) / motion.fps
    roots = motion.root_positions.copy()
    roots[:, [0, 2]] -= roots[0, [0, 2]]
    keys = take_keys(retargeter, times, motion.rotations.reshape(motion.n_frames, -1), roots,
                     start_frame, scene_fps)
    return key_synthesized(obj, retargeter, keys, action_name, active)


class BakeRun:
    """One bake under way: a take synthesized in a child process (the core's
    :class:`~mocap_core.host_synthesis.TakeSynthesis` of the ``model`` file and the ``take``
    options: ``sensor_file`` or ``bvh``, ``seed``, ``layout``, ``mounts``), to be keyed onto the
    armature of ``rig`` (a :class:`~.rig.RigHandle`) with ``bone_map`` as ``action_name``;
    ``package`` is the model already loaded here (for the retargeting), ``label`` names the take
    in messages.

    :attr:`fraction` and :attr:`finished` are read while it runs; :meth:`cancel` stops it
    (nothing is keyed); :meth:`key` keys the finished take."""

    def __init__(self, package, model, take, rig, bone_map, action_name, label):
        self.package = package
        self.rig = rig
        self.bone_map = bone_map
        self.action_name = action_name
        self.label = label
        self.synthesis = TakeSynthesis(model, **take)

    @property
    def n_frames(self):
        """The take's frames (0 until it is made)."""
        return self.synthesis.n_frames

    @property
    def fraction(self):
        return self.synthesis.fraction

    @property
    def finished(self):
        return self.synthesis.finished

    @property
    def error(self):
        return self.synthesis.error

    def start(self):
        self.synthesis.start()
        return self

    def cancel(self):
        self.synthesis.cancel()

    def key(self, start_frame, scene_fps):
        """Key the finished take onto the rig on whole scene frames from ``start_frame`` at
        ``scene_fps``, as its active action -> ``(action, Keys)``; LiveEnded if the armature
        is gone."""
        obj = self.rig.require()
        retargeter = retargeter_for(obj, self.package, self.bone_map)
        keys = take_keys(retargeter, self.synthesis.times, self.synthesis.poses,
                         self.synthesis.root_positions, start_frame, scene_fps)
        return key_synthesized(obj, retargeter, keys, self.action_name), keys
