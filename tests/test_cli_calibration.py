"""``calibration-take``, ``calibrate`` and ``--mounts`` end to end, and their error paths (exit 2,
one line)."""

import numpy as np
import pytest

from mocap_core import cli
from mocap_core.sensing.layout import turned_about_limbs
from mocap_core import build_database
from mocap_core import load_model
from mocap_core.mounts import Mounts, mounts_path
from mocap_core.sensorfile import read_sensor_csv, write_sensor_csv

TAKES = ("08_01.bvh", "02_02.bvh")


@pytest.fixture(scope="module")
def model(cmu_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli_calibration")
    database = folder / "db.npz"
    build_database([cmu_dir / name for name in TAKES], progress=False).save(database)
    path = folder / "model.npz"
    assert cli.main(["train", str(database), "-o", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def recorded(model):
    """The routine take on the model's skeleton, and its readings by sensors turned 90 deg."""
    folder = model.parent
    take = folder / "cal.bvh"
    assert cli.main(["calibration-take", "--model", str(model), "-o", str(take)]) == 0
    layout = folder / "turned.json"
    turned_about_limbs(load_model(model).layout, 90.0).save(layout)
    csv = folder / "cal.csv"
    assert cli.main(["simulate", str(take), "--layout", str(layout), "-o", str(csv)]) == 0
    return take, csv, layout


def _one_error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


def test_calibrate_prints_a_line_per_sensor_and_writes_the_mounts(model, recorded, capsys):
    _, csv, _ = recorded
    capsys.readouterr()
    out = model.parent / "mounts.json"
    assert cli.main(["calibrate", str(model), str(csv), "-o", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = load_model(model).layout.names
    assert [line.split()[0] for line in lines[:len(names)]] == names
    for line in lines[:len(names)]:
        turn = float(line.split("turned")[1].split()[0])
        assert abs(abs(turn) - 90.0) < 2.0 and "residual" in line
    assert not any(line.startswith("warning:") for line in lines)
    assert lines[-1].startswith("still poses: stand, arms down") and str(out) in lines[-1]
    assert Mounts.load(out, load_model(model).layout).names == names
    assert cli.main(["calibrate", str(model), str(csv), "-o", str(out)]) == 2  # no overwrite
    assert "already exists" in _one_error_line(capsys)


def test_mounts_on_synthesize_and_evaluate(model, recorded, cmu_dir, tmp_path, capsys):
    take, csv, layout = recorded
    mounts = tmp_path / "mounts.json"
    assert cli.main(["calibrate", str(model), str(csv), "-o", str(mounts)]) == 0
    turned = tmp_path / "walk.csv"
    assert cli.main(["simulate", str(cmu_dir / "08_02.bvh"), "--layout", str(layout),
                     "-o", str(turned)]) == 0
    plain = tmp_path / "plain.bvh"
    fixed = tmp_path / "fixed.bvh"
    assert cli.main(["synthesize", str(model), str(turned), "-o", str(plain)]) == 0
    assert cli.main(["synthesize", str(model), str(turned), "-o", str(fixed),
                     "--mounts", str(mounts)]) == 0
    assert plain.read_text() != fixed.read_text()
    Mounts.load(mounts).save(mounts_path(turned))  # kept beside the take, as a recording does
    beside = tmp_path / "beside.bvh"
    capsys.readouterr()
    assert cli.main(["synthesize", str(model), str(turned), "-o", str(beside)]) == 0
    assert f"mounts from {mounts_path(turned)}" in capsys.readouterr().out
    assert beside.read_text() == fixed.read_text()
    capsys.readouterr()
    assert cli.main(["evaluate", str(model), "--test", str(cmu_dir / "08_02.bvh"), "--seeds", "1",
                     "--mounts", str(mounts)]) == 0
    assert "body deg" in capsys.readouterr().out


def test_calibrate_a_user_who_never_holds_still(model, cmu_dir, tmp_path, capsys):
    restless = tmp_path / "restless.csv"
    assert cli.main(["simulate", str(cmu_dir / "02_05.bvh"), "-o", str(restless)]) == 0
    capsys.readouterr()
    assert cli.main(["calibrate", str(model), str(restless), "-o", str(tmp_path / "m.json")]) == 2
    assert "never held still" in _one_error_line(capsys)
    assert not (tmp_path / "m.json").exists()


def test_calibrate_a_recording_missing_the_last_pose(model, recorded, tmp_path, capsys):
    _, csv, _ = recorded
    recording = read_sensor_csv(csv)
    short = tmp_path / "short.csv"
    keep = recording.times < 13.0
    write_sensor_csv(short, recording.times[keep], recording.frames[keep],
                     recording.sensor_names)
    assert cli.main(["calibrate", str(model), str(short), "-o", str(tmp_path / "m.json")]) == 2
    line = _one_error_line(capsys)
    assert str(short) in line and "'sit, left leg forward, right knee up' missing" in line


@pytest.mark.parametrize("argv, message", [
    (["calibrate", "{model}", "{csv}", "-o", "{csv}", "--force"], "is an input of this command"),
    (["calibrate", "{model}", "{folder}/none.csv", "-o", "{folder}/m.json"], "none.csv"),
    (["calibrate", "{csv}", "{csv}", "-o", "{folder}/m.json"], "cal.csv"),
    (["calibration-take", "-o", "{model}", "--model", "{model}"], "is an input"),
    (["synthesize", "{model}", "{csv}", "-o", "{folder}/x.bvh", "--mounts", "{folder}/no.json"],
     "no.json: cannot read the sensor mounts"),
    (["synthesize", "{model}", "{csv}", "-o", "{folder}/x.bvh", "--mounts", "{csv}"],
     "cal.csv:1: not valid JSON"),
])
def test_error_paths_exit_2_with_one_line(model, recorded, argv, message, capsys):
    _, csv, _ = recorded
    values = {"model": model, "csv": csv, "folder": model.parent}
    capsys.readouterr()
    assert cli.main([part.format(**values) for part in argv]) == 2
    assert message in _one_error_line(capsys)


def test_mounts_of_another_setup_are_refused(model, recorded, tmp_path, capsys):
    _, csv, _ = recorded
    mounts = tmp_path / "other.json"
    mounts.write_text('{"format": "mocap-sensor-mounts", "version": 1, "sensors": ['
                      '{"sensor": "left_forearm", "bone": "LeftLeg", "rotation": [1, 0, 0, 0]}]}')
    capsys.readouterr()
    assert cli.main(["synthesize", str(model), str(csv), "-o", str(tmp_path / "x.bvh"),
                     "--mounts", str(mounts)]) == 2
    assert "was calibrated on bone 'LeftLeg'" in _one_error_line(capsys)


def test_the_calibration_take_reads_back_as_the_routine(recorded):
    from mocap_core.calibration.still_phases import find_still_phases, merge_phases

    _, csv, _ = recorded
    recording = read_sensor_csv(csv)
    assert 15.0 < recording.times[-1] < 22.0
    assert len(merge_phases(find_still_phases(recording.frames, 60.0))) == 4
    assert np.all(np.isfinite(recording.frames))
