"""Retargeting: the model's poses (and root positions) onto another skeleton, a rig.

A rig is given as plain arrays (:class:`RigRest`: its bones' rest orientations and heads in
armature space, their parents and current rotations, the object's world rotation), so the
math here needs no Blender; the add-on reads those arrays from an armature and writes the
results into its pose bones.

The model's joints live in the core's world (BVH, Y up, metres); Blender's world is Z up, so the
core's world is turned +90 degrees about X. A pose is transferred through world-space
orientation relative to each rig's rest pose, never by copying local quaternions: for a mapped
bone, ``world_delta = R_world_pose(joint) * R_world_rest(joint)^-1`` (in Blender's frame) is
applied to the target bone's rest world orientation, then turned into the bone's local pose
quaternion through its parent's posed orientation and its rest orientation. A rig with other
names, bone axes, rolls or rest pose therefore moves the same way. (Bones that do not inherit
their parent's rotation are treated as if they did.)

The root's position (the core's root positions: Y up, metres, the floor at y = 0, the take
starting at x = z = 0) maps onto the rig's root bone, scaled by the rig's leg length against
the model skeleton's (thigh plus shin), so a rig of another size takes steps of its own size;
the floor maps to the armature object's origin plane.

:func:`resample_keys` turns a take's per-sensor-frame results into keys on whole scene frames.
"""

import json
from dataclasses import dataclass

import numpy as np

from . import quat
from .errors import MocapError
from .leg_ik import leg_length
from .fileio import check_format, parse_json, read_text, write_text
from .sensing.bones import auto_map, resolve_bone

#: Y-up (core) to Z-up (Blender): +90 degrees about X, wxyz.
Y_UP_TO_Z_UP = np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])
#: The joints whose bones make a rig's leg length (thigh, shin) on each side, as the core's CMU
#: names.
LEG_JOINTS = (("LeftUpLeg", "LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg", "RightFoot"))
#: Bones shorter than this are left out of a rig's leg length, in its units.
MIN_LEG = 1e-6
#: How far short of a whole frame a take's end may fall and still key it, frames (a sensor
#: CSV's times are rounded to 1 us: 6e-5 frames at 60 fps).
FRAME_TOLERANCE = 1e-3


class BoneMapError(MocapError):
    """A bone map file that cannot be read or does not fit the rig: names the file and field."""


class BoneMap:
    """Which rig bone each model joint drives: ``mapping {joint name: bone name}``.

    Human-editable as JSON ``{"format": "mocap-bone-map", "version": 1, "bones": {...}}``.
    A bone is driven by one joint at most: a map with two joints on one bone is a
    :class:`BoneMapError` naming the bone and the joints (``source``: what to name first, e.g.
    the file).
    """

    FORMAT = "mocap-bone-map"
    VERSION = 1

    def __init__(self, mapping=None, source="bone map"):
        self.mapping = {str(j): str(b) for j, b in (mapping or {}).items() if b}
        joints_of = {}
        for joint, bone in self.mapping.items():
            joints_of.setdefault(bone, []).append(joint)
        shared = next((bone for bone, joints in joints_of.items() if len(joints) > 1), None)
        if shared is not None:
            raise BoneMapError(f"{source}: bone {shared!r} is driven by more than one joint "
                               f"({', '.join(joints_of[shared])}); map each bone once")

    @classmethod
    def auto_fill(cls, joint_names, bone_names):
        """Map each joint to the rig bone of the same body part and side, where one exists:
        the core's one bone-name resolver (:func:`~mocap_core.sensing.bones.auto_map`: exact
        names, then CMU, Mixamo, Rigify ``DEF-`` with its spine chain, Daz, and the Left/Right,
        .L/.R, _l/_r variants). Each bone is used at most once."""
        return cls(auto_map(joint_names, bone_names))

    @classmethod
    def identity(cls, joint_names):
        """Every joint onto the bone of its own name (the model's own armature)."""
        return cls({joint: joint for joint in joint_names})

    def restricted(self, joint_names, bone_names):
        """The part of this map whose joints and bones exist in ``joint_names`` / ``bone_names``."""
        joints, bones = set(joint_names), set(bone_names)
        return BoneMap({j: b for j, b in self.mapping.items() if j in joints and b in bones})

    def to_json(self):
        """The map as JSON text."""
        return json.dumps({"format": self.FORMAT, "version": self.VERSION,
                           "bones": self.mapping}, indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text, source="<text>"):
        """Read a map from JSON ``text``; :class:`BoneMapError` naming ``source`` and the field."""
        data = parse_json(text, source, BoneMapError)
        check_format(data, source, BoneMapError, "bone map", cls.FORMAT, cls.VERSION)
        bones = data.get("bones")
        if not isinstance(bones, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in bones.items()):
            raise BoneMapError(f"{source}: field 'bones' must map joint names to bone names")
        return cls(bones, source=source)

    def save(self, path):
        """Write the map as JSON to ``path`` (safely: see ``fileio.replacing``)."""
        write_text(path, self.to_json() + "\n")

    @classmethod
    def load(cls, path):
        """Read a map saved by :meth:`save`; :class:`BoneMapError` if unreadable."""
        return cls.from_json(read_text(path, BoneMapError, "bone map"), source=str(path))

    def __len__(self):
        return len(self.mapping)


class RigRest:
    """The rest pose of a rig (an armature object), as plain arrays.

    ``bone_names`` (B,) in pose-bone order; ``parents (B,) int`` (-1 for roots); ``rest (B,
    4)`` wxyz rest orientation of each bone in armature space; ``basis (B, 4)`` the current
    local pose rotation of each bone (kept for unmapped bones); ``object_rotation (4,)`` the
    object's world orientation; ``heads (B, 3)`` the bones' rest head positions in armature
    space and ``lengths (B,)`` their lengths, in the rig's units (zeros when not given: no
    root motion).
    """

    def __init__(self, bone_names, parents, rest, basis, object_rotation, heads=None,
                 lengths=None):
        self.bone_names = list(bone_names)
        count = len(self.bone_names)
        self.parents = np.asarray(parents, dtype=np.int64)
        self.rest = np.asarray(rest, dtype=np.float64).reshape(-1, 4)
        self.basis = np.asarray(basis, dtype=np.float64).reshape(-1, 4)
        self.object_rotation = np.asarray(object_rotation, dtype=np.float64).reshape(4)
        self.heads = np.zeros((count, 3)) if heads is None else \
            np.asarray(heads, dtype=np.float64).reshape(count, 3)
        self.lengths = np.zeros(count) if lengths is None else \
            np.asarray(lengths, dtype=np.float64).reshape(count)
        self._index = {name: i for i, name in enumerate(self.bone_names)}

    def index(self, name):
        """Index of bone ``name``; :class:`BoneMapError` naming it if the rig has none."""
        try:
            return self._index[name]
        except KeyError:
            raise BoneMapError(f"the rig has no bone named {name!r}") from None


def rig_leg_length(rig, bone_map):
    """The rig's leg length, in its units, measured as the model's is
    (:func:`~mocap_core.leg_ik.leg_length`: the mean over its legs of thigh plus shin): per
    side of :data:`LEG_JOINTS`, from the rest head of the bone ``bone_map`` puts the model's
    thigh joint on to its shin's and on to its foot's; with the foot not mapped, the thigh's and
    the shin's bone lengths. 0 if no side has its thigh and shin mapped."""
    lengths = [length for side in LEG_JOINTS
               if (length := _rig_side_length(rig, bone_map, side)) is not None]
    return float(np.mean(lengths)) if lengths else 0.0


def _rig_side_length(rig, bone_map, joints):
    """One leg's length of :func:`rig_leg_length` (its ``joints``: thigh, shin, foot), or None
    if its thigh or shin is not mapped."""
    heads = []
    for name in joints:
        joint = resolve_bone(list(bone_map.mapping), name)
        bone = None if joint is None else bone_map.mapping[list(bone_map.mapping)[joint]]
        heads.append(rig.index(bone) if bone in rig.bone_names else None)
    thigh, shin, foot = heads
    if thigh is None or shin is None:
        return None
    if foot is None:
        return float(rig.lengths[thigh] + rig.lengths[shin])
    return float(np.linalg.norm(rig.heads[shin] - rig.heads[thigh])
                 + np.linalg.norm(rig.heads[foot] - rig.heads[shin]))


class Retargeter:
    """Model joint rotations -> the rig's local pose-bone quaternions, via world orientation;
    model root positions -> the rig's root bone locations.

    ``skeleton``: the model's :class:`~mocap_core.skeleton.Skeleton` (BVH rest: every joint's
    rest world orientation is the identity); ``joint_names``: the K joints of the pose vectors;
    ``bone_map``: joint -> bone (any skeleton joint, predicted or not); ``rig``: a
    :class:`RigRest`. ``bone_names`` are the mapped bones, in the order of the output's second
    axis; ``root_bone`` the bone the skeleton's root joint drives (None if it drives none: no
    root motion) and ``scale`` the rig's leg length over the skeleton's (1 when either is
    unknown).
    """

    def __init__(self, skeleton, joint_names, bone_map, rig):
        mapping = bone_map.restricted(skeleton.names, rig.bone_names).mapping
        if not mapping:
            raise BoneMapError("the bone map maps no joint of the model to a bone of the rig")
        self.joint_indices = skeleton.subset_indices(joint_names)
        bones = sorted((rig.index(b), skeleton.index(j)) for j, b in mapping.items())
        self.bone_indices = np.array([b for b, _ in bones], dtype=np.int64)
        self.bone_names = [rig.bone_names[b] for b in self.bone_indices]
        self.source_indices = np.array([j for _, j in bones], dtype=np.int64)
        self._prepare_chain(skeleton)
        self._constants(rig)
        self._root_constants(skeleton, bone_map, rig, mapping)

    def _constants(self, rig):
        """The constant factors of each mapped bone's local rotation ``L``.

        With ``C`` the Y-up to Z-up turn, ``O`` the object's world rotation, ``B`` the bone's
        rest orientation (armature space) and ``W`` the joint's source world orientation, the
        posed armature-space orientation is ``P = (O^-1 C) W (C^-1 O B)`` (``_left``, ``_right``);
        the parent's is ``P_anchor G`` with ``P_anchor`` the nearest mapped ancestor's ``P``
        (identity if none) and ``G`` the product of ``rel * basis`` of the unmapped bones in
        between (``_anchors``, ``_chains``); then ``L = rel^-1 (P_anchor G)^-1 P`` with ``rel``
        the bone's rest relative to its parent's (``_rel_inverse``).
        """
        self._left = quat.multiply(quat.conjugate(rig.object_rotation), Y_UP_TO_Z_UP)
        self._right = quat.multiply(quat.multiply(quat.conjugate(Y_UP_TO_Z_UP),
                                                  rig.object_rotation), rig.rest[self.bone_indices])
        parent_rest = np.array([rig.rest[p] if p >= 0 else quat.identity()
                                for p in rig.parents])
        rel = quat.multiply(quat.conjugate(parent_rest), rig.rest)  # rest relative to parent
        self._rel_inverse = quat.conjugate(rel[self.bone_indices])
        position = {int(b): m for m, b in enumerate(self.bone_indices)}
        anchors, chains = [], []
        for b in self.bone_indices:
            chain, p = quat.identity(), int(rig.parents[b])
            while p >= 0 and p not in position:
                chain = quat.multiply(quat.multiply(rel[p], rig.basis[p]), chain)
                p = int(rig.parents[p])
            anchors.append(position.get(p, len(self.bone_indices)))
            chains.append(chain)
        self._anchors = np.array(anchors, dtype=np.int64)
        self._chains = np.array(chains)

    def _root_constants(self, skeleton, bone_map, rig, mapping):
        """The root bone, the scale and what turns a root position into its location: the
        position ``r`` (core frame, m) goes to armature space as ``p = s O^-1 C r`` and the
        bone's location (its rest frame, from its rest head ``h``) is ``B^-1 (p - h)`` (its
        parents taken at rest)."""
        root_joint = skeleton.names[int(np.flatnonzero(np.asarray(skeleton.parents) < 0)[0])]
        self.root_bone = mapping.get(root_joint)
        model_leg, rig_leg = leg_length(skeleton), rig_leg_length(rig, bone_map)
        self.scale = rig_leg / model_leg if model_leg > MIN_LEG and rig_leg > MIN_LEG else 1.0
        if self.root_bone is None:
            return
        bone = rig.index(self.root_bone)
        self._to_armature = quat.multiply(quat.conjugate(rig.object_rotation), Y_UP_TO_Z_UP)
        self._root_head = rig.heads[bone]
        self._root_rest_inverse = quat.conjugate(rig.rest[bone])

    def _prepare_chain(self, skeleton):
        """The mapped joints and their ancestors, in levels of equal depth (for a fast chain).

        Sets ``_chain_joints (N,)`` skeleton indices (parents first), ``_chain_levels`` a list of
        ``(children, parents)`` index arrays into them, one per depth below the root, and
        ``_chain_sources (M,)`` the positions of the mapped joints among them.
        """
        needed = set()
        for j in self.source_indices:
            while j >= 0 and j not in needed:
                needed.add(int(j))
                j = skeleton.parents[j]
        joints = sorted(needed)
        position = {j: i for i, j in enumerate(joints)}
        depth = {}
        for j in joints:
            parent = skeleton.parents[j]
            depth[j] = 0 if parent < 0 else depth[parent] + 1
        self._chain_joints = np.array(joints, dtype=np.int64)
        self._chain_levels = []
        for level in range(1, max(depth.values()) + 1):
            kids = [j for j in joints if depth[j] == level]
            self._chain_levels.append((np.array([position[j] for j in kids]),
                                       np.array([position[skeleton.parents[j]] for j in kids])))
        self._chain_sources = np.array([position[j] for j in self.source_indices])
        self._local_slot = np.full(skeleton.n_joints, -1, dtype=np.int64)
        self._local_slot[self.joint_indices] = np.arange(len(self.joint_indices))

    def world_orientations(self, q):
        """Source world orientations (core frame) of the mapped joints: ``(F, M, 4)``.

        ``q (F, 4K)`` or ``(4K,)`` pose vectors of ``joint_names``; other joints at rest. The
        same orientations as ``Skeleton.forward_kinematics``, chained only through the mapped
        joints' ancestors, one vectorized product per depth (a frame in about 0.1 ms).
        """
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(self.joint_indices), 4)
        slots = self._local_slot[self._chain_joints]
        world = quat.identity((q.shape[0], len(self._chain_joints)))
        given = slots >= 0
        world[:, given] = q[:, slots[given]]
        for kids, parents in self._chain_levels:
            world[:, kids] = quat.multiply(world[:, parents], world[:, kids])
        return world[:, self._chain_sources]

    def local_rotations(self, q):
        """Local pose quaternions of the mapped bones for pose vectors ``q``: ``(F, M, 4)`` wxyz.

        ``q (F, 4K)`` or ``(4K,)``. The mapped bones' armature-space orientations equal the
        source's world deltas applied to their rest orientations (Blender's Z-up frame).
        """
        posed = quat.multiply(quat.multiply(self._left, self.world_orientations(q)), self._right)
        anchors = np.concatenate([posed, quat.identity((posed.shape[0], 1))], axis=1)
        parent_posed = quat.multiply(anchors[:, self._anchors], self._chains)
        return quat.multiply(self._rel_inverse,
                             quat.multiply(quat.conjugate(parent_posed), posed))

    def root_locations(self, root_positions):
        """Locations ``(F, 3)`` of :attr:`root_bone` (its pose ``location``) for the model's
        root positions ``(F, 3)`` or ``(3,)`` (core frame, m, the floor at y = 0); None when
        the root joint drives no bone."""
        if self.root_bone is None:
            return None
        positions = np.asarray(root_positions, dtype=np.float64).reshape(-1, 3)
        armature = self.scale * quat.rotate(self._to_armature, positions)
        return quat.rotate(self._root_rest_inverse, armature - self._root_head)


def core_to_blender(points):
    """Core (Y-up) points or vectors ``(..., 3)`` in Blender's Z-up frame: ``(x, -z, y)``."""
    points = np.asarray(points, dtype=np.float64)
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1)


def _bone_tails(skeleton, heads):
    """Tail of each joint's bone ``(J, 3)`` m (core frame): toward its farthest child, else its
    end site, else along its parent's direction; never shorter than 1 cm."""
    tails = np.empty_like(heads)
    for j in range(skeleton.n_joints):
        children = skeleton.children(j)
        offsets = [skeleton.offsets[c] for c in children]
        if j in skeleton.end_sites:
            offsets.append(skeleton.end_sites[j])
        direction = max(offsets, key=np.linalg.norm) if offsets else np.zeros(3)
        if np.linalg.norm(direction) < 1e-2:
            parent = skeleton.parents[j]
            along = skeleton.offsets[j] if parent >= 0 else np.array([0.0, 1.0, 0.0])
            norm = np.linalg.norm(along)
            direction = along / norm * 0.05 if norm > 1e-9 else np.array([0.0, 0.05, 0.0])
        tails[j] = heads[j] + direction
    return tails


def armature_bones(skeleton, rest_root_position=None):
    """The bones of an armature built on ``skeleton``: ``(heads, tails)``, each ``(J, 3)`` m in
    Blender's Z-up frame, one bone per joint (in joint order).

    Heads at the rest joint positions (the root at ``rest_root_position (3,)`` m, core frame,
    if given, else its offset), tails toward each joint's farthest child (see
    :func:`_bone_tails`)."""
    root = skeleton.offsets[0] if rest_root_position is None else rest_root_position
    positions, _ = skeleton.forward_kinematics(np.asarray(root, dtype=np.float64)[None],
                                               quat.identity((1, skeleton.n_joints)))
    heads = positions[0]
    return core_to_blender(heads), core_to_blender(_bone_tails(skeleton, heads))


@dataclass
class Keys:
    """A take's keys on whole scene frames: ``frames (N,) int64``, ``rotations (N, B, 4)``
    wxyz (each bone continuous from frame to frame) and ``locations (N, 3)`` of the root bone
    or None."""

    frames: np.ndarray
    rotations: np.ndarray
    locations: np.ndarray = None

    def __len__(self):
        return len(self.frames)


def resample_keys(times, rotations, fps, start_frame, locations=None):
    """Keys on whole scene frames for a take sampled at ``times (F,)`` s (increasing).

    Time ``t`` falls on scene frame ``start_frame + (t - t_0) * fps`` (``fps``: the scene's
    rate, Hz; ``start_frame`` a whole frame). Every whole frame from ``start_frame`` to the last
    one the take covers (within :data:`FRAME_TOLERANCE`) gets a key: ``rotations (F, B, 4)``
    interpolated by slerp between the two samples around it (made continuous first), ``locations
    (F, 3)`` linearly. A frame that falls on a sample takes that sample as it is. Returns
    :class:`Keys`."""
    times = np.asarray(times, dtype=np.float64)
    if len(times) == 0:
        raise ValueError("nothing to key: the take has no frames")
    if np.any(np.diff(times) <= 0.0):
        raise ValueError("the take's times must increase")
    rotations = quat.make_continuous(np.asarray(rotations, dtype=np.float64))
    start = int(round(start_frame))
    span = (times[-1] - times[0]) * float(fps)
    frames = start + np.arange(int(np.floor(span + FRAME_TOLERANCE)) + 1, dtype=np.int64)
    at = times[0] + (frames - start) / float(fps)
    after = np.clip(np.searchsorted(times, at, side="right"), 1, max(len(times) - 1, 1))
    before = after - 1
    if len(times) == 1:
        return Keys(frames, rotations[:1], None if locations is None
                    else np.asarray(locations, dtype=np.float64)[:1])
    gap = times[after] - times[before]
    u = np.clip((at - times[before]) / gap, 0.0, 1.0)
    weights = np.repeat(u[:, None], rotations.shape[1], axis=1)
    keyed = quat.make_continuous(quat.slerp(rotations[before], rotations[after], weights))
    moved = None
    if locations is not None:
        locations = np.asarray(locations, dtype=np.float64)
        moved = locations[before] + u[:, None] * (locations[after] - locations[before])
    return Keys(frames, keyed, moved)
