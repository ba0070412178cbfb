"""Simulated copies of a database's readings: each take's poses read again through a strapping
moved a little (``build_database(..., copies=N)``, ``build-db --copies N``), training data for the
methods that learn from more than the readings themselves (``guided``'s network).

Copy ``k`` of take ``i`` is :func:`simulate_copy` of the take's poses and root positions as the
database holds them, with seed :func:`copy_seed` (``COPY_SEED + database seed + k * takes +
i``): deterministic, and never one of the evaluation's seeds (1001.., 2001..).
"""

import numpy as np

from . import quat
from .cleaning import clean_outliers
from .motion import Motion
from .poses import normalize_pose
from .sensing.ideal import simulate_readings
from .sensing.physics import LOWPASS_HZ
from .sensing.straps import along_bones

#: Copies ``build-db`` (and so the demo, the add-on's training and the evaluation scripts) makes:
#: the copies ``guided`` was tuned with.
DEFAULT_COPIES = 2
#: First seed of the copies (far from the evaluation's 1001.., 2001..).
COPY_SEED = 50_000
#: Mixed into a copy's seed for its strap positions' own random stream.
STRAP_SALT = 7_301
#: Mounts of a copy: moved this far (m) and turned this much (deg), as the evaluation perturbs a
#: held-out take's.
COPY_OFFSET_M = 0.03
COPY_ANGLE_DEG = 5.0
#: Where a copy's sensors sit along their bones: uniform in this range of the bone's length.
COPY_STRAP_RANGE = (0.15, 0.90)
#: How copy ``k`` differentiates its trajectories (:func:`~.sensing.physics.acceleration`):
#: ``COPY_BANDWIDTHS[k % len(COPY_BANDWIDTHS)]``.
COPY_BANDWIDTHS = ({"lowpass_hz": LOWPASS_HZ, "stencil": "central"},
                   {"lowpass_hz": None, "stencil": "three_point"})


def copy_seed(database_seed, copy, take, n_takes):
    """The seed of copy ``copy`` of take ``take`` (0-based) of a database of ``n_takes`` takes."""
    return COPY_SEED + database_seed + copy * n_takes + take


def simulate_copy(skeleton, joint_names, q, root_position, layout, fps, seed, copy=0):
    """Copy ``copy`` ``(n, 3S) float32`` g of a take's readings: its poses ``q (n, 4K)`` of
    ``joint_names`` (the ``skeleton``'s other joints at rest) and root positions ``root_position
    (n, 3)`` m at ``fps`` Hz, read by the ideal simulation through ``layout`` perturbed by
    ``seed`` (:data:`COPY_OFFSET_M`, :data:`COPY_ANGLE_DEG`) and strapped along the bones
    (:func:`copy_layout`), at the copy's bandwidth (:data:`COPY_BANDWIDTHS`), cleaned as the
    database is."""
    rotations = quat.identity((len(q), skeleton.n_joints))
    rotations[:, skeleton.subset_indices(joint_names)] = normalize_pose(q).reshape(len(q), -1, 4)
    motion = Motion(skeleton, root_position, rotations, fps)
    strapped = copy_layout(layout, skeleton, seed)
    frames = simulate_readings(motion, strapped, seed=seed, fps=fps,
                               **COPY_BANDWIDTHS[copy % len(COPY_BANDWIDTHS)])
    return np.asarray(clean_outliers(frames, strapped.range_g()).frames, dtype=np.float32)


def copy_layout(layout, skeleton, seed):
    """The straps of a copy with ``seed``: ``layout`` perturbed (:data:`COPY_OFFSET_M`,
    :data:`COPY_ANGLE_DEG`), each sensor then moved along its bone to a fraction drawn
    uniformly in :data:`COPY_STRAP_RANGE` (its own random stream of ``seed``)."""
    perturbed = layout.perturbed(seed, offset_m=COPY_OFFSET_M, angle_deg=COPY_ANGLE_DEG)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), STRAP_SALT]))
    fractions = rng.uniform(*COPY_STRAP_RANGE, size=len(layout.sensors))
    return along_bones(perturbed, skeleton, fractions)
