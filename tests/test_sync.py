"""Snapshot buffer (rates, means, carry-over, late samples, threads) and strike alignment."""

import threading
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import butter, sosfilt

from mocap_core.sync import (
    SnapshotBuffer,
    align_by_strike,
    find_strike,
    mocap_strike,
    resample_streams,
    shift_frames,
)


def test_one_sample_is_copied_several_are_averaged_none_carries_over():
    buffer = SnapshotBuffer(2, fps=10.0, start_time=0.0)
    buffer.push(0, 0.0, [1.0, 2.0, 3.0])  # frame 0 covers (-0.1, 0]
    buffer.push(0, 0.05, [2.0, 0.0, 0.0])  # frame 1 covers (0, 0.1]
    buffer.push(0, 0.1, [4.0, 2.0, 1.0])  # the end of frame 1's period belongs to frame 1
    buffer.push(1, 0.15, [7.0, 8.0, 9.0])  # frame 2
    times, frames, fresh = buffer.frames_until(0.3)
    np.testing.assert_allclose(times, [0.0, 0.1, 0.2, 0.3])
    assert frames.dtype == np.float32 and frames.shape == (4, 6)
    np.testing.assert_array_equal(frames[0, :3], [1, 2, 3])
    np.testing.assert_array_equal(frames[1, :3], [3, 1, 0.5])
    np.testing.assert_array_equal(frames[2, :3], [3, 1, 0.5])  # carried over
    np.testing.assert_array_equal(frames[3], [3, 1, 0.5, 7, 8, 9])
    assert np.all(np.isnan(frames[:2, 3:]))  # sensor 1 before its first sample
    np.testing.assert_array_equal(
        fresh, [[True, False], [True, False], [False, True], [False, False]]
    )


def test_frames_are_emitted_once_and_only_when_their_period_ended():
    buffer = SnapshotBuffer(1, fps=60.0, start_time=0.0)
    buffer.push(0, 0.001, [1.0, 0.0, 0.0])
    times, _, _ = buffer.frames_until(0.0)
    assert list(times) == [0.0]
    times, _, _ = buffer.frames_until(1 / 60 - 1e-4)
    assert len(times) == 0
    times, frames, fresh = buffer.frames_until(2 / 60)
    np.testing.assert_allclose(times, [1 / 60, 2 / 60])
    assert fresh[:, 0].tolist() == [True, False]
    assert len(buffer.frames_until(2 / 60)[0]) == 0


def test_late_samples_are_counted_and_dropped():
    buffer = SnapshotBuffer(1, fps=60.0, start_time=0.0)
    buffer.push(0, 0.01, [1.0, 1.0, 1.0])
    buffer.frames_until(0.05)
    buffer.push(0, 0.02, [9.0, 9.0, 9.0])  # its frame is already out
    buffer.push(0, -1.0, [9.0, 9.0, 9.0])  # before frame 0
    assert buffer.late_samples == 2
    _, frames, fresh = buffer.frames_until(0.1)
    assert not fresh.any()
    np.testing.assert_array_equal(frames[:, 0], 1.0)


def test_start_time_from_first_sample_rounds_up_to_the_frame_grid():
    buffer = SnapshotBuffer(1, fps=60.0)
    assert buffer.frames_until(100.0)[0].size == 0  # nothing known yet
    buffer.push(0, 10.005, [0.0, 1.0, 0.0])
    assert buffer.start_time == pytest.approx(601 / 60)
    times, frames, fresh = buffer.frames_until(10.02)
    np.testing.assert_allclose(times, [601 / 60])
    assert fresh[0, 0] and frames[0, 1] == 1.0


def test_latest_and_reset():
    buffer = SnapshotBuffer(2, fps=60.0, start_time=0.0)
    assert buffer.latest() is None
    buffer.push(1, 0.03, [0.5, 0.5, 0.5])
    buffer.frames_until(0.04)
    time, frame, fresh = buffer.latest()
    assert time == pytest.approx(2 / 60)
    assert frame.shape == (6,) and frame[3] == 0.5 and fresh.tolist() == [False, True]
    buffer.reset()
    assert buffer.latest() is None and buffer.late_samples == 0
    assert len(buffer.frames_until(0.04)[0]) == 3


def test_push_many_matches_push():
    rng = np.random.default_rng(3)
    times = np.sort(rng.uniform(0, 2, 180))
    values = rng.normal(size=(180, 3))
    one, many = SnapshotBuffer(1, start_time=0.0), SnapshotBuffer(1, start_time=0.0)
    for t, v in zip(times, values):
        one.push(0, t, v)
    many.push_many(0, times, values)
    a, b = one.frames_until(2.0), many.frames_until(2.0)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


def test_concurrent_pushes_lose_nothing():
    n_threads, n_samples = 4, 2000
    buffer = SnapshotBuffer(n_threads, fps=60.0, start_time=0.0)

    def device(sensor):
        for i in range(n_samples):
            buffer.push(sensor, i / 1000.0, [1.0, 0.0, 0.0])

    threads = [threading.Thread(target=device, args=(s,)) for s in range(n_threads)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    times, frames, fresh = buffer.frames_until(n_samples / 1000.0)
    assert len(times) == 121 and buffer.late_samples == 0
    assert fresh.all()
    np.testing.assert_array_equal(frames[:, ::3], 1.0)


def test_resample_streams_back_fills_and_snapshots():
    streams = [
        SimpleNamespace(times=np.array([0.02, 0.024, 0.07]), values=np.array([[1.0] * 3, [3.0] * 3, [5.0] * 3])),
        SimpleNamespace(times=np.array([0.0]), values=np.array([[2.0, 2.0, 2.0]])),
    ]
    frames = resample_streams(streams, np.arange(5) * 0.025)
    assert frames.shape == (5, 6) and frames.dtype == np.float32
    # frames at 0, .025, .05, .075, .1: sensor 0 first arrives in frame 1 (two samples)
    np.testing.assert_array_equal(frames[:, 0], [1.0, 2.0, 2.0, 5.0, 5.0])
    np.testing.assert_array_equal(frames[:, 3], 2.0)
    with pytest.raises(ValueError, match="uniformly"):
        resample_streams(streams, np.array([0.0, 0.1, 0.3]))


def _strike_take(contact_s, duration_s=10.0, fine_hz=1200):
    """A fist accelerating to 4 m/s and stopping within 10 ms at ``contact_s``: (t, p, a) fine."""
    t = np.arange(int(duration_s * fine_hz)) / fine_hz
    speed = np.zeros_like(t)
    swing = (t > contact_s - 0.25) & (t <= contact_s)
    speed[swing] = 4.0 * np.sin(0.5 * np.pi * (t[swing] - contact_s + 0.25) / 0.25) ** 2
    stop = (t > contact_s) & (t < contact_s + 0.01)
    speed[stop] = 4.0 * (1 - (t[stop] - contact_s) / 0.01)
    position = np.zeros((len(t), 3))
    position[:, 2] = np.cumsum(speed) / fine_hz
    acceleration = np.gradient(np.gradient(position, 1 / fine_hz, axis=0), 1 / fine_hz, axis=0)
    return t, position, acceleration


def test_strike_alignment_recovers_a_known_offset():
    fps, fine_hz, lag = 60.0, 1200, 37
    t, position, acceleration = _strike_take(contact_s=4.0, fine_hz=fine_hz)
    rng = np.random.default_rng(0)
    mocap = position[:: int(fine_hz / fps)] + rng.normal(0, 0.002, (len(t) // 20, 3))
    # the accelerometer: specific force in g, 30 Hz causal band limit, sampled 37 frames late
    force = (acceleration + [0.0, 9.81, 0.0]) / 9.81
    force = sosfilt(butter(2, 30 / (fine_hz / 2), output="sos"), force, axis=0)
    n = len(mocap)
    sample = np.clip(((np.arange(n) - lag) / fps * fine_hz).astype(int), 0, len(t) - 1)
    sensors = np.tile(np.array([0.0, 1.0, 0.0]), (n, 8)) + rng.normal(0, 0.01, (n, 24))
    sensors[:, 6:9] = force[sample] + rng.normal(0, 0.01, (n, 3))
    offset = align_by_strike(sensors.astype(np.float32), mocap, fps)
    assert abs(offset - lag) <= 1
    aligned = shift_frames(sensors, offset)
    assert abs(find_strike(aligned[:, 6:9], fps) - mocap_strike(mocap, fps)) <= 1


def test_find_strike_prefers_an_impact_over_a_single_sample_glitch():
    signal = np.ones(300)
    signal[100] = 3.0  # one-sample glitch
    signal[200:206] = [6.0, 5.0, 4.0, 3.0, 2.0, 1.5]  # an impact: sharp onset, decay
    assert abs(find_strike(signal, 60.0) - 200) <= 2


def test_shift_frames_repeats_edges():
    frames = np.arange(5.0)[:, None]
    np.testing.assert_array_equal(shift_frames(frames, 2)[:, 0], [2, 3, 4, 4, 4])
    np.testing.assert_array_equal(shift_frames(frames, -1)[:, 0], [0, 0, 1, 2, 3])
