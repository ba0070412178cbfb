"""A small progress bar on stderr for long commands (database building, evaluation, ...).

``Progress(total, label)`` counts work items; ``update(n=1)`` advances it; ``close()`` (or leaving
the ``with`` block) ends it. On a terminal the bar is redrawn in place (at most 10 times a second);
when the stream is not a terminal (a pipe, a log file, a test) nothing is written until the end,
then one final line ``<label>: <done>/<total> in <s> s``. ``enabled=False`` writes nothing at all.
When the ``with`` block ends by an exception there is no final line (see :meth:`Progress.abort`).
``callback(done, total, item)`` is told about every step (and the start, with 0 done), for callers
that show progress themselves (the Blender add-on); :func:`progress_for` reads a function's
``progress`` option (True, False or such a callable).

A model's fit tells what it is doing through :func:`fit_step` (a network's epoch, the matcher),
heard by whoever set a reporter with :func:`reporting_fit` around it (the training child, which
passes it on to the add-on), and by nobody otherwise: a fit's signature stays the estimator's.
"""

import contextvars
import sys
import time
from contextlib import contextmanager

_BAR_WIDTH = 30
_REDRAW_INTERVAL_S = 0.1


class Progress:
    """Progress of ``total`` work items named ``label``, drawn on ``stream`` (default stderr).

    ``callback``: None, or ``callback(done, total, item)`` called now (0 done, item ``""``) and
    after every :meth:`update`, on the caller's thread, whether or not the bar is drawn.
    """

    def __init__(self, total, label="", stream=None, enabled=True, callback=None):
        self.total = max(int(total), 0)
        self.label = label
        self.done = 0
        self.enabled = enabled
        self.callback = callback
        self._stream = sys.stderr if stream is None else stream
        self._interactive = enabled and _is_terminal(self._stream)
        self._start = time.monotonic()
        self._last_draw = -_REDRAW_INTERVAL_S
        self._closed = False
        if callback is not None:
            callback(0, self.total, "")

    def update(self, n=1, item=""):
        """Mark ``n`` more items done; ``item`` names the current one on a terminal and for the
        callback."""
        self.done += int(n)
        if self.callback is not None:
            self.callback(self.done, self.total, item)
        now = time.monotonic()
        if self._interactive and (now - self._last_draw >= _REDRAW_INTERVAL_S
                                  or self.done >= self.total):
            self._last_draw = now
            self._write("\r" + self._bar_line(item) + "\x1b[K")

    def close(self):
        """End the bar: on a terminal finish its line; elsewhere write the one final line."""
        if self._closed:
            return
        self._closed = True
        if not self.enabled:
            return
        elapsed = time.monotonic() - self._start
        final = f"{self.label}: {self.done}/{self.total} in {elapsed:.1f} s"
        self._write(("\r" + final + "\x1b[K\n") if self._interactive else final + "\n")

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def abort(self):
        """End the bar after a failure: no final line, so the error message stands alone (on a
        terminal the bar's line is ended first)."""
        if self._closed:
            return
        self._closed = True
        if self._interactive and self._last_draw >= 0:
            self._write("\n")

    def _bar_line(self, item):
        fraction = self.done / self.total if self.total else 1.0
        filled = int(round(fraction * _BAR_WIDTH))
        bar = "#" * filled + "-" * (_BAR_WIDTH - filled)
        suffix = f" {item}" if item else ""
        return f"{self.label} [{bar}] {self.done}/{self.total}{suffix}"

    def _write(self, text):
        self._stream.write(text)
        self._stream.flush()


def progress_for(option, total, label):
    """The :class:`Progress` of ``total`` items for a ``progress`` option: True draws the bar on
    stderr, False shows nothing, a callable ``(done, total, item)`` is called instead of a bar."""
    if callable(option):
        return Progress(total, label, enabled=False, callback=option)
    return Progress(total, label, enabled=bool(option))


_FIT_REPORTER = contextvars.ContextVar("fit_reporter", default=None)


@contextmanager
def reporting_fit(callback):
    """Within the block, every :func:`fit_step` calls ``callback(what, done, total)``."""
    token = _FIT_REPORTER.set(callback)
    try:
        yield
    finally:
        _FIT_REPORTER.reset(token)


def fit_step(what, done=0, total=0):
    """Tell the fit's reporter (if any) what the fit is doing: ``what`` (a short phrase, e.g.
    "network 2 of 3, rotations: epoch 4 of 6") and ``done`` of ``total`` units of the whole fit
    (0 of 0: no count)."""
    callback = _FIT_REPORTER.get()
    if callback is not None:
        callback(what, int(done), int(total))


def fit_reporting():
    """True when a reporter hears :func:`fit_step` (a fit may skip making its words)."""
    return _FIT_REPORTER.get() is not None


def _is_terminal(stream):
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())
