"""Outlier detection and replacement in sensor frames by local least squares.

Per channel, every reading gets a local least-squares estimate: a quadratic in time fitted to
the other valid readings within ``window // 2`` frames on either side (the reading itself and
known outliers excluded; for detection only, a line or a mean where the neighbours are too few
or all on one side). A reading is an outlier when it is not finite, lies beyond its device's range, or when
its residual against that estimate exceeds ``threshold`` times the robust spread of residuals
around it (1.4826 x their median absolute value over ``4 * window`` frames, at least
``min_scale_g``). Detection is iterative: each pass flags only the worst reading of a
neighbourhood, so a spike does not drag its neighbours' estimates into false alarms, then refits
without it. Runs of more than ``max_run`` flagged frames are real features (a sharp peak the
quadratic cannot follow), not glitches: their valid readings are kept. Outliers are replaced by their final local quadratic estimate, or by linear
interpolation between the nearest valid readings where the window does not hold valid readings
on both sides (long gaps; the edge value is held at the start and end of the recording).
"""

from dataclasses import dataclass

import numpy as np

#: Passes of detect-and-refit before giving up on new outliers.
_MAX_PASSES = 20


@dataclass(frozen=True)
class CleaningResult:
    """``frames (n, C) float32`` g cleaned, ``mask (n, C) bool`` True where a reading was
    replaced, ``count``: number of replaced readings."""

    frames: np.ndarray
    mask: np.ndarray
    count: int


def clean_outliers(frames, range_g, threshold=8.0, window=9, min_scale_g=0.03, max_run=2):
    """Detect and replace outliers in ``frames (n, C)`` g; ``range_g`` (C,) or scalar, g.

    ``threshold``: robust z-score above which a reading is an outlier; ``window``: span in frames
    of the local fit (odd, at least 5); ``min_scale_g``: floor of the robust spread in g (the
    quantized readings of a still sensor have zero spread); ``max_run``: longest run of
    consecutive frames that can be an outlier burst. A longer run of flagged readings is a real
    feature the local fit cannot follow (a sharp peak of a fast movement), so its finite,
    in-range readings are kept. Returns a :class:`CleaningResult`;
    ValueError when a channel has no valid reading at all.
    """
    from scipy.ndimage import maximum_filter1d, median_filter

    frames = np.array(frames, dtype=np.float64)
    if frames.ndim != 2:
        raise ValueError(f"frames must be (n, C), got shape {frames.shape}")
    half = int(window) // 2
    if half < 2:
        raise ValueError(f"window must be at least 5 frames, got {window}")
    limit = np.broadcast_to(np.asarray(range_g, dtype=np.float64), frames.shape[1:])
    with np.errstate(invalid="ignore"):
        invalid = ~np.isfinite(frames) | (np.abs(frames) > limit * (1 + 1e-6))
    mask = invalid.copy()
    for _ in range(_MAX_PASSES):
        estimate, known, _ = _local_estimates(frames, ~mask, half)
        residual = np.where(mask | ~known, 0.0, np.abs(frames - estimate))
        spread = 1.4826 * median_filter(residual, size=(8 * half + 1, 1), mode="nearest")
        score = residual / np.maximum(spread, min_scale_g)
        worst = score >= maximum_filter1d(score, 2 * half + 1, axis=0, mode="nearest")
        new = (score > threshold) & worst
        if not new.any():
            break
        mask |= new
    mask = invalid | (mask & ~_long_runs(mask, max_run))
    estimate, _, two_sided = _local_estimates(frames, ~mask, half)
    fallback = _interpolate_gaps(frames, mask)
    cleaned = np.where(mask, np.where(two_sided, estimate, fallback), frames)
    cleaned = np.clip(cleaned, -limit, limit)
    return CleaningResult(cleaned.astype(np.float32), mask, int(mask.sum()))


def _long_runs(mask, max_run):
    """``(n, C) bool``: True on runs of more than ``max_run`` consecutive True frames of ``mask``."""
    long = np.zeros_like(mask)
    for channel in np.flatnonzero(mask.any(axis=0)):
        edges = np.diff(np.concatenate([[0], mask[:, channel].astype(np.int8), [0]]))
        for start, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if stop - start > max_run:
                long[start:stop, channel] = True
    return long


def _local_estimates(frames, good, half):
    """Leave-one-out local least-squares estimates of every reading of ``frames (n, C)``.

    Fits use the ``good (n, C)`` readings at offsets ``-half..half`` (offset 0 excluded): a
    quadratic when good neighbours lie on both sides and determine it, else a line, else their
    mean. Returns ``(estimate (n, C), known (n, C) bool, two_sided (n, C) bool)``: ``known`` is
    False where no good neighbour exists, ``two_sided`` True where the quadratic was used.
    """
    from scipy.ndimage import correlate1d

    offsets = np.arange(-half, half + 1, dtype=np.float64)
    weights = np.where(offsets == 0, 0.0, 1.0)
    m = good.astype(np.float64)
    xm = np.where(good, frames, 0.0)

    def moment(values, power):
        return correlate1d(values, weights * offsets**power, axis=0, mode="constant")

    s0, s1, s2, s3, s4 = (moment(m, p) for p in range(5))
    t0, t1, t2 = (moment(xm, p) for p in range(3))
    left = correlate1d(m, (offsets < 0).astype(np.float64), axis=0, mode="constant")
    right = correlate1d(m, (offsets > 0).astype(np.float64), axis=0, mode="constant")
    # Cramer's rule for the intercept; Gram determinants of distinct integer offsets are >= 1
    det2 = s0 * (s2 * s4 - s3 * s3) - s1 * (s1 * s4 - s3 * s2) + s2 * (s1 * s3 - s2 * s2)
    num2 = t0 * (s2 * s4 - s3 * s3) - s1 * (t1 * s4 - s3 * t2) + s2 * (t1 * s3 - s2 * t2)
    det1 = s0 * s2 - s1 * s1
    num1 = t0 * s2 - s1 * t1
    with np.errstate(invalid="ignore", divide="ignore"):
        quadratic = num2 / det2
        line = num1 / det1
        mean = t0 / s0
    use_quadratic = (det2 > 0.5) & (left > 0) & (right > 0)
    estimate = np.where(use_quadratic, quadratic, np.where(det1 > 0.5, line, mean))
    return estimate, s0 > 0.5, use_quadratic


def _interpolate_gaps(frames, invalid):
    """``frames (n, C)`` with the ``invalid`` readings linearly interpolated over time."""
    filled = frames.copy()
    frame_index = np.arange(len(frames))
    for channel in np.flatnonzero(invalid.any(axis=0)):
        good = ~invalid[:, channel]
        if not good.any():
            raise ValueError(f"channel {channel} has no valid reading")
        filled[:, channel] = np.interp(frame_index, frame_index[good], frames[good, channel])
    return filled
