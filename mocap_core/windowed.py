"""Windowed nearest neighbours (``--method wknn``): kNN on the last few raw sensor frames.

The baseline the temporal methods must beat: each frame's query is the standardized sensor
frames ``t, t - stride, ..., t - (window - 1) stride`` (clamped at the start of the take, so
windows never cross takes), matched against the same windows of the database; the output blends
the k nearest database poses with inverse-distance weights (hemisphere-aligned, renormalized),
optionally followed by the causal exponential filter
:class:`~mocap_core.neighbours.PoseFilter`. Numpy only at runtime (brute force by default;
scipy's kd-tree on request, same results).
"""

import numpy as np

from .features import WindowBuffer, window_rows
from .model import check_frames, check_training_data, standardization
from .neighbours import PoseFilter, StepSynthesizer, blend_poses, cached_index
from .synthesis import normalize_pose

#: Distance (standardized units) below which a neighbour counts as an exact match.
MIN_DISTANCE = 1e-6


class WindowedKNNModel:
    """k nearest database windows of standardized raw sensor frames.

    ``window`` frames per query, ``stride`` frames apart; ``n_neighbors`` k; ``smoothing``
    ``[0, 1)`` and ``smoothing_passes``: the synthesizer's default exponential filter
    (:class:`~mocap_core.neighbours.PoseFilter`; 0: none).
    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``windows_ (n, window C) float32``; ``q_ (n, 4K)``
    unit poses; ``n_channels_``; ``n_outputs_``.
    """

    method = "wknn"

    def __init__(self, window=5, stride=1, n_neighbors=10, smoothing=0.0, smoothing_passes=1):
        self.window = window
        self.stride = stride
        self.n_neighbors = n_neighbors
        self.smoothing = smoothing
        self.smoothing_passes = smoothing_passes

    def get_params(self):
        """Constructor parameters as a JSON-ready dict."""
        return {"window": self.window, "stride": self.stride, "n_neighbors": self.n_neighbors,
                "smoothing": self.smoothing, "smoothing_passes": self.smoothing_passes}

    def fit(self, c, q, takes=None):
        """Learn from ``c (n, C) float32 g``, ``q (n, 4K)``; ``takes (n,)`` ids bound windows."""
        c, q = check_training_data(c, q)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self.c_mean_, self.c_scale_ = standardization(c)
        self.windows_ = self._windows(c, takes).astype(np.float32)
        self.q_ = normalize_pose(q).astype(np.float32)
        self._index = None
        return self

    def predict(self, c, takes=None):
        """Poses ``(n, 4K) float64`` of ``c (n, C)`` g, windows per take (``None``: one take);
        no smoothing. Pure."""
        c = check_frames(c, self.n_channels_)
        nearest, distances = self.neighbour_index().query_many(self._windows(c, takes),
                                                              self.n_neighbors)
        return blend_poses(self.q_[nearest].astype(np.float64), _weights(distances))

    def synthesizer(self, smoothing=None, use_kdtree=False):
        """A :class:`WindowedSynthesizer`; ``smoothing`` ``None`` takes the model's default."""
        return WindowedSynthesizer(self, smoothing=smoothing, use_kdtree=use_kdtree)

    def neighbour_index(self, use_kdtree=False):
        """The (cached) :class:`~mocap_core.neighbours.NeighbourIndex` of the database windows."""
        return cached_index(self, self.windows_, use_kdtree)

    def standardize(self, c):
        """Standardized sensor frames ``(..., C)`` float64 of ``c (..., C)`` g; a missing (NaN)
        reading becomes the channel's mean (0)."""
        x = (np.asarray(c, dtype=np.float64) - self.c_mean_) / self.c_scale_
        return np.where(np.isfinite(x), x, 0.0)

    def to_arrays(self):
        """The learned state as plain numeric arrays."""
        return {"c_mean": self.c_mean_, "c_scale": self.c_scale_, "windows": self.windows_,
                "q": self.q_}

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` and :meth:`get_params` output."""
        model = cls(**params)
        model.c_mean_ = np.asarray(arrays["c_mean"], dtype=np.float64)
        model.c_scale_ = np.asarray(arrays["c_scale"], dtype=np.float64)
        model.windows_ = np.asarray(arrays["windows"], dtype=np.float32)
        model.q_ = np.asarray(arrays["q"], dtype=np.float32)
        model.n_channels_ = len(model.c_mean_)
        model.n_outputs_ = model.q_.shape[1]
        if model.windows_.shape != (len(model.q_), int(model.window) * model.n_channels_):
            raise ValueError(f"array windows has shape {model.windows_.shape}, expected "
                             f"({len(model.q_)}, {int(model.window) * model.n_channels_})")
        model._index = None
        return model

    def _windows(self, c, takes):
        """Standardized windows ``(n, window C)`` of ``c (n, C)`` g within takes."""
        x = self.standardize(c)
        return x[window_rows(len(x), takes, self.window, self.stride)].reshape(len(x), -1)


class WindowedSynthesizer(StepSynthesizer):
    """Streaming windowed kNN: ``step`` keeps the last frames and blends the k nearest poses.

    ``smoothing`` in ``[0, 1)``: the weight of the previous output in the model's
    :class:`~mocap_core.neighbours.PoseFilter` (``None``: the model's default); ``use_kdtree``:
    scipy's kd-tree if importable.
    """

    def __init__(self, model, smoothing=None, use_kdtree=False):
        smoothing = model.smoothing if smoothing is None else smoothing
        self.filter = PoseFilter(smoothing, model.smoothing_passes)
        self._index = model.neighbour_index(use_kdtree)
        super().__init__(model)

    def reset(self):
        super().reset()
        self.filter.reset()
        self._window = WindowBuffer(self.model.window, self.model.stride)

    def step(self, c):
        """One sensor frame ``c (C,) g`` -> pose ``(4K,) float64`` unit quaternions."""
        c = self.check_frame(c)
        nearest, distances = self._index.query(self._window.push(self.model.standardize(c)),
                                               self.model.n_neighbors)
        pose = blend_poses(self.model.q_[nearest].astype(np.float64), _weights(distances))
        return self._finish(self.filter(pose))



def _weights(distances):
    """Normalized inverse-distance weights ``(..., k)`` of distances ``(..., k)``; exact matches
    (distance below :data:`MIN_DISTANCE`) take all the weight."""
    exact = distances < MIN_DISTANCE
    weights = np.where(exact.any(axis=-1, keepdims=True), exact.astype(np.float64),
                       1.0 / np.maximum(distances, MIN_DISTANCE))
    return weights / weights.sum(axis=-1, keepdims=True)
