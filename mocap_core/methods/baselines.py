"""Baseline models: the mean pose, and nearest neighbours in sensor space (numpy at runtime).

Both synthesize per frame with :class:`~mocap_core.methods.synthesis.FrameSynthesizer`.
"""

from dataclasses import dataclass

import numpy as np

from ..poses import blend_poses, mean_pose, normalize_pose
from .arrays import STANDARDIZATION, Array
from .estimator import Estimator
from .numeric import standardization
from .params import param
from .neighbours import SearchIndex, inverse_distance_weights
from .synthesis import FrameSynthesizer

#: Query frames per block in nearest-neighbour prediction (bounds the gathered poses).
PREDICT_BLOCK = 4096


@dataclass(eq=False, repr=False)
class MeanPoseModel(Estimator):
    """Outputs the mean training pose for every frame.

    Learned: ``mean_pose_ (4K,)`` float64 (per-joint quaternion average, ``w >= 0``), and the
    context (``n_channels_`` C, ``n_outputs_`` 4K, ...).
    """

    arrays = {"mean_pose": Array("float64", ("P",), unit_quaternions=True)}

    def _fit(self, data):
        """Learn the mean pose of ``data.q (n, 4K)``."""
        self.mean_pose_ = mean_pose(normalize_pose(data.q))

    def _predict(self, c, takes):
        return np.tile(self.mean_pose_, (len(c), 1))

    def synthesizer(self, smoothing=0.0):
        """A :class:`~mocap_core.methods.synthesis.FrameSynthesizer` over this model
        (``smoothing``: half-life, s)."""
        return FrameSynthesizer(self, smoothing=smoothing)


@dataclass(eq=False, repr=False)
class NearestNeighbourModel(SearchIndex, Estimator):
    """k nearest training frames in standardized sensor space, blended.

    ``n_neighbors`` k; ``weights`` ``'distance'`` (inverse Euclidean distance; an exact match
    takes all the weight, :func:`~mocap_core.methods.neighbours.inverse_distance_weights`) or
    ``'uniform'``. Prediction is numpy brute force
    (:class:`~mocap_core.methods.neighbours.NeighbourIndex` without its kd-tree: exact float64
    ranking, the same for one frame as for many): each neighbour's quaternions are flipped into
    the nearest neighbour's hemisphere per joint, blended with the normalized weights,
    renormalized per joint (:func:`~mocap_core.poses.blend_poses`).

    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``x_train_ (n, C)`` standardized training frames;
    ``q_train_ (n, 4K)`` unit training poses; and the context.
    """

    n_neighbors: int = param(10, int, 1, 1000, help="nearest frames blended", label="Neighbours")
    weights: str = param("distance", str, choices=("distance", "uniform"),
                         help="blend weights of the neighbours")

    arrays = {
        **STANDARDIZATION,
        "x_train": Array("float64", ("n", "C")),
        "q_train": Array("float64", ("n", "P"), unit_quaternions=True),
    }
    searched = "x_train"

    def _fit(self, data):
        """Store the standardized readings ``data.c (n, C) g`` and unit poses ``data.q``."""
        self.c_mean_, self.c_scale_ = standardization(data.c)
        self.x_train_ = (data.c - self.c_mean_) / self.c_scale_
        self.q_train_ = normalize_pose(data.q)

    def _predict(self, c, takes):
        """Blended poses ``(n, 4K) float64`` of the nearest training frames to ``c (n, C) g``."""
        x = (c - self.c_mean_) / self.c_scale_
        index = self.neighbour_index()
        out = np.empty((len(x), self.n_outputs_))
        for start in range(0, len(x), PREDICT_BLOCK):
            rows, distances = index.query_many(x[start:start + PREDICT_BLOCK], self.n_neighbors)
            out[start:start + PREDICT_BLOCK] = blend_poses(self.q_train_[rows],
                                                           self._neighbour_weights(distances))
        return out

    def _neighbour_weights(self, distances):
        """Normalized blend weights ``(n, k)`` from Euclidean distances ``(n, k)``."""
        if self.weights == "uniform":
            return np.full(distances.shape, 1.0 / distances.shape[-1])
        return inverse_distance_weights(distances)

    def synthesizer(self, smoothing=0.0):
        """A :class:`~mocap_core.methods.synthesis.FrameSynthesizer` over this model
        (``smoothing``: half-life, s)."""
        return FrameSynthesizer(self, smoothing=smoothing)
