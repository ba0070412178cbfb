"""Shared parts of the neighbour-based methods (``wknn``, ``match``): exact nearest-neighbour
search over database features, blending of database poses, the causal exponential filter of the
output poses, and the base of their stateful synthesizers.

Numpy only at runtime; scipy's ``cKDTree`` is used when importable and asked for, as another
way to the same answer (faster in few dimensions; in the 40 to 120 dimensions of the models
here the numpy brute force measured faster): both paths shortlist a few extra rows, then rank
the shortlist by the same float64 distances (ties broken by row index), so they return
identical neighbours unless more than ``SHORTLIST_EXTRA`` rows tie at the k-th distance (the
numpy path keeps every row tied at its shortlist's last float32 score, so its answer does not
depend on how a partition orders ties).
"""

import numpy as np

from . import quat
from .synthesis import Synthesizer, joint_quaternions

#: Extra rows shortlisted beyond k before the exact float64 ranking.
SHORTLIST_EXTRA = 4
#: Rows per block in brute-force batch queries (bounds the temporary distance matrix).
BLOCK_ROWS = 1024


class NeighbourIndex:
    """The k nearest rows (Euclidean) of ``points (n, d)`` to query vectors.

    ``use_kdtree``: build a scipy ``cKDTree`` if scipy is importable (else brute force in numpy,
    identical results). ``backend`` says which one is in use (``"kdtree"`` or ``"numpy"``).
    The numpy path shortlists every row whose float32 score ``|p|^2 - 2 p.x`` is at most the
    ``(k + SHORTLIST_EXTRA)``-th smallest (ties included), then ranks the shortlist exactly.
    """

    def __init__(self, points, use_kdtree=False):
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        if self.points.ndim != 2 or len(self.points) == 0:
            raise ValueError(f"expected a non-empty (n, d) array of points, "
                             f"got {self.points.shape}")
        points32 = self.points.astype(np.float32)
        self._sq_norms = np.einsum("ij,ij->i", points32, points32)
        # -2 p (exact scaling): the scores need one product and one sum.
        self._minus2_points32 = -2.0 * points32
        self._tree = _kdtree(self.points) if use_kdtree else None
        self.backend = "numpy" if self._tree is None else "kdtree"

    def __len__(self):
        return len(self.points)

    def query(self, x, k, near=None):
        """``(indices (k,) int64, distances (k,) float64)`` of the k rows nearest ``x (d,)``,
        nearest first (``k`` is capped at the number of points).

        ``near``: optional rows ``(r,) int64`` likely close to ``x`` (e.g. last frame's matches
        moved on); they only narrow the numpy search, the result is the same without them.
        """
        k = min(int(k), len(self.points))
        m = min(k + SHORTLIST_EXTRA, len(self.points))
        x = np.asarray(x, dtype=np.float64)
        if self._tree is not None:
            _, shortlist = self._tree.query(x, k=m)
            shortlist = np.atleast_1d(shortlist)
        else:
            scores = self._minus2_points32 @ x.astype(np.float32)
            scores += self._sq_norms
            shortlist = _smallest_with_ties(scores, m, near)
        return self._rank(x, shortlist, k)

    def query_many(self, queries, k):
        """``(indices (n, k) int64, distances (n, k) float64)`` for ``queries (n, d)``; row i
        equals ``query(queries[i], k)``."""
        queries = np.asarray(queries, dtype=np.float64)
        k = min(int(k), len(self.points))
        m = min(k + SHORTLIST_EXTRA, len(self.points))
        indices = np.empty((len(queries), k), dtype=np.int64)
        distances = np.empty((len(queries), k))
        for start in range(0, len(queries), BLOCK_ROWS):
            block = queries[start:start + BLOCK_ROWS]
            if self._tree is not None:
                _, shortlists = self._tree.query(block, k=m)
                shortlists = shortlists.reshape(len(block), m)
            else:
                scores = block.astype(np.float32) @ self._minus2_points32.T
                scores += self._sq_norms
                shortlists = [_smallest_with_ties(row, m) for row in scores]
            for i, (x, shortlist) in enumerate(zip(block, shortlists)):
                indices[start + i], distances[start + i] = self._rank(x, shortlist, k)
        return indices, distances

    def distances(self, x, rows):
        """Float64 Euclidean distances ``(m,)`` from ``x (d,)`` to the points ``rows (m,)``."""
        diff = self.points[rows] - x
        return np.sqrt(np.einsum("ij,ij->i", diff, diff))

    def _rank(self, x, shortlist, k):
        shortlist = np.asarray(shortlist, dtype=np.int64)
        d = self.distances(x, shortlist)
        order = np.lexsort((shortlist, d))[:k]
        return shortlist[order], d[order]


def cached_index(model, points, use_kdtree):
    """The :class:`NeighbourIndex` of ``points`` kept on ``model`` (attribute ``_index``), built
    again only when missing or of the other backend."""
    cache = getattr(model, "_index", None)
    if cache is None or (cache.backend == "kdtree") != (use_kdtree and _kdtree_available()):
        cache = NeighbourIndex(points, use_kdtree=use_kdtree)
        model._index = cache
    return cache


def _kdtree_available():
    try:
        import scipy.spatial  # noqa: F401
    except ImportError:
        return False
    return True


def _kdtree(points):
    """A scipy ``cKDTree`` of ``points``, or None where scipy is not importable."""
    try:
        from scipy.spatial import cKDTree
    except ImportError:
        return None
    return cKDTree(points)


def _smallest_with_ties(scores, m, near=None):
    """Rows ``(>= m,) int64``, ascending, of every entry of ``scores (n,)`` at most its m-th
    smallest value (all rows if ``m >= n``).

    ``near`` (optional rows): the m-th smallest of ``scores[near]`` bounds the answer; when at
    least m rows lie under that bound, only they are partitioned (same answer, less work).
    """
    n = len(scores)
    if m >= n:
        return np.arange(n)
    if near is not None and len(near) >= m:
        rows = np.flatnonzero(scores <= _kth_smallest(scores[near], m))
        if len(rows) >= m:
            return rows[scores[rows] <= _kth_smallest(scores[rows], m)]
    return np.flatnonzero(scores <= _kth_smallest(scores, m))


def _kth_smallest(values, k):
    """The k-th smallest entry of ``values (n,)`` (``1 <= k <= n``)."""
    return np.partition(values, k - 1)[k - 1]


def blend_poses(poses, weights, reference=None):
    """Weighted average of pose vectors ``poses (..., m, 4K)`` with ``weights (..., m)`` ->
    ``(..., 4K)`` unit quaternions per joint.

    Each joint's quaternions are flipped into the hemisphere of ``reference (..., 4K)`` (default:
    the first of the m poses) before the weighted sum, then renormalized (a joint whose sum
    vanishes takes the reference's rotation).
    """
    joints = joint_quaternions(poses)
    ref = joints[..., 0, :, :] if reference is None else joint_quaternions(reference)
    signs = np.where(np.einsum("...mkc,...kc->...mk", joints, ref) < 0.0, -1.0, 1.0)
    weights = np.asarray(weights, dtype=np.float64)
    blended = np.einsum("...mk,...mkc->...kc", weights[..., None] * signs, joints)
    norms = quat.norms(blended)
    if norms.size and norms.min() > 1e-12:
        blended = blended / norms
    else:
        blended = np.where(norms > 1e-12, blended / np.maximum(norms, 1e-12), ref)
    return blended.reshape(blended.shape[:-2] + (-1,))


class PoseFilter:
    """Causal exponential smoothing of pose vectors, ``passes`` filters in cascade.

    Each pass: ``y_t = (1 - smoothing) x_t + smoothing y_{t-1}`` per number, ``x_t`` first flipped
    into ``y_{t-1}``'s hemisphere per joint; the first frame passes unchanged. ``smoothing`` in
    ``[0, 1)`` (0: no smoothing). Lag at low frequencies: ``passes * smoothing / (1 - smoothing)``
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
            if previous is not None:
                joints = keep * quat.align_to(joints, previous) + self.smoothing * previous
            self._stages[k] = joints
        return joints.reshape(x.shape)


class StepSynthesizer(Synthesizer):
    """Base of the stateful neighbour synthesizers: ``run`` is ``step`` in a loop (exactly).

    Subclasses implement ``step(c (C,)) -> (4K,)`` and extend ``reset``.
    """

    def run(self, frames):
        """Sensor frames ``(n, C)`` -> poses ``(n, 4K) float64``: ``step`` on each in turn."""
        frames = np.asarray(frames)
        if frames.ndim != 2 or frames.shape[1] != self.model.n_channels_:
            raise ValueError(f"expected sensor frames (n, {self.model.n_channels_}), "
                             f"got {frames.shape}")
        out = np.empty((len(frames), self.model.n_outputs_))
        for i, frame in enumerate(frames):
            out[i] = self.step(frame)
        return out

    def check_frame(self, c):
        """``c`` as one sensor frame ``(C,)``, or ValueError."""
        c = np.asarray(c)
        if c.shape != (self.model.n_channels_,):
            raise ValueError(f"expected one sensor frame ({self.model.n_channels_},), "
                             f"got {c.shape}")
        return c
