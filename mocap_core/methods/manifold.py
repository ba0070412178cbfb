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
   :func:`~mocap_core.methods.rbf.single_threaded_fit`).
4. A ``GaussianMixture`` (full covariances) over the standardized embedding; ``n_clusters=None``
   picks the count in ``2 .. max_clusters`` with the lowest BIC (at most one cluster per
   ``MIN_FRAMES_PER_CLUSTER`` = 20 frames). Its labels split the frames into clusters; empty
   clusters are dropped.
5. Per cluster: a :class:`~mocap_core.methods.rbf.GaussianRBF` from standardized sensor frame to
   pose,
   and the cluster's sensor-space Gaussian (mean, covariance ``'full'`` or ``'diag'`` plus
   ``covariance_regularization`` times the identity) used for gating.

Prediction (numpy only, :meth:`ManifoldModel.gated_predict`): rank the clusters by the distance of
the standardized frame to their sensor-space means, keep the ``top_k`` nearest, blend their RBF
outputs (each renormalized per joint) with weights proportional to the frame's Gaussian
likelihood under each kept cluster (normalized to sum to one), renormalize per joint.
"""

from dataclasses import dataclass

import numpy as np

from ..poses import align_pose, mean_pose, normalize_pose
from .arrays import STANDARDIZATION, Array, ArrayError
from .estimator import Estimator
from .numeric import rowwise_matmul, standardization
from .params import param
from .rbf import (DENSITY_NEIGHBORS, N_CENTERS, RANDOM_STATE, REGULARIZATION, WIDTH_FACTOR,
                  GaussianRBF, single_threaded_fit)
from .synthesis import ManifoldSynthesizer

#: With ``n_clusters=None``, at most one cluster per this many training frames.
MIN_FRAMES_PER_CLUSTER = 20

#: Frames per chunk in batch prediction (bounds the memory of the kernel matrices).
PREDICT_CHUNK = 4096


@dataclass(eq=False, repr=False)
class ManifoldModel(Estimator):
    """LLE (or PCA) + Gaussian mixture + per-cluster Gaussian RBF networks; see module docstring.

    Parameters: ``embedding`` ``'lle'`` | ``'pca'``; ``n_components`` (embedding dimension);
    ``n_neighbors`` (LLE neighbours); ``n_clusters`` (None: by BIC up to ``max_clusters``);
    ``rbf_centers``, ``regularization``, ``density_neighbors``, ``width_factor`` (per-cluster
    :class:`~mocap_core.methods.rbf.GaussianRBF`); ``covariance`` ``'full'`` | ``'diag'`` and
    ``covariance_regularization`` (gating Gaussians, standardized units); ``landmarks`` (LLE
    subsample size); ``top_k`` (clusters blended by :meth:`predict`); ``random_state``.

    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``pose_reference_`` (4K,) mean pose;
    ``n_clusters_``; ``cluster_sizes_`` (K,) frames; ``gate_means_`` (K, C);
    ``gate_precision_chol_`` (K, C, C) (``(x - mean) @ chol`` whitens); ``gate_log_norm_`` (K,);
    the K networks' ``rbf_counts_`` (K,) centres each and, concatenated by cluster,
    ``rbf_centers_`` (M, C), ``rbf_sigmas_`` (M,), ``rbf_weights_`` (M, 4K), ``rbf_y_mean_`` (K,
    4K); ``rbfs_`` (K :class:`~mocap_core.methods.rbf.GaussianRBF` over them); and the context
    (``n_channels_`` C, ``n_outputs_`` 4K, ...).
    """

    embedding: str = param("lle", str, choices=("lle", "pca"), help="embedding of the poses")
    n_components: int = param(3, int, 1, 100, help="embedding dimension")
    n_neighbors: int = param(12, int, 1, 1000, help="LLE neighbours", label="Neighbours")
    n_clusters: int = param(None, int, 1, 100, optional=True, none_label="auto (BIC)",
                            help="clusters of the embedding")
    max_clusters: int = param(10, int, 1, 100, help="most clusters the BIC search tries")
    rbf_centers: int = param(200, declaration=N_CENTERS)
    regularization: float = param(1e-3, declaration=REGULARIZATION)
    density_neighbors: int = param(5, declaration=DENSITY_NEIGHBORS)
    width_factor: float = param(1.0, declaration=WIDTH_FACTOR)
    covariance: str = param("full", str, choices=("full", "diag"), help="gating covariances")
    covariance_regularization: float = param(1e-2, float, 0.0, 1e6,
                                             help="ridge added to the gating covariances")
    landmarks: int = param(2000, int, 2, 10000,
                           help="LLE landmark frames (memory grows as its square)")
    top_k: int = param(3, int, 1, 100, help="clusters blended per frame")
    random_state: int = param(0, declaration=RANDOM_STATE)

    arrays = {
        **STANDARDIZATION,
        "pose_reference": Array("float64", ("P",), unit_quaternions=True),
        "cluster_sizes": Array("int64", ("K",), positive=True),
        "gate_means": Array("float64", ("K", "C")),
        "gate_precision_chol": Array("float64", ("K", "C", "C")),
        "gate_log_norm": Array("float64", ("K",)),
        "rbf_counts": Array("int64", ("K",), positive=True),
        "rbf_centers": Array("float64", ("M", "C")),
        "rbf_sigmas": Array("float64", ("M",), positive=True),
        "rbf_weights": Array("float64", ("M", "P")),
        "rbf_y_mean": Array("float64", ("K", "P")),
    }

    # ----------------------------------------------------------------------------- training
    def _fit(self, data):
        """Learn from the readings ``data.c (n, C) g`` and poses ``data.q (n, 4K)`` (this model
        does not use the take ids)."""
        c, q = data.c, data.q
        self.c_mean_, self.c_scale_ = standardization(c)
        x = (c - self.c_mean_) / self.c_scale_
        self.pose_reference_ = mean_pose(normalize_pose(q))
        y = align_pose(normalize_pose(q), self.pose_reference_)
        with single_threaded_fit():
            labels = self._cluster(self._embed(y))
            self.n_clusters_ = int(labels.max()) + 1
            self.cluster_sizes_ = np.bincount(labels, minlength=self.n_clusters_).astype(np.int64)
            self._fit_gates(x, labels)
            rbfs = [GaussianRBF(**self._rbf_params()).fit(x[labels == k], y[labels == k])
                    for k in range(self.n_clusters_)]
        self.rbf_counts_ = np.array([len(rbf.centers_) for rbf in rbfs], dtype=np.int64)
        self.rbf_centers_ = np.concatenate([rbf.centers_ for rbf in rbfs])
        self.rbf_sigmas_ = np.concatenate([rbf.sigmas_ for rbf in rbfs])
        self.rbf_weights_ = np.concatenate([rbf.weights_ for rbf in rbfs])
        self.rbf_y_mean_ = np.array([rbf.y_mean_ for rbf in rbfs])

    def _restore(self):
        """The K networks over the concatenated RBF arrays (ArrayError if they do not add up)."""
        if int(self.rbf_counts_.sum()) != len(self.rbf_centers_):
            raise ArrayError("rbf_counts", f"{int(self.rbf_counts_.sum())} centres in all, "
                                           f"rbf_centers has {len(self.rbf_centers_)}")
        self.n_clusters_ = len(self.rbf_counts_)
        ends = np.cumsum(self.rbf_counts_)
        params = self._rbf_params()
        self.rbfs_ = [GaussianRBF.fitted(params, self.rbf_centers_[a:b], self.rbf_sigmas_[a:b],
                                         self.rbf_weights_[a:b], self.rbf_y_mean_[k])
                      for k, (a, b) in enumerate(zip(ends - self.rbf_counts_, ends))]

    def describe(self):
        how = "given" if self.n_clusters is not None else "chosen by BIC"
        return (f"{self.n_clusters_} clusters ({how}) of a {self.n_components}-D "
                f"{self.embedding} embedding, {len(self.rbf_centers_)} RBF centers in all")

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
    def _predict(self, c, takes):
        return self.gated_predict(c, top_k=self.top_k)

    def gated_predict(self, c, top_k=3):
        """Blend of the ``top_k`` nearest clusters' RBF outputs per frame: ``(n, 4K)`` unit.

        ``c (n, C) g``. Pure, per frame; computed in chunks of ``PREDICT_CHUNK`` frames.
        """
        c = self.check_frames(c)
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
        z = rowwise_matmul(x - self.gate_means_[cluster], self.gate_precision_chol_[cluster])
        return self.gate_log_norm_[cluster] - 0.5 * np.add.reduce(z * z, axis=-1)

    def synthesizer(self, history_weight=0.3, history=0.1, top_k=None):
        """The online synthesizer (:class:`~mocap_core.methods.synthesis.ManifoldSynthesizer`):
        ``history_weight`` of the quadratic extrapolation of the last ``history`` seconds of
        output; ``top_k`` None uses this model's ``top_k``."""
        return ManifoldSynthesizer(self, history_weight=history_weight, history=history,
                                   top_k=self.top_k if top_k is None else top_k)
