"""Record any :class:`~.sources.SensorSource` to a sensor CSV, written incrementally.

Rows go through :class:`~..sensorfile.SensorCSVWriter`; the recorder asks it to sync on every
poll (a timer: every ``poll_interval``, 0.05 s) once ``flush_interval`` (0.25 s) has passed, so
a crash, ``kill -9`` or a pulled plug loses at most about 0.3 s and the half-written file loads.
A take starts with its first real frame: leading frames in which no sensor has a fresh reading
yet (a live source's frames before the remotes report, all zeros) are not recorded. Times in the
file start at 0 s at the first recorded frame.
"""

import threading
import time

from ..errors import SensorFileError
from ..sensorfile import FLUSH_INTERVAL, SensorCSVWriter


class Recorder:
    """Copies new frames of ``source`` to ``path``: call :meth:`poll` from your own loop (e.g. a
    Blender timer), or :meth:`start` a thread that polls every ``poll_interval`` s.

    ``seconds``: stop after this much recorded time (None: until :meth:`stop`, or until a replay
    source finishes). ``backlog``: also record the frames the source still holds from before
    the recorder was made (True: a replay from its start; False: a live take from now).
    ``flush_interval``: seconds between syncs of the file (the most a crash loses, plus one
    poll), measured by ``clock``. ``frames_missed`` counts frames that left the source's history before they could be
    written (the caller polled too rarely); ``frames_skipped`` the leading frames without any
    fresh reading.
    """

    def __init__(self, source, path, seconds=None, flush_interval=FLUSH_INTERVAL,
                 poll_interval=0.05, overwrite=False, backlog=True, clock=time.monotonic):
        self.source = source
        self.path = path
        self.seconds = seconds
        self.poll_interval = poll_interval
        self.writer = SensorCSVWriter(path, list(source.layout.names),
                                      flush_interval=flush_interval, overwrite=overwrite,
                                      clock=clock)
        self.frames_written = 0
        self.frames_missed = 0
        self.frames_skipped = 0
        self.done = False
        self._last_index = None
        if not backlog:
            latest = source.latest_frame()
            self._last_index = None if latest is None else latest.index
        self._t0 = None
        self._stop = threading.Event()
        self._thread = None
        self.error = None

    def poll(self):
        """Write every frame that arrived since the last call and sync the file when due;
        returns True while recording."""
        if self.done:
            return False
        # asked before the frames are read, so that a replay's last frame, arriving between the
        # two, is still written
        finished = self.source.finished
        if not self._write_arrived():
            self.close()
            return False
        self.writer.flush_if_due()
        if finished:
            self.close()
            return False
        return True

    def _write_arrived(self):
        """Write the frames that arrived since the last one written; False once ``seconds``
        of the take are written."""
        for frame in self.source.frames_after(-1 if self._last_index is None else self._last_index):
            if self._last_index is not None and frame.index > self._last_index + 1:
                self.frames_missed += frame.index - self._last_index - 1
            self._last_index = frame.index
            if self._t0 is None:
                if frame.stale.all():  # no sensor has a reading yet: not the take's start
                    self.frames_skipped += 1
                    continue
                self._t0 = frame.time
            if self.seconds is not None and frame.time - self._t0 >= self.seconds - 1e-9:
                return False
            self.writer.write(frame.time - self._t0, frame.values)
            self.frames_written += 1
        return True

    def start(self):
        """Poll on a background thread until done or :meth:`stop`; returns self."""
        self._thread = threading.Thread(target=self._run, name="sensor-recorder", daemon=True)
        self._thread.start()
        return self

    def _run(self):
        try:
            try:
                while not self._stop.is_set() and self.poll():
                    self._stop.wait(self.poll_interval)
            finally:
                self.close()
        except SensorFileError as error:  # the file cannot be written: raised by stop()
            self.error = error

    def wait(self, timeout=None):
        """Block until the recording thread ends (``seconds`` reached, source finished, or
        :meth:`stop`); returns True when it ended."""
        if self._thread is None:
            return self.done
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def stop(self):
        """Write what is left, close the file and end the thread; a write that failed on the
        thread is raised here (:class:`SensorFileError` saying what was saved)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        if self.error is not None:
            raise self.error
        self.poll()
        self.close()

    def close(self):
        """Close the file (idempotent; SensorFileError if its last write fails)."""
        self.done = True
        self.writer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def record(source, path, seconds=None, overwrite=False, stop_event=None, poll_interval=0.05):
    """Record the started ``source`` to ``path`` for ``seconds`` s (None: until ``stop_event`` is
    set, Ctrl-C, or a replay ends). Returns the number of frames written."""
    recorder = Recorder(source, path, seconds=seconds, overwrite=overwrite,
                        poll_interval=poll_interval)
    try:
        while recorder.poll():
            if stop_event is not None and stop_event.is_set():
                break
            time.sleep(poll_interval)
    finally:
        recorder.close()
    return recorder.frames_written
