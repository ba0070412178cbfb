"""The Windows exact-length writer against a fake kernel32/hid.dll that records every call (this
machine has no Windows: the real DLLs are never loaded here), and its wiring in
``hid_transport.open_device`` (platform injected, the MOCAP_WIN_PADDED_WRITES switch)."""

import ctypes
import sys

import pytest

from fake_wiimote import FakeHidModule
from mocap_core.devices import hid_transport, win_writer
from mocap_core.devices.hid_transport import Disconnected, HIDTransport
from mocap_core.devices.reader import WiimoteReader
from mocap_core.devices.wiimote import leds_report, read_memory_report, write_memory_report
from mocap_core.errors import DeviceError
from test_wiimote_reader import remotes

WIN_PATH = b"\\\\?\\hid#{00001124-0000-1000-8000-00805f9b34fb}_vid&0002057e_pid&0306#8&1b2c&0&0000#{4d1e55b2-f16f-11cf-88cb-001111000030}"
HANDLE, EVENT = 0x1F0, 0x2A4
WAIT_TIMEOUT = 0x102
ERROR_OPERATION_ABORTED = 995
ERROR_GEN_FAILURE = 31


class FakeKernel32:
    """Records the calls; ``write_error`` fails WriteFile at once, ``pending`` makes it pend,
    ``wait_result`` is what the wait on the event returns, ``overlapped_error`` fails the result.
    ``sink(bytes)`` receives what a successful WriteFile sent."""

    def __init__(self, write_error=None, pending=True, wait_result=0, overlapped_error=None,
                 open_fails=False, event_fails=False, sink=None):
        self.write_error, self.pending, self.wait_result = write_error, pending, wait_result
        self.overlapped_error, self.open_fails, self.event_fails = overlapped_error, open_fails, event_fails
        self.sink = sink
        self.calls = []
        self.last_error = 0
        self.cancelled = False
        self.length = 0

    def names(self):
        return [call[0] for call in self.calls]

    def CreateFileW(self, path, access, share, security, disposition, flags, template):
        self.calls.append(("CreateFileW", path, access, share, security, disposition, flags, template))
        if self.open_fails:
            self.last_error = 5  # ERROR_ACCESS_DENIED
            return win_writer.INVALID_HANDLE_VALUE
        return HANDLE

    def CreateEventW(self, security, manual_reset, initial_state, name):
        self.calls.append(("CreateEventW", manual_reset, initial_state))
        if self.event_fails:
            self.last_error = 8
            return None
        return EVENT

    def WriteFile(self, handle, buffer, length, written, overlapped):
        self.calls.append(("WriteFile", handle, buffer.raw, length, written, overlapped.contents.hEvent))
        self.length = length
        if self.write_error is not None:
            self.last_error = self.write_error
            return 0
        if self.sink is not None:
            self.sink(ctypes.string_at(buffer, length))
        if self.pending:
            self.last_error = win_writer.ERROR_IO_PENDING
            return 0
        return 1

    def WaitForSingleObject(self, event, timeout_ms):
        self.calls.append(("WaitForSingleObject", event, timeout_ms))
        return self.wait_result

    def GetOverlappedResult(self, handle, overlapped, written, wait):
        self.calls.append(("GetOverlappedResult", handle, bool(wait)))
        if self.cancelled:
            self.last_error = ERROR_OPERATION_ABORTED
            return 0
        if self.overlapped_error is not None:
            self.last_error = self.overlapped_error
            return 0
        written.contents.value = self.length
        return 1

    def CancelIo(self, handle):
        self.calls.append(("CancelIo", handle))
        self.cancelled = True
        return 1

    def CloseHandle(self, handle):
        self.calls.append(("CloseHandle", handle))
        return 1


class FakeHidDll:
    """Records HidD_SetOutputReport calls (handle, bytes, length); ``result`` is its BOOLEAN."""

    def __init__(self, result=1):
        self.result = result
        self.calls = []

    def HidD_SetOutputReport(self, handle, buffer, length):
        self.calls.append((handle, ctypes.string_at(buffer, length), length))
        return self.result


def make_writer(product_id=0x0306, hid=None, **kernel_options):
    kernel32 = FakeKernel32(**kernel_options)
    hid = hid or FakeHidDll()
    writer = win_writer.ExactLengthWriter(WIN_PATH, product_id, timeout_ms=250, kernel32=kernel32,
                                          hid=hid, get_last_error=lambda: kernel32.last_error)
    return writer, kernel32, hid


def test_overlapped_matches_the_win32_layout():
    pointer = ctypes.sizeof(ctypes.c_void_p)
    assert ctypes.sizeof(win_writer.OVERLAPPED) == 2 * pointer + 8 + pointer  # 32 on Win64, 20 on Win32
    assert win_writer.OVERLAPPED.hEvent.offset == 2 * pointer + 8


def test_opens_the_hidapi_path_for_overlapped_shared_writing():
    writer, kernel32, _ = make_writer()
    name, path, access, share, security, disposition, flags, template = kernel32.calls[0]
    assert name == "CreateFileW" and path == WIN_PATH.decode() and path.startswith("\\\\?\\hid#")
    assert access == 0x40000000 and share == 0x3 and disposition == 3 and flags == 0x40000000
    assert security is None and template is None
    assert kernel32.calls[1] == ("CreateEventW", True, False)
    assert writer.handle == HANDLE and writer.event == EVENT


@pytest.mark.parametrize("report", [leds_report(0), read_memory_report(0x00, 0x16, 20),
                                    write_memory_report(0x04, 0xA400F0, b"\x55")],
                         ids=["leds-2", "read-memory-7", "write-memory-22"])
@pytest.mark.parametrize("pending", [True, False], ids=["pending", "at-once"])
def test_reports_go_out_at_their_exact_length(report, pending):
    writer, kernel32, hid = make_writer(pending=pending)
    assert writer.write(report) == len(report)
    write = next(call for call in kernel32.calls if call[0] == "WriteFile")
    assert write[1] == HANDLE and write[2] == report and write[3] == len(report)
    assert write[4] is None and write[5] == EVENT  # no byte-count pointer with OVERLAPPED
    waits = [call for call in kernel32.calls if call[0] == "WaitForSingleObject"]
    assert waits == ([("WaitForSingleObject", EVENT, 250)] if pending else [])
    assert kernel32.calls[-1] == ("GetOverlappedResult", HANDLE, False)
    assert hid.calls == [] and writer.error() == ""


def test_the_sizes_the_protocol_sends():
    writer, kernel32, _ = make_writer()
    assert writer.write(bytes.fromhex("11 10")) == 2
    assert writer.write(write_memory_report(0x04, 0xA400FB, b"\x00")) == 22
    assert [call[3] for call in kernel32.calls if call[0] == "WriteFile"] == [2, 22]


def test_a_write_that_times_out_is_cancelled_and_fails():
    writer, kernel32, _ = make_writer(wait_result=WAIT_TIMEOUT)
    assert writer.write(leds_report(1)) == -1
    assert kernel32.names()[-3:] == ["WaitForSingleObject", "CancelIo", "GetOverlappedResult"]
    assert kernel32.calls[-2] == ("CancelIo", HANDLE)
    assert kernel32.calls[-1] == ("GetOverlappedResult", HANDLE, True)  # waits out the cancel
    assert "timed out after 250 ms" in writer.error()


def test_invalid_user_buffer_falls_back_to_set_output_report_for_the_original_remote():
    writer, kernel32, hid = make_writer(product_id=0x0306, write_error=win_writer.ERROR_INVALID_USER_BUFFER)
    assert writer.write(leds_report(0)) == 2
    assert hid.calls == [(HANDLE, bytes.fromhex("11 10"), 2)]
    report = write_memory_report(0x04, 0xA400F0, b"\x55")
    assert writer.write(report) == 22
    assert hid.calls[-1] == (HANDLE, report, 22)
    assert kernel32.names().count("WriteFile") == 1  # the fallback sticks


def test_invalid_user_buffer_from_the_overlapped_result_also_falls_back():
    writer, kernel32, hid = make_writer(overlapped_error=win_writer.ERROR_INVALID_USER_BUFFER)
    assert writer.write(leds_report(2)) == 2 and hid.calls == [(HANDLE, bytes.fromhex("11 40"), 2)]


@pytest.mark.parametrize("product_id", [0x0330, None], ids=["TR", "unknown"])
def test_tr_and_unknown_remotes_never_get_set_output_report(product_id):
    writer, kernel32, hid = make_writer(product_id=product_id,
                                        write_error=win_writer.ERROR_INVALID_USER_BUFFER)
    assert writer.write(leds_report(0)) == -1
    assert writer.write(leds_report(0)) == -1
    assert hid.calls == [] and kernel32.names().count("WriteFile") == 2
    assert "-TR remotes shut down" in writer.error()


def test_a_failed_set_output_report_is_minus_one():
    writer, _, hid = make_writer(hid=FakeHidDll(result=0), write_error=win_writer.ERROR_INVALID_USER_BUFFER)
    assert writer.write(leds_report(0)) == -1 and len(hid.calls) == 1
    assert "HidD_SetOutputReport failed" in writer.error()


def test_other_write_errors_are_minus_one_with_the_code():
    writer, kernel32, hid = make_writer(write_error=ERROR_GEN_FAILURE)
    assert writer.write(leds_report(0)) == -1
    assert "Windows error 31" in writer.error() and hid.calls == []
    assert "WaitForSingleObject" not in kernel32.names()
    kernel32.write_error = None
    assert writer.write(leds_report(0)) == 2 and writer.error() == ""


def test_close_closes_the_handle_and_the_event_once():
    writer, kernel32, _ = make_writer()
    writer.close()
    writer.close()
    assert [call for call in kernel32.calls if call[0] == "CloseHandle"] == [
        ("CloseHandle", HANDLE), ("CloseHandle", EVENT)]
    assert writer.write(leds_report(0)) == -1 and writer.error() == "device closed"
    assert "WriteFile" not in kernel32.names()


def test_open_failures_raise_device_error_and_leak_no_handle():
    with pytest.raises(DeviceError, match="Windows error 5.*MOCAP_WIN_PADDED_WRITES=1"):
        make_writer(open_fails=True)
    kernel32 = FakeKernel32(event_fails=True)
    with pytest.raises(DeviceError, match="write event"):
        win_writer.ExactLengthWriter(WIN_PATH, 0x0306, kernel32=kernel32, hid=FakeHidDll(),
                                     get_last_error=lambda: kernel32.last_error)
    assert kernel32.calls[-1] == ("CloseHandle", HANDLE)


def test_the_system_dlls_are_loaded_only_on_windows(monkeypatch):
    monkeypatch.setattr(sys, "platform", "linux")
    with pytest.raises(DeviceError, match="need Windows"):
        win_writer.ExactLengthWriter(WIN_PATH, 0x0306)


def test_exact_writes_only_on_win32_unless_switched_off():
    assert win_writer.exact_writes_wanted("win32", {})
    assert win_writer.exact_writes_wanted("win32", {"MOCAP_WIN_PADDED_WRITES": "0"})
    assert not win_writer.exact_writes_wanted("win32", {"MOCAP_WIN_PADDED_WRITES": "1"})
    for platform in ("linux", "darwin", "cygwin"):
        assert not win_writer.exact_writes_wanted(platform, {})


@pytest.fixture
def fake_windows(monkeypatch):
    """A fake hidapi module with one remote, and fake DLLs that deliver writes to it."""
    module = FakeHidModule(remotes(1))
    remote = module.remotes[0]
    kernel32 = FakeKernel32(sink=remote.output)
    hid = FakeHidDll()
    monkeypatch.setattr(win_writer, "load_win32", lambda: (kernel32, hid, lambda: kernel32.last_error))
    monkeypatch.delenv("MOCAP_WIN_PADDED_WRITES", raising=False)
    return module, remote, kernel32


def test_open_device_wraps_only_on_win32(fake_windows):
    module, remote, kernel32 = fake_windows
    plain = hid_transport.open_device(remote.path, module, platform="linux")
    assert plain is module.opened[-1] and kernel32.calls == []
    wrapped = hid_transport.open_device(remote.path, module, platform="win32")
    assert isinstance(wrapped, win_writer.ExactWriteDevice) and wrapped.device is module.opened[-1]
    assert wrapped.writer.product_id == 0x0306  # looked up in the enumeration by path
    assert kernel32.calls[0][1] == remote.path.decode()
    tr = hid_transport.open_device(remote.path, module, product_id=0x0330, platform="win32")
    assert tr.writer.product_id == 0x0330


def test_padded_writes_switch_keeps_hidapis_device(fake_windows, monkeypatch):
    module, remote, kernel32 = fake_windows
    monkeypatch.setenv("MOCAP_WIN_PADDED_WRITES", "1")
    device = hid_transport.open_device(remote.path, module, platform="win32")
    assert device is module.opened[-1] and kernel32.calls == []


def test_wrapped_device_writes_exactly_and_reads_through_hidapi(fake_windows):
    module, remote, kernel32 = fake_windows
    transport = HIDTransport(hid_transport.open_device(remote.path, module, platform="win32"),
                             clock=lambda: 0.0)
    assert transport.write(bytes.fromhex("15 00")) == 2
    assert remote.outputs == [bytes.fromhex("15 00")]
    assert transport.read(100)[0] == 0x20  # the status reply, read by hidapi's device
    kernel32.write_error = ERROR_GEN_FAILURE
    with pytest.raises(Disconnected, match="Windows error 31"):
        transport.write(leds_report(0))
    transport.close()
    assert module.opened[-1].closed and ("CloseHandle", HANDLE) in kernel32.calls


def test_open_device_closes_hidapis_device_when_the_write_handle_fails(fake_windows):
    module, remote, kernel32 = fake_windows
    kernel32.open_fails = True
    with pytest.raises(DeviceError, match="for writing"):
        hid_transport.open_device(remote.path, module, platform="win32")
    assert module.opened[-1].closed


def test_reader_handshake_through_the_exact_writer(fake_windows):
    module, remote, kernel32 = fake_windows
    reader = WiimoteReader(backend=module, read_timeout=0.02, reconnect_interval=0.05, op_timeout=0.3,
                           open_device=lambda path: hid_transport.open_device(path, module, platform="win32"))
    with reader:
        assert reader.wait_ready(1, timeout=5.0) == 1
        assert reader.slot_status(0).extension == "nunchuk"
    sizes = {call[2][0]: call[3] for call in kernel32.calls if call[0] == "WriteFile"}
    assert sizes[0x11] == 2 and sizes[0x15] == 2 and sizes[0x17] == 7 and sizes[0x16] == 22
    assert sizes[0x12] == 3
    assert remote.outputs[0] == bytes.fromhex("11 10") and module.opened[-1].closed
    assert len(remote.outputs) == kernel32.names().count("WriteFile")  # none through hidapi
