"""The model's synthesis as a host program (the Blender add-on) runs it: a frame at a time for
a live session, or a whole take in a child process while the host keeps drawing, with its
progress and a way to cancel. Either way a pose per sensor frame and the root's position (None
while the model's root stays in place).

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

from importlib.util import find_spec

from .child_process import ChildProcess, stop_with_parent, teller

#: Frames synthesized between two progress reports of a whole take.
CHUNK_FRAMES = 250
#: The module the child runs, by its top-level name.
CHILD_MODULE = "mocap_core.host_synthesis"
#: Whether the core has root motion (``root_motion``: the root's travel, height and heading,
#: the feet locked) and the offline solve of a whole take (``solve``: looking ahead). Each
#: arrives from its own branch; until then the root stays in place and a take is solved as
#: Live solves it. (Once both are on main these are always True.)
ROOT_MOTION = find_spec(f"{__package__}.root_motion") is not None
OFFLINE_SOLVE = find_spec(f"{__package__}.solve") is not None


class PoseSynthesis:
    """One synthesis run of ``package``'s model as Live runs it (causal): :meth:`step` a frame
    at a time, :meth:`run` a take at once, each giving the poses and the root positions (None:
    the root is not moved). With root motion in the core (:data:`ROOT_MOTION`) the root moves
    (``in_place``: it stays over the origin, its height and heading still solved) and every
    frame must be stepped (:attr:`moves_root`). A fresh one starts from no history, at the
    origin facing +Z."""

    def __init__(self, package, in_place=False):
        self.package = package
        self.in_place = bool(in_place)
        if ROOT_MOTION:
            from .root_motion import RootMotionSynthesizer

            self._root = RootMotionSynthesizer(package, in_place=self.in_place)
            self.synthesizer = self._root.synthesizer
        else:
            self._root = None
            self.synthesizer = package.model.synthesizer()

    @property
    def moves_root(self):
        """True when the root is solved: each frame then counts (a skipped one is travel
        lost), so a live session steps every frame and shows the newest."""
        return self._root is not None

    def step(self, c):
        """``(pose (4K,), root position (3,) m or None)`` of one sensor frame ``c (C,)`` g."""
        if self._root is None:
            return self.synthesizer.step(c), None
        frame = self._root.step(c)
        return frame.pose, frame.root_position

    def reset(self, heading=0.0):
        """Back to the origin facing ``heading`` (rad from +Z towards +X), the history
        forgotten (the root's solver and the model's synthesizer start afresh)."""
        if self._root is not None:
            self._root.reset(heading=heading)
        else:
            self.synthesizer = self.package.model.synthesizer()

    def run(self, frames, progress=None):
        """``(poses (n, 4K), root positions (n, 3) m or None)`` of ``frames (n, C)`` g, as
        :meth:`step` would give them frame by frame; ``progress(fraction)`` (optional) is
        called after every :data:`CHUNK_FRAMES` frames (the synthesizer's ``run_chunks``; with
        root motion, at the end)."""
        frames = np.asarray(frames, dtype=np.float32)
        if self._root is not None:
            track = self._root.run(frames, causal=True)
            if progress is not None:
                progress(1.0)
            return np.asarray(track.poses), np.asarray(track.root_positions)
        poses = np.empty((len(frames), self.synthesizer.model.n_outputs_))
        for start, chunk in self.synthesizer.run_chunks(frames, CHUNK_FRAMES):
            poses[start:start + len(chunk)] = chunk
            if progress is not None:
                progress((start + len(chunk)) / len(frames))
        return poses, None


def synthesis_of(package, in_place=False):
    """A callable making a fresh :class:`PoseSynthesis` of ``package`` (a session's own, and
    one per recorded take)."""
    return lambda: PoseSynthesis(package, in_place)


def solve_whole_take(package, frames, in_place=False, causal=False, progress=None):
    """``(poses (n, 4K), root positions (n, 3) m or None)`` of one take's ``frames (n, C)`` g
    (the model's layout, mounts applied), as Bake solves it: offline, looking ahead over the
    take where the core has that solve (:data:`OFFLINE_SOLVE`; ``causal``: exactly as Live
    gives it), with the root's motion where the core solves it (:data:`ROOT_MOTION`;
    ``in_place``: over the origin). ``progress(fraction)``: as far as the solve tells."""
    frames = np.asarray(frames, dtype=np.float32)
    if ROOT_MOTION and not causal:
        from .root_motion import synthesize_take

        track = synthesize_take(package, frames, in_place=bool(in_place), causal=False)
        if progress is not None:
            progress(1.0)
        return np.asarray(track.poses), np.asarray(track.root_positions)
    if OFFLINE_SOLVE and not causal:
        from .solve import solve_take

        return solve_take(package, frames, causal=False, progress=progress).poses, None
    return PoseSynthesis(package, in_place).run(frames, progress)


@dataclass
class TakeJob:
    """A whole take to synthesize: the ``model`` file; the take, a ``sensor_file`` (a sensor
    CSV) or a ``bvh`` take simulated with ``seed`` through ``layout`` (a sensor layout's JSON;
    None: the model's); ``mounts`` (a mounts file's JSON, applied to the readings; None: as
    they are); the ``output`` ``.npz`` the child writes; ``causal`` (solved as Live solves it,
    not offline) and ``in_place`` (the root over the origin): see :func:`solve_whole_take`."""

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
    """The child's work: ``job``'s take solved (:func:`solve_whole_take`), ``tell(message)``
    told its progress, the result written to ``job.output`` (``times``, ``poses`` and, when the root moves,
    ``root_positions``)."""
    from .errors import MocapError
    from .modelfile import load_model
    from .npzfile import write_npz

    package = load_model(job.model)
    times, frames = take_frames(job, package)
    if len(times) == 0:
        raise MocapError("the take has no frames")
    tell({"frames": len(times)})
    poses, roots = solve_whole_take(package, frames, job.in_place, job.causal,
                                    lambda done: tell({"fraction": done}))
    arrays = {"times": times, "poses": poses}
    if roots is not None:
        arrays["root_positions"] = roots
    write_npz(job.output, arrays)
    tell({"done": True})


class TakeSynthesis(ChildProcess):
    """A whole take's synthesis (a :class:`TakeJob` without its ``output``: ``model`` and the
    take) in a child process (:class:`~mocap_core.child_process.ChildProcess`).

    Read without blocking: ``fraction`` done (0..1; 0 while the take is made), ``n_frames``
    (once the take is made), ``finished``, and once finished ``times``, ``poses``,
    ``root_positions`` (None: in place), ``error`` (one line, or None) and ``cancelled``.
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
            self.root_positions = np.array(arrays["root_positions"]) \
                if "root_positions" in arrays.files else None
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
