"""Benchmark of the add-on's hot paths, printing figures (targets: live tick <= 2 ms median,
baking 10,000 frames onto 22 bones <= 2 s).

    python scripts/bench_addon.py [--model MODEL.npz | --method lle --takes 6] [--ticks 600]

Without ``--model`` a model of ``--method`` is trained on the ``--takes`` shortest embedded CMU
takes (the training time is printed, not counted). The rig is the model's own skeleton as an
armature, every predicted joint mapped. Live tick: ``LiveSession.tick()`` against a
ReplaySource whose clock advances one 60 Hz frame per tick (newest frame, synthesize,
retarget, ``foreach_set``). Live tick while recording: the same with a take being recorded
and ``--backlog`` new frames per tick (an interface drawing at 60 / backlog Hz), the ticks paced
in real time so the recording thread keeps up; beside it, what synthesizing that backlog on the
main thread costs (what the tick did before recording moved to its own thread). Bake:
``bake.bake_frames`` of 10,000 sensor frames (the take's frames repeated), split into synthesis
and retarget + keying on whole frames; and the Bake operator's way, the synthesis in a child
process (``TakeSynthesis``) while the main thread wakes every 10 ms as Blender's event loop
does: the longest the main thread waited for its turn (what a redraw would have waited).
"""

import argparse
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from repo_package import import_repository_package


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, default=None, help="model file to benchmark")
    parser.add_argument("--method", default=None, help="method to train without --model "
                        "(default: the product's default method)")
    parser.add_argument("--takes", type=int, default=6, help="embedded takes to train on")
    parser.add_argument("--ticks", type=int, default=600, help="live ticks to time")
    parser.add_argument("--bake-frames", type=int, default=10_000, help="frames to bake")
    parser.add_argument("--record-ticks", type=int, default=200,
                        help="live ticks to time while recording")
    parser.add_argument("--backlog", type=int, default=5,
                        help="new frames per tick while recording")
    return parser.parse_args(argv)


def trained_package(args, folder):
    """The model package to benchmark, its file, and the sensor CSV of a take it was not
    trained on."""
    from lowcost_mocap.mocap_core import (DEFAULT_METHOD, build_database, cmu_index,
                                          fit_package, load_model, read_take, save_model,
                                          simulate_readings, write_sensor_csv)

    takes = [info.path for info in sorted(cmu_index(), key=lambda info: info.frames)]
    model_path = args.model
    if model_path is None:
        started = time.perf_counter()
        database = build_database(takes[:args.takes], progress=False)
        model_path = folder / "bench-model.npz"
        method = args.method or DEFAULT_METHOD
        save_model(model_path, fit_package(method, database))
        print(f"trained {method} on {args.takes} takes ({database.n_frames} frames) in "
              f"{time.perf_counter() - started:.1f} s")
    package = load_model(model_path)
    motion, _ = read_take(takes[args.takes + 2])
    frames = simulate_readings(motion, package.layout, seed=7, fps=60.0)
    replay = np.resize(frames, (max(args.ticks, args.record_ticks * args.backlog) + 1,
                                frames.shape[1]))
    csv_path = folder / "bench-take.csv"
    write_sensor_csv(csv_path, np.arange(len(replay)) / 60.0, replay, package.layout.names)
    return package, model_path, csv_path, frames


class StepClock:
    """A clock (s) that the benchmark advances by hand."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def bench_live(package, csv_path, obj, bone_map, ticks):
    """Median and 95th percentile of ``LiveSession.tick()`` in ms, one new frame per tick
    (the replay at ``csv_path`` holds at least ``ticks`` frames)."""
    from lowcost_mocap.addon.rig import RigHandle, rig_setup
    from lowcost_mocap.mocap_core import LiveSession, ReplaySource, synthesis_of

    clock = StepClock()
    source = ReplaySource(str(csv_path), layout=package.layout, realtime=True, clock=clock)
    session = LiveSession(source, synthesis_of(package), RigHandle(obj),
                          rig_setup(package, bone_map))
    session.start()
    durations = []
    for tick in range(ticks):
        started = time.perf_counter()
        shown = session.tick()
        durations.append(time.perf_counter() - started)
        assert shown, "the replay gave no new frame"
        clock.now = (tick + 1) / 60.0 + 1e-6  # the next frame's time (CSV times to 1 us)
    session.stop()
    durations_ms = np.array(durations) * 1000.0
    return statistics.median(durations_ms), float(np.percentile(durations_ms, 95)), \
        len(session.retargeter.bone_names)


def bench_live_recording(package, csv_path, obj, bone_map, ticks, backlog, folder, record=True):
    """``LiveSession.tick()`` while recording (or not, ``record``: the baseline), ``backlog``
    new frames per tick, paced in real time: its median, 95th percentile and maximum in ms, and
    the median ms of synthesizing and retargeting such a backlog on the main thread."""
    from lowcost_mocap.addon.rig import RigHandle, rig_setup
    from lowcost_mocap.mocap_core import LiveSession, ReplaySource, synthesis_of

    clock = StepClock()
    source = ReplaySource(str(csv_path), layout=package.layout, realtime=True, clock=clock)
    session = LiveSession(source, synthesis_of(package), RigHandle(obj),
                          rig_setup(package, bone_map))
    session.start()
    session.tick()
    if record:
        (folder / "bench-recording.csv").unlink(missing_ok=True)
        session.start_recording(folder / "bench-recording.csv", "BenchRecording", 60.0, 1)
    durations = []
    for tick in range(ticks):
        clock.now = (tick + 1) * backlog / 60.0 + 1e-6
        started = time.perf_counter()
        session.tick()
        durations.append(time.perf_counter() - started)
        time.sleep(max(backlog / 60.0 - durations[-1], 0.0))
    session.stop_recording()  # None when not recording
    values = np.stack([f.values for f in source.frames_after(-1)[:ticks * backlog]])
    session.stop()
    synthesizer, retargeter = package.model.synthesizer(), session.retargeter
    main_thread = []
    for tick in range(ticks):
        started = time.perf_counter()
        retargeter.local_rotations(synthesizer.run(values[tick * backlog:(tick + 1) * backlog]))
        main_thread.append(time.perf_counter() - started)
    durations_ms = np.array(durations) * 1000.0
    return (statistics.median(durations_ms), float(np.percentile(durations_ms, 95)),
            float(durations_ms.max()), statistics.median(main_thread) * 1000.0)


def bench_tick_parts(package, frames, obj, bone_map, ticks):
    """Median ms of the tick's parts: synthesizer step, retarget, pose write."""
    from lowcost_mocap.addon.rig import PoseWriter, retargeter_for

    synthesizer = package.model.synthesizer()
    retargeter = retargeter_for(obj, package, bone_map)
    writer = PoseWriter(obj, retargeter.bone_names)
    parts = {"synthesize": [], "retarget": [], "write": []}
    for tick in range(ticks):
        started = time.perf_counter()
        pose = synthesizer.step(frames[tick % len(frames)])
        synthesized = time.perf_counter()
        rotations = retargeter.local_rotations(pose)[0]
        retargeted = time.perf_counter()
        writer.write(obj, rotations)
        written = time.perf_counter()
        parts["synthesize"].append(synthesized - started)
        parts["retarget"].append(retargeted - synthesized)
        parts["write"].append(written - retargeted)
    return {name: statistics.median(values) * 1000.0 for name, values in parts.items()}


def bench_bake(package, frames, obj, bone_map, n_frames):
    """Seconds to bake ``n_frames`` sensor frames: (total, synthesis, retarget + keys, bones
    keyed)."""
    from lowcost_mocap.addon import bake, keying
    from lowcost_mocap.addon.rig import retargeter_for
    from lowcost_mocap.mocap_core import synthesize_take

    repeated = np.resize(frames, (n_frames, frames.shape[1])).astype(np.float32)
    times = np.arange(n_frames) / 60.0
    retargeter = retargeter_for(obj, package, bone_map)
    started = time.perf_counter()
    action = bake.bake_frames(obj, package, retargeter, times, repeated, "BenchTake", 1, 24.0)
    total = time.perf_counter() - started
    started = time.perf_counter()
    track = synthesize_take(package, repeated)
    synthesis = time.perf_counter() - started
    started = time.perf_counter()
    keys = bake.take_keys(retargeter, times, track.poses, track.root_positions, 1, 24.0)
    bake.key_synthesized(obj, retargeter, keys, "BenchTake2")
    keying_s = time.perf_counter() - started
    return total, synthesis, keying_s, len(keying.action_fcurves(action)) // 4


#: How often the stand-in event loop wakes during the background bake, s (Blender's timers and
#: redraws come about this often).
LOOP_INTERVAL_S = 0.01


def bench_background_bake(model_path, frames, layout, n_frames, folder):
    """The Bake operator's synthesis in its child process while the main thread wakes every
    :data:`LOOP_INTERVAL_S`: ``(seconds, longest wait of the main thread ms, wakes/s)``."""
    from lowcost_mocap.mocap_core import TakeSynthesis, write_sensor_csv

    repeated = np.resize(frames, (n_frames, frames.shape[1])).astype(np.float32)
    csv_path = folder / "bench-bake.csv"
    write_sensor_csv(csv_path, np.arange(n_frames) / 60.0, repeated, layout.names)
    started = time.perf_counter()
    synthesis = TakeSynthesis(model_path, sensor_file=str(csv_path)).start()
    last, longest, wakes = started, 0.0, 0
    while not synthesis.finished:
        time.sleep(LOOP_INTERVAL_S)
        now = time.perf_counter()
        longest, last, wakes = max(longest, now - last - LOOP_INTERVAL_S), now, wakes + 1
    seconds = time.perf_counter() - started
    assert synthesis.error is None, synthesis.error
    return seconds, longest * 1000.0, wakes / seconds


def main(argv=None):
    args = parse_args(sys.argv[1:] if argv is None else argv)
    import_repository_package()
    folder = Path(tempfile.mkdtemp(prefix="mocap-bench-"))
    import bpy

    from lowcost_mocap.addon import rig
    from lowcost_mocap.mocap_core import BoneMap

    package, model_path, csv_path, frames = trained_package(args, folder)
    bpy.ops.wm.read_homefile(use_empty=True)
    obj = rig.build_armature(package.skeleton, "BenchRig", bpy.context.scene.collection)
    bone_map = BoneMap.identity(package.joint_names)
    print(f"bpy {bpy.app.version_string}, model {package.method}, "
          f"{len(package.joint_names)} joints, {len(package.layout.names)} sensors")
    median, p95, n_bones = bench_live(package, csv_path, obj, bone_map, args.ticks)
    print(f"live tick ({n_bones} bones, {args.ticks} ticks): median {median:.3f} ms, "
          f"95th percentile {p95:.3f} ms (target <= 2 ms median)")
    for record in (False, True):
        median, p95, longest, before = bench_live_recording(
            package, csv_path, obj, bone_map, args.record_ticks, args.backlog, folder, record)
        print(f"live tick {'while recording' if record else 'paced, not recording'}, "
              f"{args.backlog} new frames per tick: median {median:.3f} ms, 95th percentile "
              f"{p95:.3f} ms, max {longest:.3f} ms")
    print(f"  the backlog synthesized on the main thread instead (before): median {before:.3f} "
          "ms more per tick")
    parts = bench_tick_parts(package, frames, obj, bone_map, args.ticks)
    print("  tick parts (median ms): " + ", ".join(f"{k} {v:.3f}" for k, v in parts.items()))
    total, synthesis, keys, keyed = bench_bake(package, frames, obj, bone_map, args.bake_frames)
    print(f"bake {args.bake_frames} frames onto {keyed} bones: {total:.2f} s "
          f"(synthesis {synthesis:.2f} s, retarget + whole-frame keys {keys:.2f} s; target "
          "<= 2 s)")
    seconds, longest, rate = bench_background_bake(model_path, frames, package.layout,
                                                   args.bake_frames, folder)
    print(f"bake's synthesis in its child process: {seconds:.2f} s; the main thread woke "
          f"{rate:.0f} times/s (asked {1 / LOOP_INTERVAL_S:.0f}), waited at most {longest:.0f} ms "
          "for its turn")
    shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
