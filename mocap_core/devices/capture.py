"""HID captures: raw report streams of one remote, written by the reader and decoded offline.

A capture is text, one report a line: ``<seconds> <in|out> <hex bytes separated by spaces>``;
``#`` starts a comment. Decoding feeds the ``in`` reports, at their capture times, through the
same :class:`~.wiimote.WiimoteProtocol` as live data (its calibration replies included), and
resamples the samples to 60 Hz frames with the snapshot buffer.
"""

import math
import threading
from dataclasses import dataclass

import numpy as np

from .. import limits
from ..errors import DeviceError
from ..fileio import not_a_regular_file
from ..sync import SnapshotBuffer
from .wiimote import WiimoteProtocol

DIRECTIONS = ("in", "out")
#: Sensor names of a decoded capture: the remote's accelerometer, then its Nunchuk's.
DECODED_SENSORS = ("wiimote", "nunchuk")


@dataclass(frozen=True)
class CaptureRecord:
    """One line of a capture: ``time`` in s, ``direction`` "in" or "out", the report bytes."""

    time: float
    direction: str
    data: bytes


def format_record(t, direction, data):
    """One capture line (no newline)."""
    return f"{t:.6f} {direction} {' '.join(f'{b:02x}' for b in data)}"


class CaptureWriter:
    """Appends reports to a new capture file (FileExistsError if ``path`` exists), thread-safe,
    line-buffered (a crash keeps what was read).

    Times are written relative to ``t0`` (s; default the first record's time).
    """

    def __init__(self, path, header=(), t0=None):
        self.path = path
        self._file = open(path, "x", encoding="ascii", buffering=1)
        self._lock = threading.Lock()
        self._t0 = t0
        for line in header:
            self._file.write(f"# {line}\n")

    def write(self, t, direction, data):
        """Record one report ``data`` (bytes) seen at ``t`` s in ``direction`` "in"/"out"."""
        with self._lock:
            if self._file.closed:
                return
            if self._t0 is None:
                self._t0 = t
            self._file.write(format_record(t - self._t0, direction, data) + "\n")

    def close(self):
        """Close the file."""
        with self._lock:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def parse_capture_line(line, path="<capture>", number=0):
    """One capture line -> :class:`CaptureRecord`, or None for a blank or comment line."""
    text = line.split("#", 1)[0].strip()
    if not text:
        return None
    fields = text.split()
    where = f"{path}, line {number}"
    if len(fields) < 3:
        raise DeviceError(f"{where}: expected '<seconds> <in|out> <hex bytes>', got {text!r}")
    try:
        t = float(fields[0])
    except ValueError:
        raise DeviceError(f"{where}: time {fields[0]!r} is not a number") from None
    if not math.isfinite(t):
        raise DeviceError(f"{where}: time {fields[0]!r} is not finite")
    if fields[1] not in DIRECTIONS:
        raise DeviceError(f"{where}: direction must be 'in' or 'out', got {fields[1]!r}")
    if any(len(token) > 2 for token in fields[2:]):
        raise DeviceError(f"{where}: bytes must be two hex digits each, got {' '.join(fields[2:])!r}")
    try:
        data = bytes(int(token, 16) for token in fields[2:])
    except ValueError:
        raise DeviceError(f"{where}: bad hex byte in {' '.join(fields[2:])!r}") from None
    return CaptureRecord(t, fields[1], data)


def read_capture(path):
    """Every record of the capture at ``path``; :class:`DeviceError` naming file and line."""
    problem = not_a_regular_file(path)
    if problem:
        raise DeviceError(f"{path}: cannot read the capture: {problem}")
    try:
        with open(path, encoding="ascii", errors="replace") as handle:
            text = handle.read(limits.MAX_TEXT_BYTES + 1)
    except OSError as error:
        raise DeviceError(f"{path}: cannot read the capture: {error.strerror or error}") \
            from None
    if len(text) > limits.MAX_TEXT_BYTES:
        raise DeviceError(f"{path}: more than {limits.MAX_TEXT_BYTES // 2 ** 20} MiB, larger "
                          "than this program reads")
    lines = text.splitlines()
    records = []
    for number, line in enumerate(lines, start=1):
        record = parse_capture_line(line, path, number)
        if record is not None:
            records.append(record)
    return records


@dataclass
class DecodedCapture:
    """A decoded capture: 60 Hz ``times (n,) s`` from 0, ``frames (n, 3S) float32 g`` of
    ``sensor_names`` ("wiimote", and "nunchuk" when the capture has Nunchuk data), starting at
    the first frame where every sensor has a reading; the protocol (counters, calibrations)."""

    times: np.ndarray
    frames: np.ndarray
    sensor_names: list
    protocol: WiimoteProtocol


def decode_capture(records, fps=60.0, path="<capture>", op_timeout=1.0):
    """Run the ``in`` reports of one remote's capture through the live decoding path.

    The protocol starts as the reader does and its output reports are discarded; time is the
    capture's, so its memory operations time out, retry and give up (``op_timeout`` s, the
    reader's default) as they did live, and every retry's answer is in the capture.
    Raises :class:`DeviceError` when the capture holds no accelerometer sample, and, before
    anything is allocated, when ``fps`` or the frames the reports' time span makes at ``fps``
    are beyond ``limits``.
    """
    records = sorted((r for r in records if r.direction == "in"), key=lambda r: r.time)
    if not records:
        raise DeviceError(f"{path}: no input reports in the capture")
    span = records[-1].time - records[0].time
    problem = limits.fps_problem(fps) or limits.frames_problem(math.floor(span * fps) + 2)
    if problem:
        raise DeviceError(f"{path}: the reports span {span:g} s; at {fps:g} Hz: {problem}")
    samples = {kind: [] for kind in DECODED_SENSORS}
    now = [records[0].time]
    protocol = WiimoteProtocol(0, send=lambda report: None, clock=lambda: now[0],
                               on_sample=lambda kind, t, g: samples[kind].append((t, g)),
                               op_timeout=op_timeout, status_interval=math.inf)
    protocol.start()
    for record in records:
        now[0] = record.time
        protocol.handle(record.data, record.time)
        protocol.tick(record.time)
    if not samples["wiimote"]:
        raise DeviceError(f"{path}: no accelerometer data decoded ({protocol.counters.reports} "
                          f"reports, {protocol.counters.garbage} garbage; calibration reply missing?)")
    names = [kind for kind in DECODED_SENSORS if samples[kind]]
    times, frames = _resample([samples[kind] for kind in names], fps)
    return DecodedCapture(times, frames, names, protocol)


def _resample(streams, fps):
    """Per sensor ``[(t, (3,) g)]`` -> 60 Hz ``(times (n,) s from 0, frames (n, 3S))`` through the
    snapshot buffer, from the first frame in which every sensor has a reading."""
    start = min(stream[0][0] for stream in streams)
    end = max(stream[-1][0] for stream in streams)
    buffer = SnapshotBuffer(len(streams), fps=fps, start_time=start)
    for index, stream in enumerate(streams):
        buffer.push_many(index, [t for t, _ in stream], np.stack([g for _, g in stream]))
    times, frames, _fresh = buffer.frames_until(end + 1.0 / fps)
    complete = np.flatnonzero(~np.isnan(frames).any(axis=1))
    first = complete[0] if len(complete) else len(frames)
    times, frames = times[first:], frames[first:]
    return np.asarray(times - start, dtype=np.float64), np.asarray(frames, dtype=np.float32)
