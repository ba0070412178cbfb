"""The still phases of a recording: runs of frames in which every sensor is still (its moving
standard deviation under :data:`STILL_G` for at least :data:`MIN_STILL_S`), neighbours that are
the same pose merged."""

from dataclasses import dataclass

import numpy as np

#: A frame is still when every sensor's moving standard deviation (norm over its axes) is below
#: this, g: device noise is about 0.02 g, a limb held out by a person trembles by about as much.
STILL_G = 0.06
#: The moving window of that standard deviation, s.
WINDOW_S = 0.5
#: A still phase shorter than this (s) is not a pose.
MIN_STILL_S = 1.0
#: A sensor reading less than this (g) reads nothing: never still (a still accelerometer reads
#: 1 g), and a sensor that reads less most of the time is not connected or not sending.
NO_READING_G = 0.2
#: Neighbouring still phases whose readings agree within this (deg, every sensor) are one pose.
MERGE_DEG = 10.0


@dataclass(frozen=True)
class StillPhase:
    """Frames ``start .. stop - 1`` of a recording in which every sensor is still, and their mean
    ``readings (S, 3)`` g."""

    start: int
    stop: int
    readings: np.ndarray

    @property
    def directions(self):
        """``(S, 3)`` unit vectors: the direction of each sensor's mean reading."""
        return self.readings / np.linalg.norm(self.readings, axis=1, keepdims=True)

    @property
    def magnitudes(self):
        """``(S,)`` g: the length of each sensor's mean reading (1 g for a good accelerometer)."""
        return np.linalg.norm(self.readings, axis=1)


def moving_spread(frames, window):
    """``(n, S)`` g: per frame and sensor, the norm over its axes of the standard deviation of
    the readings ``frames (n, 3S)`` in the centred window of ``window`` frames (cut at the
    ends)."""
    values = np.asarray(frames, dtype=np.float64)
    n = len(values)
    sums = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values, axis=0)])
    squares = np.concatenate([np.zeros((1, values.shape[1])), np.cumsum(values ** 2, axis=0)])
    half = window // 2
    low = np.clip(np.arange(n) - half, 0, n)
    high = np.clip(np.arange(n) + window - half, 0, n)
    count = (high - low)[:, None]
    mean = (sums[high] - sums[low]) / count
    variance = np.maximum((squares[high] - squares[low]) / count - mean ** 2, 0.0)
    return np.sqrt(variance.reshape(n, -1, 3).sum(axis=2))


def find_still_phases(frames, fps, still_g=STILL_G, min_still_s=MIN_STILL_S, window_s=WINDOW_S):
    """The still phases of ``frames (n, 3S)`` g at ``fps`` -> ``list[StillPhase]`` in time order:
    runs of at least ``min_still_s`` s of frames where every sensor's :func:`moving_spread` over
    ``window_s`` s is below ``still_g`` and every sensor reads at least :data:`NO_READING_G`."""
    window = max(2, int(round(window_s * fps)))
    reading = (sensor_magnitudes(frames) >= NO_READING_G).all(axis=1)
    still = (moving_spread(frames, window) < still_g).all(axis=1) & reading
    edges = np.flatnonzero(np.diff(np.concatenate([[0], still.astype(np.int8), [0]])))
    phases = []
    for start, stop in zip(edges[::2], edges[1::2]):
        if stop - start >= min_still_s * fps:
            readings = np.asarray(frames[start:stop], dtype=np.float64).mean(axis=0)
            phases.append(StillPhase(int(start), int(stop), readings.reshape(-1, 3)))
    return phases


def sensor_magnitudes(frames):
    """``(n, S)`` g: the length of each sensor's reading in ``frames (n, 3S)``."""
    values = np.asarray(frames, dtype=np.float64)
    return np.linalg.norm(values.reshape(len(values), -1, 3), axis=2)


def angles_deg(a, b):
    """Angles in degrees between unit vectors ``a (..., 3)`` and ``b (..., 3)``."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def merge_phases(phases, merge_deg=MERGE_DEG):
    """Neighbouring still phases whose every sensor reads within ``merge_deg`` are one pose (a
    hold broken by a fidget): merged, readings averaged by length -> ``list[StillPhase]``."""
    merged = []
    for phase in phases:
        last = merged[-1] if merged else None
        if last is not None and angles_deg(last.directions, phase.directions).max() < merge_deg:
            weights = np.array([last.stop - last.start, phase.stop - phase.start], dtype=float)
            readings = (weights[0] * last.readings + weights[1] * phase.readings) / weights.sum()
            merged[-1] = StillPhase(last.start, phase.stop, readings)
        else:
            merged.append(phase)
    return merged
