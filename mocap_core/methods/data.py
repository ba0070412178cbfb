"""What a model is trained on: :class:`ModelContext` (joint names, sensor names and bones, frame
rate) and :class:`TrainingData` (readings, poses, take ids and their context)."""

import math
from dataclasses import dataclass

import numpy as np

from .numeric import channels_of, columns_of


@dataclass
class ModelContext:
    """What a model knows about its data: ``joint_names`` (K joints of its pose vectors, in
    order), ``sensor_names`` and ``sensor_bones`` (S sensors of its frames, in channel order, and
    the bone each is strapped to), ``fps`` (frame rate, Hz)."""

    joint_names: list
    sensor_names: list
    sensor_bones: list
    fps: float

    def __post_init__(self):
        self.joint_names = [str(name) for name in self.joint_names]
        self.sensor_names = [str(name) for name in self.sensor_names]
        self.sensor_bones = [str(name) for name in self.sensor_bones]
        if not self.joint_names or not self.sensor_names:
            raise ValueError("a model needs at least one joint and one sensor")
        if len(self.sensor_bones) != len(self.sensor_names):
            raise ValueError(f"{len(self.sensor_bones)} sensor bones for "
                             f"{len(self.sensor_names)} sensors")
        if not (isinstance(self.fps, (int, float)) and 0 < self.fps < math.inf):
            raise ValueError(f"fps must be a positive number, got {self.fps!r}")
        self.fps = float(self.fps)

    def subset(self, joints, sensors):
        """The context of joint indices ``joints`` and sensor indices ``sensors`` (in order)."""
        return ModelContext([self.joint_names[j] for j in joints],
                            [self.sensor_names[s] for s in sensors],
                            [self.sensor_bones[s] for s in sensors], self.fps)


@dataclass
class TrainingData:
    """Training frames and their context: ``c (n, 3S) float64 g`` readings, ``q (n, 4K) float64``
    unit quaternions of ``context.joint_names``, ``take (n,) int`` take id per frame (frames of a
    take contiguous, in time order; ``None``: one take), ``context`` (:class:`ModelContext`);
    and what a database adds: ``skeleton``, the full skeleton of the takes (for a method that
    poses it; ``None`` for bare arrays), ``copies (N, n, 3S) float32 g``, simulated copies of
    the readings (``None``: none), and ``root_motion (n, 8) float16``, what each frame says about
    root motion (:func:`~mocap_core.root_features.database_root`; ``None``: nothing, a model of
    it stays in place).

    :meth:`of` makes one from a :class:`~mocap_core.database.Database` (or anything with ``c``,
    ``q``, ``take``, ``joint_names``, ``sensor_names``, ``sensor_bones`` and ``fps``; ``skeleton``
    and ``copies`` if it has them, ``root_motion`` from its root positions and skeleton).
    """

    c: np.ndarray
    q: np.ndarray
    take: np.ndarray
    context: ModelContext
    skeleton: object = None
    copies: np.ndarray = None
    root_motion: np.ndarray = None

    @classmethod
    def of(cls, data):
        """``data`` checked -> TrainingData; ValueError naming what does not fit."""
        if isinstance(data, TrainingData):
            return cls.checked(data.c, data.q, data.take, data.context, data.skeleton,
                               data.copies, data.root_motion)
        from ..root_features import database_root

        context = ModelContext(data.joint_names, data.sensor_names, data.sensor_bones, data.fps)
        rows = database_root(data)[0]
        return cls.checked(data.c, data.q, data.take, context, getattr(data, "skeleton", None),
                           getattr(data, "copies", None), rows if len(rows) else None)

    @classmethod
    def checked(cls, c, q, take, context, skeleton=None, copies=None, root_motion=None):
        """A TrainingData of the arrays after checking shapes and values against ``context``."""
        c = np.asarray(c, dtype=np.float64)
        q = np.asarray(q, dtype=np.float64)
        n_channels, n_outputs = 3 * len(context.sensor_names), 4 * len(context.joint_names)
        if c.ndim != 2 or q.ndim != 2 or len(c) != len(q) or len(c) == 0:
            raise ValueError(f"expected c (n, C) and q (n, 4K) with n > 0, got {c.shape} and "
                             f"{q.shape}")
        if c.shape[1] != n_channels or q.shape[1] != n_outputs:
            raise ValueError(f"c {c.shape} and q {q.shape} do not fit {len(context.sensor_names)}"
                             f" sensors and {len(context.joint_names)} joints")
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(q))):
            raise ValueError("training data contains NaN or infinite values")
        if take is not None:
            take = np.asarray(take).reshape(-1)
            if take.shape != (len(c),):
                raise ValueError(f"take has {take.size} entries for {len(c)} frames")
        if copies is not None:
            copies = np.asarray(copies)
            if copies.ndim != 3 or copies.shape[1:] != c.shape:
                raise ValueError(f"copies {copies.shape} are not copies of c {c.shape}")
            if not np.all(np.isfinite(copies)):
                raise ValueError("the copies contain NaN or infinite values")
        if root_motion is not None and np.shape(root_motion) != (len(c), 8):
            raise ValueError(f"root motion {np.shape(root_motion)} is not 8 numbers per frame "
                             f"of the {len(c)} frames")
        return cls(c, q, take, context, skeleton, copies, root_motion)

    def subset(self, joints, sensors=None):
        """The frames of joint indices ``joints`` (q columns) and sensor indices ``sensors``
        (c channels; ``None``: every sensor), in the given order (the same frames: their root
        motion kept)."""
        every = sensors is None
        sensors = np.arange(len(self.context.sensor_names)) if every else sensors
        c = self.c if every else self.c[:, channels_of(sensors)]
        return TrainingData(c, self.q[:, columns_of(joints)], self.take,
                            self.context.subset(joints, sensors), root_motion=self.root_motion)
