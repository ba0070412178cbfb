"""Shared fixtures: where the real data lives, and the guard against bpy 4.5's hang at exit."""

import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_CMU = REPO_ROOT.parent / "shared" / "data" / "cmu"


@pytest.fixture(scope="session")
def repo_root():
    """The repository's top folder."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def shared_cmu_dir():
    """The shared folder of 42 real CMU BVH takes (beside the checkout, as in CI)."""
    if not SHARED_CMU.is_dir():
        pytest.skip(f"shared CMU data not found at {SHARED_CMU}")
    return SHARED_CMU


_EXIT_STATUS = {}


def pytest_sessionfinish(session, exitstatus):
    """Remember pytest's exit status for :func:`pytest_unconfigure`."""
    _EXIT_STATUS["status"] = int(exitstatus)


def pytest_unconfigure(config):
    """bpy 4.5.15 blocks at interpreter exit if anything is still registered: leave at once.

    Tests unregister everything they register; this is the last guard, run after pytest printed
    its summary, keeping pytest's exit status (1 for failures, 5 for no tests).
    """
    if "bpy" in sys.modules and "status" in _EXIT_STATUS:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_EXIT_STATUS["status"])


def pytest_report_header(config):
    """Name the Blender module the suite runs on (CI runs it on bpy 5.0.1 and 4.5.15)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"bpy {version('bpy')}"
    except PackageNotFoundError:
        return "bpy not installed: the add-on tests will fail"
