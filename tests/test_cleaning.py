"""Outlier detection and local least-squares replacement on synthetic sensor channels."""

import numpy as np
import pytest

from mocap_core.cleaning import CleaningResult, clean_outliers

FPS = 60.0


def _smooth_channels(n=3000, seed=1):
    """Six smooth channels (0.3..4 Hz, up to 1.5 g) and their noisy, quantized readings."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FPS
    freqs = np.array([0.3, 0.7, 1.2, 2.0, 3.0, 4.0])
    truth = np.sin(2 * np.pi * freqs * t[:, None]) * [1.0, 1.5, 1.0, 0.8, 1.0, 0.5] + 0.2
    noisy = np.round((truth + rng.normal(0, 0.01, truth.shape)) * 105) / 105
    return truth, noisy


def test_smooth_noisy_signals_are_untouched():
    _, noisy = _smooth_channels()
    result = clean_outliers(noisy.astype(np.float32), 3.0)
    assert isinstance(result, CleaningResult)
    assert result.count == 0 and not result.mask.any()
    assert result.frames.dtype == np.float32
    np.testing.assert_array_equal(result.frames, noisy.astype(np.float32))


def test_injected_spikes_are_detected_and_replaced_close_to_truth():
    truth, noisy = _smooth_channels()
    rng = np.random.default_rng(7)
    frames = noisy.copy()
    rows = rng.choice(len(frames), 40, replace=False)
    cols = rng.integers(0, frames.shape[1], 40)
    frames[rows, cols] += rng.choice([-1.0, 1.0], 40) * rng.uniform(0.5, 2.5, 40)
    result = clean_outliers(frames, 3.0)
    expected = np.zeros(frames.shape, dtype=bool)
    expected[rows, cols] = True
    np.testing.assert_array_equal(result.mask, expected)
    assert result.count == 40
    assert np.max(np.abs(result.frames[rows, cols] - truth[rows, cols])) < 0.05
    untouched = ~expected
    np.testing.assert_array_equal(result.frames[untouched], frames[untouched].astype(np.float32))


def test_out_of_range_and_non_finite_readings_are_replaced():
    truth, noisy = _smooth_channels(n=600)
    frames = noisy.copy()
    frames[100, 0] = np.nan
    frames[200:203, 1] = 7.0  # beyond the +-2 g of channel 1
    frames[300, 2] = -np.inf
    range_g = np.array([3.0, 2.0, 3.0, 3.0, 3.0, 3.0])
    result = clean_outliers(frames, range_g)
    assert result.mask[100, 0] and result.mask[200:203, 1].all() and result.mask[300, 2]
    assert result.count == 5
    assert np.all(np.isfinite(result.frames))
    for row, col in [(100, 0), (200, 1), (201, 1), (202, 1), (300, 2)]:
        assert abs(result.frames[row, col] - truth[row, col]) < 0.05


def test_a_reading_at_the_range_limit_is_valid():
    t = np.arange(600) / FPS
    frames = np.clip(3.0 * np.sin(2 * np.pi * t), -2.0, 2.0)[:, None]  # saturates at +-2 g
    assert clean_outliers(frames, 2.0).count == 0


def test_a_long_invalid_gap_is_interpolated():
    frames = np.linspace(0.0, 1.0, 200)[:, None].repeat(2, axis=1)
    frames[80:120, 0] = np.nan
    result = clean_outliers(frames, 3.0)
    assert result.count == 40
    np.testing.assert_allclose(result.frames[80:120, 0], frames[80:120, 1], atol=1e-6)


def test_a_channel_without_any_valid_reading_is_an_error():
    frames = np.zeros((50, 2))
    frames[:, 1] = np.nan
    with pytest.raises(ValueError, match="channel 1"):
        clean_outliers(frames, 3.0)
