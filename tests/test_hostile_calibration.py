"""Hostile calibration recordings: a recording longer than ``calibrate`` reads (one line, at
once), a gap in the times (one line naming it), the routine performed again and again (solved in
time linear in its length: ``scripts/bench_calibrate.py`` prints the figures), broken
recordings."""

import numpy as np
import pytest

from hostile import assert_succeeded, kept, mocap, refused
from mocap_core.calibration import solver
from mocap_core.calibration.routine import routine_motion
from mocap_core.modelfile import load_model
from mocap_core.sensing.ideal import simulate_readings
from mocap_core.sensorfile import write_sensor_csv

FPS = 60.0


@pytest.fixture(scope="module")
def routine(small_files):
    """``(package, frames)``: the mean model of the small files and the routine's simulated
    readings on its skeleton and layout at 60 Hz (17.4 s)."""
    package = load_model(small_files["mean"])
    motion = routine_motion(package.skeleton, fps=FPS)
    return package, simulate_readings(motion, package.layout, seed=3, fps=FPS)


def _write(path, package, frames, times=None):
    times = np.arange(len(frames)) / FPS if times is None else times
    write_sensor_csv(path, times, frames, package.layout.names)
    return path


def test_a_recording_longer_than_ten_minutes_is_one_line(tmp_path, small_files, routine):
    package, frames = routine
    long = _write(tmp_path / "long.csv", package, np.tile(frames, (36, 1)))  # 627 s
    out = tmp_path / "mounts.json"
    refused("calibrate", small_files["mean"], long, "-o", out,
            fragments=("long.csv: 627 s is longer than the 600 s a calibration recording may "
                       "last", "record the routine (17 s) alone"))
    assert not out.exists()


@pytest.mark.parametrize("gap", [1e9, 30.0, 1.5])
def test_a_gap_in_the_times_is_one_line_naming_it(tmp_path, small_files, routine, gap):
    package, frames = routine
    times = np.arange(len(frames)) / FPS
    times[600:] += gap
    recording = _write(tmp_path / "gap.csv", package, frames, times)
    with kept(recording):
        refused("calibrate", small_files["mean"], recording, "-o", tmp_path / "m.json",
                fragments=("gap.csv: a gap of", "s in the times (from 9.98333 s",
                           "frames are missing"))


def test_a_short_gap_is_no_gap(tmp_path, small_files, routine):
    """Half a second of lost frames in a pose's hold changes nothing that matters."""
    package, frames = routine
    times = np.arange(len(frames)) / FPS
    keep = np.ones(len(frames), dtype=bool)
    keep[300:330] = False
    recording = _write(tmp_path / "lossy.csv", package, frames[keep], times[keep])
    assert_succeeded(mocap("calibrate", small_files["mean"], recording, "-o",
                           tmp_path / "m.json"))


def test_the_routine_performed_again_and_again_is_matched_in_one_pass(routine):
    """20 performances (348 s, 80 still phases): the exhaustive search would try 1.6 million
    choices; the pass finds the poses of one performance."""
    package, frames = routine
    once = solver.calibrate(frames, FPS, package.layout, package.skeleton)
    many = solver.calibrate(np.tile(frames, (20, 1)), FPS, package.layout, package.skeleton)
    duration = len(frames) / FPS
    for (name, start, stop), (name_once, start_once, stop_once) in zip(many.phases,
                                                                       once.phases):
        assert name == name_once
        offset = round((start - start_once) / duration)
        assert 0 <= offset < 20
        assert abs(start - start_once - offset * duration) < 0.5
        assert abs(stop - stop_once - offset * duration) < 0.5
    for fit, fit_once in zip(many.fits, once.fits):
        assert abs(fit.residual_deg - fit_once.residual_deg) < 0.1
        angle = 2 * np.degrees(np.arccos(min(1.0, abs(np.dot(fit.rotation, fit_once.rotation)))))
        assert angle < 0.5


def test_the_one_pass_finds_what_the_exhaustive_search_finds(routine):
    """Three performances through other strappings and seeds, stillness between them: 12
    still phases, where both can run (495 choices)."""
    import itertools

    from mocap_core.calibration.routine import calibration_poses, pose_gravity, pose_times
    from mocap_core.calibration.still_phases import find_still_phases, merge_phases

    package, _ = routine
    motion = routine_motion(package.skeleton, fps=FPS)
    parts = []
    for k in range(3):
        layout = package.layout.perturbed(seed=10 + k, offset_m=0.02, angle_deg=10.0 * k)
        parts.append(simulate_readings(motion, layout, seed=20 + k, fps=FPS))
        parts.append(np.repeat(parts[-1][-1:], int(2 * FPS), axis=0))
    phases = merge_phases(find_still_phases(np.concatenate(parts), FPS))
    gravity = pose_gravity(package.skeleton, package.layout)
    poses = range(len(calibration_poses()))

    def cost(subset):
        return solver._assignment_cost([phases[i] for i in subset], gravity, poses,
                                       pose_times(), FPS)

    exhaustive = min(itertools.combinations(range(len(phases)), len(poses)), key=cost)
    chained = min(solver._chained_choices(phases, gravity, pose_times(), FPS), key=cost)
    assert len(phases) > 8 and chained == exhaustive


@pytest.mark.parametrize("fps", [float("nan"), 0.0, -60.0, float("inf"), 1e6])
def test_calibrate_refuses_a_frame_rate_that_is_none(routine, fps):
    package, frames = routine
    with pytest.raises(solver.CalibrationError, match="frame rate"):
        solver.calibrate(frames, fps, package.layout, package.skeleton)


@pytest.mark.parametrize("content, fragment", [
    ("", "empty file"), ("time,a_x,a_y,a_z\n", "sensor 'left_forearm' of the layout is missing"),
])
def test_broken_recordings(tmp_path, small_files, content, fragment):
    recording = tmp_path / "cal.csv"
    recording.write_text(content)
    refused("calibrate", small_files["mean"], recording, "-o", tmp_path / "m.json",
            fragments=("cal.csv", fragment))


def test_a_recording_of_one_frame_is_one_line(tmp_path, small_files, routine):
    package, frames = routine
    recording = _write(tmp_path / "one.csv", package, frames[:1])
    refused("calibrate", small_files["mean"], recording, "-o", tmp_path / "m.json",
            fragments=("one.csv: needs at least 2 frames",))
