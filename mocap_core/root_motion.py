"""Root motion: where the synthesized body goes, from the database frames the matchers matched.

Prototype; see docs/root-motion.md for the description.
"""

from dataclasses import dataclass

import numpy as np

from . import quat
from .foot_contacts import offline_contacts
from .leg_ik import Legs
from .root_features import CONTACT_COLUMN, from_heading_frame, headings, yaw


@dataclass
class RootSettings:
    """The root solver's parameters (chosen on the validation takes)."""

    contact_on: float = 0.2          # a foot is held (IK lock) from this probability on
    contact_off: float = 0.2
    step_on: float = 0.5             # ... and carries the root from this one on
    step_off: float = 0.5
    height_from: str = "contacts"    # the feet that set the root height: contacts or steps
    airborne_half_life: float = 0.1  # s: the offset from the matched height fades
    release_half_life: float = 0.08  # s: a released foot's IK correction fades
    velocity_part: int = -1          # which part's rows give the velocity (-1: the last)
    contact_part: int = -1
    height_part: int = 0
    turning_part: int = 0
    contact_mode: str = "max"        # per foot: max or mean of its foot and toe labels
    offline_window: float = 0.1      # s: centred window of the offline contact decision
    offline_smoothing: float = 0.05  # s: zero-phase smoothing of velocity and turning
    lock_feet: bool = True
    free_share: float = 0.0          # share of the matched velocity in a planted frame's step


@dataclass
class RootTrack:
    """A take's root motion: ``poses (n, 4K)``, ``root_positions (n, 3) m``, ``contacts (n, 2)
    bool``."""

    poses: np.ndarray
    root_positions: np.ndarray
    contacts: np.ndarray


@dataclass
class Inputs:
    """Blended per-frame inputs of a block: ``velocity (n, 2)`` m/s (side, forward) in the
    heading frame, ``turning (n,)`` rad/s, ``height (n,)`` m, ``labels (n, 2, 2)`` contact
    labels (foot, toe) per foot."""

    velocity: np.ndarray
    turning: np.ndarray
    height: np.ndarray
    labels: np.ndarray


class TrackState:
    """What the solver carries from one block of frames to the next."""

    def __init__(self):
        self.frame = 0
        self.heading = 0.0
        self.horizontal = np.zeros(2)
        self.rel = None            # (2, 2, 3) last frame's contact points about the root
        self.planted = np.zeros(2, dtype=bool)
        self.pivot = np.zeros(2, dtype=np.int64)
        self.locks = np.zeros((2, 3))
        self.released = np.zeros((2, 3))   # IK correction at the last planted frame
        self.since_release = np.zeros(2, dtype=np.int64)
        self.offset = 0.0          # root height offset at the last planted frame
        self.since_contact = 0
        self.switch = np.zeros((2, 2), dtype=bool)  # (held, stepping) per foot
        self.stepping = np.zeros(2, dtype=bool)


class RootSolver:
    """Root motion of one synthesized track (see the module docstring)."""

    def __init__(self, features, point_heights, skeleton, joint_names, fps, root_column,
                 in_place=False, settings=None):
        self.features = features
        self.settings = settings or RootSettings()
        self.legs = Legs(skeleton, joint_names)
        self.length = self.legs.length
        self.floors = np.asarray(point_heights, dtype=np.float64).reshape(2, 2) * self.length
        self.fps = float(fps)
        self.root_column = root_column
        self.in_place = bool(in_place)
        s = self.settings
        self.airborne = 0.5 ** (1.0 / (s.airborne_half_life * self.fps))
        self.release = 0.5 ** (1.0 / (s.release_half_life * self.fps))
        self.reset()

    def reset(self):
        self.state = TrackState()

    # ------------------------------------------------------------------ stages
    def inputs(self, matched):
        """:class:`Inputs` of ``matched`` [(rows (n, m), weights (n, m))] per part."""
        s = self.settings

        def blend(part, columns):
            rows, weights = matched[part]
            values = self.features[rows][..., columns].astype(np.float64)
            return np.einsum("nm,nm...->n...", weights, values)

        n = len(matched[0][0])
        labels = blend(s.contact_part, slice(CONTACT_COLUMN, CONTACT_COLUMN + 4))
        return Inputs(blend(s.velocity_part, slice(1, 3)) * self.length,
                      blend(s.turning_part, 3), blend(s.height_part, 0) * self.length,
                      labels.reshape(n, 2, 2))

    def smoothed(self, inputs):
        """Offline: velocity, turning and height smoothed with a zero-phase Gaussian."""
        sigma = self.settings.offline_smoothing * self.fps
        return Inputs(_zero_phase(inputs.velocity, sigma),
                      _zero_phase(inputs.turning[:, None], sigma)[:, 0],
                      _zero_phase(inputs.height[:, None], sigma)[:, 0], inputs.labels)

    def probabilities(self, inputs):
        labels = inputs.labels
        return labels.max(axis=2) if self.settings.contact_mode == "max" else labels.mean(axis=2)

    def causal_contacts(self, inputs):
        """Hysteresis over the block's contact probabilities -> ``(n, 2, 2)`` bool, per foot
        held (IK lock) and stepping (carrying the root) (carries the switch state)."""
        p = self.probabilities(inputs)[:, :, None]
        s = self.settings
        on = np.array([s.contact_on, s.step_on])
        off = np.array([s.contact_off, s.step_off])
        out = np.empty(p.shape[:2] + (2,), dtype=bool)
        state = self.state.switch
        for t in range(len(p)):
            state = np.where(state, p[t] >= off, p[t] >= on)
            out[t] = state
        self.state.switch = state
        return out

    def offline_contacts(self, inputs):
        """Offline contact decisions ``(n, 2, 2)`` (see :meth:`causal_contacts`): a centred
        window."""
        p = self.probabilities(inputs)
        s = self.settings
        return np.stack([offline_contacts(p, self.fps, s.offline_window, threshold=threshold)
                         for threshold in (s.contact_on, s.step_on)], axis=2)

    def solve(self, poses, inputs, decisions):
        """The block's root motion: ``poses (n, 4K)``, its :class:`Inputs`, ``decisions (n, 2,
        2)`` bool (held, stepping) -> :class:`RootTrack` (continues the carried state)."""
        state, n, dt = self.state, len(poses), 1.0 / self.fps
        contacts, stepping = decisions[..., 0], decisions[..., 1]
        steps = inputs.turning * dt
        if state.frame == 0:
            steps = steps.copy()
            steps[0] = 0.0
        heading = state.heading + np.cumsum(steps)
        poses = self.turned(np.array(poses, dtype=np.float64), heading)
        positions, rotations = self.legs.kinematics(poses)
        rel = positions[:, self.legs.points].reshape(n, 2, 2, 3)
        pivot = (inputs.labels[..., 1] > inputs.labels[..., 0]).astype(np.int64)  # (n, 2)
        prev_rel = np.concatenate([(rel[:1] if state.rel is None else state.rel[None]), rel[:-1]])
        kept = stepping & np.concatenate([state.stepping[None], stepping[:-1]])
        feet = np.arange(2)
        frames = np.arange(n)[:, None]
        here = rel[frames, feet, pivot]                 # (n, 2, 3)
        there = prev_rel[frames, feet, pivot]
        moved = -(here - there)[..., [0, 2]]            # (n, 2, 2) root step keeping the pivot
        count = kept.sum(axis=1)
        free = from_heading_frame(inputs.velocity, heading) * dt
        if state.frame == 0:
            free = free.copy()
            free[0] = 0.0
        locked_step = np.where(count[:, None] > 0, (moved * kept[..., None]).sum(axis=1)
                               / np.maximum(count, 1)[:, None], 0.0)
        share = self.settings.free_share
        step = np.where((count > 0)[:, None], (1.0 - share) * locked_step + share * free, free)
        horizontal = state.horizontal + np.cumsum(step, axis=0)
        height = self._heights(inputs.height, here, pivot,
                               contacts if self.settings.height_from == "contacts" else stepping)
        root = np.concatenate([horizontal[:, :1], height[:, None], horizontal[:, 1:]], axis=1)
        targets, active = self._targets(root, rel, pivot, contacts)
        world = positions + root[:, None, :]
        if self.settings.lock_feet:
            self.legs.reach(poses, world, rotations, targets, active)
        state.frame += n
        state.heading = float(heading[-1])
        state.horizontal = horizontal[-1].copy()
        state.rel = rel[-1].copy()
        state.stepping = stepping[-1].copy()
        out = root.copy()
        if self.in_place:
            out[:, [0, 2]] = 0.0
        return RootTrack(poses, out, contacts.copy())

    def _heights(self, matched, here, pivot, contacts):
        """Root heights (n,) m: planted feet on their floors, else the matched height plus the
        offset of the last contact, fading."""
        state = self.state
        floors = self.floors[np.arange(2), pivot]            # (n, 2)
        from_feet = floors - here[..., 1]                    # (n, 2)
        count = contacts.sum(axis=1)
        feet = (from_feet * contacts).sum(axis=1) / np.maximum(count, 1)
        out = np.empty(len(matched))
        for t in range(len(matched)):  # scalars: the offset and the frames since a contact
            if count[t]:
                state.offset = float(feet[t] - matched[t])
                state.since_contact = 0
                out[t] = feet[t]
            else:
                state.since_contact += 1
                out[t] = matched[t] + state.offset * self.airborne ** state.since_contact
        return out

    def _targets(self, root, rel, pivot, contacts):
        """Ankle targets ``(n, 2, 3)`` and where IK acts ``(n, 2)``: planted feet on their
        locks, released feet's corrections fading, no foot point below its floor."""
        state, n = self.state, len(root)
        targets = root[:, None, :] + rel[:, :, 0]
        active = np.zeros((n, 2), dtype=bool)
        for t in range(n):
            for f in range(2):
                p = pivot[t, f]
                ankle = targets[t, f].copy()
                if contacts[t, f]:
                    if not state.planted[f]:  # lands where it is
                        point = root[t] + rel[t, f, p]
                        state.locks[f] = [point[0], self.floors[f, p], point[2]]
                    elif p != state.pivot[f]:  # rolls onto its other point, where that is
                        point = state.locks[f] + rel[t, f, p] - rel[t, f, state.pivot[f]]
                        state.locks[f] = [point[0], self.floors[f, p], point[2]]
                    state.pivot[f] = p
                    targets[t, f] = state.locks[f] - (rel[t, f, p] - rel[t, f, 0])
                    state.released[f] = targets[t, f] - ankle
                    state.since_release[f] = 0
                    active[t, f] = True
                else:
                    state.since_release[f] += 1
                    fade = self.release ** state.since_release[f]
                    targets[t, f] = ankle + state.released[f] * fade
                    active[t, f] = fade > 1e-3
                lowest = min(targets[t, f, 1] + rel[t, f, k, 1] - rel[t, f, 0, 1]
                             - self.floors[f, k] for k in range(2))
                if lowest < 0.0:
                    targets[t, f, 1] -= lowest
                    active[t, f] = True
                state.planted[f] = contacts[t, f]
        return targets, active

    def turned(self, poses, heading):
        """``poses (n, 4K)`` with the root's heading replaced by ``heading (n,)`` rad."""
        if self.root_column is None:
            return poses
        columns = slice(4 * self.root_column, 4 * self.root_column + 4)
        root = poses[:, columns]
        free = quat.multiply(yaw(-headings(root)), root)
        poses[:, columns] = quat.multiply(yaw(heading), free)
        return poses


def solve_track(solver, poses, matched_parts, offline=False):
    """Root motion of a whole track: ``matched_parts`` [(rows (n, m), weights (n, m))] per
    part; offline: zero-phase smoothing and a centred contact decision."""
    solver.reset()
    inputs = solver.inputs(matched_parts)
    if offline:
        inputs = solver.smoothed(inputs)
        decisions = solver.offline_contacts(inputs)
    else:
        decisions = solver.causal_contacts(inputs)
    return solver.solve(poses, inputs, decisions)


def _zero_phase(x, sigma):
    """Gaussian smoothing (sigma frames) along axis 0, edges padded."""
    if sigma <= 0 or len(x) < 2:
        return x
    radius = int(3 * sigma) + 1
    k = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    k /= k.sum()
    padded = np.pad(x, ((radius, radius), (0, 0)), mode="edge")
    return np.stack([np.convolve(padded[:, i], k, mode="valid") for i in range(x.shape[1])],
                    axis=1)
