"""What every simulation shares: a sensor's world trajectory on a motion, its acceleration, the
specific force it measures, and the raw stream a simulated device emits.

A sensor is an accelerometer strapped to a bone: it measures the *specific force* ``f = a -
g_vec`` (its acceleration minus gravity, ``g_vec = (0, -9.81, 0)`` m/s^2 in the Y-up BVH world,
so a sensor at rest reads +1 g upward) in its own frame. Numpy only (the zero-phase low-pass of
:func:`~mocap_core.sync.lowpass_zero_phase` imports scipy when it runs).
"""

import math
from dataclasses import dataclass

import numpy as np

from .. import quat
from ..sync import lowpass_zero_phase

#: Standard gravity, m/s^2.
GRAVITY = 9.81
#: Gravity in the Y-up world, m/s^2.
GRAVITY_VECTOR = np.array([0.0, -GRAVITY, 0.0])
#: Zero-phase low-pass of the sensor trajectories before they are differentiated, Hz.
LOWPASS_HZ = 10.0
#: The second-difference stencils of :func:`acceleration`: ``"central"`` (``np.gradient``
#: twice, ``(x[t+2] - 2 x[t] + x[t-2]) / (2 dt)^2`` inside, the project's), ``"three_point"``
#: (``(x[t+1] - 2 x[t] + x[t-1]) / dt^2``, the ends repeated: twice the bandwidth, what a
#: differentiator without smoothing gives).
STENCILS = ("central", "three_point")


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


def acceleration(positions, fps, lowpass_hz=LOWPASS_HZ, differentiation_fps=None,
                 stencil="central"):
    """Second time derivative of ``positions (F, ...)`` m sampled at ``fps`` Hz: ``(F, ...)``
    m/s^2 (zeros for fewer than 3 frames).

    The positions are low-passed at ``lowpass_hz`` with zero phase (None: not at all) and
    differentiated twice by the ``stencil`` (:data:`STENCILS`). With ``differentiation_fps``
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
    second = _second_difference(smooth, 1.0 / rate, stencil)
    return _interpolate_rows(grid, second, times) if coarse else second


def _second_difference(x, dt, stencil):
    """The second derivative ``(m, ...)`` of ``x (m >= 3, ...)`` sampled every ``dt`` s by
    ``stencil`` (:data:`STENCILS`)."""
    if stencil == "central":
        return np.gradient(np.gradient(x, dt, axis=0), dt, axis=0)
    if stencil != "three_point":
        raise ValueError(f"stencil must be one of {STENCILS}, got {stencil!r}")
    inner = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    return np.concatenate([inner[:1], inner, inner[-1:]])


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


def specific_force(motion, layout, lowpass_hz=LOWPASS_HZ, differentiation_fps=None,
                   stencil="central"):
    """Ideal readings of the ``layout``'s sensors on ``motion``: ``(F, S, 3) float64`` g.

    Per sensor, its world position (:func:`sensor_trajectories`) is low-passed at
    ``lowpass_hz`` with zero phase (mocap positions differentiated twice are dominated by
    capture noise; None: no filter) and differentiated twice (:func:`acceleration`, at
    ``differentiation_fps`` if given, else at the motion's rate, by ``stencil``), and the
    specific force is expressed in the sensor frame (:func:`in_sensor_frame`).
    """
    positions, orientations = sensor_trajectories(motion, layout)
    world = acceleration(positions, motion.fps, lowpass_hz, differentiation_fps, stencil)
    return in_sensor_frame(world, orientations)
