"""The main job (``demo``) end to end: on the embedded data (slow: it trains the default method on
every training take), and the same pipeline on a few training takes."""

import numpy as np
import pytest

from hostile import mocap
from mocap_core.bvh import read_bvh
from mocap_core.cli import main
from mocap_core import DEFAULT_METHOD, load_model
from mocap_core.evaluation import takes
from mocap_core.sensorfile import read_sensor_csv

#: The training takes of the small demo: walks, a run and a jump of the training split.
SMALL_TRAINING = ["02_01", "07_01", "09_01", "02_04"]


@pytest.fixture
def small_split(monkeypatch):
    """The embedded split with only :data:`SMALL_TRAINING` as its training takes."""
    split = takes.load_split()
    assert set(SMALL_TRAINING) <= set(split["train"])
    small = {**split, "train": SMALL_TRAINING, "validation": []}
    monkeypatch.setattr(takes, "load_split", lambda: small)


@pytest.mark.slow
def test_demo_trains_synthesizes_a_held_out_take_and_reports(tmp_path, capsys):
    check_demo(tmp_path, capsys)


def test_demo_on_a_few_training_takes_trains_synthesizes_and_reports(small_split, tmp_path,
                                                                     capsys):
    package = check_demo(tmp_path, capsys)
    assert package.metadata["takes"] == SMALL_TRAINING


def check_demo(tmp_path, capsys):
    """Run ``demo`` on the held-out take 09_03 and check what it wrote and printed -> the
    model package."""
    assert main(["demo", "--out", str(tmp_path), "--take", "09_03"]) == 0
    printed = capsys.readouterr().out
    package = load_model(tmp_path / "demo_model.npz")
    assert package.method == DEFAULT_METHOD
    assert "09_03" not in package.metadata["takes"]
    recording = read_sensor_csv(tmp_path / "demo_sensors.csv", layout=package.layout)
    synthesized = read_bvh(tmp_path / "demo_synthesized.bvh")
    assert synthesized.n_frames == recording.n_frames > 0
    assert np.allclose(np.diff(recording.times), 1 / package.fps, atol=1e-6)
    rows = {}
    for line in printed.splitlines():  # the first table: method, NRMS, angle, body angle, ...
        if line.strip():
            rows.setdefault(line.split()[0], line.split())
    method_body, mean_body = float(rows[DEFAULT_METHOD][3]), float(rows["mean"][4])
    assert method_body < mean_body
    return package


def test_demo_refuses_a_training_take_in_one_line(tmp_path):
    result = mocap("demo", "--out", tmp_path, "--take", "02_05")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "02_05 is not a held-out test take" in result.stderr
