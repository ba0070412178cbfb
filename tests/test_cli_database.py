"""The database commands: ``build-db``, ``info`` and ``simulate``, through the command line's
entry point (``hostile.mocap``: as a fresh interpreter runs them) and in process."""

import numpy as np
import pytest

from hostile import mocap
from mocap_core.cli import build_parser, main
from mocap_core.data import default_takes
from mocap_core import load_database, read_take
from mocap_core.sensorfile import read_sensor_csv
from mocap_core import SensorLayout, simulate_readings


@pytest.fixture(scope="module")
def two_takes(cmu_dir, tmp_path_factory):
    """``build-db`` of two real takes: (database path, stdout, stderr)."""
    out = tmp_path_factory.mktemp("cli") / "two.npz"
    result = mocap("build-db", cmu_dir / "09_03.bvh", cmu_dir / "08_01.bvh", "-o", out,
                   "--seed", "4")
    assert result.returncode == 0, result.stderr
    return out, result.stdout, result.stderr


def run(argv, capsys):
    status = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_build_db_writes_the_database_and_prints_the_summary(two_takes):
    path, stdout, stderr = two_takes
    db = load_database(path)
    assert db.take_names == ["09_03", "08_01"] and db.seed == 4
    assert f"frames:   {db.n_frames} at 60 fps" in stdout
    assert "takes:    2" in stdout and "run" in stdout and "walk" in stdout
    assert stderr.strip().startswith("build-db: 2/2 in ")  # not a terminal: one final line


def test_info(two_takes, capsys):
    path, _, _ = two_takes
    db = load_database(path)
    status, out, err = run(["info", path, "--takes"], capsys)
    assert status == 0 and err == ""
    run_frames = db.take_slice(0).stop
    walk_frames = db.n_frames - run_frames
    for text in (f"frames:   {db.n_frames} at 60 fps ({db.n_frames / 60:.1f} s)",
                 "takes:    2", f"actions:  2 (run {run_frames}, walk {walk_frames})",
                 "joints:   21 of 31", "sensors:  8 (24 channels", "seed:     4",
                 f"09_03", "sensors simulated"):
        assert text in out
    assert out.count("\n  ") == 2  # one line per take


def test_build_db_options(tmp_path, cmu_dir, capsys):
    layout = SensorLayout(SensorLayout.default().sensors[:4])
    layout_path = tmp_path / "four.json"
    layout.save(layout_path)
    out = tmp_path / "opts.npz"
    status, stdout, err = run(["build-db", cmu_dir / "09_03.bvh", "-o", out, "--fps", "30",
                               "--layout", layout_path, "--joints", "Hips,LeftLeg,RightLeg",
                               "--no-progress"], capsys)
    assert status == 0 and err == ""
    db = load_database(out)
    assert db.fps == 30.0 and db.c.shape[1] == 12 and db.joint_names == ["Hips", "LeftLeg",
                                                                          "RightLeg"]
    assert "sensors:  4 (12 channels" in stdout


def test_build_db_refuses_to_overwrite_without_force(tmp_path, cmu_dir, capsys):
    out = tmp_path / "db.npz"
    out.write_bytes(b"precious")
    status, _, err = run(["build-db", cmu_dir / "09_03.bvh", "-o", out], capsys)
    assert status == 2 and "db.npz: already exists" in err and out.read_bytes() == b"precious"
    status, _, _ = run(["build-db", cmu_dir / "09_03.bvh", "-o", out, "--force",
                        "--no-progress"], capsys)
    assert status == 0 and load_database(out).n_takes == 1


def test_build_db_needs_inputs_or_default(tmp_path, capsys):
    status, out, err = run(["build-db", "-o", tmp_path / "x.npz"], capsys)
    assert status == 2 and err.strip() == "error: build-db: give INPUT files or folders, " \
                                          "or --default"
    args = build_parser().parse_args(["build-db", "--default", "-o", "x.npz"])
    assert args.default and args.inputs == [] and len(default_takes()) == 89


def test_simulate_writes_the_database_simulation(tmp_path, cmu_dir, capsys):
    take = cmu_dir / "09_03.bvh"
    out = tmp_path / "sensors.csv"
    status, stdout, err = run(["simulate", take, "-o", out, "--seed", "7"], capsys)
    assert status == 0 and "T-pose frame 0 dropped" in stdout
    recording = read_sensor_csv(out)
    layout = SensorLayout.default()
    assert recording.sensor_names == layout.names
    motion, dropped = read_take(take)
    expected = simulate_readings(motion, layout, seed=7, fps=60.0)
    assert dropped and recording.frames.shape == expected.shape == (64, 24)
    assert np.allclose(recording.frames, expected, atol=1e-4)
    assert np.allclose(recording.times, np.arange(64) / 60.0, atol=1e-6)
    status, _, err = run(["simulate", take, "-o", out], capsys)
    assert status == 2 and "already exists" in err


@pytest.mark.parametrize("command", ["build-db", "info", "simulate"])
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert "usage:" in capsys.readouterr().out


def test_malformed_bvh_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition\n")
    result = mocap("build-db", bad, "-o", tmp_path / "db.npz")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "broken.bvh" in lines[0]
    assert "Traceback" not in result.stderr and result.stdout == ""
    assert not (tmp_path / "db.npz").exists()


def test_info_on_a_damaged_file_is_one_line(tmp_path):
    path = tmp_path / "notes.npz"
    path.write_text("not a database")
    result = mocap("info", path)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "notes.npz" in result.stderr
    assert "Traceback" not in result.stderr
