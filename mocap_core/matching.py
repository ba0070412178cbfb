"""Temporal motion matching (``--method match``), in the spirit of Tautges et al. 2011.

Tautges et al. ("Motion reconstruction using sparse accelerometer data", ACM TOG 2011) track
the performance through the database with an online *lazy neighbourhood graph*: candidate
database frames that continue the previous match are favoured over isolated look-alikes. Here:

- every sensor frame becomes a causal feature window (:mod:`.features`: segment tilt from a
  ~3 Hz low-pass, the scaled dynamic residual, the standardized reading; by default the current
  frame only, ``window`` frames ``stride`` apart otherwise), projected by a PCA learned in
  ``fit`` to ``n_components`` numbers;
- the state is a pool of up to ``n_candidates`` database frames. Each frame every candidate
  advances by one frame within its take (dropped at the take's end) and the ``n_fresh`` nearest
  database windows of the current window join the pool;
- a candidate ``i`` costs ``sum_{h < horizon} decay^h |z_{t-h} - Z_{i-h}|``: the decayed distance
  between the recent input windows and the database frames leading up to ``i`` (clamped at its
  take's start). A candidate whose past follows the input's past wins over one that only matches
  now. The best ``n_candidates`` stay in the pool;
- the output blends the poses of the ``n_blend`` cheapest candidates with weights ``1 / cost``
  (quaternions hemisphere-aligned, renormalized), each taken ``lead`` frames further on in its
  take (clamped at the take's end): the database knows how its motion continues, which makes
  up for the filter's lag without using any future sensor frame; then a causal exponential filter
  ``y_t = (1 - smoothing) x_t + smoothing y_{t-1}`` (``smoothing = 1 - alpha``), applied
  ``smoothing_passes`` times in cascade (:class:`~mocap_core.neighbours.PoseFilter`).

Everything is causal: the output of frame t uses sensor frames up to t only; the exponential
filter delays by ``passes * smoothing / (1 - smoothing)`` frames (the default, three passes of
0.5: 3 frames, 50 ms at 60 Hz; one pass of 0.7: 2.3 frames, 39 ms), which ``lead`` (default 3
frames) offsets: on the validation takes the output best matches the truth 1 frame after it
(0 frames without filter and lead), in cross-validation 2 frames (1 without).
The defaults were chosen on the validation takes and by cross-validation over the non-test
takes (``scripts/tune_methods.py``). Runtime needs numpy only: the neighbour search is numpy
brute force by default (on the 16.9k frames of every embedded take, 40 PCA dimensions, it
measured faster than scipy's ``cKDTree``, which ``use_kdtree=True`` selects, same results:
:class:`~mocap_core.neighbours.NeighbourIndex`).
"""

import numpy as np

from .features import FeatureExtractor, take_ranges
from .model import check_training_data, standardization
from .neighbours import PoseFilter, StepSynthesizer, blend_poses, cached_index
from .synthesis import normalize_pose


class MotionMatchingModel:
    """Online motion matching against the database's feature windows.

    Feature parameters (see :class:`~mocap_core.features.FeatureExtractor`): ``fps`` (Hz),
    ``cutoff_hz`` (Hz), ``dynamic_scale`` (per g), ``raw_scale`` (weight of the standardized
    reading), ``window`` (frames), ``stride`` (frames); ``n_components``: PCA dimensions of a
    window (``None``: no projection).
    Matching: ``n_candidates`` kept, ``n_fresh`` nearest neighbours added per frame,
    ``n_blend`` poses blended, ``decay`` (per frame) and ``horizon`` (frames) of the trajectory
    cost, ``lead`` (frames) ahead in the database for the blended poses; ``smoothing`` in
    ``[0, 1)`` and ``smoothing_passes``: the synthesizer's default exponential filter
    (:class:`~mocap_core.neighbours.PoseFilter`); ``sensor_weights``: ``(S,)`` weight of each
    sensor's features in the PCA and the distances (``None``: all 1), folded into
    ``feature_mean_`` and ``projection_``.
    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``feature_mean_`` (D,) and ``projection_``
    (D, d) of the PCA; ``features_ (n, d) float32`` projected database windows; ``q_ (n, 4K)
    float32`` unit poses; ``next_ (n,)`` following frame in the take (-1 at its end);
    ``take_start_``, ``take_end_ (n,)`` first and last frame of the take; ``n_channels_``;
    ``n_outputs_``.
    """

    method = "match"

    def __init__(self, fps=60.0, cutoff_hz=3.0, dynamic_scale=1.0, raw_scale=1.0, window=1,
                 stride=2, n_components=40, n_candidates=30, n_fresh=20, n_blend=15, decay=0.5,
                 horizon=4, lead=3, smoothing=0.5, smoothing_passes=3, sensor_weights=None):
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
        self.lead = lead
        self.smoothing = smoothing
        self.smoothing_passes = smoothing_passes
        self.sensor_weights = sensor_weights

    def get_params(self):
        """Constructor parameters as a dict (JSON-ready)."""
        return {name: getattr(self, name) for name in (
            "fps", "cutoff_hz", "dynamic_scale", "raw_scale", "window", "stride", "n_components",
            "n_candidates", "n_fresh", "n_blend", "decay", "horizon", "lead", "smoothing",
            "smoothing_passes", "sensor_weights")}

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
        c, q = check_training_data(c, q)
        self.c_mean_, self.c_scale_ = standardization(c)
        windows = self.extractor().transform(c, takes)
        self.feature_mean_ = windows.mean(axis=0)
        weights = self._column_weights(windows.shape[1], c.shape[1] // 3)
        self.projection_ = weights[:, None] * _pca_projection(
            (windows - self.feature_mean_) * weights, self.n_components)
        self.features_ = ((windows - self.feature_mean_) @ self.projection_).astype(np.float32)
        self.q_ = normalize_pose(q).astype(np.float32)
        self.next_, self.take_start_, self.take_end_ = _take_links(len(c), takes)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self._index = None
        return self

    def _column_weights(self, n_columns, n_sensors):
        """``(n_columns,)`` weight of each feature-window column: its sensor's entry of
        ``sensor_weights`` (windows hold blocks of 3 numbers per sensor, sensors in order)."""
        if self.sensor_weights is None:
            return np.ones(n_columns)
        weights = np.asarray(self.sensor_weights, dtype=np.float64)
        if weights.shape != (n_sensors,):
            raise ValueError(f"sensor_weights has {weights.size} entries for {n_sensors} sensors")
        return np.tile(np.repeat(weights, 3), n_columns // (3 * n_sensors))

    def predict(self, c, takes=None):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, matched take by take
        (``takes (n,)`` ids, ``None``: one take) without the exponential filter. Pure."""
        c = np.asarray(c)
        out = np.empty((len(c), self.n_outputs_))
        for start, stop in take_ranges(len(c), takes):
            out[start:stop] = self.synthesizer(smoothing=0.0).run(c[start:stop])
        return out

    def synthesizer(self, smoothing=None, use_kdtree=False):
        """A :class:`MatchingSynthesizer`; ``smoothing`` ``None`` takes the model's default."""
        return MatchingSynthesizer(self, smoothing=smoothing, use_kdtree=use_kdtree)

    def neighbour_index(self, use_kdtree=False):
        """The (cached) :class:`~mocap_core.neighbours.NeighbourIndex` of the database windows."""
        return cached_index(self, self.features_, use_kdtree)

    def to_arrays(self):
        """The learned state as plain numeric arrays (for the model file)."""
        return {"features": self.features_, "q": self.q_,
                "take_start": self.take_start_.astype(np.int32), "feature_mean": self.feature_mean_,
                "projection": self.projection_, "c_mean": self.c_mean_, "c_scale": self.c_scale_}

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` output and :meth:`get_params` output."""
        model = cls(**params)
        model.features_ = np.asarray(arrays["features"], dtype=np.float32)
        model.q_ = np.asarray(arrays["q"], dtype=np.float32)
        model.take_start_ = np.asarray(arrays["take_start"], dtype=np.int64)
        model.next_, _, model.take_end_ = _take_links(len(model.take_start_), model.take_start_)
        model.feature_mean_ = np.asarray(arrays["feature_mean"], dtype=np.float64)
        model.projection_ = np.asarray(arrays["projection"], dtype=np.float64)
        model.c_mean_ = np.asarray(arrays["c_mean"], dtype=np.float64)
        model.c_scale_ = np.asarray(arrays["c_scale"], dtype=np.float64)
        model.n_channels_ = len(model.c_mean_)
        model.n_outputs_ = model.q_.shape[1]
        n, d = model.features_.shape
        if (model.q_.shape[0] != n or model.take_start_.shape != (n,)
                or model.projection_.shape[1] != d
                or model.feature_mean_.shape != (model.projection_.shape[0],)
                or model.c_scale_.shape != model.c_mean_.shape):
            raise ValueError(f"inconsistent arrays: features {model.features_.shape}, q "
                             f"{model.q_.shape}, take_start {model.take_start_.shape}, projection "
                             f"{model.projection_.shape}, c_mean {model.c_mean_.shape}")
        model._index = None
        return model


class MatchingSynthesizer(StepSynthesizer):
    """The online matcher of a :class:`MotionMatchingModel` (see the module docstring).

    ``smoothing``: exponential filter weight of the previous output in ``[0, 1)`` (``None``: the
    model's); ``use_kdtree``: scipy's kd-tree for the neighbour search if importable (same
    results; numpy brute force otherwise).
    After each ``step``, ``candidates`` ``(m,) int64`` holds the pool (cheapest first) and
    ``costs`` ``(m,)`` their trajectory costs.
    """

    def __init__(self, model, smoothing=None, use_kdtree=False):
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
        return self._finish(self.filter(self.blended(self.check_frame(c))))

    def blended(self, c):
        """Advance the pool by sensor frame ``c (C,) g`` -> the blended pose ``(4K,) float64``
        before the exponential filter and the renormalization (``step`` without its end)."""
        z = (self._features.step(c) - self.model.feature_mean_) @ self.model.projection_
        self._remember(z)
        self._update_pool(z)
        return self._blend()

    def follow(self, pose):
        """Take ``pose (4K,)`` (unit, float64) as the last output: the next blend's hemisphere
        reference, as after a ``step`` that returned it."""
        self._previous = pose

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
        fresh, _ = self._index.query(z, model.n_fresh, near=advanced)
        pool = np.unique(np.concatenate((advanced, fresh)))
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
        """Blend of the ``n_blend`` cheapest candidates' poses ``lead`` frames on (within their
        takes), weights ``1 / cost``."""
        model = self.model
        best = self.candidates[:model.n_blend]
        weights = 1.0 / (self.costs[:len(best)] + 1e-9)
        shown = np.minimum(best + int(model.lead), model.take_end_[best])
        return blend_poses(model.q_[shown].astype(np.float64), weights / weights.sum(),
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
    """``next (n,) int64`` (the following frame of the same take, -1 at a take's end),
    ``take_start`` and ``take_end (n,) int64`` (the first and last frame of each frame's take)."""
    following = np.arange(1, n + 1, dtype=np.int64)
    start = np.zeros(n, dtype=np.int64)
    end = np.zeros(n, dtype=np.int64)
    for first, stop in take_ranges(n, takes):
        following[stop - 1] = -1
        start[first:stop] = first
        end[first:stop] = stop - 1
    return following, start, end
