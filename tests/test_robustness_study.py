"""scripts/robustness_study.py: a model's robustness table, each row its body error on the held-out
takes read another way against the ideal reading's (real validation takes, a small real model)."""

import json
import subprocess
import sys

import pytest

from conftest import REPO_ROOT
from mocap_core import build_database, evaluate_packages, fit_package, load_test_takes, \
    save_model, split_take_paths, variation_named

SCRIPT = REPO_ROOT / "scripts" / "robustness_study.py"


def run_study(*arguments):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, arguments)],
                          capture_output=True, text=True, timeout=600)


def test_an_unknown_row_or_a_missing_model_is_one_line(tmp_path):
    for arguments, message in (((tmp_path / "none.npz",), "none.npz"),
                               ((tmp_path / "none.npz", "--rows", "sideways"),
                                "unknown row 'sideways'")):
        result = run_study("--model", *arguments)
        assert result.returncode == 2, result.stderr
        assert result.stderr.startswith("error: ") and message in result.stderr
        assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_table_is_each_rows_error_against_the_ideal_reading(cmu_dir, tmp_path):
    database = build_database([cmu_dir / "09_03.bvh", cmu_dir / "02_01.bvh"], progress=False)
    package = fit_package("match", database)
    save_model(tmp_path / "match.npz", package)
    result = run_study("--model", tmp_path / "match.npz", "--rows", "strap85", "--seeds", "1",
                       "--json", tmp_path / "table.json")
    assert result.returncode in (0, 1), result.stderr
    assert "| straps at 85 % of the bone |" in result.stdout
    table = json.loads((tmp_path / "table.json").read_text())
    assert list(table["rows"]) == ["ideal", "strap85"] and table["seeds"] == [2001]
    assert table["rows"]["ideal"]["ratio"] == [1.0]
    # the figures are evaluate's, causal, on the validation takes
    takes = load_test_takes(split_take_paths(("validation",)))
    expected = [evaluate_packages([package], takes, [2001], simulation=simulation, causal=True)
                .reports[0]["joint_angle_deg_body"]
                for simulation in (None, variation_named("strap85"))]
    assert table["rows"]["ideal"]["body_deg"][0] == pytest.approx(expected[0], abs=1e-9)
    assert table["rows"]["strap85"]["ratio"][0] == pytest.approx(expected[1] / expected[0],
                                                                 abs=1e-9)
