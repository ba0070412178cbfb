"""Sensor mounts: how each sensor actually sits on its bone, and readings turned into the mounting
the model was trained with.

A model learns from readings simulated through its layout's mounting rotations (``SensorSpec.
rotation``, sensor -> bone). A person straps a sensor on however the strap sits: its mounting is
``R_user``, measured by calibration (:mod:`.calibration`). A reading ``c`` (the specific force in
the user's sensor frame) is what the model's sensor would have read, ``R_model^T R_user c``, on
the same bone: :func:`apply_mounts` is that one correction, THE function every consumer of
readings calls (live, recording, bake, batch, command line) before synthesis.

Mounts are data like the layout, a small JSON file (written through ``fileio``)::

    {
      "format": "mocap-sensor-mounts",
      "version": 1,
      "sensors": [
        {"sensor": "left_forearm", "bone": "LeftForeArm", "rotation": [w, x, y, z],
         "residual_deg": 0.8, "serial": "00:1F:32:AA:BB:01"},
        ...
      ]
    }

``rotation``: the sensor's mounting (sensor -> bone, unit quaternion wxyz) in the bone frame of
the skeleton it was calibrated on; ``residual_deg``: the calibration's fit residual (RMS angle
between measured and expected gravity directions, degrees); ``serial`` (optional): the remote
that carried the sensor, so a remote keeps its mounting until it is calibrated again. Sensors
without an entry keep the model's mounting.

A recorded take keeps its RAW readings (the sensor CSV) and its mounts beside it, ``take.csv`` ->
``take.mounts.json`` (:func:`mounts_path`): whatever reads the take later (Bake, the batch script,
``synthesize``) picks them up (:func:`take_mounts`) unless told other mounts. Numpy only.
"""

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import jsonfields, quat
from .errors import CalibrationError
from .fileio import check_format, parse_json, read_text, write_text

FORMAT = "mocap-sensor-mounts"
VERSION = 1
#: Largest fit residual, degrees (an RMS angle between two directions is at most 180).
MAX_RESIDUAL_DEG = 180.0
#: Longest serial number of a remote, characters (a Bluetooth address has 17; a USB serial
#: string at most 126).
MAX_SERIAL_CHARS = 128


@dataclass(frozen=True)
class Mount:
    """One sensor's measured mounting: ``sensor`` name, the ``bone`` it sits on, ``rotation``
    (4,) wxyz sensor -> bone (stored normalized, ``w >= 0``, as a tuple), ``residual_deg`` of
    the fit, ``serial`` of its remote (None if unknown)."""

    sensor: str
    bone: str
    rotation: tuple
    residual_deg: float = 0.0
    serial: str | None = None

    def __post_init__(self):
        rotation = np.asarray(self.rotation, dtype=np.float64).reshape(-1)
        if rotation.shape != (4,) or not np.all(np.isfinite(rotation)) or not rotation.any():
            raise ValueError(f"mount {self.sensor!r}: rotation must be 4 finite numbers wxyz, "
                             "not 0")
        rotation = quat.as_unit(rotation)
        rotation = -rotation if rotation[0] < 0 else rotation
        object.__setattr__(self, "rotation", tuple(rotation.tolist()))
        object.__setattr__(self, "residual_deg", float(self.residual_deg))

    def fields(self):
        """The JSON fields of this mount but its sensor name: ``bone``, ``rotation``,
        ``residual_deg`` and, when known, ``serial``."""
        return {"bone": self.bone, "rotation": list(self.rotation),
                "residual_deg": round(self.residual_deg, 4),
                **({"serial": self.serial} if self.serial else {})}


class Mounts:
    """The measured mounts of some sensors (``mounts``: :class:`Mount` s, one per sensor)."""

    def __init__(self, mounts):
        self.mounts = tuple(mounts)
        names = [mount.sensor for mount in self.mounts]
        if len(set(names)) != len(names):
            raise ValueError(f"a sensor has two mounts: {', '.join(names)}")

    @property
    def names(self):
        """Sensor names with a mount (list of str)."""
        return [mount.sensor for mount in self.mounts]

    def get(self, sensor):
        """The :class:`Mount` of ``sensor``, or None."""
        return next((mount for mount in self.mounts if mount.sensor == sensor), None)

    def __len__(self):
        return len(self.mounts)

    def __eq__(self, other):
        return isinstance(other, Mounts) and self.mounts == other.mounts

    def __repr__(self):
        return f"Mounts({', '.join(self.names)})"

    def check(self, layout, source="mounts"):
        """CalibrationError naming ``source`` if a mount's sensor is not in ``layout`` or sits on
        another bone than the layout's sensor of that name (calibrated for another setup)."""
        for mount in self.mounts:
            if mount.sensor not in layout.names:
                raise CalibrationError(f"{source}: sensor {mount.sensor!r} is not in the model's "
                                       f"layout ({', '.join(layout.names)})")
            bone = layout.sensors[layout.names.index(mount.sensor)].bone
            if mount.bone != bone:
                raise CalibrationError(f"{source}: sensor {mount.sensor!r} was calibrated on bone "
                                       f"{mount.bone!r}, the model's sits on {bone!r}")

    def to_json(self):
        """The JSON text (see the module docstring), one sensor a line."""
        entries = [json.dumps({"sensor": m.sensor, **m.fields()}) for m in self.mounts]
        return (f'{{\n  "format": "{FORMAT}",\n  "version": {VERSION},\n  "sensors": [\n    '
                + ",\n    ".join(entries) + "\n  ]\n}\n")

    @classmethod
    def from_json(cls, text, source="<mounts>"):
        """Parse :meth:`to_json` text; CalibrationError naming ``source`` and the bad field."""
        document = parse_json(text, source, CalibrationError)
        check_format(document, source, CalibrationError, "sensor mounts file", FORMAT, VERSION)
        sensors = document.get("sensors")
        if not isinstance(sensors, list):
            raise CalibrationError(f"{source}: field 'sensors' must be a list")
        mounts = [parse_mount(item, f"{source}: field 'sensors[{i}]") for i, item in
                  enumerate(sensors)]
        try:
            return cls(mounts)
        except ValueError as error:
            raise CalibrationError(f"{source}: field 'sensors': {error}") from None

    @classmethod
    def load(cls, path, layout=None):
        """Read ``path``; with ``layout``, also :meth:`check` it against that layout."""
        mounts = cls.from_json(read_text(path, CalibrationError, "the sensor mounts"), str(path))
        if layout is not None:
            mounts.check(layout, str(path))
        return mounts

    def save(self, path):
        """Write the JSON file (safely: see ``fileio.replacing``)."""
        write_text(path, self.to_json())


def parse_mount(item, where, sensor=None):
    """The :class:`Mount` of a parsed JSON object ``item`` (:meth:`Mount.fields`, with a
    ``sensor`` name unless ``sensor`` gives it); CalibrationError ``"<where>.<key>' ..."``
    naming the bad field (``where``: e.g. ``"m.json: field 'sensors[2]"``)."""
    if not isinstance(item, dict):
        raise CalibrationError(f"{where}' must be an object")
    if sensor is not None:
        item = {**item, "sensor": sensor}
    names = {key: jsonfields.name(item.get(key), f"{where}.{key}'", CalibrationError)
             for key in ("sensor", "bone")}
    rotation = jsonfields.rotation(item.get("rotation"), f"{where}.rotation'", CalibrationError)
    residual = jsonfields.number(item.get("residual_deg", 0.0), f"{where}.residual_deg'",
                                 CalibrationError, 0.0, MAX_RESIDUAL_DEG, "deg")
    serial = item.get("serial")
    if serial is not None:
        serial = check_serial(serial, f"{where}.serial'", CalibrationError)
    return Mount(names["sensor"], names["bone"], rotation, residual, serial)


def check_serial(serial, field, error):
    """``serial``, a remote's serial number read from a file (text of at most
    :data:`MAX_SERIAL_CHARS` printable characters), or ``error`` naming ``field``."""
    return jsonfields.name(serial, field, error, max_chars=MAX_SERIAL_CHARS)


# ---------------------------------------------------------------------------------------------
# the mounts of a recorded take, beside its sensor CSV


def mounts_path(sensor_csv):
    """Where the mounts of the take ``sensor_csv`` are kept: ``take.csv`` ->
    ``take.mounts.json``, beside it (Path)."""
    path = Path(sensor_csv)
    return path.with_name(f"{path.stem}.mounts.json")


def take_mounts(sensor_csv, layout, chosen=None):
    """The mounts to apply to the take ``sensor_csv``: the file ``chosen`` when given, else the
    take's own (:func:`mounts_path`) if it exists -> ``(Mounts or None, path or None)``. Checked
    against ``layout`` (the model's): CalibrationError naming the mounts file."""
    path = Path(chosen) if chosen else mounts_path(sensor_csv)
    if not chosen and not path.is_file():
        return None, None
    return Mounts.load(path, layout), path


def save_take_mounts(sensor_csv, mounts):
    """Keep ``mounts`` beside the take ``sensor_csv`` -> the path written, or None without
    mounts. Call it once the take's CSV is open for writing (a new file, or one the user
    replaces) and before its first frame, so a crash keeps both: a mounts file already beside
    it belonged to the take being replaced (or to a deleted one), so it is replaced, or removed
    when this take has no mounts."""
    path = mounts_path(sensor_csv)
    if not mounts:
        if path.exists():
            os.remove(path)
        return None
    mounts.save(path)
    return path


def mount_corrections(layout, mounts):
    """``(S, 4)`` wxyz: per sensor of ``layout``, the rotation ``R_model^-1 R_user`` that turns a
    reading in the user's sensor frame into the model's; the identity where ``mounts`` has no
    entry."""
    corrections = quat.identity(len(layout.sensors))
    for i, spec in enumerate(layout.sensors):
        mount = mounts.get(spec.name)
        if mount is not None:
            corrections[i] = quat.multiply(quat.conjugate(spec.rotation), mount.rotation)
    return corrections


def apply_mounts(frames, layout, mounts):
    """Readings of sensors mounted as ``mounts`` says, turned into the mounting of ``layout``
    (the model's): ``frames (..., 3S)`` g -> ``(..., 3S) float32`` g, one frame ``(3S,)`` or
    many ``(n, 3S)``. ``mounts`` None or empty: the frames unchanged (as float32). Every
    consumer of readings calls this one function before synthesis."""
    frames = np.asarray(frames, dtype=np.float32)
    if not mounts:
        return frames
    vectors = frames.reshape(frames.shape[:-1] + (len(layout.sensors), 3))
    corrected = quat.rotate(mount_corrections(layout, mounts), vectors.astype(np.float64))
    return corrected.reshape(frames.shape).astype(np.float32)


@dataclass(frozen=True)
class Mounting:
    """How a live session's readings are turned into the model's mounting before synthesis:
    ``layout`` (the model's), ``mounts`` (:class:`Mounts`, or None: the readings are used as
    they come), ``origin`` (where the mounts come from, for the panel: "the calibration", a
    file's name, or "" for none)."""

    layout: object
    mounts: object = None
    origin: str = ""

    def apply(self, values):
        """``values (..., 3S)`` g of the sensors as strapped -> as the model's (float32)."""
        return apply_mounts(values, self.layout, self.mounts)


#: Readings used as they come.
NO_MOUNTING = Mounting(None)
