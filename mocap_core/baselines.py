"""Baseline models: the mean pose, and nearest neighbours in sensor space (numpy at runtime).

Both follow the model interface of :mod:`mocap_core.model` (``fit``, ``predict``, ``method``,
``get_params``, ``to_arrays`` / ``from_arrays``, ``synthesizer``) and synthesize per frame with
:class:`~mocap_core.synthesis.FrameSynthesizer`.
"""

import numpy as np

from .model import check_frames, check_training_data, standardization
from .neighbours import NeighbourIndex, blend_poses
from .synthesis import FrameSynthesizer, mean_pose, normalize_pose

#: Standardized distance at or below which a training frame counts as an exact match.
EXACT_MATCH_DISTANCE = 1e-6

#: Query frames per block in nearest-neighbour prediction (bounds the gathered poses).
PREDICT_BLOCK = 4096


class MeanPoseModel:
    """Outputs the mean training pose for every frame (``method`` ``'mean'``).

    Learned: ``mean_pose_ (4K,)`` float64 (per-joint quaternion average, ``w >= 0``),
    ``n_channels_`` C, ``n_outputs_`` 4K.
    """

    method = "mean"

    def get_params(self):
        """The constructor parameters (none)."""
        return {}

    def fit(self, c, q, takes=None):
        """Learn the mean pose of ``q (n, 4K)``; ``c (n, C)`` only fixes the channel count."""
        c, q = check_training_data(c, q)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self.mean_pose_ = mean_pose(normalize_pose(q))
        return self

    def predict(self, c):
        """The mean pose for each of the frames ``c (n, C)``: ``(n, 4K)`` float64."""
        c = check_frames(c, self.n_channels_)
        return np.tile(self.mean_pose_, (len(c), 1))

    def synthesizer(self, smoothing=0.0):
        """A :class:`~mocap_core.synthesis.FrameSynthesizer` over this model."""
        return FrameSynthesizer(self, smoothing=smoothing)

    def to_arrays(self):
        """The learned arrays by name."""
        return {"mean_pose": self.mean_pose_, "n_channels": np.array(self.n_channels_)}

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` and :meth:`get_params` output."""
        model = cls(**params)
        model.mean_pose_ = np.asarray(arrays["mean_pose"], dtype=np.float64)
        model.n_channels_ = int(arrays["n_channels"])
        model.n_outputs_ = len(model.mean_pose_)
        if model.mean_pose_.ndim != 1 or model.n_outputs_ % 4 or model.n_outputs_ == 0:
            raise ValueError(f"array mean_pose has shape {model.mean_pose_.shape}, "
                             f"expected (4K,)")
        return model


class NearestNeighbourModel:
    """k nearest training frames in standardized sensor space, blended (``method`` ``'knn'``).

    ``n_neighbors`` k; ``weights`` ``'distance'`` (inverse Euclidean distance; an exact match
    takes all the weight) or ``'uniform'``. Prediction is numpy brute force
    (:class:`~mocap_core.neighbours.NeighbourIndex` without its kd-tree: exact float64 ranking,
    the same for one frame as for many): each neighbour's quaternions are flipped into the
    nearest neighbour's hemisphere per joint, blended with the normalized weights, renormalized
    per joint (:func:`~mocap_core.neighbours.blend_poses`).

    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``x_train_ (n, C)`` standardized training frames;
    ``q_train_ (n, 4K)`` unit training poses; ``index_`` their neighbour index; ``n_channels_``;
    ``n_outputs_``.
    """

    method = "knn"

    def __init__(self, n_neighbors=10, weights="distance"):
        self.n_neighbors = n_neighbors
        self.weights = weights

    def get_params(self):
        """The constructor parameters as a JSON-ready dict."""
        return {"n_neighbors": self.n_neighbors, "weights": self.weights}

    def fit(self, c, q, takes=None):
        """Store the standardized frames ``c (n, C) g`` and unit poses ``q (n, 4K)``."""
        if self.weights not in ("distance", "uniform"):
            raise ValueError(f"weights must be 'distance' or 'uniform', got {self.weights!r}")
        if int(self.n_neighbors) < 1:
            raise ValueError(f"n_neighbors must be >= 1, got {self.n_neighbors}")
        c, q = check_training_data(c, q)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self.c_mean_, self.c_scale_ = standardization(c)
        self.x_train_ = (c - self.c_mean_) / self.c_scale_
        self.q_train_ = normalize_pose(q)
        self.index_ = NeighbourIndex(self.x_train_, use_kdtree=False)
        return self

    def predict(self, c):
        """Blended poses ``(n, 4K) float64`` of the nearest training frames to ``c (n, C) g``."""
        x = (check_frames(c, self.n_channels_) - self.c_mean_) / self.c_scale_
        out = np.empty((len(x), self.n_outputs_))
        for start in range(0, len(x), PREDICT_BLOCK):
            rows, distances = self.index_.query_many(x[start:start + PREDICT_BLOCK],
                                                     self.n_neighbors)
            out[start:start + PREDICT_BLOCK] = blend_poses(self.q_train_[rows],
                                                           self._neighbour_weights(distances))
        return out

    def _neighbour_weights(self, distances):
        """Normalized blend weights ``(n, k)`` from Euclidean distances ``(n, k)``."""
        if self.weights == "uniform":
            weights = np.ones_like(distances)
        else:
            exact = distances <= EXACT_MATCH_DISTANCE
            weights = np.where(exact.any(axis=1, keepdims=True), exact.astype(np.float64),
                               1.0 / np.maximum(distances, EXACT_MATCH_DISTANCE))
        return weights / weights.sum(axis=1, keepdims=True)

    def synthesizer(self, smoothing=0.0):
        """A :class:`~mocap_core.synthesis.FrameSynthesizer` over this model."""
        return FrameSynthesizer(self, smoothing=smoothing)

    def to_arrays(self):
        """The learned arrays by name."""
        return {"c_mean": self.c_mean_, "c_scale": self.c_scale_, "x_train": self.x_train_,
                "q_train": self.q_train_}

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` and :meth:`get_params` output."""
        model = cls(**params)
        model.c_mean_ = np.asarray(arrays["c_mean"], dtype=np.float64)
        model.c_scale_ = np.asarray(arrays["c_scale"], dtype=np.float64)
        model.x_train_ = np.asarray(arrays["x_train"], dtype=np.float64)
        model.q_train_ = np.asarray(arrays["q_train"], dtype=np.float64)
        model.n_channels_ = len(model.c_mean_)
        model.n_outputs_ = model.q_train_.shape[1] if model.q_train_.ndim == 2 else -1
        n, c = len(model.x_train_), model.n_channels_
        if (model.c_scale_.shape != (c,) or model.x_train_.shape != (n, c) or n == 0
                or model.q_train_.shape != (n, model.n_outputs_) or model.n_outputs_ % 4):
            raise ValueError(f"inconsistent arrays: c_mean {model.c_mean_.shape}, x_train "
                             f"{model.x_train_.shape}, q_train {model.q_train_.shape}")
        model.index_ = NeighbourIndex(model.x_train_, use_kdtree=False)
        return model
