"""Learned poses from causal feature windows: an ensemble of two-stage ReLU networks.

As TransPose (Yi et al. 2021) does with its leaf-joints-first cascade, a network first maps a
causal window of sensor features to the joints' positions, and a second one maps the window and
those positions to the joints' rotations:

- stage 1 (``pos``): window ``x (D,)`` -> joint positions ``p (Q,)`` m (``Q = 3 K``, the root
  at the origin, heading removed), trained on the true positions;
- stage 2 (``rot``): ``[x, p] (E = D + Q,)`` -> ``(P = 4 K,)`` quaternion numbers, trained on
  the true positions plus Gaussian noise (so it does not trust stage 1 blindly), decoded by
  normalizing each joint's four numbers.

Each stage is a scikit-learn ``MLPRegressor`` (two hidden ReLU layers, identity output) fitted
on z-scored inputs and outputs (:func:`fit_stage`, scikit-learn imported there only); the
ensemble averages ``M`` networks trained with other random seeds, in output units, before
decoding. Learned weights are float32 arrays stacked over the members (:func:`stage_arrays`
declares them for a model file). Inference is numpy only (:class:`PoseNetwork`) and computes
every frame with the same dot products whether it is one frame (a live step) or a block of
frames (offline synthesis), so both give the same numbers bit for bit.
"""

import warnings

import numpy as np

from .. import quat
from .arrays import Array

#: Hidden layers of every network.
HIDDEN_LAYERS = 2
#: Added to a feature's standard deviation before dividing by it.
MIN_SCALE = 1e-6


def stage_arrays(stage, inputs, outputs):
    """The :class:`~.arrays.Array` declarations of one stage's ensemble: ``<stage>_in_mean``,
    ``<stage>_in_scale`` ``(M, inputs)``, the layers ``<stage>_w1 (M, inputs, H)``, ``_b1 (M,
    H)``, ``_w2 (M, H, H)``, ``_b2``, ``_w3 (M, H, outputs)``, ``_b3``, and ``<stage>_out_mean``,
    ``<stage>_out_scale`` ``(M, outputs)``; ``inputs`` and ``outputs`` are shape symbols."""
    arrays = {f"{stage}_in_mean": Array("float32", ("M", inputs)),
              f"{stage}_in_scale": Array("float32", ("M", inputs), positive=True)}
    sizes = [inputs] + ["H"] * HIDDEN_LAYERS + [outputs]
    for layer, (rows, columns) in enumerate(zip(sizes[:-1], sizes[1:]), start=1):
        arrays[f"{stage}_w{layer}"] = Array("float32", ("M", rows, columns))
        arrays[f"{stage}_b{layer}"] = Array("float32", ("M", columns))
    arrays[f"{stage}_out_mean"] = Array("float32", ("M", outputs))
    arrays[f"{stage}_out_scale"] = Array("float32", ("M", outputs), positive=True)
    return arrays


def fit_stage(x, y, hidden, alpha, epochs, batch, learning_rate, seed, pooled_scale=False):
    """One network's arrays for ``x (n, in) float32 -> y (n, out)``: ``{"in_mean", "in_scale"
    (in,), "w1", "b1", ..., "out_mean", "out_scale" (out,)}`` float32.

    scikit-learn's ``MLPRegressor`` (``HIDDEN_LAYERS`` ReLU layers of ``hidden`` units, Adam with
    ``learning_rate``, L2 penalty ``alpha``, mini-batches of ``batch`` rows, exactly ``epochs``
    passes, random state ``seed``) on the z-scored columns of ``x`` and ``y``; with
    ``pooled_scale`` every output column shares one scale (the positions: metres alike)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPRegressor

    in_mean, in_scale = x.mean(axis=0), x.std(axis=0) + MIN_SCALE
    out_mean = y.mean(axis=0)
    out_scale = np.full(y.shape[1], y.std() + MIN_SCALE) if pooled_scale else \
        y.std(axis=0) + MIN_SCALE
    net = MLPRegressor(hidden_layer_sizes=(int(hidden),) * HIDDEN_LAYERS, alpha=alpha,
                       batch_size=int(batch), learning_rate_init=learning_rate,
                       max_iter=int(epochs), shuffle=True, random_state=int(seed),
                       early_stopping=False, n_iter_no_change=int(epochs) + 1, tol=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a fixed number of epochs
        net.fit(((x - in_mean) / in_scale).astype(np.float32),
                ((y - out_mean) / out_scale).astype(np.float32))
    arrays = {"in_mean": in_mean, "in_scale": in_scale, "out_mean": out_mean,
              "out_scale": out_scale}
    for layer, (w, b) in enumerate(zip(net.coefs_, net.intercepts_), start=1):
        arrays[f"w{layer}"], arrays[f"b{layer}"] = w, b
    return {name: np.asarray(value, dtype=np.float32) for name, value in arrays.items()}


def stacked(stage, networks):
    """The arrays of ``networks`` (a list of :func:`fit_stage` outputs) stacked over the
    members, named as :func:`stage_arrays` declares them for ``stage``."""
    return {f"{stage}_{name}": np.stack([net[name] for net in networks])
            for name in networks[0]}


#: Frames per block of :meth:`PoseNetwork.poses` (bounds its temporary arrays).
NETWORK_BLOCK = 256


class StageEnsemble:
    """One stage's members, numpy float32: :meth:`forward` of input rows -> every member's
    outputs in output units. ``arrays``: the stage's arrays without the ``<stage>_`` prefix."""

    def __init__(self, arrays):
        self.in_mean = arrays["in_mean"][:, None, :]
        self.in_scale = arrays["in_scale"][:, None, :]
        self.layers = [(np.ascontiguousarray(np.swapaxes(arrays[f"w{k}"], 1, 2)),
                        arrays[f"b{k}"][:, None, :])
                       for k in range(1, HIDDEN_LAYERS + 2)]  # (M, out, in): one dot per output
        self.out_mean = arrays["out_mean"][:, None, :]
        self.out_scale = arrays["out_scale"][:, None, :]

    def __len__(self):
        return len(self.in_mean)

    def forward(self, x):
        """Every member's outputs ``(M, n, out) float32`` of the inputs ``x (n, in)`` or ``(M,
        n, in)`` (member m's own inputs) float32.

        Each layer is one ``einsum`` over all members and rows whose every output number is one
        dot product of a weight row and an input row, summed along the input in the same
        numpy loop whatever ``n`` is: a row gets the same numbers alone (a live step) or among
        a block (offline). Not BLAS: its matrix products pick other kernels for other row
        counts (one row: gemv; few rows: its small-matrix kernel), whose sums round
        differently, and spread over threads, which on a busy machine costs far more than it
        saves (a 4-take model on a loaded 2-core machine: a step's median 0.97 ms with BLAS on
        one thread, 39 ms on its default two)."""
        h = (x - self.in_mean) / self.in_scale
        last = len(self.layers) - 1
        for k, (w, b) in enumerate(self.layers):
            h = np.einsum("mji,mni->mnj", w, h) + b
            if k < last:
                np.maximum(h, 0.0, out=h)
        return h * self.out_scale + self.out_mean


class PoseNetwork:
    """The two-stage ensemble of a model's arrays (``pos_*`` and ``rot_*``, see
    :func:`stage_arrays`): :meth:`poses` of feature windows. Numpy only."""

    def __init__(self, arrays):
        self.positions = StageEnsemble({key[4:]: value for key, value in arrays.items()
                                        if key.startswith("pos_")})
        self.rotations = StageEnsemble({key[4:]: value for key, value in arrays.items()
                                        if key.startswith("rot_")})

    def poses(self, windows):
        """Poses ``(n, P) float64`` (each joint's quaternion normalized) of feature windows
        ``windows (n, D)``: per member the positions, then the rotations; the members' outputs
        averaged. Row by row the same numbers whatever the block (:meth:`StageEnsemble.forward`),
        ``NETWORK_BLOCK`` frames at a time."""
        windows = np.asarray(windows, dtype=np.float32)
        out = np.empty((len(windows), self.rotations.out_mean.shape[2]))
        for start in range(0, len(windows), NETWORK_BLOCK):
            out[start:start + NETWORK_BLOCK] = self._block(windows[start:start + NETWORK_BLOCK])
        return out

    def _block(self, x):
        """:meth:`poses` of ``x (n, D) float32``."""
        p = self.positions.forward(x)
        seen = np.empty(p.shape[:2] + (x.shape[1] + p.shape[2],), dtype=np.float32)
        seen[:, :, :x.shape[1]] = x  # every member sees the window, then its own positions
        seen[:, :, x.shape[1]:] = p
        y = self.rotations.forward(seen)
        total = y[0]
        for member in y[1:]:  # summed member after member, as a single frame is
            total = total + member
        joints = (total / np.float32(len(y))).astype(np.float64).reshape(len(x), -1, 4)
        norms = np.sqrt(quat.dots(joints, joints))
        return (joints / np.maximum(norms, MIN_SCALE)[..., None]).reshape(len(x), -1)
