"""The guided calibration run without Blender: it waits until every sensor reads, walks the
countdown of the routine's poses (what a panel says at each step), solves the mounts of sensors
strapped 90 degrees off, solves a recording at once, fails a recording without still poses with
one line, gives up naming the silent sensors, and stops its source when cancelled."""

import math

import numpy as np
import pytest

from live_support import Clock, small_model_files
from mocap_core import (BackgroundSource, CalibrationRun, ReplaySource, SimulatedSource,
                        guided_routine, load_model, routine_motion, simulate_readings,
                        step_text, turned_about_limbs, write_sensor_csv)


@pytest.fixture(scope="module")
def package(tmp_path_factory):
    return load_model(small_model_files(tmp_path_factory.mktemp("calibration-model")).model)


def simulated_routine(package, layout, clock):
    """The routine's simulated readings, strapped as ``layout``, made on a thread as the
    add-on makes them, played by ``clock``."""
    def simulate():
        motion = routine_motion(package.skeleton, fps=package.fps, routine=guided_routine())
        return SimulatedSource(motion=motion, layout=layout, seed=3, fps=package.fps,
                               clock=clock)

    return BackgroundSource(simulate, layout, package.fps)


def routine_csv(package, layout, path):
    """A recording of the routine (no lead-in) by sensors strapped as ``layout``."""
    frames = simulate_readings(routine_motion(package.skeleton, fps=package.fps), layout, seed=3,
                               fps=package.fps)
    write_sensor_csv(path, np.arange(len(frames)) / package.fps, frames, layout.names)
    return path


def test_the_countdown_names_every_pose_and_the_turned_sensors_are_found(package):
    clock = Clock()
    layout = turned_about_limbs(package.layout, 90.0)
    run = CalibrationRun(simulated_routine(package, layout, clock), package,
                         label="the simulated routine", key="simulated", clock=clock).start()
    said, progress = [], []
    while run.poll() in ("waiting", "running"):
        title, details = step_text(run)
        said.append(" ".join([title, *details]))
        progress.append(run.progress)
        if run.preparing:
            run.source._thread.join(600)
        else:
            clock.now += 0.1
    assert run.state == "done", run.error
    order = [next(i for i, text in enumerate(said) if phrase in text) for phrase in (
        "Preparing the simulated routine", "Get ready: stand, arms down", "starts in 3 s",
        "1/4 Hold still: stand, arms down", "then: T-pose", "2/4 Now: T-pose",
        "raise both arms straight out to the sides", "2/4 Hold still: T-pose",
        "3/4 Now: arms forward", "3/4 Hold still: arms forward",
        "4/4 Now: sit, left leg forward, right knee up", "4/4 Hold still: sit")]
    assert order == sorted(order)
    assert progress == sorted(progress) and progress[-1] > 0.9
    assert run.duration_s == pytest.approx(run.steps[-1].stop_s) and run.duration_s > 15.0
    assert all(abs(abs(fit.turn_deg) - 90.0) < 2.0 for fit in run.result.fits)
    assert len(run.result.mounts) == 8 and run.source._stopped


def test_a_recording_is_solved_at_the_first_poll(package, tmp_path):
    path = routine_csv(package, turned_about_limbs(package.layout, 180.0), tmp_path / "cal.csv")
    run = CalibrationRun(ReplaySource(str(path), layout=package.layout, realtime=False),
                         package, guided=False, label=str(path)).start()
    assert run.steps == [] and run.duration_s == 0.0 and run.progress == 0.0
    assert run.poll() == "done"
    assert all(abs(abs(fit.turn_deg) - 180.0) < 2.0 for fit in run.result.fits)


def test_a_recording_never_held_still_fails_with_one_line(package, tmp_path):
    path = tmp_path / "restless.csv"
    restless = ReplaySource(str(small_model_files(tmp_path).csv), layout=package.layout,
                            realtime=False)
    run = CalibrationRun(restless, package, guided=False, label=str(path)).start()
    assert run.poll() == "failed" and "\n" not in run.error and run.result is None


def test_silent_sensors_are_named_when_the_wait_gives_up(package):
    clock = Clock()
    hold = BackgroundSource(lambda: (_ for _ in ()).throw(AssertionError("never made")),
                            package.layout, package.fps)
    hold._thread = type("Never", (), {"start": lambda self: None})()  # never ready
    run = CalibrationRun(hold, package, label="the Wii Remotes", clock=clock, wait_s=5.0).start()
    assert run.poll() == "waiting" and step_text(run) == ("Preparing the simulated routine...",
                                                          [])
    clock.now += 6.0
    assert run.poll() == "failed"
    assert run.error.startswith("the Wii Remotes: no readings from left_forearm, ")
    assert run.error.endswith("after 5 s: connect them and calibrate again")


def test_cancel_stops_the_source_and_solves_nothing(package):
    clock = Clock()
    run = CalibrationRun(simulated_routine(package, package.layout, clock), package,
                         clock=clock).start()
    run.source._thread.join(600)
    run.poll()
    clock.now += 2.0
    run.poll()
    assert run.state == "running" and math.isclose(run.elapsed_s, 2.0)
    run.cancel()
    assert run.state == "cancelled" and run.finished and run.result is None
    assert run.source._stopped
