"""Root motion: where the synthesized body goes, from the database frames the matchers matched.

The matchers (``match``, ``parts``, ``guided``) blend, every frame, the poses of database rows;
those rows also know how the captured root moved then (:mod:`.root_features`: its height above
the ground, its horizontal velocity and turning rate in its own heading frame, which foot and
toe joints were planted). :class:`RootSolver` turns those rows and the synthesized poses into a
root trajectory and planted feet on a driven skeleton:

1. **Inputs**: the rows' features blended with the blend's own weights: the velocity and the
   turning from the trunk's rows, the height and the contact labels from the limbs' (the legs'
   part of ``parts`` and ``guided``: their rows are the ones the shown legs come from);
   lengths (leg lengths in the database) become metres of the driven skeleton
   (:func:`~.leg_ik.leg_length`).
2. **Heading**: the turning integrated from 0 (facing +Z, the heading-free root of ``guided``);
   the root joint's heading in the pose is replaced by it.
3. **Contacts**, per foot, from its contact probability (the larger of its foot and toe
   labels): the foot is planted from :attr:`RootSettings.contact_on` on, with hysteresis
   (live), or over a centred window with short gaps and contacts dropped (offline,
   :func:`~.foot_contacts.offline_contacts`).
4. **Horizontal root**: while a foot is planted, the root moves so that the foot's pivot (its
   foot or toe joint, whichever label is higher) keeps its place (the mean over the planted
   feet); otherwise by the matched velocity. The track starts at the origin.
5. **Height**: while a foot is planted, the root stands so that the planted pivots are on their
   floors (y = 0 plus the joint's standing height, :attr:`RootSolver.floors`); in the air, the
   matched height plus the offset of the last contact, fading with a half-life of
   :attr:`RootSettings.airborne_half_life`.
6. **Feet**: a planted foot's pivot is locked where it landed (at its floor height), re-locked
   where it is when it rolls onto its other joint; two-bone leg IK (:meth:`.leg_ik.Legs.reach`)
   puts the ankle where the lock needs it, the foot keeping its orientation; a released foot's
   correction fades (:attr:`RootSettings.release_half_life`), and no foot joint goes below its
   floor.

Everything but the contact decision is the same live and offline: offline the velocity, turning
and height are first smoothed with a zero-phase Gaussian and the contacts decided over a centred
window. The solver works on blocks of frames and carries its state from block to block; every
computation is row by row or a running sum, so a take solved as one block gives bit for bit
what the frames give one at a time (:class:`RootMotionSynthesizer`'s ``step`` against ``run``).
The floor is y = 0 for the driven skeleton; in-place output keeps x = z = 0 (the feet then slide
back at the travel speed, as in a treadmill clip). Runtime numpy only.
"""

from dataclasses import dataclass

import numpy as np

from . import quat
from .foot_contacts import offline_contacts
from .leg_ik import Legs, leg_length
from .methods.tracks import MatchedFrames
from .root_features import CONTACT_COLUMN, RootData, from_heading_frame, with_heading


#: A foot whose ankle is this close to its target is left as it is (m): a single planted foot
#: is where the root put it, and no IK is needed.
IK_TOLERANCE_M = 1e-3


@dataclass(frozen=True)
class RootSettings:
    """The root solver's parameters (chosen on the validation takes, docs/root-motion.md).

    ``contact_on``/``contact_off``: the contact probability from which a foot is planted, under
    which it is released; ``airborne_half_life``
    (s): how fast the height offset of the last contact fades in the air; ``release_half_life``
    (s): how fast a released foot's IK correction fades; ``offline_window`` (s): the centred
    window of the offline contact decision; ``offline_smoothing`` (s): the standard deviation of
    the offline zero-phase smoothing of velocity, turning and height."""

    contact_on: float = 0.2
    contact_off: float = 0.15
    airborne_half_life: float = 0.2
    release_half_life: float = 0.08
    offline_window: float = 0.1
    offline_smoothing: float = 0.05


@dataclass
class RootTrack:
    """A take's motion with its root: ``poses (n, 4K) float64`` (the root's heading and the
    legs' IK applied), ``root_positions (n, 3) float64`` m (Y up, floor y = 0), ``contacts
    (n, 2) bool`` (left, right foot planted) and ``synthesized (n, 4K)``: the poses as the
    synthesizer gave them (None when not kept)."""

    poses: np.ndarray
    root_positions: np.ndarray
    contacts: np.ndarray
    synthesized: np.ndarray = None


@dataclass
class RootFrame:
    """One frame of a :class:`RootTrack`: ``pose (4K,)``, ``root_position (3,)`` m,
    ``contacts (2,) bool``."""

    pose: np.ndarray
    root_position: np.ndarray
    contacts: np.ndarray


@dataclass
class Inputs:
    """A block's blended inputs: ``velocity (n, 2)`` m/s (side, forward) in the heading frame,
    ``turning (n,)`` rad/s, ``height (n,)`` m, ``labels (n, 2, 2)`` contact labels (foot, toe)
    of each foot."""

    velocity: np.ndarray
    turning: np.ndarray
    height: np.ndarray
    labels: np.ndarray


class TrackState:
    """What the solver carries from a block of frames to the next (see :class:`RootSolver`):
    per foot (Python lists, left then right) whether it is planted, the joint it stands on
    (0: the foot joint, 1: the toe), its lock (x, y, z) m, its IK correction at its last
    planted frame and the frames since; the root's height offset at the last contact and the
    frames since."""

    def __init__(self, heading=0.0):
        self.frame = 0
        self.heading = float(heading)
        self.horizontal = np.zeros(2)
        self.rel = None  # (2, 2, 3) the last frame's contact points about the root
        self.planted = [False, False]
        self.pivot = [0, 0]
        self.locks = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        self.released = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        self.since_release = [0, 0]
        self.offset = 0.0
        self.since_contact = 0


class RootSolver:
    """Root motion of one track on a driven skeleton (see the module docstring).

    ``data``: the model's :class:`~.root_features.RootData`; ``skeleton``: the driven
    :class:`~.skeleton.Skeleton` (ValueError without two legs); ``joint_names``: the K joints
    of the poses; ``fps``: their rate (Hz); ``in_place``: keep x = z = 0; ``settings``: a
    :class:`RootSettings`. ``floors (2, 2)`` m: the standing height of each foot's foot and toe
    joints on this skeleton (the floor is y = 0).
    """

    def __init__(self, data, skeleton, joint_names, fps, in_place=False, settings=None):
        self.data = data
        self.settings = settings or RootSettings()
        self.legs = Legs(skeleton, joint_names)
        self.floors = np.asarray(data.foot_heights, dtype=np.float64).reshape(2, 2) * \
            self.legs.length
        self.fps = float(fps)
        names = list(joint_names)
        self.root_column = names.index(skeleton.names[0]) if skeleton.names[0] in names else None
        self.in_place = bool(in_place)
        self.airborne = 0.5 ** (1.0 / (self.settings.airborne_half_life * self.fps))
        self.release = 0.5 ** (1.0 / (self.settings.release_half_life * self.fps))
        self.reset()

    def reset(self, heading=0.0):
        """A new track: at the origin, facing ``heading`` rad from +Z towards +X (0: +Z, how a
        performer starting in the calibration's standing pose faces), every foot free."""
        self.state = TrackState(heading)

    # ------------------------------------------------------------------------ inputs
    def inputs(self, matched):
        """:class:`Inputs` of ``matched``: one :class:`MatchedFrames` per matcher part, the
        trunk first."""
        trunk, limbs = matched[0], matched[1:] or matched[:1]
        features = self.data.features
        length = self.legs.length

        def blend(part):
            values = features[part.rows].astype(np.float64)  # (n, m, 8)
            return (part.weights[..., None] * values).sum(axis=1)  # in slot order, row by row

        whole = blend(trunk)
        limb = sum(blend(part) for part in limbs) / len(limbs)
        return Inputs(whole[:, 1:3] * length, whole[:, 3], limb[:, 0] * length,
                      limb[:, CONTACT_COLUMN:CONTACT_COLUMN + 4].reshape(-1, 2, 2))

    def smoothed(self, inputs):
        """Offline: the velocity, turning and height smoothed by a zero-phase Gaussian of
        ``offline_smoothing`` s."""
        sigma = self.settings.offline_smoothing * self.fps
        return Inputs(zero_phase(inputs.velocity, sigma), zero_phase(inputs.turning, sigma),
                      zero_phase(inputs.height, sigma), inputs.labels)

    @staticmethod
    def probabilities(inputs):
        """``(n, 2)`` each foot's contact probability: the larger of its foot and toe labels."""
        return inputs.labels.max(axis=2)

    def causal_contacts(self, inputs):
        """``(n, 2) bool`` per frame, each foot planted or not, with hysteresis (the switch
        carried from block to block)."""
        p = self.probabilities(inputs)
        s = self.settings
        out = np.empty(p.shape, dtype=bool)
        planted = np.array(self.state.planted)
        for t in range(len(p)):
            planted = np.where(planted, p[t] >= s.contact_off, p[t] >= s.contact_on)
            out[t] = planted
        return out

    def offline_contacts(self, inputs):
        """``(n, 2) bool`` (see :meth:`causal_contacts`) decided over centred windows."""
        s = self.settings
        return offline_contacts(self.probabilities(inputs), self.fps, s.offline_window,
                                threshold=s.contact_on)

    # ------------------------------------------------------------------------ the solve
    def solve(self, poses, inputs, planted):
        """A block's root motion: ``poses (n, 4K)``, its :class:`Inputs` and ``planted (n, 2)``
        bool -> :class:`RootTrack` (continues the carried state)."""
        state, n, dt = self.state, len(poses), 1.0 / self.fps
        first = state.frame == 0
        heading = _running(state.heading, _from_second(inputs.turning * dt, first))
        poses = self.turned(np.array(poses, dtype=np.float64), heading)
        positions, rotations = self.legs.kinematics(poses)
        rel = positions[:, self.legs.points].reshape(n, 2, 2, 3)
        pivot = (inputs.labels[..., 1] > inputs.labels[..., 0]).astype(np.int64)
        frames, feet = np.arange(n)[:, None], np.arange(2)[None, :]
        here = rel[frames, feet, pivot]  # (n, 2, 3) each foot's pivot about the root
        before = np.concatenate([(rel if state.rel is None else state.rel[None])[:1], rel[:-1]])
        there = before[frames, feet, pivot]
        kept = planted & np.concatenate([[state.planted], planted[:-1]])  # now and before
        count = kept.sum(axis=1)
        locked = -((here - there)[..., [0, 2]] * kept[..., None]).sum(axis=1) / np.maximum(
            count, 1)[:, None]
        free = _from_second(from_heading_frame(inputs.velocity, heading) * dt, first)
        horizontal = _running(state.horizontal, np.where((count > 0)[:, None], locked, free))
        height = self._heights(inputs.height, here, pivot, planted)
        root = np.stack([horizontal[:, 0], height, horizontal[:, 1]], axis=1)
        targets, active = self._targets(root, rel, pivot, planted)
        self.legs.reach(poses, positions + root[:, None, :], rotations, targets, active)
        state.frame += n
        state.heading = float(heading[-1])
        state.horizontal = horizontal[-1].copy()
        state.rel = rel[-1].copy()
        if self.in_place:
            root[:, [0, 2]] = 0.0
        return RootTrack(poses, root, planted.copy())

    def _heights(self, matched, here, pivot, planted):
        """Root heights ``(n,)`` m: the planted pivots on their floors (their mean), else the
        matched height plus the fading offset of the last contact."""
        state = self.state
        floors = self.floors[np.arange(2)[None, :], pivot]  # (n, 2)
        count = planted.sum(axis=1)
        feet = (((floors - here[..., 1]) * planted).sum(axis=1) / np.maximum(count, 1)).tolist()
        out = []
        for standing, low, high in zip(count.tolist(), feet, matched.tolist()):
            if standing:
                state.offset, state.since_contact = low - high, 0
                out.append(low)
            else:
                state.since_contact += 1
                out.append(high + state.offset * self.airborne ** state.since_contact)
        return np.array(out)

    def _targets(self, root, rel, pivot, planted):
        """The ankles' IK targets ``(n, 2, 3)`` m and where IK acts ``(n, 2) bool``: planted
        feet on their locks, released feet's corrections fading, no foot or toe joint below its
        floor (the planted state carried, updated frame by frame)."""
        state = self.state
        floors = self.floors.tolist()
        targets, active = [], []
        # per frame and foot, in Python numbers (a handful of them: numpy would cost more)
        for origin, points, pivots, down in zip(root.tolist(), rel.tolist(), pivot.tolist(),
                                               planted.tolist()):
            for f in (0, 1):
                joints, p = points[f], pivots[f]  # the foot's joints about the root
                ankle = [o + j for o, j in zip(origin, joints[0])]
                if down[f]:
                    lock = self._lock(f, p, [o + j for o, j in zip(origin, joints[p])], joints)
                    target = [k - (j - a) for k, j, a in zip(lock, joints[p], joints[0])]
                    state.released[f] = [g - a for g, a in zip(target, ankle)]
                    state.since_release[f], acts = 0, True
                else:
                    state.since_release[f] += 1
                    fade = self.release ** state.since_release[f]
                    target = [a + r * fade for a, r in zip(ankle, state.released[f])]
                    acts = fade > 1e-3
                state.planted[f] = down[f]
                lowest = min(target[1] + joints[k][1] - joints[0][1] - floors[f][k]
                             for k in (0, 1))
                if lowest < 0.0:
                    target[1] -= lowest
                    acts = True
                targets.append(target)
                active.append(acts and sum((g - a) ** 2 for g, a in zip(target, ankle))
                              > IK_TOLERANCE_M ** 2)
        return np.array(targets).reshape(-1, 2, 3), np.array(active).reshape(-1, 2)

    def _lock(self, f, p, point, joints):
        """Foot ``f``'s lock ``[x, y, z]`` m on its joint ``p``: where that joint is
        (``point``) when the foot lands, where the held joint puts it when the foot rolls onto
        it (``joints``: the foot's joints about the root), else the one it has."""
        state = self.state
        if state.planted[f] and p == state.pivot[f]:
            return state.locks[f]
        if state.planted[f]:
            held = state.pivot[f]
            point = [k + j - h for k, j, h in zip(state.locks[f], joints[p], joints[held])]
        state.locks[f] = [point[0], float(self.floors[f, p]), point[2]]
        state.pivot[f] = p
        return state.locks[f]

    def turned(self, poses, heading):
        """``poses (n, 4K)`` (changed in place) with the root's heading replaced by ``heading
        (n,)`` rad."""
        if self.root_column is not None:
            columns = slice(4 * self.root_column, 4 * self.root_column + 4)
            poses[:, columns] = with_heading(poses[:, columns], heading)
        return poses


def _running(start, steps):
    """``start + steps[0]``, ``+ steps[1]``, ... along axis 0: the running sums a frame-by-frame
    loop adds up, in its order."""
    start = np.asarray(start, dtype=np.float64)
    return np.cumsum(np.concatenate([start[None], steps]), axis=0)[1:]


def _from_second(steps, first):
    """``steps (n, ...)`` with the first set to 0 when the block starts the track (the track
    starts where it is, the first frame moves nothing)."""
    if not first:
        return steps
    steps = steps.copy()
    steps[0] = 0.0
    return steps


def zero_phase(values, sigma):
    """``values (n, ...)`` smoothed along axis 0 by a Gaussian of ``sigma`` frames (edges
    repeated); unchanged for ``sigma <= 0`` or a single frame."""
    values = np.asarray(values, dtype=np.float64)
    if sigma <= 0 or len(values) < 2:
        return values
    radius = int(3 * sigma) + 1
    kernel = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    flat = values.reshape(len(values), -1)
    padded = np.pad(flat, ((radius, radius), (0, 0)), mode="edge")
    out = np.stack([np.convolve(padded[:, k], kernel, mode="valid")
                    for k in range(flat.shape[1])], axis=1)
    return out.reshape(values.shape)


# ---------------------------------------------------------------------------- the models
def root_data_of(package):
    """The :class:`~.root_features.RootData` of a model package, None for a method without
    matched database rows or a database without legs (the motion stays in place)."""
    rows = getattr(package.model, "root_motion", None)
    features = rows() if rows is not None else None
    if features is None or package.foot_heights is None:
        return None
    return RootData(features, package.foot_heights)


def standing_height(package, skeleton):
    """Where a model without root data keeps the root (m): the package's rest root height
    scaled to ``skeleton``'s legs."""
    return float(package.rest_root_position[1]) * leg_length(skeleton) / leg_length(
        package.skeleton)


class RootMotionSynthesizer:
    """Live synthesis with root motion: the model's synthesizer and a :class:`RootSolver`.

    ``package``: a :class:`~mocap_core.modelfile.ModelPackage`; ``skeleton``: the driven
    skeleton (None: the model's); ``in_place``: keep x = z = 0; ``settings``: the solver's
    :class:`RootSettings`; ``options``: the model synthesizer's keywords (``smoothing``, ...). :meth:`step` takes one sensor frame and gives a
    :class:`RootFrame`; :meth:`run` a whole block, bit for bit the ``step`` loop. A model
    without matched rows (``lle``, ``pca``, ``knn``, ``wknn``, ``mean``) stays in place: the
    root at its standing height, no foot planted.
    """

    def __init__(self, package, skeleton=None, in_place=False, settings=None, **options):
        self.package = package
        self.skeleton = package.skeleton if skeleton is None else skeleton
        self.synthesizer = package.model.synthesizer(**options)
        self.solver = make_solver(package, self.skeleton, in_place, settings)
        self._widths = [m.model.n_blend for m in self.matchers()]

    def matchers(self):
        """The synthesizer's matcher parts (trunk first), ``[]`` for a model without them."""
        return self.synthesizer.matchers() if self.solver is not None else []

    def reset(self, heading=0.0):
        """A new track from the origin, facing ``heading`` rad (0: +Z; see
        :meth:`RootSolver.reset`); the synthesizer forgets its past too."""
        self.synthesizer.reset()
        if self.solver is not None:
            self.solver.reset(heading)

    def step(self, c):
        """One sensor frame ``c (C,) float32`` g -> :class:`RootFrame`."""
        pose = self.synthesizer.step(c)[None]
        matched = [MatchedFrames.of_blends([m.last_blend], width)
                   for m, width in zip(self.matchers(), self._widths)]
        track = self._solve(pose, matched, causal=True)
        return RootFrame(track.poses[0], track.root_positions[0], track.contacts[0])

    def run(self, frames, causal=True):
        """Sensor frames ``(n, C)`` -> :class:`RootTrack`; ``causal`` (the default) gives bit
        for bit what :meth:`step` gives frame by frame, else the offline root solve (look-ahead
        contacts, zero-phase smoothing) over the same poses. Continues the current track."""
        matchers = self.matchers()
        for matcher in matchers:
            matcher.blend_log = []
        try:
            poses = self.synthesizer.run(frames)
            matched = [MatchedFrames.of_blends(m.blend_log, width)
                       for m, width in zip(matchers, self._widths)]
        finally:
            for matcher in matchers:
                matcher.blend_log = None
        return self._solve(poses, matched, causal)

    def _solve(self, poses, matched, causal):
        if self.solver is None:
            return in_place_track(self.package, poses, self.skeleton)
        return solve_inputs(self.solver, poses, matched, causal)


def solve_inputs(solver, poses, matched, causal):
    """The :class:`RootTrack` of ``poses (n, 4K)`` and ``matched`` (per part
    :class:`MatchedFrames`) by ``solver`` (continuing its track when ``causal``)."""
    inputs = solver.inputs(matched)
    if causal:
        track = solver.solve(poses, inputs, solver.causal_contacts(inputs))
    else:
        inputs = solver.smoothed(inputs)
        track = solver.solve(poses, inputs, solver.offline_contacts(inputs))
    track.synthesized = np.asarray(poses)
    return track


def in_place_track(package, poses, skeleton):
    """The :class:`RootTrack` of a model without root data: the root at the standing height
    of ``skeleton`` over the origin, no foot planted, the poses as they are."""
    root = np.zeros((len(poses), 3))
    root[:, 1] = standing_height(package, skeleton)
    poses = np.array(poses, dtype=np.float64)
    return RootTrack(poses, root, np.zeros((len(poses), 2), dtype=bool), poses)


def floors_of(package, skeleton):
    """``(4,)`` m the standing heights of ``skeleton``'s left foot, left toe, right foot and
    right toe joints above the floor (y = 0) for ``package``'s training data; None when
    unknown (a database without legs)."""
    if package.foot_heights is None:
        return None
    return np.asarray(package.foot_heights, dtype=np.float64) * leg_length(skeleton)


def solve_root_motion(package, poses, matched, skeleton=None, in_place=False, causal=False,
                      settings=None):
    """The root motion of a whole take -> :class:`RootTrack`.

    ``poses (n, 4K)``: the take's synthesized poses; ``matched``: one :class:`MatchedFrames`
    per matcher part of the model, the trunk first; ``skeleton``: the driven skeleton (None:
    the model's); ``causal``: the live answer (as :class:`RootMotionSynthesizer` frame by
    frame), else the offline one (it looks ahead). A model without root data stays in place.
    """
    skeleton = package.skeleton if skeleton is None else skeleton
    solver = make_solver(package, skeleton, in_place, settings)
    if solver is None:
        return in_place_track(package, poses, skeleton)
    return solve_inputs(solver, poses, matched, causal)


def make_solver(package, skeleton, in_place=False, settings=None):
    """The :class:`RootSolver` of ``package``'s model driving ``skeleton``, or None when the
    model has no root data or the skeleton no legs (the motion then stays in place)."""
    data = root_data_of(package)
    if data is None:
        return None
    try:
        return RootSolver(data, skeleton, package.joint_names, package.fps, in_place, settings)
    except ValueError:
        return None


def synthesize_take(package, frames, skeleton=None, in_place=False, causal=False, progress=None,
                    **options):
    """A whole take's motion with its root -> :class:`RootTrack`, from sensor ``frames (n, C)``
    g (the model's layout, mounts applied).

    ``causal=False``: the take's poses and blends by the offline solve
    (:func:`~mocap_core.solve.solve_take`, looking ahead; the causal synthesizer for a method
    without one), then the offline root solve. ``causal=True``, or synthesizer ``options``
    (its keywords, e.g. ``smoothing``): exactly what Live gives (:class:`RootMotionSynthesizer`
    frame by frame). ``progress``: a callable given the fraction done (0..1) a few times, the
    last 1.0.
    """
    from .solve import solve_take

    if causal or options:
        live = RootMotionSynthesizer(package, skeleton, in_place, **options)
        return live.run(frames, causal=True) if progress is None else \
            run_reporting(live, frames, progress)
    solution = solve_take(package, frames, progress=progress)
    return solve_root_motion(package, solution.poses, solution.matched or [], skeleton,
                             in_place, causal=False)


#: Frames of a causal take solved between two progress reports (:func:`run_reporting`).
PROGRESS_FRAMES = 1000


def run_reporting(live, frames, progress, chunk=PROGRESS_FRAMES):
    """``live.run(frames, causal=True)`` (a :class:`RootMotionSynthesizer`, bit for bit the
    same :class:`RootTrack`: the run continues its track chunk after chunk) telling
    ``progress(fraction)`` after every ``chunk`` frames."""
    parts = []
    for start in range(0, len(frames), chunk):
        parts.append(live.run(frames[start:start + chunk], causal=True))
        progress(min(start + chunk, len(frames)) / len(frames))
    if not parts:
        progress(1.0)
        return live.run(frames, causal=True)
    return RootTrack(*(np.concatenate([getattr(part, name) for part in parts])
                       for name in ("poses", "root_positions", "contacts", "synthesized")))
