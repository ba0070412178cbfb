"""Online synthesis: sensor frame in, pose out, one frame at a time (numpy only).

A pose vector ``q (4K,)`` holds K unit quaternions wxyz, joint after joint. Every synthesizer
renormalizes each joint's quaternion and keeps it in the previous output frame's hemisphere, so
the output track is continuous. Time options are in seconds, turned into frames at the model's
rate (``model.fps_``).

- :class:`ManifoldSynthesizer` (the method's synthesis, Xie et al.): per frame the model's gated
  RBF blend of the three nearest clusters, fused with a quadratic least-squares extrapolation of
  the recent output frames.
- :class:`FrameSynthesizer`: per-frame models (nearest neighbours, mean pose) with optional
  causal exponential smoothing.
- :class:`FilteredSearchSynthesizer`: the base of the temporal synthesizers that search the
  model's neighbour index each frame (windowed kNN, motion matching; parts assembles matchers);
  :class:`PoseFilter` is their causal exponential filter of the output poses.

Every synthesizer splits a frame's work in two: ``frame_terms(frames (n, C))``, what does not
depend on the synthesizer's output so far (feature windows, fresh neighbours, per-frame poses:
a learned per-frame term belongs here too), computed for a whole block of frames at once; and
``advance(terms, i)``, the sequential update of frame i (candidate pools, blends, filters).
``step(c)`` is the same two calls on a block of one frame, so ``run(frames)`` gives exactly,
bit for bit, what ``step`` in a loop gives from the same state: every batched computation gives
a row the same numbers alone or in a batch (:func:`~.numeric.rowwise_matmul`, the neighbour
indexes' exact ranking). ``run`` advances its frames ``RUN_CHUNK`` at a time and computes
their terms in blocks of chunks growing to ``TERMS_BLOCK`` frames (:func:`term_blocks`); a
synthesizer whose terms hold a part that numpy computes in large operations (a network's
products: numpy lets go of the interpreter there) names it ``offload(frames)``, and ``run``
computes the next block's in a second thread while this one works through the current block,
the sequential part's many small numpy calls and all (measured on ``guided``: its network then
costs the offline run almost nothing; the neighbour searches, many small calls themselves,
would only contend).
"""

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from functools import lru_cache

import numpy as np

from .. import quat
from ..poses import align_pose, joint_quaternions
from .numeric import frames_of, per_frame_factor


#: Longest output history of the quadratic extrapolation, s.
MAX_HISTORY_S = 2.0
#: Frames :meth:`Synthesizer.run` advances at a time (and the first block of terms).
RUN_CHUNK = 256
#: Most frames whose terms :meth:`Synthesizer.run_chunks` computes at once (:func:`term_blocks`).
TERMS_BLOCK = 2048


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


def term_blocks(n, chunk):
    """``[(start, stop)]`` blocks of ``n`` frames whose terms ``run_chunks`` computes at once,
    each a whole number of ``chunk`` frames (the last one may end short): the first one chunk
    (nothing advances before the first block's offloaded terms are in), each next one twice the
    one before, up to :data:`TERMS_BLOCK` frames (or one chunk, if larger). Measured on
    ``parts``' 58k frames: its terms cost 30-50 % less per frame in blocks of 2,048 than of 256
    (each inverted list is scored against all of the block's queries that probe it at once)."""
    largest = max(1, TERMS_BLOCK // chunk) * chunk
    blocks, start, size = [], 0, chunk
    while start < n:
        blocks.append((start, min(start + size, n)))
        start += size
        size = min(2 * size, largest)
    return blocks


def single_threaded_blas():
    """Context manager holding BLAS to one thread while ``run`` offloads (its matrix products
    here are the neighbour searches' scores, which a second BLAS thread does not speed up: it
    would only fight the offloading thread for the other core); nothing without threadpoolctl
    (scikit-learn's dependency: runtime needs numpy only)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


class Synthesizer:
    """Base of the online synthesizers: ``step``, ``reset``, ``run``.

    Subclasses provide ``frame_terms(frames (n, C))`` (the per-frame part that does not depend
    on the output so far, for a block of frames; default: the model's per-frame poses
    ``_frame_poses``) and may override ``advance(terms, i) -> (4K,)`` (the sequential part of
    frame i, which keeps the state; default: renormalize, keep the hemisphere).
    ``model`` is the fitted model whose ``n_channels_`` and ``n_outputs_`` give C and 4K.
    """

    def __init__(self, model):
        model.check_fitted()
        self.model = model
        self.reset()

    def reset(self):
        """Forget the past: the next frame starts a new track."""
        self._previous = None

    def step(self, c):
        """One sensor frame ``c (C,) float32 g`` -> pose ``(4K,) float64`` unit quaternions."""
        return self.advance(self.frame_terms(self.check_frame(c)[None, :]), 0)

    def run(self, frames):
        """Sensor frames ``(n, C)`` -> poses ``(n, 4K) float64``, exactly as ``step`` in a loop
        would give them.

        Continues from the current state (call :meth:`reset` first for a fresh track).
        """
        frames = self.check_frames(frames)
        if 0 < len(frames) <= RUN_CHUNK:  # one chunk (a live tick's frames): straight through
            return self._advance_range(self.frame_terms(frames), 0, len(frames))
        out = np.empty((len(frames), self.model.n_outputs_))
        for start, poses in self.run_chunks(frames):
            out[start:start + len(poses)] = poses
        return out

    def run_chunks(self, frames, chunk=RUN_CHUNK):
        """Yield ``(start, poses (m, 4K) float64)`` for each ``chunk`` frames of sensor frames
        ``frames (n, C)`` from ``start`` on, what :meth:`run` gives.

        The terms are computed a block of chunks at a time (:func:`term_blocks`: the larger
        the block, the fewer numpy calls per frame the neighbour searches make), and the next
        block's :meth:`offload` in a second thread meanwhile."""
        frames, chunk = self.check_frames(frames), int(chunk)
        if chunk < 1:
            raise ValueError(f"chunk must be at least 1 frame, got {chunk}")
        blocks = term_blocks(len(frames), chunk)
        if len(blocks) <= 1 or not self.offloads:
            for start, stop in blocks:
                yield from self._advance_chunks(self.frame_terms(frames[start:stop]), start,
                                                stop, chunk, nullcontext)
            return
        with ThreadPoolExecutor(1, thread_name_prefix="synthesis") as worker:
            pending = worker.submit(self.offload, frames[slice(*blocks[0])])
            for k, (start, stop) in enumerate(blocks):
                current = pending
                if k + 1 < len(blocks):  # queued behind the current block's, in order
                    pending = worker.submit(self.offload, frames[slice(*blocks[k + 1])])
                with single_threaded_blas():
                    terms = self.frame_terms(frames[start:stop], current.result)
                yield from self._advance_chunks(terms, start, stop, chunk, single_threaded_blas)

    def _advance_chunks(self, terms, start, stop, chunk, limits):
        """Yield ``(first, poses)`` for each ``chunk`` frames of a block ``start:stop`` whose
        ``terms`` are computed, each chunk advanced inside ``limits()`` (a context manager;
        not while the caller has the chunk)."""
        for first in range(start, stop, chunk):
            last = min(first + chunk, stop)
            with limits():
                poses = self._advance_range(terms, first - start, last - start)
            yield first, poses

    def _advance_range(self, terms, first, stop):
        """Poses ``(stop - first, 4K) float64`` of frames ``first:stop`` of ``terms``, advanced
        in turn."""
        out = np.empty((stop - first, self.model.n_outputs_))
        for i in range(first, stop):
            out[i - first] = self.advance(terms, i)
        return out

    def check_frame(self, c):
        """``c`` as one sensor frame ``(C,)`` of the model, or ValueError."""
        c = np.asarray(c)
        if c.shape != (self.model.n_channels_,):
            raise ValueError(f"expected one sensor frame ({self.model.n_channels_},), "
                             f"got {c.shape}")
        return c

    def check_frames(self, frames):
        """``frames`` as sensor frames ``(n, C)`` of the model, or ValueError."""
        frames = np.asarray(frames)
        if frames.ndim != 2 or frames.shape[1] != self.model.n_channels_:
            raise ValueError(f"expected sensor frames (n, {self.model.n_channels_}), "
                             f"got {frames.shape}")
        return frames

    #: Whether :meth:`offload` computes a part of the terms (then ``frame_terms`` takes it).
    offloads = False

    def offload(self, frames):
        """The part of the terms of ``frames (n, C)`` that ``run`` may compute in another
        thread, chunk after chunk in order (``offloads``: there is one): it may keep state of
        its own (a feature stream), never the sequential part's."""
        raise NotImplementedError

    def frame_terms(self, frames, offloaded=None):
        """The per-frame part of ``frames (n, C)``, indexable by frame (default: the per-frame
        poses ``(n, 4K)``); ``offloaded``: a callable returning their :meth:`offload` (computed
        or being computed in another thread), called once, when the terms need it."""
        return self._frame_poses(frames)

    def _frame_poses(self, frames):
        """The per-frame poses ``(n, 4K)`` before the recursive part (pure)."""
        raise NotImplementedError

    def advance(self, terms, i):
        """The sequential part of frame ``i``: renormalize and keep the previous frame's
        hemisphere."""
        return self._finish(terms[i])

    def _finish(self, pose):
        """Renormalize each joint, align to the previous output, remember it; ``(4K,)``."""
        joints = quat.normalize(joint_quaternions(pose))
        if self._previous is not None:
            joints = quat.align_to(joints, joint_quaternions(self._previous))
        self._previous = joints.reshape(np.shape(pose))
        return self._previous.copy()


class FrameSynthesizer(Synthesizer):
    """Synthesis with a per-frame model (``predict``) and optional causal smoothing.

    ``smoothing``: half-life in seconds (>= 0; 0 disables it) of an exponential moving average:
    each output is ``(1 - a) * prediction + a * previous output``, then renormalized, with the
    per-frame factor ``a = 0.5 ** (1 / (smoothing fps))``.
    """

    def __init__(self, model, smoothing=0.0):
        if not 0.0 <= smoothing < float("inf"):
            raise ValueError(f"smoothing must be a half-life >= 0 s, got {smoothing}")
        model.check_fitted()
        self.smoothing = per_frame_factor(float(smoothing), model.fps_)
        super().__init__(model)

    def _frame_poses(self, frames):
        return self.model.predict(frames)

    def advance(self, terms, i):
        pose = terms[i]
        if self._previous is not None and self.smoothing > 0.0:
            pose = align_pose(pose, self._previous)
            pose = (1.0 - self.smoothing) * pose + self.smoothing * self._previous
        return self._finish(pose)


class ManifoldSynthesizer(Synthesizer):
    """The method's online synthesis for a :class:`~mocap_core.methods.manifold.ManifoldModel`.

    Per frame: the model's blend of its ``top_k`` nearest clusters' RBF outputs, weighted by
    their normalized sensor-space likelihoods (``model.gated_predict``); once the output frames
    of the last ``history`` seconds exist (``history_length`` frames at the model's rate, at
    least 1), fused with their quadratic extrapolation (:func:`quadratic_prediction`) as ``(1 -
    history_weight) * blend + history_weight * extrapolation``; each joint renormalized and kept
    in the previous frame's hemisphere.
    """

    def __init__(self, model, history_weight=0.3, history=0.1, top_k=3):
        if not 0.0 <= history_weight < 1.0:
            raise ValueError(f"history_weight must be in [0, 1), got {history_weight}")
        if not 0.0 < history <= MAX_HISTORY_S:
            raise ValueError(f"history must be in (0, {MAX_HISTORY_S}] s, got {history}")
        if top_k < 1:
            raise ValueError(f"top_k must be >= 1, got {top_k}")
        model.check_fitted()
        self.history_weight = float(history_weight)
        self.history_length = max(1, frames_of(history, model.fps_))
        self.top_k = int(top_k)
        super().__init__(model)

    def reset(self):
        super().reset()
        self._history = deque(maxlen=self.history_length)

    def _frame_poses(self, frames):
        return self.model.gated_predict(frames, top_k=self.top_k)

    def advance(self, terms, i):
        pose = terms[i]
        if self._previous is not None:
            pose = align_pose(pose, self._previous)
        if len(self._history) == self.history_length and self.history_weight > 0.0:
            predicted = quadratic_prediction(np.asarray(self._history))
            pose = (1.0 - self.history_weight) * pose + self.history_weight * predicted
        pose = self._finish(pose)
        self._history.append(pose)
        return pose.copy()


class FilteredSearchSynthesizer(Synthesizer):
    """Base of the synthesizers that search the model's neighbour index each frame and filter
    their output (windowed kNN, motion matching): ``filter`` is the model's
    :class:`PoseFilter` (``smoothing``: its half-life, s; ``None``: the model's ``smoothing``;
    ``smoothing_passes`` passes), ``_index`` the model's ``neighbour_index()``."""

    def __init__(self, model, smoothing=None, **index_options):
        model.check_fitted()
        smoothing = model.smoothing if smoothing is None else smoothing
        self.filter = PoseFilter.of_half_life(smoothing, model.smoothing_passes, model.fps_)
        self._index = model.neighbour_index(**index_options)
        super().__init__(model)

    def reset(self):
        super().reset()
        self.filter.reset()

    def neighbours(self, queries, k):
        """``(rows (n, k) int64, distances (n, k))`` of the k nearest database rows of each of
        ``queries (n, d)`` (one query: the index's single-query path, the same answer)."""
        if len(queries) == 1:
            rows, distances = self._index.query(queries[0], k)
            return rows[None, :], distances[None, :]
        return self._index.query_many(queries, k)


class PoseFilter:
    """Causal exponential smoothing of pose vectors, ``passes`` filters in cascade.

    Each pass: ``y_t = (1 - smoothing) x_t + smoothing y_{t-1}`` per number, ``x_t`` first flipped
    into ``y_{t-1}``'s hemisphere per joint; the first frame passes unchanged. ``smoothing`` in
    ``[0, 1)`` is the per-frame factor (0: no smoothing; :meth:`of_half_life` makes it from a
    half-life in seconds). Lag at low frequencies: ``passes * smoothing / (1 - smoothing)``
    frames. Outputs are not renormalized (the synthesizer does that).
    """

    def __init__(self, smoothing=0.0, passes=1):
        if not 0.0 <= smoothing < 1.0:
            raise ValueError(f"smoothing must be in [0, 1), got {smoothing}")
        if int(passes) < 1:
            raise ValueError(f"passes must be >= 1, got {passes}")
        self.smoothing = float(smoothing)
        self.passes = int(passes)
        self.reset()

    @classmethod
    def of_half_life(cls, half_life, passes, fps):
        """The filter whose every pass halves a past frame's weight each ``half_life`` s
        (>= 0) at ``fps`` Hz."""
        if not 0.0 <= half_life < float("inf"):
            raise ValueError(f"smoothing must be a half-life >= 0 s, got {half_life}")
        return cls(per_frame_factor(half_life, fps), passes)

    def reset(self):
        """Forget the past."""
        self._stages = [None] * self.passes

    def lag_frames(self):
        """Low-frequency delay of the filter in frames."""
        return self.passes * self.smoothing / (1.0 - self.smoothing)

    def __call__(self, pose):
        """Filtered pose ``(4K,) float64`` of the new pose ``(4K,)``."""
        x = np.asarray(pose, dtype=np.float64)
        if self.smoothing == 0.0:
            return x
        joints = joint_quaternions(x)
        keep = 1.0 - self.smoothing
        for k, previous in enumerate(self._stages):
            if previous is not None:  # keep * (x flipped into previous's hemisphere)
                dots = quat.dots(joints, previous)[..., None]
                joints = np.where(dots < 0.0, -keep, keep) * joints + self.smoothing * previous
            self._stages[k] = joints
        return joints.reshape(x.shape)
