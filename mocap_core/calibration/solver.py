"""The mounting solver: the still phases of a recording matched in order to the routine's poses
by a rotation-invariant test (the angles between a sensor's gravity directions across poses equal
those of its bone), each sensor's mounting solved by scipy's ``Rotation.align_vectors``
(Wahba's problem) with its residual in degrees, and warnings about accelerometers that do not
read 1 g when still and about sensors that fit another sensor's slot much better (swapped)."""

import itertools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import limits, quat
from ..errors import CalibrationError
from ..mounts import Mount, Mounts
from ..sensorfile import gap_problem
from .routine import ROUTINE, calibration_poses, pose_gravity, pose_times, routine_duration
from .still_phases import (MIN_STILL_S, NO_READING_G, angles_deg, find_still_phases,
                           merge_phases, sensor_magnitudes)
from .wording import format_fit

#: A sensor's bone must point in directions at least this far apart (deg) across the poses.
MIN_SPREAD_DEG = 30.0
#: A still sensor must read 1 g within this (g).
MAGNITUDE_TOLERANCE_G = 0.1
#: A residual above this (deg) is reported: a pose not held as shown, or a strap that moved.
RESIDUAL_WARN_DEG = 10.0
#: Two sensors are swapped when each fits the other's slot with less than this fraction of the
#: residual it has in its own, and the own residual exceeds :data:`SWAP_MIN_DEG`.
SWAP_RATIO = 0.5
SWAP_MIN_DEG = 5.0
#: Longest recording :func:`calibrate` reads, s (the routine takes 17 s; ten minutes leaves time
#: to spare before and after it, and to perform it again and again).
MAX_RECORDING_S = 600.0
#: The still phases are matched to the poses by trying every choice in time order when there
#: are at most this many (8 phases for the 4 poses: about 1.6 s); beyond (a recording of the
#: routine performed again and again, one with long stillness around it), the choices come from
#: one pass over the phases (:func:`_chained_choices`), which found the same choices on
#: recordings of 8 and 12 phases.
MAX_CHOICES = 70
#: Of one performance of the routine, a pose follows the previous one within this, s.
MAX_POSE_GAP_S = 60.0
#: The best choices of that pass, re-ranked by the whole cost (:func:`_assignment_cost`).
CHAINED_CHOICES = 32


def _assignment_cost(phases, gravity, pose_indices, pose_times, fps):
    """How badly the still ``phases`` fit the calibration poses ``pose_indices``: the sum over
    sensors of the squared fit residual (deg^2) of the best rotation between the phases' gravity
    directions and the bones' (zero for the right poses whatever the mountings, large for a
    wrong pose or a mirror image); ties (poses that differ for no sensor's mounting-free fit)
    go to the timing closest to the routine's, ``pose_times (P,)`` s (1 deg^2 per s^2, a
    constant delay free)."""
    measured = np.stack([phase.directions for phase in phases])  # (K, S, 3)
    expected = gravity[list(pose_indices)]
    cost = 0.0
    if len(phases) > 1:
        cost = sum(fit_mounting(expected[:, i], measured[:, i])[1] ** 2
                   for i in range(measured.shape[1]))
    lag = np.array([0.5 * (phase.start + phase.stop) / fps for phase in phases])
    lag -= np.asarray(pose_times)[list(pose_indices)]
    return cost + float(np.sum((lag - lag.mean()) ** 2))


def match_poses(phases, gravity, poses, pose_times, fps, source="<recording>"):
    """The still phase of each calibration pose: ``phases`` (merged, in time order), ``gravity
    (P, S, 3)`` (:func:`pose_gravity`), ``poses`` (the P calibration poses) and their
    ``pose_times (P,)`` s in the routine, ``fps`` of the frames -> ``list`` of P
    :class:`StillPhase` s, chosen in time order to fit the poses best
    (:func:`_assignment_cost`).

    Raises :class:`CalibrationError` naming ``source`` when there is no still phase (a user
    who never held still) or fewer than the poses (naming the pose that is missing or was held
    too briefly).
    """
    hint = f"hold each pose still for about {poses[0].hold_s:g} s"
    if not phases:
        raise CalibrationError(f"{source}: no still phase of {MIN_STILL_S:g} s or more: the "
                               f"sensors never held still ({hint})")
    if len(phases) < len(poses):
        found = min(itertools.combinations(range(len(poses)), len(phases)),
                    key=lambda subset: _assignment_cost(phases, gravity, subset, pose_times, fps))
        missing = [f"'{pose.name}'" for i, pose in enumerate(poses) if i not in found]
        raise CalibrationError(f"{source}: {len(phases)} still poses of the routine's "
                               f"{len(poses)}: {', '.join(missing)} missing or too short ({hint})")
    everything = range(len(poses))
    if math.comb(len(phases), len(poses)) <= MAX_CHOICES:
        choices = itertools.combinations(range(len(phases)), len(poses))
    else:
        choices = _chained_choices(phases, gravity, pose_times, fps)
    chosen = min(choices, key=lambda subset: _assignment_cost([phases[i] for i in subset],
                                                             gravity, everything, pose_times,
                                                             fps))
    return [phases[i] for i in chosen]


def _chained_choices(phases, gravity, pose_times, fps):
    """The :data:`CHAINED_CHOICES` most likely choices of P phases in time order for the P poses
    (``gravity (P, S, 3)``, ``pose_times (P,)`` s), in time linear in the number of phases: a
    pass over the phases (dynamic programming along the poses) scoring consecutive poses only:
    per sensor the squared difference (deg^2) between the angle of the two phases' directions and
    that of the two poses' gravity (a mounting turns both alike), plus the squared difference
    (s^2) between their gap and the routine's. A pose follows the previous one within
    :data:`MAX_POSE_GAP_S`; still phases last at least :data:`MIN_STILL_S`, so a pose has a
    bounded number of predecessors. -> list of index tuples."""
    directions = np.stack([phase.directions for phase in phases])  # (K, S, 3)
    middles = np.array([0.5 * (phase.start + phase.stop) / fps for phase in phases])
    expected = angles_deg(gravity[:-1], gravity[1:])  # (P - 1, S)
    gaps = np.diff(np.asarray(pose_times, dtype=np.float64))
    reach = int((np.arange(len(phases))
                 - np.searchsorted(middles, middles - MAX_POSE_GAP_S)).max())
    best = np.zeros(len(phases))
    links = []
    for pose in range(len(gravity) - 1):
        cost = np.full(len(phases), np.inf)
        previous = np.full(len(phases), -1)
        for offset in range(1, reach + 1):
            before = np.arange(len(phases) - offset)
            after = before + offset
            gap = middles[after] - middles[before]
            total = best[before] + ((angles_deg(directions[before], directions[after])
                                     - expected[pose]) ** 2).sum(axis=1) \
                + (gap - gaps[pose]) ** 2
            total[gap > MAX_POSE_GAP_S] = np.inf
            better = total < cost[after]
            cost[after[better]] = total[better]
            previous[after[better]] = before[better]
        links.append(previous)
        best = cost
    choices = []
    for last in np.argsort(best, kind="stable")[:CHAINED_CHOICES]:
        if not np.isfinite(best[last]):
            break
        chain = [int(last)]
        for previous in reversed(links):
            chain.append(int(previous[chain[-1]]))
        choices.append(tuple(reversed(chain)))
    return choices


def recording_rate(times, source="<recording>"):
    """The frame rate (Hz) of a recording's frame ``times (n,)`` s (the median step's):
    :class:`CalibrationError` naming ``source`` for fewer than 2 frames and for a gap longer than
    ``limits.MAX_GAP_S`` (frames lost or the clock jumped: the poses' lengths and timing would be
    wrong), the gap named with its time."""
    times = np.asarray(times, dtype=np.float64)
    if len(times) < 2:
        raise CalibrationError(f"{source}: needs at least 2 frames with increasing times")
    problem = gap_problem(times)
    if problem:
        raise CalibrationError(f"{source}: {problem}; record the routine again")
    return 1.0 / float(np.median(np.diff(times)))


def fit_mounting(bone_directions, sensor_directions):
    """The rotation ``R`` (sensor -> bone) with ``bone_directions ~ R sensor_directions`` (both
    ``(P, 3)`` unit vectors, P >= 2) by scipy's ``Rotation.align_vectors`` -> ``(rotation (4,)
    wxyz, residual_deg)``, the residual the RMS angle between the bone directions and the
    rotated sensor directions. A rotation cannot fit a mirror image: a left-handed axis set (or
    a mirrored limb) leaves a large residual."""
    from scipy.spatial.transform import Rotation

    bone = np.asarray(bone_directions, dtype=np.float64)
    sensor = np.asarray(sensor_directions, dtype=np.float64)
    with warnings.catch_warnings():  # parallel directions: any turn about them fits as well
        warnings.simplefilter("ignore", UserWarning)
        rotation, _ = Rotation.align_vectors(bone, sensor)
    residual = angles_deg(bone, rotation.apply(sensor))
    return quat.from_rotation(rotation), float(np.sqrt(np.mean(residual ** 2)))


def _spread_deg(directions):
    """The largest angle (deg) between any two of ``directions (P, 3)``."""
    return float(max(angles_deg(a, b) for a, b in itertools.combinations(directions, 2)))


def turn_and_tilt(rotation, reference, axis):
    """How ``rotation`` (wxyz, sensor -> bone) differs from ``reference``: ``(turn_deg,
    tilt_deg)``, the turn about the limb ``axis (3,)`` (bone frame) in (-180, 180] and the tilt
    of the rest off it (swing-twist decomposition of ``rotation * reference^-1``)."""
    delta = quat.multiply(rotation, quat.conjugate(reference))
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    along = np.dot(delta[1:], axis)
    turn = -((180.0 - math.degrees(2.0 * math.atan2(along, delta[0]))) % 360.0 - 180.0)
    twist = quat.normalize(np.concatenate([[delta[0]], along * axis]))
    swing = quat.multiply(delta, quat.conjugate(twist))
    return turn, math.degrees(2.0 * math.acos(min(1.0, abs(swing[0]))))


@dataclass(frozen=True)
class SensorFit:
    """One sensor's calibration: ``name``, ``bone``, ``device``; ``rotation`` (4,) the measured
    mounting (sensor -> bone) and ``residual_deg``; ``turn_deg`` / ``tilt_deg`` from the model's
    mounting (:func:`turn_and_tilt`); ``magnitude_g`` read when still (mean over the poses);
    ``usable``: False when its bone does not point two clearly different ways in the routine
    (then the model's mounting is kept)."""

    name: str
    bone: str
    device: str
    rotation: tuple
    residual_deg: float
    turn_deg: float
    tilt_deg: float
    magnitude_g: float
    usable: bool = True


@dataclass
class CalibrationResult:
    """What :func:`calibrate` found: ``fits`` (one :class:`SensorFit` per sensor of the layout),
    ``mounts`` (the usable fits as :class:`~.mounts.Mounts`), ``warnings`` (one line each),
    ``phases``: ``(pose name, start s, stop s)`` of the still phase used for each pose;
    ``swapped``: ``{sensor: the sensor it is swapped with}`` (both ways)."""

    fits: list
    mounts: Mounts
    warnings: list
    phases: list
    swapped: dict = field(default_factory=dict)

    def lines(self):
        """The report: one line per sensor, then the warnings."""
        return [format_fit(fit) for fit in self.fits] + [f"warning: {w}" for w in self.warnings]

    def status(self, fit):
        """``(ok, short text)`` of one of the :attr:`fits`, for an interface's per-sensor row
        (the warnings say more): ``"ok, 0.3°"``, or the first of what is wrong: swapped, not
        1 g, not calibrated, a residual over :data:`RESIDUAL_WARN_DEG`."""
        if fit.name in self.swapped:
            return False, f"swapped with {self.swapped[fit.name]}"
        if abs(fit.magnitude_g - 1.0) > MAGNITUDE_TOLERANCE_G:
            return False, f"reads {fit.magnitude_g:.2f} g"
        if not fit.usable:
            return False, "not calibrated"
        if fit.residual_deg > RESIDUAL_WARN_DEG:
            return False, f"residual {fit.residual_deg:.1f}°"
        return True, f"ok, {fit.residual_deg:.1f}°"


def calibrate(frames, fps, layout, skeleton, routine=ROUTINE, source="<recording>", serials=None):
    """Solve the mounting of every sensor from a recording of the routine.

    ``frames (n, 3S)`` g in the channel order of ``layout`` (the model's), at ``fps`` Hz;
    ``skeleton``: the model's (the bone frames the mountings are expressed in); ``serials``:
    optional ``{sensor: remote serial}`` kept in the mounts. Returns a
    :class:`CalibrationResult`; raises :class:`CalibrationError` naming ``source`` when the
    recording has no usable still phases (too short, never still, a pose missing) or is longer
    than :data:`MAX_RECORDING_S`. Time linear in the recording's length.
    """
    problem = limits.fps_problem(fps)
    if problem:
        raise CalibrationError(f"{source}: frame rate {problem}")
    if len(frames) / fps > MAX_RECORDING_S:
        raise CalibrationError(f"{source}: {len(frames) / fps:.0f} s is longer than the "
                               f"{MAX_RECORDING_S:.0f} s a calibration recording may last: record "
                               f"the routine ({routine_duration(routine):.0f} s) alone")
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] != layout.n_channels:
        raise CalibrationError(f"{source}: expected frames of {layout.n_channels} channels "
                               f"({', '.join(layout.names)}), got shape {frames.shape}")
    poses = calibration_poses(routine)
    if len(frames) < MIN_STILL_S * fps * len(poses):
        raise CalibrationError(f"{source}: {len(frames) / fps:.1f} s is too short for the "
                               f"routine ({routine_duration(routine):.0f} s, {len(poses)} poses)")
    if not np.all(np.isfinite(frames)):
        raise CalibrationError(f"{source}: readings are not all finite numbers")
    silent = np.mean(sensor_magnitudes(frames) < NO_READING_G, axis=0) > 0.5
    if silent.any():
        names = ", ".join(np.asarray(layout.names)[silent])
        raise CalibrationError(f"{source}: {names} read nothing (under {NO_READING_G:g} g most "
                               "of the time): not connected or not sending; connect them and "
                               "calibrate again")
    gravity = pose_gravity(skeleton, layout, routine)
    phases = match_poses(merge_phases(find_still_phases(frames, fps)), gravity, poses,
                         pose_times(routine), fps, source)
    measured = np.stack([phase.directions for phase in phases])  # (P, S, 3)
    magnitudes = np.stack([phase.magnitudes for phase in phases]).mean(axis=0)
    fits = [_fit_sensor(spec, gravity[:, i], measured[:, i], magnitudes[i])
            for i, spec in enumerate(layout.sensors)]
    swapped = _swapped_pairs(fits, layout, gravity, measured)
    notes = _warnings(fits, swapped)
    serials = serials or {}
    mounts = Mounts(Mount(f.name, f.bone, f.rotation, f.residual_deg, serials.get(f.name))
                    for f in fits if f.usable)
    spans = [(pose.name, phase.start / fps, phase.stop / fps) for pose, phase in zip(poses, phases)]
    partners = {fits[i].name: fits[j].name for a, b, _, _ in swapped for i, j in ((a, b), (b, a))}
    return CalibrationResult(fits, mounts, notes, spans, partners)


def _fit_sensor(spec, bone_directions, sensor_directions, magnitude):
    usable = _spread_deg(bone_directions) >= MIN_SPREAD_DEG
    rotation, residual = fit_mounting(bone_directions, sensor_directions)
    if not usable:
        rotation, residual = np.asarray(spec.rotation), 0.0
    axis = spec.offset if np.any(spec.offset) else (1.0, 0.0, 0.0)
    turn, tilt = turn_and_tilt(rotation, spec.rotation, axis)
    return SensorFit(spec.name, spec.bone, spec.device, tuple(np.asarray(rotation).tolist()),
                     residual, turn, tilt, float(magnitude), usable)


def _warnings(fits, swapped):
    """The warning lines: accelerometers off 1 g, the ``swapped`` pairs (of
    :func:`_swapped_pairs`), large residuals."""
    notes = []
    for fit in fits:
        if abs(fit.magnitude_g - 1.0) > MAGNITUDE_TOLERANCE_G:
            notes.append(f"{fit.name}: reads {fit.magnitude_g:.2f} g when still, not about 1 g: "
                            f"its {fit.device} accelerometer calibration is off (reconnect it; a "
                            "Nunchuk without valid calibration data reads the wrong scale)")
    for a, b, own, crossed in swapped:
        device = "Wii Remotes" if fits[a].device == "wiimote" else "Nunchuks"
        notes.append(f"swapped: {fits[a].name} and {fits[b].name} read like each other's limb "
                        f"(residual {own:.1f} deg in place, {crossed:.1f} deg exchanged): exchange "
                        f"the {device} of {fits[a].name} and {fits[b].name} (or their entries in "
                        "the sensor assignment), then calibrate again")
    flagged = {i for pair in swapped for i in pair[:2]}
    for i, fit in enumerate(fits):
        if fit.usable and i not in flagged and fit.residual_deg > RESIDUAL_WARN_DEG:
            notes.append(f"{fit.name}: residual {fit.residual_deg:.1f} deg: a pose was not held "
                            "as shown or the strap moved during the routine; calibrate again")
    return notes


def _swapped_pairs(fits, layout, gravity, measured):
    """``[(i, j, own residual, exchanged residual)]``: pairs of sensors of one device kind whose
    readings each fit the other's slot much better than their own (:data:`SWAP_RATIO`)."""
    residual = {}
    for i, j in itertools.product(range(len(fits)), repeat=2):
        if fits[i].device == fits[j].device and fits[i].usable and fits[j].usable:
            residual[i, j] = fit_mounting(gravity[:, j], measured[:, i])[1]
    pairs = []
    for i, j in itertools.combinations(range(len(fits)), 2):
        if (i, j) not in residual:
            continue
        own = min(residual[i, i], residual[j, j])
        crossed = max(residual[i, j], residual[j, i])
        if own > SWAP_MIN_DEG and crossed < SWAP_RATIO * own:
            pairs.append((i, j, own, crossed))
    return pairs
