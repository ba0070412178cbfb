"""Gaussian radial basis function networks: one per cluster, mapping a sensor frame to a pose.

The network of the method (Xie et al., section "RBF networks"):

    y(x) = y_mean + sum_i w_i exp(-|x - c_i|^2 / sigma_i^2)

- ``x`` is a (standardized) sensor frame, ``y`` a pose vector (unit quaternions per joint, not
  renormalized here; the callers renormalize). The paper's output matrix ``A`` is absorbed
  into the weights ``w_i`` (one weight vector per center).
- Centers ``c_i``: every training sample when there are at most ``n_centers`` of them, else the
  ``n_centers`` k-means centroids of the samples (scikit-learn ``KMeans``, one initialization,
  seeded), which follow the data density (farthest-point sampling would favour outliers).
- Widths from the local density: ``sigma_i = width_factor * d_k(i)``, ``d_k(i)`` the distance from
  center ``i`` to its ``density_neighbors``-th nearest other center (fewer when there are fewer
  centers). Dense regions get narrow kernels, sparse regions wide ones. A width of zero
  (duplicate centers) is raised to the smallest positive width; a lone center gets width 1 (one
  standard deviation of the standardized inputs).
- Weights ``w`` (M, P) by ridge regression in float64: minimise ``|Phi w - (Y - y_mean)|^2 +
  regularization * |w|^2`` with ``Phi[j, i] = exp(-|x_j - c_i|^2 / sigma_i^2)``, solved as the
  stacked least-squares problem ``[Phi; sqrt(regularization) I] w = [Y - y_mean; 0]`` (no normal
  equations, so a tiny regularization with centers = samples interpolates the samples).

``fit`` imports scikit-learn; ``predict`` needs numpy only.
"""

from dataclasses import dataclass

import numpy as np

from .numeric import rowwise_matmul
from .params import Param, Parameterized, param

#: The declarations shared with the manifold model's parameters of its networks.
N_CENTERS = Param(int, 1, 10000, help="RBF centres per cluster at most", label="RBF Centres")
REGULARIZATION = Param(float, 0.0, 1e6, help="ridge regularization of the RBF weights")
DENSITY_NEIGHBORS = Param(int, 1, 1000, help="neighbour setting each RBF width")
WIDTH_FACTOR = Param(float, 1e-6, 1e6, help="scale of the RBF widths")
RANDOM_STATE = Param(int, 0, 2**32 - 1, help="random seed")


def single_threaded_fit():
    """Context manager limiting BLAS and OpenMP to one thread while fitting (scikit-learn).

    The fits are many small problems (3x3 to 200x200 solves, k-means, mixtures), for which
    thread start-up and contention cost more than they give: on a loaded 2-core machine a
    Gaussian mixture fit ran 10x faster single-threaded. scipy and the scikit-learn modules the
    models use are imported first, so that their libraries are loaded and limited too.
    """
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS before limiting it)
    import sklearn.cluster  # noqa: F401  (loads scikit-learn's OpenMP runtime)
    import sklearn.decomposition  # noqa: F401
    import sklearn.manifold  # noqa: F401
    import sklearn.mixture  # noqa: F401
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1)


def squared_distances(x, centers):
    """Squared Euclidean distances, ``(n, D)`` x ``(M, D)`` -> ``(n, M)`` float64, clipped at 0."""
    x = np.asarray(x, dtype=np.float64)
    centers = np.asarray(centers, dtype=np.float64)
    d2 = (
        np.add.reduce(x * x, axis=-1)[:, None]
        + np.add.reduce(centers * centers, axis=-1)[None, :]
        - 2.0 * rowwise_matmul(x, centers.T)
    )
    return np.maximum(d2, 0.0)


@dataclass(eq=False, repr=False)
class GaussianRBF(Parameterized):
    """Gaussian RBF network ``(n, D)`` -> ``(n, P)``; see the module docstring for the method.

    Parameters: ``n_centers`` (maximum number of centers M), ``regularization`` (ridge weight on
    ``|w|^2``, >= 0), ``density_neighbors`` (k of the k-th nearest other center setting each
    width), ``width_factor`` (multiplies that distance), ``random_state`` (k-means seed).

    Learned: ``centers_`` (M, D) float64, ``sigmas_`` (M,) float64, ``weights_`` (M, P) float64,
    ``y_mean_`` (P,) float64.
    """

    n_centers: int = param(200, declaration=N_CENTERS)
    regularization: float = param(1e-3, declaration=REGULARIZATION)
    density_neighbors: int = param(5, declaration=DENSITY_NEIGHBORS)
    width_factor: float = param(1.0, declaration=WIDTH_FACTOR)
    random_state: int = param(0, declaration=RANDOM_STATE)

    def fit(self, x, y):
        """Learn centers, widths and weights from inputs ``x`` (n, D) and targets ``y`` (n, P)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if x.ndim != 2 or y.ndim != 2 or len(x) != len(y) or len(x) == 0:
            raise ValueError(f"GaussianRBF.fit needs x (n, D) and y (n, P) with n > 0, "
                             f"got {x.shape} and {y.shape}")
        with single_threaded_fit():
            self.y_mean_ = y.mean(axis=0)
            self.centers_ = self._choose_centers(x)
            self.sigmas_ = self._widths(self.centers_)
            self.weights_ = self._solve_weights(x, y - self.y_mean_)
        return self

    def _choose_centers(self, x):
        """All samples when few, else k-means centroids; (M, D) float64."""
        if len(x) <= self.n_centers:
            return x.copy()
        from sklearn.cluster import KMeans

        kmeans = KMeans(n_clusters=self.n_centers, n_init=1, random_state=self.random_state)
        return kmeans.fit(x).cluster_centers_.astype(np.float64)

    def _widths(self, centers):
        """Per-center widths from the distance to the k-th nearest other center; (M,) float64."""
        m = len(centers)
        if m == 1:
            return np.ones(1)
        k = min(self.density_neighbors, m - 1)
        d2 = squared_distances(centers, centers)
        np.fill_diagonal(d2, np.inf)
        kth = np.sqrt(np.partition(d2, k - 1, axis=1)[:, k - 1])
        positive = kth[kth > 0]
        floor = positive.min() if len(positive) else 1.0
        return self.width_factor * np.maximum(kth, floor)

    def _solve_weights(self, x, residual):
        """Ridge least squares for the weights (M, P) in float64."""
        phi = self._design(x)
        m = phi.shape[1]
        lhs = np.vstack([phi, np.sqrt(self.regularization) * np.eye(m)])
        rhs = np.vstack([residual, np.zeros((m, residual.shape[1]))])
        weights, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
        return weights

    def _design(self, x):
        """Kernel activations ``Phi`` (n, M) float64 of inputs ``x`` (n, D)."""
        return np.exp(-squared_distances(x, self.centers_) / self.sigmas_[None, :] ** 2)

    def predict(self, x):
        """Network output ``(n, P)`` float64 for inputs ``x`` (n, D)."""
        return self.y_mean_[None, :] + rowwise_matmul(self._design(x), self.weights_)

    @classmethod
    def fitted(cls, params, centers, sigmas, weights, y_mean):
        """A fitted network of ``params`` with the learned ``centers (M, D)``, ``sigmas (M,)``,
        ``weights (M, P)`` and ``y_mean (P,)`` (float64, checked by the caller)."""
        rbf = cls(**params)
        rbf.centers_, rbf.sigmas_, rbf.weights_, rbf.y_mean_ = centers, sigmas, weights, y_mean
        return rbf
