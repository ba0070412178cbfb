"""The hostile tests' harness (``hostile.py``): a command run in process gives what the same
command gives in a fresh interpreter, and its limits hold for the command only."""

import os
import warnings

import pytest

from hostile import MEMORY_LIMIT_MIB, assert_refused, mocap


def _same_in_process_and_fresh(*argv, **options):
    inside, fresh = mocap(*argv, **options), mocap(*argv, fresh=True, **options)
    assert (inside.returncode, inside.stdout, inside.stderr) == \
        (fresh.returncode, fresh.stdout, fresh.stderr)
    return inside


def test_a_refusal_is_the_same_in_process_and_in_a_fresh_interpreter(tmp_path, small_files):
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"time,a_x,a_y\n")
    result = _same_in_process_and_fresh("synthesize", small_files["mean"], bad, "-o",
                                        tmp_path / "out.bvh")
    assert_refused(result, "bad.csv", "reading columns")


def test_an_argument_error_is_the_same_in_process_and_in_a_fresh_interpreter():
    result = _same_in_process_and_fresh("simulate", "--fps", "fast")
    assert result.returncode == 2 and "argument --fps" in result.stderr


def test_a_success_prints_the_same_in_process_and_in_a_fresh_interpreter(small_files):
    result = _same_in_process_and_fresh("info", small_files["database"])
    assert result.returncode == 0 and "frames:" in result.stdout


def test_an_unexpected_exception_is_a_traceback_and_status_1(monkeypatch, small_files):
    from mocap_core import cli

    def broken(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(cli, "guarded", lambda function, *args: broken(*args))
    result = mocap("info", small_files["database"])
    assert result.returncode == 1 and "Traceback" in result.stderr
    assert "ZeroDivisionError: a bug" in result.stderr


def test_a_warning_is_a_line_on_stderr_as_in_a_fresh_interpreter(monkeypatch, small_files):
    from mocap_core import cli

    def warns(function, *args):
        warnings.warn("beware", RuntimeWarning)
        return 0

    monkeypatch.setattr(cli, "guarded", warns)
    result = mocap("info", small_files["database"])
    assert result.returncode == 0 and "RuntimeWarning: beware" in result.stderr


def test_the_memory_limit_holds_for_the_command_and_is_lifted_after(monkeypatch, small_files):
    import numpy as np

    from mocap_core import cli

    def allocates(function, *args):
        np.ones(2 * MEMORY_LIMIT_MIB * 2 ** 20, dtype=np.uint8)  # touched: a real allocation
        return 0

    monkeypatch.setattr(cli, "guarded", allocates)
    result = mocap("info", small_files["database"], memory_mib=MEMORY_LIMIT_MIB)
    assert result.returncode == 1 and "MemoryError" in result.stderr
    monkeypatch.undo()
    assert np.ones(2 * MEMORY_LIMIT_MIB * 2 ** 20, dtype=np.uint8).sum() > 0  # lifted


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="needs root")
def test_as_root_file_permissions_hold_for_the_command_and_are_lifted_after(tmp_path,
                                                                           small_files):
    private = tmp_path / "private.bvh"
    private.write_bytes(small_files["bvh"].read_bytes())
    private.chmod(0o000)
    argv = ("simulate", private, "-o", tmp_path / "x.csv")
    assert_refused(_same_in_process_and_fresh(*argv, obey_permissions=True),
                   "private.bvh", "Permission denied")
    assert private.read_bytes() == small_files["bvh"].read_bytes()  # root again
    assert mocap(*argv).returncode == 0


def test_a_memory_refusal_is_the_same_in_process_and_in_a_fresh_interpreter(tmp_path,
                                                                           small_files):
    """A real address-space limit of a fresh interpreter and the in-process one agree."""
    result = _same_in_process_and_fresh("bench", small_files["mean"], "--frames",
                                        "1000000000000", memory_mib=MEMORY_LIMIT_MIB)
    assert_refused(result, "--frames")
