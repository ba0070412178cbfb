"""The simulations by name on real CMU takes: the randomized training simulation (its draws stay in
their ranges, the same seed gives the same database) and the other simulation that only tests use
(it agrees with the project's own on gravity and differs where it says it does)."""

import json

import numpy as np
import pytest

from mocap_core import build_database, load_database, read_bvh, simulation_named
from mocap_core.cli import main
from mocap_core.errors import MocapError
from mocap_core.sensing import other as other_simulation
from mocap_core.sensing.layout import SensorLayout
from mocap_core.sensing.randomized import (RandomizedSimulation, Ranges, draw_variation,
                                          reads_plain, segment_vector)
from mocap_core.sensing.ideal import simulate_readings
from mocap_core.sensing.catalogue import simulation_from_metadata

TAKE = "09_03"  # run, 129 frames at 120 Hz
STILL_SECONDS = 3.0


@pytest.fixture(scope="module")
def motion(cmu_dir):
    return read_bvh(cmu_dir / f"{TAKE}.bvh").drop_frames(1)


@pytest.fixture(scope="module")
def still(motion):
    """The take's first pose held for :data:`STILL_SECONDS` (root and joints frozen)."""
    n = int(STILL_SECONDS * motion.fps)
    frozen = motion.slice(0, 1)
    return frozen._replace(np.repeat(frozen.root_positions, n, axis=0),
                           np.repeat(frozen.rotations, n, axis=0),
                           {j: np.repeat(t, n, axis=0) for j, t in frozen.translations.items()})


def _per_sensor(frames):
    return np.asarray(frames, dtype=np.float64).reshape(len(frames), -1, 3)


def _angles_deg(a, b):
    cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def test_other_simulation_agrees_on_a_still_poses_gravity(still):
    layout = SensorLayout.default()
    ideal = _per_sensor(simulate_readings(still, layout, seed=3)).mean(axis=0)
    other, details = simulation_named("other").readings(still, layout, 3)
    other = _per_sensor(other)[30:].mean(axis=0)  # after the RC filter's start
    assert details == {}
    # gravity in every sensor's frame: same direction within a few degrees (the other
    # simulation's offset and gain errors), about 1 g in both
    assert _angles_deg(ideal, other).max() < 4.0
    np.testing.assert_allclose(np.linalg.norm(ideal, axis=1), 1.0, atol=0.02)
    np.testing.assert_allclose(np.linalg.norm(other, axis=1), 1.0, atol=0.08)


def test_other_simulation_straps_a_quarter_from_an_end(motion):
    layout = SensorLayout.default()
    settings = other_simulation.OtherSettings()
    placed = other_simulation.strapped_elsewhere(motion.skeleton, layout, settings,
                                                 np.random.default_rng(0))
    ends = []
    for spec, joint in zip(placed.sensors, placed.resolve(motion.skeleton)):
        segment = segment_vector(motion.skeleton, joint)
        length = np.linalg.norm(segment)
        along = np.dot(spec.offset, segment) / length ** 2
        off_axis = np.linalg.norm(spec.offset - along * segment) / length
        assert min(along, 1.0 - along) == pytest.approx(0.25, abs=0.05 + 1e-9)
        assert off_axis == pytest.approx(settings.radius)
        ends.append(along < 0.5)
    assert any(ends) and not all(ends)  # both ends are drawn
    assert [s.rotation for s in placed.sensors] == [s.rotation for s in layout.sensors]


def test_other_simulation_differentiates_without_the_low_pass(motion):
    """The same trajectories: the other differentiation keeps the fast part of the motion that
    the project's 10 Hz low-pass takes out."""
    from mocap_core.sensing.physics import acceleration, sensor_trajectories

    positions, _ = sensor_trajectories(motion, SensorLayout.default())
    filtered = acceleration(positions, motion.fps)
    for name, differentiate in other_simulation.DIFFERENTIATIONS.items():
        raw = differentiate(positions, motion.fps)
        spectrum = np.abs(np.fft.rfft(raw - raw.mean(axis=0), axis=0)) ** 2
        reference = np.abs(np.fft.rfft(filtered - filtered.mean(axis=0), axis=0)) ** 2
        fast = np.fft.rfftfreq(len(raw), 1.0 / motion.fps) > 20.0
        assert spectrum[fast].sum() > 3.0 * reference[fast].sum(), name
    quadratic = 0.5 * 3.0 * (np.arange(50) / 100.0) ** 2  # a = 3 m/s^2
    np.testing.assert_allclose(other_simulation.second_differences(quadratic, 100.0), 3.0)
    np.testing.assert_allclose(other_simulation.spline_second_derivative(quadratic, 100.0)[10:-10],
                               3.0, rtol=0.02)


def test_other_simulation_is_deterministic_and_not_the_projects(motion):
    layout, other = SensorLayout.default(), simulation_named("other")
    a, _ = other.readings(motion, layout, 4)
    np.testing.assert_array_equal(a, other.readings(motion, layout, 4)[0])
    assert not np.array_equal(a, other.readings(motion, layout, 5)[0])
    ideal = simulate_readings(motion, layout, seed=4)
    assert a.shape == ideal.shape and a.dtype == np.float32
    assert np.abs(a - ideal).mean() > 0.02


def test_variation_draws_stay_in_their_ranges(motion):
    ranges = Ranges()
    skeleton, layout = motion.skeleton, SensorLayout.default()
    for seed in range(20):
        variation = draw_variation(ranges, skeleton, layout, seed)
        assert np.all((variation.segment_scales[1:] >= ranges.body_scale[0])
                      & (variation.segment_scales[1:] <= ranges.body_scale[1]))
        for spec, joint, placement, device in zip(variation.layout.sensors,
                                                  variation.layout.resolve(skeleton),
                                                  variation.placements, variation.devices):
            segment = segment_vector(skeleton, joint) * variation.segment_scales[
                skeleton.children(joint)[0]]
            position, radius, turn, tilt = placement
            assert ranges.position[0] <= position <= ranges.position[1]
            along = np.dot(spec.offset, segment) / np.dot(segment, segment)
            assert along == pytest.approx(position)
            length = np.linalg.norm(segment)
            assert ranges.radius[0] * length <= radius <= ranges.radius[1] * length
            assert abs(turn) <= ranges.turn_deg and 0.0 <= tilt <= ranges.tilt_deg
            assert np.all(np.abs(np.subtract(device.gain, 1.0)) <= ranges.gain)
            assert np.all(np.abs(device.bias_g) <= ranges.bias_g)
            assert ranges.bandwidth_hz[0] <= device.bandwidth_hz <= ranges.bandwidth_hz[1]
            assert ranges.rate_hz[0] <= device.rate_hz <= ranges.rate_hz[1]
            assert (ranges.drop_probability[0] <= device.drop_probability
                    <= ranges.drop_probability[1])
        assert (variation.lowpass_hz is None
                or ranges.lowpass_hz[0] <= variation.lowpass_hz <= ranges.lowpass_hz[1])
        assert variation.differentiation_fps in ranges.differentiation_fps


def test_randomized_readings_differ_within_the_calibration_bounds(still, motion):
    """A still pose: every drawn device reads gravity turned only by the drawn strap turn and
    tilt, scaled by its gain and moved by its bias; a moving take reads otherwise than the
    project's simulation."""
    layout, randomized = SensorLayout.default(), simulation_named("randomized")
    ranges = randomized.ranges
    ideal = _per_sensor(simulate_readings(still, layout, seed=2)).mean(axis=0)
    frames, details = randomized.readings(still, layout, 2)
    drawn = _per_sensor(frames)[20:].mean(axis=0)
    bound = ranges.turn_deg + ranges.tilt_deg + 3.0  # + gain/bias and noise
    assert _angles_deg(ideal, drawn).max() < bound
    assert _angles_deg(ideal, drawn).max() > 0.5  # it did turn the devices
    norm_bound = ranges.gain + np.sqrt(3) * ranges.bias_g + 0.02
    np.testing.assert_allclose(np.linalg.norm(drawn, axis=1), 1.0, atol=norm_bound)
    assert len(details["sensors"]) == len(layout.sensors)
    moving, _ = randomized.readings(motion, layout, 2)
    assert moving.shape == simulate_readings(motion, layout, seed=2).shape
    assert np.abs(moving - simulate_readings(motion, layout, seed=2)).mean() > 0.02
    assert np.all(np.abs(moving) <= layout.range_g())


def test_the_scaled_body_keeps_the_poses_and_scales_the_positions(motion):
    variation = draw_variation(Ranges(body_scale=(1.1, 1.1), segment_scale=0.0),
                               motion.skeleton, SensorLayout.default(), 0)
    body = variation.body(motion)
    np.testing.assert_allclose(body.rotations, motion.rotations, atol=1e-12)
    original, _ = motion.forward_kinematics()
    scaled, _ = body.forward_kinematics()
    np.testing.assert_allclose(scaled, original * 1.1, atol=1e-9)


def test_same_seed_same_randomized_database(cmu_dir, tmp_path):
    inputs = [cmu_dir / "09_03.bvh", cmu_dir / "08_01.bvh"]
    first = build_database(inputs, seed=3, progress=False, simulation="randomized")
    again = build_database(inputs, seed=3, progress=False, simulation="randomized")
    np.testing.assert_array_equal(first.c, again.c)
    assert first.metadata == again.metadata
    assert not np.array_equal(first.c, build_database(inputs, seed=4, progress=False,
                                                      simulation="randomized").c)
    ideal = build_database(inputs, seed=3, progress=False)  # the default
    np.testing.assert_array_equal(first.q, ideal.q)  # same poses, other readings
    assert not np.allclose(first.c, ideal.c, atol=0.05)
    simulator = first.metadata["simulation"]["simulator"]
    assert simulator == {"name": "randomized", "ranges": Ranges().to_dict()}
    assert all("variation" in take for take in first.metadata["takes"])
    assert not any("variation" in take for take in ideal.metadata["takes"])
    first.save(tmp_path / "db.npz")
    reloaded = load_database(tmp_path / "db.npz")
    assert simulation_from_metadata(reloaded.metadata["simulation"]["simulator"]).describe() \
        == simulator


def test_ranges_are_checked_naming_the_field():
    with pytest.raises(MocapError, match="r.json: randomization range 'position'"):
        Ranges.from_dict({"position": [0.5, 1.5]}, "r.json")
    with pytest.raises(MocapError, match="unknown randomization range 'size'"):
        Ranges.from_dict({"size": 1}, "r.json")
    assert Ranges.from_dict({"body_scale": [0.9, 1.1]}).body_scale == (0.9, 1.1)
    with pytest.raises(MocapError, match="does not describe a training simulation"):
        simulation_from_metadata({"name": "other"})
    with pytest.raises(MocapError, match="simulation 'other' does not train"):
        build_database([], simulation="other")


def _run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_build_db_and_simulate_choose_the_simulation(cmu_dir, tmp_path, capsys):
    take = cmu_dir / f"{TAKE}.bvh"
    status, _, _ = _run(["build-db", take, "-o", tmp_path / "r.npz", "--no-progress",
                         "--simulation", "randomized"], capsys)
    assert status == 0
    status, _, _ = _run(["build-db", take, "-o", tmp_path / "i.npz", "--no-progress"], capsys)
    assert status == 0
    randomized, ideal = load_database(tmp_path / "r.npz"), load_database(tmp_path / "i.npz")
    assert randomized.metadata["simulation"]["simulator"]["name"] == "randomized"
    assert ideal.metadata["simulation"]["simulator"] == {"name": "ideal"}
    with pytest.raises(SystemExit) as exit_info:  # "other" tests, it never trains
        _run(["build-db", take, "-o", tmp_path / "o.npz", "--simulation", "other"], capsys)
    assert exit_info.value.code == 2 and "invalid choice: 'other'" in capsys.readouterr().err
    for name in ("ideal", "other"):
        status, out, _ = _run(["simulate", take, "-o", tmp_path / f"{name}.csv",
                               "--simulation", name], capsys)
        assert status == 0 and "wrote" in out
    assert (tmp_path / "ideal.csv").read_text() != (tmp_path / "other.csv").read_text()


def test_evaluate_on_the_other_simulator(cmu_dir, tmp_path, capsys):
    from mocap_core import fit_package, save_model

    database = build_database([cmu_dir / "09_03.bvh"], progress=False)
    save_model(tmp_path / "knn.npz", fit_package("knn", database, "train"))
    figures = {}
    for flag, name in (("--simulation", "ideal"), ("--simulator", "other")):
        status, _, _ = _run(["evaluate", tmp_path / "knn.npz", "--test", cmu_dir / "09_02.bvh",
                             "--seeds", "1", flag, name, "--json", tmp_path / f"{name}.json"],
                            capsys)
        assert status == 0
        report = json.loads((tmp_path / f"{name}.json").read_text())
        assert report["frames"] == 65
        figures[name] = report["joint_angle_deg_body"]
    assert figures["other"] > 0.0 and figures["other"] != figures["ideal"]


def test_plain_takes_are_read_by_the_projects_simulation(motion):
    layout = SensorLayout.default()
    always = RandomizedSimulation(Ranges(plain=1.0))
    frames, details = always.readings(motion, layout, 6)
    np.testing.assert_array_equal(frames, simulate_readings(motion, layout, seed=6))
    assert details == {"plain": True}
    half = RandomizedSimulation(Ranges(plain=0.5))
    plain = [reads_plain(half.ranges, seed) for seed in range(200)]
    assert 70 < sum(plain) < 130
    seed = plain.index(False)  # a drawn take draws as it would without plain takes
    np.testing.assert_array_equal(half.readings(motion, layout, seed)[0],
                                  RandomizedSimulation().readings(motion, layout, seed)[0])
