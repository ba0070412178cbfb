"""A take: a skeleton animated by per-frame root positions and local joint rotations."""

import numpy as np

from . import limits, quat
from .errors import MocapError

#: Channel layout written for joints whose source layout is unknown (CMU style, ZYX rotations).
DEFAULT_ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition",
                         "Zrotation", "Yrotation", "Xrotation")
DEFAULT_JOINT_CHANNELS = ("Zrotation", "Yrotation", "Xrotation")


class Motion:
    """A skeleton in motion, sampled at a constant frame rate.

    ``skeleton``: :class:`~mocap_core.skeleton.Skeleton` (J joints); ``root_positions (F, 3)
    float64 m``: world position of the root joint; ``rotations (F, J, 4) float64``: local unit
    quaternions wxyz. On construction rotations are normalized and made hemisphere-continuous
    along time, and each joint's whole track is flipped so that its mean ``w`` is non-negative
    (the same pose gets the same sign in every take). ``fps``: frames per second; ``name``: take
    name; ``unit``: metres per length unit of the source file (None: metres), used when writing
    BVH. ``channel_layouts``: per joint the BVH channel names in file order, e.g.
    ``("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")``, or None
    (CMU-style ZYX layout). ``translations``: ``{joint index: (F, 3) m}`` local positions of
    non-root joints that have BVH position channels (they replace the offset in FK).
    """

    def __init__(self, skeleton, root_positions, rotations, fps, name="", unit=None,
                 channel_layouts=None, translations=None):
        self.skeleton = skeleton
        self.root_positions = np.array(root_positions, dtype=np.float64)
        rotations = np.asarray(rotations, dtype=np.float64)
        n_frames = rotations.shape[0] if rotations.ndim == 3 else -1
        if rotations.shape != (n_frames, skeleton.n_joints, 4) or n_frames < 1:
            raise ValueError(f"expected rotations (F, {skeleton.n_joints}, 4) with F >= 1, "
                             f"got {rotations.shape}")
        if self.root_positions.shape != (n_frames, 3):
            raise ValueError(f"expected root positions ({n_frames}, 3), "
                             f"got {self.root_positions.shape}")
        self.rotations = _canonical_signs(quat.make_continuous(quat.normalize(rotations)))
        self.fps = float(fps)
        if not self.fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.name = str(name)
        self.unit = None if unit is None else float(unit)
        self.channel_layouts = (None if channel_layouts is None
                                else [tuple(layout) for layout in channel_layouts])
        if self.channel_layouts is not None and len(self.channel_layouts) != skeleton.n_joints:
            raise ValueError(f"expected {skeleton.n_joints} channel layouts, "
                             f"got {len(self.channel_layouts)}")
        self.translations = {int(j): np.array(t, dtype=np.float64).reshape(n_frames, 3)
                             for j, t in (translations or {}).items()}

    @property
    def n_frames(self):
        """Number of frames F."""
        return self.rotations.shape[0]

    @property
    def duration(self):
        """Time from the first to the last frame, ``(F - 1) / fps`` seconds."""
        return (self.n_frames - 1) / self.fps

    @property
    def times(self):
        """``(F,)`` frame times in s: ``k / fps``."""
        return np.arange(self.n_frames) / self.fps

    def joint_channels(self, j):
        """BVH channel names of joint ``j`` in file order (CMU-style default when unknown)."""
        if self.channel_layouts is not None:
            return self.channel_layouts[j]
        return DEFAULT_ROOT_CHANNELS if j == 0 else DEFAULT_JOINT_CHANNELS

    @property
    def channel_orders(self):
        """Per joint the rotation order of its channels, e.g. ``"ZYX"`` (``""`` if none)."""
        return ["".join(c[0] for c in self.joint_channels(j) if c.endswith("rotation"))
                for j in range(self.skeleton.n_joints)]

    def forward_kinematics(self):
        """World ``positions (F, J, 3) m`` and ``orientations (F, J, 4)`` wxyz of every joint."""
        return self.skeleton.forward_kinematics(self.root_positions, self.rotations,
                                                self.translations)

    def _replace(self, root_positions, rotations, translations, fps=None, name=None):
        return Motion(self.skeleton, root_positions, rotations,
                      self.fps if fps is None else fps,
                      name=self.name if name is None else name, unit=self.unit,
                      channel_layouts=self.channel_layouts, translations=translations)

    def with_rotations(self, rotations):
        """This motion with the local rotations ``rotations (F, J, 4)`` wxyz instead."""
        return self._replace(self.root_positions, rotations, self.translations)

    def slice(self, start, stop):
        """Frames ``start`` to ``stop - 1`` (Python slice semantics) as a new Motion."""
        frames = slice(start, stop)
        if len(range(*frames.indices(self.n_frames))) < 1:
            raise ValueError(f"slice({start}, {stop}) of {self.n_frames} frames is empty")
        return self._replace(self.root_positions[frames], self.rotations[frames],
                             {j: t[frames] for j, t in self.translations.items()})

    def drop_frames(self, n):
        """This motion without its first ``n`` frames (e.g. the CMU T-pose frame 0)."""
        return self.slice(n, None)

    def resample(self, fps=60.0):
        """This motion resampled to ``fps``: frame ``k`` at time ``k / fps`` s, up to the duration.

        Rotations are slerped between the two neighbouring source frames, root positions and
        translations interpolated linearly. 120 -> 60 fps keeps every other frame exactly.
        MocapError naming the take, before anything is allocated, if ``fps`` or the number of
        frames it gives is beyond ``limits``.
        """
        fps = float(fps)
        problem = limits.fps_problem(fps) or limits.frames_problem(
            np.floor(self.duration * fps + 1e-9) + 1)
        if problem:
            raise MocapError(f"take {self.name!r} resampled to {fps:g} Hz: {problem}")
        n_new = int(np.floor(self.duration * fps + 1e-9)) + 1
        position = np.minimum(np.arange(n_new) * (self.fps / fps), self.n_frames - 1)
        lower = np.minimum(np.floor(position + 1e-9).astype(np.int64), self.n_frames - 1)
        upper = np.minimum(lower + 1, self.n_frames - 1)
        frac = np.clip(position - lower, 0.0, 1.0)

        def lerp(values):
            w = frac.reshape((-1,) + (1,) * (values.ndim - 1))
            return (1.0 - w) * values[lower] + w * values[upper]

        rotations = quat.slerp(self.rotations[lower], self.rotations[upper], frac[:, None])
        return self._replace(lerp(self.root_positions), rotations,
                             {j: lerp(t) for j, t in self.translations.items()}, fps=fps)

    def pose_vectors(self, joint_names):
        """``(F, 4K) float32``: the local quaternions wxyz of ``joint_names``, joint after joint."""
        indices = self.skeleton.subset_indices(joint_names)
        return self.rotations[:, indices].reshape(self.n_frames, -1).astype(np.float32)

    def with_pose_vectors(self, joint_names, q, root_positions=None):
        """A Motion posed by ``q (F', 4K)`` for ``joint_names``, every other joint at identity.

        ``root_positions (F', 3) m``; None keeps this motion's root track when ``F' == F`` and
        holds this motion's first root position otherwise. Non-root translations are dropped
        (those joints sit at their rest offsets). Frame rate, name, unit and layout are kept.
        The new Motion's construction may flip a joint's whole track (same rotations, see the
        class docstring), so compare its pose vectors to ``q`` sign-independently.
        """
        indices = self.skeleton.subset_indices(joint_names)
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != 4 * len(indices):
            raise ValueError(f"expected pose vectors (F, {4 * len(indices)}), got {q.shape}")
        n_frames = q.shape[0]
        rotations = quat.identity((n_frames, self.skeleton.n_joints))
        rotations[:, indices] = q.reshape(n_frames, len(indices), 4)
        if root_positions is None:
            root_positions = (self.root_positions if n_frames == self.n_frames
                              else np.repeat(self.root_positions[:1], n_frames, axis=0))
        return self._replace(root_positions, rotations, {})

    def __repr__(self):
        return (f"Motion({self.name!r}, {self.n_frames} frames at {self.fps:g} fps, "
                f"{self.skeleton.n_joints} joints)")


def _canonical_signs(rotations):
    """Flip each joint's whole track ``(F, J, 4)`` so that its mean ``w`` is non-negative."""
    signs = np.where(rotations[..., 0].sum(axis=0) < 0.0, -1.0, 1.0)
    return rotations * signs[None, :, None]
