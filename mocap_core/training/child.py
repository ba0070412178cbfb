"""The child of a training (``python -m mocap_core.training.child``): reads the job from stdin's
first line (:meth:`~.job.TrainingSpec.from_line`: a malformed one is one line, no traceback),
runs it (:func:`~.job.train`) under the one-line error policy of
:func:`~mocap_core.errors.guarded`, and stops when its parent closes stdin or sends SIGTERM."""

import sys

from ..child_process import stop_with_parent, teller
from ..errors import MocapError, guarded
from .job import MAX_LINE_BYTES, TrainingSpec, train


def _run(tell):
    """Read the job from stdin's first line (checked: a malformed one is one line), follow the
    parent, train, telling ``tell(message)``."""
    try:
        line = sys.stdin.readline(MAX_LINE_BYTES + 1)
    except UnicodeDecodeError as error:
        raise MocapError(f"training job: not UTF-8 text ({error.reason})") from None
    spec = TrainingSpec.from_line(line)
    stop_with_parent()
    train(spec, tell)


def main():
    """The child: read the job, train, exit as a command does (one line for every error the
    job or its files can cause)."""
    return guarded(_run, teller(sys.stdout))


if __name__ == "__main__":
    sys.exit(main())
