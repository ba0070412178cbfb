"""Synthetic training data for the model tests: smooth joint rotations and tilt-like sensors.

K joints rotate smoothly (sums of sinusoids of their rotation vectors); each of the S sensors sits
on one joint and reads the gravity direction in that joint's frame (what an accelerometer at rest
measures, in g), plus Gaussian noise. Deterministic for a given seed.
"""

import numpy as np

#: Largest angle (deg) between a training pose and the matchers' stored copy (float16 poses).
STORED_POSE_DEG = 0.06

from mocap_core import quat
from mocap_core.methods.data import ModelContext, TrainingData


def rotation_vectors_to_quaternions(v):
    """Rotation vectors ``(..., 3)`` rad -> unit quaternions ``(..., 4)`` wxyz."""
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    axis = v / np.maximum(angle, 1e-12)
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def synthetic_data(n_frames=600, n_joints=4, n_sensors=8, noise_g=0.01, seed=0, fps=60.0):
    """``(c (n, 3S) float32 g, q (n, 4K) float32)`` of one smooth synthetic take."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    freqs = rng.uniform(0.2, 1.0, size=(3, n_joints, 3))
    phases = rng.uniform(0, 2 * np.pi, size=(3, n_joints, 3))
    amps = rng.uniform(0.2, 0.7, size=(3, n_joints, 3))
    vectors = sum(amps[i] * np.sin(2 * np.pi * freqs[i] * t[:, None, None] + phases[i])
                  for i in range(3))
    q = rotation_vectors_to_quaternions(vectors)
    joint_of_sensor = np.arange(n_sensors) % n_joints
    mount = rotation_vectors_to_quaternions(rng.normal(scale=0.5, size=(n_sensors, 3)))
    gravity_up = np.array([0.0, 1.0, 0.0])
    world_to_sensor = quat.conjugate(quat.multiply(q[:, joint_of_sensor], mount))
    c = quat.rotate(world_to_sensor, gravity_up)
    c = c + rng.normal(scale=noise_g, size=c.shape)
    return (c.reshape(n_frames, -1).astype(np.float32),
            q.reshape(n_frames, -1).astype(np.float32))


def as_training(c, q, takes=None, fps=60.0):
    """:class:`TrainingData` of synthetic arrays ``c (n, 3S)``, ``q (n, 4K)``: joints ``j0``,
    ``j1``, ..., sensors ``s0``, ``s1``, ... strapped to the bone of joint ``s % K`` (as
    :func:`synthetic_data` mounts them), at ``fps`` Hz."""
    joints = [f"j{k}" for k in range(q.shape[1] // 4)]
    sensors = [f"s{s}" for s in range(c.shape[1] // 3)]
    bones = [joints[s % len(joints)] for s in range(len(sensors))]
    return TrainingData.checked(c, q, takes, ModelContext(joints, sensors, bones, fps))


def layout_training(c, q, joint_names, layout, fps=60.0, takes=None):
    """:class:`TrainingData` of ``c``, ``q`` for the joints ``joint_names`` and the sensors of
    ``layout`` (a :class:`~mocap_core.sensing.layout.SensorLayout`), at ``fps`` Hz."""
    bones = [spec.bone for spec in layout.sensors]
    return TrainingData.checked(c, q, takes, ModelContext(joint_names, layout.names, bones, fps))


def rewrite_model_file(source, target, change=None, drop=(), meta_change=None):
    """Copy the model file ``source`` to ``target`` with arrays changed (``{name: array}``),
    dropped (names) or its JSON meta edited (``meta_change(meta)``)."""
    import json

    with np.load(source, allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files if key not in drop}
    if meta_change is not None:
        meta = json.loads(str(arrays["meta"]))
        meta_change(meta)
        arrays["meta"] = np.array(json.dumps(meta))
    arrays.update(change or {})
    np.savez(target, **arrays)
    return target


def npz_round_trip(model):
    """``model`` rebuilt from its ``to_arrays()`` written to and read from an in-memory ``.npz``
    (``allow_pickle=False``), as the model file stores it; asserts the arrays are plain numbers."""
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **model.to_arrays())
    buffer.seek(0)
    with np.load(buffer, allow_pickle=False) as stored:
        arrays = {name: stored[name] for name in stored.files}
    assert all(a.dtype.kind in "fiu" for a in arrays.values())
    return type(model).from_arrays(arrays, model.get_params(), model.context), arrays


def synthetic_takes(frames_per_take, **options):
    """Several :func:`synthetic_data` takes (seed = take index) back to back -> ``(c (n, 3S),
    q (n, 4K), takes (n,) int)``; ``options`` go to :func:`synthetic_data`."""
    parts = [synthetic_data(n_frames=n, seed=seed, **options)
             for seed, n in enumerate(frames_per_take)]
    takes = np.repeat(np.arange(len(frames_per_take)), frames_per_take)
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]), takes


def angle_deg(a, b):
    """Geodesic angle (deg) per frame and joint between pose vectors ``a, b (n, 4K)``."""
    return np.degrees(quat.angle_between(a.reshape(len(a), -1, 4), b.reshape(len(b), -1, 4)))
