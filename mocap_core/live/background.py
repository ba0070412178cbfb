"""A sensor source that is slow to make (a simulated BVH take: about a second), made on a
thread so the program starting it never waits."""

import threading

from ..devices.sources import SensorSource, SensorStatus


class BackgroundSource(SensorSource):
    """A source made on a thread: ``make`` returns the real (not started) source; ``layout``,
    ``fps``: the ones it will have. Until it is ready there are no frames and every sensor is
    "not connected"; then it is started and answers every call. If making it failed, the next
    call raises that error.
    """

    def __init__(self, make, layout, fps):
        self.layout = layout
        self.fps = float(fps)
        self._make = make
        self._source = None
        self._error = None
        self._stopped = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._prepare, name="mocap-source", daemon=True)

    @property
    def ready(self):
        """True once the real source is made and started."""
        return self._source is not None

    def _prepare(self):
        try:
            source = self._make()
        except Exception as error:  # raised on the caller's thread by the next call
            self._error = error
            return
        with self._lock:
            if not self._stopped:
                self._source = source.start()

    def _ready_source(self):
        if self._error is not None:
            raise self._error
        return self._source

    def start(self):
        self._thread.start()
        return self

    def stop(self):
        with self._lock:
            self._stopped = True
            if self._source is not None:
                self._source.stop()

    def latest_frame(self):
        source = self._ready_source()
        return None if source is None else source.latest_frame()

    def frames_after(self, index):
        source = self._ready_source()
        return [] if source is None else source.frames_after(index)

    def status(self):
        source = self._ready_source()
        if source is None:
            return [SensorStatus(name, False, True, None, 0.0) for name in self.layout.names]
        return source.status()

    @property
    def finished(self):
        return self._source is not None and self._source.finished
