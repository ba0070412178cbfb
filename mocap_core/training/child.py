"""The child of a training (``python -m mocap_core.training.child``): reads the job from stdin's
first line, runs it (:func:`~.job.train`) under the one-line error policy of
:func:`~mocap_core.errors.guarded`, and stops when its parent closes stdin or sends SIGTERM."""

import sys

from ..child_process import stop_with_parent, teller
from ..errors import guarded
from .job import TrainingSpec, train


def main():
    """The child: read the spec from stdin's first line, train, exit as a command does."""
    spec = TrainingSpec.from_line(sys.stdin.readline())
    stop_with_parent()
    return guarded(train, spec, teller(sys.stdout))


if __name__ == "__main__":
    sys.exit(main())
