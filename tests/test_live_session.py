"""The live path without Blender: a LiveSession driving a rig (a stand-in handle and writer)
from a real ReplaySource, the take recorded on its own thread giving what a whole-take
synthesis of its CSV gives, the background source, the live figures, a looping replay, and the
host's take synthesis in a child process (progress, cancel, errors)."""

import os
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest

from live_support import Clock, shortest_takes, small_model_files
from mocap_core import (BackgroundSource, BoneMap, LiveEnded, LiveSession, LiveStats, Mount,
                        Mounting, Mounts, ReplaySource, Retargeter, RigRest,
                        RootMotionSynthesizer, TakeSynthesis, apply_mounts, armature_bones,
                        build_database, core_to_blender, default_takes, fit_package,
                        load_model, read_sensor_csv, read_take, simulate_readings,
                        synthesis_of, synthesize_take, write_sensor_csv)
from mocap_core import quat
from mocap_core.root_motion import run_reporting


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    """A ``match`` model (a matcher: its root moves) of the 2 shortest embedded takes and a
    sensor CSV of the 3rd."""
    return small_model_files(tmp_path_factory.mktemp("live-model"), method="match")


class Rig:
    """A stand-in rig handle: ``require()`` gives ``target`` until :meth:`delete`."""

    def __init__(self, name="Rig"):
        self.name = name
        self.target = SimpleNamespace(name=name)
        self.deleted = False

    def resolve(self):
        return None if self.deleted else self.target

    def require(self):
        if self.deleted:
            raise LiveEnded(f"the armature {self.name!r} was deleted")
        return self.target

    def delete(self):
        self.deleted = True


class Writer:
    """A stand-in pose writer: keeps what it was given."""

    def __init__(self):
        self.writes = []

    def write(self, obj, rotations, location=None):
        self.writes.append((obj, np.array(rotations), location))


def model_rig(package):
    """The model's own skeleton as a rig's rest arrays (bones named after the joints)."""
    skeleton = package.skeleton
    heads, tails = armature_bones(skeleton, package.rest_root_position)
    rest = quat.identity((skeleton.n_joints,))
    return RigRest(skeleton.names, skeleton.parents, rest, rest, quat.identity(), heads,
                   np.linalg.norm(tails - heads, axis=1))


@pytest.fixture
def live(model_files):
    package = load_model(model_files.model)
    clock, rig, writers, setups = Clock(), Rig(), [], []
    retargeter = Retargeter(package.skeleton, package.joint_names,
                            BoneMap.identity(package.joint_names), model_rig(package))

    def setup(obj):
        setups.append(obj.name)
        writers.append(Writer())
        return retargeter, writers[-1]

    source = ReplaySource(str(model_files.csv), layout=package.layout, realtime=True,
                          clock=clock)
    session = LiveSession(source, synthesis_of(package), rig, setup, clock=clock)
    recording = read_sensor_csv(model_files.csv, layout=package.layout)
    yield SimpleNamespace(package=package, clock=clock, rig=rig, writers=writers, setups=setups,
                          session=session, retargeter=retargeter, recording=recording)
    session.stop()


def test_a_tick_solves_every_frame_for_the_root_and_shows_the_newest(live):
    s = live
    s.session.start()
    reference = RootMotionSynthesizer(s.package)
    assert s.session.tick()  # frame 0 at the start

    def shown(frame):
        rotations = s.retargeter.local_rotations(frame.pose)[0]
        return rotations, s.retargeter.root_locations(frame.root_position)[0]

    rotations, location = shown(reference.step(s.recording.frames[0]))
    assert np.allclose(s.writers[-1].writes[-1][1], rotations, atol=1e-12)
    assert np.allclose(s.writers[-1].writes[-1][2], location, atol=1e-12)
    assert not s.session.tick()  # no new frame: nothing written
    s.clock.now += 3 / 60.0  # three frames arrive: 1 and 2 solved unseen, 3 shown
    assert s.session.tick()
    reference.step(s.recording.frames[1]), reference.step(s.recording.frames[2])
    rotations, location = shown(reference.step(s.recording.frames[3]))
    assert np.allclose(s.writers[-1].writes[-1][1], rotations, atol=1e-12)
    assert np.allclose(s.writers[-1].writes[-1][2], location, atol=1e-12)
    stats = s.session.stats
    assert stats.frames_shown == 2 and stats.frames_skipped == 2 and stats.frames_seen == 4
    assert stats.frames_stepped == 2 and len(s.writers[-1].writes) == 2


def test_back_to_origin_starts_the_root_afresh_at_the_origin(live):
    s = live
    s.session.start()
    s.session.tick()
    s.clock.now += 30 / 60.0
    s.session.tick()
    s.session.back_to_origin()
    s.clock.now += 1 / 60.0 + 1e-5  # the next frame, solved from no history at the origin
    assert s.session.tick()
    fresh = RootMotionSynthesizer(s.package).step(s.recording.frames[31])
    assert fresh.root_position[0] == fresh.root_position[2] == 0.0
    expected = s.retargeter.root_locations(fresh.root_position)[0]
    assert np.allclose(s.writers[-1].writes[-1][2], expected, atol=1e-12)


def test_in_place_keeps_the_live_root_over_the_origin(live):
    s = live
    writer = Writer()
    session = LiveSession(s.session.source, synthesis_of(s.package, in_place=True), s.rig,
                          lambda obj: (s.retargeter, writer), clock=s.clock)
    session.start()
    for _ in range(5):
        session.tick()
        s.clock.now += 7 / 60.0
    origin = s.retargeter.root_locations([0.0, 0.0, 0.0])[0]
    assert len(writer.writes) == 5
    for _, _, location in writer.writes:  # Blender's frame: x and y are the floor's
        assert np.allclose(location[:2], origin[:2], atol=1e-12)
    session.stop()


def test_a_model_without_root_motion_stands_at_its_height_and_skips_unseen_frames(
        tmp_path_factory):
    files = small_model_files(tmp_path_factory.mktemp("knn-model"), method="knn")
    package, clock, writer = load_model(files.model), Clock(), Writer()
    retargeter = Retargeter(package.skeleton, package.joint_names,
                            BoneMap.identity(package.joint_names), model_rig(package))
    source = ReplaySource(str(files.csv), layout=package.layout, realtime=True, clock=clock)
    session = LiveSession(source, synthesis_of(package), Rig(), lambda obj: (retargeter, writer),
                          clock=clock)
    session.start()
    session.tick()
    clock.now += 3 / 60.0
    session.tick()
    assert session.stats.frames_stepped == 0 and session.stats.frames_skipped == 2
    standing = RootMotionSynthesizer(package).step(source.latest_frame().values).root_position
    assert standing[0] == standing[2] == 0.0 and standing[1] > 0.5
    assert np.allclose(writer.writes[-1][2], retargeter.root_locations(standing)[0])
    session.stop()


def test_a_whole_take_as_live_is_the_step_loop_and_offline_is_not(live):
    frames = live.recording.frames
    track = synthesize_take(live.package, frames, causal=True)
    reference = RootMotionSynthesizer(live.package)
    steps = [reference.step(frame) for frame in frames]
    assert np.allclose(track.poses, [step.pose for step in steps], atol=1e-12)
    assert np.allclose(track.root_positions, [step.root_position for step in steps], atol=1e-12)
    told = []
    reported = run_reporting(RootMotionSynthesizer(live.package), frames, told.append, chunk=100)
    assert np.array_equal(reported.poses, track.poses)  # a run continues its track
    assert np.array_equal(reported.root_positions, track.root_positions)
    assert told == [min(k + 100, len(frames)) / len(frames) for k in range(0, len(frames), 100)]
    offline = synthesize_take(live.package, frames)
    assert offline.poses.shape == track.poses.shape
    assert not np.allclose(offline.poses, track.poses, atol=1e-6)  # it looks ahead


def test_the_frame_rate_needs_a_window_of_ticks():
    stats = LiveStats()
    stats.count(100.0, 100.0)
    stats.count(100.017, 100.017)
    assert stats.rate_hz is None  # two frames 17 ms apart give no rate, not 60
    for k in range(2, 62):
        stats.count(100.0 + k / 60.0, 100.0 + k / 60.0 + 0.001)
    assert stats.rate_hz == pytest.approx(60.0, rel=0.01)
    assert stats.tick_ms == pytest.approx(1.0, abs=0.01) and stats.tick_max_ms >= 1.0


def test_the_take_is_recorded_on_its_own_thread_as_a_whole_take_synthesis_gives_it(
        live, tmp_path):
    s = live
    s.session.start()
    s.session.tick()
    recorder = s.session.start_recording(tmp_path / "take.csv", "LiveTake", scene_fps=60.0,
                                         start_frame=10)
    threads = set()
    step = recorder._synthesis.step

    def step_and_note(c):
        threads.add(threading.current_thread())
        return step(c)

    recorder._synthesis.step = step_and_note
    for _ in range(4):
        s.clock.now += 2 / 60.0
        s.session.tick()
    assert recorder.n_frames == 8 and recorder.duration_s == pytest.approx(7 / 60.0, abs=1e-5)
    take = s.session.stop_recording()
    assert threads == {recorder._thread} and not recorder._thread.is_alive()
    written = read_sensor_csv(tmp_path / "take.csv", layout=s.package.layout)
    assert np.allclose(written.frames, s.recording.frames[1:9], atol=1e-6)
    assert np.allclose(written.times, np.arange(8) / 60.0, atol=1e-6)
    as_live = synthesize_take(s.package, written.frames, causal=True)  # Bake of its CSV, As Live
    expected = s.retargeter.local_rotations(as_live.poses)
    assert np.all(np.abs(quat.dots(take.rotations, expected)) > 1 - 1e-6)
    assert take.action_name == "LiveTake" and take.start_frame == 10 and take.scene_fps == 60.0
    assert take.root_bone == s.retargeter.root_bone
    assert np.allclose(take.locations, s.retargeter.root_locations(as_live.root_positions),
                       atol=1e-5)
    assert take.bone_names == s.retargeter.bone_names
    assert take.csv_path == tmp_path / "take.csv" and len(take.times) == 8


def test_recording_with_mounts_writes_them_beside_the_raw_csv(live, tmp_path):
    s = live
    spec = s.package.layout.sensors[0]
    turned = quat.multiply(spec.rotation, quat.about_axis(np.array([1.0, 0, 0]), 0.5))
    s.session.mounting = Mounting(s.package.layout, Mounts([Mount(spec.name, spec.bone,
                                                                 tuple(turned), 1.0)]),
                                  "the calibration")
    s.session.start()
    s.session.tick()
    recorder = s.session.start_recording(tmp_path / "m.csv", "M", 60.0, 1)
    s.clock.now += 2 / 60.0
    s.session.tick()
    s.session.stop_recording()
    assert recorder.mounts_path == tmp_path / "m.mounts.json" and recorder.mounts_path.is_file()
    written = read_sensor_csv(tmp_path / "m.csv", layout=s.package.layout)
    assert np.allclose(written.frames, s.recording.frames[1:3], atol=1e-6)  # raw readings


def test_a_deleted_rig_ends_the_tick_and_the_take_keeps_its_csv(live, tmp_path):
    s = live
    s.session.start()
    s.session.tick()
    s.session.start_recording(tmp_path / "lost.csv", "Lost", 60.0, 1)
    s.clock.now += 2 / 60.0
    s.session.tick()
    s.rig.delete()
    with pytest.raises(LiveEnded, match="the armature 'Rig' was deleted"):
        s.session.tick()
    with pytest.raises(LiveEnded, match="no action was keyed .*lost.csv"):
        s.session.stop_recording()
    assert (tmp_path / "lost.csv").is_file()


def test_after_the_host_replaced_its_data_the_rig_is_set_up_again(live):
    s = live
    s.session.start()
    s.session.tick()
    s.session.rig_changed()  # what the add-on's undo_post / redo_post handler does
    s.clock.now += 1 / 60.0 + 1e-5
    assert s.session.tick() and s.setups == ["Rig", "Rig"] and len(s.writers) == 2


def test_the_end_of_a_replay_ends_the_session(live):
    s = live
    s.session.start()
    s.session.tick()
    assert not s.session.ended
    s.clock.now += 100.0
    assert s.session.tick()  # the last frame
    assert not s.session.tick() and s.session.ended
    assert s.session.stats.frames_skipped == len(s.recording.frames) - 2


def test_a_background_source_has_no_frames_until_made_and_raises_its_error(live, model_files):
    go = threading.Event()

    def make():
        go.wait(30)
        return ReplaySource(str(model_files.csv), layout=live.package.layout, realtime=False)

    source = BackgroundSource(make, live.package.layout, 60.0).start()
    assert not source.ready and source.latest_frame() is None and source.frames_after(-1) == []
    assert not any(status.connected for status in source.status()) and not source.finished
    go.set()
    source._thread.join(600)
    assert source.ready and source.latest_frame().index == len(live.recording.frames) - 1
    source.stop()

    def fail():
        raise ValueError("take.bvh: line 3: bad channel count")

    failing = BackgroundSource(fail, live.package.layout, 60.0).start()
    failing._thread.join(600)
    with pytest.raises(ValueError, match="take.bvh: line 3"):
        failing.latest_frame()


def test_a_take_synthesized_in_a_child_process_is_the_step_loop(live, model_files):
    synthesis = TakeSynthesis(model_files.model, sensor_file=str(model_files.csv),
                              causal=True).start()  # as Live
    synthesis.join(600)
    assert synthesis.finished and synthesis.error is None and synthesis.fraction == 1.0
    assert synthesis.process.pid != os.getpid() and synthesis.process.returncode == 0
    reference = RootMotionSynthesizer(live.package)
    steps = [reference.step(frame) for frame in live.recording.frames]
    assert np.allclose(synthesis.poses, [step.pose for step in steps], atol=1e-12)
    assert np.allclose(synthesis.root_positions, [step.root_position for step in steps],
                       atol=1e-12)
    assert np.allclose(synthesis.times, live.recording.times)
    assert synthesis.n_frames == len(live.recording.frames)


def test_a_simulated_take_is_made_in_the_child_with_its_layout_and_mounts(live, model_files):
    package = live.package
    spec = package.layout.sensors[0]
    turned = quat.multiply(spec.rotation, quat.about_axis(np.array([1.0, 0, 0]), 0.5))
    mounts = Mounts([Mount(spec.name, spec.bone, tuple(turned), 1.0)])
    bvh = shortest_takes(3)[2]
    synthesis = TakeSynthesis(model_files.model, bvh=str(bvh), seed=4, causal=True,
                              layout=package.layout.to_json(), mounts=mounts.to_json()).start()
    synthesis.join(600)
    assert synthesis.error is None
    motion, _ = read_take(bvh)
    frames = apply_mounts(simulate_readings(motion, package.layout, seed=4, fps=package.fps),
                          package.layout, mounts)
    expected = RootMotionSynthesizer(package).run(frames)
    assert np.allclose(synthesis.poses, expected.poses, atol=1e-12)
    assert np.allclose(synthesis.root_positions, expected.root_positions, atol=1e-12)


def test_a_cancelled_or_failing_take_synthesis_says_so(live, model_files, tmp_path):
    long = tmp_path / "long.csv"
    frames = np.tile(live.recording.frames, (400, 1))
    write_sensor_csv(long, np.arange(len(frames)) / 60.0, frames, live.package.layout.names)
    synthesis = TakeSynthesis(model_files.model, sensor_file=str(long)).start()
    deadline = time.monotonic() + 600.0  # a hang guard
    while synthesis.fraction == 0.0:  # the child is synthesizing
        assert not synthesis.finished and time.monotonic() < deadline, synthesis.error
        time.sleep(0.01)
    synthesis.cancel()
    assert synthesis.finished and synthesis.cancelled and synthesis.poses is None
    assert synthesis.process.returncode == 130 and synthesis.error == "cancelled"
    broken = tmp_path / "broken.csv"
    broken.write_text("time,left_forearm_x\n0.0\n")
    failed = TakeSynthesis(model_files.model, sensor_file=str(broken)).start()
    failed.join(600)
    assert failed.error.startswith(str(broken)) and "\n" not in failed.error
    assert failed.process.returncode == 2 and failed.poses is None


def test_a_looping_replay_plays_again_one_frame_period_after_its_end(model_files):
    clock = Clock()
    package = load_model(model_files.model)
    source = ReplaySource(str(model_files.csv), layout=package.layout, realtime=True,
                          clock=clock, loop=True).start()
    n, period = source.n_frames, source._period
    assert period == pytest.approx((n - 1) / 60.0 + 1 / 60.0, abs=1e-5)
    clock.now += period + 2.5 / 60.0  # into the second pass: its third frame
    newest = source.latest_frame()
    assert newest.index == n + 2 and not source.finished
    assert newest.time == pytest.approx(period + 2 / 60.0, abs=1e-5)
    first = source.frames_after(-1)
    assert np.array_equal(newest.values, first[2].values) and len(first) == n + 3
    assert [f.time for f in first] == sorted(f.time for f in first)  # times keep increasing


def test_a_walk_moves_a_rig_twice_the_size_twice_as_far_in_blenders_frame():
    walks = [path for path in default_takes() if path.name.startswith(("07_01", "07_02"))]
    database = build_database(walks, progress=False)
    package = fit_package("match", database)
    skeleton = package.skeleton
    heads, tails = armature_bones(skeleton, package.rest_root_position)
    rest = quat.identity((skeleton.n_joints,))
    big = RigRest(skeleton.names, skeleton.parents, rest, rest, quat.identity(), 2.0 * heads,
                  2.0 * np.linalg.norm(tails - heads, axis=1))  # every length doubled
    retargeter = Retargeter(skeleton, package.joint_names, BoneMap.identity(skeleton.names), big)
    assert retargeter.scale == pytest.approx(2.0) and retargeter.root_bone == skeleton.names[0]
    frames = database.c[database.take_slice(database.take_names.index("07_01"))]
    for causal in (True, False):
        roots = synthesize_take(package, frames, causal=causal).root_positions
        locations = retargeter.root_locations(roots)  # rest identity: the armature's frame
        walked = np.linalg.norm(roots[-1, [0, 2]] - roots[0, [0, 2]])
        assert walked > 2.0  # 07_01 walks 3.6 m
        moved = locations[-1] - locations[0]
        assert np.hypot(moved[0], moved[1]) == pytest.approx(2.0 * walked, rel=1e-9)
        assert np.allclose(locations, 2.0 * core_to_blender(roots) - 2.0 * heads[0])  # Z up
    still = synthesize_take(package, frames, in_place=True).root_positions
    assert np.all(still[:, [0, 2]] == 0.0)
