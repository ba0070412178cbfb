"""The armature side of retargeting: a rig read into the core's arrays, pose writes in one
bulk call, a handle that survives undo, and the model's own skeleton built as an armature.

The math (bone maps, world-orientation retargeting, root locations) is the core's
(``mocap_core.retarget``); this module only reads and writes Blender data.
"""

import bpy
import numpy as np

from ..mocap_core import BoneMapError, LiveEnded, Retargeter, RigRest, armature_bones


def rig_rest(obj):
    """The :class:`~mocap_core.retarget.RigRest` of the armature object ``obj``: its bones'
    rest orientations and heads (armature space), parents, current rotations, lengths and the
    object's world rotation. Updates the view layer first so the world matrix is current."""
    bpy.context.view_layer.update()
    bones = obj.pose.bones
    names = [pb.name for pb in bones]
    index = {name: i for i, name in enumerate(names)}
    parents = [index[pb.parent.name] if pb.parent else -1 for pb in bones]
    rest = [tuple(pb.bone.matrix_local.to_quaternion()) for pb in bones]
    basis = [tuple(pb.matrix_basis.to_quaternion()) for pb in bones]
    heads = [tuple(pb.bone.head_local) for pb in bones]
    lengths = [pb.bone.length for pb in bones]
    world = tuple(obj.matrix_world.to_3x3().normalized().to_quaternion())
    return RigRest(names, parents, rest, basis, world, heads, lengths)


def retargeter_for(obj, package, bone_map):
    """A :class:`~mocap_core.retarget.Retargeter` from ``package``'s model skeleton onto the
    armature ``obj``."""
    return Retargeter(package.skeleton, package.joint_names, bone_map, rig_rest(obj))


class PoseWriter:
    """Writes local quaternions of some pose bones of an armature in one bulk call, and the
    root bone's location.

    ``obj``: the armature (read once for the bone order; each :meth:`write` is given the object
    anew, since undo replaces it); ``bone_names``: the bones written (their rotation mode
    becomes QUATERNION); ``root_bone``: the bone whose location is written (None: none). Other
    bones keep their current rotation. Each :meth:`write` reads all quaternions, replaces the
    written rows, sets them back with ``pose.bones.foreach_set`` and tags the object for the
    depsgraph (``foreach_set`` alone leaves ``pose_bone.matrix`` stale).
    """

    def __init__(self, obj, bone_names, root_bone=None):
        bones = obj.pose.bones
        index = {pb.name: i for i, pb in enumerate(bones)}
        self.indices = np.array([index[name] for name in bone_names], dtype=np.int64)
        self.root_bone = root_bone
        for name in bone_names:
            bones[name].rotation_mode = 'QUATERNION'
        self._buffer = np.empty((len(bones), 4), dtype=np.float32)

    def write(self, obj, rotations, location=None):
        """Set the bones' ``rotation_quaternion`` of ``obj`` to ``rotations (M, 4)`` wxyz and,
        given ``location (3,)``, the root bone's ``location``."""
        bones = obj.pose.bones
        if len(bones) * 4 != self._buffer.size:
            raise BoneMapError(f"the armature {obj.name!r} changed its bones")
        bones.foreach_get("rotation_quaternion", self._buffer.reshape(-1))
        self._buffer[self.indices] = rotations
        bones.foreach_set("rotation_quaternion", self._buffer.reshape(-1))
        if location is not None and self.root_bone is not None:
            bones[self.root_bone].location = location
        obj.update_tag()


class RigHandle:
    """A reference to an armature object that survives undo, redo and renames.

    Holds the object's ``session_uid`` (Blender keeps it across undo steps and renames) and its
    last known name; :meth:`resolve` finds the current object, never a stale Python reference.
    """

    def __init__(self, obj):
        self.uid = obj.session_uid
        self.name = obj.name

    def resolve(self):
        """The armature object now, or None if it was deleted or left every scene."""
        obj = bpy.data.objects.get(self.name)
        if obj is None or obj.session_uid != self.uid:
            obj = next((o for o in bpy.data.objects if o.session_uid == self.uid), None)
        if obj is None or obj.type != 'ARMATURE' or not obj.users_scene:
            return None
        self.name = obj.name
        return obj

    def require(self):
        """:meth:`resolve`, or :class:`~mocap_core.live.session.LiveEnded` naming the armature
        if it is gone."""
        obj = self.resolve()
        if obj is None:
            raise LiveEnded(f"the armature {self.name!r} was deleted")
        return obj


def rig_setup(package, bone_map, move_root=True):
    """A ``rig_setup`` for a :class:`~mocap_core.live.session.LiveSession`: ``obj ->
    (retargeter, writer)`` from ``package``'s skeleton onto the armature. ``bone_map``: a
    BoneMap, or a callable returning the current one (read again at every setup);
    ``move_root``: whether the writer moves the root bone."""

    def setup(obj):
        current = bone_map() if callable(bone_map) else bone_map
        retargeter = retargeter_for(obj, package, current)
        root = retargeter.root_bone if move_root else None
        return retargeter, PoseWriter(obj, retargeter.bone_names, root)

    return setup


def build_armature(skeleton, name, collection, rest_root_position=None, location=(0, 0, 0)):
    """A new armature object ``name`` in ``collection`` at ``location`` with one bone per
    skeleton joint, named after it (:func:`~mocap_core.retarget.armature_bones`: heads at the
    rest joint positions, Blender's Z-up frame, metres). Leaves object mode; returns the
    object."""
    heads, tails = armature_bones(skeleton, rest_root_position)
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    collection.objects.link(obj)
    view_layer = bpy.context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    edit_bones = []
    for j, joint in enumerate(skeleton.names):
        edit_bone = data.edit_bones.new(joint)
        edit_bone.head, edit_bone.tail = heads[j], tails[j]
        if skeleton.parents[j] >= 0:
            edit_bone.parent = edit_bones[skeleton.parents[j]]
        edit_bones.append(edit_bone)
    bpy.ops.object.mode_set(mode='OBJECT')
    if previous is not None:
        view_layer.objects.active = previous
    return obj
