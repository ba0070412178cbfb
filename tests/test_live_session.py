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
from mocap_core import (OFFLINE_SOLVE, ROOT_MOTION, BackgroundSource, BoneMap, LiveEnded,
                        LiveSession, LiveStats, Mount, Mounting, Mounts, PoseSynthesis,
                        ReplaySource, Retargeter, RigRest, TakeSynthesis, apply_mounts,
                        armature_bones, build_database, core_to_blender, default_takes,
                        fit_package, load_model, read_sensor_csv, read_take,
                        simulate_readings, solve_whole_take, synthesis_of, write_sensor_csv)
from mocap_core import quat


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    """A knn model of the 2 shortest embedded takes and a sensor CSV of the 3rd."""
    return small_model_files(tmp_path_factory.mktemp("live-model"))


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


def test_a_tick_writes_the_newest_frame_and_counts_the_ones_between(live):
    s = live
    s.session.start()
    reference = PoseSynthesis(s.package)
    assert s.session.tick()  # frame 0 at the start
    expected = s.retargeter.local_rotations(reference.step(s.recording.frames[0])[0])[0]
    assert np.allclose(s.writers[-1].writes[-1][1], expected, atol=1e-12)
    assert not s.session.tick()  # no new frame: nothing written
    s.clock.now += 3 / 60.0  # three frames arrive; only the newest is shown
    assert s.session.tick()
    if reference.moves_root:  # the root's travel: every frame is solved, the newest shown
        reference.step(s.recording.frames[1]), reference.step(s.recording.frames[2])
    expected = s.retargeter.local_rotations(reference.step(s.recording.frames[3])[0])[0]
    assert np.allclose(s.writers[-1].writes[-1][1], expected, atol=1e-12)
    stats = s.session.stats
    assert stats.frames_shown == 2 and stats.frames_skipped == 2 and stats.frames_seen == 4
    assert stats.frames_stepped == (2 if ROOT_MOTION else 0)
    assert len(s.writers[-1].writes) == 2
    assert (s.writers[-1].writes[-1][2] is None) == (not ROOT_MOTION)


class RootStub:
    """A synthesis whose root moves (a stand-in for the core's root motion): each step moves
    the root 1 cm along +x; the poses are the model's."""

    moves_root = True

    def __init__(self, package):
        self.inner = PoseSynthesis(package)
        self.steps = 0
        self.resets = []

    def step(self, c):
        pose, _ = self.inner.step(c)
        self.steps += 1
        return pose, np.array([0.01 * self.steps, 0.9, 0.0])

    def reset(self, heading=0.0):
        self.steps = 0
        self.resets.append(heading)


def test_with_root_motion_every_frame_is_solved_and_the_root_located(live):
    s = live
    stubs = []

    def synthesis():
        stubs.append(RootStub(s.package))
        return stubs[-1]

    s.writers.append(Writer())
    session = LiveSession(s.session.source, synthesis, s.rig, lambda obj: (s.retargeter,
                                                                           s.writers[-1]),
                          clock=s.clock)
    session.start()
    assert session.tick() and stubs[0].steps == 1
    s.clock.now += 3 / 60.0  # frames 1 and 2 solved unseen, 3 shown
    assert session.tick() and stubs[0].steps == 4
    location = s.writers[-1].writes[-1][2]
    assert np.allclose(location, s.retargeter.root_locations([0.04, 0.9, 0.0])[0])
    assert session.stats.frames_stepped == 2 and session.stats.frames_skipped == 2
    session.back_to_origin()
    assert stubs[0].resets == [0.0] and stubs[0].steps == 0
    s.clock.now += 1 / 60.0 + 1e-5
    assert session.tick() and stubs[0].steps == 1
    assert np.allclose(s.writers[-1].writes[-1][2],
                       s.retargeter.root_locations([0.01, 0.9, 0.0])[0])
    session.stop()


def test_a_whole_take_as_live_is_the_step_loop(live):
    poses, roots = solve_whole_take(live.package, live.recording.frames, causal=True)
    reference = PoseSynthesis(live.package)
    steps = [reference.step(frame) for frame in live.recording.frames]
    assert np.allclose(poses, [pose for pose, _ in steps], atol=1e-12)
    assert (roots is None) == (not ROOT_MOTION)
    if not (ROOT_MOTION or OFFLINE_SOLVE):  # until they land, every solve is the live one
        offline, _ = solve_whole_take(live.package, live.recording.frames)
        assert np.array_equal(offline, poses)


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
    poses, roots = PoseSynthesis(s.package).run(written.frames)  # Bake of the take's CSV
    expected = s.retargeter.local_rotations(poses)
    assert np.all(np.abs(quat.dots(take.rotations, expected)) > 1 - 1e-6)
    assert take.action_name == "LiveTake" and take.start_frame == 10 and take.scene_fps == 60.0
    assert (take.locations is None) == (roots is None) == (not ROOT_MOTION)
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
    reference = PoseSynthesis(live.package)
    expected = np.array([reference.step(frame)[0] for frame in live.recording.frames])
    assert np.allclose(synthesis.poses, expected, atol=1e-12)
    assert np.allclose(synthesis.times, live.recording.times)
    assert (synthesis.root_positions is None) == (not ROOT_MOTION)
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
    expected, _ = PoseSynthesis(package).run(frames)
    assert np.allclose(synthesis.poses, expected, atol=1e-12)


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


@pytest.mark.skipif(not ROOT_MOTION, reason="the core has no root motion yet (branch root)")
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
        poses, roots = solve_whole_take(package, frames, causal=causal)
        locations = retargeter.root_locations(roots)  # rest identity: the armature's frame
        walked = np.linalg.norm(roots[-1, [0, 2]] - roots[0, [0, 2]])
        assert walked > 2.0  # 07_01 walks 3.6 m
        moved = locations[-1] - locations[0]
        assert np.hypot(moved[0], moved[1]) == pytest.approx(2.0 * walked, rel=1e-9)
        assert np.allclose(locations, 2.0 * core_to_blender(roots) - 2.0 * heads[0])  # Z up
    _, still = solve_whole_take(package, frames, in_place=True)
    assert np.all(still[:, [0, 2]] == 0.0)
