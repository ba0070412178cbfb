"""Crash benchmark of ``devices record``: how much of a take a ``kill -9`` loses.

Usage::

    python scripts/bench_record_crash.py [--runs 20] [--seconds 90] [--work DIR] [--seed 0]

A sensor CSV of ``--seconds`` of synthetic motion at 60 Hz is replayed in real time by
``python -m mocap_core devices record --replay`` (the command's own code, in its own process);
after a random 1 to 4 s the process gets SIGKILL. The process prints the clock time at which
the replay started (``time.perf_counter``, the system's monotonic clock, shared with this
script), so the take's span at the kill is known exactly; the lost span is that minus the last
time in the file, which is read back with the program's own CSV reader (a torn last line is
dropped, as on any crash). Figures are printed, not asserted; the promise is at most 0.5 s.
"""

import argparse
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

#: The recording process: the command line of ``mocap_core``, with the replay's start time
#: printed first (``ReplaySource.start`` wrapped; nothing else changes).
CHILD = """
import runpy
import mocap_core

original_start = mocap_core.ReplaySource.start

def start(self):
    result = original_start(self)
    print(f"started {self._started_at!r}", flush=True)
    return result

mocap_core.ReplaySource.start = start
runpy.run_module("mocap_core", run_name="__main__")
"""


def write_replay(path, seconds):
    """A sensor CSV of ``seconds`` s at 60 Hz: slow sinusoids in g on the default layout."""
    from mocap_core import SensorLayout, write_sensor_csv

    layout = SensorLayout.default()
    times = np.arange(int(seconds * 60)) / 60.0
    phases = np.linspace(0, np.pi, layout.n_channels)
    frames = np.sin(2 * np.pi * 0.5 * times[:, None] + phases).astype(np.float32)
    write_sensor_csv(path, times, frames, layout.names, overwrite=True)


def one_run(replay, out, delay):
    """Record ``replay`` to ``out``, SIGKILL it ``delay`` s after the replay started ->
    ``(span at the kill s, last time in the file s, frames in the file)``."""
    from mocap_core import read_sensor_csv

    out.unlink(missing_ok=True)
    process = subprocess.Popen([sys.executable, "-c", CHILD, "devices", "record", "--replay",
                                str(replay), "-o", str(out)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = process.stdout.readline()
    if not line.startswith("started "):
        process.kill()
        raise RuntimeError(f"the recorder did not start: {line!r} {process.stderr.read()}")
    started = float(line.split()[1])
    time.sleep(max(0.0, started + delay - time.perf_counter()))
    killed = time.perf_counter()
    process.send_signal(signal.SIGKILL)
    process.communicate()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a torn last line is dropped, with a warning
        recording = read_sensor_csv(out)
    last = float(recording.times[-1]) if recording.n_frames else 0.0
    return killed - started, last, recording.n_frames


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--seconds", type=float, default=90.0, help="length of the replay")
    parser.add_argument("--work", type=Path, default=None, help="folder for the files")
    parser.add_argument("--seed", type=int, default=0, help="seed of the kill delays")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="record-crash-"))
    work.mkdir(parents=True, exist_ok=True)
    replay = work / "replay.csv"
    write_replay(replay, args.seconds)
    delays = np.random.default_rng(args.seed).uniform(1.0, 4.0, args.runs)
    lost = []
    print(f"{'run':>3} {'killed at s':>11} {'last row s':>10} {'frames':>6} {'lost s':>7}")
    for run, delay in enumerate(delays, 1):
        span, last, frames = one_run(replay, work / "take.csv", delay)
        lost.append(span - last)
        print(f"{run:3d} {span:11.3f} {last:10.3f} {frames:6d} {span - last:7.3f}")
    lost = np.array(lost)
    print(f"lost span over {args.runs} kill -9: median {np.median(lost):.3f} s, "
          f"mean {lost.mean():.3f} s, max {lost.max():.3f} s (promise: at most 0.5 s)")


if __name__ == "__main__":
    main()
