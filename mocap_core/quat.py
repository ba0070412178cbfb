"""Unit-quaternion math, ``(w, x, y, z)`` order, vectorized over any leading axes.

Imports numpy only. scipy's ``Rotation`` stores ``(x, y, z, w)``: :func:`to_rotation` and
:func:`from_rotation` are the only places in the core that convert between the two orders
(scipy is imported inside them). Every function takes arrays of shape ``(..., 4)`` (and
``(..., 3)`` vectors) and broadcasts leading axes with numpy's rules.
"""

import math

import numpy as np


def identity(shape=()):
    """Identity quaternions ``shape + (4,)`` float64: ``(1, 0, 0, 0)``; ``shape`` int or tuple."""
    shape = (shape,) if isinstance(shape, (int, np.integer)) else tuple(shape)
    q = np.zeros(shape + (4,))
    q[..., 0] = 1.0
    return q


def multiply(q1, q2):
    """Hamilton product ``q1 * q2`` (apply ``q2`` first, then ``q1``): ``(..., 4)``.

    Written into one output array component by component (no ``moveaxis``/``stack``: a live
    tick makes a dozen products of a few quaternions, where numpy's per-call cost is most of
    the time)."""
    q1 = np.asarray(q1, dtype=np.float64)
    q2 = np.asarray(q2, dtype=np.float64)
    if q1.shape[-1:] != (4,) or q2.shape[-1:] != (4,):
        raise ValueError(f"quaternions have 4 numbers, not {q1.shape[-1:]} and {q2.shape[-1:]}")
    w1, x1, y1, z1 = q1[..., 0], q1[..., 1], q1[..., 2], q1[..., 3]
    w2, x2, y2, z2 = q2[..., 0], q2[..., 1], q2[..., 2], q2[..., 3]
    out = np.empty(np.broadcast_shapes(q1.shape, q2.shape))
    out[..., 0] = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    out[..., 1] = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    out[..., 2] = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    out[..., 3] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    return out


def conjugate(q):
    """Conjugate ``(w, -x, -y, -z)``, the inverse of a unit quaternion: ``(..., 4)``."""
    q = np.array(q, dtype=np.float64)
    q[..., 1:] *= -1.0
    return q


def normalize(q):
    """Scale each quaternion to unit length: ``(..., 4)``. A zero quaternion raises ValueError."""
    q = np.asarray(q, dtype=np.float64)
    norm = norms(q)
    if norm.size and not (norm.min() > 0.0 and np.isfinite(norm.max())):
        raise ValueError("cannot normalize a zero or non-finite quaternion")
    return q / norm


def as_unit(q):
    """``q (4,)`` scaled to unit length unless it already is within 1e-12, so a stored unit
    quaternion reads back bit for bit (``normalize`` twice may change the last bit). Huge or
    tiny components (``[1e308, ...]``, whose norm overflows; ``[5e-324, 0, 0, 0]``, whose norm
    underflows) are first divided by the largest one. A zero or non-finite ``q`` raises
    ValueError."""
    q = np.asarray(q, dtype=np.float64)
    with np.errstate(over="ignore", under="ignore"):
        norm = float(np.sqrt(np.dot(q, q)))
    if abs(norm - 1.0) <= 1e-12:
        return q
    if np.all(np.isfinite(q)) and q.any() and not 1e-150 < norm < 1e150:
        q = q / np.max(np.abs(q))
    return normalize(q)


def norms(q):
    """Euclidean length of each ``q (..., 4)`` -> ``(..., 1)`` float64 (as ``np.linalg.norm``
    along the last axis, with fewer Python calls)."""
    return np.sqrt(dots(q, q))[..., None]


def dots(q1, q2):
    """Dot product of each pair of ``q1, q2 (..., 4)`` (broadcast) -> ``(...)`` float64: the
    products summed w, x, y, z in turn, the numbers ``np.add.reduce(q1 * q2, axis=-1)`` gives,
    in about half its time on a pool of poses (measured 6 against 12 us on 50 x 12; a reduction
    along a short last axis costs numpy a loop per quaternion)."""
    p = q1 * q2
    return ((p[..., 0] + p[..., 1]) + p[..., 2]) + p[..., 3]


def rotate(q, v):
    """Rotate ``v (..., 3)`` by unit quaternions ``q (..., 4)`` (``q v q*``): ``(..., 3)``."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def cross(a, b):
    """Cross products of ``a, b (..., 3)`` float64 (broadcast) -> ``(..., 3)``: the numbers
    ``np.cross`` gives, at less than half its cost on a few vectors (it moves axes and checks
    shapes on every call)."""
    if a.shape[-1:] != (3,) or b.shape[-1:] != (3,):
        raise ValueError(f"vectors have 3 numbers, not {a.shape[-1:]} and {b.shape[-1:]}")
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def about_axis(axis, angle):
    """Rotations by ``angle (...)`` radians about the unit ``axis (..., 3)``: ``(..., 4)``."""
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * np.asarray(axis, dtype=np.float64)],
                          axis=-1)


def from_rotation_vector(degrees):
    """wxyz of the rotation vector ``degrees (3,)`` (axis times angle in degrees)."""
    vector = np.radians(np.asarray(degrees, dtype=np.float64))
    angle = float(np.linalg.norm(vector))
    if angle == 0.0:
        return identity()
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * vector / angle])


def make_continuous(q):
    """Flip signs along axis 0 so each frame lies in the previous frame's hemisphere.

    ``q (F, ..., 4)``; frame 0 keeps its sign; returns a new array of the same shape in which
    consecutive quaternions have a non-negative dot product (same rotations).
    """
    q = np.array(q, dtype=np.float64)
    if q.shape[0] < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumsum(dots < 0.0, axis=0) % 2
    signs = np.concatenate([np.ones_like(dots[:1]), 1.0 - 2.0 * flips], axis=0)
    return q * signs[..., None]


def align_to(q, reference):
    """Flip each ``q (..., 4)`` into the hemisphere of ``reference`` (broadcast): ``(..., 4)``."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(dots(q, np.asarray(reference, dtype=np.float64))[..., None] < 0.0, -q, q)


def angle_between(q1, q2):
    """Geodesic angle between the rotations ``q1`` and ``q2`` (sign-independent): ``(...)`` rad.

    In ``[0, pi]``; computed as ``2 atan2(|vec(d)|, |w(d)|)`` with ``d = q1* q2``, which stays
    accurate for small angles.
    """
    d = multiply(conjugate(q1), q2)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def slerp(q0, q1, t):
    """Spherical linear interpolation from ``q0`` to ``q1`` (both ``(..., 4)`` unit) at ``t``.

    ``t (...)`` in ``[0, 1]`` broadcasts with the leading axes. Takes the short arc (``q1`` is
    flipped into ``q0``'s hemisphere); nearly equal quaternions fall back to normalized lerp.
    Returns ``(..., 4)`` unit quaternions.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = align_to(q1, q0)
    t = np.asarray(t, dtype=np.float64)[..., None]
    cos_theta = np.clip(np.sum(q0 * q1, axis=-1, keepdims=True), -1.0, 1.0)
    theta = np.arccos(cos_theta)
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    w0 = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(small, t, np.sin(t * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)


def from_matrix(m):
    """Unit quaternions ``(..., 4)`` wxyz of rotation matrices ``m (..., 3, 3)`` (``v' = m v``;
    the columns of ``m`` are the rotated axes), with ``w >= 0``. Each quaternion is divided out
    of its largest component, so there is no cancellation near 180 degrees."""
    m = np.asarray(m, dtype=np.float64)
    d0, d1, d2 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    wx, wy, wz = (m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                  m[..., 1, 0] - m[..., 0, 1])
    xy, xz, yz = (m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0],
                  m[..., 1, 2] + m[..., 2, 1])
    ww, xx = 1.0 + d0 + d1 + d2, 1.0 + d0 - d1 - d2
    yy, zz = 1.0 - d0 + d1 - d2, 1.0 - d0 - d1 + d2
    # Row k holds 4 q_k q (q_k: w, x, y, z): any row is q up to the factor 4 q_k.
    rows = np.stack([np.stack([ww, wx, wy, wz], -1), np.stack([wx, xx, xy, xz], -1),
                     np.stack([wy, xy, yy, yz], -1), np.stack([wz, xz, yz, zz], -1)], -2)
    best = np.argmax(np.stack([ww, xx, yy, zz], -1), axis=-1)[..., None, None]
    q = np.take_along_axis(rows, np.repeat(best, 4, axis=-1), axis=-2)[..., 0, :]
    q = normalize(q)
    return np.where(q[..., :1] < 0.0, -q, q)


def to_rotation(q):
    """scipy ``Rotation`` of ``q (..., 4)`` wxyz; leading axes are flattened (C order)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, dtype=np.float64)
    flat = q.reshape(-1, 4) if q.ndim > 1 else q
    return Rotation.from_quat(flat[..., [1, 2, 3, 0]])


def from_rotation(rotation):
    """wxyz quaternions of a scipy ``Rotation``: ``(4,)`` for one rotation, else ``(N, 4)``."""
    xyzw = rotation.as_quat()
    return np.ascontiguousarray(xyzw[..., [3, 0, 1, 2]])
