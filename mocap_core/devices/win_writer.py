"""Exact-length output reports on Windows, through ctypes (hidapi's own write pads them).

hidapi 0.15.0's Windows ``hid_write`` pads every output report to the device's
``OutputReportByteLength`` (22 bytes for a Wii Remote), and remotes on most Windows Bluetooth
stacks ignore padded reports (LEDs, reporting mode, memory reads). :class:`ExactLengthWriter`
opens the same device interface path a second time and sends each report at its real length:

- ``CreateFileW(path, GENERIC_WRITE, FILE_SHARE_READ | FILE_SHARE_WRITE, OPEN_EXISTING,
  FILE_FLAG_OVERLAPPED)``; ``path`` is the ``path`` bytes of a hidapi enumeration entry
  (UTF-8 text of a ``\\\\?\\hid#...`` device interface path).
- ``WriteFile`` with the exact length, overlapped, waited for at most ``timeout_ms`` ms; on a
  timeout the write is cancelled (``CancelIo``, then the cancellation is waited for so the kernel
  no longer touches the buffer) and the result is -1: a dead remote cannot hang the caller.
- ``ERROR_INVALID_USER_BUFFER`` (the Windows 7 Microsoft stack refuses ``WriteFile`` on HID
  output reports) switches the writer to ``HidD_SetOutputReport`` (hid.dll, synchronous, control
  channel) for good, but only for the original remote, product 0x0306: -TR remotes (0x0330) shut
  down on control-channel output reports, so for them the write fails with -1.

``write`` returns the number of bytes sent or -1, like hidapi's ``write``; a wrapper
(:class:`ExactWriteDevice`) puts the writer under an open hidapi device (reads stay hidapi's);
:func:`exact_writes_wanted` says whether to. The Win32 entry points come
from injectable objects (``kernel32``, ``hid``, ``get_last_error``), loaded from the system DLLs
on first use and only on Windows, so the logic is tested on Linux against a fake. NOTHING HERE
HAS RUN ON REAL WINDOWS OR AGAINST A REAL REMOTE: the call sequence follows the Win32
documentation and the Dolphin/jloehr findings in the project's wiimote-protocol notes.
"""

import ctypes
import functools
import os
import sys
import threading

from ..errors import DeviceError

#: Set to 1 to keep hidapi's padded writes on Windows (the behaviour before this module).
PADDED_WRITES_ENV = "MOCAP_WIN_PADDED_WRITES"
#: Products that may fall back to HidD_SetOutputReport: RVL-CNT-01 only (never -TR, 0x0330).
SET_OUTPUT_REPORT_PRODUCTS = frozenset({0x0306})
#: How long one write may take, ms.
WRITE_TIMEOUT_MS = 1000

GENERIC_WRITE = 0x40000000
FILE_SHARE_READ = 0x1
FILE_SHARE_WRITE = 0x2
OPEN_EXISTING = 3
FILE_FLAG_OVERLAPPED = 0x40000000
WAIT_OBJECT_0 = 0
ERROR_IO_PENDING = 997
ERROR_INVALID_USER_BUFFER = 1784

DWORD = ctypes.c_uint32
BOOL = ctypes.c_int
HANDLE = ctypes.c_void_p
INVALID_HANDLE_VALUE = HANDLE(-1).value


class OVERLAPPED(ctypes.Structure):
    """Win32 ``OVERLAPPED`` (the Offset/OffsetHigh half of its union; Pointer is never used)."""

    _fields_ = [("Internal", ctypes.c_size_t), ("InternalHigh", ctypes.c_size_t),
                ("Offset", DWORD), ("OffsetHigh", DWORD), ("hEvent", HANDLE)]


def _prototype(function, argtypes, restype):
    function.argtypes = argtypes
    function.restype = restype


@functools.lru_cache(maxsize=None)
def load_win32():
    """``(kernel32, hid, get_last_error)`` from the system DLLs, with prototypes set (Windows
    only; :class:`DeviceError` elsewhere). Private ``WinDLL`` instances keep ``ctypes.windll``
    untouched; ``use_last_error`` makes ``ctypes.get_last_error`` reliable."""
    if sys.platform != "win32":
        raise DeviceError(f"exact-length HID writes need Windows (this is {sys.platform})")
    kernel32 = ctypes.WinDLL("kernel32", use_last_error=True)
    hid = ctypes.WinDLL("hid", use_last_error=True)
    overlapped_p, dword_p = ctypes.POINTER(OVERLAPPED), ctypes.POINTER(DWORD)
    _prototype(kernel32.CreateFileW,
               [ctypes.c_wchar_p, DWORD, DWORD, ctypes.c_void_p, DWORD, DWORD, HANDLE], HANDLE)
    _prototype(kernel32.CreateEventW, [ctypes.c_void_p, BOOL, BOOL, ctypes.c_wchar_p], HANDLE)
    _prototype(kernel32.WriteFile, [HANDLE, ctypes.c_void_p, DWORD, dword_p, overlapped_p], BOOL)
    _prototype(kernel32.WaitForSingleObject, [HANDLE, DWORD], DWORD)
    _prototype(kernel32.GetOverlappedResult, [HANDLE, overlapped_p, dword_p, BOOL], BOOL)
    _prototype(kernel32.CancelIo, [HANDLE], BOOL)
    _prototype(kernel32.CloseHandle, [HANDLE], BOOL)
    _prototype(hid.HidD_SetOutputReport, [HANDLE, ctypes.c_void_p, ctypes.c_ulong], ctypes.c_ubyte)
    return kernel32, hid, ctypes.get_last_error


def _path_text(path):
    return path.decode("utf-8") if isinstance(path, bytes) else str(path)


class ExactLengthWriter:
    """A write-only Win32 handle on one HID device; every report goes out at its own length.

    ``path``: hidapi's enumeration path (bytes or str); ``product_id``: the USB product id
    (0x0306 may fall back to ``HidD_SetOutputReport``, anything else never does);
    ``timeout_ms``: the longest one ``WriteFile`` may take. ``kernel32``/``hid``/
    ``get_last_error`` default to :func:`load_win32`'s. :class:`DeviceError` if the device or its
    event cannot be opened. ``error()`` describes the last failure.
    """

    def __init__(self, path, product_id, timeout_ms=WRITE_TIMEOUT_MS, kernel32=None, hid=None,
                 get_last_error=None):
        if kernel32 is None or hid is None or get_last_error is None:
            system = load_win32()
            kernel32, hid, get_last_error = (kernel32 or system[0], hid or system[1],
                                             get_last_error or system[2])
        self.kernel32, self.hid, self.get_last_error = kernel32, hid, get_last_error
        self.path = _path_text(path)
        self.product_id = product_id
        self.timeout_ms = timeout_ms
        self.use_set_output_report = False
        self.last_error = ""
        self._lock = threading.Lock()
        self.handle = self._open()
        self.event = kernel32.CreateEventW(None, True, False, None)
        if not self.event:
            error = self.get_last_error()
            self._close_handle()
            raise DeviceError(f"cannot create a write event for {self.path!r} (Windows error {error})")

    def _open(self):
        handle = self.kernel32.CreateFileW(self.path, GENERIC_WRITE, FILE_SHARE_READ | FILE_SHARE_WRITE,
                                           None, OPEN_EXISTING, FILE_FLAG_OVERLAPPED, None)
        if handle is None or handle == INVALID_HANDLE_VALUE:
            raise DeviceError(f"cannot open {self.path!r} for writing (Windows error "
                              f"{self.get_last_error()}); set {PADDED_WRITES_ENV}=1 to use "
                              "hidapi's padded writes instead")
        return handle

    def write(self, report):
        """Send one output report (bytes-like, byte 0 = report id) at its exact length; returns
        the bytes written or -1 (see ``error()``)."""
        data = bytes(report)
        with self._lock:
            self.last_error = ""
            if self.handle is None:
                return self._fail("device closed")
            if self.use_set_output_report:
                return self._set_output_report(data)
            return self._write_file(data)

    def _write_file(self, data):
        buffer = ctypes.create_string_buffer(data, len(data))
        overlapped = OVERLAPPED(hEvent=self.event)
        written = DWORD(0)
        if not self.kernel32.WriteFile(self.handle, buffer, len(data), None, ctypes.pointer(overlapped)):
            error = self.get_last_error()
            if error == ERROR_INVALID_USER_BUFFER:
                return self._fall_back(data)
            if error != ERROR_IO_PENDING:
                return self._fail(f"WriteFile failed (Windows error {error})")
            if self.kernel32.WaitForSingleObject(self.event, self.timeout_ms) != WAIT_OBJECT_0:
                self.kernel32.CancelIo(self.handle)
                self.kernel32.GetOverlappedResult(self.handle, ctypes.pointer(overlapped),
                                                  ctypes.pointer(written), True)
                return self._fail(f"WriteFile timed out after {self.timeout_ms} ms")
        if not self.kernel32.GetOverlappedResult(self.handle, ctypes.pointer(overlapped),
                                                 ctypes.pointer(written), False):
            error = self.get_last_error()
            if error == ERROR_INVALID_USER_BUFFER:
                return self._fall_back(data)
            return self._fail(f"WriteFile failed (Windows error {error})")
        return written.value

    def _fall_back(self, data):
        if self.product_id not in SET_OUTPUT_REPORT_PRODUCTS:
            product = "unknown" if self.product_id is None else f"{self.product_id:#06x}"
            return self._fail("WriteFile refused (ERROR_INVALID_USER_BUFFER); HidD_SetOutputReport is "
                              f"used only for product 0x0306, this is {product} (-TR remotes shut down)")
        self.use_set_output_report = True
        return self._set_output_report(data)

    def _set_output_report(self, data):
        buffer = ctypes.create_string_buffer(data, len(data))
        if not self.hid.HidD_SetOutputReport(self.handle, buffer, len(data)):
            return self._fail(f"HidD_SetOutputReport failed (Windows error {self.get_last_error()})")
        return len(data)

    def _fail(self, message):
        self.last_error = message
        return -1

    def error(self):
        """The last failure as text ("" if none)."""
        return self.last_error

    def _close_handle(self):
        self.kernel32.CloseHandle(self.handle)
        self.handle = None

    def close(self):
        """Close the handle and the event (again: nothing)."""
        with self._lock:
            if self.handle is None:
                return
            self._close_handle()
            self.kernel32.CloseHandle(self.event)
            self.event = None


class ExactWriteDevice:
    """A hidapi ``device`` whose ``write`` goes through an :class:`ExactLengthWriter`; every
    other method (``read``, ``set_nonblocking``, ...) is the device's own."""

    def __init__(self, device, writer):
        self.device = device
        self.writer = writer

    def write(self, buffer):
        """Send one report (list of ints or bytes); bytes written or -1."""
        return self.writer.write(bytes(buffer))

    def error(self):
        """The writer's last failure, else hidapi's error text."""
        return self.writer.error() or self.device.error()

    def close(self):
        """Close the write handle, then the hidapi device."""
        self.writer.close()
        self.device.close()

    def __getattr__(self, name):
        return getattr(self.device, name)


def exact_writes_wanted(platform=None, environ=None):
    """True on Windows (``platform`` default ``sys.platform``) unless ``MOCAP_WIN_PADDED_WRITES``
    is set to anything but "" or "0" in ``environ`` (default ``os.environ``)."""
    padded = (os.environ if environ is None else environ).get(PADDED_WRITES_ENV, "") not in ("", "0")
    return (platform or sys.platform) == "win32" and not padded
