"""The best paths through a matcher's candidates over a whole recorded take (numpy only).

The live matcher (:mod:`.matching`) keeps a greedy pool that only looks back. A recorded take
has its future frames too, so its matched frames can be chosen by dynamic programming over the
whole take (:class:`TrackSearch`):

1. *Candidates.* Every ``search_every``-th frame's feature vector ``z_t`` gets its
   ``n_fresh`` nearest database rows (the model's neighbour index, ``probe`` lists read).
   Each hit ``(t, r)`` starts a *track*: the database frames that go on with it, ``(t + h, r +
   h)`` for ``|h| <= reach`` (within the row's take and the input). The tracks through every
   hit, merged where they overlap on the same diagonal ``r - t``, are each frame's candidates
   (about 150-200 a frame at the default settings), none twice.
2. *Emissions.* A candidate costs ``|z_t - Z_r|`` (the feature distance) plus ``prior_weight``
   times the mean angle (rad) between its pose and the frame's prior pose over the prior
   joints, when a prior is given (``guided``'s look-ahead network).
3. *Best paths.* A path takes one candidate per frame; it pays the emissions and
   ``switch_cost`` each time it does not go on along its track (from ``(t, r)`` to
   ``(t + 1, r + 1)``). The min-sum forward-backward recursion gives every candidate the cost
   of the cheapest whole path through it (:func:`best_path_costs`): a candidate that agrees with
   the sensors and the prior over a long stretch, before and after the frame, wins over one
   that looks right for a frame.
4. *Blend.* Each frame blends the poses of its ``n_blend`` candidates of cheapest path, with
   weights ``1 / (cost - cheapest + temperature)`` normalized (:class:`MatchedFrames`: the rows
   and weights, for root motion and foot contacts).

The take is solved in blocks of at most :data:`BLOCK_FRAMES` frames, each with
:data:`MARGIN_S` seconds of the take before and after it in its paths (bounded memory; a path
that long has forgotten where it began). Everything is deterministic: the same take gives the
same numbers.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import quat

#: Most frames solved at once (each with its margins); at most 65,535 with the margins, so the
#: frame numbers of a block sort as 16-bit integers (numpy's radix sort).
BLOCK_FRAMES = 4096
#: Seconds of the take before and after a block that its paths also cross.
MARGIN_S = 1.0
#: Candidates whose emissions are computed at once (bounds the temporary arrays).
EMISSION_BLOCK = 1 << 15


class MatchedFrames(NamedTuple):
    """Per frame the database rows a part's pose blends and their weights: ``rows (n, m)
    int64`` (the rows whose poses are shown, ``lead`` applied live; unused slots row 0),
    ``weights (n, m) float64`` (each row sums to 1; unused slots 0). The root motion's input
    (:mod:`~mocap_core.root_motion`), live and offline."""

    rows: np.ndarray
    weights: np.ndarray

    @classmethod
    def of_blends(cls, blends, width):
        """The MatchedFrames of ``blends`` [(rows (m,), weights (m,))] per frame, ``width``
        slots each (a matcher's ``n_blend``)."""
        rows = np.zeros((len(blends), width), dtype=np.int64)
        weights = np.zeros((len(blends), width))
        for t, (frame_rows, frame_weights) in enumerate(blends):
            rows[t, :len(frame_rows)] = frame_rows
            weights[t, :len(frame_weights)] = frame_weights
        return cls(rows, weights)


@dataclass(frozen=True)
class TrackSearch:
    """The whole-take matcher of one fitted :class:`~.matching.MotionMatchingModel` (see the
    module docstring). ``reach`` in seconds; ``probe``: inverted lists read per search (None:
    the model's ``index_probe``); ``prior_weight`` per rad."""

    n_fresh: int = 10
    search_every: int = 3
    probe: int = 6
    reach: float = 0.2
    switch_cost: float = 20.0
    prior_weight: float = 15.0
    n_blend: int = 15
    temperature: float = 1.0

    def search(self, model, z):
        """The candidates' searches of a take's feature vectors ``z (n, d)``, n >= 1: ``(searched
        (b,) int64, hits (b, n_fresh) int64)``, the frames searched (every ``search_every``-th
        and the last) and the database rows each found, all at once (fewer passes over the
        index's lists). They need no prior: :class:`~.offline.MatcherTakeSolver` runs them
        while the prior is being computed."""
        searched = np.unique(np.r_[np.arange(0, len(z), self.search_every), len(z) - 1])
        return searched, fresh_rows(model, z[searched], self.n_fresh, self.probe)

    def solve(self, model, z, prior=None, prior_columns=None, progress=None, found=None):
        """Blended poses ``(n, 4J) float64`` (unit quaternions of the model's joints) and their
        :class:`MatchedFrames` for the feature vectors ``z (n, d)`` of a take (``model.project``
        of its windows). ``prior``: a callable ``prior(first, last) -> (last - first, 4J)``
        giving the pose each frame's candidates are pulled toward, compared over the
        pose-vector ``prior_columns`` (None: every column), or None; ``progress``: a callable
        given the fraction done after each block, or None; ``found``: :meth:`search` of ``z``
        if already made (None: made here)."""
        n = len(z)
        poses = np.empty((n, model.n_outputs_))
        rows = np.zeros((n, self.n_blend), dtype=np.int64)
        weights = np.zeros((n, self.n_blend))
        margin = max(1, int(round(MARGIN_S * model.fps_)))
        searched, hits = self.search(model, z) if found is None else found
        for start in range(0, n, BLOCK_FRAMES):
            stop = min(n, start + BLOCK_FRAMES)
            first, last = max(0, start - margin), min(n, stop + margin)
            block_prior = None if prior is None else prior(first, last)
            inside = (searched >= first) & (searched < last)
            pose, matched = self._solve_block(model, z[first:last], searched[inside] - first,
                                              hits[inside], block_prior, prior_columns)
            inner = slice(start - first, stop - first)
            poses[start:stop] = pose[inner]
            rows[start:stop] = matched.rows[inner]
            weights[start:stop] = matched.weights[inner]
            if progress is not None:
                progress(stop / n)
        return poses, MatchedFrames(rows, weights)

    def _solve_block(self, model, z, searched, hits, prior, prior_columns):
        """:meth:`solve` of one block (its margins included) whose frames ``searched`` found
        the rows ``hits``."""
        n = len(z)
        reach = int(round(self.reach * model.fps_))
        candidates = candidate_tracks(model, n, searched, hits, reach)
        empty = np.flatnonzero(np.diff(candidates.bounds) == 0)
        if len(empty):  # a frame no track reached (takes ending there): search it too
            searched = np.concatenate([searched, empty])
            hits = np.concatenate([hits, fresh_rows(model, z[empty], self.n_fresh, self.probe)])
            candidates = candidate_tracks(model, n, searched, hits, reach)
        costs = emissions(model, z, candidates, prior, prior_columns, self.prior_weight)
        totals = best_path_costs(candidates, costs, n, self.switch_cost)
        best, weights = cheapest(candidates, totals, n, self.n_blend, self.temperature)
        return blend_rows(model, best, weights), MatchedFrames(best, weights)


def fresh_rows(model, queries, k, probe=None):
    """``k`` near database rows ``(b, k) int64`` of each of ``queries (b, d)`` by the model's
    neighbour index (:meth:`~.neighbours.ListIndex.scored_many`: ``probe`` lists read, None:
    the index's own)."""
    index = model.neighbour_index()
    return index.scored_many(queries, min(int(k), index.min_rows if hasattr(index, "min_rows")
                                          else len(index)), probe)


class Candidates(NamedTuple):
    """Every frame's candidates, frame after frame: ``frame (N,)`` and ``row (N,)`` int64
    (ascending frames; ``bounds (n + 1,)``: frame t's candidates are ``bounds[t]:bounds[t +
    1]``), ``previous (N,) int64``: the index of the same track's candidate one frame earlier
    (``N``, one past the end, where the track starts)."""

    frame: np.ndarray
    row: np.ndarray
    previous: np.ndarray
    bounds: np.ndarray


def candidate_tracks(model, n, searched, hits, reach):
    """The :class:`Candidates` of a take of ``n`` frames whose frames ``searched (b,)`` found
    the database rows ``hits (b, k)``: the tracks through every hit, ``reach`` frames each way
    within the input and the row's take, merged where they overlap on one diagonal."""
    frame = np.repeat(searched, hits.shape[1])
    row = hits.reshape(-1)
    take_start, take_end = model.take_start_[row], model.take_end_[row]
    diagonal = row - frame
    begin = np.maximum(frame - reach, np.maximum(0, take_start - diagonal))
    end = np.minimum(frame + reach, np.minimum(n - 1, take_end - diagonal))  # inclusive
    order = np.lexsort((begin, diagonal, take_start))
    take_start, diagonal = take_start[order], diagonal[order]
    begin, end = begin[order], end[order]
    same = np.r_[False, (take_start[1:] == take_start[:-1]) & (diagonal[1:] == diagonal[:-1])]
    group = np.cumsum(~same) - 1
    reached = _running_max_by_group(end, group)  # the furthest end of the group so far
    opens = ~same | (begin > np.r_[-2, reached[:-1]] + 1)  # a new interval starts here
    run_begin = begin[opens]
    run_end = np.maximum.reduceat(end, np.flatnonzero(opens))
    run_diagonal = diagonal[opens]
    lengths = run_end - run_begin + 1
    starts = np.cumsum(lengths) - lengths
    offset = np.arange(int(lengths.sum())) - np.repeat(starts, lengths)
    frame = np.repeat(run_begin, lengths) + offset
    row = frame + np.repeat(run_diagonal, lengths)
    by_frame = np.argsort(frame.astype(np.uint16) if n <= 65535 else frame, kind="stable")
    position = np.empty(len(frame), dtype=np.int64)
    position[by_frame] = np.arange(len(frame))
    previous = np.full(len(frame), len(frame), dtype=np.int64)
    continues = offset > 0
    previous[position[continues]] = position[np.flatnonzero(continues) - 1]
    bounds = np.searchsorted(frame[by_frame], np.arange(n + 1))
    return Candidates(frame[by_frame], row[by_frame], previous, bounds)


def _running_max_by_group(values, group):
    """The running maximum of ``values (N,)`` within each run of equal ``group (N,)`` ids
    (ascending)."""
    offset = group.astype(np.float64) * (float(values.max()) - float(values.min()) + 1.0)
    return (np.maximum.accumulate(values + offset) - offset).astype(values.dtype)


def emissions(model, z, candidates, prior=None, prior_columns=None, prior_weight=0.0):
    """Each candidate's emission ``(N,) float64``: ``|z_t - Z_r|`` plus ``prior_weight`` times
    the mean angle (rad) between its stored pose and ``prior[t]`` over ``prior_columns``
    (float32 arithmetic, in blocks of :data:`EMISSION_BLOCK` candidates; the angle of cosine
    ``c`` of the half angle by :func:`angle_of_cosine`)."""
    features = model.features_
    queries = np.asarray(z, dtype=np.float32)
    use_prior = prior is not None and prior_weight > 0.0
    if use_prior:
        columns = np.arange(prior.shape[1]) if prior_columns is None else prior_columns
        stored = unit_planes(model, columns)
        wanted = planes_of(np.asarray(prior[:, columns], dtype=np.float32))
        weight = np.float32(prior_weight / stored.shape[2])
    out = np.empty(len(candidates.frame))
    for start in range(0, len(out), EMISSION_BLOCK):
        frame = candidates.frame[start:start + EMISSION_BLOCK]
        row = candidates.row[start:start + EMISSION_BLOCK]
        diff = features[row] - queries[frame]
        cost = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        if use_prior:
            poses, reference = stored[row], wanted[frame]
            cosines = poses[:, 0] * reference[:, 0]
            for k in range(1, 4):
                cosines += poses[:, k] * reference[:, k]
            cost += weight * np.add.reduce(angle_of_cosine(np.abs(cosines)), axis=1)
        out[start:start + len(row)] = cost
    return out


def angle_of_cosine(c):
    """The rotation angle (rad) ``2 arccos(c)`` of quaternions whose ``|w|`` against another is
    ``c`` in [0, 1] (values above 1 count as 1), by the series ``arccos(1 - x) = sqrt(2 x) (1 +
    x / 12 + 3 x^2 / 160)``: within 0.8 % of the exact angle (at 180 deg), within 0.01 % below
    90 deg, a sixth of ``arccos``' cost."""
    x = np.maximum(1.0 - c, 0.0, dtype=c.dtype)
    return 2.0 * np.sqrt(2.0 * x) * (1.0 + x * (1.0 / 12.0 + x * (3.0 / 160.0)))


def planes_of(poses):
    """Poses ``(n, 4J)`` as planes ``(n, 4, J)`` (w, x, y, z of every joint each in a row):
    contiguous rows for the four products of a dot product."""
    return np.ascontiguousarray(poses.reshape(len(poses), -1, 4).transpose(0, 2, 1))


def unit_planes(model, columns):
    """The model's stored poses ``q_`` at pose-vector ``columns``, each joint normalized, as
    float32 :func:`planes_of` ``(n, 4, J)``; kept on the model for the same columns and ``q_``."""
    cached = model.__dict__.get("_unit_planes")
    if cached is not None and cached[0] is model.q_ and np.array_equal(cached[1], columns):
        return cached[2]
    joints = model.q_[:, columns].astype(np.float32).reshape(len(model.q_), -1, 4)
    joints /= np.sqrt(np.einsum("njk,njk->nj", joints, joints))[..., None]
    planes = planes_of(joints.reshape(len(joints), -1))
    model._unit_planes = (model.q_, np.array(columns), planes)
    return planes


smallest = np.minimum.reduce


def best_path_costs(candidates, costs, n, switch_cost):
    """Min-sum forward-backward over the candidates: the cost ``(N,) float64`` of the cheapest
    path through each (its emissions summed over every frame of the take, plus ``switch_cost``
    at each frame where it leaves its track)."""
    count = len(costs)
    previous = candidates.previous
    following = np.full(count + 1, count, dtype=np.int64)
    starts = previous < count
    following[previous[starts]] = np.flatnonzero(starts)
    padded = np.append(costs, np.inf)
    forward = np.full(count + 1, np.inf)  # cheapest path up to and through the candidate
    backward = np.full(count + 1, np.inf)  # cheapest path from the candidate on, its own cost in
    bounds = candidates.bounds.tolist()
    _sweep(forward, range(n), previous, bounds, padded, switch_cost)
    _sweep(backward, range(n - 1, -1, -1), following, bounds, padded, switch_cost)
    return forward[:count] + backward[:count] - costs


def _sweep(total, frames, links, bounds, padded, switch_cost):
    """One pass of :func:`best_path_costs` over ``frames`` in their order: each candidate's
    ``total`` becomes its emission ``padded`` plus the cheaper of going on from its ``links``
    neighbour (the candidate of the frame before on its track) and switching from the cheapest
    candidate of that frame (``switch_cost`` more); ``bounds``: each frame's candidate range."""
    best = -switch_cost
    for t in frames:
        lo, hi = bounds[t], bounds[t + 1]
        if lo == hi:
            continue
        value = total[links[lo:hi]]
        np.minimum(value, best + switch_cost, out=value)
        value += padded[lo:hi]
        total[lo:hi] = value
        best = smallest(value)


def cheapest(candidates, totals, n, n_blend, temperature):
    """Each frame's ``n_blend`` candidates of cheapest path -> ``(rows (n, m) int64, weights
    (n, m) float64)``, cheapest first (ties by row), weights ``1 / (total - cheapest +
    temperature)`` normalized; unused slots row 0, weight 0. Every frame has a candidate."""
    counts = np.diff(candidates.bounds)
    width = int(counts.max())
    slot = np.arange(len(totals)) - np.repeat(candidates.bounds[:-1], counts)
    padded = np.full((n, width), np.inf)
    padded[candidates.frame, slot] = totals
    keep = min(n_blend, width)
    picked = np.argpartition(padded, keep - 1, axis=1)[:, :keep] if keep < width else \
        np.broadcast_to(np.arange(width), (n, width))
    index = candidates.bounds[:-1, None] + picked
    valid = picked < counts[:, None]
    index = np.where(valid, index, candidates.bounds[:-1, None])
    total = np.where(valid, totals[index], np.inf)
    row = candidates.row[index]
    order = np.lexsort((row, total), axis=1)
    total = np.take_along_axis(total, order, axis=1)
    row = np.take_along_axis(row, order, axis=1)
    valid = np.isfinite(total)
    weights = np.where(valid, 1.0 / (total - total[:, :1] + temperature), 0.0)
    weights /= weights.sum(axis=1, keepdims=True)
    rows = np.zeros((n, n_blend), dtype=np.int64)
    rows[:, :keep] = np.where(valid, row, 0)
    out = np.zeros((n, n_blend))
    out[:, :keep] = weights
    return rows, out


def blend_rows(model, rows, weights):
    """The stored poses of ``rows (n, m)`` blended with ``weights (n, m)`` joint by joint,
    each flipped into the first one's hemisphere, renormalized -> ``(n, 4J) float64``."""
    joints = model.q_[rows].astype(np.float64).reshape(rows.shape + (-1, 4))
    signs = np.where(quat.dots(joints, joints[:, :1]) < 0.0, -weights[..., None],
                     weights[..., None])
    blended = np.einsum("nmj,nmjc->njc", signs, joints)
    blended /= np.sqrt(quat.dots(blended, blended))[..., None]
    return blended.reshape(len(rows), -1)
