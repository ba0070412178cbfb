"""Another plausible simulation of the sensors, for testing only: settings no training uses.

Readings of a held-out take made in another way than the project's simulation
(:mod:`.ideal`) and its randomized training variant (:mod:`.randomized`), to measure how
much a model has learned its own simulator (``evaluate --simulation other``,
``scripts/robustness_study.py``). What it shares with them is physics and hardware: forward
kinematics of the take's own skeleton, the specific force in the sensor's frame, the devices'
range and resolution, and the snapshot buffer of live capture. Everything else is its own:

- **strap positions**: each sensor a quarter of its segment from one end or the other (the end
  drawn per sensor, give or take 5 % of the segment), on the strapped face at a limb radius of
  14 % of the segment's length;
- **differentiation**: no low-pass filter: the second derivative of a cubic smoothing spline
  through each coordinate of the positions, its smoothing chosen by generalized
  cross-validation (scipy's ``make_smoothing_spline``; the standard way biomechanics
  differentiates motion capture), so the data, not a chosen cutoff, decide what is noise.
  ``differentiation="differences"`` instead takes plain three-point second differences at the
  take's rate without any smoothing: a stress test, not a plausible device (it passes the
  capture's noise, about 1 g rms, into the readings);
- **device response**: the ADXL330's single-pole RC output filter (``f = 1 / (2 pi 32 kOhm
  C)``, 50 Hz) run on the force interpolated at 1 kHz, then sampled at the report times;
- **noise**: the datasheet's white noise over that filter's band, strap vibration as
  first-order (exponentially correlated) noise, a constant offset and a slowly wandering bias
  (random walk) per axis, and a gain error per axis;
- **reports**: a Wii Remote and the Nunchuk on its port arrive in the same report (one time
  stamp, lost together), about 100 reports/s on a clock off by up to 0.3 %, each stamped on
  arrival after a Bluetooth latency of 2 ms plus an exponential delay, and lost in bursts
  (a two-state Gilbert-Elliott channel).

Deterministic in the seed (its own random stream). Use it to test, never to train.
"""

import math
from dataclasses import dataclass

import numpy as np

from ..sync import resample_streams
from .layout import SensorLayout, SensorSpec
from .physics import SensorStream, in_sensor_frame, sensor_trajectories
from .randomized import NOISE_DENSITY, perpendicular_face, segment_vector

#: Salt of this simulation's random stream: ``SeedSequence([seed, OTHER_SALT])``.
OTHER_SALT = 0x07E4_0001


@dataclass(frozen=True)
class OtherSettings:
    """The other simulation's settings (see the module docstring; times in s, rates in Hz).

    ``differentiation``: ``"spline"`` (smoothing spline, GCV) or ``"differences"`` (three-point
    second differences, no smoothing); ``quarter``: distance of each strap from the nearer end
    of its segment, as a fraction;
    ``quarter_spread``: +- around it; ``radius``: limb radius as a fraction of the segment;
    ``rc_hz``: the RC output filter's cutoff; ``filter_fps``: the rate the RC filter runs at;
    ``vibration_g``, ``vibration_s``: rms and correlation time of the strap's vibration;
    ``offset_g``: +- constant offset per axis; ``bias_walk_g``: the bias's random walk, g per
    sqrt(s); ``gain``: rms gain error per axis; ``report_hz``, ``clock_error``: report rate and
    the rms relative error of its clock; ``latency_s``, ``latency_spread_s``: fixed and mean
    exponential arrival delay; ``burst_start``, ``burst_end``: per report, the chance that a
    loss burst starts and that it ends; ``good_loss``: chance of losing a report outside bursts.
    """

    differentiation: str = "spline"
    quarter: float = 0.25
    quarter_spread: float = 0.05
    radius: float = 0.14
    rc_hz: float = 50.0
    filter_fps: float = 1000.0
    vibration_g: float = 0.015
    vibration_s: float = 0.03
    offset_g: float = 0.02
    bias_walk_g: float = 0.002
    gain: float = 0.01
    report_hz: float = 100.0
    clock_error: float = 0.003
    latency_s: float = 0.002
    latency_spread_s: float = 0.002
    burst_start: float = 0.005
    burst_end: float = 0.25
    good_loss: float = 0.005


def strapped_elsewhere(skeleton, layout, settings, rng):
    """``layout`` with every sensor placed by this simulation's rule on ``skeleton`` (a quarter
    of its segment from a drawn end, on its strapped face at the limb radius; mountings kept)
    -> :class:`~.layout.SensorLayout`."""
    specs = []
    for spec, joint in zip(layout.sensors, layout.resolve(skeleton)):
        segment = segment_vector(skeleton, joint)
        near_end = rng.random() < 0.5
        spread = rng.uniform(-settings.quarter_spread, settings.quarter_spread)
        length = 0.0 if segment is None else float(np.linalg.norm(segment))
        if length < 1e-9:
            specs.append(spec)
            continue
        fraction = (settings.quarter if near_end else 1.0 - settings.quarter) + spread
        face = perpendicular_face(spec.rotation, segment / length)
        offset = fraction * segment + settings.radius * length * face
        specs.append(SensorSpec(spec.name, spec.bone, offset, spec.rotation, spec.device))
    return SensorLayout(specs)


def second_differences(positions, fps):
    """``(p[t+1] - 2 p[t] + p[t-1]) fps^2`` of ``positions (F, ...)`` m, no smoothing, the end
    frames repeating their neighbours' -> ``(F, ...)`` m/s^2 (zeros under 3 frames)."""
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) < 3:
        return np.zeros_like(positions)
    inner = (positions[2:] - 2.0 * positions[1:-1] + positions[:-2]) * fps * fps
    return np.concatenate([inner[:1], inner, inner[-1:]])


def spline_second_derivative(positions, fps):
    """The second derivative at the frame times of a cubic smoothing spline through each
    coordinate of ``positions (F, ...)`` m sampled at ``fps``, its smoothing chosen by
    generalized cross-validation -> ``(F, ...)`` m/s^2 (three-point differences under 5
    frames)."""
    from scipy.interpolate import make_smoothing_spline

    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) < 5:
        return second_differences(positions, fps)
    times = np.arange(len(positions)) / fps
    flat = positions.reshape(len(positions), -1)
    second = np.stack([make_smoothing_spline(times, flat[:, k])(times, 2)
                       for k in range(flat.shape[1])], axis=1)
    return second.reshape(positions.shape)


#: The differentiations of :class:`OtherSettings`, by name.
DIFFERENTIATIONS = {"spline": spline_second_derivative, "differences": second_differences}


def report_groups(layout):
    """Sensors that arrive in the same report: each Nunchuk with the Wii Remote before it,
    every other sensor alone -> list of lists of sensor indices."""
    groups = []
    for i, spec in enumerate(layout.sensors):
        previous = groups[-1] if groups else None
        if (spec.device == "nunchuk" and previous is not None and len(previous) == 1
                and layout.sensors[previous[0]].device == "wiimote"):
            previous.append(i)
        else:
            groups.append([i])
    return groups


def _reports(duration, settings, rng):
    """Report times (m,) s, their arrival stamps (m,) s and which arrived (m,) bool."""
    rate = settings.report_hz * (1.0 + settings.clock_error * rng.normal())
    phase = rng.uniform(0.0, 1.0 / rate)
    times = phase + np.arange(int(math.floor(max(duration - phase, 0.0) * rate)) + 1) / rate
    delay = settings.latency_s + rng.exponential(settings.latency_spread_s, len(times))
    arrival = np.maximum.accumulate(times + delay)
    kept = np.empty(len(times), dtype=bool)
    in_burst = False
    for k, draw in enumerate(rng.random((len(times), 2))):
        in_burst = draw[0] >= settings.burst_end if in_burst else draw[0] < settings.burst_start
        kept[k] = not in_burst and draw[1] >= settings.good_loss
    kept[0] = True  # the stream starts with a report
    return times, arrival, kept


def _rc_response(times, force, settings):
    """The single-pole RC output filter on ``force (F, 3)`` g given at ``times (F,)``: the
    filtered force on a ``filter_fps`` grid -> (grid (G,), values (G, 3))."""
    from scipy.signal import lfilter

    grid = np.arange(int(math.floor(times[-1] * settings.filter_fps)) + 1) / settings.filter_fps
    fine = np.stack([np.interp(grid, times, force[:, a]) for a in range(3)], axis=1)
    alpha = 1.0 - math.exp(-2.0 * math.pi * settings.rc_hz / settings.filter_fps)
    filtered, _ = lfilter([alpha], [1.0, alpha - 1.0], fine, axis=0,
                          zi=((1.0 - alpha) * fine[0])[None, :])
    return grid, filtered


def _sensor_noise(times, device, settings, rng):
    """Noise, offset, wandering bias and gain error of one sensor at ``times (m,)`` s ->
    (gain (3,), additive (m, 3) g)."""
    n = len(times)
    white = np.asarray(NOISE_DENSITY[device]) * math.sqrt(0.5 * math.pi * settings.rc_hz)
    steps = np.diff(times, prepend=times[0])
    decay = np.exp(-steps / settings.vibration_s)[:, None]
    kicks = rng.normal(size=(n, 3)) * settings.vibration_g * np.sqrt(1.0 - decay ** 2)
    vibration = np.empty((n, 3))
    state = rng.normal(size=3) * settings.vibration_g
    for k in range(n):
        state = decay[k] * state + kicks[k]
        vibration[k] = state
    walk = np.cumsum(rng.normal(size=(n, 3)) * settings.bias_walk_g * np.sqrt(steps)[:, None],
                     axis=0)
    offset = rng.uniform(-settings.offset_g, settings.offset_g, 3)
    gain = 1.0 + settings.gain * rng.normal(size=3)
    return gain, rng.normal(size=(n, 3)) * white + vibration + walk + offset


class OtherSimulation:
    """Another plausible simulation (see the module docstring): ``readings(motion, layout,
    seed, fps)`` like the project's, with :class:`OtherSettings`."""

    name = "other"

    def __init__(self, settings=None):
        self.settings = OtherSettings() if settings is None else settings

    def readings(self, motion, layout, seed, fps=60.0):
        """``(frames (n, 3S) float32 g at fps, details dict)``, frame k pairing with frame k of
        ``motion.resample(fps)``; deterministic in ``seed``."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), OTHER_SALT]))
        placed = strapped_elsewhere(motion.skeleton, layout, self.settings, rng)
        positions, orientations = sensor_trajectories(motion, placed)
        differentiate = DIFFERENTIATIONS[self.settings.differentiation]
        force = in_sensor_frame(differentiate(positions, motion.fps), orientations)
        streams = [None] * len(placed.sensors)
        devices = placed.device_models()
        for group in report_groups(placed):
            report_times, arrival, kept = _reports(motion.duration, self.settings, rng)
            for i in group:
                grid, filtered = _rc_response(motion.times, force[:, i], self.settings)
                values = np.stack([np.interp(report_times, grid, filtered[:, a])
                                   for a in range(3)], axis=1)
                gain, additive = _sensor_noise(report_times, placed.sensors[i].device,
                                               self.settings, rng)
                digitized = devices[i].digitize(values * gain + additive)
                streams[i] = SensorStream(arrival[kept], digitized[kept].astype(np.float32))
        n_frames = motion.resample(fps).n_frames
        return resample_streams(streams, np.arange(n_frames) / float(fps)), {}

    def describe(self):
        """``{"name": "other", "settings": {...}}``."""
        from dataclasses import asdict

        return {"name": self.name, "settings": asdict(self.settings)}
