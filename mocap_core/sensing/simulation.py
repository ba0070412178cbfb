"""Simulation of sensor readings from motion capture: THE simulation every part of the project uses.

Where no synchronized recording exists, the method simulates its sensor data ``c`` from real
motion capture. A sensor is an accelerometer strapped to a bone: it measures the *specific force*
``f = a - g_vec`` (its acceleration minus gravity, ``g_vec = (0, -9.81, 0)`` m/s^2 in the Y-up BVH
world, so a sensor at rest reads +1 g upward) in its own frame, through the device's band limit,
noise, range and resolution (:mod:`.accelerometers`), sampled at the device's rate with timing
jitter and lost packets.

:func:`simulate_readings` is THE simulation: the database, the evaluation, the ``simulate``
command and the simulated source all call it, so every part sees identical sensor data for the
same take, layout and seed. It runs :func:`specific_force` (ideal, at the motion's rate),
:func:`simulate_streams` (the devices) and :func:`~mocap_core.sync.resample_streams` (the
snapshot buffer that turns raw streams into fixed-rate frames, exactly as live capture does).
scipy is imported inside :func:`simulate_streams` only.
"""

import math
from dataclasses import dataclass

import numpy as np

from .. import quat
from ..sync import lowpass_zero_phase, resample_streams

#: Standard gravity, m/s^2.
GRAVITY = 9.81
#: Gravity in the Y-up world, m/s^2.
GRAVITY_VECTOR = np.array([0.0, -GRAVITY, 0.0])
#: Relative RMS error of a device's sample clock (its rate is "near" rate_hz).
RATE_ERROR = 0.002
#: Zero-phase low-pass of the sensor trajectories before they are differentiated, Hz.
LOWPASS_HZ = 10.0


@dataclass(frozen=True, eq=False)
class SensorStream:
    """Raw samples of one sensor: ``times (m,) float64`` s (increasing), ``values (m, 3) float32``
    g in the sensor frame."""

    times: np.ndarray
    values: np.ndarray


def sensor_trajectories(motion, layout):
    """World trajectories of the ``layout``'s sensors on ``motion`` by forward kinematics:
    ``positions (F, S, 3)`` m, ``p = p_bone + R_bone offset``, and ``orientations (F, S, 4)``
    wxyz sensor -> world, ``R_sensor = R_bone * rotation``."""
    joints = layout.resolve(motion.skeleton)
    positions, orientations = motion.forward_kinematics()
    bone_orientation = orientations[:, joints]
    offsets = np.array([spec.offset for spec in layout.sensors])
    mounting = np.array([spec.rotation for spec in layout.sensors])
    return (positions[:, joints] + quat.rotate(bone_orientation, offsets),
            quat.multiply(bone_orientation, mounting))


def acceleration(positions, fps, lowpass_hz=LOWPASS_HZ, differentiation_fps=None):
    """Second time derivative of ``positions (F, ...)`` m sampled at ``fps`` Hz: ``(F, ...)``
    m/s^2 (zeros for fewer than 3 frames).

    The positions are low-passed at ``lowpass_hz`` with zero phase (None: not at all) and
    differentiated twice by central differences (``np.gradient``). With ``differentiation_fps``
    below ``fps`` this happens on the positions linearly interpolated at that rate (coarser
    differences smooth more), and the result is interpolated back to the frame times.
    """
    positions = np.asarray(positions, dtype=np.float64)
    n = len(positions)
    coarse = differentiation_fps is not None and differentiation_fps < fps
    times = np.arange(n) / fps
    grid = np.arange(int(math.floor(times[-1] * differentiation_fps + 1e-9)) + 1) \
        / differentiation_fps if coarse and n else times
    if len(grid) < 3:
        return np.zeros_like(positions)
    rate = differentiation_fps if coarse else fps
    sampled = _interpolate_rows(times, positions, grid) if coarse else positions
    smooth = lowpass_zero_phase(sampled, rate, lowpass_hz)
    dt = 1.0 / rate
    second = np.gradient(np.gradient(smooth, dt, axis=0), dt, axis=0)
    return _interpolate_rows(grid, second, times) if coarse else second


def _interpolate_rows(times, values, at):
    """Linear interpolation of ``values (m, ...)`` given at ``times (m,)`` to ``at (n,)``."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.interp(at, times, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return out.reshape((len(at),) + values.shape[1:])


def in_sensor_frame(acceleration_world, orientations):
    """The specific force ``f = a - g_vec`` of world accelerations ``(F, S, 3)`` m/s^2 in the
    frames ``orientations (F, S, 4)`` (sensor -> world), ``R_sensor^T f / 9.81``: ``(F, S, 3)``
    g; a sensor at rest reads +1 g along the world up axis."""
    force = acceleration_world - GRAVITY_VECTOR
    return quat.rotate(quat.conjugate(orientations), force) / GRAVITY


def specific_force(motion, layout, lowpass_hz=LOWPASS_HZ, differentiation_fps=None):
    """Ideal readings of the ``layout``'s sensors on ``motion``: ``(F, S, 3) float64`` g.

    Per sensor, its world position (:func:`sensor_trajectories`) is low-passed at
    ``lowpass_hz`` with zero phase (mocap positions differentiated twice are dominated by
    capture noise; None: no filter) and differentiated twice (:func:`acceleration`, at
    ``differentiation_fps`` if given, else at the motion's rate), and the specific force is
    expressed in the sensor frame (:func:`in_sensor_frame`).
    """
    positions, orientations = sensor_trajectories(motion, layout)
    world = acceleration(positions, motion.fps, lowpass_hz, differentiation_fps)
    return in_sensor_frame(world, orientations)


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
                     differentiation_fps=None):
    """Raw device streams of the ``layout``'s sensors on ``motion``: list of S
    :class:`SensorStream`.

    Per sensor: the ideal :func:`specific_force` is interpolated at the device's sample times
    (about ``rate_hz``, the clock off by ~0.2 %, a random phase, ``jitter_s`` RMS jitter, covering
    0 .. ``motion.duration`` s), band-limited (causal 2nd-order Butterworth at ``bandwidth_hz``),
    given white noise (``noise_g``), clipped at the range and quantized
    (:meth:`DeviceModel.digitize`); packets are lost with ``drop_probability`` (but a stream keeps
at least its first packet: a take of one frame loses no sensor). ``devices``: one
    :class:`DeviceModel` per sensor (None: :meth:`SensorLayout.device_models`); ``lowpass_hz``
    and ``differentiation_fps``: how :func:`specific_force` differentiates. Deterministic in
    ``seed`` (each sensor draws from its own child of ``numpy.random.SeedSequence(seed)``).
    """
    devices = layout.device_models() if devices is None else list(devices)
    if len(devices) != len(layout.sensors):
        raise ValueError(f"{len(devices)} device models for {len(layout.sensors)} sensors")
    force = specific_force(motion, layout, lowpass_hz, differentiation_fps)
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
    ``differentiation_fps``; none for the project's own simulation) through the snapshot buffer
    (:func:`sync.resample_streams`) at the frame times ``k / fps``, ``n`` being the number of
    frames of ``motion.resample(fps)`` (frame k pairs with that pose).
    """
    n_frames = motion.resample(fps).n_frames
    streams = simulate_streams(motion, layout, seed, **options)
    return resample_streams(streams, np.arange(n_frames) / float(fps))


class IdealSimulation:
    """The project's own simulation (:func:`simulate_readings`) as a simulation object, the
    interface :mod:`.simulators` gives every simulation: ``readings(motion, layout, seed, fps)
    -> (frames (n, 3S) float32 g, details dict)`` and ``describe() -> dict``."""

    name = "ideal"

    def readings(self, motion, layout, seed, fps=60.0):
        """``(simulate_readings(motion, layout, seed, fps), {})``."""
        return simulate_readings(motion, layout, seed, fps), {}

    def describe(self):
        """``{"name": "ideal"}``."""
        return {"name": self.name}
