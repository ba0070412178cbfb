"""The model's synthesis as a host program (the Blender add-on) runs it: a frame at a time for
a live session, or a whole take in a child process while the host keeps drawing, with its
progress and a way to cancel. Either way a pose per sensor frame and the root's position (the
core's root motion: :class:`~mocap_core.root_motion.RootMotionSynthesizer` live,
:func:`~mocap_core.root_motion.synthesize_take` for a take).

A whole take runs in another Python interpreter (``python -m mocap_core.host_synthesis``),
not on a thread of the host: a thread synthesizing in Python shares the host's interpreter
lock, and Blender's drawing, which calls Python for every panel, then waited seconds for its
turns. The protocol is :mod:`~mocap_core.child_process`'s: the :class:`TakeJob` as one JSON
line on the child's stdin, kept open (closing it stops the child); the child writes
``{"frames": n}`` once the take is made, ``{"fraction": f}`` as it goes and ``{"done": true}``
at the end, the take's times, poses and root positions in an ``.npz``.
"""

import json
import os
import shutil
import sys
import tempfile
from dataclasses import asdict, dataclass

import numpy as np

from .child_process import ChildProcess, stop_with_parent, teller
from .root_motion import RootMotionSynthesizer, synthesize_take

#: The module the child runs, by its top-level name.
CHILD_MODULE = "mocap_core.host_synthesis"


def synthesis_of(package, in_place=False):
    """A callable making a fresh live synthesis of ``package``: the core's
    :class:`~mocap_core.root_motion.RootMotionSynthesizer` (the root's travel from the origin
    facing +Z; ``in_place``: over the origin, its height and heading still solved), a live
    session's own and one per recorded take."""
    return lambda: RootMotionSynthesizer(package, in_place=bool(in_place))


@dataclass
class TakeJob:
    """A whole take to synthesize: the ``model`` file; the take, a ``sensor_file`` (a sensor
    CSV) or a ``bvh`` take simulated with ``seed`` through ``layout`` (a sensor layout's JSON;
    None: the model's); ``mounts`` (a mounts file's JSON, applied to the readings; None: as
    they are); the ``output`` ``.npz`` the child writes; ``causal`` (solved as Live solves it,
    not offline) and ``in_place`` (the root over the origin): as
    :func:`~mocap_core.root_motion.synthesize_take` takes them."""

    model: str
    output: str
    sensor_file: str = None
    bvh: str = None
    seed: int = 0
    layout: str = None
    mounts: str = None
    causal: bool = False
    in_place: bool = False

    def to_line(self):
        return json.dumps(asdict(self)) + "\n"

    @classmethod
    def from_line(cls, line):
        return cls(**json.loads(line))


def take_frames(job, package):
    """``(times (n,) s, frames (n, C) g)`` of ``job``'s take in ``package``'s layout, the
    mounts applied."""
    from .mounts import Mounts, apply_mounts
    from .sensorfile import read_sensor_csv

    if job.sensor_file is not None:
        recording = read_sensor_csv(job.sensor_file, layout=package.layout)
        times, frames = recording.times, recording.frames
    else:
        from .build import read_take
        from .sensing.ideal import simulate_readings
        from .sensing.layout import SensorLayout

        layout = package.layout if job.layout is None else \
            SensorLayout.from_json(job.layout, "the take's layout")
        motion, _ = read_take(job.bvh)
        frames = simulate_readings(motion, layout, seed=job.seed, fps=package.fps)
        times = np.arange(len(frames)) / package.fps
    mounts = None if job.mounts is None else Mounts.from_json(job.mounts, "the take's mounts")
    return np.asarray(times, dtype=np.float64), apply_mounts(frames, package.layout, mounts)


def run_job(job, tell):
    """The child's work: ``job``'s take solved (the core's
    :func:`~mocap_core.root_motion.synthesize_take`), ``tell(message)`` told its progress, the
    result written to ``job.output`` (``times``, ``poses``, ``root_positions``)."""
    from .errors import MocapError
    from .modelfile import load_model
    from .npzfile import write_npz

    package = load_model(job.model)
    times, frames = take_frames(job, package)
    if len(times) == 0:
        raise MocapError("the take has no frames")
    tell({"frames": len(times)})
    track = synthesize_take(package, frames, in_place=job.in_place, causal=job.causal,
                            progress=lambda done: tell({"fraction": done}))
    write_npz(job.output, {"times": times, "poses": track.poses,
                           "root_positions": track.root_positions})
    tell({"done": True})


class TakeSynthesis(ChildProcess):
    """A whole take's synthesis (a :class:`TakeJob` without its ``output``: ``model`` and the
    take) in a child process (:class:`~mocap_core.child_process.ChildProcess`).

    Read without blocking: ``fraction`` done (0..1; 0 while the take is made), ``n_frames``
    (once the take is made), ``finished``, and once finished ``times (n,)`` s, ``poses (n, 4K)``,
    ``root_positions (n, 3)`` m, ``error`` (one line, or None) and ``cancelled``.
    :meth:`cancel` stops the child and waits for it.
    """

    module = CHILD_MODULE
    noun = "synthesis"

    def __init__(self, model, **take):
        self._folder = tempfile.mkdtemp(prefix="mocap-take-")
        super().__init__(TakeJob(model=str(model), output=os.path.join(self._folder, "take.npz"),
                                 **take))
        self.fraction = 0.0
        self.n_frames = 0
        self.times = self.poses = self.root_positions = None
        self._done = False

    def receive(self, message):
        if "frames" in message:
            self.n_frames = int(message["frames"])
        elif "fraction" in message:
            self.fraction = float(message["fraction"])
        elif message.get("done"):
            self._done = True

    def succeeded(self):
        return self._done

    def completed(self):
        """Read the take's result and remove the child's folder."""
        with np.load(self.spec.output) as arrays:
            self.times = np.array(arrays["times"])
            self.poses = np.array(arrays["poses"])
            self.root_positions = np.array(arrays["root_positions"])
        self.fraction = 1.0

    def _read(self):
        try:
            super()._read()
        finally:
            shutil.rmtree(self._folder, ignore_errors=True)


def main():
    """The child: read the job from stdin's first line, synthesize, exit as a command does."""
    from .errors import guarded

    job = TakeJob.from_line(sys.stdin.readline())
    stop_with_parent()
    return guarded(run_job, job, teller(sys.stdout))


if __name__ == "__main__":
    sys.exit(main())
