"""A scan for Wii Remotes: find the paired remotes, open each on a short-lived reader to learn
its extension and battery, and list what was found.

:class:`RemoteScan` returns at once from :meth:`~RemoteScan.start`; its caller polls
:attr:`~RemoteScan.finished` (the handshakes take a moment) and then :meth:`~RemoteScan.stop`
gives the remotes' status; :func:`scanned_remotes` makes the list a user is shown.
"""

import time
from dataclasses import dataclass

from .hid_transport import find_remotes, no_remotes_message
from .reader import WiimoteReader

#: How long a scan waits for the remotes' handshakes (extension, battery), s.
SCAN_TIMEOUT_S = 3.0


@dataclass
class ScannedRemote:
    """One Wii Remote a scan found: ``serial`` ("" if it gave none), its HID ``path``, the
    ``player`` number (LED) it was given (0 if it was not opened), its ``extension`` (none,
    nunchuk, unknown, failed or initialising), ``battery`` (fraction of full, None when
    unknown), ``battery_low`` and ``connected``."""

    serial: str
    path: str
    player: int = 0
    extension: str = ""
    battery: float = None
    battery_low: bool = False
    connected: bool = False


class RemoteScan:
    """Find the paired Wii Remotes and learn their extension and battery.

    :meth:`start` enumerates once and opens every remote found on a new
    :class:`~mocap_core.devices.reader.WiimoteReader` (``reader_options`` go to it; the hidapi
    backend is :func:`~mocap_core.devices.hid_transport.load_backend`'s unless ``backend`` is
    given); :attr:`finished` is True once every remote it opened finished its handshake or
    dropped, or ``timeout_s`` s (by ``clock``) after the start; :meth:`stop` closes them.
    """

    def __init__(self, timeout_s=SCAN_TIMEOUT_S, clock=time.monotonic, **reader_options):
        self.reader = WiimoteReader(**reader_options)
        self.timeout_s = timeout_s
        self.clock = clock
        self.found = []
        self._deadline = None

    def start(self):
        """Enumerate and open the remotes (returns at once); :class:`DeviceError` without
        hidapi. Returns self."""
        self._deadline = self.clock() + self.timeout_s
        self.reader.start()
        self.found = find_remotes(self.reader.last_enumeration)
        if not self.found:
            self.reader.stop()
        return self

    @property
    def finished(self):
        """True when there is nothing more to wait for."""
        if not self.found or self.clock() >= self._deadline:
            return True
        return all(status.settled or not status.connected for status in self.reader.remotes())

    def stop(self):
        """Close the remotes; returns their :class:`RemoteStatus` list (slot order) as it was
        just before."""
        statuses = self.reader.remotes()
        self.reader.stop()
        return statuses

    def message(self):
        """What to tell the user: the setup hints when no remote was found, the errors of the
        remotes that could not be opened, else ""."""
        if not self.found:
            hints = no_remotes_message(self.reader.last_enumeration)
            return "\n".join(self.reader.errors + [hints])
        return "\n".join(self.reader.errors)


def scanned_remotes(found, statuses):
    """One :class:`ScannedRemote` per RemoteInfo ``found`` (an enumeration), with the
    extension, battery and player of its RemoteStatus in ``statuses`` (matched by serial,
    else path)."""
    by_serial = {status.serial: status for status in statuses}
    by_path = {status.path: status for status in statuses}
    remotes = []
    for info in found:
        status = by_serial.get(info.serial) if info.serial else by_path.get(info.display_path)
        remote = ScannedRemote(serial=info.serial, path=info.display_path)
        if status is not None:
            remote.player = status.slot + 1
            remote.connected = status.connected
            remote.extension = status.extension
            remote.battery = status.battery
            remote.battery_low = status.battery_low
        remotes.append(remote)
    return remotes


def live_remotes(source):
    """The :class:`ScannedRemote` list of a running WiiSource's reader (no second opening)
    and its messages as one text."""
    found = find_remotes(source.reader.last_enumeration)
    return scanned_remotes(found, source.reader.remotes()), "\n".join(source.messages())
