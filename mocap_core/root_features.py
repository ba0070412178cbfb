"""What each database frame says about root motion: the per-frame data the matchers learn.

For every frame of a :class:`~mocap_core.database.Database`, from its root positions, poses and
skeleton (:func:`root_features`), the columns :data:`ROOT_COLUMNS`:

- ``height``: the root's height above the take's ground;
- ``side``, ``forward``: the root's horizontal velocity in the frame's own heading frame (the
  root's +Z axis turned into the ground plane: ``forward`` along it, ``side`` along +X after
  the same turn), per s;
- ``yaw_rate``: the heading's rate of change, rad/s (positive: turning from +Z towards +X, a
  right-handed turn about +Y);
- ``contact_*``: 1 where the foot or toe joint is planted (:func:`~.foot_contacts.planted`),
  else 0 (a skeleton without toes repeats its foot's label in the toe columns).

Lengths are in leg lengths (:func:`~mocap_core.leg_ik.leg_length` of the take's subject: its
``leg_length_m`` in the database's take metadata, else the database skeleton's), so takes of
people of other sizes mix, and a driven skeleton gets them back in its own metres. The take's
*ground* is where its feet stand: each foot and toe joint's floor (:func:`~.foot_contacts.
joint_floors`) less the height that joint stands at above the ground in the whole database
(the *foot heights* of :func:`root_features`, in leg lengths; the database's ground taken at
y = 0, the BVH convention, for that one median), the median over the joints. A database whose
skeleton has no legs has no root features (a model of it stays in place).
"""

from dataclasses import dataclass

import numpy as np

from . import quat
from .foot_contacts import joint_floors, planted
from .leg_ik import Legs, leg_length
from .methods.arrays import Array, ArrayError

#: The columns of the per-frame root features, in order.
ROOT_COLUMNS = ("height", "side", "forward", "yaw_rate",
                "contact_left_foot", "contact_left_toe", "contact_right_foot",
                "contact_right_toe")
#: Where the contact labels start among :data:`ROOT_COLUMNS`.
CONTACT_COLUMN = 4
#: The learned array of a matcher that holds them (``root_motion_``; no rows for a model fitted
#: on bare arrays).
ROOT_ARRAYS = {"root_motion": Array("float16", ("r", len(ROOT_COLUMNS)))}


@dataclass(frozen=True)
class RootData:
    """What a model knows about root motion: ``features (n, 8) float16``, the
    :data:`ROOT_COLUMNS` of each database row, and ``foot_heights (4,) float64``
    (:func:`foot_heights`: the floor's geometry)."""

    features: np.ndarray
    foot_heights: np.ndarray


def database_root(source):
    """``(root_motion (n, 8) float16, foot_heights (4,) float64)`` of a training ``source``
    (a :class:`~mocap_core.database.Database`: computed once per database object and kept on
    it), or ``(no rows, no heights)`` for bare training arrays or a skeleton without legs."""
    empty = (np.zeros((0, len(ROOT_COLUMNS)), dtype=np.float16), np.zeros(0))
    if source is None or not hasattr(source, "root_position") or not hasattr(source, "skeleton"):
        return empty
    cached = source.__dict__.get("_database_root")
    if cached is not None and cached[0] is source.q and cached[1] is source.root_position:
        return cached[2]
    features, heights = root_features(source)
    arrays = empty if features is None else (features.astype(np.float16), heights)
    source.__dict__["_database_root"] = (source.q, source.root_position, arrays)
    return arrays


def check_root_rows(features, n):
    """:class:`~.methods.arrays.ArrayError` unless ``features`` has no rows or one per
    database row (``n``)."""
    if len(features) not in (0, n):
        raise ArrayError("root_motion", f"{len(features)} rows, the database has {n}")


def headings(root_rotations):
    """Heading (rad) of root rotations ``(n, 4)`` wxyz: the angle of the root's +Z axis about
    +Y, from +Z towards +X -> ``(n,)``; the angle ``heading_free`` removes."""
    q = np.asarray(root_rotations, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y))


def yaw(angles):
    """Rotations ``(..., 4)`` wxyz by ``angles (...)`` rad about +Y."""
    return quat.about_axis(np.array([0.0, 1.0, 0.0]), angles)


def with_heading(q, angles):
    """Root rotations ``q (n, 4)`` wxyz turned about +Y so that their heading is ``angles
    (n,)`` rad: ``yaw(angles - headings(q)) q``, written out (a few numpy calls, element by
    element)."""
    half = 0.5 * (angles - headings(q))
    c, s = np.cos(half), np.sin(half)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([c * w - s * y, c * x + s * z, c * y + s * w, c * z - s * x], axis=-1)


def to_heading_frame(vectors, angles):
    """Horizontal ``vectors (..., 2)`` (x, z) in the frame turned by ``angles (...)`` rad about
    +Y -> ``(..., 2)`` (side, forward)."""
    c, s = np.cos(angles), np.sin(angles)
    x, z = vectors[..., 0], vectors[..., 1]
    return np.stack([c * x - s * z, s * x + c * z], axis=-1)


def from_heading_frame(local, angles):
    """Inverse of :func:`to_heading_frame`: ``local (..., 2)`` (side, forward) -> world (x, z)."""
    c, s = np.cos(angles), np.sin(angles)
    side, forward = local[..., 0], local[..., 1]
    return np.stack([c * side + s * forward, -s * side + c * forward], axis=-1)


def take_leg_lengths(database):
    """``(T,)`` leg length (m) of each take's subject: its ``leg_length_m`` in the take
    metadata, else the database skeleton's."""
    default = leg_length(database.skeleton)
    takes = database.metadata.get("takes", [])
    lengths = []
    for i in range(database.n_takes):
        value = takes[i].get("leg_length_m") if i < len(takes) else None
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < 100
        lengths.append(float(value) if ok else default)
    return np.array(lengths)


def _take_points(legs, q, root, scale):
    """World positions ``(n, 4, 3)`` m of the contact points of a take (:attr:`.leg_ik.Legs.
    points`): its poses ``q (n, 4K)`` on the legs' skeleton scaled by ``scale``, the root at
    ``root (n, 3)``."""
    positions, _ = legs.kinematics(q)
    return root[:, None, :] + scale * positions[:, legs.points]


def root_features(database):
    """``(n, 8) float32`` the :data:`ROOT_COLUMNS` of every database frame, and ``(4,)
    float64`` the *foot heights*: the height each contact point (left foot, left toe, right
    foot, right toe joint) stands at above the ground, in leg lengths (per point the median over
    the takes of its floor above y = 0); ``(None, None)`` when the skeleton has no legs."""
    try:
        legs = Legs(database.skeleton, database.joint_names)
    except ValueError:
        return None, None
    q = np.asarray(database.q, dtype=np.float64)
    roots = np.asarray(database.root_position, dtype=np.float64)
    lengths = take_leg_lengths(database)
    slices = [database.take_slice(i) for i in range(database.n_takes)]
    positions = [_take_points(legs, q[s], roots[s], length / legs.length)
                 for s, length in zip(slices, lengths)]
    floors = np.array([joint_floors(p[..., 1]) for p in positions])  # (T, 4) m
    heights = np.median(floors / lengths[:, None], axis=0)
    out = np.zeros((len(q), len(ROOT_COLUMNS)), dtype=np.float32)
    root_column = _root_column(database)
    for s, take_points, take_floors, length in zip(slices, positions, floors, lengths):
        ground = float(np.median(take_floors - heights * length))
        rotations = (q[s, 4 * root_column:4 * root_column + 4] if root_column is not None
                     else quat.identity(s.stop - s.start))
        out[s] = _take_features(roots[s], rotations, take_points, take_floors, ground, length,
                                database.fps)
    return out, heights


def _root_column(database):
    root = database.skeleton.names[0]
    names = list(database.joint_names)
    return names.index(root) if root in names else None


def _take_features(roots, rotations, points, floors, ground, length, fps):
    """``(n, 8)`` features of one take (see :func:`root_features`)."""
    n = len(roots)
    angles = np.unwrap(headings(rotations))
    if n > 1:
        velocity = np.gradient(roots[:, [0, 2]], axis=0) * fps
        turning = np.gradient(angles) * fps
    else:
        velocity, turning = np.zeros((n, 2)), np.zeros(n)
    features = np.empty((n, len(ROOT_COLUMNS)))
    features[:, 0] = (roots[:, 1] - ground) / length
    features[:, 1:3] = to_heading_frame(velocity, angles) / length
    features[:, 3] = turning
    features[:, CONTACT_COLUMN:] = planted(points, fps, floors)
    return features
