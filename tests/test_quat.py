"""Quaternion math (wxyz) against scipy's Rotation and hand-computed values."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mocap_core import quat


@pytest.fixture
def random_quats():
    """``(5, 3, 4)`` random unit quaternions wxyz (leading axes to test broadcasting)."""
    return quat.from_rotation(Rotation.random(15, random_state=7)).reshape(5, 3, 4)


def test_from_rotation_is_wxyz():
    q = quat.from_rotation(Rotation.from_euler("z", 90, degrees=True))
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)


def test_to_rotation_round_trip_keeps_leading_axes_flattened(random_quats):
    rotation = quat.to_rotation(random_quats)
    assert len(rotation) == 15
    np.testing.assert_allclose(quat.from_rotation(rotation).reshape(5, 3, 4),
                               quat.align_to(random_quats, quat.from_rotation(rotation)
                                             .reshape(5, 3, 4)), atol=1e-12)


def test_multiply_matches_scipy_composition(random_quats):
    a, b = random_quats[:, 0], random_quats[:, 1]
    expected = quat.from_rotation(quat.to_rotation(a) * quat.to_rotation(b))
    np.testing.assert_allclose(quat.align_to(quat.multiply(a, b), expected), expected, atol=1e-12)


def test_multiply_broadcasts_one_against_many(random_quats):
    one = random_quats[0, 0]
    np.testing.assert_allclose(quat.multiply(one, random_quats)[2, 1],
                               quat.multiply(one, random_quats[2, 1]), atol=1e-15)


def test_conjugate_is_inverse(random_quats):
    product = quat.multiply(random_quats, quat.conjugate(random_quats))
    np.testing.assert_allclose(product, quat.identity((5, 3)), atol=1e-12)


def test_conjugate_does_not_modify_input(random_quats):
    before = random_quats.copy()
    quat.conjugate(random_quats)
    np.testing.assert_array_equal(random_quats, before)


def test_normalize_gives_unit_length_and_rejects_zero():
    q = quat.normalize([[2.0, 0, 0, 0], [1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(q, [[1, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]])
    with pytest.raises(ValueError, match="zero"):
        quat.normalize([0.0, 0.0, 0.0, 0.0])


def test_rotate_matches_scipy_apply(random_quats):
    vectors = np.random.default_rng(1).normal(size=(5, 3, 3))
    expected = quat.to_rotation(random_quats).apply(vectors.reshape(-1, 3)).reshape(5, 3, 3)
    np.testing.assert_allclose(quat.rotate(random_quats, vectors), expected, atol=1e-12)


def test_rotate_quarter_turn_about_z():
    q = quat.from_rotation(Rotation.from_euler("z", 90, degrees=True))
    np.testing.assert_allclose(quat.rotate(q, [1.0, 0, 0]), [0, 1.0, 0], atol=1e-12)


def test_make_continuous_flips_into_previous_hemisphere():
    angles = np.linspace(0, 170, 6)[:, None]
    base = quat.from_rotation(Rotation.from_euler("x", angles, degrees=True))
    signs = np.array([1, -1, -1, 1, -1, 1.0])
    continuous = quat.make_continuous(base * signs[:, None])
    np.testing.assert_allclose(continuous, base, atol=1e-12)
    assert np.all(np.sum(continuous[1:] * continuous[:-1], axis=-1) >= 0)


def test_make_continuous_handles_joint_axis_independently():
    angles = np.linspace(0, 90, 4)[:, None]
    track = quat.from_rotation(Rotation.from_euler("y", angles, degrees=True))
    frames = np.stack([track, track], axis=1)  # (F, 2, 4)
    frames[2, 1] *= -1
    continuous = quat.make_continuous(frames)
    np.testing.assert_allclose(continuous[:, 0], track, atol=1e-12)
    np.testing.assert_allclose(continuous[:, 1], track, atol=1e-12)


def test_align_to_reference_hemisphere(random_quats):
    reference = random_quats[0, 0]
    aligned = quat.align_to(random_quats, reference)
    assert np.all(aligned @ reference >= 0)
    np.testing.assert_allclose(np.abs(aligned), np.abs(random_quats))


def test_angle_between_known_and_sign_independent():
    a = quat.from_rotation(Rotation.from_euler("z", 10, degrees=True))
    b = quat.from_rotation(Rotation.from_euler("z", 100, degrees=True))
    assert np.degrees(quat.angle_between(a, b)) == pytest.approx(90.0)
    assert np.degrees(quat.angle_between(a, -b)) == pytest.approx(90.0)
    assert quat.angle_between(a, a) == pytest.approx(0.0, abs=1e-12)
    tiny = quat.from_rotation(Rotation.from_euler("x", 1e-6, degrees=True))
    assert np.degrees(quat.angle_between(quat.identity(), tiny)) == pytest.approx(1e-6, rel=1e-6)


def test_slerp_matches_scipy_slerp():
    from scipy.spatial.transform import Slerp

    ends = Rotation.from_euler("xyz", [[10, 20, 30], [80, -40, 100]], degrees=True)
    t = np.array([0.0, 0.25, 0.5, 0.9, 1.0])
    expected = quat.from_rotation(Slerp([0, 1], ends)(t))
    q0, q1 = quat.from_rotation(ends)
    got = quat.slerp(np.broadcast_to(q0, (5, 4)), np.broadcast_to(q1, (5, 4)), t)
    np.testing.assert_allclose(quat.angle_between(got, expected), 0.0, atol=1e-9)


def test_slerp_of_equal_quaternions_is_that_quaternion():
    q = quat.from_rotation(Rotation.from_euler("y", 33, degrees=True))
    np.testing.assert_allclose(quat.slerp(q, -q, 0.3), q, atol=1e-12)


def test_identity_shapes():
    assert quat.identity().shape == (4,)
    assert quat.identity(3).shape == (3, 4)
    np.testing.assert_array_equal(quat.identity((2, 5))[..., 0], np.ones((2, 5)))


def test_dots_give_the_numbers_of_a_reduction_along_the_last_axis():
    """quat.dots sums in numpy's order: bit for bit np.add.reduce(a * b, axis=-1), whatever the
    shape (one quaternion, a pose, a pool of poses) and the scale of the numbers."""
    rng = np.random.default_rng(4)
    for shape in ((4,), (1, 4), (21, 4), (50, 12, 4), (3000, 21, 4)):
        a = rng.normal(size=shape) * np.exp(rng.normal(scale=5.0, size=shape))
        b = rng.normal(size=shape[-2:] if len(shape) > 2 else shape)
        assert np.array_equal(quat.dots(a, b), np.add.reduce(a * b, axis=-1)), shape


def test_cross_gives_numpys_cross_products_broadcast():
    rng = np.random.default_rng(3)
    for a_shape, b_shape in [((3,), (3,)), ((3,), (6, 3)), ((4, 1, 3), (1, 5, 3)), ((0, 3), (3,))]:
        a, b = rng.normal(size=a_shape), rng.normal(size=b_shape)
        np.testing.assert_allclose(quat.cross(a, b), np.cross(a, b), rtol=1e-15, atol=1e-15)


def test_multiply_and_cross_refuse_the_wrong_number_of_components():
    with pytest.raises(ValueError, match="4 numbers"):
        quat.multiply(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="4 numbers"):
        quat.multiply(np.ones((2, 4)), np.ones((2, 5)))
    with pytest.raises(ValueError, match="3 numbers"):
        quat.cross(np.ones(4), np.ones(3))
