"""The randomized training simulation (``build-db --simulation randomized``): every take read by
another body, strapping and set of devices.

A model trained only on the project's own simulation (:mod:`.ideal`: every strap halfway
along its bone, CMU's limb lengths, one device model, one differentiation) partly learns that
simulator. :class:`RandomizedSimulation` draws, per take and deterministically from the take's
seed (:func:`draw_variation`, ranges in :class:`Ranges`):

- **the body**: every segment of the skeleton longer or shorter (one scale for the whole body,
  each segment varying a little around it, all within ``body_scale``); the joint rotations stay,
  so the poses the model learns are the take's, while the positions recomputed by forward
  kinematics, and with them the accelerations, change (the root's path scales with the body's
  height, so the feet keep their steps);
- **the strapping**, per sensor: anywhere in the middle of its segment (``position``, a fraction
  of the way from the bone's joint to its child), off the bone's axis by the limb's radius
  (``radius``, a fraction of the segment's length) on the face the device is strapped to (its
  top face looks away from the limb), the strap turned a little about the limb (position and
  mounting together) and the device tilted a little more, beyond what calibration measures;
- **the devices**, per sensor: white noise from the datasheet's noise density over the band
  (ADXL330, the Wii Remote's: 280 ug/sqrt(Hz) on x and y, 350 on z; the Nunchuk's LIS3L02AL:
  0.5 mg over 100 Hz, 50 ug/sqrt(Hz)) times a factor, plus strap vibration; what is left of the
  factory calibration (gain and bias per axis); band limit, report rate near 100 Hz, timing
  jitter and lost packets;
- **the differentiation**, per take: the zero-phase low-pass before differencing at a cutoff
  drawn log-uniformly, or none at all (``unfiltered``), at the take's rate or a coarser one.

A share of the takes (``plain``) is read by the project's own simulation instead. The default
:class:`Ranges` were chosen on the validation takes (``scripts/robustness_study.py --split
validation``): the widest ranges cost the most accuracy on the project's own simulation and
bought nothing on the other one. Deterministic in the seed; the draws use their own random
stream (the devices' noise uses the seed itself, as the project's simulation does). Numpy only
(scipy inside the simulation).
"""

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .. import quat
from ..errors import MocapError
from ..jsonfields import is_number
from ..motion import Motion
from ..skeleton import Skeleton
from .accelerometers import DEVICES
from .layout import SensorLayout, SensorSpec
from .ideal import simulate_readings

#: Salt of the draws' random stream: ``SeedSequence([seed, DRAW_SALT])``.
DRAW_SALT = 0x5EED_0007
#: Datasheet noise density per device and axis, g/sqrt(Hz): ADXL330 (Wii Remote) 280 / 280 /
#: 350 ug/sqrt(Hz); LIS3L02AL (Nunchuk) 0.5 mg rms over 100 Hz, i.e. 50 ug/sqrt(Hz).
NOISE_DENSITY = {"wiimote": (280e-6, 280e-6, 350e-6), "nunchuk": (50e-6, 50e-6, 50e-6)}
#: Equivalent noise bandwidth of the devices' 2nd-order Butterworth band limit, per Hz of cutoff.
NOISE_BANDWIDTH = math.pi / (4.0 * math.sin(math.pi / 4.0))


@dataclass(frozen=True)
class Ranges:
    """The ranges :func:`draw_variation` draws from (uniformly unless said otherwise).

    Body: ``body_scale`` (low, high): the whole body's scale and the bounds of every segment's;
    ``segment_scale``: each segment's own relative variation around the body's, +-.
    Strapping: ``position`` (low, high): fraction of the segment from the bone's joint, drawn
    from a symmetric beta distribution of ``position_concentration`` (1: uniform; larger: more
    often near the middle, still anywhere in the range);
    ``radius`` (low, high): distance off the bone's axis as a fraction of the segment's length;
    ``turn_deg``: turn of the strap about the limb, +- degrees; ``tilt_deg``: extra tilt of the
    device about a random axis, 0 to this many degrees.
    Devices: ``noise_density`` (low, high): factor on the datasheet's noise density;
    ``strap_noise_g`` (low, high): white noise of the strap's vibration, g rms; ``gain``: +-
    relative gain error per axis; ``bias_g``: +- bias per axis, g; ``bandwidth_hz``,
    ``rate_hz``, ``jitter_s`` (rms), ``drop_probability``: (low, high).
    Differentiation: ``lowpass_hz`` (low, high), drawn log-uniformly; ``unfiltered``: chance of
    no low-pass at all; ``differentiation_fps``: the rates to choose from (None: the take's).
    ``plain``: chance that a take is read by the project's own simulation instead, nothing
    drawn (:func:`reads_plain`).
    """

    body_scale: tuple = (0.85, 1.15)
    segment_scale: float = 0.05
    position: tuple = (0.1, 0.9)
    position_concentration: float = 8.0
    radius: tuple = (0.08, 0.12)
    turn_deg: float = 5.0
    tilt_deg: float = 2.0
    noise_density: tuple = (1.0, 1.0)
    strap_noise_g: tuple = (0.0, 0.005)
    gain: float = 0.01
    bias_g: float = 0.01
    bandwidth_hz: tuple = (25.0, 35.0)
    rate_hz: tuple = (95.0, 105.0)
    jitter_s: tuple = (0.0005, 0.003)
    drop_probability: tuple = (0.0, 0.02)
    lowpass_hz: tuple = (8.0, 12.5)
    unfiltered: float = 0.0
    differentiation_fps: tuple = (None,)
    plain: float = 0.3

    def __post_init__(self):
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, list):
                object.__setattr__(self, item.name, tuple(value))
        self._check()

    def _check(self):
        """ValueError naming the first field outside what a plausible simulation allows."""
        pairs = {"body_scale": (0.5, 2.0), "position": (0.0, 1.0), "radius": (0.0, 0.5),
                 "noise_density": (0.0, 100.0), "strap_noise_g": (0.0, 1.0),
                 "bandwidth_hz": (1.0, 1000.0), "rate_hz": (10.0, 1000.0),
                 "jitter_s": (0.0, 0.01), "drop_probability": (0.0, 0.5),
                 "lowpass_hz": (0.5, 1000.0)}
        for name, (low, high) in pairs.items():
            value = getattr(self, name)
            if (not isinstance(value, tuple) or len(value) != 2
                    or not all(is_number(v) for v in value)
                    or not low <= value[0] <= value[1] <= high):
                raise ValueError(f"randomization range {name!r}: expected (low, high) with "
                                 f"{low:g} <= low <= high <= {high:g}, got {value!r}")
        scalars = {"segment_scale": 0.5, "position_concentration": 100.0, "turn_deg": 180.0,
                   "tilt_deg": 90.0, "gain": 0.5, "bias_g": 0.5, "unfiltered": 1.0,
                   "plain": 1.0}
        for name, high in scalars.items():
            value = getattr(self, name)
            if not is_number(value) or not 0.0 <= value <= high:
                raise ValueError(f"randomization range {name!r}: expected a number from 0 to "
                                 f"{high:g}, got {value!r}")
        rates = self.differentiation_fps
        if (not isinstance(rates, tuple) or not rates
                or not all(r is None or (is_number(r) and 1.0 <= r <= 10000.0) for r in rates)):
            raise ValueError("randomization range 'differentiation_fps': expected a non-empty "
                             f"list of rates in Hz (null: the take's rate), got {rates!r}")

    def to_dict(self):
        """The ranges as a JSON-ready dict (tuples as lists)."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(self).items()}

    @classmethod
    def from_dict(cls, document, source="ranges"):
        """Ranges from :meth:`to_dict`'s dict (missing keys keep their defaults); MocapError
        naming ``source`` and the field for an unknown key or a bad value."""
        if not isinstance(document, dict):
            raise MocapError(f"{source}: the randomization ranges must be a JSON object")
        known = {item.name for item in fields(cls)}
        unknown = sorted(set(document) - known)
        if unknown:
            raise MocapError(f"{source}: unknown randomization range {unknown[0]!r} "
                             f"(known: {', '.join(sorted(known))})")
        try:
            return cls(**document)
        except (TypeError, ValueError) as error:
            raise MocapError(f"{source}: {error}") from None


@dataclass(frozen=True, eq=False)
class Variation:
    """What :func:`draw_variation` drew for one take.

    ``segment_scales (J,)``: the factor on each joint's offset (its segment from the parent);
    ``root_scale``: the factor on the root's path (the body's height ratio); ``layout``: the
    sensors as strapped (offsets m and mountings in the bone frames of the scaled skeleton);
    ``devices``: one :class:`~.accelerometers.DeviceModel` per sensor; ``lowpass_hz`` (None: no
    low-pass) and ``differentiation_fps`` (None: the take's rate): the differentiation;
    ``placements``: per sensor ``(position fraction, radius m, turn deg, tilt deg)``.
    """

    segment_scales: np.ndarray
    root_scale: float
    layout: SensorLayout
    devices: tuple
    lowpass_hz: object
    differentiation_fps: object
    placements: tuple

    def body(self, motion):
        """``motion`` on the scaled skeleton: same rotations, segments and root path scaled."""
        skeleton = motion.skeleton
        scales = self.segment_scales
        scaled = Skeleton(skeleton.names, skeleton.parents, skeleton.offsets * scales[:, None],
                          {j: offset * scales[j] for j, offset in skeleton.end_sites.items()})
        translations = {j: t * scales[j] for j, t in motion.translations.items()}
        return Motion(scaled, motion.root_positions * self.root_scale, motion.rotations,
                      motion.fps, name=motion.name, translations=translations)

    def summary(self):
        """What was drawn, JSON-ready (for the database's per-take metadata)."""
        sensors = []
        for spec, device, (position, radius, turn, tilt) in zip(self.layout.sensors,
                                                                 self.devices, self.placements):
            sensors.append({"name": spec.name, "position": round(position, 4),
                            "radius_m": round(radius, 4), "turn_deg": round(turn, 2),
                            "tilt_deg": round(tilt, 2),
                            "noise_g": [round(v, 5) for v in device.noise_g],
                            "bandwidth_hz": round(device.bandwidth_hz, 2),
                            "rate_hz": round(device.rate_hz, 2),
                            "drop_probability": round(device.drop_probability, 4)})
        return {"body_scale": round(float(np.median(self.segment_scales[1:])), 4)
                if len(self.segment_scales) > 1 else 1.0,
                "root_scale": round(self.root_scale, 4), "lowpass_hz": self.lowpass_hz,
                "differentiation_fps": self.differentiation_fps, "sensors": sensors}


def segment_vector(skeleton, joint):
    """The segment of ``joint`` in its own frame, ``(3,)`` m: the offset of its first child, else
    its end site; None when it has neither."""
    children = skeleton.children(joint)
    if children:
        return np.asarray(skeleton.offsets[children[0]], dtype=np.float64)
    if joint in skeleton.end_sites:
        return np.asarray(skeleton.end_sites[joint], dtype=np.float64)
    return None


def perpendicular_face(rotation, axis):
    """The unit direction, perpendicular to the unit ``axis (3,)``, that a device mounted with
    ``rotation`` (sensor -> bone) faces with its top (+z); any perpendicular if it faces along
    the axis."""
    face = quat.rotate(rotation, [0.0, 0.0, 1.0])
    face = face - np.dot(face, axis) * axis
    if np.linalg.norm(face) < 1e-6:
        helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
        face = np.cross(axis, helper)
    return face / np.linalg.norm(face)


def reads_plain(ranges, seed):
    """Whether the take of ``seed`` is read by the project's own simulation (chance
    ``ranges.plain``), from its own random stream, so the other takes' draws do not depend on
    ``plain``."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), DRAW_SALT, 1]))
    return bool(rng.random() < ranges.plain)


def draw_variation(ranges, skeleton, layout, seed):
    """One take's :class:`Variation` for ``layout`` on ``skeleton``, deterministic in ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), DRAW_SALT]))
    low, high = ranges.body_scale
    body = rng.uniform(low, high)
    spread = rng.uniform(-ranges.segment_scale, ranges.segment_scale, skeleton.n_joints)
    scales = np.clip(body * (1.0 + spread), low, high)
    scales[0] = 1.0  # the root's offset is replaced by its path
    height = skeleton.height()
    scaled_skeleton = Skeleton(skeleton.names, skeleton.parents,
                               skeleton.offsets * scales[:, None],
                               {j: o * scales[j] for j, o in skeleton.end_sites.items()})
    root_scale = scaled_skeleton.height() / height if height > 0 else 1.0
    joints = layout.resolve(skeleton)
    specs, placements, devices = [], [], []
    for spec, joint in zip(layout.sensors, joints):
        spec, placement = _strapped(spec, segment_vector(scaled_skeleton, joint), ranges, rng)
        specs.append(spec)
        placements.append(placement)
        devices.append(_device(spec.device, ranges, rng))
    unfiltered = rng.random() < ranges.unfiltered
    cutoff = float(math.exp(rng.uniform(*np.log(ranges.lowpass_hz))))
    rate = ranges.differentiation_fps[int(rng.integers(len(ranges.differentiation_fps)))]
    return Variation(segment_scales=scales, root_scale=float(root_scale),
                     layout=SensorLayout(specs), devices=tuple(devices),
                     lowpass_hz=None if unfiltered else cutoff,
                     differentiation_fps=None if rate is None else float(rate),
                     placements=tuple(placements))


def _strapped(spec, segment, ranges, rng):
    """``spec`` strapped at random on its ``segment`` -> (SensorSpec, (position, radius m, turn
    deg, tilt deg)). Without a segment the offset stays and only the tilt applies."""
    low, high = ranges.position
    concentration = max(ranges.position_concentration, 1.0)
    position = low + (high - low) * rng.beta(concentration, concentration)
    radius_fraction = rng.uniform(*ranges.radius)
    turn = rng.uniform(-ranges.turn_deg, ranges.turn_deg)
    tilt = rng.uniform(0.0, ranges.tilt_deg)
    tilt_axis = rng.normal(size=3)
    tilt_q = quat.about_axis(tilt_axis / np.linalg.norm(tilt_axis), math.radians(tilt))
    length = 0.0 if segment is None else float(np.linalg.norm(segment))
    if length < 1e-9:
        rotation = quat.multiply(tilt_q, spec.rotation)
        return replace(spec, rotation=tuple(rotation)), (0.5, 0.0, 0.0, tilt)
    axis = segment / length
    turn_q = quat.about_axis(axis, math.radians(turn))
    radius = radius_fraction * length
    offset = position * segment + radius * quat.rotate(turn_q, perpendicular_face(spec.rotation,
                                                                                  axis))
    rotation = quat.multiply(tilt_q, quat.multiply(turn_q, spec.rotation))
    return (SensorSpec(spec.name, spec.bone, offset, rotation, spec.device),
            (position, radius, turn, tilt))


def _device(name, ranges, rng):
    """The nominal device ``name`` with noise, calibration error, band, rate and losses drawn."""
    nominal = DEVICES[name]
    bandwidth = rng.uniform(*ranges.bandwidth_hz)
    density = np.asarray(NOISE_DENSITY[name]) * rng.uniform(*ranges.noise_density)
    strap = rng.uniform(*ranges.strap_noise_g)
    noise = np.sqrt(density ** 2 * NOISE_BANDWIDTH * bandwidth + strap ** 2)
    gain = 1.0 + rng.uniform(-ranges.gain, ranges.gain, 3)
    bias = rng.uniform(-ranges.bias_g, ranges.bias_g, 3)
    return replace(nominal, noise_g=tuple(noise.tolist()), bandwidth_hz=float(bandwidth),
                   rate_hz=float(rng.uniform(*ranges.rate_hz)),
                   jitter_s=float(rng.uniform(*ranges.jitter_s)),
                   drop_probability=float(rng.uniform(*ranges.drop_probability)),
                   gain=tuple(gain.tolist()), bias_g=tuple(bias.tolist()))


class RandomizedSimulation:
    """Readings of a take through a :class:`Variation` drawn from ``ranges`` (default
    :class:`Ranges`) with the take's seed; see the module docstring."""

    name = "randomized"

    def __init__(self, ranges=None):
        self.ranges = Ranges() if ranges is None else ranges

    def variation(self, motion, layout, seed):
        """The :class:`Variation` of ``motion`` (its skeleton) for ``seed``."""
        return draw_variation(self.ranges, motion.skeleton, layout, seed)

    def readings(self, motion, layout, seed, fps=60.0):
        """``(frames (n, 3S) float32 g at fps, details dict)``: ``simulate_readings`` of the
        scaled body through the drawn strapping and devices; ``details`` summarizes the draw
        (``{"plain": True}`` for a take read by the project's own simulation)."""
        if reads_plain(self.ranges, seed):
            return simulate_readings(motion, layout, seed, fps), {"plain": True}
        variation = self.variation(motion, layout, seed)
        frames = simulate_readings(variation.body(motion), variation.layout, seed, fps,
                                   devices=variation.devices, lowpass_hz=variation.lowpass_hz,
                                   differentiation_fps=variation.differentiation_fps)
        return frames, variation.summary()

    def describe(self):
        """``{"name": "randomized", "ranges": {...}}``: what the database's metadata records."""
        return {"name": self.name, "ranges": self.ranges.to_dict()}
