"""The training job: what to train (:class:`TrainingSpec`, sent as JSON), the one training path
(:func:`train`: build or load the database, :func:`~.fit.fit_package`,
:func:`~mocap_core.modelfile.save_model`) and the messages it sends on the way.

The protocol between the child (:mod:`.child`) and its parent (:mod:`.process`): the parent
writes the :class:`TrainingSpec` as one JSON line on the child's stdin and keeps stdin open;
when it closes (the parent cancelled, quit or died) the child stops, and an interrupted save
leaves no file behind (``fileio.replacing``). The child writes one JSON object a line on stdout
(:func:`message_line`): ``{"takes": [done, total, item]}`` per take read, ``{"stage": name}``
per stage (:data:`STAGES`). Anything else it writes (warnings, the one-line ``error:
<message>`` of :func:`~mocap_core.errors.guarded`, the last line of a traceback) is text
(:func:`read_message` gives None), passed on to the parent's stderr; the last text line is the
error of a failed training.
"""

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..build import build_database
from ..database import load_database
from ..modelfile import save_model
from .fit import fit_package

#: The stages of a training, in order.
STAGES = ("reading data", "fitting the model", "saving", "done")


@dataclass
class TrainingSpec:
    """What to train: ``method`` (a key of ``METHODS``) with ``params`` on ``inputs`` (a database
    ``.npz``, or BVH files and folders simulated with ``seed``), written to ``output``."""

    inputs: list
    method: str
    output: str
    params: dict = field(default_factory=dict)
    seed: int = 0

    @property
    def source(self):
        """What the model is trained on, for its metadata: the input, or the inputs' folder."""
        if len(self.inputs) == 1:
            return str(self.inputs[0])
        return os.path.commonpath([str(path) for path in self.inputs])

    def to_line(self):
        """The spec as the JSON line the parent writes on the child's stdin."""
        return json.dumps(asdict(self)) + "\n"

    @classmethod
    def from_line(cls, line):
        """The spec of the line :meth:`to_line` wrote."""
        return cls(**json.loads(line))


def train(spec, tell):
    """Run the training ``spec`` in this process, telling ``tell(message)`` each step (the
    messages of the protocol: ``{"takes": ...}``, ``{"stage": ...}``)."""
    inputs = [Path(path) for path in spec.inputs]
    tell({"stage": STAGES[0]})
    if len(inputs) == 1 and inputs[0].is_file() and inputs[0].suffix == ".npz":
        database = load_database(inputs[0])
    else:
        database = build_database(inputs, seed=spec.seed, progress=lambda done, total, item:
                                  tell({"takes": [done, total, item]}))
    tell({"stage": STAGES[1]})
    package = fit_package(spec.method, database, source=spec.source, **spec.params)
    tell({"stage": STAGES[2]})
    save_model(spec.output, package)
    tell({"stage": STAGES[3]})


def read_message(line):
    """The protocol message (a dict) of one line of the child's output, or None for text."""
    if not line.startswith("{"):
        return None
    try:
        message = json.loads(line)
    except ValueError:
        return None
    return message if isinstance(message, dict) else None


def message_line(message):
    """One protocol ``message`` (a dict) as the line the child writes."""
    return json.dumps(message) + "\n"
