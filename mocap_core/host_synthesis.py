"""The model's synthesis as a host program (the Blender add-on) runs it: a frame at a time for
a live session, or a whole take on a thread, with its progress and a way to cancel, while the
host keeps drawing. Either way a pose per sensor frame and the root's position (None while the
model's root stays in place).
"""

import threading

import numpy as np

from .errors import MocapError

#: Frames synthesized between two progress reports of a whole take.
CHUNK_FRAMES = 250


class Cancelled(Exception):
    """A take's synthesis was cancelled (:meth:`TakeSynthesis.cancel`)."""


class PoseSynthesis:
    """One synthesis run of ``package``'s model: :meth:`step` a frame at a time (live),
    :meth:`run` a take at once, each giving the poses and the root positions (None: the root
    is not moved). A fresh one starts from no history."""

    def __init__(self, package):
        self.package = package
        self.synthesizer = package.model.synthesizer()

    def step(self, c):
        """``(pose (4K,), root position (3,) m or None)`` of one sensor frame ``c (C,)`` g."""
        return self.synthesizer.step(c), None

    def run(self, frames, progress=None):
        """``(poses (n, 4K), root positions (n, 3) m or None)`` of ``frames (n, C)`` g, as
        :meth:`step` would give them frame by frame; ``progress(fraction)`` (optional) is
        called after every :data:`CHUNK_FRAMES` frames (the synthesizer's ``run_chunks``) and
        may raise to stop."""
        frames = np.asarray(frames, dtype=np.float32)
        poses = np.empty((len(frames), self.synthesizer.model.n_outputs_))
        for start, chunk in self.synthesizer.run_chunks(frames, CHUNK_FRAMES):
            poses[start:start + len(chunk)] = chunk
            if progress is not None:
                progress((start + len(chunk)) / len(frames))
        return poses, None


def synthesis_of(package):
    """A callable making a fresh :class:`PoseSynthesis` of ``package`` (a session's own, and
    one per recorded take)."""
    return lambda: PoseSynthesis(package)


class TakeSynthesis:
    """A whole take's synthesis on a thread, through a fresh :class:`PoseSynthesis` of
    ``package``: ``take()`` gives the take's ``(times (n,) s, frames (n, C) g)`` and is called
    on the thread too (a simulation, a file read).

    Read without blocking: ``fraction`` done (0..1; 0 while the take is made), ``times`` (once
    the take is made), ``finished``, and once finished ``poses``, ``root_positions`` (None: in
    place), ``error`` (one line, or None) and ``cancelled``. :meth:`cancel` stops it at the next chunk and waits for
    the thread.
    """

    def __init__(self, package, take):
        self.package = package
        self.fraction = 0.0
        self.times = self.poses = self.root_positions = self.error = None
        self.cancelled = False
        self._take = take
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mocap-take", daemon=True)

    @property
    def finished(self):
        return self._thread.ident is not None and not self._thread.is_alive()

    def start(self):
        """Start the thread; returns self."""
        self._thread.start()
        return self

    def cancel(self):
        """Stop at the next chunk; returns when the thread has ended."""
        self._cancel.set()
        if self._thread.ident is not None:
            self._thread.join()

    def join(self, timeout=None):
        """Wait for the thread (headless use and tests)."""
        self._thread.join(timeout)

    def _progress(self, fraction):
        if self._cancel.is_set():
            raise Cancelled()
        self.fraction = fraction

    def _run(self):
        try:
            times, frames = self._take()
            if len(times) == 0:
                raise ValueError("the take has no frames")
            self.times = np.asarray(times, dtype=np.float64)
            self._progress(0.0)
            self.poses, self.root_positions = PoseSynthesis(self.package).run(
                frames, self._progress)
            self.fraction = 1.0
        except Cancelled:
            self.cancelled = True
        except (MocapError, OSError, ValueError) as error:  # bad input: says what and where
            self.error = str(error)
        except Exception as error:  # reported by the host; never raised in the thread
            self.error = f"{type(error).__name__}: {error}"
