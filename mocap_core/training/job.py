"""The training job: what to train (:class:`TrainingSpec`, sent as JSON), the one training path
(:func:`train`: build or load the database, :func:`~.fit.fit_package`,
:func:`~mocap_core.modelfile.save_model`) and the messages it sends on the way.

The protocol between the child (:mod:`.child`) and its parent (:mod:`.process`): the parent
writes the :class:`TrainingSpec` as one JSON line on the child's stdin and keeps stdin open;
when it closes (the parent cancelled, quit or died) the child stops, and an interrupted save
leaves no file behind (``fileio.replacing``). The child writes one JSON object a line on stdout
(:func:`~mocap_core.child_process.message_line`): ``{"takes": [done, total, item]}`` per take
read, ``{"stage": name}`` per stage (:data:`STAGES`), ``{"step": [what, done, total]}`` as the
model's fit goes (``progress.fit_step``: a network's epoch...). Anything else it writes
(warnings, the one-line ``error: <message>`` of :func:`~mocap_core.errors.guarded`, the last
line of a traceback) is text (:func:`~mocap_core.child_process.read_message` gives None), passed
on to the parent's stderr; the last text line is the error of a failed training.
"""

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .. import jsonfields, limits
from ..build import build_database
from ..copies import DEFAULT_COPIES
from ..database import load_database
from ..errors import MocapError
from ..fileio import not_a_regular_file, parse_json
from ..jsonfields import shown
from ..modelfile import save_model
from ..progress import reporting_fit
from .fit import fit_package

#: The stages of a training, in order.
STAGES = ("reading data", "fitting the model", "saving", "done")


#: The fields of a job line (``inputs``, ``method`` and ``output`` required).
FIELDS = ("inputs", "method", "output", "params", "seed", "copies", "replace")
REQUIRED = ("inputs", "method", "output")
#: Longest job line read, bytes, and most inputs of one job.
MAX_LINE_BYTES = 2 ** 20
MAX_INPUTS = 100_000
#: How a job line is named in its errors.
SOURCE = "training job"


@dataclass
class TrainingSpec:
    """What to train: ``method`` (a key of ``METHODS``) with ``params`` on ``inputs`` (a database
    ``.npz``, or BVH files and folders simulated with ``seed``, with ``copies`` simulated copies
    of their readings), written to ``output``; an existing ``output`` is replaced only when
    ``replace`` is True (the add-on asks first).

    :meth:`from_line` reads a job line and :meth:`check` s it by the command line's rules:
    ``inputs`` a list of existing paths (one string is refused, not read as a list of
    characters), the output never one of the inputs and its folder writable, ``params``
    through the method registry's checks, ``seed`` 0 to ``limits.MAX_SEED``, ``copies`` a count
    as ``build-db --copies`` takes; every problem one line
    (:class:`~mocap_core.errors.MocapError`).
    """

    inputs: list
    method: str
    output: str
    params: dict = field(default_factory=dict)
    seed: int = 0
    copies: int = DEFAULT_COPIES
    replace: bool = False

    @property
    def source(self):
        """What the model is trained on, for its metadata: the input, or the inputs' folder."""
        if len(self.inputs) == 1:
            return str(self.inputs[0])
        try:
            return os.path.commonpath([os.path.abspath(path) for path in self.inputs])
        except ValueError:  # inputs on several drives (Windows)
            return str(self.inputs[0])

    def to_line(self):
        """The spec as the JSON line the parent writes on the child's stdin (paths as text)."""
        return json.dumps(asdict(self), default=os.fspath) + "\n"

    @classmethod
    def from_line(cls, line):
        """The spec of one job line (:meth:`to_line`'s), checked (:meth:`check`); MocapError
        ``"training job: ..."`` for anything else: not JSON, not an object, a field missing or
        unknown, a value of the wrong kind or out of range, nesting too deep."""
        if len(line) > MAX_LINE_BYTES:
            raise MocapError(f"{SOURCE}: a line of more than {MAX_LINE_BYTES // 2 ** 20} MiB")
        if not line.strip():
            raise MocapError(f"{SOURCE}: an empty line (expected one JSON object with the "
                             f"fields {', '.join(FIELDS)})")
        document = parse_json(line, SOURCE, MocapError)
        if not isinstance(document, dict):
            raise MocapError(f"{SOURCE}: must be a JSON object with the fields "
                             f"{', '.join(FIELDS)} (got {type(document).__name__})")
        unknown = sorted(set(document) - set(FIELDS))
        if unknown:
            raise MocapError(f"{SOURCE}: unknown field {shown(unknown[0])} (the fields: "
                             f"{', '.join(FIELDS)})")
        missing = [name for name in REQUIRED if name not in document]
        if missing:
            raise MocapError(f"{SOURCE}: field {missing[0]!r} missing")
        spec = cls(**document)
        spec.check()
        return spec

    def check(self):
        """MocapError naming the field unless the job can run (see the class docstring)."""
        from ..commands.arguments import check_outputs
        from ..methods.params import ParamError
        from ..methods.registry import METHODS

        inputs = _checked_inputs(self.inputs)
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise MocapError(f"{SOURCE}: field 'method': unknown method {shown(self.method)} "
                             f"(known: {', '.join(METHODS)})")
        if not isinstance(self.params, dict):
            raise MocapError(f"{SOURCE}: field 'params' must be an object of the method's "
                             f"parameters (got {shown(self.params)})")
        try:
            METHODS[self.method].check_params(self.params)
        except ParamError as error:
            raise MocapError(f"{SOURCE}: field 'params': {error}") from None
        jsonfields.integer(self.seed, f"{SOURCE}: field 'seed'", MocapError, 0, limits.MAX_SEED)
        jsonfields.integer(self.copies, f"{SOURCE}: field 'copies'", MocapError, 0,
                           limits.MAX_COPIES)
        if not isinstance(self.replace, bool):
            raise MocapError(f"{SOURCE}: field 'replace' must be true or false (got "
                             f"{shown(self.replace)})")
        output = jsonfields.name(_text_path(self.output), f"{SOURCE}: field 'output'",
                                 MocapError, max_chars=MAX_PATH_CHARS)
        check_outputs([output], inputs, self.replace, overwrite='"replace": true')


#: Longest path of a job's field, characters.
MAX_PATH_CHARS = 4096


def _checked_inputs(inputs):
    """The job's ``inputs`` as Paths: a non-empty list of existing files and folders."""
    field_name = f"{SOURCE}: field 'inputs'"
    if not isinstance(inputs, list) or not inputs:
        raise MocapError(f"{field_name} must be a non-empty list of paths (got "
                         f"{shown(inputs)})")
    if len(inputs) > MAX_INPUTS:
        raise MocapError(f"{field_name}: {len(inputs)} paths, more than {MAX_INPUTS}")
    paths = []
    for index, item in enumerate(inputs):
        path = Path(jsonfields.name(_text_path(item), f"{field_name[:-1]}[{index}]'",
                                    MocapError, max_chars=MAX_PATH_CHARS))
        problem = None if path.is_dir() else not_a_regular_file(path)
        if not path.exists():
            problem = "no such file or folder"
        if problem:
            raise MocapError(f"{path}: {problem} (training job, field 'inputs[{index}]')")
        paths.append(path)
    return paths


def _text_path(value):
    """A path given as a Path (a spec made in Python) as its text; anything else as it is."""
    return os.fspath(value) if isinstance(value, os.PathLike) else value


def train(spec, tell):
    """Run the training ``spec`` (checked: :meth:`TrainingSpec.check`) in this process, telling
    ``tell(message)`` each step (the messages of the protocol: ``{"takes": ...}``,
    ``{"stage": ...}``, ``{"step": ...}``)."""
    spec.check()
    inputs = [Path(path) for path in spec.inputs]
    tell({"stage": STAGES[0]})
    if len(inputs) == 1 and inputs[0].is_file() and inputs[0].suffix == ".npz":
        database = load_database(inputs[0])
    else:
        database = build_database(inputs, seed=spec.seed, copies=spec.copies,
                                  progress=lambda done, total, item:
                                  tell({"takes": [done, total, item]}))
    tell({"stage": STAGES[1]})
    with reporting_fit(lambda what, done, total: tell({"step": [what, done, total]})):
        package = fit_package(spec.method, database, source=spec.source, **spec.params)
    tell({"stage": STAGES[2]})
    save_model(spec.output, package)
    tell({"stage": STAGES[3]})
