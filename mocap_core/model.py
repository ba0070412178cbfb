"""The method's model (Xie et al.): embedding of the poses, Gaussian mixture, one RBF per cluster.

Training (``ManifoldModel.fit``, scikit-learn and scipy imported here only):

1. Sensor frames ``c (n, C) g`` are standardized per channel with the training mean and
   standard deviation (stored; see :func:`standardization`), so distances in every method are
   comparable across channels.
2. Pose vectors ``q (n, 4K)`` are renormalized and each joint is flipped into the hemisphere of
   the training mean pose (one sign per rotation, so regression targets are continuous).
3. Embedding of the poses to ``n_components`` dimensions: ``embedding='lle'`` (scikit-learn
   ``LocallyLinearEmbedding``, the method) or ``'pca'`` (the linear baseline). LLE is fitted on a
   landmark subsample of at most ``landmarks`` frames (random, seeded) with the dense eigen
   solver, and the other frames are placed by ``LocallyLinearEmbedding.transform`` (barycentric
   weights of their nearest landmarks): the cost of the eigen problem is bounded by the landmark
   count (memory ``landmarks^2`` doubles), the rest is linear in the frame count.
   Fitting runs with BLAS and OpenMP limited to one thread (see
   :func:`~mocap_core.rbf.single_threaded_fit`).
4. A ``GaussianMixture`` (full covariances) over the standardized embedding; ``n_clusters=None``
   picks the count in ``2 .. max_clusters`` with the lowest BIC (at most one cluster per
   ``MIN_FRAMES_PER_CLUSTER`` = 20 frames). Its labels split the frames into clusters; empty
   clusters are dropped.
5. Per cluster: a :class:`~mocap_core.rbf.GaussianRBF` from standardized sensor frame to pose,
   and the cluster's sensor-space Gaussian (mean, covariance ``'full'`` or ``'diag'`` plus
   ``covariance_regularization`` times the identity) used for gating.

Prediction (numpy only, :meth:`ManifoldModel.gated_predict`): rank the clusters by the distance of
the standardized frame to their sensor-space means, keep the ``top_k`` nearest, blend their RBF
outputs (each renormalized per joint) with weights proportional to the frame's Gaussian
likelihood under each kept cluster (normalized to sum to one), renormalize per joint.
"""

import numpy as np

from .rbf import GaussianRBF, single_threaded_fit
from .synthesis import ManifoldSynthesizer, align_pose, mean_pose, normalize_pose

#: Standard deviations below this (in g) count as a constant channel and are not scaled.
MIN_CHANNEL_STD_G = 1e-6

#: With ``n_clusters=None``, at most one cluster per this many training frames.
MIN_FRAMES_PER_CLUSTER = 20

#: Frames per chunk in batch prediction (bounds the memory of the kernel matrices).
PREDICT_CHUNK = 4096


def standardization(c):
    """Per-channel mean and scale of sensor frames ``c (n, C) g`` -> two ``(C,)`` float64.

    The scale is the standard deviation, or 1 for (nearly) constant channels.
    """
    c = np.asarray(c, dtype=np.float64)
    std = c.std(axis=0)
    return c.mean(axis=0), np.where(std < MIN_CHANNEL_STD_G, 1.0, std)


def check_training_data(c, q):
    """Validate ``c (n, C)`` and ``q (n, 4K)``; returns them as float64 arrays."""
    c = np.asarray(c, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if c.ndim != 2 or q.ndim != 2 or len(c) != len(q) or len(c) == 0:
        raise ValueError(f"expected c (n, C) and q (n, 4K) with n > 0, got {c.shape} and {q.shape}")
    if q.shape[1] % 4:
        raise ValueError(f"pose vectors need 4 numbers per joint, got width {q.shape[1]}")
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(q))):
        raise ValueError("training data contains NaN or infinite values")
    return c, q


def check_frames(c, n_channels):
    """Validate sensor frames ``(n, C)`` for prediction; returns float64."""
    c = np.asarray(c, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != n_channels:
        raise ValueError(f"expected sensor frames (n, {n_channels}), got {c.shape}")
    return c


class ManifoldModel:
    """LLE (or PCA) + Gaussian mixture + per-cluster Gaussian RBF networks; see module docstring.

    Parameters: ``embedding`` ``'lle'`` | ``'pca'``; ``n_components`` (embedding dimension);
    ``n_neighbors`` (LLE neighbours); ``n_clusters`` (None: by BIC up to ``max_clusters``);
    ``rbf_centers``, ``regularization``, ``density_neighbors``, ``width_factor`` (per-cluster
    :class:`~mocap_core.rbf.GaussianRBF`); ``covariance`` ``'full'`` | ``'diag'`` and
    ``covariance_regularization`` (gating Gaussians, standardized units); ``landmarks`` (LLE
    subsample size); ``top_k`` (clusters blended by :meth:`predict`); ``random_state``.

    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``pose_reference_`` (4K,) mean pose;
    ``n_clusters_``; ``cluster_sizes_`` (K,) frames; ``gate_means_`` (K, C);
    ``gate_precision_chol_`` (K, C, C) (``(x - mean) @ chol`` whitens); ``gate_log_norm_`` (K,);
    ``rbfs_`` (K GaussianRBF); ``n_channels_`` C; ``n_outputs_`` 4K.
    """

    def __init__(self, embedding="lle", n_components=3, n_neighbors=12, n_clusters=None,
                 max_clusters=10, rbf_centers=200, regularization=1e-3, density_neighbors=5,
                 width_factor=1.0, covariance="full", covariance_regularization=1e-2,
                 landmarks=2000, top_k=3, random_state=0):
        self.embedding = embedding
        self.n_components = n_components
        self.n_neighbors = n_neighbors
        self.n_clusters = n_clusters
        self.max_clusters = max_clusters
        self.rbf_centers = rbf_centers
        self.regularization = regularization
        self.density_neighbors = density_neighbors
        self.width_factor = width_factor
        self.covariance = covariance
        self.covariance_regularization = covariance_regularization
        self.landmarks = landmarks
        self.top_k = top_k
        self.random_state = random_state

    @property
    def method(self):
        """The ``--method`` name: ``'lle'`` or ``'pca'`` (the embedding)."""
        return self.embedding

    def get_params(self):
        """The constructor parameters as a JSON-ready dict."""
        return {name: getattr(self, name) for name in (
            "embedding", "n_components", "n_neighbors", "n_clusters", "max_clusters",
            "rbf_centers", "regularization", "density_neighbors", "width_factor", "covariance",
            "covariance_regularization", "landmarks", "top_k", "random_state")}

    # ----------------------------------------------------------------------------- training
    def fit(self, c, q, takes=None):
        """Learn from sensor frames ``c (n, C) float32 g`` and poses ``q (n, 4K)``.

        ``takes (n,) int`` (take index per frame) is accepted for the common model interface;
        this model does not use it. Returns ``self``.
        """
        if self.embedding not in ("lle", "pca"):
            raise ValueError(f"embedding must be 'lle' or 'pca', got {self.embedding!r}")
        if self.covariance not in ("full", "diag"):
            raise ValueError(f"covariance must be 'full' or 'diag', got {self.covariance!r}")
        c, q = check_training_data(c, q)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        self.c_mean_, self.c_scale_ = standardization(c)
        x = (c - self.c_mean_) / self.c_scale_
        self.pose_reference_ = mean_pose(normalize_pose(q))
        y = align_pose(normalize_pose(q), self.pose_reference_)
        with single_threaded_fit():
            labels = self._cluster(self._embed(y))
            self.n_clusters_ = int(labels.max()) + 1
            self.cluster_sizes_ = np.bincount(labels, minlength=self.n_clusters_).astype(np.int64)
            self._fit_gates(x, labels)
            self.rbfs_ = [GaussianRBF(**self._rbf_params()).fit(x[labels == k], y[labels == k])
                          for k in range(self.n_clusters_)]
        return self

    def _rbf_params(self):
        return {"n_centers": self.rbf_centers, "regularization": self.regularization,
                "density_neighbors": self.density_neighbors, "width_factor": self.width_factor,
                "random_state": self.random_state}

    def _embed(self, y):
        """Low-dimensional embedding ``(n, n_components)`` of aligned pose vectors ``y``."""
        n = len(y)
        n_components = min(self.n_components, y.shape[1], max(n - 2, 1))
        if self.embedding == "pca":
            from sklearn.decomposition import PCA

            return PCA(n_components=n_components, random_state=self.random_state).fit_transform(y)
        from sklearn.manifold import LocallyLinearEmbedding

        rng = np.random.default_rng(self.random_state)
        landmarks = (np.arange(n) if n <= self.landmarks
                     else np.sort(rng.choice(n, self.landmarks, replace=False)))
        lle = LocallyLinearEmbedding(
            n_neighbors=min(self.n_neighbors, len(landmarks) - 1), n_components=n_components,
            eigen_solver="dense", random_state=self.random_state)
        embedded = np.empty((n, n_components))
        embedded[landmarks] = lle.fit_transform(y[landmarks])
        others = np.setdiff1d(np.arange(n), landmarks)
        if len(others):
            embedded[others] = lle.transform(y[others])
        return embedded

    def _cluster(self, embedded):
        """Gaussian-mixture labels ``(n,) int`` 0..K-1 (consecutive) of the embedding."""
        from sklearn.mixture import GaussianMixture

        z = (embedded - embedded.mean(axis=0)) / np.maximum(embedded.std(axis=0), 1e-12)
        best, best_bic = None, np.inf
        for k in self._cluster_counts(len(z)):
            gmm = GaussianMixture(n_components=k, covariance_type="full",
                                  random_state=self.random_state).fit(z)
            bic = gmm.bic(z)
            if bic < best_bic:
                best, best_bic = gmm, bic
        _, labels = np.unique(best.predict(z), return_inverse=True)
        return labels.reshape(-1)

    def _cluster_counts(self, n):
        """Cluster counts to try for ``n`` frames: the given one, else ``2 .. max_clusters``
        limited to one cluster per ``MIN_FRAMES_PER_CLUSTER`` frames (and to ``n``)."""
        if self.n_clusters is not None:
            return [max(1, min(int(self.n_clusters), n))]
        upper = max(2, min(int(self.max_clusters), n // MIN_FRAMES_PER_CLUSTER))
        return list(range(2, min(upper, n) + 1)) or [1]

    def _fit_gates(self, x, labels):
        """Per-cluster sensor-space Gaussians (means, precision Cholesky factors, log norms)."""
        dim = x.shape[1]
        means, chols, log_norms = [], [], []
        for k in range(self.n_clusters_):
            xk = x[labels == k]
            mean = xk.mean(axis=0)
            cov = (xk - mean).T @ (xk - mean) / len(xk)
            if self.covariance == "diag":
                cov = np.diag(np.diag(cov))
            cov = cov + self.covariance_regularization * np.eye(dim)
            precision_chol = np.linalg.inv(np.linalg.cholesky(cov)).T
            means.append(mean)
            chols.append(precision_chol)
            log_norms.append(np.log(np.diag(precision_chol)).sum() - 0.5 * dim * np.log(2 * np.pi))
        self.gate_means_ = np.array(means)
        self.gate_precision_chol_ = np.array(chols)
        self.gate_log_norm_ = np.array(log_norms)

    # ----------------------------------------------------------------------------- prediction
    def predict(self, c):
        """Poses ``(n, 4K) float64`` (unit quaternions) for sensor frames ``c (n, C) g``."""
        return self.gated_predict(c, top_k=self.top_k)

    def gated_predict(self, c, top_k=3):
        """Blend of the ``top_k`` nearest clusters' RBF outputs per frame: ``(n, 4K)`` unit.

        ``c (n, C) g``. Pure, per frame; computed in chunks of ``PREDICT_CHUNK`` frames.
        """
        c = check_frames(c, self.n_channels_)
        out = np.empty((len(c), self.n_outputs_))
        for start in range(0, len(c), PREDICT_CHUNK):
            out[start:start + PREDICT_CHUNK] = self._gated_chunk(c[start:start + PREDICT_CHUNK],
                                                                 top_k)
        return out

    def _gated_chunk(self, c, top_k):
        x = (c - self.c_mean_) / self.c_scale_
        k = min(int(top_k), self.n_clusters_)
        # direct differences (not the BLAS expansion): a frame ranks the same alone or in a batch
        d2 = np.sum((x[:, None, :] - self.gate_means_[None, :, :]) ** 2, axis=2)
        nearest = np.argsort(d2, axis=1, kind="stable")[:, :k]
        log_likelihood = np.empty(nearest.shape)
        members = [np.nonzero(nearest == cluster) for cluster in range(self.n_clusters_)]
        for cluster, (rows, slots) in enumerate(members):
            if len(rows):
                log_likelihood[rows, slots] = self._log_likelihood(cluster, x[rows])
        weights = np.exp(log_likelihood - log_likelihood.max(axis=1, keepdims=True))
        weights /= weights.sum(axis=1, keepdims=True)
        blend = np.zeros((len(x), self.n_outputs_))
        for cluster, (rows, slots) in enumerate(members):
            if len(rows):
                pose = normalize_pose(self.rbfs_[cluster].predict(x[rows]))
                blend[rows] += weights[rows, slots][:, None] * pose
        return normalize_pose(blend)

    def _log_likelihood(self, cluster, x):
        """Gaussian log density of standardized frames ``x (m, C)`` under ``cluster``: (m,)."""
        z = (x - self.gate_means_[cluster]) @ self.gate_precision_chol_[cluster]
        return self.gate_log_norm_[cluster] - 0.5 * np.einsum("ij,ij->i", z, z)

    def synthesizer(self, history_weight=0.3, history_length=6, top_k=None):
        """The online synthesizer (:class:`~mocap_core.synthesis.ManifoldSynthesizer`).

        ``top_k`` None uses this model's ``top_k``.
        """
        return ManifoldSynthesizer(self, history_weight=history_weight,
                                   history_length=history_length,
                                   top_k=self.top_k if top_k is None else top_k)

    # ----------------------------------------------------------------------------- model file
    def to_arrays(self):
        """The learned arrays by name (plain numeric arrays); RBFs concatenated by cluster."""
        offsets = np.cumsum([0] + [len(rbf.centers_) for rbf in self.rbfs_]).astype(np.int64)
        return {
            "c_mean": self.c_mean_, "c_scale": self.c_scale_,
            "pose_reference": self.pose_reference_, "cluster_sizes": self.cluster_sizes_,
            "gate_means": self.gate_means_, "gate_precision_chol": self.gate_precision_chol_,
            "gate_log_norm": self.gate_log_norm_, "rbf_offsets": offsets,
            "rbf_centers": np.concatenate([rbf.centers_ for rbf in self.rbfs_]),
            "rbf_sigmas": np.concatenate([rbf.sigmas_ for rbf in self.rbfs_]),
            "rbf_weights": np.concatenate([rbf.weights_ for rbf in self.rbfs_]),
            "rbf_y_mean": np.array([rbf.y_mean_ for rbf in self.rbfs_]),
        }

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` and :meth:`get_params` output.

        Raises KeyError naming a missing array and ValueError for inconsistent shapes.
        """
        model = cls(**params)
        model.c_mean_ = np.asarray(arrays["c_mean"], dtype=np.float64)
        model.c_scale_ = np.asarray(arrays["c_scale"], dtype=np.float64)
        model.pose_reference_ = np.asarray(arrays["pose_reference"], dtype=np.float64)
        model.cluster_sizes_ = np.asarray(arrays["cluster_sizes"], dtype=np.int64)
        model.gate_means_ = np.asarray(arrays["gate_means"], dtype=np.float64)
        model.gate_precision_chol_ = np.asarray(arrays["gate_precision_chol"], dtype=np.float64)
        model.gate_log_norm_ = np.asarray(arrays["gate_log_norm"], dtype=np.float64)
        offsets = np.asarray(arrays["rbf_offsets"], dtype=np.int64)
        centers, sigmas = arrays["rbf_centers"], arrays["rbf_sigmas"]
        weights, y_mean = arrays["rbf_weights"], arrays["rbf_y_mean"]
        model.n_clusters_ = len(model.gate_means_)
        model.n_channels_ = len(model.c_mean_)
        model.n_outputs_ = len(model.pose_reference_)
        model._check_shapes(offsets, centers, sigmas, weights, y_mean)
        rbf_params = model._rbf_params()
        model.rbfs_ = [
            GaussianRBF.from_arrays({"centers": centers[a:b], "sigmas": sigmas[a:b],
                                     "weights": weights[a:b], "y_mean": y_mean[k]}, rbf_params)
            for k, (a, b) in enumerate(zip(offsets[:-1], offsets[1:]))]
        return model

    def _check_shapes(self, offsets, centers, sigmas, weights, y_mean):
        """ValueError naming the first array whose shape does not fit the others."""
        k, c, p = self.n_clusters_, self.n_channels_, self.n_outputs_
        if k < 1 or p < 4 or p % 4:
            raise ValueError(f"{k} clusters and pose width {p}: not a fitted model")
        if offsets.shape != (k + 1,) or offsets[0] != 0 or np.any(np.diff(offsets) < 1):
            raise ValueError(f"array rbf_offsets {offsets.tolist()} does not split {k} clusters")
        m = int(offsets[-1])
        expected = {"c_scale": (self.c_scale_, (c,)), "gate_means": (self.gate_means_, (k, c)),
                    "gate_precision_chol": (self.gate_precision_chol_, (k, c, c)),
                    "gate_log_norm": (self.gate_log_norm_, (k,)), "rbf_centers": (centers, (m, c)),
                    "rbf_sigmas": (sigmas, (m,)), "rbf_weights": (weights, (m, p)),
                    "rbf_y_mean": (y_mean, (k, p))}
        for name, (array, shape) in expected.items():
            if np.shape(array) != shape:
                raise ValueError(f"array {name} has shape {np.shape(array)}, expected {shape}")
