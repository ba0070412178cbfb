"""A training as a host program (the Blender add-on) follows it: the job in a child process
(:class:`~.process.TrainingProcess`) with its progress as a fraction and one line (per take
read, per stage, per epoch of a network) and its elapsed time, read without blocking."""

import os
import time
from pathlib import Path

from .job import STAGES, TrainingSpec
from .process import TrainingProcess

#: Shares of the progress bar per stage when the caller knows none better: reading the takes
#: (building the database), fitting the model; saving takes the rest.
DEFAULT_SHARES = {STAGES[0]: 0.3, STAGES[1]: 0.7}


def _input_paths(inputs):
    """``inputs`` (one path or several) as a list of path strings."""
    if isinstance(inputs, (str, os.PathLike)):
        return [os.fspath(inputs)]
    return [os.fspath(path) for path in inputs]


def stage_shares(stage_seconds):
    """Progress-bar shares of the stages from their measured times ``{stage: s}`` (as the
    extension's build records them), or :data:`DEFAULT_SHARES` without them."""
    total = sum(stage_seconds.get(stage, 0.0) for stage in DEFAULT_SHARES) if stage_seconds \
        else 0.0
    if total <= 0.0:
        return dict(DEFAULT_SHARES)
    return {stage: stage_seconds.get(stage, 0.0) / total for stage in DEFAULT_SHARES}


class TrainingJob(TrainingProcess):
    """Train ``method`` with ``params`` on ``inputs`` and save the model to ``output_path``, in a
    child process (see :class:`~.process.TrainingProcess`: ``start``, ``cancel``, ``stage``,
    ``step``, ``error``, ``cancelled``, ``process``).

    ``inputs``: a database file (``.npz``), or BVH files and folders (one path or a list; then a
    database is built with the sensor simulation seeded by ``seed``). ``shares``: the progress
    bar's share of each stage (:func:`stage_shares`; default :data:`DEFAULT_SHARES`).
    ``replace``: an existing ``output_path`` may be replaced (the user agreed); without it the
    job's schema refuses one (:class:`~.job.TrainingSpec`).
    """

    def __init__(self, inputs, method, params, output_path, seed=0, shares=None,
                 replace=False):
        inputs = _input_paths(inputs)
        if not inputs:
            raise ValueError("no training data given")
        super().__init__(TrainingSpec(inputs=inputs, method=method, output=str(Path(output_path)),
                                      params=dict(params), seed=int(seed),
                                      replace=bool(replace)))
        self.shares = dict(shares or DEFAULT_SHARES)
        self.started_at = None

    def start(self):
        """Start the child (see TrainingProcess) and its clock."""
        self.started_at = time.monotonic()
        super().start()

    @property
    def elapsed_s(self):
        """Seconds since :meth:`start` (0 before)."""
        return 0.0 if self.started_at is None else time.monotonic() - self.started_at

    @property
    def output_path(self):
        """The model file the child writes, as a Path."""
        return Path(self.spec.output)

    @property
    def inputs(self):
        """The training data, as Paths."""
        return [Path(path) for path in self.spec.inputs]

    @property
    def method(self):
        return self.spec.method

    @property
    def params(self):
        return self.spec.params

    def poll(self):
        """``(finished, fraction done 0..1, what is happening)`` without blocking.

        While the takes are read the fraction grows per take through the reading share; while
        the model is fitted it grows per step the fit counts (a network's epochs) through the
        fitting share, and the line names the step; saving and done are at 1.
        """
        reading, fitting = self.shares[STAGES[0]], self.shares[STAGES[1]]
        stage = self.stage
        if stage == STAGES[0]:
            done, total, item = self.takes
            fraction = reading * done / total if total else 0.0
            text = stage if not total else (f"{stage}: {done}/{total} takes"
                                            + (f" ({item})" if item else ""))
        elif stage == STAGES[1]:
            what, done, total = self.step
            fraction = reading + (fitting * done / total if total else 0.0)
            text = f"{stage} ({self.method})" + (f": {what}" if what else "")
        else:
            fraction, text = 1.0, stage
        return self.finished, min(fraction, 1.0), text
