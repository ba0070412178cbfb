"""Work in a child process, so the program that asks for it (Blender) keeps its main thread and
its interpreter lock, and the work can be cancelled: a training, a whole take's synthesis.

The parent (:class:`ChildProcess`) starts ``sys.executable -m <module>`` with this package's
folder and the parent's ``sys.path`` on ``PYTHONPATH`` (``mocap_core`` is imported as a
top-level package: the child never imports the program embedding it, e.g. ``bpy``), writes the
job as one JSON line on the child's stdin and keeps stdin open: when it closes (the parent
cancelled, quit or died) the child stops (:func:`stop_with_parent`), and an interrupted write
leaves no file behind (``fileio.replacing``). The child writes one JSON object a line on
stdout (:func:`message_line`); anything else it writes (warnings, the one-line ``error:
<message>`` of :func:`~mocap_core.errors.guarded`, the last line of a traceback) is text
(:func:`read_message` gives None), passed on to the parent's stderr; the last text line is the
error of a failed job. A reader thread follows the child without blocking its caller.
"""

import _thread
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from .errors import ERROR_PREFIX, INTERRUPTED_STATUS

#: How long a cancelled child may take to stop by itself before it is killed, s.
CANCEL_GRACE_S = 5.0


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


class ChildProcess:
    """The job ``spec`` (anything with ``to_line()``: its JSON line) run by ``python -m
    <module>`` in a child process.

    Read without blocking: ``finished`` (the child has ended and its output is read), ``error``
    (one line, or None; "cancelled" after :meth:`cancel`), ``cancelled``, ``process``. A
    subclass names its :attr:`module`, hears each message in :meth:`receive`, says whether the
    child got to its end in :meth:`succeeded` and reads its result in :meth:`completed`.
    """

    #: The module the child runs, by its top-level name.
    module = None
    #: What a failure without a line of its own says ("the ... process ended ...").
    noun = "child"

    def __init__(self, spec):
        self.spec = spec
        self.error = None
        self.cancelled = False
        self.process = None
        self._last_text = ""
        self._reader = threading.Thread(target=self._read, name=f"mocap-{self.noun}-reader",
                                        daemon=True)

    @property
    def finished(self):
        """True once the child has ended and all it wrote was read."""
        return self.process is not None and not self._reader.is_alive()

    def start(self):
        """Start the child and the thread reading it; returns self."""
        self.process = subprocess.Popen(
            [sys.executable, "-m", self.module], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, env=child_environment(), text=True, encoding="utf-8",
            errors="replace", bufsize=1)
        self.process.stdin.write(self.spec.to_line())
        self.process.stdin.flush()
        self._reader.start()
        return self

    def cancel(self):
        """Stop the child and wait until it has ended.

        Closing its stdin is the stop: the child stops its main thread itself (exit status 130)
        and removes a file it was writing. No SIGTERM is sent: one arriving while the child is
        stopping already was reported by Python as "Signal 15 ignored due to race condition", a
        traceback in Blender's console. A child still running after :data:`CANCEL_GRACE_S` is
        killed."""
        if self.process is None or self.finished:
            return
        self.cancelled = True
        _close_quietly(self.process.stdin)
        try:
            self.process.wait(CANCEL_GRACE_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
        self._reader.join()

    def join(self, timeout=None):
        """Wait for the child to end (tests and headless use)."""
        self._reader.join(timeout)

    def receive(self, message):
        """One protocol message of the child (a dict)."""

    def succeeded(self):
        """True when the child's messages say it got to its end."""
        return True

    def completed(self):
        """The child ended well: read what it made."""

    def _read(self):
        for line in self.process.stdout:
            message = read_message(line)
            if message is None:
                self._text(line)
            else:
                self.receive(message)
        status = self.process.wait()
        _close_quietly(self.process.stdin)
        if self.cancelled:
            self.error = "cancelled"
        elif status != 0 or not self.succeeded():
            self.error = (self._last_text.removeprefix(ERROR_PREFIX)
                          or f"the {self.noun} process ended with exit status {status}")
        else:
            self.completed()

    def _text(self, line):
        """A line of the child's text: on to stderr; the last one kept (the error)."""
        sys.stderr.write(line)
        if line.strip():
            self._last_text = line.strip()


def child_environment():
    """The parent's environment with ``PYTHONPATH``: this package's folder, then the parent's
    ``sys.path`` (its bundled wheels: the child imports what the parent would); and, unless set,
    ``OMP_NUM_THREADS``: the physical cores this process may use, the threads scikit-learn
    would choose, found here (:func:`physical_cores`) because scikit-learn's own search runs
    ``lscpu``, which a Blender's system may lack (Debian's chroot: "Could not find the number of
    physical cores" with a partial traceback in Blender's console)."""
    paths = [str(Path(__file__).resolve().parents[1])] + [path for path in sys.path if path]
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(dict.fromkeys(paths)),
                   "PYTHONIOENCODING": "utf-8"}
    cores = physical_cores()
    if cores and "OMP_NUM_THREADS" not in environment:
        environment["OMP_NUM_THREADS"] = str(cores)
    return environment


def physical_cores(cpuinfo="/proc/cpuinfo"):
    """The physical cores of the CPUs this process may run on: the distinct ``(physical id,
    core id)`` of those processors in Linux's ``cpuinfo``; None where it says no such thing (not
    Linux, a virtual machine that leaves the ids out)."""
    try:
        text = Path(cpuinfo).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    usable = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cores = set()
    for block in text.split("\n\n"):
        fields = dict(line.split(":", 1) for line in block.splitlines() if ":" in line)
        fields = {key.strip(): value.strip() for key, value in fields.items()}
        if not {"processor", "physical id", "core id"} <= set(fields):
            continue
        if usable is None or int(fields["processor"]) in usable:
            cores.add((fields["physical id"], fields["core id"]))
    return len(cores) or None


def _close_quietly(stream):
    """Close ``stream``, ignoring a pipe the other side has closed already."""
    try:
        stream.close()
    except OSError:
        pass


def teller(stream):
    """The child's ``tell(message)``: one protocol line on ``stream`` (its stdout as it started:
    the work may stand in for ``sys.stdout`` meanwhile, e.g. to read scikit-learn's epoch
    lines)."""
    def tell(message):
        stream.write(message_line(message))
        stream.flush()

    return tell


def stop_with_parent():
    """The child's side: stop the main thread (``SystemExit(INTERRUPTED_STATUS)``, once: a
    second one must not break the clean-up of the first) when stdin closes or SIGTERM arrives:
    the parent cancelled, quit or died. Not a KeyboardInterrupt: scikit-learn's networks catch
    that and return early, so a training would go on and write a model."""
    stopping = threading.Event()

    def interrupt_once(*_args):
        if not stopping.is_set():
            stopping.set()
            # ignored from now on: Python's shutdown puts its own handlers back to the default,
            # which would let a late SIGTERM kill the child (status -15, not 130)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            raise SystemExit(INTERRUPTED_STATUS)

    def wait_for_end_of_stdin():
        sys.stdin.read()
        _thread.interrupt_main(signal.SIGINT)

    signal.signal(signal.SIGINT, interrupt_once)
    signal.signal(signal.SIGTERM, interrupt_once)
    threading.Thread(target=wait_for_end_of_stdin, daemon=True).start()
