"""Training in a child process, so Blender's interface stays responsive and a training can be
cancelled.

:class:`TrainingJob` runs the core's one training path (build or load a database, fit a model of
the chosen method, write the model file) in another Python interpreter
(:class:`~mocap_core.training.process.TrainingProcess`; it never imports bpy). The Train
operators start it and poll :meth:`TrainingJob.poll` from a timer on the main thread; the child
tells each take it reads, so the progress moves per take, not only per stage.
"""

import os
from pathlib import Path

from ..mocap_core import METHODS
from ..mocap_core.training.job import STAGES, TrainingSpec
from ..mocap_core.training.process import TrainingProcess

#: Share of the progress bar for reading the takes (building the database); fitting the model
#: takes the rest. Measured on the embedded data (42 takes, 16,914 frames, lle, 2 cores):
#: 5.6 s reading, 3.9 s fitting, saving a few ms.
READ_SHARE = 0.6


#: Suffix of the toggle that stands for None beside an optional integer's field.
NONE_SUFFIX = "_none"


def none_toggle(option):
    """The name of the panel's toggle standing for None beside ``option``'s field (a registry
    Option; an optional integer, e.g. "Auto (BIC)" beside Clusters), or None if it has none."""
    param = option.param
    return option.name + NONE_SUFFIX if param.optional and param.kind is int else None


def panel_params(method, fields):
    """The training parameters of ``method`` from its panel fields: ``{name: value}`` of the
    fields the user set (``fields.is_property_set``; the others keep the model's defaults
    exactly), each of ``method``'s own exposed parameters only. Where a None toggle was set it
    decides (on: None, off: the number); a number set with its toggle untouched is used as
    given, 0 meaning None (how files of earlier versions stored None)."""
    params = {}
    for option in METHODS[method].options():
        toggle = none_toggle(option)
        value = getattr(fields, option.name)
        if toggle is not None and fields.is_property_set(toggle):
            params[option.name] = None if getattr(fields, toggle) else value
        elif fields.is_property_set(option.name):
            params[option.name] = None if toggle is not None and value == 0 else value
    return params


def _input_paths(inputs):
    """``inputs`` (one path or several) as a list of path strings."""
    if isinstance(inputs, (str, os.PathLike)):
        return [os.fspath(inputs)]
    return [os.fspath(path) for path in inputs]


class TrainingJob(TrainingProcess):
    """Train ``method`` with ``params`` on ``inputs`` and save the model to ``output_path``, in a
    child process (see :class:`~mocap_core.training.process.TrainingProcess`: ``start``,
    ``cancel``, ``stage``, ``error``, ``cancelled``, ``process``).

    ``inputs``: a database file (``.npz``), or BVH files and folders (one path or a list; then a
    database is built with the sensor simulation seeded by ``seed``). ``replace``: an existing
    ``output_path`` may be replaced (ask the user first); without it the job fails in one line.
    """

    def __init__(self, inputs, method, params, output_path, seed=0, replace=False):
        inputs = _input_paths(inputs)
        if not inputs:
            raise ValueError("no training data given")
        super().__init__(TrainingSpec(inputs=inputs, method=method, output=str(Path(output_path)),
                                      params=dict(params), seed=int(seed), replace=replace))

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

        While the takes are read the fraction grows per take up to :data:`READ_SHARE`; fitting
        is at :data:`READ_SHARE`; saving and done are at 1.
        """
        finished = self.finished
        stage = self.stage
        if stage == STAGES[0]:
            done, total, item = self.takes
            fraction = READ_SHARE * done / total if total else 0.0
            text = stage if not total else (f"{stage}: {done}/{total} takes"
                                            + (f" ({item})" if item else ""))
        else:
            fraction = READ_SHARE if stage == STAGES[1] else 1.0
            text = f"{stage} ({self.method})" if stage == STAGES[1] else stage
        return finished, fraction, text
