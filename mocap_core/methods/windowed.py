"""Windowed nearest neighbours (``--method wknn``): kNN on the last few raw sensor frames.

The baseline the temporal methods must beat: each frame's query is the standardized sensor
frames of the last ``window`` seconds, ``stride`` seconds apart (the current frame first; both
rounded to frames at the database's rate by :func:`~.features.window_frames`; clamped at the
start of the take, so windows never cross takes), matched against the same windows of the
database; the output blends the k nearest database poses with inverse-distance weights
(hemisphere-aligned, renormalized), optionally followed by the causal exponential filter
:class:`~mocap_core.methods.synthesis.PoseFilter`. Numpy only at runtime (brute force by
default; scipy's kd-tree on request, same results).
"""

from dataclasses import dataclass

import numpy as np

from ..poses import blend_poses, normalize_pose
from .arrays import STANDARDIZATION, Array, ArrayError
from .estimator import Estimator
from .numeric import standardization
from .params import param
from .features import WindowBuffer, window_frames, window_rows
from .matching import SMOOTHING, SMOOTHING_PASSES, STRIDE, WINDOW
from .neighbours import SearchIndex, inverse_distance_weights
from .synthesis import FilteredSearchSynthesizer


@dataclass(eq=False, repr=False)
class WindowedKNNModel(SearchIndex, Estimator):
    """k nearest database windows of standardized raw sensor frames.

    ``window``: span of the query window, s; ``stride``: time between its entries, s;
    ``n_neighbors`` k; ``smoothing`` (half-life, s; 0: none) and ``smoothing_passes``: the
    synthesizer's default exponential filter (:class:`~mocap_core.methods.synthesis.PoseFilter`).
    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``windows_ (n, entries C) float32``; ``q_ (n,
    4K)`` unit poses; and the context.
    """

    window: float = param(4 / 60, declaration=WINDOW)
    stride: float = param(1 / 60, declaration=STRIDE)
    n_neighbors: int = param(10, int, 1, 1000, help="nearest windows blended",
                             label="Neighbours")
    smoothing: float = param(0.0, declaration=SMOOTHING)
    smoothing_passes: int = param(1, declaration=SMOOTHING_PASSES)

    arrays = {
        **STANDARDIZATION,
        "windows": Array("float32", ("n", "W")),
        "q": Array("float32", ("n", "P"), unit_quaternions=True),
    }
    searched = "windows"

    def _fit(self, data):
        """Learn from the readings ``data.c (n, C) g`` and poses ``data.q (n, 4K)``; the take
        ids ``data.take`` bound the windows."""
        self.c_mean_, self.c_scale_ = standardization(data.c)
        self.windows_ = self._windows(data.c, data.take).astype(np.float32)
        self.q_ = normalize_pose(data.q).astype(np.float32)

    def _restore(self):
        """Check the stored windows against the window at the model's rate."""
        entries = self.window_frames()[0]
        if self.windows_.shape[1] != entries * self.n_channels_:
            raise ArrayError("windows", f"{self.windows_.shape[1]} numbers per window, expected "
                                        f"{entries} entries of {self.n_channels_} channels")

    def window_frames(self):
        """``(entries, stride in frames)`` of the query window at the model's rate."""
        return window_frames(self.window, self.stride, self.fps_)

    def _predict(self, c, takes):
        """Poses ``(n, 4K) float64`` of ``c (n, C)`` g, windows per take (``None``: one take);
        no smoothing."""
        nearest, distances = self.neighbour_index().query_many(self._windows(c, takes),
                                                              self.n_neighbors)
        return blend_poses(self.q_[nearest].astype(np.float64),
                           inverse_distance_weights(distances))

    def synthesizer(self, smoothing=None, use_kdtree=False):
        """A :class:`WindowedSynthesizer`; ``smoothing`` (half-life, s) ``None`` takes the
        model's default."""
        return WindowedSynthesizer(self, smoothing=smoothing, use_kdtree=use_kdtree)

    def standardize(self, c):
        """Standardized sensor frames ``(..., C)`` float64 of ``c (..., C)`` g; a missing (NaN)
        reading becomes the channel's mean (0)."""
        x = (np.asarray(c, dtype=np.float64) - self.c_mean_) / self.c_scale_
        return np.where(np.isfinite(x), x, 0.0)

    def _windows(self, c, takes):
        """Standardized windows ``(n, entries C)`` of ``c (n, C)`` g within takes."""
        x = self.standardize(c)
        rows = window_rows(len(x), takes, *self.window_frames())
        return x[rows].reshape(len(x), -1)


class WindowedSynthesizer(FilteredSearchSynthesizer):
    """Streaming windowed kNN: ``step`` keeps the last frames and blends the k nearest poses.

    ``smoothing``: half-life (s) of the model's
    :class:`~mocap_core.methods.synthesis.PoseFilter` (``None``: the model's default);
    ``use_kdtree``: scipy's kd-tree if importable.
    """

    def reset(self):
        super().reset()
        self._window = WindowBuffer(*self.model.window_frames())

    def frame_terms(self, frames):
        """Blended poses ``(n, 4K)`` of the k nearest windows of each frame (before the
        filter)."""
        nearest, distances = self.neighbours(
            self._window.push_many(self.model.standardize(frames)), self.model.n_neighbors)
        return blend_poses(self.model.q_[nearest].astype(np.float64),
                           inverse_distance_weights(distances))

    def advance(self, terms, i):
        return self._finish(self.filter(terms[i]))
