"""Shared fixtures (real CMU takes as plain BVH files, databases of embedded takes built once per
session, the hostile tests' small files), the ``bpy`` marker of the add-on's tests, and the
guard against bpy 4.5's hang at exit."""

import lzma
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

from mocap_core import build_database, data

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The takes the tests read as plain ``.bvh`` files: the first 42 rows of the embedded index
#: (the takes of the first release; every action but playground and everyday).
CMU_TEST_TAKES = data.cmu_index()[:42]


@pytest.fixture(scope="session")
def repo_root():
    """The repository's top folder."""
    return REPO_ROOT


@pytest.fixture(scope="session")
def cmu_dir(tmp_path_factory):
    """A folder of 42 real CMU BVH takes (:data:`CMU_TEST_TAKES`), decompressed from the
    package's embedded data, so the suite needs nothing beside the checkout."""
    folder = tmp_path_factory.mktemp("cmu")
    for info in CMU_TEST_TAKES:
        (folder / f"{info.clip_id}.bvh").write_bytes(lzma.decompress(info.path.read_bytes()))
    return folder


@pytest.fixture(scope="session")
def small_files(tmp_path_factory):
    """Small real inputs of the hostile-input tests (see ``hostile.make_small_files``)."""
    from hostile import make_small_files

    return make_small_files(tmp_path_factory.mktemp("hostile-inputs"))


@pytest.fixture(scope="session")
def take_database():
    """``take_database(*clips, **options)`` -> the database of the embedded CMU takes ``clips``
    (``"09_03"``, ...), built once per session for each set of ``build_database`` keyword
    options (``fps``, ``joint_names``, ``seed``, ...). Its arrays are read-only: the tests
    share it."""
    built = {}

    def database(*clips, **options):
        key = (clips, tuple(sorted((name, repr(value)) for name, value in options.items())))
        if key not in built:
            built[key] = _read_only(build_database(embedded_takes(*clips), progress=False,
                                                   **options))
        return built[key]

    return database


@pytest.fixture(scope="session")
def take_database_file(take_database, tmp_path_factory):
    """``take_database_file(*clips, **options)`` -> the path of :func:`take_database`'s
    database saved once per session (a file the tests only read)."""
    saved = {}

    def path(*clips, **options):
        key = (clips, tuple(sorted((name, repr(value)) for name, value in options.items())))
        if key not in saved:
            saved[key] = tmp_path_factory.mktemp("take-database") / f"{'_'.join(clips)}.npz"
            take_database(*clips, **options).save(saved[key])
        return saved[key]

    return path


def embedded_takes(*clips):
    """The paths of the embedded CMU takes ``clips`` (``.bvh.xz``), in that order."""
    by_clip = {info.clip_id: info.path for info in data.cmu_index()}
    return [by_clip[clip] for clip in clips]


def _read_only(database):
    """``database`` with every array attribute made read-only (shared by several tests)."""
    for value in vars(database).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return database


@pytest.hookimpl(tryfirst=True)
def pytest_configure(config):
    """Ctrl+C as a terminal gives it: a test run started in the background by a shell inherits
    SIGINT ignored, which this process and every child it starts would keep (an ignored signal
    survives exec; a handler does not), and the Ctrl+C tests would see nothing arrive."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def pytest_collection_modifyitems(config, items):
    """Mark every test of a ``tests/test_addon_*.py`` module ``bpy`` (they test the add-on in
    the bpy module), before ``-m`` selects."""
    for item in items:
        if item.path.name.startswith("test_addon_"):
            item.add_marker(pytest.mark.bpy)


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
    """Name the Blender module and the numpy the suite runs on."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        blender = f"bpy {version('bpy')}"
    except PackageNotFoundError:
        blender = "bpy not installed: the add-on tests are skipped"
    return f"{blender}, numpy {np.__version__}"
