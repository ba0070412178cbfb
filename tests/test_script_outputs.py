"""The product scripts that write results refuse, before any work, to write over one of their
inputs (or, without --force, over an existing file): one line on stderr, exit status 2."""

import subprocess
import sys

import pytest

from conftest import REPO_ROOT


def run_script(name, *arguments):
    return subprocess.run([sys.executable, str(REPO_ROOT / "scripts" / name), *map(str, arguments)],
                          capture_output=True, text=True, timeout=120)


def assert_refused(result, message):
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("error: ") and message in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


@pytest.mark.parametrize("script, option, name", [
    ("tune_methods.py", "--cache", "train-db.npz"),  # a cached training database
    ("bench_training.py", "--work", "bench_training_db.npz"),  # the benchmark database
    ("calibration_study.py", "--model", "model.npz"),
    ("robustness_study.py", "--model", "model.npz"),
])
def test_a_result_never_replaces_an_input(tmp_path, script, option, name):
    source = tmp_path / name
    source.write_bytes(b"an input")
    given = tmp_path if option in ("--cache", "--work") else source  # folders holding it
    assert_refused(run_script(script, option, given, "--json", source, "--force"),
                   "is an input of this command")
    assert source.read_bytes() == b"an input"


def test_an_existing_table_needs_force(tmp_path):
    table = tmp_path / "table.json"
    table.write_text("[]")
    assert_refused(run_script("tune_methods.py", "--json", table), "--force")
    assert table.read_text() == "[]"


def test_evaluate_methods_refuses_an_output_folder_that_is_a_file(tmp_path):
    blocker = tmp_path / "evaluation"
    blocker.write_text("not a folder")
    assert_refused(run_script("evaluate_methods.py", "--out", blocker, "--methods", "mean"),
                   str(blocker))
    assert blocker.read_text() == "not a folder"
