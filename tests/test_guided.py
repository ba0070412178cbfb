"""Motion matching guided by a learned pose network: the network, the prior, the synthesizer and
the model file, on real embedded takes and real scikit-learn (small networks, so it stays fast).
The registry-generated tests (tests/test_methods.py, tests/test_models_know_their_data.py) run
the default ``guided`` model too."""

import numpy as np
import pytest

from mocap_core import build_database, fit_package, load_model, quat, save_model
from mocap_core.methods.data import TrainingData
from mocap_core.poses import normalize_pose
from mocap_core.methods.guided import GuidedModel, heading_free, mix
from mocap_core.methods.learned import PoseNetwork, fit_stage, stacked
from mocap_core.methods.matching import MatchingSynthesizer, MotionMatchingModel
from model_data import rotation_vectors_to_quaternions

TAKES = ("02_01.bvh", "07_01.bvh", "09_01.bvh")
SMALL = {"members": 2, "hidden": 24, "epochs": 2, "augment": 1}


@pytest.fixture(scope="module")
def database(cmu_dir):
    return build_database([cmu_dir / name for name in TAKES], progress=False)


@pytest.fixture(scope="module")
def package(database):
    return fit_package("guided", database, **SMALL)


def readings(database):
    """A take's readings with noise and a sensor silent for a while (NaN)."""
    frames = database.c[database.take_slice(1)].astype(np.float64)
    frames = frames + np.random.default_rng(3).normal(scale=0.03, size=frames.shape)
    frames[30:50, 6:9] = np.nan
    return frames.astype(np.float32)


def test_the_live_step_gives_the_offline_run_bit_for_bit(package, database):
    frames = readings(database)
    synthesizer = package.model.synthesizer()
    offline = synthesizer.run(frames)
    synthesizer.reset()
    live = np.array([synthesizer.step(frame) for frame in frames])
    np.testing.assert_array_equal(live, offline)
    norms = np.linalg.norm(offline.reshape(len(offline), -1, 4), axis=-1)
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)


def test_a_saved_model_loads_bit_for_bit(package, database, tmp_path):
    path = tmp_path / "guided.npz"
    save_model(path, package)
    loaded = load_model(path).model
    for name in GuidedModel.arrays:
        np.testing.assert_array_equal(getattr(loaded, name + "_"), getattr(package.model,
                                                                            name + "_"))
    frames = readings(database)
    np.testing.assert_array_equal(loaded.synthesizer().run(frames),
                                  package.model.synthesizer().run(frames))
    assert loaded.get_params() == package.model.get_params()


def test_the_network_outputs_are_stored_in_the_models_joint_order(package):
    network = package.model.network_
    assert network.rotations.out_mean.shape == (SMALL["members"], 1, package.model.n_outputs_)
    assert network.positions.out_mean.shape[2] == 3 * len(package.model.joint_names_)
    assert package.model.joint_names_[int(package.model.root_joint_[0])] == "Hips"


def test_the_network_learns_a_known_map_and_runs_as_scikit_learn_fitted_it():
    """A stage fitted on y = A x + b (no noise) predicts it closely, in numpy, alone or in a
    batch the same numbers."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 6)).astype(np.float32)
    a = rng.normal(size=(6, 4))
    y = (x @ a + 0.5).astype(np.float32)
    nets = [fit_stage(x, y, hidden=32, alpha=0.0, epochs=60, batch=64, learning_rate=3e-3,
                      seed=s) for s in (0, 1)]
    stage = PoseNetwork({**stacked("pos", nets), **stacked("rot", nets)}).positions
    test = rng.normal(size=(50, 6)).astype(np.float32)
    predicted = stage.forward(test).mean(axis=0)
    truth = test @ a + 0.5
    assert np.abs(predicted - truth).mean() < 0.1 * np.abs(truth).mean()
    alone = np.concatenate([stage.forward(row[None]) for row in test], axis=1)
    assert np.array_equal(alone, stage.forward(test))


def random_network(rng, members, inputs, hidden, joints):
    """A :class:`PoseNetwork` of random float32 arrays (two stages, ``joints`` joints)."""
    arrays = {}
    for stage, n_in, n_out in (("pos", inputs, 3 * joints), ("rot", inputs + 3 * joints,
                                                              4 * joints)):
        sizes = [n_in, hidden, hidden, n_out]
        arrays[f"{stage}_in_mean"] = rng.normal(size=(members, n_in))
        arrays[f"{stage}_in_scale"] = rng.uniform(0.5, 2.0, size=(members, n_in))
        for k, (rows, columns) in enumerate(zip(sizes[:-1], sizes[1:]), start=1):
            arrays[f"{stage}_w{k}"] = rng.normal(size=(members, rows, columns)) / np.sqrt(rows)
            arrays[f"{stage}_b{k}"] = rng.normal(size=(members, columns))
        arrays[f"{stage}_out_mean"] = rng.normal(size=(members, n_out))
        arrays[f"{stage}_out_scale"] = rng.uniform(0.5, 2.0, size=(members, n_out))
    return PoseNetwork({key: value.astype(np.float32) for key, value in arrays.items()})


def test_the_network_gives_a_frame_the_same_numbers_alone_or_in_any_block():
    """Over random shapes and block sizes (1 to more than one NETWORK_BLOCK), each frame's pose
    is bit for bit the one it gets alone, and each member's output row the one it gets alone."""
    rng = np.random.default_rng(5)
    for members, inputs, hidden, joints in ((1, 5, 3, 1), (2, 17, 33, 4), (3, 360, 256, 21),
                                            (4, 64, 7, 9)):
        network = random_network(rng, members, inputs, hidden, joints)
        windows = rng.normal(scale=2.0, size=(300, inputs)).astype(np.float32)
        alone = np.concatenate([network.poses(row[None]) for row in windows])
        for size in (1, 2, 3, 8, 31, 64, 257, 300):
            block = np.concatenate([network.poses(windows[start:start + size])
                                    for start in range(0, len(windows), size)])
            assert np.array_equal(block, alone), (members, inputs, hidden, size)
        rows = np.concatenate([network.positions.forward(row[None]) for row in windows[:40]],
                              axis=1)
        assert np.array_equal(rows, network.positions.forward(windows[:40]))


def test_the_prior_pulls_the_candidates_toward_its_pose(database):
    """A matcher fed one take's readings with a prior that is another take's poses: the larger
    the prior weight, the closer its candidates' shown poses come to the prior."""
    model = MotionMatchingModel(lead=0.0).fit(database)
    prior = database.q[database.take_slice(1)].astype(np.float64)
    frames = database.c[database.take_slice(0)][:len(prior)]
    prior = prior[:len(frames)]
    distances = []
    for weight in (0.0, 100.0):
        synthesizer = MatchingSynthesizer(model, prior_weight=weight)
        terms = synthesizer.frame_terms(frames)
        terms.prior = prior
        angles = []
        for i in range(len(frames)):
            synthesizer.advance(terms, i)
            angles.append(synthesizer._prior_angles(synthesizer.candidates[:1], prior[i])[0])
        distances.append(np.degrees(np.mean(angles)))
    assert distances[1] < 0.5 * distances[0]


def test_the_prior_angle_is_the_mean_joint_angle_without_the_left_out_joints(database):
    model = MotionMatchingModel(lead=0.0).fit(database)
    keep = np.ones(len(database.joint_names), dtype=bool)
    keep[0] = False
    synthesizer = MatchingSynthesizer(model, prior_weight=1.0, prior_joints=keep)
    row = 40
    prior = normalize_pose(model.q_[row]).reshape(-1, 4)
    assert synthesizer._prior_angles(np.array([row]), prior.reshape(-1))[0] < 1e-3
    turned = prior.copy()
    turned[0] = rotation_vectors_to_quaternions(np.array([0.0, 2.0, 0.0]))  # left out
    turn = rotation_vectors_to_quaternions(np.array([0.3, 0.0, 0.0]))
    w, v = turn[0], turn[1:]
    q = turned[5]  # joint 5 turned by 0.3 rad: (turn * q)
    turned[5] = [w * q[0] - v @ q[1:], *(w * q[1:] + q[0] * v + np.cross(v, q[1:]))]
    angle = synthesizer._prior_angles(np.array([row]), turned.reshape(-1))[0]
    assert angle == pytest.approx(0.3 / keep.sum(), abs=1e-3)


def test_the_prior_angles_are_summed_smallest_first_one_after_the_other(database):
    """Each candidate's mean angle is its joints' angles sorted and added in turn (so the joints'
    order does not change it), bit for bit, for a pool of candidates as for one alone."""
    model = MotionMatchingModel(lead=0.05).fit(database)
    synthesizer = MatchingSynthesizer(model, prior_weight=1.0)
    rows = np.random.default_rng(8).integers(0, len(model.q_), 60)
    prior = normalize_pose(model.q_[7].astype(np.float64) + 0.1)
    means = synthesizer._prior_angles(rows, prior)
    shown = np.minimum(rows + model.lead_frames_, model.take_end_[rows])
    for row, mean, pose in zip(rows, means, model.q_[shown].astype(np.float64)):
        joints, reference = pose.reshape(-1, 4), prior.reshape(-1, 4)
        cosines = [abs(float(np.add.reduce(a * b))) / float(np.sqrt(np.add.reduce(a * a)))
                   for a, b in zip(joints, reference)]
        total = 0.0
        for angle in sorted(2.0 * np.arccos(min(c, 1.0)) for c in cosines):
            total += angle
        assert mean == total / len(cosines)
        assert synthesizer._prior_angles(np.array([row]), prior)[0] == mean


def test_heading_free_removes_only_the_turn_about_the_vertical():
    tilt = rotation_vectors_to_quaternions(np.array([0.4, 0.0, 0.2]))
    turns = rotation_vectors_to_quaternions(np.array([[0.0, a, 0.0] for a in (0.0, 1.0, -2.5)]))
    turned = quat.multiply(turns, np.broadcast_to(tilt, turns.shape))
    free = heading_free(turned)
    np.testing.assert_allclose(np.abs(free @ free[0]), 1.0, atol=1e-12)  # one rotation
    up = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(quat.rotate(quat.conjugate(free), up),  # gravity in the body
                               quat.rotate(quat.conjugate(turned), up), atol=1e-12)
    assert heading_free(turned[1:2])[0] == pytest.approx(free[1])


def test_mix_weighs_each_joint_and_ignores_the_sign():
    a = rotation_vectors_to_quaternions(np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    b = rotation_vectors_to_quaternions(np.array([[0.0, 0.6, 0.0], [0.5, 0.0, 0.0]]))
    out = mix(a.reshape(-1), -b.reshape(-1), 0.5).reshape(-1, 4)
    expected = rotation_vectors_to_quaternions(np.array([0.0, 0.3, 0.0]))
    np.testing.assert_allclose(out[0], expected, atol=1e-12)
    np.testing.assert_allclose(np.abs(out[1] @ a[1]), 1.0, atol=1e-12)


def test_guided_needs_a_database_not_bare_arrays(database):
    data = TrainingData.of(database)
    bare = TrainingData(data.c, data.q, data.take, data.context)
    with pytest.raises(ValueError, match="motion database"):
        GuidedModel(**SMALL).fit(bare)
