"""``devices record``: bad durations are one line, a take starts with its first real frame, the
file is synced on a timer (so a crash loses a fraction of a second: ``scripts/
bench_record_crash.py`` measures it over 20 ``kill -9``), a ``kill -9`` leaves a file that loads,
and ``--force`` keeps the old take until the new one is complete."""

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fake_wiimote import FakeHidModule
from hostile import assert_succeeded, mocap, refused
from mocap_core.cli import main
from mocap_core.devices import hid_transport
from mocap_core.devices.recording import Recorder
from mocap_core.devices.sources import ReplaySource
from mocap_core.sensorfile import SensorCSVWriter, read_sensor_csv, write_sensor_csv
from test_sources import LAYOUT, FakeClock, write_take
from test_wiimote_reader import remotes


@pytest.mark.parametrize("seconds", ["nan", "-1", "0", "inf", "-inf", "ten"])
def test_durations_that_are_not_durations(tmp_path, small_files, seconds):
    out = tmp_path / "take.csv"
    refused("devices", "record", "--simulate", small_files["bvh"], "-o", out, "--seconds",
            seconds, fragments=("devices record: argument --seconds",))
    refused("devices", "monitor", "--replay", small_files["csv"], "--seconds", seconds,
            fragments=("devices monitor: argument --seconds",))
    assert not out.exists()


def test_a_live_take_starts_with_its_first_real_frame(monkeypatch, tmp_path, capsys):
    fleet = remotes(2)
    fleet[0].set_readings(accel_raw=(0x273, 0x272, 0x278), nunchuk_raw=(0x2CC, 0x200, 0x200))
    monkeypatch.setattr(hid_transport, "load_backend", lambda: FakeHidModule(fleet))
    out = tmp_path / "take.csv"
    assert main(["devices", "record", "-o", str(out), "--seconds", "0.3", "--wait", "5"]) == 0
    recording = read_sensor_csv(out)
    assert recording.times[0] == 0.0
    assert np.all(np.abs(recording.frames).sum(axis=1) > 0), "a row without any reading"
    np.testing.assert_allclose(np.abs(recording.frames[0, :3]), [1, 1, 1], atol=1e-5)


def test_leading_frames_without_readings_are_skipped(tmp_path):
    class Silent(ReplaySource):
        """The first 5 frames come from sensors that have not reported yet."""

        def _frame(self, index):
            frame = super()._frame(index)
            frame.stale[:] = index < 5
            return frame

    source_path, out = tmp_path / "take.csv", tmp_path / "copy.csv"
    _, frames = write_take(source_path, n=30)
    with Silent(source_path, realtime=False) as source:
        recorder = Recorder(source, out)
        recorder.poll()
    assert recorder.frames_skipped == 5 and recorder.frames_written == 25
    copy = read_sensor_csv(out)
    np.testing.assert_array_equal(copy.frames, frames[5:])
    assert copy.times[0] == 0.0


def test_rows_reach_the_disk_on_the_timer_without_a_close(tmp_path):
    """Synced once ``flush_interval`` has passed, by the poll even when no new frame came."""
    source_path, out = tmp_path / "take.csv", tmp_path / "copy.csv"
    frames = np.random.default_rng(1).normal(size=(4, 24)).astype(np.float32)
    write_sensor_csv(source_path, [0.0, 1 / 60, 2 / 60, 1.0], frames, LAYOUT.names)
    clock = FakeClock()
    with ReplaySource(source_path, realtime=True, clock=clock) as source:
        recorder = Recorder(source, out, clock=clock)
        clock.t += 0.04
        assert recorder.poll() and recorder.frames_written == 3
        assert len(out.read_text().splitlines()) == 1, "synced before the interval"
        clock.t += 0.25  # no new frame since 0.033 s; the poll is the timer
        assert recorder.poll() and recorder.frames_written == 3
        assert len(out.read_text().splitlines()) == 4
        recorder.close()


def test_writer_flush_if_due_follows_its_clock(tmp_path):
    clock = FakeClock(0.0)
    path = tmp_path / "a.csv"
    writer = SensorCSVWriter(path, ["a"], flush_interval=0.25, clock=clock)
    writer.write(0.0, [1, 2, 3])
    assert path.read_text() == "time,a_x,a_y,a_z\n"
    clock.t = 0.249
    writer.flush_if_due()
    assert len(path.read_text().splitlines()) == 1
    clock.t = 0.25
    writer.flush_if_due()
    assert path.read_text().splitlines()[1] == "0.000000,1,2,3"
    writer.close()


def test_force_keeps_the_old_take_until_the_new_one_is_complete(tmp_path):
    path = tmp_path / "take.csv"
    path.write_text("old take\n")
    writer = SensorCSVWriter(path, ["a"], overwrite=True, flush_interval=0.0)
    writer.write(0.0, [1, 2, 3])
    assert path.read_text() == "old take\n"
    assert len(list(tmp_path.glob("take.csv.*.part"))) == 1
    writer.close()
    assert read_sensor_csv(path).n_frames == 1 and not list(tmp_path.glob("*.part"))


def test_a_recording_killed_with_sigkill_loads(tmp_path, small_files):
    out = tmp_path / "take.csv"
    process = subprocess.Popen([sys.executable, "-m", "mocap_core", "devices", "record",
                                "--simulate", small_files["bvh"], "-o", out],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stdout.readline().startswith("recording to")
    deadline = time.monotonic() + 60
    while len(out.read_text().splitlines()) < 10:
        assert process.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    recording = read_sensor_csv(out)
    assert recording.n_frames >= 9 and recording.times[0] == 0.0


def test_recording_a_simulated_take_to_its_end(tmp_path, small_files):
    out = tmp_path / "take.csv"
    result = mocap("devices", "record", "--simulate", small_files["bvh"], "-o", out)
    assert_succeeded(result)
    assert read_sensor_csv(out).n_frames == 65 and "wrote 65 frames" in result.stdout


class TickingClock(FakeClock):
    """A clock that moves ``step`` s on at every reading (the take runs on while the recorder
    asks its questions)."""

    def __init__(self, step):
        super().__init__(10.0)
        self.step = step

    def __call__(self):
        self.t += self.step
        return self.t


@pytest.mark.parametrize("step", [0.002, 0.003, 0.007, 0.009, 0.011])
def test_a_replay_s_last_frame_is_written_when_it_arrives_during_a_poll(tmp_path, step):
    # ``step`` s a reading of the clock: the replay's end passes between the recorder's reading
    # of the frames and its asking whether the replay is over (each of these steps lost the
    # last frame before the recorder asked first)
    source_path, out = tmp_path / "source.csv", tmp_path / "take.csv"
    write_take(source_path, n=30)
    with ReplaySource(source_path, realtime=True, clock=TickingClock(step)) as source:
        recorder = Recorder(source, out)
        while recorder.poll():
            pass
    assert recorder.frames_written == 30 and read_sensor_csv(out).n_frames == 30
