"""The legs of a skeleton, their forward kinematics from pose vectors, and two-bone leg IK.

:class:`Legs` finds, on any skeleton, each leg's thigh (``upleg``), shin (``leg``), foot and
toe joints by name (:func:`~mocap_core.sensing.bones.bone_key`: CMU ``LeftUpLeg``,
``LeftLeg``, ``LeftFoot``, ``LeftToeBase``; Mixamo, Rigify, Daz spellings alike), and computes
from pose vectors ``(n, 4K)`` the positions and orientations of the joints on the two chains
from the root to the toes (:meth:`Legs.kinematics`: rotation matrices, one level of the
hierarchy at a time for both legs and every frame at once, so a live frame costs a few dozen
numpy calls). :func:`leg_length` is the length root motion is measured in: thigh plus shin, m.

:meth:`Legs.reach` is the two-bone IK (Holden's analytic form, "Simple Two Joint IK": the
knee's angle from the law of cosines, then the thigh turned onto the target): it moves ankles
onto targets by turning the thighs and knees, each foot keeping its world orientation (a
planted toe stays put), and writes the new local rotations into the pose vectors. Every
computation is row by row, so a frame gets the same numbers alone or among thousands.
"""

from dataclasses import dataclass

import numpy as np

from . import quat
from .sensing.bones import bone_key

#: Sides of the legs, in the order every per-foot array uses: left, then right.
SIDES = ("L", "R")
#: The body parts of a leg's joints (``bone_key`` parts), hip to toe.
LEG_PARTS = ("upleg", "leg", "foot", "toebase")
#: Targets closer than this to the edge of a leg's reach are clamped (m).
REACH_MARGIN_M = 1e-4


@dataclass(frozen=True)
class Leg:
    """One leg: skeleton joint indices of its ``upleg`` (hip joint), ``knee`` (``leg`` part),
    ``foot`` (ankle) and ``toe`` (-1: none), and ``chain``, the joints from the root down to the
    last of them, in order."""

    side: str
    upleg: int
    knee: int
    foot: int
    toe: int
    chain: tuple


def find_leg(skeleton, side):
    """The :class:`Leg` of ``side`` (``"L"`` or ``"R"``), or None when the skeleton lacks its
    thigh, shin or foot, or they are not one chain."""
    joints = {}
    for j, name in enumerate(skeleton.names):
        key = bone_key(name)
        if key.side == side and key.part in LEG_PARTS and key.part not in joints:
            joints[key.part] = j
    if not all(part in joints for part in LEG_PARTS[:3]):
        return None
    toe = joints.get("toebase", -1)
    if toe >= 0 and skeleton.parents[toe] != joints["foot"]:
        toe = -1
    chain = [toe if toe >= 0 else joints["foot"]]
    while chain[-1] != 0:
        chain.append(int(skeleton.parents[chain[-1]]))
    chain.reverse()
    if not (skeleton.parents[joints["foot"]] == joints["leg"]
            and skeleton.parents[joints["leg"]] == joints["upleg"]):
        return None
    return Leg(side, joints["upleg"], joints["leg"], joints["foot"], toe, tuple(chain))


def leg_length(skeleton):
    """Thigh plus shin length (m) of ``skeleton``: the mean over its legs of the rest offsets
    of the knee and the ankle; half the rest height when it has no leg."""
    legs = [leg for leg in (find_leg(skeleton, side) for side in SIDES) if leg is not None]
    if not legs:
        return max(skeleton.height() / 2.0, 1e-3)
    return float(np.mean([np.linalg.norm(skeleton.offsets[leg.knee])
                          + np.linalg.norm(skeleton.offsets[leg.foot]) for leg in legs]))


class Legs:
    """Both legs of ``skeleton`` driven by pose vectors of ``joint_names`` (see the module
    docstring); ValueError when the skeleton lacks a leg (thigh, shin and foot of a side).

    ``joints (J,)``: the skeleton joints on the two chains (root first, skeleton order), the rows
    of :meth:`kinematics`' arrays; ``points``: the rows of the contact points, left foot, left
    toe, right foot, right toe (a leg without a toe: its foot twice); ``length``: leg length, m.
    """

    def __init__(self, skeleton, joint_names):
        legs = [find_leg(skeleton, side) for side in SIDES]
        if any(leg is None for leg in legs):
            raise ValueError("the skeleton has no two legs (thigh, shin and foot joints of "
                             "each side) to stand on")
        self.skeleton, self.legs = skeleton, legs
        self.joints = sorted({j for leg in legs for j in leg.chain})
        row = {j: r for r, j in enumerate(self.joints)}
        names = list(joint_names)
        self.columns = np.array([names.index(skeleton.names[j]) if skeleton.names[j] in names
                                 else -1 for j in self.joints])
        self.parents = np.array([row.get(int(skeleton.parents[j]), -1) for j in self.joints])
        self.offsets = skeleton.offsets[self.joints]
        depth = np.zeros(len(self.joints), dtype=np.int64)
        for r in range(1, len(self.joints)):
            depth[r] = depth[self.parents[r]] + 1
        self.levels = [np.flatnonzero(depth == d) for d in range(1, int(depth.max()) + 1)]
        self.rows = np.array([[row[leg.upleg], row[leg.knee], row[leg.foot]] for leg in legs])
        self.points = np.array([row[j] for leg in legs
                                for j in (leg.foot, leg.toe if leg.toe >= 0 else leg.foot)])
        self.length = leg_length(skeleton)
        #: Whether IK can turn each leg (its thigh, knee and foot are pose joints).
        self.movable = (self.columns[self.rows] >= 0).all(axis=1)

    def local_rotations(self, poses):
        """``(n, J, 4)`` the local rotations of the chain joints in ``poses (n, 4K)`` (identity
        for the skeleton joints that are not pose joints)."""
        poses = np.asarray(poses, dtype=np.float64)
        local = np.zeros((len(poses), len(self.joints), 4))
        local[..., 0] = 1.0
        present = np.flatnonzero(self.columns >= 0)
        columns = 4 * self.columns[present, None] + np.arange(4)
        local[:, present] = poses[:, columns]
        return local

    def kinematics(self, poses):
        """Positions ``(n, J, 3)`` m and world rotation matrices ``(n, J, 3, 3)`` of the chain
        joints for ``poses (n, 4K)``, the root at the origin."""
        rotations = matrices(self.local_rotations(poses))
        positions = np.zeros(rotations.shape[:2] + (3,))
        for rows in self.levels:
            parents = self.parents[rows]
            positions[:, rows] = positions[:, parents] + turn(rotations[:, parents],
                                                              self.offsets[rows])
            rotations[:, rows] = compose(rotations[:, parents], rotations[:, rows])
        return positions, rotations

    def reach(self, poses, positions, rotations, targets, active):
        """Two-bone IK: for each frame and leg where ``active (n, 2) bool``, turn the thigh and
        knee so that the ankle reaches ``targets (n, 2, 3)`` m (clamped to the leg's reach), the
        foot keeping its world orientation. ``poses (n, 4K)`` get the new local rotations, and
        ``positions``/``rotations`` (of :meth:`kinematics`, in the targets' world) the new
        thigh, knee, foot and toe positions and orientations (in place). A leg whose thigh, knee
        or foot is not a pose joint is left as it is."""
        frames, legs = np.nonzero(np.asarray(active) & self.movable[None, :])
        if not len(frames):
            return
        chain = self.rows[legs]  # (m, 3) the rows of the thigh, knee and foot
        corners = np.concatenate([positions[frames[:, None], chain], targets[frames, legs][:, None]],
                                 axis=1)  # (m, 4, 3): hip, knee, ankle, target
        sides = corners[:, [1, 2, 2, 3]] - corners[:, [0, 1, 0, 0]]  # thigh, shin, hip-ankle, -target
        lengths = _norms(sides)
        thigh, shin = lengths[:, 0], lengths[:, 1]
        lengths[:, 3] = np.clip(lengths[:, 3], REACH_MARGIN_M, thigh + shin - REACH_MARGIN_M)
        # the hip's and the knee's angles, now and with the ankle at the reach (law of cosines:
        # the thigh, the side beside it and the side across)
        beside, across = lengths[:, [2, 1, 3, 1]], lengths[:, [1, 2, 1, 3]]
        angles = np.arccos(np.clip((thigh[:, None] ** 2 + beside ** 2 - across ** 2)
                                   / np.maximum(2.0 * thigh[:, None] * beside, 1e-12), -1.0, 1.0))
        turns = angles[:, 2:] - angles[:, :2]  # the hip's bend, the knee's
        world = rotations[frames[:, None], np.concatenate([self.parents[chain[:, :1]], chain],
                                                          axis=1)]  # (m, 4, 3, 3)
        forward = world[:, 1, :, 2]  # a straight leg bends about the thigh's +Z
        axis = _unit(_cross(sides[:, 2], sides[:, 0]), _unit(_cross(sides[:, 2], forward)))
        bend = axis_angle_matrices(axis[:, None, :], turns)
        bend[:, 1] = compose(bend[:, 0], bend[:, 1])  # the knee's: the hip's bend, then its own
        bent = turn(bend, sides[:, :2]).sum(axis=1)  # the ankle about the hip once bent
        swing_axis = _unit(_cross(bent, sides[:, 3]), axis)
        swing = _angle(bent, sides[:, 3])
        # the new local rotations, each the old one turned in its parent's frame: the thigh by
        # the swing and the bend, the knee by its own bend, the foot back by all three
        spin = turn(np.swapaxes(world[:, [0, 0, 1, 2, 2]], -1, -2),
                    np.stack([swing_axis, axis, axis, axis, swing_axis], axis=1))
        amounts = np.stack([swing, turns[:, 0], turns[:, 1], -turns.sum(axis=1), -swing], axis=1)
        steps = _about(spin, amounts)  # (m, 5, 4)
        columns = (4 * self.columns[chain][..., None] + np.arange(4)).reshape(len(frames), 12)
        old = poses[frames[:, None], columns].reshape(-1, 3, 4)
        inner = _multiply(steps[:, [1, 4]], old[:, [0, 2]])  # thigh, foot
        new = _multiply(steps[:, [0, 2, 3]], np.stack([inner[:, 0], old[:, 1], inner[:, 1]],
                                                      axis=1))
        poses[frames[:, None], columns] = new.reshape(-1, 12)
        worlds = compose(compose(axis_angle_matrices(swing_axis, swing)[:, None], bend),
                         world[:, 1:3])  # the thigh's and knee's new orientations
        moved = turn(worlds, self.offsets[chain[:, 1:]])  # the new thigh and shin
        knee = corners[:, 0] + moved[:, 0]
        ankle = knee + moved[:, 1]
        toes = self.points[2 * legs + 1]
        with_toe = toes != chain[:, 2]
        positions[frames[with_toe], toes[with_toe]] += (ankle - corners[:, 2])[with_toe]
        positions[frames[:, None], chain[:, 1:]] = np.stack([knee, ankle], axis=1)
        rotations[frames[:, None], chain[:, :2]] = worlds


def matrices(q):
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``q (..., 4)`` wxyz (``v' = m
    v``)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1.0 - 2.0 * (yy + zz)
    m[..., 0, 1] = 2.0 * (xy - wz)
    m[..., 0, 2] = 2.0 * (xz + wy)
    m[..., 1, 0] = 2.0 * (xy + wz)
    m[..., 1, 1] = 1.0 - 2.0 * (xx + zz)
    m[..., 1, 2] = 2.0 * (yz - wx)
    m[..., 2, 0] = 2.0 * (xz - wy)
    m[..., 2, 1] = 2.0 * (yz + wx)
    m[..., 2, 2] = 1.0 - 2.0 * (xx + yy)
    return m


def turn(m, v):
    """``m (..., 3, 3) @ v (..., 3)`` -> ``(..., 3)`` (matrix by matrix: a row gets the same
    numbers alone or in a batch)."""
    return np.matmul(m, np.asarray(v)[..., None])[..., 0]


def compose(a, b):
    """``a (..., 3, 3) @ b (..., 3, 3)`` (matrix by matrix, see :func:`turn`)."""
    return np.matmul(a, b)


#: The cross-product matrix of ``u``: ``u``'s entries (``_SKEW_TAKE``, 3: a zero) by signs.
_SKEW_TAKE = np.array([[3, 2, 1], [2, 3, 0], [1, 0, 3]])
_SKEW_SIGNS = np.array([[0.0, -1.0, 1.0], [1.0, 0.0, -1.0], [-1.0, 1.0, 0.0]])
#: The left-multiplication matrix of a quaternion ``a`` (``a b = L(a) b``): its entries by signs.
_HAMILTON_TAKE = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_HAMILTON_SIGNS = np.array([[1.0, -1.0, -1.0, -1.0], [1.0, 1.0, -1.0, 1.0],
                            [1.0, 1.0, 1.0, -1.0], [1.0, -1.0, 1.0, 1.0]])


def axis_angle_matrices(axis, angle):
    """Rotation matrices ``(..., 3, 3)`` by ``angle (...)`` rad about unit ``axis (..., 3)``
    (Rodrigues: ``I + sin K + (1 - cos) K K``, ``K`` the axis's cross-product matrix)."""
    axis = np.asarray(axis, dtype=np.float64)
    padded = np.concatenate([axis, np.zeros(axis.shape[:-1] + (1,))], axis=-1)
    k = padded[..., _SKEW_TAKE] * _SKEW_SIGNS
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * np.matmul(k, k)


def _transposed(m):
    return np.swapaxes(m, -1, -2)


def _cross(u, v):
    """Cross products of ``u, v (..., 3)`` (numpy's ``cross`` costs more per call)."""
    return u[..., [1, 2, 0]] * v[..., [2, 0, 1]] - u[..., [2, 0, 1]] * v[..., [1, 2, 0]]


def _about(axis, angle):
    """Unit quaternions ``(..., 4)`` of the rotations by ``angle (...)`` rad about the unit
    ``axis (..., 3)``."""
    half = 0.5 * angle
    out = np.empty(axis.shape[:-1] + (4,))
    out[..., 0] = np.cos(half)
    out[..., 1:] = np.sin(half)[..., None] * axis
    return out


def _multiply(a, b):
    """Hamilton products ``a b`` of quaternions ``(..., 4)``, as ``L(a) b`` (quaternion by
    quaternion: a row gets the same numbers alone or in a batch)."""
    return np.matmul(a[..., _HAMILTON_TAKE] * _HAMILTON_SIGNS, b[..., None])[..., 0]


def _norms(v):
    return np.sqrt(np.sum(v * v, axis=-1))


def _unit(v, fallback=(1.0, 0.0, 0.0)):
    """``v (..., 3)`` normalized; rows too short to have a direction take ``fallback``."""
    norms = _norms(v)[..., None]
    return np.where(norms > 1e-9, v / np.maximum(norms, 1e-12), fallback)


def _angle(u, v):
    """Angle (rad) between the rows of ``u`` and ``v (m, 3)``."""
    cos = np.sum(u * v, axis=-1) / np.maximum(_norms(u) * _norms(v), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))
