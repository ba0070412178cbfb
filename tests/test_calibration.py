"""Mounting calibration: device frames, the recommended strapping, the routine, still phases, the
solver on exact and noisy data, missing poses, restless users, swapped sensors, mounts files."""

import dataclasses
import math

import numpy as np
import pytest

from fake_wiimote import NUNCHUK_CAL, WIIBREW_BLOCK, nunchuk_bytes, wiimote_accel_bytes
from mocap_core.calibration.routine import (LEAD_IN_S, ROUTINE, calibration_poses, default_skeleton,
                                           guided_routine, guided_steps, pose_gravity, pose_times,
                                           routine_duration, routine_motion, step_at)
from mocap_core.calibration.solver import _spread_deg, calibrate, fit_mounting
from mocap_core.calibration.still_phases import find_still_phases, merge_phases
from mocap_core.calibration.wording import strapping_words
from mocap_core import quat
from mocap_core import read_take
from mocap_core.devices import wiimote as w
from mocap_core.errors import CalibrationError
from mocap_core.mounts import (Mount, Mounts, apply_mounts, mounts_path, save_take_mounts,
                               take_mounts)
from mocap_core.sensing.layout import DEFAULT_STRAPPING, SensorLayout, turned_about_limbs
from mocap_core.sensing.ideal import simulate_readings
from mocap_core.sensing.physics import specific_force

FPS = 60.0


@pytest.fixture(scope="module")
def skeleton():
    return default_skeleton()


@pytest.fixture(scope="module")
def layout(skeleton):
    return SensorLayout.default(skeleton)


@pytest.fixture(scope="module")
def routine(skeleton):
    return routine_motion(skeleton, fps=FPS)


@pytest.fixture(scope="module")
def readings(routine, layout):
    """The routine read by sensors strapped exactly as the default layout says."""
    return simulate_readings(routine, layout, seed=3, fps=FPS)


def _channels(layout, name):
    start = 3 * layout.names.index(name)
    return slice(start, start + 3)


def _exchanged(readings, layout, pairs):
    swapped = readings.copy()
    for a, b in pairs:
        swapped[:, _channels(layout, a)] = readings[:, _channels(layout, b)]
        swapped[:, _channels(layout, b)] = readings[:, _channels(layout, a)]
    return swapped


# ---- device frames ---------------------------------------------------------------------------

def _decoded(kind, raw):
    """What the protocol emits for one data report carrying ``raw`` counts on ``kind``."""
    samples = []
    protocol = w.WiimoteProtocol(0, send=lambda report: None, clock=lambda: 0.0,
                                 on_sample=lambda k, t, g: samples.append((k, g)))
    protocol.calibration = w.decode_wiimote_block(WIIBREW_BLOCK)
    protocol.nunchuk_calibration = w.decode_nunchuk_calibration(NUNCHUK_CAL)
    protocol.extension = "nunchuk"
    accel = raw if kind == "wiimote" else protocol.calibration.zero
    nunchuk = raw if kind == "nunchuk" else protocol.nunchuk_calibration.zero
    protocol.handle(bytes([0x35]) + wiimote_accel_bytes(accel) + nunchuk_bytes(nunchuk)
                    + bytes(10), 0.0)
    return dict(samples)[kind]


def test_the_device_frame_is_proper_and_right_handed():
    matrix = w.DEVICE_FROM_RAW
    np.testing.assert_allclose(matrix @ matrix.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(matrix) == pytest.approx(1.0)
    x, y, z = matrix.T @ np.eye(3)  # the device axes in raw coordinates
    np.testing.assert_allclose(np.cross(x, y), z)
    # The raw axes as the sources give them: X the left side, Y the rear end, Z the top face;
    # in body terms (front, left, top) = (1, 0, 0), (0, 1, 0), (0, 0, 1) that set is proper too.
    raw_in_body = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]).T
    assert np.linalg.det(raw_in_body) == pytest.approx(1.0)


@pytest.mark.parametrize("kind", ["wiimote", "nunchuk"])
@pytest.mark.parametrize("up_axis, expected", [
    (2, (0.0, 0.0, 1.0)),   # lying top face up: raw +Z (wiibrew) -> device +z
    (1, (-1.0, 0.0, 0.0)),  # rear end (expansion port / cable) up: raw +Y -> front end down
    (0, (0.0, 1.0, 0.0)),   # left side up: raw +X -> device +y (left)
])
def test_the_decoder_emits_readings_in_the_device_frame(kind, up_axis, expected):
    calibration = (w.decode_wiimote_block(WIIBREW_BLOCK) if kind == "wiimote"
                   else w.decode_nunchuk_calibration(NUNCHUK_CAL))
    raw = list(calibration.zero)
    raw[up_axis] = calibration.one_g[up_axis]  # 1 g on that raw axis, 0 on the others
    np.testing.assert_allclose(_decoded(kind, tuple(raw)), expected, atol=0.01)


def test_a_left_handed_axis_set_makes_the_rotation_fit_fail(routine, layout, skeleton):
    gravity = pose_gravity(skeleton, layout)[:, 0]  # left forearm: 4 poses
    mounting = np.asarray(layout.sensors[0].rotation)
    sensor = quat.rotate(quat.conjugate(mounting), gravity)
    rotation, residual = fit_mounting(gravity, sensor)
    assert residual < 1e-4  # degrees
    assert quat.angle_between(rotation, mounting) < 1e-6
    mirrored = sensor * np.array([1.0, -1.0, 1.0])  # device y flipped: a left-handed set
    _, residual = fit_mounting(gravity, mirrored)
    assert residual > 40.0  # no rotation fits a reflection: the residual shows it (~45 deg)


# ---- the recommended strapping ----------------------------------------------------------------

def test_the_default_layout_encodes_the_recommended_strapping(layout):
    def axes(name):
        spec = layout.sensors[layout.names.index(name)]
        return quat.rotate(np.asarray(spec.rotation), np.eye(3))  # device x, y, z in the bone

    x, _, z = axes("left_forearm")  # T-pose, palms down: bone x toward the hand, y up
    np.testing.assert_allclose(x, [1, 0, 0], atol=1e-9)  # IR end toward the hand
    np.testing.assert_allclose(z, [0, 1, 0], atol=1e-9)  # buttons out of the back of the forearm
    x, _, z = axes("right_upper_arm")
    np.testing.assert_allclose(x, [1, 0, 0], atol=1e-9)  # Nunchuk front toward the shoulder
    np.testing.assert_allclose(z, [0, 1, 0], atol=1e-9)  # stick out of the outer upper arm
    x, _, z = axes("left_shin")
    assert x[1] < -0.9 and z[0] > 0.9  # IR end toward the foot, buttons on the outer side
    x, _, z = axes("right_thigh")
    assert x[1] > 0.9 and z[0] < -0.9  # front toward the hip, stick on the outer side
    for spec in layout.sensors:
        matrix = quat.rotate(np.asarray(spec.rotation), np.eye(3)).T
        assert np.linalg.det(matrix) == pytest.approx(1.0)


def test_the_strapping_in_words_says_what_the_default_layout_encodes(layout):
    for spec in layout.sensors:
        device, where, how = strapping_words(spec.bone, spec.device)
        toward, _ = DEFAULT_STRAPPING[spec.bone]
        side = "left" if spec.bone.startswith("Left") else "right"
        assert device == ("Wii Remote" if spec.device == "wiimote" else "Nunchuk")
        assert side in where and ("back" in where) == (spec.bone.endswith("ForeArm"))
        child = {"ForeArm": "hand", "Arm": "elbow", "UpLeg": "knee", "Leg": "foot"}[
            spec.bone.removeprefix(side.title())]
        front, rear = ("IR end", "port end") if spec.device == "wiimote" else ("C/Z end",
                                                                              "cable end")
        assert how.endswith(f"{front if toward > 0 else rear} toward the {child}"), how
    assert strapping_words("Head", "wiimote") is None


# ---- the routine ------------------------------------------------------------------------------

def test_the_routine_take_is_about_20_s_and_moves_smoothly(routine):
    assert 15.0 <= routine.duration <= 22.0
    steps = np.degrees(quat.angle_between(routine.rotations[1:], routine.rotations[:-1]))
    assert steps.max() < 6.0  # at most 6 deg per 60 Hz frame: no instant jumps


def test_every_segment_points_two_clearly_different_ways(skeleton, layout):
    gravity = pose_gravity(skeleton, layout)
    for i, name in enumerate(layout.names):
        assert _spread_deg(gravity[:, i]) >= 45.0, name


def test_the_still_phases_are_the_routines_poses(readings):
    phases = merge_phases(find_still_phases(readings, FPS))
    expected = pose_times()
    assert len(phases) == len(expected)
    for phase, middle in zip(phases, expected):
        assert phase.start / FPS < middle < phase.stop / FPS
        assert phase.stop - phase.start > 2.0 * FPS


def test_the_guided_steps_name_each_pose_when_the_simulated_take_holds_it(skeleton, layout):
    steps = guided_steps()
    assert [s.kind for s in steps] == ["ready", "hold", "move", "hold", "move", "hold", "move",
                                       "hold", "done"]
    holds = [s for s in steps if s.kind == "hold"]
    assert [s.pose for s in holds] == calibration_poses()
    assert [s.number for s in holds] == [1, 2, 3, 4]
    assert all(a.stop_s == pytest.approx(b.start_s) for a, b in zip(steps, steps[1:]))
    guided = guided_routine()
    assert routine_duration(guided) == pytest.approx(routine_duration() + LEAD_IN_S)
    assert steps[-1].start_s == pytest.approx(routine_duration(guided))
    assert step_at(steps, 0.0).kind == "ready" and step_at(steps, 1e3) is steps[-1]
    frames = simulate_readings(routine_motion(skeleton, routine=guided), layout, seed=7)
    phases = merge_phases(find_still_phases(frames, FPS))
    assert len(phases) == len(holds)
    for phase, hold in zip(phases, holds):  # what the countdown asks is what the take does
        assert phase.start / FPS < hold.start_s + 0.5 and hold.stop_s - 0.5 < phase.stop / FPS


# ---- the solver ------------------------------------------------------------------------------

def test_the_solver_on_exact_and_noisy_directions():
    rng = np.random.default_rng(0)
    bone = rng.normal(size=(4, 3))
    bone /= np.linalg.norm(bone, axis=1, keepdims=True)
    mounting = quat.normalize(rng.normal(size=4))
    sensor = quat.rotate(quat.conjugate(mounting), bone)
    rotation, residual = fit_mounting(bone, sensor)
    assert residual < 1e-4 and math.degrees(quat.angle_between(rotation, mounting)) < 1e-4
    noisy = sensor + rng.normal(scale=math.radians(2.0), size=sensor.shape)
    noisy /= np.linalg.norm(noisy, axis=1, keepdims=True)
    rotation, residual = fit_mounting(bone, noisy)
    assert 0.5 < residual < 4.0
    assert math.degrees(quat.angle_between(rotation, mounting)) < 3.0


@pytest.mark.parametrize("angle", [90.0, 180.0])
def test_calibration_recovers_sensors_turned_about_their_limbs(routine, layout, skeleton, angle):
    turned = turned_about_limbs(layout, angle)
    result = calibrate(simulate_readings(routine, turned, seed=5, fps=FPS), FPS, layout,
                           skeleton)
    assert result.warnings == []
    for fit, spec in zip(result.fits, turned.sensors):
        assert fit.usable and fit.residual_deg < 1.0
        assert abs(abs(fit.turn_deg) - angle) < 2.0 and fit.tilt_deg < 2.0
        assert math.degrees(quat.angle_between(fit.rotation, spec.rotation)) < 2.0
    assert [line.split()[0] for line in result.lines()] == layout.names


def test_calibration_recovers_random_tilts(routine, layout, skeleton):
    tilted = layout.perturbed(11, offset_m=0.0, angle_deg=30.0)
    result = calibrate(simulate_readings(routine, tilted, seed=6, fps=FPS), FPS, layout,
                           skeleton)
    for fit, spec in zip(result.fits, tilted.sensors):
        assert math.degrees(quat.angle_between(fit.rotation, spec.rotation)) < 2.0


def test_apply_mounts_turns_readings_into_the_models_mounting(routine, layout):
    turned = turned_about_limbs(layout, 90.0)
    truth = Mounts(Mount(s.name, s.bone, s.rotation) for s in turned.sensors)
    user = specific_force(routine, turned).reshape(routine.n_frames, -1)
    model = specific_force(routine, layout).reshape(routine.n_frames, -1)
    corrected = apply_mounts(user, layout, truth)
    assert corrected.dtype == np.float32 and corrected.shape == user.shape
    np.testing.assert_allclose(corrected, model, atol=1e-5)
    np.testing.assert_allclose(apply_mounts(user[7], layout, truth), model[7], atol=1e-5)
    np.testing.assert_array_equal(apply_mounts(user, layout, None), user.astype(np.float32))
    partial = Mounts([truth.get("left_shin")])  # sensors without a mount keep the model's
    shin = _channels(layout, "left_shin")
    np.testing.assert_allclose(apply_mounts(user, layout, partial)[:, shin], model[:, shin],
                               atol=1e-5)
    np.testing.assert_array_equal(apply_mounts(user, layout, partial)[:, :3],
                                  user[:, :3].astype(np.float32))


# ---- unusable recordings and warnings --------------------------------------------------------

def test_a_missing_pose_is_named(readings, layout, skeleton):
    standing_only = readings[:int(13.0 * FPS)]  # stopped before sitting down
    with pytest.raises(CalibrationError, match=r"'sit, left leg forward, right knee up' "
                                               r"missing or too short"):
        calibrate(standing_only, FPS, layout, skeleton, source="cal.csv")


def test_a_pose_held_too_briefly_is_named(skeleton, layout):
    hurried = tuple(dataclasses.replace(pose, hold_s=0.6) if pose.name == "T-pose" else pose
                    for pose in ROUTINE)
    frames = simulate_readings(routine_motion(skeleton, routine=hurried), layout, seed=2)
    with pytest.raises(CalibrationError, match=r"cal.csv: 3 still poses of the routine's 4: "
                                               r"'T-pose' missing or too short"):
        calibrate(frames, FPS, layout, skeleton, source="cal.csv")


def test_a_user_who_never_holds_still(cmu_dir, layout, skeleton):
    motion, _ = read_take(cmu_dir / "02_05.bvh")  # 15 s of real motion, never still for 1 s
    frames = simulate_readings(motion, layout, seed=0)
    with pytest.raises(CalibrationError, match=r"cal.csv: no still phase .* never held still"):
        calibrate(frames, FPS, layout, skeleton, source="cal.csv")


def test_a_pause_between_poses_and_a_fidget_within_one_are_no_trouble(skeleton, layout):
    paused = tuple(dataclasses.replace(pose, hold_s=2.0) if pose.name == "crouch" else pose
                   for pose in ROUTINE)  # the user rests 2 s in the crouch on the way down
    frames = simulate_readings(routine_motion(skeleton, routine=paused), layout, seed=4)
    middle = int(pose_times()[1] * FPS)  # a quick twitch in the middle of the T-pose
    frames[middle:middle + 6] += np.random.default_rng(0).normal(scale=0.3, size=(6, 24))
    result = calibrate(frames, FPS, layout, skeleton)
    assert result.warnings == []
    assert [name for name, _, _ in result.phases] == [p.name for p in calibration_poses()]
    t_pose = result.phases[1]
    assert t_pose[1] < middle / FPS < t_pose[2]  # the two halves of the T-pose were merged
    assert all(fit.residual_deg < 1.0 for fit in result.fits)


def test_a_sensor_without_readings_is_named(readings, layout, skeleton):
    silent = readings.copy()
    silent[:, _channels(layout, "left_thigh")] = 0.0  # 0 g: a Nunchuk that never reported
    with pytest.raises(CalibrationError, match=r"cal.csv: left_thigh read nothing .*not "
                                               r"connected or not sending"):
        calibrate(silent, FPS, layout, skeleton, source="cal.csv")
    guided = routine_motion(skeleton, routine=guided_routine())  # standing 6 s first
    late = simulate_readings(guided, layout, seed=8)
    late[:90, _channels(layout, "right_shin")] = 0.0  # 1.5 s of zeros are no still pose
    result = calibrate(late, FPS, layout, skeleton)
    assert result.warnings == [] and all(fit.residual_deg < 1.0 for fit in result.fits)
    assert result.phases[0][1] > 1.5


def test_a_recording_too_short_for_the_routine(readings, layout, skeleton):
    with pytest.raises(CalibrationError, match=r"too short for the routine"):
        calibrate(readings[:120], FPS, layout, skeleton, source="cal.csv")


def test_swapped_forearm_remotes_are_detected_and_named(readings, layout, skeleton):
    swapped = _exchanged(readings, layout, [("left_forearm", "right_forearm")])
    result = calibrate(swapped, FPS, layout, skeleton)
    lines = [line for line in result.warnings if "swapped" in line]
    assert len(lines) == 1
    assert "left_forearm" in lines[0] and "right_forearm" in lines[0]
    assert "exchange the Wii Remotes" in lines[0]
    assert result.swapped == {"left_forearm": "right_forearm", "right_forearm": "left_forearm"}
    status = {fit.name: result.status(fit) for fit in result.fits}
    assert status["left_forearm"] == (False, "swapped with right_forearm")
    assert status["right_forearm"] == (False, "swapped with left_forearm")
    assert all(ok and text.startswith("ok, ") for name, (ok, text) in status.items()
               if "forearm" not in name)


def test_swapped_leg_sensors_are_detected_too(readings, layout, skeleton):
    swapped = _exchanged(readings, layout, [("left_shin", "right_shin"),
                                            ("left_thigh", "right_thigh")])
    warnings = calibrate(swapped, FPS, layout, skeleton).warnings
    assert any("swapped: left_shin and right_shin" in line for line in warnings)
    assert any("swapped: left_thigh and right_thigh" in line for line in warnings)


def test_remotes_on_the_wrong_limbs_are_named(readings, layout, skeleton):
    swapped = _exchanged(readings, layout, [("left_forearm", "left_shin")])
    warnings = calibrate(swapped, FPS, layout, skeleton).warnings
    assert len(warnings) == 1 and warnings[0].startswith("swapped: left_forearm and left_shin")


def test_a_correct_strapping_gives_no_warnings(readings, layout, skeleton):
    result = calibrate(readings, FPS, layout, skeleton)
    assert result.warnings == []
    assert all(abs(fit.magnitude_g - 1.0) < 0.03 for fit in result.fits)
    assert [name for name, _, _ in result.phases] == [p.name for p in calibration_poses()]


def test_an_accelerometer_off_1_g_is_flagged(readings, layout, skeleton):
    scaled = readings.copy()
    scaled[:, _channels(layout, "right_thigh")] *= 0.8
    result = calibrate(scaled, FPS, layout, skeleton)
    assert len(result.warnings) == 1
    assert result.warnings[0].startswith("right_thigh: reads 0.80 g when still, not about 1 g")
    assert result.status(result.fits[layout.names.index("right_thigh")]) == (False,
                                                                          "reads 0.80 g")
    bad = dataclasses.replace(result.fits[0], residual_deg=12.5)
    assert result.status(bad) == (False, "residual 12.5°")


# ---- mounts files -----------------------------------------------------------------------------

def test_mounts_file_round_trip_and_checks(tmp_path, layout):
    mounts = Mounts([Mount("left_forearm", "LeftForeArm", (0.0, 1.0, 0.0, 0.0), 0.5, "00:1f:32:aa"),
                     Mount("right_shin", "RightLeg", (-1.0, 0.0, 0.0, 0.0), 1.25)])
    assert mounts.get("right_shin").rotation == (1.0, 0.0, 0.0, 0.0)  # w >= 0
    path = tmp_path / "mounts.json"
    mounts.save(path)
    assert Mounts.load(path, layout) == mounts
    wrong_bone = Mounts([Mount("left_forearm", "LeftArm", (1.0, 0.0, 0.0, 0.0))])
    with pytest.raises(CalibrationError, match=r"'left_forearm' was calibrated on bone 'LeftArm'"):
        wrong_bone.check(layout, "m.json")
    with pytest.raises(CalibrationError, match=r"'elbow' is not in the model's layout"):
        Mounts([Mount("elbow", "LeftArm", (1.0, 0.0, 0.0, 0.0))]).check(layout)


@pytest.mark.parametrize("text, message", [
    ("{", r"m.json:1: not valid JSON"),
    ('{"format": "other", "version": 1}', r"not a sensor mounts file"),
    ('{"format": "mocap-sensor-mounts", "version": 9, "sensors": []}', r"unsupported version 9"),
    ('{"format": "mocap-sensor-mounts", "version": 1, "sensors": [{"sensor": "a", "bone": "B", '
     '"rotation": [1, 0, 0]}]}', r"'sensors\[0\]\.rotation' must be 4 finite numbers"),
    ('{"format": "mocap-sensor-mounts", "version": 1, "sensors": [{"sensor": "", "bone": "B", '
     '"rotation": [1, 0, 0, 0]}]}', r"'sensors\[0\]\.sensor' must be a non-empty string"),
    ('{"format": "mocap-sensor-mounts", "version": 1, "sensors": [{"sensor": "a", "bone": "B", '
     '"rotation": [1, 0, 0, 0], "residual_deg": -1}]}', r"'sensors\[0\]\.residual_deg'"),
])
def test_bad_mounts_files_name_the_field(text, message):
    with pytest.raises(CalibrationError, match=message):
        Mounts.from_json(text, "m.json")


def test_a_takes_mounts_are_kept_beside_it(tmp_path, layout):
    take = tmp_path / "Walk-20250101-120000.csv"
    assert mounts_path(take) == tmp_path / "Walk-20250101-120000.mounts.json"
    assert take_mounts(take, layout) == (None, None)  # none beside it: used as strapped
    mounts = Mounts([Mount("left_forearm", "LeftForeArm", (0.0, 1.0, 0.0, 0.0), 0.5)])
    assert save_take_mounts(take, mounts) == mounts_path(take)
    assert take_mounts(take, layout) == (mounts, mounts_path(take))
    chosen = tmp_path / "other.json"
    other = Mounts([Mount("right_shin", "RightLeg", (0.0, 0.0, 1.0, 0.0))])
    other.save(chosen)
    assert take_mounts(take, layout, chosen) == (other, chosen)  # the user's choice wins
    assert save_take_mounts(take, other) == mounts_path(take)  # a take replaced: its mounts too
    assert Mounts.load(mounts_path(take)) == other
    assert save_take_mounts(take, None) is None and not mounts_path(take).exists()
    Mounts([Mount("left_forearm", "LeftArm", (1.0, 0.0, 0.0, 0.0))]).save(mounts_path(take))
    with pytest.raises(CalibrationError, match=r"Walk-20250101-120000.mounts.json: sensor "
                                               r"'left_forearm' was calibrated on bone 'LeftArm'"):
        take_mounts(take, layout)
