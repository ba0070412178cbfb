"""Online synthesis: sensor frame in, pose out, one 60 Hz frame at a time (numpy only).

A pose vector ``q (4K,)`` holds K unit quaternions wxyz, joint after joint. Every synthesizer
renormalizes each joint's quaternion and keeps it in the previous output frame's hemisphere, so
the output track is continuous.

- :class:`ManifoldSynthesizer` (the method's synthesis, Xie et al.): per frame the model's gated
  RBF blend of the three nearest clusters, fused with a quadratic least-squares extrapolation of
  the recent output frames.
- :class:`FrameSynthesizer`: per-frame models (nearest neighbours, mean pose) with optional
  causal exponential smoothing.

``run(frames)`` gives exactly what ``step`` in a loop gives from the same state: it computes the
per-frame (pure) part for all frames at once, then runs the cheap recursive part frame by frame.
"""

from collections import deque
from functools import lru_cache

import numpy as np

from . import quat


def joint_quaternions(q):
    """View pose vectors ``(..., 4K)`` as ``(..., K, 4)`` float64."""
    q = np.asarray(q, dtype=np.float64)
    return q.reshape(q.shape[:-1] + (-1, 4))


def normalize_pose(q):
    """Pose vectors ``(..., 4K)`` with each joint's quaternion scaled to unit length."""
    q = np.asarray(q, dtype=np.float64)
    return quat.normalize(joint_quaternions(q)).reshape(q.shape)


def align_pose(q, reference):
    """Pose vectors ``(..., 4K)`` with each joint flipped into ``reference``'s hemisphere.

    ``reference (4K,)`` or broadcastable to ``q``; same rotations, signs changed only.
    """
    q = np.asarray(q, dtype=np.float64)
    return quat.align_to(joint_quaternions(q), joint_quaternions(reference)).reshape(q.shape)


def mean_pose(q):
    """Average rotation per joint of pose vectors ``(n, 4K)`` -> ``(4K,)`` float64 unit.

    Per joint the principal eigenvector of ``sum q q^T`` (Markley et al.'s quaternion average,
    sign-independent), with its sign chosen so that ``w >= 0``.
    """
    joints = joint_quaternions(q)
    scatter = np.einsum("nki,nkj->kij", joints, joints)
    _, vectors = np.linalg.eigh(scatter)
    mean = vectors[:, :, -1]
    mean = np.where(mean[:, :1] < 0.0, -mean, mean)
    return mean.reshape(-1)


@lru_cache(maxsize=64)
def _extrapolation_weights(h):
    """Weights ``(h,)`` of the least-squares polynomial (degree min(2, h-1)) value at t = h.

    The history frames sit at ``t = 0 .. h-1``; the prediction is ``weights @ history``.
    """
    t = np.arange(h, dtype=np.float64)
    degree = min(2, h - 1)
    vandermonde = t[:, None] ** np.arange(degree + 1)
    target = float(h) ** np.arange(degree + 1)
    weights = target @ np.linalg.pinv(vandermonde)
    weights.setflags(write=False)
    return weights


def quadratic_prediction(history):
    """Extrapolate ``history (h, D)`` (oldest first) one frame ahead -> ``(D,)`` float64.

    Least-squares quadratic fit per dimension over the ``h`` frames at times ``0 .. h-1``,
    evaluated at ``t = h``; with fewer than 3 frames the fit drops to a line (h = 2) or the last
    frame (h = 1). A sequence that is exactly quadratic in time is predicted exactly.
    """
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 2 or len(history) == 0:
        raise ValueError(f"expected a history (h, D) with h >= 1, got {history.shape}")
    return _extrapolation_weights(len(history)) @ history


class Synthesizer:
    """Base of the online synthesizers: ``step``, ``reset``, ``run``.

    Subclasses provide ``_frame_poses(frames (n, C)) -> (n, 4K)`` (pure, per frame) and may
    override ``_advance(pose (4K,)) -> (4K,)`` (the recursive part, which keeps the state).
    ``model`` is the fitted model whose ``n_channels_`` and ``n_outputs_`` give C and 4K.
    """

    def __init__(self, model):
        self.model = model
        self.reset()

    def reset(self):
        """Forget the past: the next frame starts a new track."""
        self._previous = None

    def step(self, c):
        """One sensor frame ``c (C,) float32 g`` -> pose ``(4K,) float64`` unit quaternions."""
        c = np.asarray(c)
        if c.shape != (self.model.n_channels_,):
            raise ValueError(f"expected one sensor frame ({self.model.n_channels_},), "
                             f"got {c.shape}")
        return self._advance(self._frame_poses(c[None, :])[0])

    def run(self, frames):
        """Sensor frames ``(n, C)`` -> poses ``(n, 4K) float64``, as ``step`` in a loop would.

        Continues from the current state (call :meth:`reset` first for a fresh track).
        """
        frames = np.asarray(frames)
        if frames.ndim != 2 or frames.shape[1] != self.model.n_channels_:
            raise ValueError(f"expected sensor frames (n, {self.model.n_channels_}), "
                             f"got {frames.shape}")
        out = np.empty((len(frames), self.model.n_outputs_))
        if len(frames) == 0:
            return out
        for i, pose in enumerate(self._frame_poses(frames)):
            out[i] = self._advance(pose)
        return out

    def _frame_poses(self, frames):
        """The per-frame poses ``(n, 4K)`` before the recursive part (pure)."""
        raise NotImplementedError

    def _advance(self, pose):
        """The recursive part: renormalize and keep the previous frame's hemisphere."""
        return self._finish(pose)

    def _finish(self, pose):
        """Renormalize each joint, align to the previous output, remember it; ``(4K,)``."""
        joints = quat.normalize(joint_quaternions(pose))
        if self._previous is not None:
            joints = quat.align_to(joints, joint_quaternions(self._previous))
        self._previous = joints.reshape(np.shape(pose))
        return self._previous.copy()


class FrameSynthesizer(Synthesizer):
    """Synthesis with a per-frame model (``predict``) and optional causal smoothing.

    ``smoothing`` in ``[0, 1)``: each output is ``(1 - smoothing) * prediction + smoothing *
    previous output`` (an exponential moving average, then renormalized); 0 disables it.
    """

    def __init__(self, model, smoothing=0.0):
        if not 0.0 <= smoothing < 1.0:
            raise ValueError(f"smoothing must be in [0, 1), got {smoothing}")
        self.smoothing = float(smoothing)
        super().__init__(model)

    def _frame_poses(self, frames):
        return self.model.predict(frames)

    def _advance(self, pose):
        if self._previous is not None and self.smoothing > 0.0:
            pose = align_pose(pose, self._previous)
            pose = (1.0 - self.smoothing) * pose + self.smoothing * self._previous
        return self._finish(pose)


class ManifoldSynthesizer(Synthesizer):
    """The method's online synthesis for a :class:`~mocap_core.model.ManifoldModel`.

    Per frame: the model's blend of its ``top_k`` nearest clusters' RBF outputs, weighted by
    their normalized sensor-space likelihoods (``model.gated_predict``); once
    ``history_length`` output frames exist, fused with their quadratic extrapolation
    (:func:`quadratic_prediction`) as ``(1 - history_weight) * blend + history_weight *
    extrapolation``; each joint renormalized and kept in the previous frame's hemisphere.
    """

    def __init__(self, model, history_weight=0.3, history_length=6, top_k=3):
        if not 0.0 <= history_weight < 1.0:
            raise ValueError(f"history_weight must be in [0, 1), got {history_weight}")
        if history_length < 1:
            raise ValueError(f"history_length must be >= 1, got {history_length}")
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        self.history_weight = float(history_weight)
        self.history_length = int(history_length)
        self.top_k = int(top_k)
        super().__init__(model)

    def reset(self):
        super().reset()
        self._history = deque(maxlen=self.history_length)

    def _frame_poses(self, frames):
        return self.model.gated_predict(frames, top_k=self.top_k)

    def _advance(self, pose):
        if self._previous is not None:
            pose = align_pose(pose, self._previous)
        if len(self._history) == self.history_length and self.history_weight > 0.0:
            predicted = quadratic_prediction(np.asarray(self._history))
            pose = (1.0 - self.history_weight) * pose + self.history_weight * predicted
        pose = self._finish(pose)
        self._history.append(pose)
        return pose.copy()
