"""Output paths: every output option refuses an existing file without ``--force``, no command
writes over one of its own inputs (even with ``--force``), and a write that fails (missing or
read-only folder, full disk, Ctrl+C) is one line and leaves the old file as it was."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fake_wiimote import SimulatedRemote
from hostile import TEST_TAKE, assert_refused, assert_succeeded, kept, mocap, refused
from mocap_core.bvh import read_bvh
from mocap_core.fileio import replacing, write_text
from mocap_core.sensorfile import write_sensor_csv
from mocap_core import SensorLayout
from test_capture import capture_session

OLD = b"the user's precious old file\n"


@pytest.fixture()
def capture(tmp_path):
    path = tmp_path / "session.txt"
    capture_session(path, SimulatedRemote(nunchuk_raw=(0x2CC, 0x200, 0x200)))
    return path


def _commands(files, capture, out):
    """``{name: argv}`` writing ``out`` through each output option."""
    return {
        "build-db -o": ["build-db", files["bvh"], "-o", out, "--no-progress"],
        "simulate -o": ["simulate", files["bvh"], "-o", out],
        "train -o": ["train", files["database"], "-o", out, "--method", "mean"],
        "synthesize -o": ["synthesize", files["mean"], files["csv"], "-o", out],
        "evaluate --json": ["evaluate", files["mean"], "--test", TEST_TAKE, "--seeds", "1",
                            "--json", out],
        "evaluate --plot": ["evaluate", files["mean"], "--test", TEST_TAKE, "--seeds", "1",
                            "--plot", out],
        "compare --json": ["compare", files["knn"], files["mean"], "--test", TEST_TAKE,
                           "--seeds", "1", "--json", out],
        "bench --json": ["bench", files["mean"], "--frames", "10", "--json", out],
        "devices record -o": ["devices", "record", "--replay", files["csv"], "-o", out,
                              "--seconds", "0.2"],
        "devices decode -o": ["devices", "decode", capture, "-o", out],
    }


SUFFIX = {"build-db -o": ".npz", "train -o": ".npz", "synthesize -o": ".bvh",
          "evaluate --plot": ".png"}


OUTPUT_OPTIONS = ["build-db -o", "simulate -o", "train -o", "synthesize -o", "evaluate --json",
                  "evaluate --plot", "compare --json", "bench --json", "devices record -o",
                  "devices decode -o"]


@pytest.mark.parametrize("name", OUTPUT_OPTIONS)
def test_every_output_option_refuses_an_existing_file_without_force(tmp_path, small_files,
                                                                    capture, name):
    out = tmp_path / ("out" + SUFFIX.get(name, ".json" if "json" in name else ".csv"))
    out.write_bytes(OLD)
    argv = _commands(small_files, capture, out)[name]
    with kept(out):
        refused(*argv, fragments=(str(out), "already exists", "--force"))
    assert_succeeded(mocap(*argv, "--force"))
    assert out.read_bytes() != OLD and out.stat().st_size > 0
    assert not list(tmp_path.glob("*.part"))


def test_demo_refuses_its_old_files_and_a_file_for_a_folder(tmp_path):
    (tmp_path / "demo_model.npz").write_bytes(OLD)
    with kept(tmp_path / "demo_model.npz"):
        refused("demo", "--out", tmp_path, fragments=("demo_model.npz", "already exists"))
    not_a_folder = tmp_path / "file"
    not_a_folder.write_bytes(OLD)
    with kept(not_a_folder):
        refused("demo", "--out", not_a_folder, fragments=("file: not a folder",))


def test_no_command_writes_over_its_own_inputs_even_with_force(tmp_path, small_files):
    files = small_files
    cases = [
        ["evaluate", files["mean"], "--test", files["bvh"], "--json", files["bvh"]],
        ["evaluate", files["mean"], "--test", TEST_TAKE, "--plot", files["mean"]],
        ["compare", files["knn"], "--database", files["database"], "--test", TEST_TAKE,
         "--json", files["database"]],
        ["bench", files["mean"], "--json", files["mean"]],
        ["synthesize", files["mean"], files["csv"], "-o", files["csv"]],
        ["synthesize", files["mean"], files["csv"], "-o", files["mean"]],
        ["simulate", files["bvh"], "-o", files["bvh"]],
        ["simulate", files["bvh"], "-o", files["layout"], "--layout", files["layout"]],
        ["train", files["database"], "-o", files["database"], "--method", "mean"],
        ["build-db", files["bvh"], "-o", files["bvh"], "--no-progress"],
        ["devices", "record", "--replay", files["csv"], "-o", files["csv"]],
    ]
    link = tmp_path / "link.json"
    link.symlink_to(files["bvh"])
    cases.append(["evaluate", files["mean"], "--test", files["bvh"], "--json", link])
    dotted = files["bvh"].parent / ".." / files["bvh"].parent.name / files["bvh"].name
    cases.append(["simulate", files["bvh"], "-o", dotted])
    with kept(*(files[k] for k in ("bvh", "csv", "mean", "database", "layout"))):
        for argv in cases:
            refused(*argv, "--force", fragments=("is an input of this command",))


def test_two_outputs_naming_one_file(tmp_path, small_files):
    out = tmp_path / "both.png"
    refused("evaluate", small_files["mean"], "--test", TEST_TAKE, "--json", out, "--plot", out,
            fragments=("named for two outputs",))
    assert not out.exists()


def test_missing_output_folders_and_folders_as_outputs(tmp_path, small_files):
    missing = tmp_path / "no" / "such" / "out.bvh"
    for argv in (["synthesize", small_files["mean"], small_files["csv"], "-o", missing],
                 ["devices", "record", "--replay", small_files["csv"], "-o", missing],
                 ["evaluate", small_files["mean"], "--test", TEST_TAKE, "--json", missing]):
        refused(*argv, fragments=("out.bvh", "does not exist"))
        refused(*argv[:-1], tmp_path, "--force", fragments=(str(tmp_path), "is a folder"))
    capture_dir = tmp_path / "captures"
    capture_dir.write_bytes(OLD)
    refused("devices", "record", "--capture-dir", capture_dir, "-o", tmp_path / "x.csv",
            "--wait", "0", fragments=("captures: not a folder",))


def test_a_read_only_output_folder(tmp_path, small_files):
    folder = tmp_path / "read-only"
    folder.mkdir()
    old = folder / "old.bvh"
    old.write_bytes(OLD)
    folder.chmod(0o555)
    cases = [
        (folder / "new.bvh", ["synthesize", small_files["mean"], small_files["csv"], "-o"]),
        (old, ["synthesize", small_files["mean"], small_files["csv"], "--force", "-o"]),
        (folder / "m.npz", ["train", small_files["database"], "--method", "mean", "-o"]),
        (folder / "e.png", ["evaluate", small_files["mean"], "--test", TEST_TAKE, "--plot"]),
        (folder / "r.csv", ["devices", "record", "--replay", small_files["csv"], "-o"]),
    ]
    with kept(old):
        for out, argv in cases:
            refused(*argv, out, fragments=(f"{out.name}: cannot write: folder",
                                           "is not writable"), obey_permissions=True)
    folder.chmod(0o755)
    assert sorted(p.name for p in folder.iterdir()) == ["old.bvh"]


def test_a_full_disk_keeps_the_old_file(tmp_path, small_files):
    """RLIMIT_FSIZE makes every write past 4 KiB fail (EFBIG), as a full disk does (ENOSPC).

    The evaluation's progress summary comes before the error: the work was done, the plot's
    write failed."""
    cases = {
        "out.bvh": ["synthesize", small_files["knn"], small_files["csv"]],
        "out.bvh.gz": ["synthesize", small_files["knn"], small_files["csv"]],
        "db.npz": ["build-db", small_files["bvh"], "--no-progress"],
        "sensors.csv": ["simulate", small_files["bvh"]],
        "report.png": ["evaluate", small_files["mean"], "--test", TEST_TAKE, "--seeds", "1",
                       "--plot"],
    }
    for name, argv in cases.items():
        out = tmp_path / name
        out.write_bytes(OLD)
        with kept(out):
            result = mocap(*argv, *(["-o"] if argv[0] != "evaluate" else []), out, "--force",
                           file_size=4096)
            assert_refused(result, f"{name}: cannot write: File too large",
                           after_progress=argv[0] == "evaluate")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(cases)


def test_ctrl_c_while_the_output_is_written_keeps_the_old_file(tmp_path, small_files):
    """A real SIGINT, sent while the temporary file of a long .bvh.gz write exists: the child is
    stopped (SIGSTOP) as soon as the file is seen, sent SIGINT if the file is still there, and
    continued. On a busy machine the whole write can pass between two looks (the output then is
    the whole new take, as it should be): the take is made twice as long and the case runs
    again, at most four times."""
    n_frames, outcome = 30_000, None
    while outcome is None and n_frames <= 240_000:
        outcome = _interrupt_the_write(tmp_path, small_files, n_frames)
        n_frames *= 2
    assert outcome is not None, "every write ended before the signal landed"
    returncode, err = outcome
    assert returncode == 130 and err.strip() == "interrupted", err


def _interrupt_the_write(tmp_path, small_files, n_frames):
    """``synthesize`` of ``n_frames`` frames to ``out.bvh.gz`` over an old file, sent SIGINT
    once its partial file appears -> ``(exit status, stderr)`` with the old file kept and no
    partial file left, or None when the write ended before it was caught (the new take
    complete)."""
    layout = SensorLayout.default()
    sensors = tmp_path / "long.csv"
    frames = np.tile(np.linspace(-1, 1, 24, dtype=np.float32), (n_frames, 1))
    write_sensor_csv(sensors, np.arange(len(frames)) / 60.0, frames, layout.names,
                     overwrite=True)
    out = tmp_path / "out.bvh.gz"
    out.write_bytes(OLD)
    process = subprocess.Popen(
        [sys.executable, "-m", "mocap_core", "synthesize", small_files["mean"], sensors,
         "-o", out, "--force"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600  # a hung child's guard (a busy machine is slow)
    while not list(tmp_path.glob("out.bvh.gz.*.part")) and process.poll() is None:
        assert time.monotonic() < deadline, "no partial file"
        time.sleep(0.002)
    if process.poll() is None:
        process.send_signal(signal.SIGSTOP)  # the write cannot end while we look
        if list(tmp_path.glob("out.bvh.gz.*.part")):
            process.send_signal(signal.SIGINT)
        process.send_signal(signal.SIGCONT)
    _, err = process.communicate(timeout=600)
    assert not list(tmp_path.glob("out.bvh.gz.*.part")), "partial file left"
    if out.read_bytes() != OLD:
        assert read_bvh(out).n_frames == n_frames, "the output is neither old nor whole"
        return None
    return process.returncode, err


def test_an_interrupted_or_failed_write_leaves_nothing_behind(tmp_path):
    path = tmp_path / "keep.json"
    write_text(path, "old\n")
    for error in (KeyboardInterrupt(), OSError(28, "No space left on device")):
        with pytest.raises(type(error)) as raised, replacing(path) as partial:
            with open(partial, "w", encoding="utf-8") as handle:
                handle.write("half")
            raise error
        assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["keep.json"]
    assert raised.value.filename == str(path) and "cannot write" in raised.value.strerror


def test_record_onto_an_existing_take_and_its_overwrite(tmp_path, small_files):
    out = tmp_path / "take.csv"
    out.write_bytes(OLD)
    argv = ["devices", "record", "--simulate", small_files["bvh"], "-o", out, "--seconds", "0.3"]
    with kept(out):
        assert_refused(mocap(*argv), "take.csv: already exists")
    assert_succeeded(mocap(*argv, "--force"))
    assert out.read_text().startswith("time,left_forearm_x")
