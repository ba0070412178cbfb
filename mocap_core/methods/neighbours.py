"""Nearest-neighbour search over database features (``knn``, ``wknn``, ``match``, ``parts``), and
the one inverse-distance weighting of the neighbours found.

Two indexes, numpy only at runtime, one answer rule: the k rows of the searched candidates
nearest a query by their float64 squared distance (computed row by row, the same numbers
whatever the batch), ties broken by row index.

- :class:`NeighbourIndex` searches every row (brute force; scipy's ``cKDTree`` when importable
  and asked for, faster in few dimensions only);
- :class:`ListIndex` searches the inverted lists of a coarse quantizer (:func:`coarse_lists`:
  the rows grouped by their nearest k-means centroid, each list at least ``min_rows`` rows): a
  query reads only its ``probe`` nearest lists, so its cost grows with the list sizes, not with
  the database. Approximate: a neighbour in a list not probed is missed (``scripts/bench_index.py``
  measures the recall).

Both score candidates with one float32 matrix product, keep every candidate within twice a
bound on the float32 rounding error of the k-th smallest score (:func:`score_errors`), and rank
those by the exact float64 distances: so a query alone (``query``, the live step) and the same
query among many (``query_many``, offline synthesis) return identical rows and distances,
whatever matrix kernel BLAS picks for either.
"""

import math

import numpy as np

#: Rows per block in batch queries (bounds the temporary score matrices: ~2**22 scores).
BLOCK_SCORES = 2 ** 22
#: Nearest lists whose k-th smallest score bounds a batch query's answer before the others are
#: read (:meth:`ListIndex.query_many`).
BOUNDING_LISTS = 3
#: Queries per block of :meth:`ListIndex.query_many` and of :meth:`ListIndex.scored_many`
#: (each block reads every list once: the fewer blocks, the fewer numpy calls).
QUERY_BLOCK = 2048
SCORED_BLOCK = 8192
#: Distance (standardized units) at or below which a neighbour counts as an exact match.
EXACT_MATCH_DISTANCE = 1e-6
#: k-means iterations and subsample (rows per list) of :func:`coarse_lists`.
KMEANS_ITERATIONS = 20
KMEANS_ROWS_PER_LIST = 32
#: Lists larger than this many times the mean list are split (:func:`coarse_lists`).
LARGEST_LIST = 3.0
SPLIT_ROUNDS = 6


class NeighbourIndex:
    """The k nearest rows (Euclidean) of ``points (n, d)`` to query vectors, by brute force.

    ``use_kdtree``: build a scipy ``cKDTree`` if scipy is importable (else numpy, identical
    results unless more than ``KDTREE_EXTRA`` rows tie at the k-th distance). ``backend`` says
    which one is in use (``"kdtree"`` or ``"numpy"``).
    """

    #: Extra rows the kd-tree shortlists beyond k before the exact float64 ranking.
    KDTREE_EXTRA = 4

    def __init__(self, points, use_kdtree=False):
        self.source = points
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        if self.points.ndim != 2 or len(self.points) == 0:
            raise ValueError(f"expected a non-empty (n, d) array of points, "
                             f"got {self.points.shape}")
        self._scores = ScoreRows(self.points)
        self._tree = _kdtree(self.points) if use_kdtree else None
        self.backend = "numpy" if self._tree is None else "kdtree"

    def __len__(self):
        return len(self.points)

    def query(self, x, k):
        """``(indices (k,) int64, distances (k,) float64)`` of the k rows nearest ``x (d,)``,
        nearest first (``k`` is capped at the number of points)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if self._tree is not None:
            rows, distances = self.query_many(x[None, :], k)
            return rows[0], distances[0]
        k = min(int(k), len(self.points))
        columns = within_margin_of(self._scores.of_one(x, 0, len(self.points)),
                                   self._scores.error_of(x), k)
        return exact_nearest_of(x, self.points, columns, k)

    def scored_many(self, queries, k, probe=None):
        """``(b, k) int64``: the k nearest rows of each of ``queries (b, d)`` (brute force has
        no lists to probe: :meth:`query_many`'s rows, nearest first)."""
        return self.query_many(queries, k)[0]

    def query_many(self, queries, k):
        """``(indices (b, k) int64, distances (b, k) float64)`` for ``queries (b, d)``; row i
        equals ``query(queries[i], k)``."""
        queries = np.asarray(queries, dtype=np.float64).reshape(-1, self.points.shape[1])
        k = min(int(k), len(self.points))
        indices = np.empty((len(queries), k), dtype=np.int64)
        distances = np.empty((len(queries), k))
        block = max(1, BLOCK_SCORES // len(self.points))
        for start in range(0, len(queries), block):
            part = queries[start:start + block]
            if self._tree is not None:
                _, rows = self._tree.query(part, k=min(k + self.KDTREE_EXTRA, len(self.points)))
                rows = rows.reshape(len(part), -1)
                valid = np.ones(rows.shape, dtype=bool)
            else:
                columns, valid = within_margin(
                    self._scores.of(self._scores.augmented(part), 0, len(self.points)),
                    self._scores.errors(part), k)
                rows = columns
            found = exact_nearest(part, self.points, rows, valid, k)
            indices[start:start + block], distances[start:start + block] = found
        return indices, distances


class ListIndex:
    """Approximate k nearest rows of ``points (n, d)`` through inverted lists.

    ``centroids (L, d)``, ``order (n,) int64`` (the rows list after list) and ``starts (L + 1,)
    int64`` (list l holds ``order[starts[l]:starts[l + 1]]``) come from :func:`coarse_lists`;
    ``probe``: lists read per query (its nearest centroids). ``k`` may not exceed the smallest
    list (``min_rows``), so the lists read always hold k rows. Adjacent lists read by a query
    are scored in one matrix product (:func:`coarse_lists` orders the lists so that near lists
    are often adjacent).
    """

    backend = "lists"

    def __init__(self, points, centroids, order, starts, probe):
        self.source = points
        self.points = np.asarray(points)
        self.order = np.asarray(order, dtype=np.int64)
        self.starts = np.asarray(starts, dtype=np.int64)
        self.centroids = np.ascontiguousarray(centroids, dtype=np.float64)
        self.probe = min(int(probe), len(self.centroids))
        self.min_rows = int(np.diff(self.starts).min())
        self._scores = ScoreRows(self.points[self.order])
        self._centroid_scores = ScoreRows(self.centroids, dtype=np.float64)
        self._bounds = self.starts.tolist()

    def __len__(self):
        return len(self.points)

    def query(self, x, k):
        """``(indices (k,) int64, distances (k,) float64)`` of the k rows nearest ``x (d,)``
        among the ``probe`` lists nearest it, nearest first (the live path: few numpy calls)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        k = self._checked_k(k)
        spans = _runs(self._nearest_lists_of(x), self._bounds)
        augmented = self._scores.augmented(x)
        scores = np.concatenate([self._scores.of_one(augmented, start, stop, True)
                                 for start, stop in spans])
        order = np.concatenate([self.order[start:stop] for start, stop in spans])
        columns = within_margin_of(scores, self._scores.error_of(x), k)
        return exact_nearest_of(x, self.points, order[columns], k)

    def _nearest_lists_of(self, x):
        """The set of :meth:`nearest_lists` of one query ``x (d,)`` -> ``(probe,) int64``."""
        scores = self._centroid_scores.of_one(x, 0, len(self.centroids))
        columns = within_margin_of(scores, self._centroid_scores.error_of(x), self.probe)
        if len(columns) == self.probe:  # no tie within the margin: these are the nearest
            return columns
        return exact_nearest_of(x, self.centroids, columns, self.probe)[0]

    def query_many(self, queries, k):
        """``(indices (b, k) int64, distances (b, k) float64)`` for ``queries (b, d)``: row i
        equals ``query(queries[i], k)``. Each list is scored once against every query that
        probes it (one matrix product per list)."""
        queries = np.asarray(queries, dtype=np.float64).reshape(-1, self.centroids.shape[1])
        k = self._checked_k(k)
        indices = np.empty((len(queries), k), dtype=np.int64)
        distances = np.empty((len(queries), k))
        for start in range(0, len(queries), QUERY_BLOCK):
            found = self._query_block(queries[start:start + QUERY_BLOCK], k)
            indices[start:start + QUERY_BLOCK], distances[start:start + QUERY_BLOCK] = found
        return indices, distances

    def _query_block(self, queries, k):
        """:meth:`query_many` of a block of queries: the k-th smallest score in each query's
        :data:`BOUNDING_LISTS` nearest lists bounds its answer (those lists are among the ones
        read), so every probed list keeps only the rows scoring under the bound (plus the error
        margin)."""
        errors = self._scores.errors(queries)
        lists = self.nearest_lists(queries)
        augmented = self._scores.augmented(queries)
        first = lists[:, :BOUNDING_LISTS]
        smallest = np.empty(first.shape + (k,), dtype=self._scores.dtype)
        for i, who, slots in _askers(first):
            scores = self._list_scores(augmented[who], i)
            smallest[who, slots] = np.partition(scores, k - 1, axis=1)[:, :k]
        bound = np.partition(smallest.reshape(len(queries), -1), k - 1, axis=1)[:, k - 1]
        limit = bound + 2.0 * errors
        found_query, found_position, found_score = [], [], []
        for i, who, _ in _askers(lists):
            scores = self._list_scores(augmented[who], i)
            rows, columns = np.nonzero(scores <= limit[who][:, None])
            found_query.append(who[rows])
            found_position.append(self.starts[i] + columns)
            found_score.append(scores[rows, columns])
        positions, valid = _smallest_per_query(
            np.concatenate(found_query), np.concatenate(found_position),
            np.concatenate(found_score), errors, k)
        return exact_nearest(queries, self.points, self.order[positions], valid, k)

    def _list_scores(self, queries, i):
        """Scores ``(b, rows of list i)`` of list ``i``'s rows against the augmented ``queries
        (b, d + 1)`` (:meth:`ScoreRows.augmented`)."""
        return self._scores.of(queries, self.starts[i], self.starts[i + 1])

    def nearest_lists(self, queries, probe=None):
        """The ``probe`` lists ``(b, probe) int64`` (None: the index's ``probe``) whose
        centroids are nearest each of ``queries (b, d)`` (exact float64 ranking, ties by list
        index)."""
        probe = self.probe if probe is None else min(int(probe), len(self.centroids))
        scores = self._centroid_scores.of(self._centroid_scores.augmented(queries), 0,
                                          len(self.centroids))
        columns, valid = within_margin(scores, self._centroid_scores.errors(queries), probe)
        return exact_nearest(queries, self.centroids, columns, valid, probe)[0]

    def scored_many(self, queries, k, probe=None):
        """``(b, k) int64``: for each of ``queries (b, d)`` the k rows of smallest float32
        score among its ``probe`` nearest lists (None: the index's ``probe``), in no particular
        order. The whole-take solve's search: one product per list and block of queries, no
        exact re-ranking, so faster than :meth:`query_many` but not its answer (rows whose
        distances differ by less than the float32 rounding may swap); the same queries give
        the same rows."""
        queries = np.asarray(queries, dtype=np.float64).reshape(-1, self.centroids.shape[1])
        k = self._checked_k(k)
        out = np.empty((len(queries), k), dtype=np.int64)
        for start in range(0, len(queries), SCORED_BLOCK):
            block = queries[start:start + SCORED_BLOCK]
            lists = self.nearest_lists(block, probe)
            augmented = self._scores.augmented(block)
            scores = np.empty(lists.shape + (k,), dtype=self._scores.dtype)
            rows = np.empty(lists.shape + (k,), dtype=np.int64)
            for i, who, slots in _askers(lists):
                list_scores = self._list_scores(augmented[who], i)
                best = np.argpartition(list_scores, k - 1, axis=1)[:, :k]
                scores[who, slots] = np.take_along_axis(list_scores, best, axis=1)
                rows[who, slots] = self.order[self.starts[i] + best]
            flat_scores, flat_rows = scores.reshape(len(block), -1), rows.reshape(len(block), -1)
            best = np.argpartition(flat_scores, k - 1, axis=1)[:, :k]
            out[start:start + len(block)] = np.take_along_axis(flat_rows, best, axis=1)
        return out

    def _checked_k(self, k):
        if int(k) > self.min_rows:
            raise ValueError(f"k = {k} exceeds the smallest list ({self.min_rows} rows)")
        return int(k)


class ScoreRows:
    """Float32 (or float64) scores ``|p|^2 - 2 p.x`` of the rows p of ``points (n, d)`` against
    queries x: their order is the order of the squared distances, and :meth:`errors` bounds how
    far they are from the exact values. Each score is one dot product of ``[-2 p, |p|^2]`` with
    ``[x, 1]`` (``rows (n, d + 1)``)."""

    def __init__(self, points, dtype=np.float32):
        points = np.asarray(points)
        self.dtype = np.dtype(dtype)
        squared = np.einsum("ij,ij->i", points, points, dtype=np.float64)  # approximate use only
        self.rows = np.empty((len(points), points.shape[1] + 1), dtype=dtype)
        np.multiply(points, -2.0, out=self.rows[:, :-1])  # exact scaling
        self.rows[:, -1] = squared
        self._max_norm = float(np.sqrt(squared.max())) if len(squared) else 0.0
        self._unit = (points.shape[1] + 8) * np.finfo(self.dtype).eps

    def augmented(self, queries):
        """``[queries, 1]`` ``(..., d + 1)`` in this dtype."""
        queries = np.asarray(queries)
        out = np.ones(queries.shape[:-1] + (queries.shape[-1] + 1,), dtype=self.dtype)
        out[..., :-1] = queries
        return out

    def of(self, queries, start, stop):
        """Scores ``(b, stop - start)`` of rows ``start:stop`` against the :meth:`augmented`
        ``queries (b, d + 1)``."""
        return queries @ self.rows[start:stop].T

    def of_one(self, x, start, stop, augmented=False):
        """Scores ``(stop - start,)`` of rows ``start:stop`` against one query ``x (d,)`` (or
        its :meth:`augmented` ``(d + 1,)``). Not through BLAS: its matrix-vector product runs
        on several threads from about 9,000 numbers on, which costs more than it saves for one
        query, the more so on a busy machine."""
        x = x if augmented else self.augmented(x)
        return np.einsum("ij,j->i", self.rows[start:stop], x)

    def error_of(self, x):
        """:meth:`errors` of one query ``x (d,)`` (a float)."""
        return 2.0 * self._unit * (self._max_norm + math.sqrt(float(x @ x))) ** 2

    def errors(self, queries):
        """``(b,)`` bounds on ``|score - (|p - x|^2 - |x|^2)|`` over every row, for each of
        ``queries (b, d)`` (float rounding of the query, the norms, the product and the exact
        float64 distance: twice the textbook bound ``(d + 8) eps (|p| + |x|)^2``)."""
        x_norms = np.sqrt(np.add.reduce(queries * queries, axis=-1))
        return 2.0 * self._unit * (self._max_norm + x_norms) ** 2


def within_margin(scores, errors, k):
    """The columns ``(b, w) int64`` of each row of ``scores (b, m)`` that lie within ``2 *
    errors (b,)`` of the row's k-th smallest score, and ``valid (b, w) bool`` (False for the
    padding of rows with fewer such columns). When each score is within its row's error of an
    exact value, these columns hold every column of the k smallest exact values."""
    b, m = scores.shape
    k = min(int(k), m)
    limit = np.partition(scores, k - 1, axis=1)[:, k - 1] + 2.0 * errors
    inside = scores <= limit[:, None]
    width = max(k, int(inside.sum(axis=1).max()))  # k: rows of NaN scores get k invalid
    if width >= m:
        return np.broadcast_to(np.arange(m), (b, m)), inside
    return _padded(*np.nonzero(inside), b, width)


def within_margin_of(scores, error, k):
    """:func:`within_margin` of one row of ``scores (m,)`` -> the columns ``(w,) int64``."""
    k = min(int(k), len(scores))
    limit = np.partition(scores, k - 1)[k - 1] + 2.0 * error
    columns = np.flatnonzero(scores <= limit)
    return columns if len(columns) >= k else np.argpartition(scores, k - 1)[:k]


def squared_distances_of(points, rows, queries):
    """Squared float64 distances ``(...)`` between ``points[rows] (..., d)`` and ``queries``
    (broadcast to them), each from its own point and query, summed along d in numpy's own order
    (the same numbers alone or in a batch). The points are widened to float64 before the
    difference: float32 minus float64 costs numpy a buffered cast, 2-3 times slower."""
    diff = points[rows].astype(np.float64, copy=False)
    diff -= queries
    diff *= diff
    return np.add.reduce(diff, axis=-1)


def exact_nearest_of(x, points, rows, k):
    """:func:`exact_nearest` of one query ``x (d,)`` and its candidate ``rows (w,)`` -> ``(indices
    (k,) int64, distances (k,) float64)``: the same numbers as in a batch."""
    squared = squared_distances_of(points, rows, x)
    best = np.lexsort((rows, squared))[:k]
    return rows[best], np.sqrt(squared[best])


def exact_nearest(queries, points, rows, valid, k):
    """The k nearest of the candidate ``rows (b, w)`` (global indices into ``points``; only
    where ``valid``) to ``queries (b, d)`` by float64 squared distance, ties by row ->
    ``(indices (b, k) int64, distances (b, k) float64)``. Each distance is computed from its own
    row and query only, so a query gets the same numbers alone or in a batch."""
    rows = np.asarray(rows, dtype=np.int64)
    squared = squared_distances_of(points, rows, queries[:, None, :])
    squared[~valid] = np.inf
    best = np.lexsort((rows, squared), axis=-1)[:, :k]
    return (np.take_along_axis(rows, best, axis=1),
            np.sqrt(np.take_along_axis(squared, best, axis=1)))


def _runs(lists, bounds):
    """The row spans ``[(start, stop)]`` of ``lists (p,)``, adjacent lists merged into one span
    (``bounds``: the list bounds, ``starts`` as a Python list)."""
    spans = []
    previous = -2
    for i in sorted(lists.tolist()):
        if i == previous + 1:
            spans[-1][1] = bounds[i + 1]
        else:
            spans.append([bounds[i], bounds[i + 1]])
        previous = i
    return spans


def _askers(lists):
    """``(list, queries (r,) int64, slots (r,) int64)`` for each list named in ``lists (b,
    p)``: the queries (rows) that read it, in order, and where it stands in each one's row."""
    flat = lists.reshape(-1)
    by_list = np.argsort(flat, kind="stable")
    asking = np.repeat(np.arange(len(lists)), lists.shape[1])[by_list]
    slots = np.tile(np.arange(lists.shape[1]), len(lists))[by_list]
    bounds = np.flatnonzero(np.diff(flat[by_list])) + 1
    for group in np.split(np.arange(len(flat)), bounds):
        yield int(flat[by_list[group[0]]]), asking[group], slots[group]


def _smallest_per_query(query, position, score, errors, k):
    """Of candidates given as flat ``(query, position, score)`` triples (every query of
    ``errors (b,)`` with at least k), those within ``2 * errors`` of their query's k-th smallest
    score -> ``(positions (b, w) int64, valid (b, w) bool)``, one row per query."""
    by_query = np.lexsort((score, query))
    query, position, score = query[by_query], position[by_query], score[by_query]
    counts = np.bincount(query, minlength=len(errors))
    limit = score[np.cumsum(counts) - counts + k - 1] + 2.0 * errors
    keep = score <= limit[query]
    return _padded(query[keep], position[keep], len(errors))


def _padded(rows, values, n_rows, width=0):
    """Flat ``values (N,) int64`` of ``rows (N,)`` (ascending) -> ``(padded (n_rows, w) int64,
    valid (n_rows, w) bool)``: each row's values in order, then padding (w: the most values of
    a row, at least ``width``)."""
    counts = np.bincount(rows, minlength=n_rows)
    slot = np.arange(len(rows)) - np.repeat(np.cumsum(counts) - counts, counts)
    padded = np.zeros((n_rows, max(width, int(counts.max()))), dtype=np.int64)
    valid = np.zeros(padded.shape, dtype=bool)
    padded[rows, slot] = values
    valid[rows, slot] = True
    return padded, valid


def coarse_lists(points, n_lists, min_rows, seed=0):
    """The inverted lists of :class:`ListIndex` over ``points (n, d)`` (fit time; scikit-learn's
    k-means on a subsample of ``KMEANS_ROWS_PER_LIST * n_lists`` rows) -> ``(centroids (L, d)
    float32, order (n,) int64, starts (L + 1,) int64)``. Each row goes to its nearest centroid;
    lists over :data:`LARGEST_LIST` times the mean size are split in two (k-means of their
    rows; frames of dense motion, standing and walking, are where most queries land), lists
    under ``min_rows`` rows are dissolved into their rows' next nearest lists (the largest list
    has at least ``n / L >= min_rows`` rows, so one survives)."""
    from sklearn.cluster import KMeans

    points = np.asarray(points, dtype=np.float32)
    n_lists = max(1, min(int(n_lists), len(points) // max(1, int(min_rows))))
    rng = np.random.default_rng(seed)
    sample = points[np.sort(rng.permutation(len(points))[:KMEANS_ROWS_PER_LIST * n_lists])]
    centroids = KMeans(n_lists, n_init=1, max_iter=KMEANS_ITERATIONS,
                       random_state=seed).fit(sample).cluster_centers_.astype(np.float32)
    centroids = _split_large(points, centroids, seed)
    labels = nearest_centroids(points, centroids)
    sizes = np.bincount(labels, minlength=len(centroids))
    if sizes.min() < min_rows:  # rows of the other lists stay where they are: one pass
        centroids = centroids[sizes >= min_rows]
    centroids = centroids[_chained(centroids)]
    labels = nearest_centroids(points, centroids)
    sizes = np.bincount(labels, minlength=len(centroids))
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    return centroids, order.astype(np.int64), starts


def _split_large(points, centroids, seed):
    """``centroids`` with every list over :data:`LARGEST_LIST` times the mean size split in
    two, in at most :data:`SPLIT_ROUNDS` rounds (each list at most once per round)."""
    from sklearn.cluster import KMeans

    limit = LARGEST_LIST * len(points) / len(centroids)
    for _ in range(SPLIT_ROUNDS):
        labels = nearest_centroids(points, centroids)
        large = np.flatnonzero(np.bincount(labels, minlength=len(centroids)) > limit)
        if not len(large):
            break
        halves = [KMeans(2, n_init=1, max_iter=KMEANS_ITERATIONS, random_state=seed).fit(
            points[labels == i]).cluster_centers_.astype(np.float32) for i in large]
        centroids = np.concatenate([np.delete(centroids, large, axis=0), *halves])
    return centroids


def _chained(centroids):
    """An order ``(L,) int64`` of ``centroids (L, d)`` in which each is followed by its nearest
    one not yet placed (a greedy chain from an end of their first principal axis): lists near
    each other in feature space lie next to each other in the index, so the lists a query reads
    form fewer runs of adjacent rows, each scored in one matrix product (measured on the
    embedded takes: 10 runs for 20 lists read, 16 in k-means order)."""
    points = np.asarray(centroids, dtype=np.float64)
    centered = points - points.mean(axis=0)
    squared = np.add.reduce(points * points, axis=1)
    distances = squared[:, None] + squared[None, :] - 2.0 * points @ points.T
    current = int(np.argmin(centered @ np.linalg.svd(centered, full_matrices=False)[2][0]))
    order = [current]
    distances[:, current] = np.inf
    for _ in range(len(points) - 1):
        current = int(np.argmin(distances[current]))
        order.append(current)
        distances[:, current] = np.inf
    return np.array(order, dtype=np.int64)


def nearest_centroids(points, centroids):
    """Index ``(n,) int64`` of the nearest of ``centroids (L, d)`` to each of ``points (n, d)``."""
    scores = ScoreRows(centroids, dtype=np.float64)
    block = max(1, BLOCK_SCORES // len(centroids))
    return np.concatenate([np.argmin(scores.of(scores.augmented(points[start:start + block]),
                                               0, len(centroids)), axis=1)
                           for start in range(0, len(points), block)])


def check_lists(order, starts, n_rows):
    """ValueError unless ``order`` is a permutation of ``n_rows`` rows and ``starts`` its
    non-decreasing list bounds from 0 to ``n_rows``."""
    if len(order) != n_rows or not np.array_equal(np.bincount(order, minlength=n_rows),
                                                  np.ones(n_rows, dtype=np.int64)):
        raise ValueError("the list order is not a permutation of the rows")
    if starts[0] != 0 or starts[-1] != n_rows or np.any(np.diff(starts) < 0):
        raise ValueError(f"list bounds must rise from 0 to {n_rows}")


class SearchIndex:
    """Mixin of the models that search one learned array for nearest neighbours: ``searched``
    names it (``"features"`` for the attribute ``features_``)."""

    searched = None

    def neighbour_index(self, use_kdtree=False):
        """The (cached) :class:`NeighbourIndex` of the searched array: numpy brute force, or
        scipy's kd-tree with ``use_kdtree`` (same results)."""
        backend = "kdtree" if use_kdtree and _kdtree_available() else "numpy"
        return cached_index(self, getattr(self, self.searched + "_"), backend,
                            lambda points: NeighbourIndex(points, use_kdtree=use_kdtree))


def cached_index(model, points, backend, build):
    """The index of ``points`` kept on ``model``, made by ``build(points)`` again only when
    missing, of other points (a new fit or load) or of another ``backend``."""
    cache = model.__dict__.get("_neighbour_index")
    if cache is None or cache.source is not points or cache.backend != backend:
        cache = build(points)
        model._neighbour_index = cache
    return cache


def inverse_distance_weights(distances):
    """Normalized blend weights ``(..., k)`` of neighbour distances ``(..., k)``: ``1 /
    distance``, or, when some neighbour lies within :data:`EXACT_MATCH_DISTANCE`, equal weights
    on those exact matches only."""
    exact = distances <= EXACT_MATCH_DISTANCE
    weights = np.where(exact.any(axis=-1, keepdims=True), exact.astype(np.float64),
                       1.0 / np.maximum(distances, EXACT_MATCH_DISTANCE))
    return weights / weights.sum(axis=-1, keepdims=True)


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
