"""The parent's side of a training in a child process: :class:`TrainingProcess` starts
``sys.executable -m mocap_core.training.child`` with this package's folder and the parent's
``sys.path`` on ``PYTHONPATH`` (``mocap_core`` is imported as a top-level package: the child never
imports the program embedding it, e.g. ``bpy``), sends it the job (:mod:`.job`) and follows it
from a reader thread without blocking its caller.
"""

import os
import subprocess
import sys
import threading
from pathlib import Path

from ..errors import ERROR_PREFIX
from .job import STAGES, read_message

#: The module the child runs, by its top-level name.
CHILD_MODULE = "mocap_core.training.child"
#: How long a cancelled child may take to stop by itself before it is killed, s.
CANCEL_GRACE_S = 5.0


class TrainingProcess:
    """The training ``spec`` (a :class:`~.job.TrainingSpec`) in a child process.

    Read without blocking: ``takes`` ``(done, total, last take's file name)`` while the database
    is built, ``stage`` (one of :data:`~.job.STAGES`), ``finished`` (the child has ended and its
    output is read), ``error`` (one line, or None), ``cancelled``.
    """

    def __init__(self, spec):
        self.spec = spec
        self.takes = (0, 0, "")
        self.stage = STAGES[0]
        self.error = None
        self.cancelled = False
        self.process = None
        self._last_text = ""
        self._reader = threading.Thread(target=self._read, name="mocap-train-reader",
                                        daemon=True)

    @property
    def finished(self):
        """True once the child has ended and all it wrote was read."""
        return self.process is not None and not self._reader.is_alive()

    def start(self):
        """Start the child and the thread reading it."""
        self.process = subprocess.Popen(
            [sys.executable, "-m", CHILD_MODULE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, env=child_environment(), text=True, encoding="utf-8",
            errors="replace", bufsize=1)
        self.process.stdin.write(self.spec.to_line())
        self.process.stdin.flush()
        self._reader.start()

    def cancel(self):
        """Stop the child (it removes a file it was writing) and wait until it has ended."""
        if self.process is None or self.finished:
            return
        self.cancelled = True
        _close_quietly(self.process.stdin)
        if os.name == "posix":
            self.process.terminate()
        try:
            self.process.wait(CANCEL_GRACE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
        self._reader.join()

    def join(self, timeout=None):
        """Wait for the child to end (tests and headless use)."""
        self._reader.join(timeout)

    def _read(self):
        for line in self.process.stdout:
            message = read_message(line)
            if message is None:
                self._text(line)
            elif "takes" in message:
                self.takes = tuple(message["takes"])
            elif "stage" in message:
                self.stage = message["stage"]
        status = self.process.wait()
        _close_quietly(self.process.stdin)
        if self.cancelled:
            self.error = "cancelled"
        elif status != 0 or self.stage != STAGES[-1]:
            self.error = (self._last_text.removeprefix(ERROR_PREFIX)
                          or f"the training process ended with exit status {status}")

    def _text(self, line):
        """A line of the child's text: on to stderr; the last one kept (the error)."""
        sys.stderr.write(line)
        if line.strip():
            self._last_text = line.strip()


def child_environment():
    """The parent's environment with ``PYTHONPATH``: this package's folder, then the parent's
    ``sys.path`` (its bundled wheels: the child imports what the parent would)."""
    paths = [str(Path(__file__).resolve().parents[2])] + [path for path in sys.path if path]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths)),
            "PYTHONIOENCODING": "utf-8"}


def _close_quietly(stream):
    """Close ``stream``, ignoring a pipe the other side has closed already."""
    try:
        stream.close()
    except OSError:
        pass
