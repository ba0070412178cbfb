"""The joint hierarchy of a motion, forward kinematics, and the default joint set of the model."""

import re

import numpy as np

from . import quat

#: The joints the model predicts by default on the CMU hierarchy (21 joints, 84 numbers).
#: Dropped: LHipJoint, RHipJoint, LeftShoulder, RightShoulder (all-zero channels in every CMU
#: take) and the fingers/thumbs LeftFingerBase, LeftHandIndex1, LThumb, RightFingerBase,
#: RightHandIndex1, RThumb.
CMU_DEFAULT_JOINTS = (
    "Hips",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
    "LeftArm", "LeftForeArm", "LeftHand",
    "RightArm", "RightForeArm", "RightHand",
)  # fmt: skip

#: Joint-name fragments (case-insensitive) that mark fingers, thumbs and end joints.
NON_BODY_PATTERN = re.compile(r"finger|thumb|index|middle|ring|pinky|handend|toe_end|end",
                              re.IGNORECASE)


class Skeleton:
    """A joint hierarchy with rest offsets.

    ``names``: J joint names; ``parents (J,) int``: parent index, -1 for the root (joint 0),
    every parent listed before its children; ``offsets (J, 3) float64 m``: each joint's rest
    position in its parent's frame (the root's is its rest position in the world);
    ``end_sites``: ``{joint index: (3,) m}`` offsets of BVH End Sites in that joint's frame.
    """

    def __init__(self, names, parents, offsets, end_sites=None):
        self.names = [str(name) for name in names]
        self.parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        self.offsets = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
        self.end_sites = {int(j): np.asarray(o, dtype=np.float64).reshape(3)
                          for j, o in (end_sites or {}).items()}
        self._validate()
        self._index = {name: j for j, name in enumerate(self.names)}

    def _validate(self):
        n = len(self.names)
        if n == 0:
            raise ValueError("a skeleton needs at least one joint")
        if len(set(self.names)) != n:
            raise ValueError("joint names must be unique")
        if self.parents.shape != (n,) or self.offsets.shape != (n, 3):
            raise ValueError(f"expected {n} parents and ({n}, 3) offsets, got "
                             f"{self.parents.shape} and {self.offsets.shape}")
        if self.parents[0] != -1 or np.any(self.parents[1:] < 0):
            raise ValueError("joint 0 must be the only root (parent -1)")
        if np.any(self.parents[1:] >= np.arange(1, n)):
            raise ValueError("every parent must be listed before its children")
        if not np.all(np.isfinite(self.offsets)):
            raise ValueError("offsets must be finite")
        if any(not 0 <= j < n for j in self.end_sites):
            raise ValueError("end site of a joint that does not exist")

    @property
    def n_joints(self):
        """Number of joints J."""
        return len(self.names)

    def index(self, name):
        """Index of the joint called ``name``; KeyError naming it if there is none."""
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no joint named {name!r} in the skeleton") from None

    def children(self, j):
        """Indices of the joints whose parent is ``j``, in order."""
        return [int(c) for c in np.flatnonzero(self.parents == j)]

    def subset_indices(self, names):
        """``(K,) int64`` indices of the joints ``names``, in the given order."""
        return np.array([self.index(name) for name in names], dtype=np.int64)

    def forward_kinematics(self, root_positions, rotations, translations=None):
        """World positions and orientations of every joint, vectorized over frames.

        ``root_positions (F, 3) m``: the root joint's world position (it replaces the root's
        offset); ``rotations (F, J, 4)`` local unit quaternions wxyz (each joint relative to its
        parent); ``translations``: optional ``{joint: (F, 3) m}`` local positions that replace
        the offsets of those joints (BVH position channels on non-root joints).
        Returns ``positions (F, J, 3) m`` and ``orientations (F, J, 4)`` world wxyz.
        """
        root_positions = np.asarray(root_positions, dtype=np.float64)
        rotations = np.asarray(rotations, dtype=np.float64)
        n_frames = rotations.shape[0]
        if rotations.shape[1:] != (self.n_joints, 4) or root_positions.shape != (n_frames, 3):
            raise ValueError(f"expected rotations (F, {self.n_joints}, 4) and root positions "
                             f"(F, 3), got {rotations.shape} and {root_positions.shape}")
        translations = translations or {}
        positions = np.empty((n_frames, self.n_joints, 3))
        orientations = np.empty((n_frames, self.n_joints, 4))
        positions[:, 0] = root_positions
        orientations[:, 0] = rotations[:, 0]
        for j in range(1, self.n_joints):
            p = self.parents[j]
            local = translations.get(j, self.offsets[j])
            positions[:, j] = positions[:, p] + quat.rotate(orientations[:, p], local)
            orientations[:, j] = quat.multiply(orientations[:, p], rotations[:, j])
        return positions, orientations

    def rest_points(self):
        """Rest-pose (identity rotations) world positions of the joints and end sites, ``(P, 3)`` m.

        Joints first (in order), then end sites (in joint order).
        """
        joints, _ = self.forward_kinematics(self.offsets[:1], quat.identity((1, self.n_joints)))
        ends = [joints[0, j] + offset for j, offset in sorted(self.end_sites.items())]
        return np.concatenate([joints[0], np.reshape(ends, (-1, 3))], axis=0)

    def height(self):
        """Rest-pose height in m: extent along Y (up) of the joints and end sites."""
        y = self.rest_points()[:, 1]
        return float(y.max() - y.min())

    def is_cmu(self):
        """True for the CMU hierarchy: root ``Hips`` with children ``LHipJoint``, ``RHipJoint``."""
        child_names = {self.names[c] for c in self.children(0)}
        return self.names[0] == "Hips" and {"LHipJoint", "RHipJoint"} <= child_names

    def __repr__(self):
        return f"Skeleton({self.n_joints} joints, root {self.names[0]!r})"


def default_joint_set(skeleton):
    """Names of the joints the model predicts by default, in skeleton order.

    CMU hierarchy (:meth:`Skeleton.is_cmu`): the 21 joints of :data:`CMU_DEFAULT_JOINTS`
    (every joint except LHipJoint, RHipJoint, LeftShoulder, RightShoulder, which carry no motion
    in CMU data, and the fingers/thumbs). Any other skeleton: every joint whose name (after a
    ``namespace:`` or ``a|b`` prefix) does not match :data:`NON_BODY_PATTERN` (finger, thumb,
    index, middle, ring, pinky, handend, toe_end, end; case-insensitive). Callers who want other
    joints pass their own list wherever a joint set is taken.
    """
    if skeleton.is_cmu():
        wanted = set(CMU_DEFAULT_JOINTS)
        return [name for name in skeleton.names if name in wanted]
    return [name for name in skeleton.names
            if not NON_BODY_PATTERN.search(re.split(r"[:|]", name)[-1])]
