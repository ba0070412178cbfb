"""Sensor sources (live Wii through the simulated remotes, replay, simulated BVH), recording,
sensor assignment, and the sources feeding a real synthesizer through a model file."""

import time

import numpy as np
import pytest
from model_data import layout_training

from fake_wiimote import FakeHidModule
from mocap_core import read_take
from mocap_core.devices.assignment import AssignmentEntry, SensorAssignment
from mocap_core.devices.reader import WiimoteReader
from mocap_core.devices.recording import Recorder, record
from mocap_core.calibration.routine import routine_motion
from mocap_core.devices.sources import Frame, ReplaySource, SimulatedSource, WiiSource
from mocap_core.errors import CalibrationError, DeviceError
from mocap_core.mounts import Mount, Mounts
from mocap_core.sensorfile import read_sensor_csv, write_sensor_csv
from mocap_core import SensorLayout, simulate_readings
from test_wiimote_reader import remotes, wait_until


class FakeClock:
    def __init__(self, t=10.0):
        self.t = t

    def __call__(self):
        return self.t


LAYOUT = SensorLayout.default()


def wii_source(fleet, **options):
    reader = WiimoteReader(backend=FakeHidModule(fleet), read_timeout=0.02,
                           reconnect_interval=0.05, op_timeout=0.3)
    return WiiSource(reader=reader, layout=LAYOUT, **options)


# ---- assignment ------------------------------------------------------------------------------

def test_default_assignment_follows_the_layout_and_round_trips(tmp_path):
    assignment = SensorAssignment.default(LAYOUT)
    resolve = assignment.resolver(LAYOUT)
    assert resolve(0, "any", "wiimote") == 0 and resolve(0, "any", "nunchuk") == 1
    assert resolve(3, "any", "nunchuk") == 7
    pinned = assignment.pinned({0: "00:1f:32:00:00:09"})
    assert pinned.entries[0] == AssignmentEntry("left_forearm", "00:1f:32:00:00:09", "wiimote")
    assert pinned.entries[2].remote == 2
    path = tmp_path / "assignment.json"
    pinned.save(path)
    loaded = SensorAssignment.load(path, LAYOUT)
    assert loaded.entries == pinned.entries
    assert loaded.resolver(LAYOUT)(2, "00:1f:32:00:00:09", "wiimote") == 0  # serial wins


@pytest.mark.parametrize("text, fragment", [
    ("{", "not valid JSON"),
    ('{"format": "other"}', "not a sensor assignment"),
    ('{"format": "mocap-sensor-assignment", "version": 9, "sensors": []}', "version 9"),
    ('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": "left_forearm", '
     '"remote": 5, "accelerometer": "wiimote"}]}', r"sensors\[0\].remote"),
    ('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": "left_forearm", '
     '"remote": 1, "accelerometer": "ir"}]}', r"sensors\[0\].accelerometer"),
    ('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": "nose", '
     '"remote": 1, "accelerometer": "wiimote"}]}', "'nose' is not in the layout"),
    ('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": "left_forearm", '
     '"remote": 1, "accelerometer": "wiimote"}, {"sensor": "left_thigh", "remote": 1, '
     '"accelerometer": "wiimote"}]}', "assigned twice"),
])
def test_bad_assignment_files_are_clear_errors(tmp_path, text, fragment):
    path = tmp_path / "a.json"
    path.write_text(text)
    with pytest.raises(DeviceError, match=fragment) as error:
        SensorAssignment.load(path, LAYOUT)
    assert str(path) in str(error.value)


SERIAL = "00:1f:32:00:00:09"
FOREARM_MOUNT = Mount("left_forearm", "LeftForeArm", (0.5, 0.5, 0.5, 0.5), 0.4)


def test_the_assignment_keeps_each_remotes_calibration(tmp_path):
    calibrated = SensorAssignment.default(LAYOUT).pinned({0: SERIAL}).calibrated(Mounts(
        [FOREARM_MOUNT, Mount("right_shin", "RightLeg", (0.0, 0.0, 1.0, 0.0), 1.5)]))
    assert calibrated.entries[0].mount == FOREARM_MOUNT  # the entry names its remote
    assert calibrated.entries[1].mount is None  # a sensor that was not calibrated
    path = tmp_path / "assignment.json"
    calibrated.save(path)
    loaded = SensorAssignment.load(path, LAYOUT)
    assert loaded.entries == calibrated.entries
    mounts = loaded.mounts()
    assert mounts.names == ["left_forearm", "right_shin"]
    assert mounts.get("left_forearm").serial == SERIAL  # per remote serial
    assert mounts.get("right_shin").serial is None  # an entry by player number
    assert mounts.get("left_forearm").rotation == FOREARM_MOUNT.rotation
    # The remote connects as another player: the entry (and its mount) follow its serial
    assert loaded.resolver(LAYOUT)(3, SERIAL, "wiimote") == 0
    again = loaded.pinned({1: "00:1f:32:00:00:0a"})
    assert again.entries[0].mount == FOREARM_MOUNT and again.entries[6].mount is not None
    assert loaded.calibrated(Mounts([])).mounts().names == []  # recalibrated: nothing kept


def test_an_assignment_file_without_mounts_still_loads(tmp_path):
    path = tmp_path / "old.json"
    path.write_text('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": '
                    '"left_forearm", "remote": "00:1f:32:00:00:09", "accelerometer": "wiimote"}]}')
    loaded = SensorAssignment.load(path, LAYOUT)
    assert loaded.entries == [AssignmentEntry("left_forearm", SERIAL, "wiimote")]
    assert len(loaded.mounts()) == 0


@pytest.mark.parametrize("mount, fragment", [
    ('{"bone": "LeftForeArm", "rotation": [1, 0, 0]}', r"'sensors\[0\]\.mount\.rotation' must"),
    ('{"rotation": [1, 0, 0, 0]}', r"'sensors\[0\]\.mount\.bone' must"),
    ('[1, 0, 0, 0]', r"'sensors\[0\]\.mount' must be an object"),
    ('{"bone": "LeftArm", "rotation": [1, 0, 0, 0]}', r"'left_forearm' was calibrated on bone "
                                                      r"'LeftArm', the model's sits on "
                                                      r"'LeftForeArm'"),
])
def test_a_bad_mount_in_an_assignment_names_the_file_and_field(tmp_path, mount, fragment):
    path = tmp_path / "a.json"
    path.write_text('{"format": "mocap-sensor-assignment", "version": 1, "sensors": [{"sensor": '
                    '"left_forearm", "remote": "00:1f:32:00:00:09", "accelerometer": "wiimote", '
                    f'"mount": {mount}}}]}}')
    with pytest.raises(CalibrationError, match=fragment) as error:
        SensorAssignment.load(path, LAYOUT)
    assert str(path) in str(error.value)


# ---- live Wii source -------------------------------------------------------------------------

def test_wii_source_gives_60hz_frames_of_eight_sensors_and_marks_a_lost_remote_stale():
    fleet = remotes(4)
    for i, remote in enumerate(fleet):
        remote.set_readings(accel_raw=(0x273, 0x272, 0x278), nunchuk_raw=(0x200 + 2 * i, 0x200, 0x2CC))
    with wii_source(fleet) as source:
        wait_until(lambda: source.reader.wait_ready(4, timeout=0.0) == 4)
        wait_until(lambda: (f := source.latest_frame()) is not None and not f.stale.any())
        frame = source.latest_frame()
        assert isinstance(frame, Frame) and frame.values.shape == (24,) and frame.values.dtype == np.float32
        np.testing.assert_allclose(frame.values[0:3], [-1, 1, 1], atol=1e-5)  # device frame
        np.testing.assert_allclose(frame.values[3:6], [0, 0, 1], atol=1e-5)
        np.testing.assert_allclose(frame.values[22], 6 / 0xCC, atol=1e-5)  # raw x is device y
        statuses = source.status()
        assert [s.name for s in statuses] == LAYOUT.names
        assert all(s.connected and not s.stale for s in statuses)
        assert all(s.rate_hz > 20 for s in statuses)
        assert statuses[0].battery == pytest.approx(0xC0 / 0xC8)
        assert source.messages() == []
        assert source.sensor_serials() == {name: fleet[i // 2].serial
                                           for i, name in enumerate(LAYOUT.names)}

        fleet[1].disconnect()
        wait_until(lambda: not source.status()[2].connected)
        wait_until(lambda: source.latest_frame().stale[[2, 3]].all())
        frame = source.latest_frame()
        assert not frame.stale[[0, 1, 4, 5, 6, 7]].any()
        np.testing.assert_allclose(frame.values[6:9], [-1, 1, 1], atol=1e-5)  # last value held
        fleet[1].reconnect()
        wait_until(lambda: not source.latest_frame().stale.any())
        history = source.frames_after(-1)
        indices = [f.index for f in history]
        assert indices == list(range(indices[0], indices[0] + len(indices)))
        np.testing.assert_allclose(np.diff([f.time for f in history]), 1 / 60.0, atol=1e-9)


def test_wii_source_warns_about_a_missing_nunchuk_and_a_low_battery():
    fleet = remotes(1, nunchuk=False, battery=0x10)
    with wii_source(fleet) as source:
        wait_until(lambda: source.reader.wait_ready(1, timeout=0.0) == 1)
        messages = source.messages()
    assert any("has no Nunchuk plugged in" in m for m in messages)
    assert any("battery low (8%)" in m for m in messages)


def test_wii_source_without_remotes_explains_and_stays_stale():
    with wii_source([]) as source:
        messages = source.messages()
        assert len(messages) == 1 and "No Wii Remotes found" in messages[0]
        time.sleep(0.1)
        frame = source.latest_frame()
        assert frame is not None and frame.stale.all()
        np.testing.assert_array_equal(frame.values, 0.0)
        assert not any(s.connected for s in source.status())


# ---- replay and simulated sources -------------------------------------------------------------

def write_take(path, n=30, fps=60.0):
    times = np.arange(n) / fps
    frames = np.random.default_rng(0).normal(size=(n, 24)).astype(np.float32)
    write_sensor_csv(path, times, frames, LAYOUT.names)
    return times, frames


def test_replay_source_plays_in_real_time(tmp_path):
    path = tmp_path / "take.csv"
    times, frames = write_take(path)
    clock = FakeClock()
    source = ReplaySource(path, realtime=True, clock=clock)
    assert source.latest_frame() is None and source.fps == pytest.approx(60.0)
    with source:
        assert source.latest_frame().index == 0
        clock.t += 0.1
        frame = source.latest_frame()
        assert frame.index == 6 and frame.time == pytest.approx(times[6])
        np.testing.assert_array_equal(frame.values, frames[6])
        assert [f.index for f in source.frames_after(3)] == [4, 5, 6]
        assert not source.finished
        clock.t += 10.0
        assert source.finished and source.latest_frame().index == 29
        assert all(s.connected and not s.stale for s in source.status())


def test_replay_source_as_fast_as_possible_and_reordered(tmp_path):
    path = tmp_path / "take.csv"
    times, frames = write_take(path)
    reordered = SensorLayout(list(reversed(LAYOUT.sensors)))
    with ReplaySource(path, layout=reordered, realtime=False) as source:
        assert source.finished
        everything = source.frames_after(-1)
        assert len(everything) == 30
        np.testing.assert_array_equal(everything[5].values[:3], frames[5, 21:24])
        assert source.latest_frame().index == 29


def test_simulated_source_uses_the_database_simulation(cmu_dir):
    path = cmu_dir / "09_03.bvh"
    clock = FakeClock()
    source = SimulatedSource(path, seed=4, realtime=True, clock=clock)
    motion, dropped = read_take(path)
    expected = simulate_readings(motion, LAYOUT, seed=4)
    assert source.tpose_dropped and dropped
    with source:
        clock.t += 0.5
        frame = source.latest_frame()
        assert frame.index == 30
        np.testing.assert_array_equal(frame.values, expected[30])
        clock.t += 100
        assert source.finished and len(source.frames_after(-1)) == len(expected)


def test_a_simulated_source_plays_a_motion_too(cmu_dir):
    from mocap_core.calibration.routine import default_skeleton

    motion = routine_motion(default_skeleton())
    source = SimulatedSource(motion=motion, seed=2, realtime=False)
    assert not source.tpose_dropped and source.path is None
    with source:
        np.testing.assert_array_equal(np.stack([f.values for f in source.frames_after(-1)]),
                                      simulate_readings(motion, LAYOUT, seed=2))
    with pytest.raises(ValueError, match="either a BVH take or a motion"):
        SimulatedSource(cmu_dir / "09_03.bvh", motion=motion)


# ---- recording -------------------------------------------------------------------------------

def test_recording_a_replay_reproduces_the_file(tmp_path):
    source_path, out = tmp_path / "take.csv", tmp_path / "copy.csv"
    times, frames = write_take(source_path, n=90)
    with ReplaySource(source_path, realtime=False) as source:
        assert record(source, out) == 90
    copy = read_sensor_csv(out)
    np.testing.assert_array_equal(copy.frames, frames)
    np.testing.assert_allclose(copy.times, times - times[0], atol=1e-6)
    assert copy.sensor_names == LAYOUT.names


def test_recording_stops_after_the_given_seconds(tmp_path):
    source_path, out = tmp_path / "take.csv", tmp_path / "part.csv"
    write_take(source_path, n=120)
    clock = FakeClock()
    with ReplaySource(source_path, realtime=True, clock=clock) as source:
        recorder = Recorder(source, out, seconds=0.5)
        clock.t += 0.2
        assert recorder.poll()
        clock.t += 0.5
        assert not recorder.poll()
    assert recorder.frames_written == 30 and recorder.done
    assert len(read_sensor_csv(out).times) == 30


def test_recorder_thread_on_the_live_source(tmp_path):
    out = tmp_path / "live.csv"
    with wii_source(remotes(2)) as source:
        wait_until(lambda: source.reader.wait_ready(2, timeout=0.0) == 2)
        recorder = Recorder(source, out, poll_interval=0.02).start()
        time.sleep(0.3)
        recorder.stop()
    recording = read_sensor_csv(out)
    assert recorder.frames_written == len(recording.times) >= 10
    np.testing.assert_allclose(np.diff(recording.times), 1 / 60.0, atol=2e-6)
    np.testing.assert_allclose(recording.frames[-1, 3:6], [0, 0, 1], atol=1e-5)


def test_a_half_written_recording_still_loads(tmp_path):
    out = tmp_path / "crash.csv"
    source_path = tmp_path / "take.csv"
    _, frames = write_take(source_path, n=40)
    with ReplaySource(source_path, realtime=False) as source:
        recorder = Recorder(source, out, flush_interval=0.0)
        recorder.poll()  # rows are synced on every write with flush_interval 0
        with open(out, "a") as handle:  # the crash: a torn last line, the file never closed
            handle.write("0.7,1.0,2.")
        with pytest.warns(UserWarning):
            loaded = read_sensor_csv(out)
        recorder.close()
    np.testing.assert_array_equal(loaded.frames, frames)


# ---- end to end through a synthesizer ----------------------------------------------------------

def test_replay_and_simulated_sources_feed_a_synthesizer(tmp_path, cmu_dir):
    from mocap_core.methods.baselines import NearestNeighbourModel
    from mocap_core import ModelPackage, load_model, save_model
    from mocap_core.skeleton import default_joint_set

    train, _ = read_take(cmu_dir / "09_02.bvh")
    joints = default_joint_set(train.skeleton)
    c = simulate_readings(train, LAYOUT, seed=1)
    q = train.resample(60.0).pose_vectors(joints)
    model = NearestNeighbourModel(n_neighbors=3).fit(layout_training(c, q, joints, LAYOUT))
    model_path = tmp_path / "model.npz"
    save_model(model_path, ModelPackage(model, train.skeleton, joints, LAYOUT, 60.0,
                                        train.root_positions[0]))
    package = load_model(model_path, layout=LAYOUT)

    take = cmu_dir / "09_03.bvh"
    csv_path = tmp_path / "09_03.csv"
    with SimulatedSource(take, seed=2, realtime=False) as simulated:
        record(simulated, csv_path)
        sim_frames = np.stack([f.values for f in simulated.frames_after(-1)])
    with ReplaySource(csv_path, layout=package.layout, realtime=False) as replay:
        replay_frames = np.stack([f.values for f in replay.frames_after(-1)])
    np.testing.assert_array_equal(replay_frames, sim_frames)

    synthesizer = package.model.synthesizer()
    poses = np.stack([synthesizer.step(frame) for frame in replay_frames])
    assert poses.shape == (len(sim_frames), 4 * len(joints))
    norms = np.linalg.norm(poses.reshape(len(poses), -1, 4), axis=2)
    np.testing.assert_allclose(norms, 1.0, atol=1e-6)
    synthesizer.reset()
    np.testing.assert_allclose(synthesizer.run(sim_frames), poses, atol=1e-9)
