"""Pose vectors: K unit quaternions wxyz per frame, joint after joint, ``(..., 4K)`` (numpy only).

The operations every method and the evaluation share: viewing a pose vector per joint,
renormalizing, flipping into a reference hemisphere (``q`` and ``-q`` are the same rotation),
averaging rotations and blending weighted poses.
"""

import numpy as np

from . import quat


def joint_quaternions(q):
    """View pose vectors ``(..., 4K)`` as ``(..., K, 4)`` float64."""
    q = np.asarray(q, dtype=np.float64)
    return q.reshape(q.shape[:-1] + (-1, 4))


def normalize_pose(q):
    """Pose vectors ``(..., 4K)`` with each joint's quaternion scaled to unit length."""
    q = np.asarray(q, dtype=np.float64)
    return quat.normalize(joint_quaternions(q)).reshape(q.shape)


def align_pose(q, reference):
    """Pose vectors ``(..., 4K)`` with each joint flipped into ``reference``'s hemisphere.

    ``reference (4K,)`` or broadcastable to ``q``; same rotations, signs changed only.
    """
    q = np.asarray(q, dtype=np.float64)
    return quat.align_to(joint_quaternions(q), joint_quaternions(reference)).reshape(q.shape)


def mean_pose(q):
    """Average rotation per joint of pose vectors ``(n, 4K)`` -> ``(4K,)`` float64 unit.

    Per joint the principal eigenvector of ``sum q q^T`` (Markley et al.'s quaternion average,
    sign-independent), with its sign chosen so that ``w >= 0``.
    """
    joints = joint_quaternions(q)
    scatter = np.einsum("nki,nkj->kij", joints, joints)
    _, vectors = np.linalg.eigh(scatter)
    mean = vectors[:, :, -1]
    mean = np.where(mean[:, :1] < 0.0, -mean, mean)
    return mean.reshape(-1)


def blend_poses(poses, weights, reference=None):
    """Weighted average of pose vectors ``poses (..., m, 4K)`` with ``weights (..., m)`` ->
    ``(..., 4K)`` unit quaternions per joint.

    Each joint's quaternions are flipped into the hemisphere of ``reference (..., 4K)`` (default:
    the first of the m poses) before the weighted sum, then renormalized (a joint whose sum
    vanishes takes the reference's rotation).
    """
    joints = joint_quaternions(poses)
    ref = joints[..., 0, :, :] if reference is None else joint_quaternions(reference)
    # summed in order, not einsum: a frame's blend is the same numbers alone or in a batch
    dots = quat.dots(joints, ref[..., None, :, :])
    signs = np.where(dots < 0.0, -1.0, 1.0)
    weights = np.asarray(weights, dtype=np.float64)
    blended = np.add.reduce((weights[..., None] * signs)[..., None] * joints, axis=-3)
    norms = quat.norms(blended)
    if norms.size and norms.min() > 1e-12:
        blended = blended / norms
    else:
        blended = np.where(norms > 1e-12, blended / np.maximum(norms, 1e-12), ref)
    return blended.reshape(blended.shape[:-2] + (-1,))
