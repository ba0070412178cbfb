"""The sensor CSV file: synchronized sensor frames, one row per frame.

Format: a header ``time,<sensor>_x,<sensor>_y,<sensor>_z,...`` (sensor names from the layout,
e.g. ``left_forearm``), then one row per frame: the time in seconds and the readings in g, comma
separated, LF or CRLF line ends. Times strictly increase; readings are finite.

Files are written incrementally by :class:`SensorCSVWriter`, which flushes and fsyncs at least
once per ``flush_interval`` (:data:`FLUSH_INTERVAL`, 0.25 s), so a crash loses at most that
much. A crash mid-write leaves a truncated last line (fewer fields, or no line end);
:func:`read_sensor_csv` drops that line with a warning and loads the rest. Every other defect
raises :class:`SensorFileError` as ``file:line: message``.
"""

import contextlib
import math
import os
import time
import warnings
from dataclasses import dataclass

import numpy as np

from . import limits
from .errors import SensorFileError
from .fileio import not_a_regular_file, replacing

AXES = ("x", "y", "z")

#: Seconds between the syncs of :class:`SensorCSVWriter`: the most a crash can lose.
FLUSH_INTERVAL = 0.25


@dataclass
class SensorRecording:
    """Sensor frames read from a file: ``times (n,) float64`` s, ``frames (n, 3S) float32`` g,
    ``sensor_names`` (S names; frame columns are x, y, z of each sensor in this order)."""

    times: np.ndarray
    frames: np.ndarray
    sensor_names: list

    @property
    def n_frames(self):
        """Number of frames n."""
        return len(self.times)


def gap_problem(times):
    """Why the frame ``times (n,)`` s of a recording have a gap, or None: ``"a gap of 5 s in the
    times (from 0.5 s to 5.5 s): frames are missing (at most 1 s)"`` for a step longer than
    ``limits.MAX_GAP_S`` (frames were lost, or the clock jumped)."""
    times = np.asarray(times, dtype=np.float64)
    steps = np.diff(times)
    if len(steps) == 0 or not steps.max() > limits.MAX_GAP_S:
        return None
    i = int(np.argmax(steps))
    return (f"a gap of {steps[i]:.4g} s in the times (from {times[i]:.6g} s to "
            f"{times[i + 1]:.6g} s): frames are missing (at most {limits.MAX_GAP_S:g} s)")


def header_fields(sensor_names):
    """The CSV header fields: ``["time", "<s>_x", "<s>_y", "<s>_z", ...]``."""
    return ["time"] + [f"{name}_{axis}" for name in sensor_names for axis in AXES]


def check_sensor_names(sensor_names):
    """``sensor_names`` as a list of str, valid as CSV column prefixes: at least one, unique,
    non-empty, printable, no comma, quote or whitespace; ValueError otherwise."""
    names = [str(name) for name in sensor_names]
    if not names:
        raise ValueError("at least one sensor name is needed")
    for name in names:
        if (not name or any(c in name for c in ',"') or name != "".join(name.split())
                or not name.isprintable()):
            raise ValueError(f"sensor name {name!r} cannot be a CSV column prefix")
    if len(set(names)) != len(names):
        raise ValueError(f"sensor names must be unique, got {names}")
    return names


def _parse_header(path, line):
    """Sensor names from the header line; SensorFileError naming the offending field."""
    fields = [field.strip() for field in line.split(",")]
    if fields[0] != "time":
        raise SensorFileError(f"{path}:1: header field 1 is {fields[0]!r}, expected 'time'")
    if len(fields) < 4 or (len(fields) - 1) % 3:
        raise SensorFileError(
            f"{path}:1: header has {len(fields) - 1} reading columns, expected "
            f"<sensor>_x,<sensor>_y,<sensor>_z triples"
        )
    names = []
    for start in range(1, len(fields), 3):
        name = fields[start].rpartition("_")[0]
        for offset, axis in enumerate(AXES):
            field = fields[start + offset]
            if not name or field != f"{name}_{axis}":
                expected = f"{name}_{axis}" if name else f"<sensor>_{axis}"
                raise SensorFileError(
                    f"{path}:1: header field {start + offset + 1} is {field!r}, "
                    f"expected {expected!r}"
                )
        if name in names:
            raise SensorFileError(f"{path}:1: sensor {name!r} appears twice in the header")
        names.append(name)
    return names


def _parse_row(path, number, line, n_fields):
    """Float64 values of one data line; SensorFileError ``file:line: message``."""
    fields = line.split(",")
    if len(fields) != n_fields:
        raise SensorFileError(f"{path}:{number}: {len(fields)} fields, expected {n_fields}")
    try:
        return [float(field) for field in fields]
    except ValueError:
        bad = next(i for i, f in enumerate(fields) if not _is_number(f))
        raise SensorFileError(
            f"{path}:{number}: field {bad + 1} is {fields[bad].strip()!r}, not a number"
        ) from None


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_table(path, table, line_numbers):
    """Reject non-finite values, readings beyond ``limits.MAX_READING_G`` and non-increasing
    times."""
    finite = np.isfinite(table)
    with np.errstate(invalid="ignore"):
        finite[:, 1:] &= np.abs(table[:, 1:]) <= limits.MAX_READING_G
    if not finite.all():
        row, field = np.argwhere(~finite)[0]
        what = "not finite" if not np.isfinite(table[row, field]) else \
            f"beyond +-{limits.MAX_READING_G:g} g"
        raise SensorFileError(
            f"{path}:{line_numbers[row]}: field {field + 1} is {what} ({table[row, field]})"
        )
    steps = np.diff(table[:, 0])
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 1
        raise SensorFileError(
            f"{path}:{line_numbers[row]}: time {table[row, 0]} does not increase "
            f"(previous {table[row - 1, 0]})"
        )


def read_sensor_csv(path, layout=None):
    """Read a sensor CSV into a :class:`SensorRecording`.

    With ``layout`` (a :class:`sensors.SensorLayout`, or anything with ``names``), the frames are
    reordered to the layout's sensor order; a layout sensor missing from the file is an error,
    file sensors the layout lacks are ignored. A truncated last line (fewer fields, or no line
    end) is dropped with a warning. Blank lines are skipped. Raises SensorFileError
    (``file:line: message``) for anything else that is wrong: bad header, wrong field count,
    non-numeric or non-finite field, time not strictly increasing.
    """
    path = os.fspath(path)
    problem = not_a_regular_file(path)
    if problem:
        raise SensorFileError(f"{path}: cannot read: {problem}")
    try:
        with open(path, encoding="utf-8", newline="") as handle:
            text = handle.read(limits.MAX_TEXT_BYTES + 1)
    except OSError as error:
        raise SensorFileError(f"{path}: cannot read: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise SensorFileError(f"{path}: not a text file ({error.reason})") from None
    if len(text) > limits.MAX_TEXT_BYTES:
        raise SensorFileError(f"{path}: more than {limits.MAX_TEXT_BYTES // 2 ** 20} MiB, "
                              "larger than this program reads")
    lines = text.split("\n")
    terminated = lines[-1] == ""
    if terminated:
        lines.pop()
    lines = [line[:-1] if line.endswith("\r") else line for line in lines]
    if not lines or not lines[0].strip():
        raise SensorFileError(f"{path}:1: empty file, expected a header starting with 'time'")
    names = _parse_header(path, lines[0])
    n_fields = 1 + 3 * len(names)
    rows, line_numbers = [], []
    last = len(lines) - 1
    for index in range(1, len(lines)):
        line = lines[index]
        if not line.strip():
            continue
        if index == last and (not terminated or line.count(",") < n_fields - 1):
            warnings.warn(f"{path}:{index + 1}: truncated last line dropped", stacklevel=2)
            break
        rows.append(_parse_row(path, index + 1, line, n_fields))
        line_numbers.append(index + 1)
    table = np.array(rows, dtype=np.float64).reshape(len(rows), n_fields)
    _check_table(path, table, line_numbers)
    recording = SensorRecording(table[:, 0].copy(), table[:, 1:].astype(np.float32), names)
    return recording if layout is None else _reorder(path, recording, list(layout.names))


def _reorder(path, recording, wanted):
    """The recording with the frame columns of the ``wanted`` sensors, in that order."""
    missing = [name for name in wanted if name not in recording.sensor_names]
    if missing:
        names = recording.sensor_names
        listed = ", ".join(names[:12]) + (f", ... ({len(names)} sensors)" if len(names) > 12
                                          else "")
        raise SensorFileError(
            f"{path}:1: sensor {missing[0]!r} of the layout is missing (the file has {listed})"
        )
    columns = [3 * recording.sensor_names.index(name) + a for name in wanted for a in range(3)]
    return SensorRecording(recording.times, recording.frames[:, columns], wanted)


def _exists_message(path):
    return f"{path} already exists; refusing to overwrite it (pass overwrite=True)"


class _Rows:
    """The header and the checked rows of one sensor CSV of ``sensor_names`` (S names).

    Times must strictly increase at the written precision (1 us) and readings be finite and
    within ``limits.MAX_READING_G`` (ValueError otherwise), so every file written reads back.
    """

    def __init__(self, sensor_names):
        self.sensor_names = check_sensor_names(sensor_names)
        self._last_time = -math.inf

    def header(self):
        """The header line (with its line end)."""
        return ",".join(header_fields(self.sensor_names)) + "\n"

    def row(self, t, frame):
        """The line of time ``t`` s and ``frame (3S,)`` g (with its line end)."""
        frame = np.asarray(frame, dtype=np.float32).reshape(-1)
        if frame.shape != (3 * len(self.sensor_names),):
            raise ValueError(f"frame has {frame.size} values, expected "
                             f"{3 * len(self.sensor_names)}")
        if not np.all(np.abs(frame) <= limits.MAX_READING_G):
            raise ValueError(f"frame at t={t} has non-finite readings or readings beyond "
                             f"+-{limits.MAX_READING_G:g} g")
        time_text = f"{float(t):.6f}"
        if not float(time_text) > self._last_time:
            raise ValueError(f"time {time_text} s does not increase (previous {self._last_time})")
        self._last_time = float(time_text)
        return time_text + "," + ",".join(f"{v:.9g}" for v in frame.tolist()) + "\n"


class SensorCSVWriter:
    """Write a sensor CSV incrementally: ``write(t, frame)`` per frame, then ``close()``.

    ``sensor_names``: S names; ``frame``: (3S,) g. The header is written and synced at once.
    Rows are flushed to the operating system and synced to the disk (fsync) whenever
    ``flush_interval`` seconds (by ``clock``) have passed since the last sync, by :meth:`write`
    or by :meth:`flush_if_due` (call it on a timer so rows never wait for the next frame), so a
    crash or ``kill -9`` loses at most that much; :meth:`flush` syncs at once.

    An existing file raises FileExistsError unless ``overwrite=True``; then the rows go to a
    temporary file beside it (``fileio.replacing``) that replaces it at :meth:`close`, so the
    old file survives until the new one is complete. Times must strictly increase (at the
    written precision, 1 us) and readings be finite (ValueError otherwise), so every file
    written reads back. Also a context manager.

    A write that fails (a full disk, a file-size limit) raises :class:`SensorFileError`, one line
    saying what was saved: a new file is cut back to the rows synced before the failure (every
    one complete: ``frames_synced``; removed if it holds none), a replaced file is left as it
    was. The writer is closed then; later calls do nothing.
    """

    def __init__(self, path, sensor_names, flush_interval=FLUSH_INTERVAL, overwrite=False,
                 clock=time.monotonic):
        self.path = os.fspath(path)
        self._rows = _Rows(sensor_names)
        self.sensor_names = self._rows.sensor_names
        self.flush_interval = float(flush_interval)
        self.frames_written = 0
        self.frames_synced = 0
        self.failed = False
        self._clock = clock
        self._replacing = None
        self._bytes = self._synced_bytes = 0
        self._last_time = self._synced_time = None
        target = self.path
        if os.path.lexists(self.path):
            if not overwrite:
                raise FileExistsError(_exists_message(self.path))
            self._replacing = replacing(self.path)
            target = self._replacing.__enter__()
        try:
            self._file = open(target, "w" if self._replacing else "x", encoding="utf-8",
                              newline="\n")
        except BaseException:
            if self._replacing is not None:
                self._replacing.__exit__(None, None, None)
            raise
        self._append(self._rows.header())
        self.flush()

    def write(self, t, frame):
        """Append one row: time ``t`` s, ``frame`` (3S,) g."""
        if self.failed:
            return
        self._append(self._rows.row(t, frame))
        self._last_time = float(t)
        self.frames_written += 1
        self.flush_if_due()

    def _append(self, text):
        try:
            self._file.write(text)
        except OSError as error:
            self._fail(error)
        self._bytes += len(text.encode("utf-8"))  # the header's names may be any UTF-8

    def flush_if_due(self):
        """:meth:`flush` if ``flush_interval`` s have passed since the last sync."""
        if not self.failed and self._clock() - self._synced_at >= self.flush_interval:
            self.flush()

    def flush(self):
        """Write buffered rows to the disk (flush and fsync)."""
        if self.failed:
            return
        try:
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as error:
            self._fail(error)
        self._synced_at = self._clock()
        self.frames_synced, self._synced_bytes = self.frames_written, self._bytes
        self._synced_time = self._last_time

    def close(self):
        """Flush, sync and close the file (idempotent); an overwritten file is replaced now."""
        if self.failed or self._file.closed:
            return
        self.flush()
        self._file.close()
        if self._replacing is not None:
            try:
                self._replacing.__exit__(None, None, None)
            except OSError as error:
                self.failed = True
                raise SensorFileError(self._lost_message(error)) from None

    def _fail(self, error):
        """Close the file after the failed write ``error`` and raise what was saved."""
        self.failed = True
        with contextlib.suppress(OSError):
            self._file.close()  # its buffered rows cannot be written: dropped
        if self._replacing is not None:
            with contextlib.suppress(OSError):
                self._replacing.__exit__(type(error), error, None)  # removes the new file
            raise SensorFileError(self._lost_message(error)) from None
        try:
            if self.frames_synced == 0:
                os.remove(self.path)
            else:
                os.truncate(self.path, self._synced_bytes)  # any half-written row goes
        except OSError:
            pass
        raise SensorFileError(self._saved_message(error)) from None

    def _lost_message(self, error):
        return (f"{self.path}: cannot write: {_reason(error)}; the new take was not saved, "
                "the old file is kept as it was")

    def _saved_message(self, error):
        if self.frames_synced == 0:
            return f"{self.path}: cannot write: {_reason(error)}; nothing was saved"
        return (f"{self.path}: cannot write: {_reason(error)}; the take is saved up to there, "
                f"{self.frames_synced} frames ({self._synced_time:.2f} s)")

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()


def _reason(error):
    """The reason of an OSError without the file name."""
    reason = error.strerror or str(error)
    return reason.removeprefix("cannot write: ")


def write_sensor_csv(path, times, frames, sensor_names, overwrite=False):
    """Write ``times (n,)`` s and ``frames (n, 3S)`` g of ``sensor_names`` as a sensor CSV.

    Same rules as :class:`SensorCSVWriter` (no silent overwrite, increasing times, finite
    values). Written through ``fileio.replacing``, so an error never leaves a partial file nor
    damages an existing one.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    frames = np.asarray(frames, dtype=np.float32)
    if frames.ndim != 2 or len(frames) != len(times):
        raise ValueError(f"expected frames ({len(times)}, 3S), got shape {frames.shape}")
    path = os.fspath(path)
    if not overwrite and os.path.lexists(path):
        raise FileExistsError(_exists_message(path))
    rows = _Rows(sensor_names)
    with replacing(path) as partial, open(partial, "w", encoding="utf-8",
                                          newline="\n") as handle:
        handle.write(rows.header())
        for t, frame in zip(times.tolist(), frames):
            handle.write(rows.row(t, frame))
