"""A simulated Wii Remote (+ Nunchuk) behind an object that duck-types cython-hidapi's ``device``.

:class:`SimulatedRemote` models the remote's side of the protocol as the project notes describe
it: EEPROM calibration blocks with checksums, extension registers (all FF until the 0x55/0x00
init, then id ``00 00 A4 20 00 00`` and calibration), the mode reset on every 0x20, acks and
NACKs (error 7 with nothing plugged), busy replies, 0x21 replies in 16-byte chunks, hot-plug,
dropped packets, disconnects and Windows-style reads padded to 22 bytes.

:class:`FakeHidDevice` is what ``open_path`` / ``read`` / ``write`` see; :class:`FakeHidModule`
stands in for the ``hid`` / ``hidraw`` module (``enumerate`` and ``device``).
"""

import threading
import time
from collections import deque

WIIBREW_BLOCK = bytes.fromhex("82 82 82 15 9C 9C 9E 38 40 3E")
NUNCHUK_CAL = bytes([0x80, 0x80, 0x80, 0x00, 0xB3, 0xB3, 0xB3, 0x00,
                     0xE0, 0x20, 0x80, 0xE0, 0x20, 0x80, 0x00, 0x00])
NUNCHUK_ID = bytes.fromhex("00 00 A4 20 00 00")
REPORT_LENGTH = {0x30: 3, 0x31: 6, 0x32: 11, 0x33: 18, 0x34: 22, 0x35: 22, 0x36: 22, 0x37: 22}


def wiimote_accel_bytes(raw):
    """Bytes 1..5 of a 0x31/0x35 report for raw 10-bit (x, y, z) (y, z bit 0 are not sent)."""
    x, y, z = raw
    b1 = (x & 0x3) << 5
    b2 = ((y >> 1) & 1) << 5 | ((z >> 1) & 1) << 6
    return bytes([b1, b2, x >> 2, y >> 2, z >> 2])


def nunchuk_bytes(raw, stick=(128, 128), buttons_released=True):
    """The 6 unencrypted Nunchuk bytes for raw 10-bit (x, y, z)."""
    x, y, z = raw
    e5 = (z & 3) << 6 | (y & 3) << 4 | (x & 3) << 2 | (0x03 if buttons_released else 0)
    return bytes([stick[0], stick[1], x >> 2, y >> 2, z >> 2, e5])


class SimulatedRemote:
    """The remote's behaviour. Thread-safe: the reader thread calls :meth:`output` and
    :meth:`next_input`, the test thread plugs, unplugs, injects faults and changes readings.

    ``data_period`` (s) paces data reports in real time; 0 gives one whenever the input queue is
    empty (deterministic single-thread tests). ``pad_reads`` pads every read to 22 bytes with
    stale bytes, as Windows does. ``eeprom_blocks`` are the 20 bytes at 0x16.
    """

    def __init__(self, serial="00:1f:32:00:00:01", path=b"/dev/hidraw-fake0", nunchuk=True,
                 eeprom_blocks=WIIBREW_BLOCK + WIIBREW_BLOCK, nunchuk_calibration=NUNCHUK_CAL,
                 accel_raw=(0x209, 0x272, 0x208), nunchuk_raw=(0x200, 0x200, 0x2CC),
                 data_period=0.0, pad_reads=False, battery=0xC0, interleave_data=True):
        self.serial = serial
        self.path = path
        self.eeprom = bytearray(256)
        self.eeprom[0x16:0x16 + len(eeprom_blocks)] = eeprom_blocks
        self.nunchuk_calibration = bytes(nunchuk_calibration)
        self.accel_raw = accel_raw
        self.nunchuk_raw = nunchuk_raw
        self.data_period = data_period
        self.pad_reads = pad_reads
        self.battery = battery
        self.battery_low = False
        self.interleave_data = interleave_data
        self.lock = threading.Condition()
        self.connected = True
        self.plugged = nunchuk
        self._reset_extension()
        self.mode = None
        self.leds = 0
        self.queue = deque()
        self.outputs = []  # every output report received, as bytes
        self.busy_reads = 0  # answer this many next reads with busy (0x22 .. 17 04)
        self.busy_writes = 0  # answer this many next writes with busy
        self.drop_replies = 0  # silently lose this many next 0x21/0x22 replies
        self.drop_data_every = 0  # lose every n-th data report (0 = none)
        self.ignore_reads = 0  # swallow this many next 0x17 requests (no reply at all)
        self._data_count = 0
        self._next_data = 0.0
        self._last_read = bytes(22)

    # ---- test controls ----------------------------------------------------------------------

    def _reset_extension(self):
        self.registers = bytearray(b"\xff" * 256)
        self.enable_stage = 0

    def plug_nunchuk(self):
        """Plug a Nunchuk in: its registers read FF until initialised; a status report follows."""
        with self.lock:
            self.plugged = True
            self._reset_extension()
            self._queue_status()

    def unplug_nunchuk(self):
        """Pull the Nunchuk out; a status report follows."""
        with self.lock:
            self.plugged = False
            self._reset_extension()
            self._queue_status()

    def disconnect(self):
        """The remote goes away: reads raise IOError, writes return -1."""
        with self.lock:
            self.connected = False
            self.lock.notify_all()

    def reconnect(self):
        """The remote comes back, freshly powered: no mode, LEDs blinking, extension uninitialised."""
        with self.lock:
            self.connected = True
            self.mode = None
            self.queue.clear()
            self._reset_extension()

    def inject(self, data):
        """Queue raw bytes as the next input report (garbage tests)."""
        with self.lock:
            self.queue.append(bytes(data))
            self.lock.notify_all()

    def set_readings(self, accel_raw=None, nunchuk_raw=None):
        """Change the raw 10-bit accelerometer counts of the next data reports."""
        with self.lock:
            self.accel_raw = accel_raw or self.accel_raw
            self.nunchuk_raw = nunchuk_raw or self.nunchuk_raw

    def outputs_with_id(self, report_id):
        """The output reports received with ``report_id``."""
        with self.lock:
            return [o for o in self.outputs if o[0] == report_id]

    # ---- the remote's behaviour -------------------------------------------------------------

    def _buttons(self):
        return bytes([0, 0])

    def _queue(self, report):
        self.queue.append(bytes(report))
        self.lock.notify_all()

    def _queue_reply(self, report):
        if self.drop_replies > 0:
            self.drop_replies -= 1
            return
        self._queue(report)
        if self.interleave_data and self.mode is not None:
            self._queue(self._data_report())

    def _queue_status(self):
        flags = (0x01 if self.battery_low else 0) | (0x02 if self.plugged else 0) | self.leds
        self._queue(bytes([0x20]) + self._buttons() + bytes([flags, 0, 0, self.battery]))
        self.mode = None  # every status report resets the reporting mode

    def _ack(self, report_id, error):
        self._queue_reply(bytes([0x22]) + self._buttons() + bytes([report_id, error]))

    def output(self, report):
        """Handle one output report; returns False when disconnected."""
        report = bytes(report)
        with self.lock:
            if not self.connected:
                return False
            self.outputs.append(report)
            handler = {0x11: self._leds, 0x12: self._mode, 0x15: self._status,
                       0x16: self._write, 0x17: self._read}.get(report[0])
            if handler is not None:
                handler(report)
            return True

    def _leds(self, report):
        self.leds = report[1] & 0xF0

    def _mode(self, report):
        self.mode = report[2]
        self._next_data = 0.0

    def _status(self, report):
        self._queue_status()

    def _write(self, report):
        if self.busy_writes > 0:
            self.busy_writes -= 1
            self._ack(0x16, 4)
            return
        space, address, size = report[1] & 0x0C, int.from_bytes(report[2:5], "big"), report[5]
        data = report[6:6 + size]
        if space == 0x04 and address >> 16 == 0xA4:
            if not self.plugged:
                self._ack(0x16, 7)
                return
            offset = address & 0xFF
            if offset == 0xF0 and data[:1] == b"\x55":
                self.enable_stage = 1
            elif offset == 0xFB and data[:1] == b"\x00" and self.enable_stage == 1:
                self.enable_stage = 2
                self.registers[0xFA:0x100] = NUNCHUK_ID
                self.registers[0x20:0x30] = self.nunchuk_calibration
        elif space == 0x00:
            self.eeprom[address:address + size] = data
        self._ack(0x16, 0)

    def _read(self, report):
        if self.ignore_reads > 0:
            self.ignore_reads -= 1
            return
        if self.busy_reads > 0:
            self.busy_reads -= 1
            self._ack(0x17, 4)
            return
        space, address = report[1] & 0x0C, int.from_bytes(report[2:5], "big")
        length = int.from_bytes(report[5:7], "big")
        if space == 0x04 and address >> 16 == 0xA4:
            if not self.plugged:
                self._queue_reply(bytes([0x21]) + self._buttons()
                                  + bytes([0xF7]) + (address & 0xFFFF).to_bytes(2, "big") + bytes(16))
                return
            memory, base = self.registers, address & 0xFF
        else:
            memory, base = self.eeprom, address
        for start in range(0, length, 16):
            chunk = bytes(memory[base + start:base + min(length, start + 16)])
            header = bytes([((len(chunk) - 1) << 4) | 0]) + ((address + start) & 0xFFFF).to_bytes(2, "big")
            self._queue_reply(bytes([0x21]) + self._buttons() + header + chunk + bytes(16 - len(chunk)))

    def _data_report(self):
        report = bytes([self.mode]) + wiimote_accel_bytes(self.accel_raw)
        if self.mode in (0x35, 0x37):
            ext = nunchuk_bytes(self.nunchuk_raw) if self.plugged and self.enable_stage == 2 \
                else b"\xff" * 6
            if self.mode == 0x35:
                report += ext + b"\xff" * 10
            else:
                report += bytes(10) + ext
        return report[:REPORT_LENGTH.get(self.mode, len(report))]

    def _data_due(self, now):
        return self.mode is not None and now >= self._next_data

    def _take_data(self, now):
        self._next_data = now + self.data_period
        self._data_count += 1
        if self.drop_data_every and self._data_count % self.drop_data_every == 0:
            return None
        return self._data_report()

    def next_input(self, timeout_s):
        """The next input report (bytes) within ``timeout_s`` s (None: wait forever), or None.
        Raises IOError once disconnected."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self.lock:
            while True:
                if not self.connected:
                    raise IOError("read error")
                if self.queue:
                    return self._padded(self.queue.popleft())
                now = time.monotonic()
                if self._data_due(now):
                    report = self._take_data(now)
                    if report is not None:
                        return self._padded(report)
                    continue
                wait = None if deadline is None else deadline - now
                if self.mode is not None:
                    wait = self._next_data - now if wait is None else min(wait, self._next_data - now)
                if wait is not None and wait <= 0:
                    return None
                self.lock.wait(wait)

    def _padded(self, report):
        if self.pad_reads and len(report) < 22:
            report = report + self._last_read[len(report):22]
        self._last_read = bytes(report) + self._last_read[len(report):]
        return report


class FakeHidDevice:
    """Duck-types cython-hidapi's ``device`` on top of a :class:`FakeHidModule`'s remotes."""

    def __init__(self, module):
        self.module = module
        self.remote = None
        self.nonblocking = False
        self.closed = False

    def open_path(self, path):
        remote = self.module.remote_at(path)
        if remote is None:
            raise IOError("open failed")
        self.remote = remote

    def write(self, buffer):
        if self.remote is None or self.closed or not self.remote.output(bytes(buffer)):
            return -1
        return len(buffer)

    def read(self, max_length, timeout_ms=0):
        if self.remote is None or self.closed:
            raise IOError("read error")
        if self.nonblocking:
            timeout = 0.0
        else:
            timeout = None if timeout_ms == 0 else timeout_ms / 1000.0
        report = self.remote.next_input(timeout)
        return [] if report is None else list(report[:max_length])

    def set_nonblocking(self, value):
        self.nonblocking = bool(value)
        return 0

    def error(self):
        return "device disconnected" if self.remote is not None and not self.remote.connected else ""

    def close(self):
        self.closed = True


class FakeHidModule:
    """Stands in for the ``hid`` / ``hidraw`` module: ``enumerate`` and ``device``."""

    def __init__(self, remotes=(), others=()):
        self.remotes = list(remotes)
        self.others = list(others)  # extra enumeration dicts (non-Wii devices)
        self.opened = []

    def remote_at(self, path):
        for remote in self.remotes:
            if remote.path == path and remote.connected:
                return remote
        return None

    def enumerate(self, vendor_id=0, product_id=0):
        entries = [dict(path=r.path, vendor_id=0x057E, product_id=0x0306,
                        serial_number=r.serial, release_number=0, manufacturer_string="",
                        product_string="Nintendo RVL-CNT-01", usage_page=1, usage=5,
                        interface_number=-1, bus_type=2)
                   for r in self.remotes if r.connected]
        return entries + list(self.others)

    def device(self):
        device = FakeHidDevice(self)
        self.opened.append(device)
        return device
