"""The parent's side of a training in a child process: :class:`TrainingProcess` runs ``python
-m mocap_core.training.child`` (:class:`~mocap_core.child_process.ChildProcess`: the job as a
JSON line on its stdin, its messages read by a thread) and keeps what the child tells: the
takes read, the stage, the fit's steps.
"""

from ..child_process import ChildProcess, child_environment  # noqa: F401  (the child's env)
from .job import STAGES

#: The module the child runs, by its top-level name.
CHILD_MODULE = "mocap_core.training.child"


class TrainingProcess(ChildProcess):
    """The training ``spec`` (a :class:`~.job.TrainingSpec`) in a child process.

    Read without blocking: ``takes`` ``(done, total, last take's file name)`` while the database
    is built, ``stage`` (one of :data:`~.job.STAGES`), ``step`` ``(what, done, total)`` of the
    model's fit (a network's epoch; ``("", 0, 0)`` before), ``finished`` (the child has ended
    and its output is read), ``error`` (one line, or None), ``cancelled``.
    """

    module = CHILD_MODULE
    noun = "training"

    def __init__(self, spec):
        super().__init__(spec)
        self.takes = (0, 0, "")
        self.step = ("", 0, 0)
        self.stage = STAGES[0]

    def receive(self, message):
        if "takes" in message:
            self.takes = tuple(message["takes"])
        elif "stage" in message:
            self.stage = message["stage"]
        elif "step" in message:
            self.step = tuple(message["step"])

    def succeeded(self):
        return self.stage == STAGES[-1]
