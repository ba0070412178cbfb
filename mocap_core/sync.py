"""Snapshot synchronization of sensor streams to fixed-rate frames, and fist-strike alignment.

The sensors of the method arrive at a variable rate (about 100 Hz per device) with packet loss.
A :class:`SnapshotBuffer` turns them into frames at a fixed rate (60 Hz): frame ``k`` has the
time ``t_k = start + k / fps`` and covers the causal period ``(t_k - 1/fps, t_k]``. Per sensor
the frame holds the sample if exactly one arrived in the period, the mean if several did, and the
previous frame's value if none did (then the sensor is not *fresh* in that frame). The same class
serves live capture (device threads push, the main thread pulls) and offline resampling
(:func:`resample_streams`), so simulated and recorded data go through identical code.

A fist strike (a punch into a hard surface) makes a spike in the hand's accelerometer and a sudden
deceleration of the fist in the optical capture; :func:`align_by_strike` finds the frame offset
between the two so a sensor recording can be paired with the mocap take.
"""

import math
import threading

import numpy as np

#: Tolerance, in frames, for a sample time that lands on a frame time up to rounding.
_FRAME_EPS = 1e-6

#: Standard gravity, m/s^2: converts mocap accelerations to g.
_G = 9.81


class SnapshotBuffer:
    """Thread-safe snapshot resampler of ``n_sensors`` 3-axis streams to frames at ``fps``.

    ``start_time`` (s) is the time of frame 0. ``None`` takes it from the first pushed sample:
    that sample's time rounded up to the next multiple of ``1/fps`` (so frames of different
    buffers fed from the same clock share one grid, and frame 0 contains the first sample).

    :meth:`push` is O(1) (amortized) and may be called from several threads while another thread
    calls :meth:`frames_until`. A sample whose frame was already emitted is *late*: it is counted
    in :attr:`late_samples` and dropped. Samples before frame 0's period are late as well. A live
    reader should therefore pull ``frames_until(now - latency)`` with a latency covering the
    device-to-push delay.
    """

    def __init__(self, n_sensors, fps=60.0, start_time=None):
        if int(n_sensors) < 1:
            raise ValueError(f"n_sensors must be at least 1, got {n_sensors}")
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.n_sensors = int(n_sensors)
        self.fps = float(fps)
        self._initial_start = None if start_time is None else float(start_time)
        self._lock = threading.Lock()
        self.reset()

    def reset(self):
        """Forget every sample and emitted frame; the start time goes back to the constructor's."""
        with self._lock:
            self.start_time = self._initial_start
            self.late_samples = 0
            self._next_index = 0  # index of the next frame to emit
            self._sums = np.zeros((64, self.n_sensors, 3))  # pending frames next_index + i
            self._counts = np.zeros((64, self.n_sensors), dtype=np.int64)
            self._last = np.full((self.n_sensors, 3), np.nan)
            self._latest = None

    def frame_time(self, index):
        """Time in s of frame ``index`` (requires a known start time)."""
        return self.start_time + index / self.fps

    def push(self, sensor, t, value):
        """Add one sample: ``sensor`` index, time ``t`` in s, ``value`` (3,) in g."""
        if not 0 <= sensor < self.n_sensors:
            raise IndexError(f"sensor {sensor} out of range 0..{self.n_sensors - 1}")
        with self._lock:
            if self.start_time is None:
                self.start_time = math.ceil(t * self.fps - _FRAME_EPS) / self.fps
            offset = math.ceil((t - self.start_time) * self.fps - _FRAME_EPS) - self._next_index
            if offset < 0:
                self.late_samples += 1
                return
            self._reserve(offset + 1)
            self._sums[offset, sensor] += value
            self._counts[offset, sensor] += 1

    def push_many(self, sensor, times, values):
        """Add many samples of one sensor at once: ``times`` (m,) s, ``values`` (m, 3) g.

        Same result as calling :meth:`push` for each sample in time order (the frame contents do
        not depend on the order in which samples of not yet emitted frames arrive).
        """
        if not 0 <= sensor < self.n_sensors:
            raise IndexError(f"sensor {sensor} out of range 0..{self.n_sensors - 1}")
        times = np.asarray(times, dtype=np.float64)
        values = np.asarray(values, dtype=np.float64).reshape(-1, 3)
        if len(times) != len(values):
            raise ValueError(f"{len(times)} times but {len(values)} values")
        if len(times) == 0:
            return
        with self._lock:
            if self.start_time is None:
                self.start_time = math.ceil(times.min() * self.fps - _FRAME_EPS) / self.fps
            offsets = np.ceil((times - self.start_time) * self.fps - _FRAME_EPS).astype(np.int64)
            offsets -= self._next_index
            on_time = offsets >= 0
            self.late_samples += int(np.count_nonzero(~on_time))
            offsets, values = offsets[on_time], values[on_time]
            if len(offsets) == 0:
                return
            self._reserve(int(offsets.max()) + 1)
            np.add.at(self._sums[:, sensor], offsets, values)
            np.add.at(self._counts[:, sensor], offsets, 1)

    def _reserve(self, n_frames):
        """Grow the pending-frame storage to hold at least ``n_frames`` frames (lock held)."""
        capacity = len(self._counts)
        if n_frames <= capacity:
            return
        capacity = max(2 * capacity, n_frames)
        sums = np.zeros((capacity, self.n_sensors, 3))
        counts = np.zeros((capacity, self.n_sensors), dtype=np.int64)
        sums[: len(self._sums)] = self._sums
        counts[: len(self._counts)] = self._counts
        self._sums, self._counts = sums, counts

    def frames_until(self, t):
        """Emit every frame whose period ended by ``t`` (s) and that was not emitted before.

        Returns ``(times (k,) float64 s, frames (k, 3S) float32 g, fresh (k, S) bool)``; ``k`` is
        0 when no frame is due (or no sample and no start time are known yet). Channels are in
        sensor order, x, y, z per sensor. NaN for a sensor that has not sent a sample yet.
        """
        with self._lock:
            if self.start_time is None:
                return _empty_frames(self.n_sensors)
            last_due = math.floor((t - self.start_time) * self.fps + _FRAME_EPS)
            n = last_due - self._next_index + 1
            if n <= 0:
                return _empty_frames(self.n_sensors)
            sums, counts = self._take(n)
            indices = self._next_index + np.arange(n)
            self._next_index += n
            values = self._snapshot(sums, counts)
            times = self.start_time + indices / self.fps
            frames = values.reshape(n, 3 * self.n_sensors).astype(np.float32)
            fresh = counts > 0
            self._latest = (float(times[-1]), frames[-1].copy(), fresh[-1].copy())
            return times, frames, fresh

    def _take(self, n):
        """Remove and return the sums (n, S, 3) and counts (n, S) of the next ``n`` frames."""
        capacity = len(self._counts)
        sums = np.zeros((n, self.n_sensors, 3))
        counts = np.zeros((n, self.n_sensors), dtype=np.int64)
        kept = min(n, capacity)
        sums[:kept] = self._sums[:kept]
        counts[:kept] = self._counts[:kept]
        self._sums = np.roll(self._sums, -kept, axis=0)
        self._counts = np.roll(self._counts, -kept, axis=0)
        self._sums[capacity - kept :] = 0.0
        self._counts[capacity - kept :] = 0
        return sums, counts

    def _snapshot(self, sums, counts):
        """Frame values (n, S, 3) g: means where samples arrived, else the previous value."""
        n = len(counts)
        fresh = counts > 0
        means = sums / np.maximum(counts, 1)[:, :, None]
        rows = np.where(fresh, np.arange(n)[:, None], -1)
        source = np.maximum.accumulate(rows, axis=0)  # last fresh frame at or before each frame
        carried = np.concatenate([self._last[None], means], axis=0)
        values = carried[source + 1, np.arange(self.n_sensors)[None, :]]
        self._last = values[-1].copy()
        return values

    def latest(self):
        """The last emitted frame as ``(time s, frame (3S,) float32 g, fresh (S,) bool)``, or None."""
        with self._lock:
            if self._latest is None:
                return None
            time, frame, fresh = self._latest
            return time, frame.copy(), fresh.copy()


def _empty_frames(n_sensors):
    """The empty result of :meth:`SnapshotBuffer.frames_until`."""
    return (
        np.zeros(0),
        np.zeros((0, 3 * n_sensors), dtype=np.float32),
        np.zeros((0, n_sensors), dtype=bool),
    )


def resample_streams(streams, times):
    """Snapshot-resample sensor streams at uniformly spaced frame ``times`` (n,) s.

    ``streams``: one object per sensor with ``times (m,)`` s (increasing) and ``values (m, 3)`` g
    (e.g. :class:`~.sensing.physics.SensorStream`). Uses a :class:`SnapshotBuffer` with ``fps = 1 / step``
    and ``start_time = times[0]``: frame ``k`` holds what arrived in ``(t_k - step, t_k]``.
    A sensor's leading frames before its first sample are back-filled with that first sample.
    Returns ``(n, 3S) float32`` g.
    """
    times = np.asarray(times, dtype=np.float64)
    if times.ndim != 1 or len(times) == 0:
        raise ValueError("times must be a non-empty 1-D array")
    fps = _uniform_rate(times)
    buffer = SnapshotBuffer(len(streams), fps=fps, start_time=float(times[0]))
    for sensor, stream in enumerate(streams):
        if len(stream.times) == 0:
            raise ValueError(f"stream {sensor} has no samples")
        buffer.push_many(sensor, stream.times, stream.values)
    _, frames, _ = buffer.frames_until(float(times[-1]))
    frames = frames[: len(times)]
    for sensor, stream in enumerate(streams):
        block = frames[:, 3 * sensor : 3 * sensor + 3]
        block[np.isnan(block[:, 0])] = np.asarray(stream.values[0], dtype=np.float32)
    return frames


def _uniform_rate(times):
    """Frame rate in Hz of uniformly spaced ``times`` (a single time gives 60 Hz)."""
    if len(times) == 1:
        return 60.0
    steps = np.diff(times)
    step = (times[-1] - times[0]) / (len(times) - 1)
    if step <= 0 or np.max(np.abs(steps - step)) > 1e-6 * step + 1e-9:
        raise ValueError("frame times must be increasing and uniformly spaced")
    return 1.0 / step


def lowpass_zero_phase(signal, fps, cutoff_hz):
    """Zero-phase low-pass of ``signal (n, ...)`` sampled at ``fps`` Hz, along axis 0.

    2nd-order Butterworth at ``cutoff_hz`` run forward and backward (scipy ``sosfiltfilt``, odd
    padding of up to 9 samples). A cutoff of None or at/above Nyquist, or fewer than 2 samples,
    returns the signal unchanged (as float64).
    """
    from scipy.signal import butter, sosfiltfilt

    signal = np.asarray(signal, dtype=np.float64)
    nyquist = 0.5 * fps
    if cutoff_hz is None or cutoff_hz >= nyquist or len(signal) < 2:
        return signal
    sos = butter(2, cutoff_hz / nyquist, output="sos")
    return sosfiltfilt(sos, signal, axis=0, padlen=min(9, len(signal) - 1))


def _jerk_magnitude(acceleration, fps):
    """Norm of the time derivative of ``acceleration`` (n,) or (n, D): (n,) per s."""
    acceleration = np.asarray(acceleration, dtype=np.float64)
    if acceleration.ndim == 1:
        acceleration = acceleration[:, None]
    return np.linalg.norm(np.gradient(acceleration, 1.0 / fps, axis=0), axis=1)


def _check_signal(signal):
    """Reject a signal that is too short or not finite for strike detection."""
    signal = np.asarray(signal, dtype=np.float64)
    if len(signal) < 3:
        raise ValueError(f"need at least 3 frames to find a strike, got {len(signal)}")
    if not np.all(np.isfinite(signal)):
        raise ValueError("the signal has non-finite values: clean it before finding the strike")
    return signal


def find_strike(signal, fps, lowpass_hz=10.0):
    """Frame index of the strike spike in an acceleration ``signal`` (n,) or (n, D) at ``fps``.

    The strike is the largest peak of the jerk (rate of change of the acceleration vector, or of
    the magnitude for a 1-D signal) after a zero-phase low-pass at ``lowpass_hz``, which makes a
    single-sample glitch much weaker than the sustained change of a real impact.
    """
    smooth = lowpass_zero_phase(_check_signal(signal), fps, lowpass_hz)
    return int(np.argmax(_jerk_magnitude(smooth, fps)))


def _sensor_strike(sensor_frames, fps, lowpass_hz):
    """Strike frame of sensor frames (n, 3S) g: the largest jerk peak over all sensors."""
    frames = _check_signal(sensor_frames)
    if frames.ndim != 2 or frames.shape[1] % 3:
        raise ValueError(f"sensor frames must be (n, 3S), got shape {frames.shape}")
    smooth = lowpass_zero_phase(frames, fps, lowpass_hz)
    per_sensor = [_jerk_magnitude(smooth[:, i : i + 3], fps) for i in range(0, frames.shape[1], 3)]
    return int(np.argmax(np.max(per_sensor, axis=0)))


def mocap_strike(positions, fps, lowpass_hz=10.0):
    """Contact frame of a strike in a mocap trajectory ``positions`` (m, 3) m at ``fps``.

    The positions are low-passed (zero phase, ``lowpass_hz``) and differentiated twice into an
    acceleration in g; the contact is its largest jerk peak. Filtering and differencing are linear
    and commute, so this is the detector :func:`find_strike` applies to the sensor stream, and
    both find the same instant of the same impact.
    """
    positions = _check_signal(positions)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"mocap positions must be (m, 3), got shape {positions.shape}")
    smooth = lowpass_zero_phase(positions, fps, lowpass_hz)
    acceleration = np.gradient(np.gradient(smooth, 1.0 / fps, axis=0), 1.0 / fps, axis=0) / _G
    return int(np.argmax(_jerk_magnitude(acceleration, fps)))


def align_by_strike(sensor_frames, mocap_positions, fps, lowpass_hz=10.0):
    """Frame offset between a sensor stream and a mocap take, from one fist strike.

    ``sensor_frames`` (n, 3S) g at ``fps``; ``mocap_positions`` (m, 3) m of the striking fist (or
    hand) joint at the same ``fps``. The sensor spike is the largest jerk peak over all sensors,
    the mocap contact the largest jerk peak of the fist's acceleration (both low-passed at
    ``lowpass_hz``, zero phase). Returns ``offset`` (int frames) = sensor strike frame - mocap
    contact frame: positive when the sensor stream lags. ``shift_frames(sensor_frames, offset)``
    then lines the sensor frames up with the mocap frames.
    """
    sensor_frame = _sensor_strike(sensor_frames, fps, lowpass_hz)
    return sensor_frame - mocap_strike(mocap_positions, fps, lowpass_hz)


def shift_frames(frames, offset):
    """Shift ``frames`` (n, ...) by ``offset`` frames: ``out[i] = frames[i + offset]``.

    Keeps the length n; frames shifted in from outside the recording repeat the edge frame.
    With the ``offset`` of :func:`align_by_strike`, ``out`` is aligned with the mocap frames.
    """
    frames = np.asarray(frames)
    if len(frames) == 0:
        return frames.copy()
    source = np.clip(np.arange(len(frames)) + int(offset), 0, len(frames) - 1)
    return frames[source]
