"""Sensor layouts: which sensor sits on which bone, where and how it is mounted, and its device.

Frames: a sensor is strapped to the bone ``bone``; ``offset`` (3,) m is its position in the bone's
frame; ``rotation`` (4,) wxyz maps sensor-frame vectors to the bone frame (``v_bone = rotation *
v_sensor``). The sensor frame is the device frame of ``devices.wiimote`` (x toward the device's
front end, y its left side, z out of its top face), the frame every decoded reading is in. The
default layout sits about halfway along each bone, strapped as :data:`DEFAULT_STRAPPING` says
(the README's recommended strapping). A layout's bone names are resolved on a skeleton
through the bone-name aliases of :mod:`.bones` (CMU, Mixamo, Rigify, Daz, ... spellings).

Layout files are JSON (``format`` :data:`LAYOUT_FORMAT`, ``version``, ``sensors``). Numpy only.
"""

import json
import math
from dataclasses import dataclass

import numpy as np

from .. import jsonfields, limits, quat
from ..errors import SensorFileError
from ..fileio import parse_json, read_text, write_text
from ..jsonfields import shown
from ..sensorfile import check_sensor_names
from .accelerometers import DEVICES
from .bones import resolve_bone

#: Layout file format name and version.
LAYOUT_FORMAT = "mocap-sensor-layout"
LAYOUT_VERSION = 1
#: Most sensors of a layout (a frame has 3 channels per sensor).
MAX_SENSORS = 256


@dataclass(frozen=True)
class SensorSpec:
    """One sensor: ``name``; ``bone`` it is strapped to; ``offset (3,)`` m in the bone frame;
    ``rotation (4,)`` wxyz unit quaternion sensor -> bone (mounting); ``device``: ``"wiimote"`` or
    ``"nunchuk"``. Offsets and rotations are stored as tuples of floats (rotation normalized)."""

    name: str
    bone: str
    offset: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = (1.0, 0.0, 0.0, 0.0)
    device: str = "wiimote"

    def __post_init__(self):
        offset = np.asarray(self.offset, dtype=np.float64).reshape(-1)
        rotation = np.asarray(self.rotation, dtype=np.float64).reshape(-1)
        if offset.shape != (3,) or not np.all(np.abs(offset) <= limits.MAX_SENSOR_OFFSET_M):
            raise ValueError(f"sensor {self.name!r}: offset must be 3 finite numbers within "
                             f"+-{limits.MAX_SENSOR_OFFSET_M:g} m")
        if rotation.shape != (4,) or not np.all(np.isfinite(rotation)) or not rotation.any():
            raise ValueError(f"sensor {self.name!r}: rotation must be 4 finite numbers wxyz, not 0")
        if self.device not in DEVICES:
            raise ValueError(
                f"sensor {self.name!r}: device {self.device!r} is not one of {', '.join(DEVICES)}"
            )
        object.__setattr__(self, "offset", tuple(offset.tolist()))
        object.__setattr__(self, "rotation", tuple(quat.as_unit(rotation).tolist()))

    def axes(self):
        """Where the device points, in the bone's frame: ``(front (3,), top (3,))`` unit
        vectors of its front end (+x: a remote's IR end, a Nunchuk's C/Z end) and of its top
        face (+z: the buttons, the stick)."""
        rotation = np.asarray(self.rotation, dtype=np.float64)
        return (quat.rotate(rotation, np.array([1.0, 0.0, 0.0])),
                quat.rotate(rotation, np.array([0.0, 0.0, 1.0])))


#: The method's 8 sensors (name, CMU bone, device) in channel order. Remote k (player LED k+1)
#: carries sensors 2k (its own accelerometer) and 2k+1 (its Nunchuk).
DEFAULT_SENSORS = (
    ("left_forearm", "LeftForeArm", "wiimote"),
    ("left_upper_arm", "LeftArm", "nunchuk"),
    ("right_forearm", "RightForeArm", "wiimote"),
    ("right_upper_arm", "RightArm", "nunchuk"),
    ("left_shin", "LeftLeg", "wiimote"),
    ("left_thigh", "LeftUpLeg", "nunchuk"),
    ("right_shin", "RightLeg", "wiimote"),
    ("right_thigh", "RightUpLeg", "nunchuk"),
)

#: Default offsets, m in the bone frame: half the bone (half its first child's offset) on the
#: CMU skeleton of subject 01 (rest pose T-pose, bone frames aligned with the world).
DEFAULT_OFFSETS = {
    "LeftForeArm": (0.098, 0.0, 0.0),
    "LeftArm": (0.141, 0.0, 0.0),
    "RightForeArm": (-0.097, 0.0, 0.0),
    "RightArm": (-0.148, 0.0, 0.0),
    "LeftLeg": (0.072, -0.199, 0.0),
    "LeftUpLeg": (0.069, -0.190, 0.0),
    "RightLeg": (-0.073, -0.199, 0.0),
    "RightUpLeg": (-0.072, -0.197, 0.0),
}

#: The recommended strapping (README, "Strapping on and calibrating"), per bone: ``(toward,
#: face)``. The device's front end (+x: the Wii Remote's IR window, the Nunchuk's C/Z end) points
#: along the bone toward its child (``toward = +1``: hand, foot) or its parent (``-1``: shoulder,
#: hip), and its top face (+z: buttons, stick) looks along ``face``, both in the bone frame of the
#: CMU rest pose (T-pose, palms down, facing +z, +x the body's left; bone frames = world):
#: the Wii Remotes on the back of the forearms (IR end toward the hand) and the outer side of the
#: shins (IR end toward the foot), the Nunchuks on the outer side of the upper arms and thighs,
#: cable end toward the elbow / knee, so each cable meets its remote's expansion port at the joint.
DEFAULT_STRAPPING = {
    "LeftForeArm": (1, (0.0, 1.0, 0.0)),
    "LeftArm": (-1, (0.0, 1.0, 0.0)),
    "RightForeArm": (1, (0.0, 1.0, 0.0)),
    "RightArm": (-1, (0.0, 1.0, 0.0)),
    "LeftLeg": (1, (1.0, 0.0, 0.0)),
    "LeftUpLeg": (-1, (1.0, 0.0, 0.0)),
    "RightLeg": (1, (-1.0, 0.0, 0.0)),
    "RightUpLeg": (-1, (-1.0, 0.0, 0.0)),
}


def strapping_rotation(axis, toward, face):
    """The mounting rotation (wxyz, sensor -> bone) of a device whose front end points along
    ``toward * axis`` and whose top face looks along ``face`` (made orthogonal to the axis);
    ``axis``, ``face`` (3,) in the bone frame. Its columns are the device axes x, y = z cross x,
    z in bone coordinates: a proper rotation."""
    x = toward * np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    z = np.asarray(face, dtype=np.float64) - np.dot(face, x) * x
    z /= np.linalg.norm(z)
    return quat.from_matrix(np.stack([x, np.cross(z, x), z], axis=1))


class SensorLayout:
    """The sensors of a setup, in channel order: ``sensors`` is a sequence of :class:`SensorSpec`.

    Channel ``3 i + a`` of a sensor frame is axis ``a`` (x, y, z) of sensor ``i``.
    """

    def __init__(self, sensors):
        self.sensors = tuple(sensors)
        if not all(isinstance(spec, SensorSpec) for spec in self.sensors):
            raise TypeError("a SensorLayout holds SensorSpec objects")
        check_sensor_names(self.names)

    @property
    def names(self):
        """Sensor names, in channel order (list of str)."""
        return [spec.name for spec in self.sensors]

    @property
    def channel_names(self):
        """``["<name>_x", "<name>_y", "<name>_z", ...]``: the 3S channel names."""
        return [f"{spec.name}_{axis}" for spec in self.sensors for axis in "xyz"]

    @property
    def n_channels(self):
        """Number of channels, 3 per sensor."""
        return 3 * len(self.sensors)

    def __len__(self):
        return len(self.sensors)

    def __eq__(self, other):
        return isinstance(other, SensorLayout) and self.sensors == other.sensors

    def __repr__(self):
        return f"SensorLayout({', '.join(self.names)})"

    @classmethod
    def default(cls, skeleton=None):
        """The method's 8 sensors (:data:`DEFAULT_SENSORS`), strapped as recommended.

        Offsets: :data:`DEFAULT_OFFSETS` (half of each CMU bone); with ``skeleton``, half of the
        first child's offset of each resolved bone of that skeleton instead. Mounting rotations:
        :data:`DEFAULT_STRAPPING` about the bone's axis (the direction of that offset).
        """
        specs = []
        for name, bone, device in DEFAULT_SENSORS:
            offset = np.asarray(DEFAULT_OFFSETS[bone])
            if skeleton is not None:
                joint = _resolve_or_raise(skeleton, name, bone)
                children = skeleton.children(joint)
                if children:
                    offset = 0.5 * skeleton.offsets[children[0]]
            rotation = strapping_rotation(offset, *DEFAULT_STRAPPING[bone])
            specs.append(SensorSpec(name, bone, offset, rotation, device))
        return cls(specs)

    def resolve(self, skeleton):
        """``(S,) int64`` joint indices of the sensors' bones in ``skeleton`` (aliases allowed,
        see :func:`.bones.resolve_bone`); SensorFileError naming the sensor and bone if one is
        missing."""
        return np.array(
            [_resolve_or_raise(skeleton, spec.name, spec.bone) for spec in self.sensors],
            dtype=np.int64,
        )

    def device_models(self):
        """The :class:`DeviceModel` of each sensor, in order."""
        return [DEVICES[spec.device] for spec in self.sensors]

    def range_g(self):
        """``(3S,) float64``: the device range (+-g) of every channel."""
        return np.repeat([device.range_g for device in self.device_models()], 3).astype(np.float64)

    def perturbed(self, seed, offset_m=0.03, angle_deg=5.0):
        """This layout with every sensor displaced and tilted: a different placement of the straps.

        Each offset moves by exactly ``offset_m`` m in a uniformly random direction; each mounting
        rotation turns by exactly ``angle_deg`` degrees about a uniformly random axis (applied in
        the bone frame). Deterministic in ``seed``.
        """
        rng = np.random.default_rng(seed)
        specs = []
        for spec in self.sensors:
            direction = _random_unit(rng)
            axis = _random_unit(rng)
            half = 0.5 * math.radians(angle_deg)
            tilt = np.concatenate([[math.cos(half)], math.sin(half) * axis])
            specs.append(
                SensorSpec(
                    spec.name,
                    spec.bone,
                    np.asarray(spec.offset) + offset_m * direction,
                    quat.multiply(tilt, spec.rotation),
                    spec.device,
                )
            )
        return SensorLayout(specs)

    def to_json(self):
        """The layout as JSON text (``format``, ``version``, ``sensors``: name, bone, offset m,
        rotation wxyz, device), indented for hand editing."""
        document = {
            "format": LAYOUT_FORMAT,
            "version": LAYOUT_VERSION,
            "sensors": [
                {
                    "name": spec.name,
                    "bone": spec.bone,
                    "offset": list(spec.offset),
                    "rotation": list(spec.rotation),
                    "device": spec.device,
                }
                for spec in self.sensors
            ],
        }
        return json.dumps(document, indent=2)

    @classmethod
    def from_json(cls, text, source="<string>"):
        """Parse :meth:`to_json` text; SensorFileError naming ``source`` and the bad field."""
        return cls(_parse_layout(parse_json(text, source, SensorFileError), source))

    @classmethod
    def load(cls, path):
        """Read a layout file written by :meth:`save`; SensorFileError if unreadable or invalid."""
        return cls.from_json(read_text(path, SensorFileError, "the layout"), source=str(path))

    def save(self, path):
        """Write the layout as JSON to ``path`` (safely: see ``fileio.replacing``)."""
        write_text(path, self.to_json() + "\n")


def turned_about_limbs(layout, angle_deg):
    """``layout`` with every sensor turned ``angle_deg`` degrees about its limb (the direction
    of its offset along the bone; the bone's x axis when the offset is zero): a strap put on
    rolled around the arm or leg. -> :class:`SensorLayout`."""
    specs = []
    for spec in layout.sensors:
        axis = np.asarray(spec.offset) if np.any(spec.offset) else np.array([1.0, 0.0, 0.0])
        turn = quat.from_rotation_vector(angle_deg * axis / np.linalg.norm(axis))
        specs.append(SensorSpec(spec.name, spec.bone, spec.offset,
                                quat.multiply(turn, spec.rotation), spec.device))
    return SensorLayout(specs)


def _random_unit(rng):
    """A uniformly random unit vector (3,)."""
    vector = rng.normal(size=3)
    return vector / np.linalg.norm(vector)


def _resolve_or_raise(skeleton, sensor, bone):
    joint = resolve_bone(skeleton.names, bone)
    if joint is None:
        raise SensorFileError(
            f"sensor {sensor!r}: bone {bone!r} is not in the skeleton (root "
            f"{skeleton.names[0]!r}, {len(skeleton.names)} joints), nor any of its aliases"
        )
    return joint


def _parse_layout(document, source):
    """SensorSpecs of a parsed layout document; SensorFileError ``source: field '...': ...``."""

    def fail(field, message):
        raise SensorFileError(f"{source}: field {field!r}: {message}")

    def field(name):
        return f"{source}: field {name!r}:"

    if not isinstance(document, dict):
        fail("<top>", "expected a JSON object with 'sensors'")
    if document.get("format", LAYOUT_FORMAT) != LAYOUT_FORMAT:
        fail("format", f"{shown(document['format'])} is not {LAYOUT_FORMAT!r}")
    version = document.get("version", LAYOUT_VERSION)
    if not isinstance(version, int) or isinstance(version, bool) or \
            not 1 <= version <= LAYOUT_VERSION:
        fail("version", f"{shown(version)} is not a supported version (1 to {LAYOUT_VERSION})")
    sensors = document.get("sensors")
    if not isinstance(sensors, list) or not sensors:
        fail("sensors", "missing or not a non-empty list")
    if len(sensors) > MAX_SENSORS:
        fail("sensors", f"{len(sensors)} sensors, more than {MAX_SENSORS}")
    specs = []
    for i, entry in enumerate(sensors):
        where = f"sensors[{i}]"
        if not isinstance(entry, dict):
            fail(where, "expected an object")
        values = {key: jsonfields.name(entry.get(key), field(f"{where}.{key}"), SensorFileError,
                                       printable=key != "name")  # names: check_sensor_names
                  for key in ("name", "bone", "device")}
        values["offset"] = jsonfields.numbers(
            entry.get("offset"), 3, field(f"{where}.offset"), SensorFileError,
            -limits.MAX_SENSOR_OFFSET_M, limits.MAX_SENSOR_OFFSET_M, "m")
        values["rotation"] = jsonfields.rotation(entry.get("rotation"),
                                                 field(f"{where}.rotation"), SensorFileError)
        if values["device"] not in DEVICES:
            fail(f"{where}.device", f"{shown(values['device'])} is not one of "
                                    f"{', '.join(DEVICES)}")
        try:
            specs.append(SensorSpec(**values))
        except ValueError as error:
            fail(where, str(error))
    try:
        check_sensor_names([spec.name for spec in specs])
    except ValueError as error:
        fail("sensors", str(error))
    return specs
