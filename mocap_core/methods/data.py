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
    take contiguous, in time order; ``None``: one take), ``context`` (:class:`ModelContext`) and
    ``source``: the :class:`~mocap_core.database.Database` the frames are (its skeleton, root
    positions and sensor layout, for a method that simulates more readings of its poses), or
    ``None`` for bare arrays.

    :meth:`of` makes one from a :class:`~mocap_core.database.Database` (or anything with ``c``,
    ``q``, ``take``, ``joint_names``, ``sensor_names``, ``sensor_bones`` and ``fps``).
    """

    c: np.ndarray
    q: np.ndarray
    take: np.ndarray
    context: ModelContext
    source: object = None

    @classmethod
    def of(cls, data):
        """``data`` checked -> TrainingData; ValueError naming what does not fit."""
        if isinstance(data, TrainingData):
            return cls.checked(data.c, data.q, data.take, data.context, data.source)
        context = ModelContext(data.joint_names, data.sensor_names, data.sensor_bones, data.fps)
        return cls.checked(data.c, data.q, data.take, context, source=data)

    @classmethod
    def checked(cls, c, q, take, context, source=None):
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
        return cls(c, q, take, context, source)

    def subset(self, joints, sensors=None):
        """The frames of joint indices ``joints`` (q columns) and sensor indices ``sensors``
        (c channels; ``None``: every sensor), in the given order."""
        every = sensors is None
        sensors = np.arange(len(self.context.sensor_names)) if every else sensors
        c = self.c if every else self.c[:, channels_of(sensors)]
        return TrainingData(c, self.q[:, columns_of(joints)], self.take,
                            self.context.subset(joints, sensors))
