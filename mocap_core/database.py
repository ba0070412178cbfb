"""The motion database: synchronized pairs of sensor frames ``c`` and poses ``q`` (method step 1).

A :class:`Database` holds, per frame (``fps``, 60 Hz by default), the sensor reading ``c (n, 3S)
float32 g`` (24 numbers for the default 8 sensors), the pose ``q (n, 4K) float32`` (unit
quaternions ``wxyz`` of the ``K`` chosen joints), the root position ``(n, 3) float32 m`` and the
take each frame comes from, with what the models need to know about it: joint names, the sensor
layout (sensor names and bones) and the frame rate; and, optionally, ``copies (N, n, 3S) float32
g``: N simulated copies of the readings (:mod:`~mocap_core.copies`), more training data for
``guided``. :func:`~mocap_core.build.build_database` makes one from BVH takes.

File format (``.npz``, never pickles): arrays ``c``, ``q``, ``root_position``, ``take``, skeleton
``parents`` (J,) int32 / ``offsets`` (J, 3) float64 m / ``end_site_joints`` (E,) int32 /
``end_site_offsets`` (E, 3) float64 m; ``format = "mocap-database"``; integer ``version``; and
``meta``, a 0-d string array of JSON (take names and actions, fps, joint and skeleton names, layout,
seed, metadata). Version 2 adds ``copies`` (N >= 1, at most ``limits.MAX_COPIES``); a database
without copies is written as version 1, which it is.
"""

import json
from dataclasses import dataclass, field, replace

import numpy as np

from . import jsonfields, limits
from .errors import DatabaseError, MocapError
from .npzfile import declared_shape, header_arrays, read_array, read_header, read_npz, \
    read_skeleton, skeleton_arrays, write_npz
from .sensing.layout import SensorLayout
from .terminal import printable

FORMAT = "mocap-database"
#: The newest version this program reads and writes; :data:`VERSION_WITHOUT_COPIES` is written for
#: a database without copies (such a file is a version 1 file).
VERSION = 2
VERSION_WITHOUT_COPIES = 1
UNIT_TOLERANCE = 1e-3
#: Most readings of one take (the most outliers it can have replaced).
MAX_READINGS = limits.MAX_FRAMES * 3 * 256
#: What a database file is called in error messages.
NOUN = "database file"


@dataclass
class Database:
    """Synchronized sensor/pose frames of one or more takes (see the module docstring).

    ``c (n, 3S) float32 g``; ``q (n, 4K) float32`` unit quaternions wxyz of ``joint_names``;
    ``root_position (n, 3) float32 m``; ``take (n,) int32`` index into ``take_names``, frames of a
    take contiguous and takes in order; ``take_actions`` one label per take (``""`` if unknown);
    ``fps`` frames per second; ``skeleton`` the full skeleton of the takes (offsets of the first
    take); ``layout`` the :class:`~.sensing.layout.SensorLayout` of ``c``; ``seed`` of the
    simulation; ``metadata`` JSON-able dict (sources, outliers replaced, simulation parameters);
    ``copies (N, n, 3S) float32 g``: simulated copies of ``c`` (None: none, ``(0, n, 3S)``).
    """

    c: np.ndarray
    q: np.ndarray
    root_position: np.ndarray
    take: np.ndarray
    take_names: list
    take_actions: list
    fps: float
    joint_names: list
    skeleton: object
    layout: object
    seed: int = 0
    metadata: dict = field(default_factory=dict)
    copies: np.ndarray = None

    def __post_init__(self):
        if self.copies is None:
            self.copies = np.zeros((0,) + np.shape(self.c), dtype=np.float32)
        if np.ndim(self.copies) != 3 or np.shape(self.copies)[1:] != np.shape(self.c):
            raise ValueError(f"copies {np.shape(self.copies)} are not copies of c "
                             f"{np.shape(self.c)}")

    @property
    def n_frames(self):
        """Number of frames ``n``."""
        return int(self.c.shape[0])

    @property
    def n_copies(self):
        """Number of simulated copies of the readings ``N``."""
        return int(self.copies.shape[0])

    @property
    def n_takes(self):
        """Number of takes."""
        return len(self.take_names)

    @property
    def sensor_names(self):
        """The layout's sensor names, in channel order (what the models are told)."""
        return list(self.layout.names)

    @property
    def sensor_bones(self):
        """The bone each sensor is strapped to, in channel order."""
        return [spec.bone for spec in self.layout.sensors]

    @property
    def duration(self):
        """Total duration in seconds (``n_frames / fps``)."""
        return self.n_frames / self.fps

    def take_slice(self, i):
        """The frames of take ``i`` as ``slice(start, stop)`` into the frame arrays."""
        if not 0 <= i < self.n_takes:
            raise IndexError(f"take {i} out of range (database has {self.n_takes} takes)")
        start, stop = np.searchsorted(self.take, [i, i + 1])
        return slice(int(start), int(stop))

    def select_takes(self, indices):
        """A new database of the takes ``indices`` (in that order), renumbered ``0..m-1``."""
        indices = [int(i) for i in indices]
        slices = [self.take_slice(i) for i in indices]
        frames = np.concatenate([np.zeros(0, dtype=np.int64)]
                                + [np.arange(s.start, s.stop) for s in slices])
        take = np.concatenate([np.zeros(0, dtype=np.int32)]
                              + [np.full(s.stop - s.start, k, dtype=np.int32)
                                 for k, s in enumerate(slices)])
        metadata = dict(self.metadata)
        for key in ("takes", "sources"):
            if len(metadata.get(key, ())) == self.n_takes:
                metadata[key] = [metadata[key][i] for i in indices]
        return replace(
            self,
            c=self.c[frames], q=self.q[frames], root_position=self.root_position[frames],
            copies=self.copies[:, frames],
            take=take, take_names=[self.take_names[i] for i in indices],
            take_actions=[self.take_actions[i] for i in indices],
            joint_names=list(self.joint_names), metadata=metadata,
        )

    def action_frames(self):
        """Frames per action label, ``{action: n_frames}`` (``""`` for unknown), sorted by name."""
        counts = np.bincount(self.take, minlength=self.n_takes)
        totals = {}
        for action, count in zip(self.take_actions, counts):
            totals[action] = totals.get(action, 0) + int(count)
        return dict(sorted(totals.items()))

    def outliers_replaced(self):
        """Sensor values replaced as outliers, summed over the takes (0 if not recorded)."""
        return sum(int(t.get("outliers_replaced", 0)) for t in self.metadata.get("takes", []))

    def summary(self):
        """A few human-readable lines: frames, takes, duration, actions, joints, sensors, seed
        (names from the file escaped: :func:`~.terminal.printable`)."""
        actions = printable(", ".join(f"{a or '(unknown)'} {n}"
                                      for a, n in self.action_frames().items()))
        lines = [
            f"frames:   {self.n_frames} at {self.fps:g} fps ({self.duration:.1f} s)",
            f"takes:    {self.n_takes}",
            f"actions:  {len(self.action_frames())} ({actions})",
            f"joints:   {len(self.joint_names)} of {len(self.skeleton.names)} "
            f"({printable(', '.join(self.joint_names))})",
            f"sensors:  {len(self.layout.names)} ({self.c.shape[1]} channels: "
            f"{', '.join(self.layout.names)})",
            f"seed:     {self.seed}",
            f"outliers: {self.outliers_replaced()} sensor values replaced",
        ]
        if self.n_copies:
            lines.append(f"copies:   {self.n_copies} simulated copies of the readings (mounts "
                         "moved)")
        return "\n".join(lines)

    def save(self, path):
        """Write the database to ``path`` (``.npz``, see the module docstring); written through
        ``fileio.replacing``, so a failure never leaves a partial file nor damages an old one."""
        meta = {
            "take_names": list(self.take_names),
            "take_actions": list(self.take_actions),
            "fps": float(self.fps),
            "joint_names": list(self.joint_names),
            "skeleton_names": list(self.skeleton.names),
            "layout": json.loads(self.layout.to_json()),
            "seed": int(self.seed),
            "metadata": self.metadata,
        }
        arrays = {
            **header_arrays(FORMAT, VERSION if self.n_copies else VERSION_WITHOUT_COPIES, meta),
            "c": np.asarray(self.c, dtype=np.float32),
            "q": np.asarray(self.q, dtype=np.float32),
            "root_position": np.asarray(self.root_position, dtype=np.float32),
            "take": np.asarray(self.take, dtype=np.int32),
            **skeleton_arrays(self.skeleton),
        }
        if self.n_copies:
            arrays["copies"] = np.asarray(self.copies, dtype=np.float32)
        write_npz(path, arrays, compressed=True)

    @classmethod
    def load(cls, path):
        """Read a database written by :meth:`save`; :class:`DatabaseError` naming the file and
        field if it is not an npz, not ours, of a newer version, or damaged."""
        return load_database(path)


def load_database(path):
    """Read the database file ``path`` -> :class:`Database` (see :meth:`Database.load`)."""
    with read_npz(path, DatabaseError, NOUN) as arrays:
        meta = read_header(path, arrays, DatabaseError, NOUN, FORMAT, VERSION)
        return _database_from(path, arrays, meta)


def _meta_field(path, meta, key, kind):
    """``meta[key]`` checked to be of ``kind``: ``"names"`` (a list of strings), ``"fps"`` (a
    frame rate within the limits, Hz), ``"seed"`` (an integer 0 to ``limits.MAX_SEED``) or
    ``"dict"``."""
    if key not in meta:
        raise DatabaseError(f"{path}: damaged database: meta field '{key}' missing")
    value = meta[key]
    field = f"{path}: damaged database: meta field '{key}'"
    if kind == "fps":
        fps = jsonfields.number(value, field, DatabaseError)
        problem = limits.fps_problem(fps)
        if problem:
            raise DatabaseError(f"{field}: {problem}")
        return fps
    if kind == "seed":
        return jsonfields.integer(value, field, DatabaseError, 0, limits.MAX_SEED)
    valid = {"names": lambda: isinstance(value, list) and all(isinstance(v, str) for v in value),
             "dict": lambda: isinstance(value, dict)}[kind]()
    if not valid:
        raise DatabaseError(f"{field} is not valid")
    return value


def _array_field(path, arrays, key, kinds, shape):
    """``arrays[key]`` checked for dtype kind and shape (``None`` entries match any length)."""
    return read_array(path, arrays, key, kinds, shape, DatabaseError, NOUN)


def _database_from(path, arrays, meta):
    """Build and check the :class:`Database` of a decoded file."""
    take_names = _meta_field(path, meta, "take_names", "names")
    take_actions = _meta_field(path, meta, "take_actions", "names")
    joint_names = _meta_field(path, meta, "joint_names", "names")
    skeleton_names = _meta_field(path, meta, "skeleton_names", "names")
    fps = _meta_field(path, meta, "fps", "fps")
    seed = _meta_field(path, meta, "seed", "seed")
    metadata = _meta_field(path, meta, "metadata", "dict")
    _check_metadata(path, metadata, len(take_names))
    if len(take_actions) != len(take_names):
        raise DatabaseError(f"{path}: damaged database: meta field 'take_actions' has "
                            f"{len(take_actions)} entries for {len(take_names)} takes")
    try:
        layout = SensorLayout.from_json(json.dumps(meta.get("layout")),
                                        source=f"{path}: damaged database: meta field 'layout'")
    except MocapError as error:
        raise DatabaseError(str(error)) from error

    skeleton = read_skeleton(path, arrays, skeleton_names, DatabaseError, NOUN)
    missing = [name for name in joint_names if name not in skeleton_names]
    if missing:
        raise DatabaseError(f"{path}: damaged database: joints {missing} not in the skeleton")

    c = _array_field(path, arrays, "c", "f", (None, layout.n_channels))
    n = c.shape[0]
    if n == 0 or not take_names:
        raise DatabaseError(f"{path}: damaged database: no frames" if not n else
                            f"{path}: damaged database: meta field 'take_names' is empty")
    q = _array_field(path, arrays, "q", "f", (n, 4 * len(joint_names)))
    root_position = _array_field(path, arrays, "root_position", "f", (n, 3))
    take = _array_field(path, arrays, "take", "iu", (n,))
    _check_readings(path, "c", c)
    copies = _copies(path, arrays, c.shape)
    _check_unit_quaternions(path, q, joint_names)
    _check_takes(path, take, len(take_names))
    return Database(
        c=c.astype(np.float32, copy=False), q=q.astype(np.float32, copy=False),
        root_position=root_position.astype(np.float32, copy=False),
        take=take.astype(np.int32, copy=False), take_names=take_names,
        take_actions=take_actions, fps=fps, joint_names=joint_names, skeleton=skeleton,
        layout=layout, seed=seed, metadata=metadata, copies=copies.astype(np.float32, copy=False),
    )


def _copies(path, arrays, shape):
    """The ``copies (N, n, 3S)`` of a file (N checked on the header before it is read), or
    ``(0, n, 3S)`` for a file without them."""
    if "copies" not in arrays:
        return np.zeros((0,) + shape, dtype=np.float32)
    declared, _ = declared_shape(arrays, "copies")
    if len(declared) == 3 and not 1 <= declared[0] <= limits.MAX_COPIES:
        raise DatabaseError(f"{path}: damaged database: field 'copies' holds {declared[0]} "
                            f"copies, expected 1 to {limits.MAX_COPIES}")
    copies = _array_field(path, arrays, "copies", "f", (None,) + shape)
    _check_readings(path, "copies", copies)
    return copies


def _check_readings(path, key, readings):
    if np.any(np.abs(readings) > limits.MAX_READING_G):
        raise DatabaseError(f"{path}: damaged database: field '{key}' has readings beyond "
                            f"+-{limits.MAX_READING_G:g} g")


def _check_metadata(path, metadata, n_takes):
    """The ``metadata`` entries this program reads: ``takes``, a list of one object per take
    (``outliers_replaced`` a count), and ``sources``, a list of strings."""
    def fail(field, what):
        raise DatabaseError(f"{path}: damaged database: meta field 'metadata.{field}' is not "
                            f"{what}")

    takes = metadata.get("takes", [])
    if not isinstance(takes, list) or not all(isinstance(t, dict) for t in takes):
        fail("takes", "a list of objects")
    if takes and len(takes) != n_takes:
        fail("takes", f"one object for each of the {n_takes} takes")
    for i, take in enumerate(takes):
        count = take.get("outliers_replaced", 0)
        if not isinstance(count, int) or isinstance(count, bool) or not 0 <= count <= MAX_READINGS:
            fail(f"takes[{i}].outliers_replaced", "a count")
    sources = metadata.get("sources", [])
    if not isinstance(sources, list) or not all(isinstance(s, str) for s in sources):
        fail("sources", "a list of file names")


def _check_unit_quaternions(path, q, joint_names):
    if q.size == 0:
        return
    norms = np.linalg.norm(q.reshape(q.shape[0], -1, 4).astype(np.float64), axis=2)
    bad = np.abs(norms - 1.0) > UNIT_TOLERANCE
    if np.any(bad):
        frame, joint = np.argwhere(bad)[0]
        raise DatabaseError(
            f"{path}: damaged database: field 'q' is not unit quaternions (frame {frame}, "
            f"joint {joint_names[joint]}: norm {norms[frame, joint]:.4f})"
        )


def _check_takes(path, take, n_takes):
    if take.size and (take.min() < 0 or take.max() >= n_takes):
        raise DatabaseError(f"{path}: damaged database: field 'take' has indices outside "
                            f"0..{n_takes - 1}")
    if np.any(np.diff(take.astype(np.int64)) < 0):
        raise DatabaseError(f"{path}: damaged database: field 'take' is not in take order")
    empty = np.flatnonzero(np.bincount(take, minlength=n_takes) == 0)
    if len(empty):
        raise DatabaseError(f"{path}: damaged database: take {empty[0]} has no frames")
