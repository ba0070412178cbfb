"""The child of a training (``python -m mocap_core.training.child``): reads the job from stdin's
first line (:meth:`~.job.TrainingSpec.from_line`: a malformed one is one line, no traceback),
runs it (:func:`~.job.train`) under the one-line error policy of
:func:`~mocap_core.errors.guarded`, and stops when its parent closes stdin or sends SIGTERM."""

import _thread
import signal
import sys
import threading

from ..errors import INTERRUPTED_STATUS, MocapError, guarded
from .job import MAX_LINE_BYTES, TrainingSpec, message_line, train


def _tell(message):
    """Write one protocol message on stdout (the child's side)."""
    sys.stdout.write(message_line(message))
    sys.stdout.flush()


def _stop_with_parent():
    """Stop the main thread (``SystemExit(INTERRUPTED_STATUS)``, once: a second one must not break
    the clean-up of the first) when stdin closes or SIGTERM arrives: the parent cancelled, quit
    or died. Not a KeyboardInterrupt: scikit-learn's networks catch that and return early, so
    the training would go on and write a model."""
    stopping = threading.Event()

    def interrupt_once(*_args):
        if not stopping.is_set():
            stopping.set()
            # ignored from now on: Python's shutdown puts its own handlers back to the default,
            # which would let the parent's late SIGTERM kill the child (status -15, not 130)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            raise SystemExit(INTERRUPTED_STATUS)

    def wait_for_end_of_stdin():
        sys.stdin.read()
        _thread.interrupt_main(signal.SIGINT)

    signal.signal(signal.SIGINT, interrupt_once)
    signal.signal(signal.SIGTERM, interrupt_once)
    threading.Thread(target=wait_for_end_of_stdin, daemon=True).start()


def _run():
    """Read the job from stdin's first line (checked: a malformed one is one line), follow the
    parent, train."""
    try:
        line = sys.stdin.readline(MAX_LINE_BYTES + 1)
    except UnicodeDecodeError as error:
        raise MocapError(f"training job: not UTF-8 text ({error.reason})") from None
    spec = TrainingSpec.from_line(line)
    _stop_with_parent()
    train(spec, _tell)


def main():
    """The child: read the job, train, exit as a command does (one line for every error the
    job or its files can cause)."""
    return guarded(_run)


if __name__ == "__main__":
    sys.exit(main())
