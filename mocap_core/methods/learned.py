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

import re
import sys
import warnings
from contextlib import redirect_stdout

import numpy as np

from .. import quat
from .arrays import Array

#: Hidden layers of every network.
HIDDEN_LAYERS = 2
#: Added to a feature's standard deviation before dividing by it.
MIN_SCALE = 1e-6


def stage_arrays(stage, inputs, outputs, members="M"):
    """The :class:`~.arrays.Array` declarations of one stage's ensemble: ``<stage>_in_mean``,
    ``<stage>_in_scale`` ``(M, inputs)``, the layers ``<stage>_w1 (M, inputs, H)``, ``_b1 (M,
    H)``, ``_w2 (M, H, H)``, ``_b2``, ``_w3 (M, H, outputs)``, ``_b3``, and ``<stage>_out_mean``,
    ``<stage>_out_scale`` ``(M, outputs)``; ``inputs``, ``outputs`` and ``members`` (``M``) are
    shape symbols."""
    arrays = {f"{stage}_in_mean": Array("float32", (members, inputs)),
              f"{stage}_in_scale": Array("float32", (members, inputs), positive=True)}
    sizes = [inputs] + ["H"] * HIDDEN_LAYERS + [outputs]
    for layer, (rows, columns) in enumerate(zip(sizes[:-1], sizes[1:]), start=1):
        arrays[f"{stage}_w{layer}"] = Array("float32", (members, rows, columns))
        arrays[f"{stage}_b{layer}"] = Array("float32", (members, columns))
    arrays[f"{stage}_out_mean"] = Array("float32", (members, outputs))
    arrays[f"{stage}_out_scale"] = Array("float32", (members, outputs), positive=True)
    return arrays


class EpochLines:
    """A text stream standing in for stdout during a network's fit: the lines
    ``MLPRegressor(verbose=True)`` prints at the end of each epoch ("Iteration 3, loss = ...")
    call ``progress(epoch)``; every other line goes on to ``stream``."""

    EPOCH = re.compile(r"^Iteration (\d+), loss = ")

    def __init__(self, progress, stream):
        self.progress = progress
        self.stream = stream
        self._partial = ""

    def write(self, text):
        self._partial += text
        *lines, self._partial = self._partial.split("\n")
        for line in lines:
            match = self.EPOCH.match(line)
            if match:
                self.progress(int(match.group(1)))
            else:
                self.stream.write(line + "\n")
        return len(text)

    def flush(self):
        self.stream.flush()


def fit_stage(x, y, hidden, alpha, epochs, batch, learning_rate, seed, pooled_scale=False,
              progress=None):
    """One network's arrays for ``x (n, in) float32 -> y (n, out)``: ``{"in_mean", "in_scale"
    (in,), "w1", "b1", ..., "out_mean", "out_scale" (out,)}`` float32.

    scikit-learn's ``MLPRegressor`` (``HIDDEN_LAYERS`` ReLU layers of ``hidden`` units, Adam with
    ``learning_rate``, L2 penalty ``alpha``, mini-batches of ``batch`` rows, exactly ``epochs``
    passes, random state ``seed``) on the z-scored columns of ``x`` and ``y``; with
    ``pooled_scale`` every output column shares one scale (the positions: metres alike).
    ``progress(epoch)`` (optional) is called after each epoch (scikit-learn's own epoch lines,
    read through :class:`EpochLines`; the numbers are the same with or without it)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.neural_network import MLPRegressor

    in_mean, in_scale = x.mean(axis=0), x.std(axis=0) + MIN_SCALE
    out_mean = y.mean(axis=0)
    out_scale = np.full(y.shape[1], y.std() + MIN_SCALE) if pooled_scale else \
        y.std(axis=0) + MIN_SCALE
    net = MLPRegressor(hidden_layer_sizes=(int(hidden),) * HIDDEN_LAYERS, alpha=alpha,
                       batch_size=int(batch), learning_rate_init=learning_rate,
                       max_iter=int(epochs), shuffle=True, random_state=int(seed),
                       early_stopping=False, n_iter_no_change=int(epochs) + 1, tol=0.0,
                       verbose=progress is not None)
    with warnings.catch_warnings(), redirect_stdout(
            EpochLines(progress, sys.stdout) if progress is not None else sys.stdout):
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
    """The two-stage ensemble of a model's arrays (``<prefix>pos_*`` and ``<prefix>rot_*``, see
    :func:`stage_arrays`): :meth:`poses` of feature windows (row by row, a live step's numbers),
    :meth:`take_poses` of a whole take's (BLAS; ``output_order``: the order of the output
    columns in its last product, e.g. the joints by name, so that the model's joint order does
    not change a number; None: as stored). Numpy only."""

    def __init__(self, arrays, prefix="", output_order=None):
        def stage(name):
            start = prefix + name
            return {key[len(start):]: value for key, value in arrays.items()
                    if key.startswith(start)}

        self.positions = StageEnsemble(stage("pos_"))
        self.rotations = StageEnsemble(stage("rot_"))
        self.output_order = output_order
        self._take = None

    def take_poses(self, windows):
        """Poses ``(n, P) float64`` (each joint normalized) of a whole take's feature windows
        ``windows (n, D)``, as :meth:`poses` within float32 rounding, by BLAS matrix products
        over :data:`TAKE_BLOCK` frames at a time (not bit for bit :meth:`poses`: BLAS picks
        its kernels by size); deterministic for the same windows."""
        if self._take is None:
            self._take = TakeNetwork(self.positions, self.rotations, self.output_order)
        windows = np.asarray(windows, dtype=np.float32)
        out = np.empty((len(windows), self.rotations.out_mean.shape[2]))
        for start in range(0, len(windows), TAKE_BLOCK):
            out[start:start + TAKE_BLOCK] = self._take.poses(windows[start:start + TAKE_BLOCK])
        return out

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


#: Frames per block of :meth:`PoseNetwork.take_poses`.
TAKE_BLOCK = 2048


class TakeNetwork:
    """:class:`PoseNetwork`'s ensemble laid out for BLAS over many frames: each member's input
    standardization folded into its first layers, and the first layers of every member and
    both stages (for stage 2, its window's part) stacked into one matrix, so a block of windows
    starts with one large product (float32). The last products give their outputs in
    ``output_order`` (columns of the stored outputs; None: as stored), put back in place after
    (BLAS may round a column by where it stands in the matrix)."""

    def __init__(self, positions, rotations, output_order=None):
        width = positions.in_mean.shape[2]
        first = [_folded(positions, m) for m in range(len(positions))]
        second = [_folded(rotations, m) for m in range(len(rotations))]
        self.members = len(first)
        self.hidden = first[0][0].shape[1]
        self.window_weights = np.ascontiguousarray(np.concatenate(
            [w for w, _ in first] + [w[:width] for w, _ in second], axis=1))
        self.window_bias = np.concatenate([b for _, b in first] + [b for _, b in second])
        self.position_weights = [np.ascontiguousarray(w[width:]) for w, _ in second]
        self.position_layers = [_later_layers(positions, m) for m in range(self.members)]
        width_out = rotations.out_mean.shape[2]
        self.order = np.arange(width_out) if output_order is None else np.asarray(output_order)
        self.rotation_layers = [_later_layers(rotations, m, self.order)
                                for m in range(self.members)]
        self.position_out = (positions.out_scale[:, 0], positions.out_mean[:, 0])
        self.rotation_out = (rotations.out_scale[:, 0, self.order],
                             rotations.out_mean[:, 0, self.order])

    def poses(self, x):
        """Poses ``(n, P) float64`` of windows ``x (n, D) float32``: per member the positions,
        then the rotations; the members' outputs averaged, each joint normalized."""
        first = x @ self.window_weights + self.window_bias
        size, total = self.hidden, None
        for m in range(self.members):
            hidden = np.maximum(first[:, m * size:(m + 1) * size], 0.0)
            positions = _run_layers(hidden, self.position_layers[m]) * \
                self.position_out[0][m] + self.position_out[1][m]
            second = first[:, (self.members + m) * size:(self.members + m + 1) * size] + \
                positions @ self.position_weights[m]
            y = _run_layers(np.maximum(second, 0.0), self.rotation_layers[m]) * \
                self.rotation_out[0][m] + self.rotation_out[1][m]
            total = y if total is None else total + y
        placed = np.empty_like(total)
        placed[:, self.order] = total
        joints = (placed / np.float32(self.members)).astype(np.float64).reshape(len(x), -1, 4)
        norms = np.sqrt(quat.dots(joints, joints))
        return (joints / np.maximum(norms, MIN_SCALE)[..., None]).reshape(len(x), -1)


def _folded(stage, m):
    """Member ``m``'s first layer of a :class:`StageEnsemble` with its input standardization
    folded in -> ``(weights (in, H), bias (H,))`` float32: ``x @ weights + bias`` is the first
    layer of ``(x - mean) / scale``."""
    weights = stage.layers[0][0][m].T / stage.in_scale[m, 0][:, None]
    bias = stage.layers[0][1][m, 0] - stage.in_mean[m, 0] @ weights
    return weights.astype(np.float32), bias.astype(np.float32)


def _later_layers(stage, m, output_order=None):
    """Member ``m``'s layers after the first -> ``[(weights (in, out), bias (out,))]``, the
    last one's outputs in ``output_order`` (None: as stored)."""
    layers = [(np.ascontiguousarray(w[m].T), b[m, 0]) for w, b in stage.layers[1:]]
    if output_order is not None:
        weights, bias = layers[-1]
        layers[-1] = (np.ascontiguousarray(weights[:, output_order]), bias[output_order])
    return layers


def _run_layers(h, layers):
    """``h (n, in)`` through ``layers`` (ReLU between them, none after the last)."""
    for k, (weights, bias) in enumerate(layers):
        h = h @ weights + bias
        if k < len(layers) - 1:
            np.maximum(h, 0.0, out=h)
    return h
