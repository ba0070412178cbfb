"""Sensor-to-body assignment: which remote and which of its two accelerometers feeds each sensor.

A small, human-editable JSON file::

    {
      "format": "mocap-sensor-assignment",
      "version": 1,
      "sensors": [
        {"sensor": "left_forearm", "remote": 1, "accelerometer": "wiimote"},
        {"sensor": "left_upper_arm", "remote": "00:1F:32:AA:BB:01", "accelerometer": "nunchuk",
         "mount": {"bone": "LeftArm", "rotation": [0.5, -0.5, 0.5, 0.5], "residual_deg": 0.4}}
      ]
    }

``remote`` is either a serial number (text: the Bluetooth address on Linux; the remote keeps its
sensors whichever player slot it gets) or a player number 1..4 (the slot the reader gives it,
player LED n). The default assignment follows the default layout: player k+1 feeds sensors 2k
(its own accelerometer) and 2k+1 (its Nunchuk).

``mount`` (optional): how that accelerometer sits on the sensor's bone, as calibration measured
it (the fields of a mounts file entry, :mod:`..mounts`). A mounting belongs to one device on one
limb: it stays with its entry, so a remote keeps its calibration whatever player number it gets
(an entry by serial) until it is calibrated again; an entry that names another remote or the
other accelerometer is another device on that limb and carries no mount until calibrated. A
mount's ``serial``, when a file gives one, must be the entry's ``remote`` (a mount of another
remote is refused, not applied to this one). Files without mounts (written before calibration
existed) load as before. Serials are at most ``mounts.MAX_SERIAL_CHARS`` printable characters.
"""

import json
from dataclasses import dataclass, replace

from .. import jsonfields
from ..errors import DeviceError
from ..fileio import check_format, parse_json, read_text, write_text
from ..jsonfields import shown
from ..mounts import Mounts, check_serial, parse_mount

FORMAT = "mocap-sensor-assignment"
VERSION = 1
ACCELEROMETERS = ("wiimote", "nunchuk")
MAX_PLAYERS = 4


@dataclass(frozen=True)
class AssignmentEntry:
    """Sensor ``sensor`` is fed by ``accelerometer`` ("wiimote"|"nunchuk") of ``remote``
    (serial text, or player number 1..4); ``mount``: its calibrated
    :class:`~..mounts.Mount` on the sensor's bone (its ``serial`` unset: the entry names the
    remote), or None."""

    sensor: str
    remote: object
    accelerometer: str
    mount: object = None


def _sensor_names(layout):
    return list(layout.names) if hasattr(layout, "names") else list(layout)


class SensorAssignment:
    """The entries, one per sensor of a layout, in any order."""

    def __init__(self, entries):
        self.entries = list(entries)

    @classmethod
    def default(cls, layout):
        """Player k+1 -> sensors 2k ("wiimote") and 2k+1 ("nunchuk") of ``layout`` (or names)."""
        names = _sensor_names(layout)
        return cls(AssignmentEntry(name, index // 2 + 1, ACCELEROMETERS[index % 2])
                   for index, name in enumerate(names))

    def sensor_index(self, layout):
        """``{(remote, accelerometer): sensor index in layout}``; :class:`DeviceError` when an
        entry names a sensor the layout lacks."""
        names = _sensor_names(layout)
        mapping, assigned = {}, set()
        for entry in self.entries:
            if entry.sensor not in names:
                raise DeviceError(f"sensor assignment: sensor {entry.sensor!r} is not in the layout "
                                  f"({', '.join(names)})")
            key = (entry.remote, entry.accelerometer)
            if key in mapping or entry.sensor in assigned:
                raise DeviceError(f"sensor assignment: {entry.sensor!r} or the {entry.accelerometer} "
                                  f"of remote {entry.remote!r} is assigned twice")
            mapping[key] = names.index(entry.sensor)
            assigned.add(entry.sensor)
        return mapping

    def resolver(self, layout):
        """A function ``(slot 0..3, serial, accelerometer) -> sensor index or None``; a serial entry
        wins over a player-number entry."""
        mapping = self.sensor_index(layout)

        def resolve(slot, serial, accelerometer):
            index = mapping.get((serial, accelerometer))
            return mapping.get((slot + 1, accelerometer)) if index is None else index

        return resolve

    def remotes_needing_nunchuk(self):
        """The remotes (serials or player numbers) assigned a Nunchuk sensor."""
        return {entry.remote for entry in self.entries if entry.accelerometer == "nunchuk"}

    def pinned(self, serials_by_slot):
        """A copy where player-number entries are replaced by the serial in ``serials_by_slot``
        (``{slot 0..3: serial}``), so the assignment survives a different connection order."""
        entries = []
        for entry in self.entries:
            serial = serials_by_slot.get(entry.remote - 1) if isinstance(entry.remote, int) else None
            entries.append(replace(entry, remote=serial or entry.remote))
        return SensorAssignment(entries)

    def mounts(self):
        """The entries' mounts as :class:`~..mounts.Mounts` (each with its entry's serial when the
        entry names one); empty when nothing is calibrated."""
        return Mounts(replace(e.mount, serial=e.remote if isinstance(e.remote, str) else None)
                      for e in self.entries if e.mount is not None)

    def calibrated(self, mounts):
        """A copy whose entries carry the mounts of a new calibration, ``mounts`` (a sensor
        without one, i.e. not calibrated, carries none)."""
        def mount_of(sensor):
            mount = mounts.get(sensor)
            return None if mount is None else replace(mount, serial=None)

        return SensorAssignment(replace(e, mount=mount_of(e.sensor)) for e in self.entries)

    def to_json(self):
        """The JSON text."""
        return json.dumps({"format": FORMAT, "version": VERSION, "sensors": [
            {"sensor": e.sensor, "remote": e.remote, "accelerometer": e.accelerometer,
             **({} if e.mount is None else {"mount": e.mount.fields()})}
            for e in self.entries]}, indent=2) + "\n"

    @classmethod
    def from_json(cls, text, source="<assignment>"):
        """Parse JSON text; :class:`DeviceError` naming ``source`` and the bad field."""
        document = parse_json(text, source, DeviceError)
        check_format(document, source, DeviceError, "sensor assignment", FORMAT, VERSION)
        sensors = document.get("sensors")
        if not isinstance(sensors, list):
            raise DeviceError(f"{source}: field 'sensors' must be a list")
        return cls(_entry(source, i, item) for i, item in enumerate(sensors))

    @classmethod
    def load(cls, path, layout=None):
        """Read ``path``; with ``layout``, also check every sensor exists in it and every mount
        was calibrated on the bone its sensor sits on (``CalibrationError`` naming the file)."""
        assignment = cls.from_json(read_text(path, DeviceError, "sensor assignment"), str(path))
        if layout is not None:
            try:
                assignment.sensor_index(layout)
            except DeviceError as error:
                raise DeviceError(f"{path}: {error}") from None
            if hasattr(layout, "sensors"):
                assignment.mounts().check(layout, str(path))
        return assignment

    def save(self, path):
        """Write the JSON file (safely: see ``fileio.replacing``)."""
        write_text(path, self.to_json())


def _entry(source, index, item):
    where = f"{source}: sensors[{index}]"
    if not isinstance(item, dict):
        raise DeviceError(f"{where} must be an object")
    sensor, remote, accelerometer = item.get("sensor"), item.get("remote"), item.get("accelerometer")
    sensor = jsonfields.name(sensor, f"{where}.sensor", DeviceError)
    if isinstance(remote, str):
        remote = check_serial(remote, f"{where}.remote", DeviceError)
    elif isinstance(remote, bool) or not (isinstance(remote, int) and 1 <= remote <= MAX_PLAYERS):
        raise DeviceError(f"{where}.remote must be a serial (text) or a player number 1..4, "
                          f"got {shown(remote)}")
    if accelerometer not in ACCELEROMETERS:
        raise DeviceError(f"{where}.accelerometer must be 'wiimote' or 'nunchuk', got "
                          f"{shown(accelerometer)}")
    mount = item.get("mount")
    if mount is not None:
        mount = parse_mount(mount, f"{source}: field 'sensors[{index}].mount", sensor)
        _check_mount_serial(mount.serial, remote, f"{where}.mount.serial")
        mount = replace(mount, serial=None)
    return AssignmentEntry(sensor, remote, accelerometer, mount)


def _check_mount_serial(serial, remote, field):
    """A mount's own ``serial`` (the remote it was calibrated on) must be the entry's remote:
    a mounting belongs to one device, so a mount of another remote (or of whichever remote
    gets a player number) is refused rather than applied to the wrong one."""
    if serial is None or serial == remote:
        return
    entry = f"remote {remote}" if isinstance(remote, str) else f"player {remote}"
    raise DeviceError(f"{field} is {shown(serial)}, another remote than the entry's ({entry}); "
                      "calibrate this remote again, or name it in 'remote'")
