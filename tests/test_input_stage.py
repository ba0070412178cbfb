"""The sensor input stage (issue 24): every reading goes through the model's causal low-pass before
any feature, frame by frame (Live, ``--causal``) and for a whole take (the offline solve) alike,
stored in the model file; on real CMU takes read by the project's simulation and by a wide-band
variation of it, real scikit-learn networks (small)."""

import numpy as np
import pytest

from mocap_core import (build_database, fit_package, load_model, read_bvh, save_model,
                        simulate_readings, solve_take, variation_named)
from mocap_core.methods.features import FeatureExtractor, butterworth_lowpass
from mocap_core.methods.guided import GuidedModel
from mocap_core.methods.input_stage import INPUT_LOWPASS_HZ, InputStage
from mocap_core.methods.offline import TakeReadings
from mocap_core.sensing.layout import SensorLayout
from model_data import rewrite_model_file

FPS = 60.0
TAKES = ("09_03.bvh", "09_02.bvh")  # runs, 129 and 131 frames at 120 Hz
SMALL = {"members": 1, "hidden": 8, "epochs": 1, "batch": 32, "ahead_members": 1,
         "ahead_epochs": 1}


@pytest.fixture(scope="module")
def run_readings(cmu_dir):
    """``(ideal, wide)`` ``(n, 24) float32`` g of the run 09_03: the project's simulation and
    the same take without its low-pass (seed 5)."""
    motion = read_bvh(cmu_dir / "09_03.bvh")
    layout = SensorLayout.default()
    wide, _ = variation_named("nolp120").readings(motion, layout, 5, FPS)
    return simulate_readings(motion, layout, 5, FPS), wide


@pytest.fixture(scope="module")
def database(cmu_dir):
    return build_database([cmu_dir / name for name in TAKES], progress=False, copies=1)


def _extractor(cutoff_hz):
    return FeatureExtractor(FPS, window=8 / 60, stride=1 / 30,
                            input_stage=InputStage.of(cutoff_hz, FPS))


def test_the_stage_is_a_causal_butterworth_passing_the_band_and_gravity():
    stage = InputStage(INPUT_LOWPASS_HZ, FPS)
    np.testing.assert_allclose((stage.b, stage.a), butterworth_lowpass(INPUT_LOWPASS_HZ, FPS))
    t = np.arange(1200) / FPS
    gains = {}
    for hz in (1.0, 25.0):
        x = np.sin(2 * np.pi * hz * t)[:, None] + 1.0  # gravity plus a sway
        out = stage.filter().run(x)
        gains[hz] = np.ptp(out[600:]) / np.ptp(x[600:])
        assert abs(out[600:].mean() - 1.0) < 0.01  # 1 g stays 1 g
    assert abs(gains[1.0] - 1.0) < 0.01 and gains[25.0] < 0.25
    # a reading now changes nothing before it
    x = np.ones((200, 3))
    kicked = x.copy()
    kicked[120:] += 2.0
    before, after = stage.filter().run(x), stage.filter().run(kicked)
    np.testing.assert_array_equal(before[:120], after[:120])
    assert np.all(after[125:] > before[125:])
    # no stage at or above the frames' Nyquist rate, none for None
    assert InputStage.of(None, FPS) is None and InputStage.of(30.0, FPS) is None


def test_streamed_features_through_the_stage_are_the_take_features_bit_for_bit(run_readings):
    ideal, _ = run_readings
    extractor = _extractor(INPUT_LOWPASS_HZ)
    whole = extractor.transform(ideal)
    stream = extractor.stream()
    chunks = [stream.steps(ideal[:7]), stream.steps(ideal[7:8]), stream.steps(ideal[8:])]
    np.testing.assert_array_equal(np.concatenate(chunks), whole)
    # the offline solve's readings: the same stage computed in blocks, within 1e-12 g
    cleaned, low = TakeReadings(ideal).lowpassed(extractor)
    streamed, streamed_low = extractor.filter_state().steps(ideal)
    np.testing.assert_allclose(cleaned, streamed, atol=1e-12)
    np.testing.assert_allclose(low, streamed_low, atol=1e-12)
    # and it is not a no-op: a model without the stage reads other features
    assert np.abs(_extractor(None).transform(ideal) - whole).max() > 0.01


def test_the_stage_brings_wide_band_readings_toward_the_training_band(run_readings):
    ideal, wide = run_readings
    stage = InputStage(INPUT_LOWPASS_HZ, FPS)
    raw = np.sqrt(np.mean((wide.astype(float) - ideal) ** 2))
    staged = np.sqrt(np.mean((stage.take(wide.astype(float)) - stage.take(ideal.astype(float)))
                             ** 2))
    assert staged < 0.75 * raw  # measured at 12 Hz: 0.54 g RMS of 0.79 g


def test_guided_reads_through_its_stage_live_offline_and_in_its_file(database, tmp_path):
    package = fit_package("guided", database, **SMALL)
    model = package.model
    assert model.input_lowpass_hz == INPUT_LOWPASS_HZ
    parts = [model.parts_.body_] + model.parts_.limbs_
    stages = [model.extractor().input_stage, model.lookahead_extractor().input_stage,
              *[part.extractor().input_stage for part in parts]]
    assert all(stage.key == (INPUT_LOWPASS_HZ, FPS) for stage in stages)
    frames = database.c[database.take_slice(0)]
    synthesizer = model.synthesizer()
    live = np.array([synthesizer.step(frame) for frame in frames])
    np.testing.assert_array_equal(solve_take(package, frames, causal=True).poses, live)
    save_model(tmp_path / "guided.npz", package)
    loaded = load_model(tmp_path / "guided.npz").model
    assert loaded.input_lowpass_hz == INPUT_LOWPASS_HZ
    np.testing.assert_array_equal(loaded.synthesizer().run(frames), live)


def test_a_file_written_before_the_stage_loads_without_one(database, tmp_path):
    package = fit_package("guided", database, **SMALL, input_lowpass_hz=None)
    save_model(tmp_path / "none.npz", package)

    def without_the_stage(meta):
        del meta["params"]["input_lowpass_hz"]

    old = rewrite_model_file(tmp_path / "none.npz", tmp_path / "old.npz",
                             meta_change=without_the_stage)
    loaded = load_model(old).model
    assert loaded.input_lowpass_hz is None and loaded.extractor().input_stage is None
    assert loaded.parts_.body_.input_lowpass_hz is None
    frames = database.c[database.take_slice(1)]
    np.testing.assert_array_equal(loaded.synthesizer().run(frames),
                                  package.model.synthesizer().run(frames))


def test_the_stage_is_a_parameter_checked_like_the_others():
    with pytest.raises(ValueError, match="input_lowpass_hz"):
        GuidedModel(input_lowpass_hz=0.0).check_params()
    GuidedModel(input_lowpass_hz=None).check_params()
