"""The ideal simulation, THE simulation every part of the project uses by default: a sensor's
ideal specific force (:mod:`.physics`) through the device's band limit, noise, range and
resolution (:mod:`.accelerometers`), sampled at the device's rate with timing jitter and lost
packets, and resampled by the snapshot buffer.

Where no synchronized recording exists, the method simulates its sensor data ``c`` from real
motion capture. :func:`simulate_readings` is that simulation: the database, the evaluation, the
``simulate`` command and the simulated source all call it, so every part sees identical sensor
data for the same take, layout and seed. It runs :func:`~.physics.specific_force` (ideal, at
the motion's rate), :func:`simulate_streams` (the devices) and
:func:`~mocap_core.sync.resample_streams` (the snapshot buffer that turns raw streams into
fixed-rate frames, exactly as live capture does). scipy is imported inside
:func:`simulate_streams` only.
"""

import math

import numpy as np

from ..sync import resample_streams
from .physics import LOWPASS_HZ, SensorStream, specific_force

#: Relative RMS error of a device's sample clock (its rate is "near" rate_hz).
RATE_ERROR = 0.002


def _device_stream(motion_times, force, duration, device, rng):
    """One sensor's raw stream from its ideal readings ``force (F, 3)`` g at ``motion_times``."""
    from scipy.signal import butter, sosfilt, sosfilt_zi

    rate = device.rate_hz * (1.0 + RATE_ERROR * rng.normal())
    phase = rng.uniform(0.0, 1.0 / rate)
    n = int(math.floor((duration - phase) * rate)) + 1 if duration >= phase else 1
    jitter = np.clip(rng.normal(0.0, device.jitter_s, n), -0.4 / rate, 0.4 / rate)
    times = phase + np.arange(n) / rate + jitter
    values = np.stack([np.interp(times, motion_times, force[:, a]) for a in range(3)], axis=1)
    if device.bandwidth_hz < 0.5 * rate:
        sos = butter(2, device.bandwidth_hz / (0.5 * rate), output="sos")
        initial = sosfilt_zi(sos)[:, :, None] * values[0]
        values, _ = sosfilt(sos, values, axis=0, zi=initial)
    values = device.miscalibrated(values) + rng.normal(size=(n, 3)) * np.asarray(device.noise_g)
    values = device.digitize(values)
    kept = rng.random(n) >= device.drop_probability
    if not kept.any():  # a take shorter than a few packets lost them all: keep its first one
        kept[0] = True
    return SensorStream(times[kept], values[kept].astype(np.float32))


def simulate_streams(motion, layout, seed, devices=None, lowpass_hz=LOWPASS_HZ,
                     differentiation_fps=None, stencil="central"):
    """Raw device streams of the ``layout``'s sensors on ``motion``: list of S
    :class:`~.physics.SensorStream`.

    Per sensor: the ideal :func:`specific_force` is interpolated at the device's sample times
    (about ``rate_hz``, the clock off by ~0.2 %, a random phase, ``jitter_s`` RMS jitter, covering
    0 .. ``motion.duration`` s), band-limited (causal 2nd-order Butterworth at ``bandwidth_hz``),
    given white noise (``noise_g``), clipped at the range and quantized
    (:meth:`DeviceModel.digitize`); packets are lost with ``drop_probability`` (but a stream keeps
    at least its first packet: a take of one frame loses no sensor). ``devices``: one
    :class:`DeviceModel` per sensor (None: :meth:`SensorLayout.device_models`); ``lowpass_hz``,
    ``differentiation_fps`` and ``stencil``: how :func:`specific_force` differentiates.
    Deterministic in ``seed`` (each sensor draws from its own child of
    ``numpy.random.SeedSequence(seed)``).
    """
    devices = layout.device_models() if devices is None else list(devices)
    if len(devices) != len(layout.sensors):
        raise ValueError(f"{len(devices)} device models for {len(layout.sensors)} sensors")
    force = specific_force(motion, layout, lowpass_hz, differentiation_fps, stencil)
    seeds = np.random.SeedSequence(seed).spawn(len(devices))
    generators = [np.random.default_rng(s) for s in seeds]
    return [
        _device_stream(motion.times, force[:, i], motion.duration, device, rng)
        for i, (device, rng) in enumerate(zip(devices, generators))
    ]


def simulate_readings(motion, layout, seed, fps=60.0, **options):
    """Simulated sensor frames of ``motion``: ``(n, 3S) float32`` g at ``fps``.

    THE simulation shared by the database, the evaluation, the ``simulate`` command and the
    simulated source: :func:`simulate_streams` (given ``options``: ``devices``, ``lowpass_hz``,
    ``differentiation_fps``, ``stencil``; none for the project's own simulation) through the
    snapshot buffer (:func:`sync.resample_streams`) at the frame times ``k / fps``, ``n`` being the
    number of frames of ``motion.resample(fps)`` (frame k pairs with that pose).
    """
    n_frames = motion.resample(fps).n_frames
    streams = simulate_streams(motion, layout, seed, **options)
    return resample_streams(streams, np.arange(n_frames) / float(fps))


class IdealSimulation:
    """The project's own simulation (:func:`simulate_readings`) as a simulation object, the
    interface :mod:`.catalogue` gives every simulation: ``readings(motion, layout, seed, fps)
    -> (frames (n, 3S) float32 g, details dict)`` and ``describe() -> dict``."""

    name = "ideal"

    def readings(self, motion, layout, seed, fps=60.0):
        """``(simulate_readings(motion, layout, seed, fps), {})``."""
        return simulate_readings(motion, layout, seed, fps), {}

    def describe(self):
        """``{"name": "ideal"}``."""
        return {"name": self.name}
