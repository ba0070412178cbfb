"""Sensor sources behind one interface: live Wii Remotes, a replayed sensor CSV, a simulated take.

Every source produces 60 Hz (``fps``) :class:`Frame` s in the channel order of its ``layout``:
``latest_frame()`` for the live side (never blocks), ``frames_after(index)`` for recording,
``status()`` per sensor. Sources are context managers (``start`` / ``stop``).
"""

import math
import threading
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

import numpy as np

from .assignment import SensorAssignment
from .reader import WiimoteReader

RATE_WINDOW_S = 1.0


@dataclass(frozen=True)
class Frame:
    """One synchronized frame: ``index`` counts from 0, ``time`` in s, ``values (3S,) float32`` g
    (x, y, z per sensor in layout order), ``stale (S,) bool`` (True: no fresh reading)."""

    index: int
    time: float
    values: np.ndarray
    stale: np.ndarray


@dataclass(frozen=True)
class SensorStatus:
    """One sensor: ``connected`` (its device is there), ``stale`` (no fresh reading lately),
    ``battery`` (fraction of full, None if unknown), ``rate_hz`` (readings per second)."""

    name: str
    connected: bool
    stale: bool
    battery: float | None
    rate_hz: float


def _default_layout():
    from ..sensing.layout import SensorLayout

    return SensorLayout.default()


class SensorSource(ABC):
    """The interface every source implements. ``layout``: the sensors and their channel order;
    ``fps``: frame rate in Hz."""

    layout = None
    fps = 60.0

    @abstractmethod
    def start(self):
        """Begin producing frames; returns self."""

    @abstractmethod
    def stop(self):
        """Stop producing frames and release devices (idempotent)."""

    @abstractmethod
    def latest_frame(self):
        """The newest :class:`Frame`, or None before the first one. Never blocks."""

    @abstractmethod
    def frames_after(self, index):
        """The frames with an index above ``index`` still held (recent history), oldest first."""

    @abstractmethod
    def status(self):
        """A :class:`SensorStatus` per sensor of the layout."""

    @property
    def finished(self):
        """True when no more frames will come (the end of a replay); live sources never finish."""
        return False

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


class _History:
    """The last ``capacity`` frames, thread-safe."""

    def __init__(self, capacity):
        self._frames = deque(maxlen=capacity)
        self._lock = threading.Lock()

    def append(self, frame):
        with self._lock:
            self._frames.append(frame)

    def latest(self):
        with self._lock:
            return self._frames[-1] if self._frames else None

    def after(self, index):
        with self._lock:
            return [frame for frame in self._frames if frame.index > index]


class WiiSource(SensorSource):
    """Live Wii Remotes: a :class:`~.reader.WiimoteReader` feeding a :class:`~..sync.SnapshotBuffer`.

    ``assignment`` maps remotes to sensors (default: player k+1 -> sensors 2k, 2k+1);
    ``reader``: an existing reader (its ``on_sample`` is taken over), else one is made with
    ``reader_options`` and ``clock``. Frames are pulled lazily: each call emits the frames whose
    period ended ``latency`` s ago (covering the read-to-push delay). A sensor is stale when its
    remote is away or it sent nothing for ``stale_after`` s; frames then hold its last value
    (0 g before its first reading). ``history_s`` s of frames are kept for :meth:`frames_after`.
    """

    def __init__(self, reader=None, assignment=None, layout=None, fps=60.0, clock=time.perf_counter,
                 latency=0.05, stale_after=0.25, history_s=10.0, **reader_options):
        from ..sync import SnapshotBuffer

        self.layout = _default_layout() if layout is None else layout
        self.names = list(self.layout.names)
        self.fps = float(fps)
        self.assignment = SensorAssignment.default(self.names) if assignment is None else assignment
        self._resolve = self.assignment.resolver(self.names)
        self.clock = clock
        self.latency = latency
        self.stale_after = stale_after
        self.reader = reader or WiimoteReader(clock=clock, **reader_options)
        self.reader.on_sample = self._on_sample
        self._buffer_class = SnapshotBuffer
        self._buffer = None
        self._history = _History(max(1, int(history_s * self.fps)))
        self._lock = threading.Lock()
        n = len(self.names)
        self._sensor_slot = [None] * n
        self._arrivals = [deque() for _ in range(n)]
        self._last_fresh = np.full(n, -math.inf)
        self._next_index = 0

    def start(self):
        self._buffer = self._buffer_class(len(self.names), fps=self.fps, start_time=self.clock())
        self.reader.start()
        return self

    def stop(self):
        self.reader.stop()

    def _on_sample(self, slot, serial, kind, t, g):
        index = self._resolve(slot, serial, kind)
        if index is None or self._buffer is None:
            return
        self._buffer.push(index, t, g)
        with self._lock:
            self._sensor_slot[index] = slot
            arrivals = self._arrivals[index]
            arrivals.append(t)
            while arrivals and arrivals[0] < t - RATE_WINDOW_S:
                arrivals.popleft()

    def _connected(self):
        """(S,) bool: the sensor's remote is connected (and for a Nunchuk sensor, has one)."""
        connected = np.zeros(len(self.names), dtype=bool)
        for index, slot in enumerate(self._sensor_slots()):
            status = None if slot is None else self.reader.slot_status(slot)
            connected[index] = status is not None and status.connected
        return connected

    def sensor_serials(self):
        """``{sensor name: serial}`` of the remote feeding each sensor, for the sensors whose
        remote is known and has a serial (the remote a calibration measured)."""
        serials = {status.slot: status.serial for status in self.reader.remotes()}
        return {name: serials[slot] for name, slot in zip(self.names, self._sensor_slots())
                if serials.get(slot)}

    def _sensor_slots(self):
        """The slot feeding each sensor: the last one seen, else the one the assignment implies."""
        serial_slots = {status.serial: status.slot for status in self.reader.remotes()}
        slots = list(self._sensor_slot)
        for entry in self.assignment.entries:
            index = self.names.index(entry.sensor)
            if slots[index] is None:
                slots[index] = (entry.remote - 1 if isinstance(entry.remote, int)
                                else serial_slots.get(entry.remote))
        return slots

    def _pump(self):
        if self._buffer is None:
            return
        times, frames, fresh = self._buffer.frames_until(self.clock() - self.latency)
        if len(times) == 0:
            return
        connected = self._connected()
        with self._lock:
            for t, values, is_fresh in zip(times, frames, fresh):
                self._last_fresh[is_fresh] = t
                stale = (t - self._last_fresh > self.stale_after) | ~connected
                self._history.append(Frame(self._next_index, float(t),
                                           np.nan_to_num(values, nan=0.0), stale))
                self._next_index += 1

    def latest_frame(self):
        self._pump()
        return self._history.latest()

    def frames_after(self, index):
        self._pump()
        return self._history.after(index)

    def status(self):
        self._pump()
        now = self.clock()
        remotes = {status.slot: status for status in self.reader.remotes()}
        frame = self._history.latest()
        result = []
        for index, slot in enumerate(self._sensor_slots()):
            remote = remotes.get(slot)
            with self._lock:
                arrivals = [t for t in self._arrivals[index] if t >= now - RATE_WINDOW_S]
            result.append(SensorStatus(
                name=self.names[index], connected=bool(remote and remote.connected),
                stale=True if frame is None else bool(frame.stale[index]),
                battery=None if remote is None else remote.battery,
                rate_hz=_rate(arrivals)))
        return result

    def messages(self):
        """Plain-language problems for the user: no remotes, a missing Nunchuk, a low battery."""
        from .hid_transport import find_remotes, no_remotes_message

        remotes = self.reader.remotes()
        if not any(status.connected for status in remotes):
            if not find_remotes(self.reader.last_enumeration):
                return [no_remotes_message(self.reader.last_enumeration)]
            return ["Wii Remotes were found but none could be opened: " + "; ".join(self.reader.errors)]
        messages = []
        needing = self.assignment.remotes_needing_nunchuk()
        for status in remotes:
            player = status.slot + 1
            if (status.connected and status.settled and status.extension != "nunchuk"
                    and (player in needing or status.serial in needing)):
                messages.append(f"remote {player} ({status.serial}) has no Nunchuk plugged in, "
                                "but the sensor layout needs one")
            if status.connected and status.battery_low:
                level = "" if status.battery is None else f" ({status.battery:.0%})"
                messages.append(f"remote {player} ({status.serial}): battery low{level}")
        return messages


def _rate(arrivals):
    """Readings per second from the arrival times (s) of the last :data:`RATE_WINDOW_S`."""
    if len(arrivals) < 2 or arrivals[-1] <= arrivals[0]:
        return 0.0
    return (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])


class _ArraySource(SensorSource):
    """Frames known in advance (``times (n,)`` s, ``frames (n, 3S)`` g), played in real time from
    ``start`` (by ``clock``), or all available at once when ``realtime`` is False."""

    def __init__(self, times, frames, layout, fps, realtime, clock):
        self.layout = layout
        self.fps = float(fps)
        self.realtime = realtime
        self.clock = clock
        self._times = np.asarray(times, dtype=np.float64)
        self._frames = np.asarray(frames, dtype=np.float32)
        self._stale = np.zeros(len(layout.names), dtype=bool)
        self._started_at = None

    @property
    def n_frames(self):
        return len(self._times)

    def start(self):
        self._started_at = self.clock()
        return self

    def stop(self):
        self._started_at = None

    def _available(self):
        """How many frames have been played so far."""
        if self._started_at is None or self.n_frames == 0:
            return 0
        if not self.realtime:
            return self.n_frames
        elapsed = self.clock() - self._started_at
        return int(np.searchsorted(self._times - self._times[0], elapsed + 1e-9, side="right"))

    def _frame(self, index):
        return Frame(index, float(self._times[index]), self._frames[index].copy(), self._stale.copy())

    def latest_frame(self):
        available = self._available()
        return self._frame(available - 1) if available else None

    def frames_after(self, index):
        return [self._frame(i) for i in range(max(index + 1, 0), self._available())]

    @property
    def finished(self):
        return self._started_at is not None and self._available() == self.n_frames

    def status(self):
        playing = self._started_at is not None
        return [SensorStatus(name, playing, not playing, None, self.fps if playing else 0.0)
                for name in self.layout.names]


def _frame_rate(times, path):
    """The mean frame rate of a replay's ``times`` (s), Hz; SensorFileError unless it is within
    ``limits``."""
    from .. import limits
    from ..errors import SensorFileError

    if len(times) < 2:
        raise SensorFileError(f"{path}: a replay needs at least 2 frames, got {len(times)}")
    fps = (len(times) - 1) / float(times[-1] - times[0])
    problem = limits.fps_problem(fps)
    if problem:
        raise SensorFileError(f"{path}: mean frame rate {problem}")
    return fps


class ReplaySource(_ArraySource):
    """A recorded sensor CSV played back. ``layout``: reorder the file's columns to it (default:
    the default layout; a missing sensor is a :class:`SensorFileError`). ``realtime=True`` plays
    the frames at their recorded times from :meth:`start`; ``realtime=False`` makes every frame
    available at once (``frames_after(-1)`` returns them all, ``latest_frame`` the last one,
    ``finished`` is True), for processing as fast as possible."""

    def __init__(self, path, layout=None, realtime=True, clock=time.perf_counter):
        from ..sensorfile import read_sensor_csv

        layout = _default_layout() if layout is None else layout
        recording = read_sensor_csv(path, layout=layout)
        self.path = path
        super().__init__(recording.times, recording.frames, layout,
                         _frame_rate(recording.times, path), realtime, clock)


class SimulatedSource(_ArraySource):
    """The simulated sensors of a BVH take (``sensing.ideal.simulate_readings``, the simulation the
    database uses, with its synthetic T-pose frame 0 dropped by ``database.read_take``), or of
    a ``motion`` given instead of a file (e.g. the calibration routine), at ``fps``.
    ``realtime`` as for :class:`ReplaySource`. Frame times start at 0 s."""

    def __init__(self, bvh_path=None, layout=None, seed=0, realtime=True, fps=60.0,
                 clock=time.perf_counter, motion=None):
        from ..build import read_take
        from ..sensing.ideal import simulate_readings

        if (bvh_path is None) == (motion is None):
            raise ValueError("SimulatedSource: give either a BVH take or a motion")
        layout = _default_layout() if layout is None else layout
        self.tpose_dropped = False
        if motion is None:
            motion, self.tpose_dropped = read_take(bvh_path)
        frames = simulate_readings(motion, layout, seed=seed, fps=fps)
        self.path = bvh_path
        self.motion = motion
        super().__init__(np.arange(len(frames)) / fps, frames, layout, fps, realtime, clock)
