"""Temporal motion matching (``--method match``), in the spirit of Tautges et al. 2011.

Tautges et al. ("Motion reconstruction using sparse accelerometer data", ACM TOG 2011) track
the performance through the database with an online *lazy neighbourhood graph*: candidate
database frames that continue the previous match are favoured over isolated look-alikes. Here:

- every sensor frame becomes a causal feature window (:mod:`.features`: segment tilt from a
  ~3 Hz low-pass, the scaled dynamic residual, the last ~0.1 s), projected by a PCA learned in
  ``fit`` to ``n_components`` numbers;
- the state is a pool of up to ``n_candidates`` database frames. Each frame every candidate
  advances by one frame within its take (dropped at the take's end) and the ``n_fresh`` nearest
  database windows of the current window join the pool;
- a candidate ``i`` costs ``sum_{h < horizon} decay^h |z_{t-h} - Z_{i-h}|``: the decayed distance
  between the recent input windows and the database frames leading up to ``i`` (clamped at its
  take's start). A candidate whose past follows the input's past wins over one that only matches
  now. The best ``n_candidates`` stay in the pool;
- the output blends the poses of the ``n_blend`` cheapest candidates with weights ``1 / cost``
  (quaternions hemisphere-aligned, renormalized), then a causal exponential filter
  ``y_t = (1 - smoothing) x_t + smoothing y_{t-1}`` (``smoothing = 1 - alpha``), applied
  ``smoothing_passes`` times in cascade (:class:`~mocap_core.neighbours.PoseFilter`).

Everything is causal: the output of frame t uses sensor frames up to t only; the exponential
filter adds ``passes * smoothing / (1 - smoothing)`` frames of lag (one pass of 0.7: 2.3 frames,
39 ms at 60 Hz).
Runtime needs numpy only (scipy's ``cKDTree`` speeds up the neighbour search when present,
same results: :class:`~mocap_core.neighbours.NeighbourIndex`).
"""

import numpy as np

from .features import FeatureExtractor, take_ranges
from .model import standardization
from .neighbours import NeighbourIndex, PoseFilter, blend_poses
from .synthesis import Synthesizer, normalize_pose


class MotionMatchingModel:
    """Online motion matching against the database's feature windows.

    Feature parameters (see :class:`~mocap_core.features.FeatureExtractor`): ``fps`` (Hz),
    ``cutoff_hz`` (Hz), ``dynamic_scale`` (per g), ``window`` (frames), ``stride`` (frames);
    ``n_components``: PCA dimensions of a window (``None``: no projection).
    Matching: ``n_candidates`` kept, ``n_fresh`` nearest neighbours added per frame,
    ``n_blend`` poses blended, ``decay`` (per frame) and ``horizon`` (frames) of the trajectory
    cost; ``smoothing`` in ``[0, 1)`` and ``smoothing_passes``: the synthesizer's default
    exponential filter (:class:`~mocap_core.neighbours.PoseFilter`).
    """

    method = "match"

    def __init__(self, fps=60.0, cutoff_hz=3.0, dynamic_scale=1.0, raw_scale=1.0, window=1,
                 stride=2, n_components=40, n_candidates=30, n_fresh=20, n_blend=20, decay=0.5,
                 horizon=2, smoothing=0.5, smoothing_passes=3):
        self.fps = fps
        self.cutoff_hz = cutoff_hz
        self.dynamic_scale = dynamic_scale
        self.raw_scale = raw_scale
        self.window = window
        self.stride = stride
        self.n_components = n_components
        self.n_candidates = n_candidates
        self.n_fresh = n_fresh
        self.n_blend = n_blend
        self.decay = decay
        self.horizon = horizon
        self.smoothing = smoothing
        self.smoothing_passes = smoothing_passes

    def get_params(self):
        """Constructor parameters as a dict (JSON-ready)."""
        return {name: getattr(self, name) for name in (
            "fps", "cutoff_hz", "dynamic_scale", "raw_scale", "window", "stride", "n_components",
            "n_candidates", "n_fresh", "n_blend", "decay", "horizon", "smoothing",
            "smoothing_passes")}

    def extractor(self):
        """The :class:`~mocap_core.features.FeatureExtractor` of this model's parameters."""
        return FeatureExtractor(fps=self.fps, cutoff_hz=self.cutoff_hz,
                                dynamic_scale=self.dynamic_scale, window=self.window,
                                stride=self.stride, raw_scale=self.raw_scale,
                                channel_mean=self.c_mean_, channel_scale=self.c_scale_)

    def fit(self, c, q, takes=None):
        """Learn from sensor frames ``c (n, C) float32 g`` and poses ``q (n, 4K)``.

        ``takes (n,)`` int take ids (frames of a take contiguous and in time order; ``None``:
        one take): feature windows and candidate advances stay inside a take.
        """
        c = np.asarray(c, dtype=np.float32)
        q = np.asarray(q, dtype=np.float64)
        if c.ndim != 2 or q.ndim != 2 or len(c) != len(q) or q.shape[1] % 4:
            raise ValueError(f"expected c (n, C) and q (n, 4K) with the same n, got {c.shape} "
                             f"and {q.shape}")
        self.c_mean_, self.c_scale_ = standardization(c)
        windows = self.extractor().transform(c, takes)
        self.feature_mean_ = windows.mean(axis=0)
        self.projection_ = _pca_projection(windows - self.feature_mean_, self.n_components)
        self.features_ = ((windows - self.feature_mean_) @ self.projection_).astype(np.float32)
        self.q_ = normalize_pose(q).astype(np.float32)
        self.next_, self.take_start_ = _take_links(len(c), takes)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self._index = None
        return self

    def predict(self, c, takes=None):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, matched take by take
        (``takes (n,)`` ids, ``None``: one take) without the exponential filter. Pure."""
        c = np.asarray(c)
        out = np.empty((len(c), self.n_outputs_))
        for start, stop in take_ranges(len(c), takes):
            out[start:stop] = self.synthesizer(smoothing=0.0).run(c[start:stop])
        return out

    def synthesizer(self, smoothing=None, use_kdtree=True):
        """A :class:`MatchingSynthesizer`; ``smoothing`` ``None`` takes the model's default."""
        return MatchingSynthesizer(self, smoothing=smoothing, use_kdtree=use_kdtree)

    def neighbour_index(self, use_kdtree=True):
        """The (cached) :class:`~mocap_core.neighbours.NeighbourIndex` of the database windows."""
        cache = getattr(self, "_index", None)
        if cache is None or (cache.backend == "kdtree") != use_kdtree:
            cache = NeighbourIndex(self.features_, use_kdtree=use_kdtree)
            self._index = cache
        return cache

    def to_arrays(self):
        """The learned state as plain numeric arrays (for the model file)."""
        return {"features": self.features_, "q": self.q_, "next": self.next_,
                "take_start": self.take_start_, "feature_mean": self.feature_mean_,
                "projection": self.projection_, "c_mean": self.c_mean_, "c_scale": self.c_scale_}

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` output and :meth:`get_params` output."""
        model = cls(**params)
        model.features_ = np.asarray(arrays["features"], dtype=np.float32)
        model.q_ = np.asarray(arrays["q"], dtype=np.float32)
        model.next_ = np.asarray(arrays["next"], dtype=np.int64)
        model.take_start_ = np.asarray(arrays["take_start"], dtype=np.int64)
        model.feature_mean_ = np.asarray(arrays["feature_mean"], dtype=np.float64)
        model.projection_ = np.asarray(arrays["projection"], dtype=np.float64)
        model.c_mean_ = np.asarray(arrays["c_mean"], dtype=np.float64)
        model.c_scale_ = np.asarray(arrays["c_scale"], dtype=np.float64)
        model.n_channels_ = len(model.c_mean_)
        model.n_outputs_ = model.q_.shape[1]
        model._index = None
        return model


class MatchingSynthesizer(Synthesizer):
    """The online matcher of a :class:`MotionMatchingModel` (see the module docstring).

    ``smoothing``: exponential filter weight of the previous output in ``[0, 1)`` (``None``: the
    model's); ``use_kdtree``: scipy's kd-tree for the neighbour search if importable.
    After each ``step``, ``candidates`` ``(m,) int64`` holds the pool (cheapest first) and
    ``costs`` ``(m,)`` their trajectory costs.
    """

    def __init__(self, model, smoothing=None, use_kdtree=True):
        smoothing = model.smoothing if smoothing is None else smoothing
        self.filter = PoseFilter(smoothing, model.smoothing_passes)
        self._index = model.neighbour_index(use_kdtree)
        self._lags = np.arange(int(model.horizon))
        self._lag_weights = float(model.decay) ** self._lags
        super().__init__(model)

    def reset(self):
        super().reset()
        self.filter.reset()
        self._features = self.model.extractor().stream()
        self._history = np.zeros((len(self._lags), self.model.features_.shape[1]))
        self._count = 0
        self.candidates = np.zeros(0, dtype=np.int64)
        self.costs = np.zeros(0)

    def step(self, c):
        """One sensor frame ``c (C,) g`` -> pose ``(4K,) float64`` unit quaternions."""
        c = np.asarray(c)
        if c.shape != (self.model.n_channels_,):
            raise ValueError(f"expected one sensor frame ({self.model.n_channels_},), "
                             f"got {c.shape}")
        z = (self._features.step(c) - self.model.feature_mean_) @ self.model.projection_
        self._remember(z)
        self._update_pool(z)
        return self._finish(self.filter(self._blend()))

    def run(self, frames):
        """Sensor frames ``(n, C)`` -> poses ``(n, 4K)``: exactly ``step`` in a loop."""
        frames = np.asarray(frames)
        if frames.ndim != 2 or frames.shape[1] != self.model.n_channels_:
            raise ValueError(f"expected sensor frames (n, {self.model.n_channels_}), "
                             f"got {frames.shape}")
        out = np.empty((len(frames), self.model.n_outputs_))
        for i, frame in enumerate(frames):
            out[i] = self.step(frame)
        return out

    def _remember(self, z):
        """Shift the input window history (newest first) and add ``z``."""
        self._history[1:] = self._history[:-1]
        self._history[0] = z
        self._count = min(self._count + 1, len(self._lags))

    def _update_pool(self, z):
        """Advance the pool, add fresh neighbours, score, keep the cheapest."""
        model = self.model
        advanced = model.next_[self.candidates]
        advanced = advanced[advanced >= 0]
        fresh, _ = self._index.query(z, model.n_fresh)
        pool = np.union1d(advanced, fresh)
        costs = self._trajectory_costs(pool)
        keep = np.lexsort((pool, costs))[:model.n_candidates]
        self.candidates = pool[keep]
        self.costs = costs[keep]

    def _trajectory_costs(self, rows):
        """``sum_h decay^h |z_{t-h} - Z_{row-h}|`` over the known history, ``(m,)``."""
        model = self.model
        n = self._count
        past = np.maximum(rows[:, None] - self._lags[None, :n], model.take_start_[rows][:, None])
        diff = model.features_[past] - self._history[None, :n]
        return np.sqrt(np.einsum("mhd,mhd->mh", diff, diff)) @ self._lag_weights[:n]

    def _blend(self):
        """Blend of the ``n_blend`` cheapest candidates' poses, weights ``1 / cost``."""
        best = self.candidates[:self.model.n_blend]
        weights = 1.0 / (self.costs[:len(best)] + 1e-9)
        return blend_poses(self.model.q_[best].astype(np.float64), weights / weights.sum(),
                           reference=self._previous)


def _pca_projection(centered, n_components):
    """``(D, d)`` orthonormal principal axes of ``centered (n, D)`` (``d = min(n_components, D)``;
    ``None``: the identity, no projection)."""
    dims = centered.shape[1]
    if n_components is None or int(n_components) >= dims:
        return np.eye(dims)
    _, _, vt = np.linalg.svd(centered, full_matrices=False)
    return vt[:int(n_components)].T.copy()


def _take_links(n, takes):
    """``next (n,) int64`` (the following frame of the same take, -1 at a take's end) and
    ``take_start (n,) int64`` (the first frame of each frame's take)."""
    following = np.arange(1, n + 1, dtype=np.int64)
    start = np.zeros(n, dtype=np.int64)
    for first, stop in take_ranges(n, takes):
        following[stop - 1] = -1
        start[first:stop] = first
    return following, start
