"""Solving a recorded take: the one entry point of every consumer of whole takes (``synthesize``,
``evaluate``, the batch script, the add-on's bake).

:func:`solve_take` gives a take's poses either by the offline solve, which looks ahead over the
whole take (:mod:`.methods.offline`; the default for the methods that have one: ``guided``,
``parts``, ``match``), or exactly as Live gives them (``causal=True``: the model's synthesizer
run frame by frame, bit for bit the live loop). Numpy only.
"""

from dataclasses import dataclass

import numpy as np

#: ``TakeSolution.solve`` of each kind of solve.
OFFLINE, CAUSAL = "offline", "causal"


@dataclass
class TakeSolution:
    """What :func:`solve_take` gives: ``poses (n, 4K) float64`` unit quaternions (the model's
    joints in order, each joint in the previous frame's hemisphere); ``matched``: per matcher
    part, trunk first, a :class:`~.methods.tracks.MatchedFrames` (the database rows each frame
    blends and their weights; offline only, None for the causal solve, whose live matcher
    reports its own); ``solve``: :data:`OFFLINE` or :data:`CAUSAL`; ``method``: the model's
    method name."""

    poses: np.ndarray
    matched: list
    solve: str
    method: str

    @property
    def causal(self):
        """Whether ``poses`` are exactly the live loop's."""
        return self.solve == CAUSAL


def solve_take(package, frames, causal=False, progress=None):
    """Solve one take of sensor frames ``frames (n, C)`` g (the model's layout, mounts already
    applied) with the model of ``package`` -> :class:`TakeSolution`.

    ``causal=False``: the offline solve when the method has one, else its causal synthesizer
    (``solution.solve`` says which); ``causal=True``: a fresh synthesizer's ``run``, bit for
    bit what Live gives. ``progress``: a callable given the fraction done (0..1) now and then.
    """
    from .methods.registry import method_of

    model = package.model
    frames = np.asarray(frames)
    if frames.ndim != 2 or frames.shape[1] != model.n_channels_:
        raise ValueError(f"expected sensor frames (n, {model.n_channels_}), got {frames.shape}")
    solver = None if causal else model.offline_solver()
    if solver is None:
        poses = _causal_poses(model, frames, progress)
        return TakeSolution(poses, None, CAUSAL, method_of(model))
    if len(frames) == 0:
        poses, matched = np.empty((0, model.n_outputs_)), []
    else:
        poses, matched = solver.solve(frames, progress)
    if progress is not None:
        progress(1.0)
    return TakeSolution(poses, matched, OFFLINE, method_of(model))


def solve_kind(model, causal=False):
    """What :func:`solve_take` does for ``model``: :data:`CAUSAL` (asked for, or a method
    without an offline solve) or :data:`OFFLINE`."""
    return CAUSAL if causal or model.offline_solver() is None else OFFLINE


def _causal_poses(model, frames, progress, chunk=1000):
    """A fresh synthesizer's poses of ``frames``, ``chunk`` frames at a time between progress
    reports (``run_chunks``: the same numbers as ``run`` and the step loop)."""
    synthesizer = model.synthesizer()
    if progress is None:
        return synthesizer.run(frames)
    poses = np.empty((len(frames), model.n_outputs_))
    for start, chunk_poses in synthesizer.run_chunks(frames, chunk):
        poses[start:start + len(chunk_poses)] = chunk_poses
        progress((start + len(chunk_poses)) / max(1, len(frames)))
    return poses
