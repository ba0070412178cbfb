"""Readings as other devices give them (issue 24): sensors moved along their bones, the database's
copies strapped across the limbs' length at two bandwidths, and the robustness table's variations
of the project's simulation, on a real CMU run."""

import numpy as np
import pytest

from mocap_core import VARIATIONS, read_bvh, simulate_readings, variation_named
from mocap_core.copies import COPY_BANDWIDTHS, COPY_STRAP_RANGE, copy_layout
from mocap_core.sensing.accelerometers import DEVICES
from mocap_core.sensing.ideal import simulate_streams
from mocap_core.sensing.layout import SensorLayout
from mocap_core.sensing.physics import acceleration, specific_force
from mocap_core.sensing.randomized import segment_vector
from mocap_core.sensing.straps import along_bones, strap_fractions
from mocap_core.sensing.variations import ReadingVariation

FPS = 60.0
SEED = 7


@pytest.fixture(scope="module")
def motion(cmu_dir):
    return read_bvh(cmu_dir / "09_03.bvh").drop_frames(1)  # run at 120 Hz, T-pose dropped


@pytest.fixture(scope="module")
def layout():
    return SensorLayout.default()


@pytest.fixture(scope="module")
def ideal(motion, layout):
    return simulate_readings(motion, layout, SEED, FPS)


def _off_axis(layout, skeleton):
    """``(S, 3)`` m: each offset's part across its bone."""
    out = []
    for spec, joint in zip(layout.sensors, layout.resolve(skeleton)):
        axis = segment_vector(skeleton, int(joint))
        axis = axis / np.linalg.norm(axis)
        offset = np.asarray(spec.offset)
        out.append(offset - np.dot(offset, axis) * axis)
    return np.array(out)


def test_a_sensor_moves_along_its_bone_keeping_what_lies_across_it(motion, layout):
    moved_layout = layout.perturbed(3)  # off the axis by up to 3 cm
    fractions = np.linspace(0.1, 0.9, len(layout.sensors))
    moved = along_bones(moved_layout, motion.skeleton, fractions)
    np.testing.assert_allclose(strap_fractions(moved, motion.skeleton), fractions, atol=1e-9)
    np.testing.assert_allclose(_off_axis(moved, motion.skeleton),
                               _off_axis(moved_layout, motion.skeleton), atol=1e-9)
    assert [s.rotation for s in moved.sensors] == [s.rotation for s in moved_layout.sensors]
    np.testing.assert_allclose(strap_fractions(SensorLayout.default(motion.skeleton),
                                               motion.skeleton), 0.5, atol=1e-9)
    kept = along_bones(layout, motion.skeleton, [None] * len(layout.sensors))
    assert kept.sensors == layout.sensors
    with pytest.raises(ValueError, match="fractions for 8 sensors"):
        along_bones(layout, motion.skeleton, [0.5])


def test_the_copies_are_strapped_across_the_limbs_length_reproducibly(motion, layout):
    draws = np.array([strap_fractions(copy_layout(layout, motion.skeleton, seed),
                                      motion.skeleton) for seed in range(50_000, 50_040)])
    low, high = COPY_STRAP_RANGE
    assert draws.min() >= low - 1e-9 and draws.max() <= high + 1e-9
    # spread over the range, near both ends, and drawn anew per sensor and seed
    assert draws.min() < low + 0.05 and draws.max() > high - 0.05
    assert abs(draws.mean() - (low + high) / 2) < 0.05
    assert len(np.unique(draws)) == draws.size
    again = strap_fractions(copy_layout(layout, motion.skeleton, 50_000), motion.skeleton)
    np.testing.assert_array_equal(again, draws[0])


def test_the_copies_alternate_the_simulations_bandwidth_and_a_wider_one(motion, layout):
    assert COPY_BANDWIDTHS[0]["lowpass_hz"] == 10.0 and COPY_BANDWIDTHS[1]["lowpass_hz"] is None
    readings = [simulate_readings(motion, layout, SEED, FPS, **bandwidth)
                for bandwidth in COPY_BANDWIDTHS]
    np.testing.assert_array_equal(readings[0], simulate_readings(motion, layout, SEED, FPS))
    jerk = [np.abs(np.diff(r.astype(np.float64), axis=0)).mean() for r in readings]
    assert jerk[1] > 2.0 * jerk[0]


def test_the_stencils_give_a_parabolas_second_derivative():
    t = np.arange(40) / 120.0
    x = (3.0 * t * t)[:, None]
    for stencil in ("central", "three_point"):
        second = acceleration(x, 120.0, lowpass_hz=None, stencil=stencil)
        np.testing.assert_allclose(second[2:-2], 6.0, rtol=1e-9)
    with pytest.raises(ValueError, match="stencil"):
        acceleration(x, 120.0, stencil="five")


def test_no_change_is_the_projects_simulation_bit_for_bit(motion, layout, ideal):
    same, details = ReadingVariation("same", "no change").readings(motion, layout, SEED, FPS)
    np.testing.assert_array_equal(same, ideal)
    assert details == {}


def test_each_variation_changes_what_it_says(motion, layout, ideal):
    def readings(name):
        return variation_named(name).readings(motion, layout, SEED, FPS)[0].astype(np.float64)

    def jerk(r):
        return np.abs(np.diff(r, axis=0)).mean()

    # bandwidth: no low-pass widens the band; coarser differences narrow it again
    assert jerk(readings("nolp120-3pt")) > jerk(readings("nolp120")) > \
        jerk(readings("nolp60")) > jerk(ideal)
    # straps: the readings move; the specific force is linear in the position along the bone
    assert np.abs(readings("strap85") - ideal).mean() > 0.02
    forces = [specific_force(motion, variation_named(name).placed(layout, motion.skeleton))
              for name in ("strap20", "strap50", "strap85")]
    np.testing.assert_allclose(forces[2] - forces[1], (forces[1] - forces[0]) * 35 / 30,
                               atol=1e-9)
    # noise: 0.05 g RMS per axis instead of none, less what the snapshot buffer's interpolation
    # between samples averages out (measured: 0.039 g)
    quiet = readings("noise0")
    assert 0.03 < np.std(readings("noise0.05") - quiet) < 0.05
    assert 0.01 < np.std(readings("noise0.02") - quiet) < 0.02
    # quantization, in the devices' raw streams (the snapshot buffer interpolates between
    # samples): the Nunchuk's 10-bit steps (1/200 g), 8 bits (4/200 g), or none
    nunchuk = 1
    assert layout.sensors[nunchuk].device == "nunchuk"
    step = DEVICES["nunchuk"].step_g()[0]
    for name, multiple in (("noise0", 1.0), ("8bit", 4.0), ("unquantized", None)):
        devices = variation_named(name).devices(layout)
        values = simulate_streams(motion, layout, SEED, devices=devices)[nunchuk].values
        steps = values.astype(np.float64) / (step * (multiple or 1.0))
        off_grid = np.abs(steps - np.round(steps)).mean()
        assert off_grid > 0.1 if multiple is None else off_grid < 1e-3


def test_the_table_rows_are_named_once_and_unknown_names_are_refused():
    names = [variation.name for variation in VARIATIONS]
    assert len(set(names)) == len(names)
    assert {"nolp120", "nolp60", "strap20", "strap50", "strap85", "noise0", "noise0.02",
            "noise0.05", "unquantized"} <= set(names)
    with pytest.raises(KeyError, match="unknown variation 'x'"):
        variation_named("x")
    with pytest.raises(ValueError, match="stencil"):
        ReadingVariation("bad", "bad", stencil="five")
