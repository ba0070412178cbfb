"""Numeric helpers of the methods (numpy only): channel and pose-vector columns, the row-stable
product, the readings' standardization and seconds turned into frames and per-frame factors."""

import math

import numpy as np

#: Standard deviations below this (in g) count as a constant channel and are not scaled.
MIN_CHANNEL_STD_G = 1e-6


def channels_of(sensors):
    """Channel indices ``(3 s,) int64`` of sensor indices ``sensors (s,)``."""
    return (3 * np.asarray(sensors, dtype=np.int64).reshape(-1, 1) + np.arange(3)).reshape(-1)


def columns_of(joints):
    """Pose-vector columns ``(4 j,) int64`` of joint indices ``joints (j,)``."""
    return (4 * np.asarray(joints, dtype=np.int64).reshape(-1, 1) + np.arange(4)).reshape(-1)


#: Rows per block of :func:`rowwise_matmul`: a multiple of the row unroll of every BLAS kernel.
ROW_BLOCK = 16


def rowwise_matmul(a, b):
    """``a (n, D) @ b (D, M)`` -> ``(n, M) float64``, computed in blocks of exactly
    :data:`ROW_BLOCK` rows (the last one padded with zeros).

    Every block is the same BLAS call, so each row's product is the same numbers whether the row
    is computed alone (the live ``step``) or among thousands (offline ``run``); a plain ``@``
    takes another kernel for one row (gemv) than for many (gemm), whose sums round differently.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    n = len(a)
    out = np.empty((n, b.shape[1]))
    whole = n - n % ROW_BLOCK
    for start in range(0, whole, ROW_BLOCK):
        np.matmul(a[start:start + ROW_BLOCK], b, out=out[start:start + ROW_BLOCK])
    if whole < n:
        padded = np.zeros((ROW_BLOCK, a.shape[1]))
        padded[:n - whole] = a[whole:]
        out[whole:] = (padded @ b)[:n - whole]
    return out


def standardization(c):
    """Per-channel mean and scale of sensor frames ``c (n, C) g`` -> two ``(C,)`` float64.

    The scale is the standard deviation, or 1 for (nearly) constant channels.
    """
    c = np.asarray(c, dtype=np.float64)
    std = c.std(axis=0)
    return c.mean(axis=0), np.where(std < MIN_CHANNEL_STD_G, 1.0, std)


def frames_of(seconds, fps):
    """The whole number of frames nearest ``seconds`` at ``fps`` Hz (halves round up)."""
    return int(math.floor(seconds * fps + 0.5))


def per_frame_factor(half_life, fps):
    """The per-frame factor ``0.5 ** (1 / (half_life fps))`` of a decay halving every
    ``half_life`` seconds (0: no memory, factor 0)."""
    return 0.0 if half_life == 0 else 0.5 ** (1.0 / (half_life * fps))
