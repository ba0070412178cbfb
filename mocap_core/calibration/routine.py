"""The calibration routine: its still poses, their timing, the guided steps, the routine as a take
and the direction of gravity in each pose's bone frames.

The routine (:data:`ROUTINE`, about 17 s, done alone, each pose held about 3 s, no exact timing):

1. **stand, arms down** (palms to the thighs): arms and legs vertical;
2. **T-pose** (arms out to the sides, palms down): arms horizontal, sideways;
3. **arms forward** (arms straight out in front, palms down): arms horizontal, forward. With 1
   and 2 every arm segment has pointed along three orthogonal directions: the fit is well
   conditioned, and a left arm's three directions are the mirror image of a right arm's, which
   no rotation maps onto them, so arm sensors on the wrong side show;
4. **sit, left leg forward, right knee up**: sit on the floor, the left leg stretched straight
   forward, the right knee up with the foot flat, hands on the floor beside the hips. The
   legs' second direction (horizontal; the right thigh 45 deg up, the right shin 45 deg down);
   the bent right knee makes the two legs differ, so leg sensors on the wrong side show too.

Between poses the take moves along minimum-jerk paths (Flash and Hogan 1985), the natural
profile of point-to-point human movement; sitting down goes through a crouch.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .. import quat
from ..motion import Motion
from ..sensing.bones import resolve_bone

UP = np.array([0.0, 1.0, 0.0])

#: Where each routine bone points in the T-pose the routine's poses are given from (world, Y up,
#: facing +Z, +X the body's left), and the side of it that faces ``T_POSE_SIDES``: arms sideways
#: with the back of the hand and the outer upper arm up (palms down), legs down, front forward.
T_POSE_DIRECTIONS = {
    "LeftArm": (1.0, 0.0, 0.0), "LeftForeArm": (1.0, 0.0, 0.0),
    "RightArm": (-1.0, 0.0, 0.0), "RightForeArm": (-1.0, 0.0, 0.0),
    "LeftUpLeg": (0.0, -1.0, 0.0), "LeftLeg": (0.0, -1.0, 0.0),
    "RightUpLeg": (0.0, -1.0, 0.0), "RightLeg": (0.0, -1.0, 0.0),
}  # fmt: skip
T_POSE_SIDES = {bone: (0.0, 1.0, 0.0) if "Arm" in bone else (0.0, 0.0, 1.0)
                for bone in T_POSE_DIRECTIONS}

_S = math.sqrt(0.5)
#: Limb targets of the poses, ``{bone: (where it points, where its T-pose side faces)}``, world.
_ARMS_DOWN = {"LeftArm": ((0, -1, 0), (1, 0, 0)), "LeftForeArm": ((0, -1, 0), (1, 0, 0)),
              "RightArm": ((0, -1, 0), (-1, 0, 0)), "RightForeArm": ((0, -1, 0), (-1, 0, 0))}
_ARMS_FORWARD = {"LeftArm": ((0, 0, 1), (1, 0, 0)), "LeftForeArm": ((0, 0, 1), (1, 0, 0)),
                 "RightArm": ((0, 0, 1), (-1, 0, 0)), "RightForeArm": ((0, 0, 1), (-1, 0, 0))}
_CROUCH_LEGS = {bone: direction for side in ("Left", "Right") for bone, direction in (
    (f"{side}UpLeg", ((0, -0.5, 0.866), (0, 0.866, 0.5))),
    (f"{side}Leg", ((0, -0.866, -0.5), (0, -0.5, 0.866))))}
_SIT_LEGS = {"LeftUpLeg": ((0, 0, 1), (0, 1, 0)), "LeftLeg": ((0, 0, 1), (0, 1, 0)),
             "RightUpLeg": ((0, _S, _S), (0, _S, -_S)), "RightLeg": ((0, -_S, _S), (0, _S, _S))}


@dataclass(frozen=True)
class Pose:
    """One keyframe of the routine. ``name`` and ``instruction`` (what the user is told);
    ``hold_s``: seconds held still (0: an in-between keyframe, not a calibration pose);
    ``transition_s``: seconds moving into it from the previous keyframe; ``hips_height``: the
    root's height as a fraction of its standing height; ``limbs``: ``{bone: (direction (3,),
    side (3,))}``, world directions where each limb segment points and where its T-pose side
    (:data:`T_POSE_SIDES`) faces (segments not named keep the T-pose; the trunk stays upright).
    """

    name: str
    instruction: str
    hold_s: float
    transition_s: float
    hips_height: float = 1.0
    limbs: dict = field(default_factory=dict)

    @property
    def still(self):
        """True for a calibration pose (held still), False for an in-between keyframe."""
        return self.hold_s > 0


ROUTINE = (
    Pose("stand, arms down", "stand straight, arms hanging at your sides, palms to the thighs",
         3.0, 0.0, 1.0, _ARMS_DOWN),
    Pose("T-pose", "raise both arms straight out to the sides, palms down", 3.0, 1.2, 1.0, {}),
    Pose("arms forward", "swing both arms straight out in front of you, palms facing each other",
         3.0, 1.2, 1.0, _ARMS_FORWARD),
    Pose("crouch", "", 0.0, 1.5, 0.6, {**_ARMS_FORWARD, **_CROUCH_LEGS}),
    Pose("sit, left leg forward, right knee up",
         "sit on the floor: left leg straight forward, right knee up with the foot flat, hands "
         "on the floor beside your hips", 3.0, 1.5, 0.12, {**_ARMS_DOWN, **_SIT_LEGS}),
)

#: Body sway while holding a pose: (amplitude deg, frequency Hz) about the world X and Z axes.
SWAY = ((0.4, 0.23), (0.3, 0.31))

#: A guided calibration (the add-on's countdown) gives the user this long (s) to get into the
#: first pose before its hold, and records this long (s) after the last hold.
LEAD_IN_S = 3.0
TAIL_S = 1.0


def calibration_poses(routine=ROUTINE):
    """The routine's calibration poses (held still), in order -> ``list[Pose]``."""
    return [pose for pose in routine if pose.still]


def routine_duration(routine=ROUTINE):
    """Length of the routine in s."""
    return float(sum(pose.transition_s + pose.hold_s for pose in routine))


def guided_routine(lead_in_s=LEAD_IN_S, routine=ROUTINE):
    """What a guided calibration asks of the user: ``routine`` with its first pose held
    ``lead_in_s`` s longer (the countdown before it is spent standing in it). A simulated
    calibration plays this take, so its poses come when the countdown names them."""
    return (replace(routine[0], hold_s=routine[0].hold_s + lead_in_s),) + tuple(routine[1:])


@dataclass(frozen=True)
class Step:
    """One step of a guided calibration: ``kind`` is ``"ready"`` (get into the first pose),
    ``"move"`` (into ``pose``), ``"hold"`` (hold ``pose`` still) or ``"done"`` (the recording's
    last second); ``number``: the pose's place among the calibration poses (1-based);
    ``start_s`` and ``duration_s`` from the start of the guided run, s."""

    kind: str
    pose: Pose
    number: int
    start_s: float
    duration_s: float

    @property
    def stop_s(self):
        """End of the step, s."""
        return self.start_s + self.duration_s


def guided_steps(lead_in_s=LEAD_IN_S, routine=ROUTINE, tail_s=TAIL_S):
    """The steps of a guided calibration in time order -> ``list[Step]``: ``"ready"`` for
    ``lead_in_s``, then per calibration pose of ``routine`` a ``"move"`` (the transitions since
    the previous pose, in-between keyframes included; none before the first) and a ``"hold"``,
    then ``"done"`` for ``tail_s``. The times are those of :func:`guided_routine`'s take, whose
    first hold covers "ready" and the first "hold"."""
    poses = calibration_poses(routine)
    steps, now, moving = [Step("ready", poses[0], 1, 0.0, lead_in_s)], lead_in_s, 0.0
    for pose in routine:
        moving += pose.transition_s
        if not pose.still:
            continue
        number = poses.index(pose) + 1
        if moving > 0:
            steps.append(Step("move", pose, number, now, moving))
        steps.append(Step("hold", pose, number, now + moving, pose.hold_s))
        now, moving = now + moving + pose.hold_s, 0.0
    return steps + [Step("done", poses[-1], len(poses), now, tail_s)]


def step_at(steps, seconds):
    """The step of :func:`guided_steps` under way ``seconds`` s into the run (the last one after
    the end)."""
    return next((step for step in steps if seconds < step.stop_s), steps[-1])


def _frame(direction, side):
    """``(3, 3)`` orthonormal columns: ``direction``, ``side`` (made orthogonal), their cross."""
    x = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    y = np.asarray(side, dtype=np.float64) - np.dot(side, x) * x
    y /= np.linalg.norm(y)
    return np.stack([x, y, np.cross(x, y)], axis=1)


def _limb_rotation(bone, target):
    """wxyz world rotation taking ``bone`` from the T-pose to ``target`` (direction, side)."""
    start = _frame(T_POSE_DIRECTIONS[bone], T_POSE_SIDES[bone])
    return quat.from_matrix(_frame(*target) @ start.T)


def _shortest_arc(a, b):
    """wxyz of the smallest rotation taking direction ``a (3,)`` to ``b (3,)``."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    if np.dot(a, b) < -1.0 + 1e-9:  # opposite: half a turn about any perpendicular axis
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return np.concatenate([[0.0], axis / np.linalg.norm(axis)])
    return quat.normalize(np.concatenate([[1.0 + np.dot(a, b)], np.cross(a, b)]))


def _routine_limbs(skeleton):
    """``{joint: (bone, alignment (4,))}`` for the routine's bones found in ``skeleton``
    (aliases allowed): the smallest rotation from the bone's rest direction (toward its first
    child) to its T-pose direction."""
    limbs = {}
    for bone, direction in T_POSE_DIRECTIONS.items():
        joint = resolve_bone(skeleton.names, bone)
        children = [] if joint is None else skeleton.children(joint)
        if children and np.linalg.norm(skeleton.offsets[children[0]]) > 0:
            limbs[joint] = (bone, _shortest_arc(skeleton.offsets[children[0]], direction))
    return limbs


def pose_rotations(skeleton, pose):
    """Local joint rotations ``(J, 4)`` wxyz of ``pose`` on ``skeleton``: the root and trunk
    upright (identity), each routine limb segment at its pose direction relative to gravity."""
    limbs = _routine_limbs(skeleton)
    world = quat.identity(skeleton.n_joints)
    local = quat.identity(skeleton.n_joints)
    for j in range(1, skeleton.n_joints):
        parent = skeleton.parents[j]
        world[j] = world[parent]
        if j in limbs:
            bone, alignment = limbs[j]
            target = pose.limbs.get(bone)
            turn = quat.identity() if target is None else _limb_rotation(bone, target)
            world[j] = quat.multiply(turn, alignment)
            local[j] = quat.multiply(quat.conjugate(world[parent]), world[j])
    return local


def _standing_root(skeleton):
    """The root's standing position (3,) m: its rest offset raised so the lowest rest point
    (the feet) is on the floor, y = 0."""
    floor = skeleton.rest_points()[:, 1].min()
    return skeleton.offsets[0] - np.array([0.0, floor, 0.0])


def _minimum_jerk(u):
    """The minimum-jerk profile ``10 u^3 - 15 u^4 + 6 u^5`` of ``u`` in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _sway(times):
    """``(F, 4)`` wxyz: the slow body sway of a person standing or sitting still."""
    (ax, fx), (az, fz) = SWAY
    vectors = np.stack([ax * np.sin(2 * np.pi * fx * times), np.zeros_like(times),
                        az * np.sin(2 * np.pi * fz * times + 1.0) - az * math.sin(1.0)], axis=1)
    return np.stack([quat.from_rotation_vector(v) for v in vectors])


def routine_motion(skeleton, fps=60.0, routine=ROUTINE, name="calibration"):
    """The routine as a take on ``skeleton`` -> :class:`~.motion.Motion` at ``fps``.

    Each keyframe's pose (:func:`pose_rotations`, root at ``hips_height`` of its standing
    height, feet on the floor) is held ``hold_s`` and reached from the previous one in
    ``transition_s`` along a minimum-jerk path (slerp of every joint, root moved likewise); a
    slow sway (:data:`SWAY`, under half a degree) keeps the body from being perfectly still.
    """
    keys = np.stack([pose_rotations(skeleton, pose) for pose in routine])
    standing = _standing_root(skeleton)
    heights = np.array([pose.hips_height for pose in routine])
    starts = np.cumsum([0.0] + [pose.transition_s + pose.hold_s for pose in routine[:-1]])
    times = np.arange(int(round(routine_duration(routine) * fps)) + 1) / fps
    segment = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(routine) - 1)
    previous = np.maximum(segment - 1, 0)
    transition = np.array([pose.transition_s for pose in routine])[segment]
    u = np.where(transition > 0, (times - starts[segment]) / np.maximum(transition, 1e-9), 1.0)
    s = _minimum_jerk(u)
    rotations = quat.slerp(keys[previous], keys[segment], s[:, None])
    rotations[:, 0] = quat.multiply(_sway(times), rotations[:, 0])
    height = heights[previous] + s * (heights[segment] - heights[previous])
    root = np.tile(standing, (len(times), 1))
    root[:, 1] = standing[1] * height
    return Motion(skeleton, root, rotations, fps, name=name)


def pose_gravity(skeleton, layout, routine=ROUTINE):
    """``(P, S, 3)``: the up direction (what a still sensor reads, up to its mounting) in the
    bone frame of each sensor of ``layout`` in each calibration pose of ``routine``, unit
    vectors, from the forward kinematics of the poses on ``skeleton``."""
    poses = calibration_poses(routine)
    rotations = np.stack([pose_rotations(skeleton, pose) for pose in poses])
    _, orientations = skeleton.forward_kinematics(np.zeros((len(poses), 3)), rotations)
    bones = orientations[:, layout.resolve(skeleton)]
    return quat.rotate(quat.conjugate(bones), UP)


def pose_times(routine=ROUTINE):
    """``(P,)`` s: the middle of each calibration pose's hold in the routine take."""
    times, now = [], 0.0
    for pose in routine:
        now += pose.transition_s
        if pose.still:
            times.append(now + 0.5 * pose.hold_s)
        now += pose.hold_s
    return np.array(times)


def default_skeleton():
    """The embedded CMU skeleton: the first embedded take's (``data.default_takes()``)."""
    from ..bvh import read_bvh
    from ..data import default_takes

    return read_bvh(default_takes()[0]).skeleton
