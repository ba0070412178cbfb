"""Temporal motion matching (``--method match``), in the spirit of Tautges et al. 2011.

Tautges et al. ("Motion reconstruction using sparse accelerometer data", ACM TOG 2011) track
the performance through the database with an online *lazy neighbourhood graph*: candidate
database frames that continue the previous match are favoured over isolated look-alikes. Here:

- every sensor frame becomes a causal feature window (:mod:`.features`: segment tilt from a
  ~3 Hz low-pass, the scaled dynamic residual, the standardized reading; by default the current
  frame only, else entries ``stride`` seconds apart over ``window`` seconds), projected by a PCA
  learned in ``fit`` to ``n_components`` numbers;
- the state is a pool of up to ``n_candidates`` database frames. Each frame every candidate
  advances by one frame within its take (dropped at the take's end) and the ``n_fresh`` nearest
  database windows of the current window join the pool;
- a candidate ``i`` costs ``sum_h w_h |z_{t-h} - Z_{i-h}|`` over the frames ``h`` of the last
  ``horizon`` seconds, ``w_h`` halving every ``decay`` seconds: the decayed distance between the
  recent input windows and the database frames leading up to ``i`` (clamped at its take's
  start). A candidate whose past follows the input's past wins over one that only matches
  now. The best ``n_candidates`` stay in the pool;
- the output blends the poses of the ``n_blend`` cheapest candidates with weights ``1 / cost``
  (quaternions hemisphere-aligned, renormalized), each taken ``lead`` seconds further on in its
  take (clamped at the take's end): the database knows how its motion continues, which makes
  up for the filter's lag without using any future sensor frame; then a causal exponential filter
  ``y_t = (1 - a) x_t + a y_{t-1}`` whose weight of the past halves every ``smoothing`` seconds,
  applied ``smoothing_passes`` times in cascade
  (:class:`~mocap_core.methods.synthesis.PoseFilter`).

Times are in seconds and become frames at the database's rate (:func:`~.numeric.frames_of`): the
defaults are, at 60 Hz, a stride of 2 frames, a horizon of 4 frames (3 back), a decay and a
smoothing halving per frame and a lead of 3 frames. Everything is causal: the output of frame t
uses sensor frames up to t only; the exponential filter delays by ``passes * a / (1 - a)``
frames (the default, three passes of a = 0.5: 3 frames, 50 ms; one pass of 0.7: 2.3 frames at
60 Hz, 39 ms), which ``lead`` (default 50 ms) offsets: on the validation takes the output best
matches the truth 1 frame after it (0 frames without filter and lead), in cross-validation 2
frames (1 without).
The defaults were chosen on the validation takes and by cross-validation over the non-test
takes (``scripts/tune_methods.py``).

Runtime needs numpy only. The fresh-neighbour search reads the inverted lists of a coarse
quantizer learned in ``fit`` (:class:`~mocap_core.methods.neighbours.ListIndex`: ``index_lists``
lists, about twice the square root of the frame count from :data:`MIN_INDEXED_FRAMES` frames
on, ``index_probe`` of them read per frame), so a frame costs about the same on 17k or 58k database
frames; smaller databases are searched by brute force. Offline, the feature windows and fresh
neighbours of every frame are computed at once (they do not depend on the pool), and only the
pool, the blend and the filter run frame by frame (:meth:`MatchingSynthesizer.frame_terms`,
:meth:`MatchingSynthesizer.advance`): ``run`` gives bit for bit what ``step`` gives.
"""

import math
from dataclasses import dataclass

import numpy as np

from .. import quat
from ..poses import blend_poses, normalize_pose
from .arrays import STANDARDIZATION, Array, ArrayError
from .estimator import Estimator
from .numeric import columns_of, frames_of, per_frame_factor, rowwise_matmul, standardization
from .params import Param, param
from .features import FeatureExtractor, take_ranges
from .input_stage import INPUT_LOWPASS, InputStage
from .neighbours import (ListIndex, NeighbourIndex, cached_index, check_lists, coarse_lists,
                         squared_distances_of)
from .synthesis import FilteredSearchSynthesizer
from ..root_features import ROOT_ARRAYS, ROOT_COLUMNS, check_root_rows

#: Trajectory costs below this count as this (the blend weights are ``1 / cost``).
MIN_COST = 1e-9
#: Databases from this many frames on get inverted lists (``index_lists=None``); smaller ones
#: are searched by brute force.
MIN_INDEXED_FRAMES = 8192
#: Inverted lists per square root of the database's frames (``index_lists=None``); with the
#: default ``index_probe`` of 12 and lists over three times the mean split, a live frame scores
#: about 5 % of the rows at 58k frames (median 2,633 of 57,778). Measured on the validation
#: takes (``scripts/bench_index.py``, body angle, 49.7k training frames): brute force 13.553
#: deg; 1 list per root frame and 10 read 13.589, 16 read 13.569; 1.5 and 12 read 13.578; 2
#: and 12 read 13.591, 2 and 20 read 13.571. With the lists split (validation takes, seeds
#: 2001-2003): brute force 13.606; 2 lists per root frame and 20 read 13.629, 12 read 13.649,
#: 10 read 13.676, 8 read 13.692; 12 read cost about 17 % less per live step than 20.
LISTS_PER_ROOT_FRAME = 2.0

#: Declarations shared with the windowed kNN's parameters.
WINDOW = Param(float, 0.0, 2.0, unit="s", help="span of the feature window")
STRIDE = Param(float, 0.001, 1.0, unit="s", help="time between feature window entries")
SMOOTHING = Param(float, 0.0, 10.0, unit="s",
                  help="half-life of the output's exponential filter (0: none)")
SMOOTHING_PASSES = Param(int, 1, 10, help="exponential filters in cascade")


@dataclass(eq=False, repr=False)
class MotionMatchingModel(Estimator):
    """Online motion matching against the database's feature windows.

    Feature parameters (see :class:`~mocap_core.methods.features.FeatureExtractor`):
    ``cutoff_hz`` (Hz), ``dynamic_scale`` (per g), ``raw_scale`` (weight of the standardized
    reading), ``window`` (span, s), ``stride`` (s); ``input_lowpass_hz``: the cutoff (Hz) of
    the input stage (:mod:`~.input_stage`; None: readings as they come); ``n_components``: PCA
    dimensions of a window (``None``: no projection).
    Matching: ``n_candidates`` kept, ``n_fresh`` nearest neighbours added per frame,
    ``n_blend`` poses blended, ``decay`` (half-life of the weights, s) and ``horizon`` (s) of the
    trajectory cost, ``lead`` (s) ahead in the database for the blended poses; ``smoothing``
    (half-life, s) and ``smoothing_passes``: the synthesizer's default exponential filter
    (:class:`~mocap_core.methods.synthesis.PoseFilter`); ``sensor_weights``: ``(S,)`` weight of
    each sensor's features in the PCA and the distances (``None``: all 1), folded into
    ``feature_mean_`` and ``projection_``.
    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``feature_mean_`` (D,) and ``projection_``
    (D, d) of the PCA; ``features_ (n, d) float32`` projected database windows; ``q_ (n, 4K)
    float32`` unit poses; ``root_motion_ (n, 8) float16``: what each database frame says about
    root motion (:mod:`~mocap_core.root_features`; no rows when fitted on bare arrays: the
    model stays in place); ``take_start_ (n,)`` first frame of each frame's take; derived:
    ``next_ (n,)`` following frame in the take (-1 at its end), ``take_end_ (n,)`` last frame of
    the take, and the frame counts ``lead_frames_``, ``lag_weights_`` (per frame of the horizon).
    """

    cutoff_hz: float = param(3.0, float, 0.01, 1000.0, unit="Hz",
                             help="low-pass cutoff separating tilt from dynamics")
    input_lowpass_hz: float = param(None, declaration=INPUT_LOWPASS)
    dynamic_scale: float = param(1.0, float, 0.0, 1000.0, help="weight of the dynamic residual")
    raw_scale: float = param(1.0, float, 0.0, 1000.0, help="weight of the standardized reading")
    window: float = param(0.0, declaration=WINDOW)
    stride: float = param(1 / 30, declaration=STRIDE)
    n_components: int = param(40, int, 1, 10000, optional=True, none_label="no PCA",
                              help="PCA dimensions of a feature window")
    n_candidates: int = param(30, int, 1, 10000, help="candidate database frames kept")
    n_fresh: int = param(20, int, 1, 10000, help="nearest database frames added each frame")
    n_blend: int = param(15, int, 1, 10000, help="candidates blended into the output")
    decay: float = param(1 / 60, float, 0.0, 10.0, unit="s",
                         help="half-life of the trajectory cost's weights")
    horizon: float = param(0.05, float, 0.0, 2.0, unit="s",
                           help="past compared by the trajectory cost")
    lead: float = param(0.05, float, 0.0, 10.0, unit="s",
                        help="how far ahead the blended poses are")
    smoothing: float = param(1 / 60, declaration=SMOOTHING)
    smoothing_passes: int = param(3, declaration=SMOOTHING_PASSES)
    sensor_weights: list = param(None, list, optional=True, item=Param(float, 0.0, 1000.0),
                                 help="weight of each sensor's features (default: all 1)")
    index_lists: int = param(None, int, 0, 1_000_000, optional=True,
                             help="inverted lists of the neighbour index (default: twice the "
                                  "square root of the frames from 8192 frames on; 0: brute "
                                  "force)")
    index_probe: int = param(12, int, 1, 1_000_000, help="inverted lists read per frame")

    arrays = {
        **STANDARDIZATION,
        "feature_mean": Array("float64", ("D",)),
        "projection": Array("float64", ("D", "d")),
        "features": Array("float32", ("n", "d")),
        "q": Array("float16", ("n", "P"), unit_quaternions=True),
        "take_lengths": Array("int64", ("T",), positive=True),
        "index_centroids": Array("float32", ("L", "d")),
        "index_order": Array("int32", ("m",)),
        "index_starts": Array("int64", ("L1",)),
        **ROOT_ARRAYS,
    }
    #: Files written before the input stage had none.
    added_params = {"input_lowpass_hz": None}
    #: The arrays every part of a :class:`~.parts.PartsModel` shares (stored once).
    shared_arrays = ("take_lengths", *ROOT_ARRAYS)

    def extractor(self):
        """The :class:`~mocap_core.methods.features.FeatureExtractor` of this fitted model."""
        return FeatureExtractor(fps=self.fps_, cutoff_hz=self.cutoff_hz,
                                dynamic_scale=self.dynamic_scale, window=self.window,
                                stride=self.stride, raw_scale=self.raw_scale,
                                channel_mean=self.c_mean_, channel_scale=self.c_scale_,
                                input_stage=InputStage.of(self.input_lowpass_hz, self.fps_))

    def _fit(self, data):
        """Learn from the readings ``data.c (n, C) g``, poses ``data.q (n, 4K)`` and take ids
        ``data.take`` (frames of a take contiguous and in time order; ``None``: one take):
        feature windows and candidate advances stay inside a take."""
        c, takes = data.c, data.take
        self.c_mean_, self.c_scale_ = standardization(c)
        windows = self.extractor().transform(c, takes)
        self.feature_mean_ = windows.mean(axis=0)
        weights = self._column_weights(windows.shape[1])
        self.projection_ = weights[:, None] * _pca_projection(
            (windows - self.feature_mean_) * weights, self.n_components)
        self.features_ = self.project(windows).astype(np.float32)
        self.q_ = normalize_pose(data.q).astype(np.float16)
        self.take_lengths_ = np.array([stop - start for start, stop in take_ranges(len(c), takes)],
                                      dtype=np.int64)
        lists = self._lists_for(len(c))
        if lists:
            centroids, order, starts = coarse_lists(self.features_, lists, self.n_fresh)
        else:
            centroids, order, starts = np.zeros((0, self.features_.shape[1])), [], [0]
        self.index_centroids_ = np.asarray(centroids, dtype=np.float32)
        self.index_order_ = np.asarray(order, dtype=np.int32)
        self.index_starts_ = np.asarray(starts, dtype=np.int64)
        self.root_motion_ = (np.zeros((0, len(ROOT_COLUMNS)), dtype=np.float16)
                             if data.root_motion is None else
                             np.asarray(data.root_motion, dtype=np.float16))

    def _lists_for(self, n):
        """Inverted lists for ``n`` database frames: ``index_lists``, or by default
        ``LISTS_PER_ROOT_FRAME * sqrt(n)`` from :data:`MIN_INDEXED_FRAMES` frames on (else 0,
        brute force)."""
        if self.index_lists is not None:
            return self.index_lists
        return int(round(LISTS_PER_ROOT_FRAME * math.sqrt(n))) if n >= MIN_INDEXED_FRAMES else 0

    def _restore(self):
        """Frame counts of the time parameters at the model's rate, the take links, and the
        checks of the arrays against each other."""
        n_sensors = len(self.sensor_names_)
        if self.sensor_weights is not None and len(self.sensor_weights) != n_sensors:
            raise ValueError(f"sensor_weights has {len(self.sensor_weights)} entries for "
                             f"{n_sensors} sensors")
        width = self.extractor().n_features(self.n_channels_)
        if self.projection_.shape[0] != width:
            raise ArrayError("projection", f"{self.projection_.shape[0]} rows, the feature "
                                           f"window has {width} numbers")
        n = len(self.features_)
        if int(self.take_lengths_.sum()) != n:
            raise ArrayError("take_lengths", f"{int(self.take_lengths_.sum())} frames in all, "
                                             f"the database has {n}")
        self._check_index(n)
        check_root_rows(self.root_motion_, n)
        takes = np.repeat(np.arange(len(self.take_lengths_)), self.take_lengths_)
        self.next_, self.take_start_, self.take_end_ = _take_links(n, takes)
        self.lead_frames_ = frames_of(self.lead, self.fps_)
        lags = np.arange(frames_of(self.horizon, self.fps_) + 1)
        self.lag_weights_ = per_frame_factor(self.decay, self.fps_) ** lags

    def _check_index(self, n):
        """ArrayError unless the index arrays are no index (0 lists) or inverted lists of the
        ``n`` rows, each list holding at least ``n_fresh`` rows."""
        lists = len(self.index_centroids_)
        if len(self.index_starts_) != lists + 1:
            raise ArrayError("index_starts", f"{len(self.index_starts_)} bounds for {lists} "
                                             f"lists")
        if lists == 0:
            if len(self.index_order_):
                raise ArrayError("index_order", "rows listed without lists")
            return
        try:
            check_lists(self.index_order_, self.index_starts_, n)
        except ValueError as error:
            raise ArrayError("index_order", str(error)) from None
        if np.diff(self.index_starts_).min() < min(self.n_fresh, n):
            raise ArrayError("index_starts", f"a list holds fewer than n_fresh = "
                                             f"{self.n_fresh} rows")

    def root_motion(self):
        """``(n, 8) float16``: what each database row says about root motion
        (:data:`~mocap_core.root_features.ROOT_COLUMNS`), None when the model learned none (it
        stays in place)."""
        return self.root_motion_ if len(self.root_motion_) else None

    def neighbour_index(self):
        """The (cached) index of ``features_``: a :class:`~.neighbours.ListIndex` over the
        model's inverted lists, or brute force (:class:`~.neighbours.NeighbourIndex`) when it
        has none."""
        if len(self.index_centroids_) == 0:
            return cached_index(self, self.features_, "numpy", NeighbourIndex)
        return cached_index(self, self.features_, "lists", lambda points: ListIndex(
            points, self.index_centroids_, self.index_order_, self.index_starts_,
            self.index_probe))

    def project(self, windows):
        """Projected feature windows ``(n, d) float64`` of ``windows (n, D)``, row by row (a
        window gets the same numbers alone or in a batch)."""
        return rowwise_matmul(windows - self.feature_mean_, self.projection_)

    def _column_weights(self, n_columns):
        """``(n_columns,)`` weight of each feature-window column: its sensor's entry of
        ``sensor_weights`` (windows hold blocks of 3 numbers per sensor, sensors in order)."""
        if self.sensor_weights is None:
            return np.ones(n_columns)
        n_sensors = len(self.sensor_names_)
        weights = np.asarray(self.sensor_weights, dtype=np.float64)
        if weights.shape != (n_sensors,):
            raise ValueError(f"sensor_weights has {weights.size} entries for {n_sensors} sensors")
        return np.tile(np.repeat(weights, 3), n_columns // (3 * n_sensors))

    def _predict(self, c, takes):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, matched take by take
        (``takes (n,)`` ids, ``None``: one take) without the exponential filter."""
        out = np.empty((len(c), self.n_outputs_))
        for start, stop in take_ranges(len(c), takes):
            out[start:stop] = self.synthesizer(smoothing=0.0).run(c[start:stop])
        return out

    def offline_solver(self):
        """The :class:`~.offline.MatcherTakeSolver` of this fitted model (the offline solve of
        a recorded take)."""
        from .offline import MatcherTakeSolver

        return MatcherTakeSolver.of(self)

    def synthesizer(self, smoothing=None):
        """A :class:`MatchingSynthesizer`; ``smoothing`` (half-life, s) ``None`` takes the
        model's default."""
        return MatchingSynthesizer(self, smoothing=smoothing)


class MatchTerms:
    """The per-frame part of a block of frames for a :class:`MatchingSynthesizer`: ``fresh
    (n, n_fresh) int64`` the nearest database rows of each frame's window, ``history (r + n, d)
    float64`` the projected windows (the ``r = before`` remembered ones first, oldest first),
    ``prior (n, 4K) float64`` or None: a pose per frame the candidates are pulled toward (a
    learned per-frame term, set by the synthesizer that owns the matcher)."""

    def __init__(self, fresh, history, before):
        self.fresh = fresh
        self.history = history
        self.before = before
        self.prior = None


class MatchingSynthesizer(FilteredSearchSynthesizer):
    """The online matcher of a :class:`MotionMatchingModel` (see the module docstring).

    ``smoothing``: half-life (s) of the exponential filter (``None``: the model's).
    :meth:`frame_terms` computes what does not depend on the pool (windows, fresh neighbours)
    for a block of frames, :meth:`advance` one frame's pool, blend and filter. ``last_blend``:
    ``(rows (m,) int64, weights (m,))``, the database rows the last blend showed (``lead`` on,
    within their takes) and their normalized weights; ``blend_log``: None, or a list each blend
    appends its ``last_blend`` to (set it to ``[]`` to record a run; ``reset`` sets None). After each frame,
    ``candidates`` ``(m,) int64`` holds the pool (cheapest first) and ``costs`` ``(m,)`` their
    costs: the trajectory cost, the sum over the lags of the horizon of ``decay^h |z_{t-h} -
    Z_{row-h}|``, plus, when the frame's terms carry a ``prior`` pose, ``prior_weight`` (per
    rad) times the mean angle (rad) between each candidate's shown pose (``lead`` on) and the
    prior over the joints ``prior_joints`` (``(K,) bool``; ``None``: all).
    """

    def __init__(self, model, smoothing=None, prior_weight=0.0, prior_joints=None):
        model.check_fitted()
        self._lags = np.arange(len(model.lag_weights_))
        self.prior_weight = float(prior_weight)
        joints = np.ones(model.n_outputs_ // 4, dtype=bool) if prior_joints is None else \
            np.asarray(prior_joints, dtype=bool)
        self._prior_columns = columns_of(np.flatnonzero(joints))
        # made now rather than on the first frame when the cost needs it
        self._prior_planes = prior_planes(model, self._prior_columns) if self.prior_weight else None
        super().__init__(model, smoothing=smoothing)

    def reset(self):
        super().reset()
        self._features = self.model.extractor().stream()
        self._recent = np.zeros((0, self.model.features_.shape[1]))
        self.candidates = np.zeros(0, dtype=np.int64)
        self.costs = np.zeros(0)
        self.last_blend = (np.zeros(0, dtype=np.int64), np.zeros(0))
        self.blend_log = None
        self._seen = np.zeros(len(self.model.features_), dtype=np.int64)  # frame a row joined
        self._frame = 0
        self._distances = np.zeros((0, len(self._lags)))  # the candidates' lag distances

    def frame_terms(self, frames):
        """The :class:`MatchTerms` of the next sensor frames ``frames (n, C)`` g (advances the
        feature stream, not the pool)."""
        z = self.model.project(self._features.steps(frames))
        fresh, _ = self.neighbours(z, self.model.n_fresh)
        history = np.concatenate([self._recent, z])
        terms = MatchTerms(fresh, history, len(self._recent))
        self._recent = history[max(0, len(history) - len(self._lags) + 1):]
        return terms

    def advance(self, terms, i):
        """Frame ``i`` of ``terms`` -> pose ``(4K,) float64`` unit quaternions."""
        return self._finish(self.filter(self.blended(terms, i)))

    def blended(self, terms, i):
        """Advance the pool to frame ``i`` of ``terms`` -> the blended pose ``(4K,) float64``
        before the exponential filter and the renormalization (``advance`` without its end)."""
        self._update_pool(terms, i)
        return self._blend()

    def matchers(self):
        """``[self]``: the matchers whose blends make the output (one part; see
        :meth:`~.parts.PartsSynthesizer.matchers`)."""
        return [self]

    def follow(self, pose):
        """Take ``pose (4K,)`` (unit, float64) as the last output: the next blend's hemisphere
        reference, as after a ``step`` that returned it."""
        self._previous = pose

    def _update_pool(self, terms, i):
        """Advance the pool, add frame i's fresh neighbours, score, keep the cheapest.

        A candidate moved on by one frame keeps its distances at lags 1.. (they are its
        predecessor's at lags 0..: the same input and database frames); only its lag-0
        distance and a fresh row's distances are computed."""
        model = self.model
        following = model.next_[self.candidates]
        moved = following >= 0
        advanced = following[moved]
        self._frame += 1
        self._seen[advanced] = self._frame  # candidates are distinct, so are their successors
        fresh = terms.fresh[i]
        new = fresh[self._seen[fresh] != self._frame]
        newest = terms.before + i
        recent = terms.history[newest::-1][:len(self._lags)]
        pool = np.concatenate((advanced, new))
        distances = np.zeros((len(pool), len(self._lags)))
        self._moved_distances(advanced, self._distances[moved], recent[0],
                              distances[:len(advanced)])
        self._lag_distances(new, recent, distances[len(advanced):])
        costs = distances[:, :len(recent)] @ model.lag_weights_[:len(recent)]
        if terms.prior is not None and self.prior_weight:
            costs = costs + self.prior_weight * self._prior_angles(pool, terms.prior[i])
        keep = np.lexsort((pool, costs))[:model.n_candidates]
        self.candidates = pool[keep]
        self.costs = costs[keep]
        self._distances = distances[keep]

    def _moved_distances(self, rows, previous, z, out):
        """Into ``out (a, H)``: the lag distances of candidates ``rows (a,)`` moved on from the
        ones of ``previous (a, H)`` lag distances, the newest input ``z (d,)`` at lag 0."""
        out[:, 0] = np.sqrt(squared_distances_of(self.model.features_, rows, z))
        out[:, 1:] = previous[:, :-1]

    def _lag_distances(self, rows, recent, out):
        """Into ``out (f, H)`` (zeros): ``|z_{t-h} - Z_{row-h}|`` of ``rows (f,)`` for the
        ``recent (h, d)`` inputs (newest first; database frames clamped at their take's start;
        0 beyond ``h``)."""
        model = self.model
        n = len(recent)
        past = np.maximum(rows[:, None] - self._lags[None, :n], model.take_start_[rows][:, None])
        out[:, :n] = np.sqrt(squared_distances_of(model.features_, past, recent[None]))

    def _prior_angles(self, rows, prior):
        """Mean angle ``(m,)`` rad over ``prior_joints`` between the shown poses (``lead`` on,
        within the take) of candidates ``rows (m,)`` and the unit pose ``prior (4K,)``; the angles
        summed smallest first, so the joints' order does not change the sum."""
        model = self.model
        shown = np.minimum(rows + model.lead_frames_, model.take_end_[rows])
        stored = self._prior_planes or prior_planes(model, self._prior_columns)
        poses = stored.planes[shown].astype(np.float64).transpose(0, 2, 1)  # (m, J, 4) view
        reference = prior[self._prior_columns].reshape(-1, 4)
        cosines = np.abs(quat.dots(poses, reference)) / np.sqrt(
            quat.dots(poses, poses))  # stored poses are float16, not quite unit
        angles = np.sort(2.0 * np.arccos(np.minimum(cosines, 1.0)), axis=-1)
        # added one after the other, whatever the array's layout (a reduction may add pairwise)
        return np.cumsum(angles, axis=-1)[:, -1] / angles.shape[1]

    def _blend(self):
        """Blend of the ``n_blend`` cheapest candidates' poses ``lead`` seconds on (within their
        takes), weights ``1 / cost``."""
        model = self.model
        best = self.candidates[:model.n_blend]
        weights = 1.0 / (self.costs[:len(best)] + MIN_COST)
        shown = np.minimum(best + model.lead_frames_, model.take_end_[best])
        self.last_blend = (shown, weights / weights.sum())
        if self.blend_log is not None:
            self.blend_log.append(self.last_blend)
        return blend_poses(model.q_[shown].astype(np.float64), self.last_blend[1],
                           reference=self._previous)


class PriorPlanes:
    """A matcher's stored poses ``q (n, 4K)`` float16 at the pose-vector ``columns (4 J,)`` of
    its prior joints, each of w, x, y, z a plane: ``planes (n, 4, J) float16`` (the stored
    numbers; a candidate pool's dot products are then four products of contiguous rows, where
    numpy sums a short last axis in a loop per quaternion)."""

    def __init__(self, q, columns):
        self.source = q
        self.columns = columns
        self.planes = np.ascontiguousarray(q[:, columns].reshape(len(q), -1, 4).transpose(0, 2, 1))


def prior_planes(model, columns):
    """The :class:`PriorPlanes` of ``model.q_`` at ``columns``, kept on the model (made again
    only for other columns or another ``q_``: a new fit or load)."""
    cache = model.__dict__.get("_prior_planes")
    if cache is None or cache.source is not model.q_ or not np.array_equal(cache.columns,
                                                                           columns):
        cache = PriorPlanes(model.q_, columns)
        model._prior_planes = cache
    return cache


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
