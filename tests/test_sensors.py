"""Sensor layout, device models and the simulation: analytic cases built by hand, real CMU data."""

import json
import math

import numpy as np
import pytest

from mocap_core import quat
from mocap_core.bvh import read_bvh
from mocap_core.errors import SensorFileError
from mocap_core.motion import Motion
from mocap_core.sensing.accelerometers import NUNCHUK, WIIMOTE
from mocap_core.sensing.layout import SensorLayout, SensorSpec
from mocap_core.sensing.ideal import simulate_readings, simulate_streams
from mocap_core.sensing.physics import specific_force
from mocap_core.skeleton import Skeleton

FPS = 120.0


def _arm_skeleton():
    """Root at 1 m height, an ``Arm`` joint at the root, a ``Hand`` 0.5 m along its x axis."""
    return Skeleton(["Root", "Arm", "Hand"], [-1, 0, 1], [[0, 1, 0], [0, 0, 0], [0.5, 0, 0]])


def _arm_motion(arm_rotations):
    """A Motion of the arm skeleton whose ``Arm`` takes ``arm_rotations (F, 4)``, root still."""
    n = len(arm_rotations)
    rotations = quat.identity((n, 3))
    rotations[:, 1] = arm_rotations
    return Motion(_arm_skeleton(), np.tile([0.0, 1.0, 0.0], (n, 1)), rotations, FPS)


def _spinning_arm(omega, seconds):
    """The arm turning about the vertical axis at ``omega`` rad/s for ``seconds``."""
    angle = omega * np.arange(int(seconds * FPS)) / FPS
    return _arm_motion(np.stack([np.cos(angle / 2), 0 * angle, np.sin(angle / 2), 0 * angle], 1))


def _one_sensor(radius=0.3, rotation=(1.0, 0.0, 0.0, 0.0), device="wiimote"):
    return SensorLayout([SensorSpec("s", "Arm", (radius, 0.0, 0.0), rotation, device)])


def test_a_still_sensor_reads_one_g_upward():
    still = _arm_motion(quat.identity(240))
    force = specific_force(still, _one_sensor())
    assert force.shape == (240, 1, 3) and force.dtype == np.float64
    np.testing.assert_allclose(force[:, 0], np.tile([0.0, 1.0, 0.0], (240, 1)), atol=1e-12)


def test_mounting_rotation_turns_the_reading_into_the_sensor_frame():
    still = _arm_motion(quat.identity(60))
    quarter_turn_z = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    force = specific_force(still, _one_sensor(rotation=quarter_turn_z))
    np.testing.assert_allclose(force[:, 0], np.tile([1.0, 0.0, 0.0], (60, 1)), atol=1e-12)
    tilt_x = (math.cos(math.pi / 12), math.sin(math.pi / 12), 0.0, 0.0)  # bone tilted 30 deg
    force = specific_force(_arm_motion(np.tile(tilt_x, (60, 1))), _one_sensor())
    expected = quat.rotate(quat.conjugate(tilt_x), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(force[:, 0], np.tile(expected, (60, 1)), atol=1e-12)
    assert np.linalg.norm(force, axis=2) == pytest.approx(1.0)


def test_constant_spin_gives_the_centripetal_reading():
    omega, radius = 2 * math.pi, 0.3
    force = specific_force(_spinning_arm(omega, 4.0), _one_sensor(radius))[60:-60, 0]
    centripetal = omega**2 * radius / 9.81  # toward the axis: -x of the turning bone
    np.testing.assert_allclose(force[:, 0], -centripetal, atol=2e-3)
    np.testing.assert_allclose(force[:, 1], 1.0, atol=1e-9)
    np.testing.assert_allclose(force[:, 2], 0.0, atol=2e-3)


def test_simulated_still_sensor_reads_about_one_g_with_noise():
    still = _arm_motion(quat.identity(600))
    layout = SensorLayout(
        [SensorSpec("a", "Arm", device="wiimote"), SensorSpec("b", "Hand", device="nunchuk")]
    )
    readings = simulate_readings(still, layout, seed=5)
    assert readings.dtype == np.float32
    assert readings.shape == (still.resample(60.0).n_frames, 6)
    np.testing.assert_allclose(readings.mean(axis=0), [0, 1, 0, 0, 1, 0], atol=0.005)
    assert 0.002 < readings.std(axis=0).max() < 0.03
    assert np.abs(np.linalg.norm(readings.reshape(-1, 2, 3), axis=2) - 1.0).max() < 0.08


def test_readings_clip_at_the_device_range():
    fast = _spinning_arm(3 * math.pi, 3.0)  # 22 g centripetal at 1 m
    wiimote = simulate_readings(fast, _one_sensor(1.0, device="wiimote"), seed=1)
    nunchuk = simulate_readings(fast, _one_sensor(1.0, device="nunchuk"), seed=1)
    assert wiimote[30:-30, 0].max() == pytest.approx(-3.0) and wiimote.min() == pytest.approx(-3.0)
    assert nunchuk[30:-30, 0].max() == pytest.approx(-2.0) and nunchuk.min() == pytest.approx(-2.0)
    clipped = WIIMOTE.digitize([[5.0, -5.0, 4.0]])
    assert clipped[0, 0] == pytest.approx(3.0) and np.all(np.abs(clipped) <= 3.0)


def test_quantization_steps_follow_the_bits():
    np.testing.assert_allclose(WIIMOTE.step_g(), [1 / 105, 2 / 105, 2 / 105])
    np.testing.assert_allclose(NUNCHUK.step_g(), [1 / 200] * 3)
    spin = _spinning_arm(math.pi, 4.0)
    for device, step in ((WIIMOTE, WIIMOTE.step_g()), (NUNCHUK, NUNCHUK.step_g())):
        (stream,) = simulate_streams(spin, _one_sensor(0.5, device=device.name), seed=2)
        units = stream.values / step
        np.testing.assert_allclose(units, np.round(units), atol=1e-3)
        assert len(np.unique(stream.values[:, 2])) > 5  # noise spans several steps


def test_simulation_is_deterministic_by_seed():
    spin = _spinning_arm(math.pi, 2.0)
    layout = _one_sensor()
    a = simulate_readings(spin, layout, seed=11)
    np.testing.assert_array_equal(a, simulate_readings(spin, layout, seed=11))
    assert not np.array_equal(a, simulate_readings(spin, layout, seed=12))


def test_streams_have_jitter_and_dropped_packets():
    spin = _spinning_arm(math.pi, 20.0)
    (stream,) = simulate_streams(spin, _one_sensor(), seed=3)
    assert stream.values.dtype == np.float32 and stream.times.dtype == np.float64
    steps = np.diff(stream.times)
    assert np.all(steps > 0)
    expected = spin.duration * WIIMOTE.rate_hz
    assert 0.95 * expected < len(stream.times) < 0.995 * expected  # ~2 % lost
    regular = steps[steps < 1.5 / WIIMOTE.rate_hz]
    assert 0.5 * WIIMOTE.jitter_s < regular.std() < 3 * WIIMOTE.jitter_s
    assert np.count_nonzero(steps > 1.5 / WIIMOTE.rate_hz) > 10  # gaps of lost packets


def test_perturbed_layout_moves_and_tilts_by_the_requested_amounts():
    layout = SensorLayout.default()
    moved = layout.perturbed(seed=4, offset_m=0.03, angle_deg=5.0)
    assert moved.names == layout.names
    for old, new in zip(layout.sensors, moved.sensors):
        assert np.linalg.norm(np.subtract(new.offset, old.offset)) == pytest.approx(0.03)
        angle = math.degrees(quat.angle_between(old.rotation, new.rotation))
        assert angle == pytest.approx(5.0)
        assert (new.bone, new.device) == (old.bone, old.device)
    assert moved == layout.perturbed(seed=4)
    assert moved != layout.perturbed(seed=5)


def test_default_layout_channels_devices_and_ranges():
    layout = SensorLayout.default()
    assert layout.names == [
        "left_forearm", "left_upper_arm", "right_forearm", "right_upper_arm",
        "left_shin", "left_thigh", "right_shin", "right_thigh",
    ]  # fmt: skip
    assert layout.channel_names[:4] == ["left_forearm_x", "left_forearm_y", "left_forearm_z",
                                        "left_upper_arm_x"]
    assert layout.n_channels == 24
    assert [d.name for d in layout.device_models()] == ["wiimote", "nunchuk"] * 4
    np.testing.assert_array_equal(layout.range_g(), np.repeat([3.0, 2.0] * 4, 3))
    assert all(spec.rotation != (1.0, 0.0, 0.0, 0.0) for spec in layout.sensors)  # strapped


def test_layout_json_round_trip(tmp_path):
    layout = SensorLayout.default().perturbed(seed=1)
    assert SensorLayout.from_json(layout.to_json()) == layout
    path = tmp_path / "layout.json"
    layout.save(path)
    assert SensorLayout.load(path) == layout


def _layout_document():
    return json.loads(SensorLayout.default().to_json())


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["sensors"][2].pop("offset"), r"field 'sensors\[2\]\.offset'"),
        (lambda d: d["sensors"][0].update(rotation=[1, 0, 0]), r"'sensors\[0\]\.rotation'"),
        (lambda d: d["sensors"][0].update(rotation=[0, 0, 0, 0]), r"zero quaternion"),
        (lambda d: d["sensors"][1].update(device="joycon"), r"'sensors\[1\]\.device'.*joycon"),
        (lambda d: d["sensors"][1].update(name=""), r"'sensors\[1\]\.name'"),
        (lambda d: d["sensors"][1].update(name="left_forearm"), r"field 'sensors'.*unique"),
        (lambda d: d["sensors"][3].update(offset=[0, "a", 0]), r"'sensors\[3\]\.offset'"),
        (lambda d: d.update(sensors={}), r"field 'sensors'"),
        (lambda d: d.update(format="mocap-model"), r"field 'format'"),
        (lambda d: d.update(version=99), r"field 'version'"),
    ],
)
def test_invalid_layout_fields_are_named(edit, message):
    document = _layout_document()
    edit(document)
    with pytest.raises(SensorFileError, match="layout.json: .*" + message):
        SensorLayout.from_json(json.dumps(document), source="layout.json")


def test_bad_layout_json_and_missing_file(tmp_path):
    with pytest.raises(SensorFileError, match=r"<string>:2: not valid JSON"):
        SensorLayout.from_json('{"sensors":\n [,]}')
    with pytest.raises(SensorFileError, match="nope.json: cannot read"):
        SensorLayout.load(tmp_path / "nope.json")


def _named_skeleton(names):
    return Skeleton(names, [-1] + [0] * (len(names) - 1), np.zeros((len(names), 3)))


@pytest.mark.parametrize(
    "bones",
    [
        [f"mixamorig:{b}" for b in ("LeftForeArm", "LeftArm", "RightForeArm", "RightArm",
                                    "LeftLeg", "LeftUpLeg", "RightLeg", "RightUpLeg")],
        ["forearm.L", "upper_arm.L", "forearm.R", "upper_arm.R",
         "shin.L", "thigh.L", "shin.R", "thigh.R"],
        ["lowerarm_l", "upperarm_l", "lowerarm_r", "upperarm_r",
         "calf_l", "thigh_l", "calf_r", "thigh_r"],
        ["LeftLowerArm", "LeftUpperArm", "RightLowerArm", "RightUpperArm",
         "LeftLowerLeg", "LeftUpperLeg", "RightLowerLeg", "RightUpperLeg"],
        ["LeftForeArm", "LeftArm", "RightForeArm", "RightArm",
         "LeftShin", "LeftThigh", "RightShin", "RightThigh"],
    ],
)  # fmt: skip
def test_bones_resolve_through_aliases(bones):
    skeleton = _named_skeleton(["Hips", "Spine", "LeftHand", "RightHand"] + bones[::-1])
    indices = SensorLayout.default().resolve(skeleton)
    assert [skeleton.names[i] for i in indices] == bones


def test_unresolvable_bone_names_the_sensor_and_bone():
    skeleton = _named_skeleton(["Hips", "LeftForeArm"])
    with pytest.raises(SensorFileError, match=r"sensor 'left_upper_arm': bone 'LeftArm'"):
        SensorLayout.default().resolve(skeleton)


def test_default_layout_on_a_skeleton_sits_halfway_along_each_bone(cmu_dir):
    skeleton = read_bvh(cmu_dir / "02_01.bvh").skeleton
    layout = SensorLayout.default(skeleton)
    for spec, joint in zip(layout.sensors, layout.resolve(skeleton)):
        child = skeleton.children(joint)[0]
        np.testing.assert_allclose(spec.offset, 0.5 * skeleton.offsets[child])
    generic = SensorLayout.default()
    for a, b in zip(layout.sensors, generic.sensors):
        assert np.linalg.norm(np.subtract(a.offset, b.offset)) < 0.03


def test_real_take_readings_are_plausible(cmu_dir):
    motion = read_bvh(cmu_dir / "02_01.bvh").drop_frames(1)
    layout = SensorLayout.default()
    readings = simulate_readings(motion, layout, seed=0)
    assert readings.shape == (motion.resample(60.0).n_frames, 24)
    assert np.all(np.isfinite(readings))
    assert np.all(np.abs(readings) <= layout.range_g())
    norms = np.linalg.norm(readings.reshape(len(readings), 8, 3), axis=2)
    assert 0.8 < np.median(norms) < 1.3  # walking: about 1 g, gravity dominates
    assert readings.std(axis=0).max() > 0.1  # and the limbs move
