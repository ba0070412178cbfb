"""Held-out takes for evaluation: the fixed split of the embedded takes, and test takes from files.

The embedded data has a fixed split by whole takes (``data/splits.json``, :func:`load_split`):
test takes for the reported numbers, validation takes for choosing hyper-parameters, the rest for
training. A :class:`TestTake` is a BVH take (its sensors simulated per seed through the model's
layout perturbed with that seed: mounts moved :data:`PERTURB_OFFSET_M`, turned
:data:`PERTURB_ANGLE_DEG`, so a model never sees its own noise or its own mounts) or a take of a
database (its own readings).
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MocapError, ModelFileError

SPLITS_PATH = Path(__file__).resolve().parent.parent / "data" / "splits.json"
SPLIT_PARTS = ("train", "validation", "test")
PERTURB_OFFSET_M = 0.03
PERTURB_ANGLE_DEG = 5.0


def load_split(path=None):
    """The fixed split of the embedded CMU takes -> ``{"train": [...], "validation": [...],
    "test": [...]}`` lists of clip ids (``"02_02"``), from ``data/splits.json`` by default.

    Raises :class:`MocapError` naming the file if it is unreadable, lacks a part, or a take is in
    two parts.
    """
    path = Path(path) if path is not None else SPLITS_PATH
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise MocapError(f"{path}: cannot read the split: {error}") from None
    split = {}
    for part in SPLIT_PARTS:
        clips = document.get(part)
        if not isinstance(clips, list) or not all(isinstance(c, str) for c in clips):
            raise MocapError(f"{path}: field '{part}' must be a list of clip ids")
        split[part] = list(clips)
    seen = {}
    for part in SPLIT_PARTS:
        for clip in split[part]:
            if clip in seen:
                raise MocapError(f"{path}: take {clip} is in both '{seen[clip]}' and '{part}'")
            seen[clip] = part
    return split


def split_take_paths(parts, split=None):
    """Paths of the embedded ``.bvh.xz`` takes in the split ``parts`` (e.g. ``("train",)``), in
    the split's order -> ``list[Path]``."""
    from ..data import cmu_index

    split = load_split() if split is None else split
    by_clip = {info.clip_id: info.path for info in cmu_index()}
    paths = []
    for part in parts:
        for clip in split[part]:
            if clip not in by_clip:
                raise MocapError(f"{SPLITS_PATH}: take {clip} ({part}) is not an embedded take")
            paths.append(by_clip[clip])
    return paths


@dataclass
class TestTake:
    """One held-out take.

    ``name``: take name (``"02_02"``); ``action``: its action label (``""`` if unknown). Either
    ``motion`` (a :class:`~mocap_core.motion.Motion`, T-pose frame dropped, at its source rate:
    sensors are simulated per seed) or ``readings (n, C) float32 g`` recorded/simulated already
    with ``layout``, ``fps`` and true ``poses (n, 4K')`` of ``pose_joints`` (a database's take).
    ``source``: the file it came from.
    """

    __test__ = False  # not a pytest test class

    name: str
    action: str
    source: str
    motion: object = None
    readings: np.ndarray = None
    poses: np.ndarray = None
    pose_joints: tuple = ()
    layout: object = None
    fps: float = 0.0

    @property
    def n_frames(self):
        """Frames of the take at its source rate (of the motion or of the readings)."""
        return self.motion.n_frames if self.motion is not None else len(self.readings)

    def true_poses(self, joint_names, fps):
        """True pose vectors of ``joint_names`` at ``fps`` -> ``(n, 4K) float32``."""
        if self.motion is not None:
            return self.motion.resample(fps).pose_vectors(list(joint_names))
        columns = [self.pose_joints.index(name) for name in joint_names]
        return self.poses.reshape(len(self.poses), -1, 4)[:, columns].reshape(len(self.poses), -1)

    def check_fits(self, package):
        """Raise :class:`ModelFileError` naming the file if this take cannot be evaluated with
        ``package``: a database take's sensors or rate differ from the model's, or it lacks
        poses of the model's joints; a BVH take lacks the model's joints."""
        if self.motion is not None:
            missing = [n for n in package.joint_names if n not in self.motion.skeleton.names]
        else:
            if self.layout.channel_names != package.layout.channel_names:
                raise ModelFileError(
                    f"{self.source}: sensor layout ({', '.join(self.layout.names)}) does not "
                    f"match the model's ({', '.join(package.layout.names)})")
            if abs(self.fps - package.fps) > 1e-6:
                raise ModelFileError(f"{self.source}: {self.fps:g} fps, the model runs at "
                                     f"{package.fps:g}")
            missing = [n for n in package.joint_names if n not in self.pose_joints]
        if missing:
            raise ModelFileError(f"{self.source}: take {self.name} has no poses of the model's "
                                 f"joints {', '.join(missing)}")

    def sensor_frames(self, layout, fps, seed, simulation=None):
        """Sensor frames ``(n, C) float32 g`` for a model with ``layout`` at ``fps`` (checked
        by :meth:`check_fits`).

        A motion is simulated with ``seed`` through the layout perturbed with the same seed
        (mounts moved by :data:`PERTURB_OFFSET_M` and turned by :data:`PERTURB_ANGLE_DEG`) by
        ``simulation`` (a simulation of ``sensing.catalogue``; None: the project's own,
        ``simulate_readings``); a database take returns its stored readings (the seed and
        simulation are not used).
        """
        if self.motion is None:
            return self.readings
        from ..sensing.ideal import simulate_readings

        mounted = layout.perturbed(seed, offset_m=PERTURB_OFFSET_M, angle_deg=PERTURB_ANGLE_DEG)
        if simulation is None:
            return simulate_readings(self.motion, mounted, seed=seed, fps=fps)
        return simulation.readings(self.motion, mounted, seed, fps)[0]


def load_test_takes(paths):
    """The held-out takes of ``paths`` -> ``list[TestTake]``.

    A path ending in ``.npz`` is a database (one :class:`TestTake` per take, readings as
    stored); anything else is a BVH take (``.bvh``, ``.bvh.gz``, ``.bvh.xz``) read with the
    database's rule for the synthetic T-pose frame 0 (``build.read_take``). Errors name the
    file.
    """
    from ..build import read_take
    from ..data import action_of, take_stem
    from ..database import load_database

    takes = []
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise MocapError(f"{path}: no such file")
        if path.suffix.lower() == ".npz":
            takes.extend(_database_takes(path, load_database(path)))
        else:
            motion, _ = read_take(path)
            takes.append(TestTake(name=take_stem(path.name), action=action_of(path.name),
                                  source=str(path), motion=motion))
    if not takes:
        raise MocapError("no test takes given")
    return takes


def _database_takes(path, database):
    takes = []
    for i, name in enumerate(database.take_names):
        frames = database.take_slice(i)
        takes.append(TestTake(name=name, action=database.take_actions[i], source=str(path),
                              readings=database.c[frames], poses=database.q[frames],
                              pose_joints=tuple(database.joint_names), layout=database.layout,
                              fps=database.fps))
    return takes
