"""The manifold model (LLE / PCA + GMM + RBF) and the baselines: fit, predict, conventions."""

import numpy as np
import pytest
from model_data import as_training, synthetic_data

from mocap_core import quat
from mocap_core.methods.baselines import MeanPoseModel, NearestNeighbourModel
from mocap_core.methods.data import ModelContext, TrainingData
from mocap_core.methods.numeric import standardization
from mocap_core.methods.manifold import ManifoldModel
from mocap_core.methods.registry import method_of
from mocap_core.methods.synthesis import FrameSynthesizer, ManifoldSynthesizer
from mocap_core.poses import joint_quaternions


@pytest.fixture(scope="module")
def data():
    return synthetic_data(n_frames=500, seed=7)


def is_unit_pose(q, n_joints):
    return q.shape[1] == 4 * n_joints and np.allclose(
        np.linalg.norm(joint_quaternions(q), axis=2), 1.0, atol=1e-12)


@pytest.mark.parametrize("embedding", ["lle", "pca"])
def test_manifold_model_fits_and_predicts_unit_quaternions(data, embedding):
    c, q = data
    model = ManifoldModel(embedding, n_components=3, max_clusters=5, rbf_centers=60)
    assert not hasattr(model, "rbfs_")  # the constructor stores parameters only
    c_before, q_before = c.copy(), q.copy()
    assert model.fit(as_training(c[:400], q[:400])) is model
    assert np.array_equal(c, c_before) and np.array_equal(q, q_before)
    assert method_of(model) == embedding
    assert 2 <= model.n_clusters_ <= 5
    assert model.cluster_sizes_.sum() == 400 and np.all(model.cluster_sizes_ > 0)
    assert len(model.rbfs_) == model.n_clusters_
    predicted = model.predict(c[400:])
    assert predicted.dtype == np.float64 and is_unit_pose(predicted, 4)
    assert np.array_equal(model.predict(c[400:]), predicted)  # pure
    assert isinstance(model.synthesizer(), ManifoldSynthesizer)
    # it learns: better than the mean pose on its training frames
    fit_error = np.sqrt(np.mean((model.predict(c[:400]) - model_targets(model, q[:400])) ** 2))
    mean_error = np.sqrt(np.mean((model.pose_reference_ - model_targets(model, q[:400])) ** 2))
    assert fit_error < 0.7 * mean_error


def model_targets(model, q):
    """Training poses flipped into the model's reference hemisphere (its regression targets)."""
    return quat.align_to(joint_quaternions(q), joint_quaternions(model.pose_reference_)).reshape(
        q.shape)


def test_fixed_cluster_count_and_parameters(data):
    c, q = data
    model = ManifoldModel("pca", n_clusters=3, rbf_centers=25, covariance="diag").fit(
        as_training(c, q))
    assert model.n_clusters_ == 3
    assert all(len(rbf.centers_) <= 25 for rbf in model.rbfs_)
    for chol in model.gate_precision_chol_:
        assert np.allclose(chol, np.diag(np.diag(chol)))
    params = model.get_params()
    assert params["n_clusters"] == 3 and params["embedding"] == "pca"
    assert ManifoldModel(**params).get_params() == params


def test_lle_on_landmarks_places_every_frame(data):
    c, q = data
    model = ManifoldModel("lle", landmarks=150, n_clusters=2, rbf_centers=30).fit(as_training(c, q))
    assert model.cluster_sizes_.sum() == len(c)
    assert is_unit_pose(model.predict(c[:10]), 4)


def test_gating_likelihoods_match_a_direct_gaussian_density(data):
    c, q = data
    model = ManifoldModel("pca", n_clusters=3, rbf_centers=20).fit(as_training(c, q))
    x = (c[:5].astype(np.float64) - model.c_mean_) / model.c_scale_
    chol = model.gate_precision_chol_[1]
    covariance = np.linalg.inv(chol @ chol.T)
    diff = x - model.gate_means_[1]
    direct = (-0.5 * np.einsum("ij,jk,ik->i", diff, np.linalg.inv(covariance), diff)
              - 0.5 * np.linalg.slogdet(2 * np.pi * covariance)[1])
    assert np.allclose(model._log_likelihood(1, x), direct, atol=1e-8)


def test_fit_rejects_bad_input():
    good = as_training(np.zeros((10, 6)), np.ones((10, 8)))
    with pytest.raises(ValueError, match="expected c"):
        ManifoldModel().fit(as_training(np.zeros((10, 6)), np.zeros((9, 8))))
    with pytest.raises(ValueError, match="do not fit 2 sensors and 2 joints"):
        ManifoldModel().fit(TrainingData(good.c, good.q[:, :6], None, good.context))
    with pytest.raises(ValueError, match="NaN"):
        NearestNeighbourModel().fit(as_training(np.full((4, 6), np.nan), np.ones((4, 8))))
    with pytest.raises(ValueError, match="parameter 'embedding': 'isomap' is not one of"):
        ManifoldModel("isomap").fit(good)
    with pytest.raises(ValueError, match="fps must be a positive number"):
        ModelContext(["j0"], ["s0"], ["j0"], 0.0)


def test_knn_with_one_neighbour_returns_the_training_pose(data):
    c, q = data
    model = NearestNeighbourModel(n_neighbors=1).fit(as_training(c, q))
    predicted = model.predict(c[::7])
    assert np.allclose(predicted, q[::7], atol=1e-6)
    assert method_of(model) == "knn" and isinstance(model.synthesizer(), FrameSynthesizer)


def test_knn_blends_neighbours_by_inverse_distance_in_one_hemisphere():
    c = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [10.0, 10.0, 10.0]], dtype=np.float32)
    a = quat.normalize(np.array([1.0, 0.2, 0.0, 0.0]))
    b = quat.normalize(np.array([1.0, -0.1, 0.1, 0.0]))
    q = np.array([a, -b, b], dtype=np.float32)  # the second neighbour stored in the other sign
    model = NearestNeighbourModel(n_neighbors=2).fit(as_training(c, q))
    query = c[:1] + (c[1] - c[0]) * 0.25  # distances 0.25 and 0.75 (standardization is linear)
    expected = quat.normalize(0.75 * a + 0.25 * b)
    assert np.allclose(model.predict(query)[0], expected, atol=1e-6)
    uniform = NearestNeighbourModel(n_neighbors=2, weights="uniform").fit(as_training(c, q))
    assert np.allclose(uniform.predict(query)[0], quat.normalize(a + b), atol=1e-6)


def test_knn_exact_match_takes_all_the_weight(data):
    c, q = data
    model = NearestNeighbourModel(n_neighbors=5).fit(as_training(c, q))
    assert np.allclose(model.predict(c[10:11]), q[10:11], atol=1e-6)


def test_standardization_makes_channel_units_irrelevant(data):
    c, q = data
    scale = np.ones(c.shape[1], dtype=np.float32)
    scale[0] = 1000.0
    plain = NearestNeighbourModel(n_neighbors=4).fit(as_training(c[:400], q[:400])).predict(c[400:])
    scaled = NearestNeighbourModel(n_neighbors=4).fit(as_training(c[:400] * scale, q[:400]))
    assert np.allclose(scaled.predict(c[400:] * scale), plain, atol=1e-5)
    mean, std = standardization(np.array([[1.0, 5.0], [3.0, 5.0]]))
    assert np.allclose(mean, [2.0, 5.0]) and np.allclose(std, [1.0, 1.0])


def test_mean_model_returns_the_mean_pose():
    r = quat.normalize(np.array([0.8, 0.2, 0.5, -0.1]))
    angles = np.array([-0.3, 0.3, -0.1, 0.1])
    spins = np.stack([np.cos(angles / 2), np.zeros(4), np.sin(angles / 2), np.zeros(4)], axis=1)
    q = quat.multiply(r, spins) * np.array([1, -1, 1, 1])[:, None]  # one stored with the other sign
    model = MeanPoseModel().fit(as_training(np.zeros((4, 3)), q))
    assert method_of(model) == "mean"
    predicted = model.predict(np.ones((6, 3)))
    assert predicted.shape == (6, 4)
    assert np.allclose(predicted, r, atol=1e-12)
