"""The hidapi side: finding Wii Remotes, opening them, and one checked read/write wrapper.

On Linux the ``hidraw`` module of the PyPI ``hidapi`` package is used (its ``hid`` module is the
libusb backend and cannot see Bluetooth remotes); elsewhere ``hid``. Every device quirk of the
binding lives here: ``write`` returns -1 instead of raising, ``read`` raises ``IOError`` once the
device is gone, and Windows reads are padded to 22 bytes (the protocol layer cuts reports by id).

On Windows (``sys.platform == "win32"``) hidapi's ``write`` pads every report to 22 bytes, which
most Windows Bluetooth stacks make remotes ignore, so :func:`open_device` puts the device under a
:class:`~.win_writer.ExactWriteDevice`: writes go out at their exact length through ctypes
(:mod:`.win_writer`), reads stay hidapi's. Set the environment variable
``MOCAP_WIN_PADDED_WRITES=1`` to keep hidapi's padded writes. Not yet checked on Windows.
"""

import sys
from dataclasses import dataclass

from ..errors import DeviceError
from .win_writer import ExactLengthWriter, ExactWriteDevice, exact_writes_wanted

VENDOR_ID = 0x057E
PRODUCT_IDS = (0x0306, 0x0330)  # RVL-CNT-01, RVL-CNT-01-TR
BUS_NAMES = {1: "USB", 2: "Bluetooth"}

#: The udev rules giving the logged-in user access to the remotes' /dev/hidraw nodes. The
#: KERNELS lines match remotes paired natively over Bluetooth (HID device names
#: ``0005:057E:0306.NNNN``, bus 0005 = Bluetooth); the ATTRS line matches USB adapters such as
#: the Mayflash DolphinBar (Dolphin's rule). Not yet checked on hardware.
UDEV_RULE = (
    'KERNEL=="hidraw*", KERNELS=="0005:057E:0306.*", TAG+="uaccess"\n'
    'KERNEL=="hidraw*", KERNELS=="0005:057E:0330.*", TAG+="uaccess"\n'
    'SUBSYSTEM=="hidraw*", ATTRS{idVendor}=="057e", ATTRS{idProduct}=="0306|0330", TAG+="uaccess"\n'
)
UDEV_RULE_FILE = "/etc/udev/rules.d/51-wiimote.rules"

#: Linux setup, quotable in the README: hidraw permissions and the competing kernel driver.
LINUX_HELP = f"""\
Linux setup for Wii Remotes:
  1. Allow your user to open the remotes' /dev/hidraw nodes: save these lines as
     {UDEV_RULE_FILE}
{"".join("       " + line + chr(10) for line in UDEV_RULE.splitlines())}\
     then run: sudo udevadm control --reload-rules && sudo udevadm trigger
     and reconnect the remotes.
  2. Keep the hid-wiimote kernel driver away from them: it re-sends its own reporting mode after
     every status report and fights this reader. Either unbind it for one remote
     (the device name is the folder in /sys/bus/hid/drivers/wiimote/, e.g. 0005:057E:0306.0007):
       echo 0005:057E:0306.0007 | sudo tee /sys/bus/hid/drivers/wiimote/unbind
       echo 0005:057E:0306.0007 | sudo tee /sys/bus/hid/drivers/hid-generic/bind
     or blacklist it for good:
       echo "blacklist hid_wiimote" | sudo tee /etc/modprobe.d/blacklist-hid-wiimote.conf
       sudo modprobe -r hid_wiimote
  3. Pair each remote over Bluetooth with its red SYNC button (bluetoothctl: scan on, pair,
     trust, connect); remotes paired with 1+2 may drop the connection.
"""

OTHER_PLATFORM_HELP = """\
Pair each remote over Bluetooth first (press the red SYNC button under the battery cover).
On Windows, output reports are written at their exact length (MOCAP_WIN_PADDED_WRITES=1 uses
hidapi's padded writes instead; neither is checked on every Bluetooth stack); on macOS
Bluetooth HID pairing of Wii Remotes is unreliable since macOS 12.
"""


@dataclass(frozen=True)
class RemoteInfo:
    """One Wii Remote found by enumeration. ``path`` is what ``open_path`` takes."""

    path: bytes
    serial: str
    product_id: int
    product: str
    bus: str

    @property
    def display_path(self):
        """The path as text."""
        return self.path.decode(errors="replace") if isinstance(self.path, bytes) else str(self.path)


def backend_name(platform=None):
    """``"hidraw"`` on Linux, ``"hid"`` elsewhere."""
    return "hidraw" if (platform or sys.platform).startswith("linux") else "hid"


def load_backend():
    """The hidapi module for this platform; :class:`DeviceError` if hidapi is not installed."""
    name = backend_name()
    try:
        return __import__(name)
    except ImportError as error:
        raise DeviceError(f"the hidapi package is not installed (import {name}: {error}); "
                          "install it with: pip install hidapi") from error


def _remote_info(entry):
    return RemoteInfo(path=entry.get("path", b""), serial=entry.get("serial_number") or "",
                      product_id=entry.get("product_id", 0), product=entry.get("product_string") or "",
                      bus=BUS_NAMES.get(entry.get("bus_type"), "unknown bus"))


def is_wiimote(entry):
    """True for an enumeration entry of a Wii Remote (either product id; balance boards excluded)."""
    return (entry.get("vendor_id") == VENDOR_ID and entry.get("product_id") in PRODUCT_IDS
            and "RVL-WBC" not in (entry.get("product_string") or ""))


def enumerate_hid(backend=None):
    """Every HID device the backend sees, as hidapi's dicts (``[]`` without Bluetooth)."""
    backend = backend or load_backend()
    return list(backend.enumerate(0, 0))


def find_remotes(entries=None, backend=None):
    """The Wii Remotes among ``entries`` (default: a fresh enumeration), one per path."""
    entries = enumerate_hid(backend) if entries is None else entries
    seen, remotes = set(), []
    for entry in entries:
        if is_wiimote(entry) and entry.get("path") not in seen:
            seen.add(entry.get("path"))
            remotes.append(_remote_info(entry))
    return remotes


def no_remotes_message(entries, platform=None):
    """What to tell the user when no remote was found among the enumerated ``entries``."""
    lines = ["No Wii Remotes found (vendor 057E, product 0306 or 0330)."]
    if entries:
        lines.append(f"The {backend_name(platform)} backend sees {len(entries)} other HID device(s):")
        for entry in entries[:12]:
            lines.append(f"  {entry.get('vendor_id', 0):04X}:{entry.get('product_id', 0):04X} "
                         f"{entry.get('product_string') or '(no name)'}")
    else:
        lines.append(f"The {backend_name(platform)} backend sees no HID devices at all "
                     "(no Bluetooth adapter, no permission, or nothing paired).")
    linux = (platform or sys.platform).startswith("linux")
    lines.append(LINUX_HELP if linux else OTHER_PLATFORM_HELP)
    return "\n".join(lines)


def open_device(path, backend=None, product_id=None, platform=None):
    """Open the HID device at ``path`` with the platform backend; :class:`DeviceError` on failure.

    On Windows (``platform``, default ``sys.platform``) the device comes wrapped for exact-length
    writes (see the module docstring); ``product_id`` (default: looked up by path in a fresh
    enumeration) decides whether ``HidD_SetOutputReport`` may be used (0x0306 only).
    """
    backend = backend or load_backend()
    device = backend.device()
    try:
        device.open_path(path)
    except (IOError, OSError) as error:
        raise DeviceError(f"cannot open {path!r}: {error} (permissions? see the Linux setup in "
                          "`python -m mocap_core devices list`)") from error
    if not exact_writes_wanted(platform):
        return device
    if product_id is None:
        product_id = next((entry.get("product_id") for entry in enumerate_hid(backend)
                           if entry.get("path") == path), None)
    try:
        return ExactWriteDevice(device, ExactLengthWriter(path, product_id))
    except DeviceError:
        device.close()
        raise


class Disconnected(DeviceError):
    """The device stopped answering: a failed write (-1) or a read error."""


class HIDTransport:
    """Checked reads and writes on one open hidapi ``device``, optionally logged to a capture.

    ``capture`` is a :class:`~.capture.CaptureWriter` (or None); ``clock()`` gives seconds.
    """

    def __init__(self, device, clock, capture=None):
        self.device = device
        self.clock = clock
        self.capture = capture

    def write(self, report):
        """Send one output report (bytes); raises :class:`Disconnected` when hidapi returns -1."""
        result = self.device.write(list(report))
        if self.capture is not None:
            self.capture.write(self.clock(), "out", report)
        if result is None or result < 0:
            raise Disconnected(f"write failed: {self._error()}")
        return result

    def read(self, timeout_ms):
        """One input report as bytes, or None after ``timeout_ms`` ms without one; raises
        :class:`Disconnected` once the device is gone."""
        try:
            data = self.device.read(64, timeout_ms)
        except (IOError, OSError, ValueError) as error:
            raise Disconnected(f"read failed: {error}") from error
        if not data:
            return None
        data = bytes(data)
        if self.capture is not None:
            self.capture.write(self.clock(), "in", data)
        return data

    def _error(self):
        try:
            return self.device.error() or "device error"
        except (IOError, OSError, AttributeError):
            return "device error"

    def close(self):
        """Close the device, ignoring errors of a device that is already gone."""
        try:
            self.device.close()
        except (IOError, OSError):
            pass
