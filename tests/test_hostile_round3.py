"""Hostile inputs of the third round (issue 23): numbers read from JSON (huge integers, rotations
whose norm overflows or underflows), serials and assignment mounts accepted without a word,
scheduler addresses, a full disk while recording, files that are devices or pipes, and the cases
still open from the last round. One line, exit 2, no traceback, no file lost."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from hostile import (TEST_TAKE, assert_refused, assert_succeeded, kept, meta_of, mocap,
                     npz_arrays, refused, write_npz)
from mocap_core import SensorLayout
from mocap_core.devices.assignment import SensorAssignment
from mocap_core.mounts import Mounts
from mocap_core.sensorfile import read_sensor_csv

#: Integers of 4,001 digits (int() takes them, float() overflows) and of 5,001 (beyond Python's
#: int-to-str limit: json.loads raises ValueError).
LONG_INTEGER = "1" + "0" * 4000
LONGER_INTEGER = "1" + "0" * 5000
MARK = "\"@@value@@\""


def _json_with(document, path, raw):
    """``document`` as JSON text with the value at ``path`` (keys) replaced by the raw text
    ``raw`` (a number JSON cannot hold as a Python value, e.g. 4,001 digits)."""
    target = document
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = "@@value@@"
    return json.dumps(document).replace(MARK, raw)


def _mounts_document(serial=None):
    layout = SensorLayout.default()
    return {"format": "mocap-sensor-mounts", "version": 1, "sensors": [
        {"sensor": spec.name, "bone": spec.bone, "rotation": list(spec.rotation),
         "residual_deg": 0.5, **({"serial": serial} if serial else {})}
        for spec in layout.sensors]}


def _assignment_document():
    layout = SensorLayout.default()
    return {"format": "mocap-sensor-assignment", "version": 1, "sensors": [
        {"sensor": spec.name, "remote": i // 2 + 1, "accelerometer": ("wiimote", "nunchuk")[i % 2],
         "mount": {"bone": spec.bone, "rotation": list(spec.rotation), "residual_deg": 0.3}}
        for i, spec in enumerate(layout.sensors)]}


def _synthesize_with_mounts(small_files, mounts, out):
    return ["synthesize", small_files["mean"], small_files["csv"], "-o", out, "--mounts", mounts]


def _record_with_assignment(assignment, out):
    return ["devices", "record", "--assignment", assignment, "-o", out, "--wait", "0"]


def _refused_in_mounts_and_assignment(tmp_path, small_files, raw, mount_key, entry_key,
                                      mounts_fragment, assignment_fragment):
    """The raw JSON ``raw`` at ``mount_key`` of a mounts file's first sensor (``synthesize
    --mounts``) and at ``entry_key`` of an assignment's first mount (``devices record
    --assignment``): each refused in one line holding its fragment."""
    mounts = tmp_path / "mounts.json"
    mounts.write_text(_json_with(_mounts_document(), ["sensors", 0, *mount_key], raw))
    refused(*_synthesize_with_mounts(small_files, mounts, tmp_path / "x.bvh"),
            fragments=(mounts_fragment,))
    assignment = tmp_path / "assignment.json"
    assignment.write_text(_json_with(_assignment_document(), ["sensors", 0, "mount", *entry_key],
                                     raw))
    refused(*_record_with_assignment(assignment, tmp_path / "t.csv"),
            fragments=(assignment_fragment,))


# ---- numbers in JSON -------------------------------------------------------------------------

@pytest.mark.parametrize("digits", [LONG_INTEGER, LONGER_INTEGER, "-" + LONG_INTEGER])
def test_integers_of_thousands_of_digits_in_every_json_file(tmp_path, small_files, digits):
    layout_doc = json.loads(SensorLayout.default().to_json())
    layout = tmp_path / "layout.json"
    layout.write_text(_json_with(layout_doc, ["sensors", 0, "offset", 0], digits))
    for argv in (["simulate", small_files["bvh"], "-o", tmp_path / "x.csv"],
                 ["build-db", small_files["bvh"], "-o", tmp_path / "x.npz", "--no-progress"]):
        refused(*argv, "--layout", layout,
                fragments=("layout.json: not valid JSON: an integer of",))
    _refused_in_mounts_and_assignment(
        tmp_path, small_files, digits, ["rotation", 0], ["rotation", 0],
        "mounts.json: not valid JSON: an integer of",
        "assignment.json: not valid JSON: an integer of")


@pytest.mark.parametrize("raw", ["1e400", "NaN", "-Infinity", '"1"', "true", "[]"])
def test_numbers_that_are_not_finite_numbers_in_mounts_and_assignments(tmp_path, small_files,
                                                                       raw):
    _refused_in_mounts_and_assignment(
        tmp_path, small_files, raw, ["residual_deg"], ["rotation", 1],
        "mounts.json: field 'sensors[0].residual_deg'",
        "assignment.json: field 'sensors[0].mount.rotation' must be 4 finite numbers")


def test_a_residual_beyond_180_degrees_is_refused(tmp_path, small_files):
    mounts = tmp_path / "mounts.json"
    mounts.write_text(_json_with(_mounts_document(), ["sensors", 0, "residual_deg"], "1e300"))
    refused(*_synthesize_with_mounts(small_files, mounts, tmp_path / "x.bvh"),
            fragments=("'sensors[0].residual_deg' must be 0 to 180 deg",))


@pytest.mark.parametrize("rotation", ["[1e308, 1e308, 1e308, 1e308]", "[5e-324, 0, 0, 0]",
                                      "[1e308, 5e-324, 0, 0]", "[1e-320, 0, 0, 0]"])
def test_mount_rotations_of_huge_or_tiny_components_normalize(tmp_path, small_files, rotation):
    """Scaled before normalizing, as a layout's are: a direction, not a norm, is a rotation."""
    mounts = tmp_path / "mounts.json"
    mounts.write_text(_json_with(_mounts_document(), ["sensors", 0, "rotation"], rotation))
    loaded = Mounts.load(mounts).mounts[0].rotation
    assert abs(sum(v * v for v in loaded) - 1.0) < 1e-12
    result = mocap(*_synthesize_with_mounts(small_files, mounts, tmp_path / "x.bvh"))
    assert_succeeded(result)
    assignment = tmp_path / "assignment.json"
    assignment.write_text(_json_with(_assignment_document(), ["sensors", 0, "mount", "rotation"],
                                     rotation))
    mount = SensorAssignment.load(assignment).entries[0].mount
    assert abs(sum(v * v for v in mount.rotation) - 1.0) < 1e-12


@pytest.mark.parametrize("rotation, fragment", [
    ("[0, 0, 0, 0]", "is a zero quaternion, not a rotation"),
    ("[-0.0, 0, 0, -0.0]", "is a zero quaternion, not a rotation"),
    ("[1, 0, 0]", "must be 4 finite numbers wxyz, not all 0"),
])
def test_mount_rotations_that_are_no_rotation(tmp_path, small_files, rotation, fragment):
    mounts = tmp_path / "mounts.json"
    mounts.write_text(_json_with(_mounts_document(), ["sensors", 0, "rotation"], rotation))
    refused(*_synthesize_with_mounts(small_files, mounts, tmp_path / "x.bvh"),
            fragments=(f"'sensors[0].rotation' {fragment}",))


def test_a_layout_of_20000_sensors_is_refused_at_once(tmp_path, small_files):
    document = json.loads(SensorLayout.default().to_json())
    one = document["sensors"][0]
    document["sensors"] = [dict(one, name=f"s{i}") for i in range(20_000)]
    layout = tmp_path / "layout.json"
    layout.write_text(json.dumps(document))
    refused("simulate", small_files["bvh"], "-o", tmp_path / "x.csv", "--layout", layout,
            fragments=("field 'sensors': 20000 sensors, more than 256",), timeout=60)


def test_a_json_file_of_17_mib_is_refused_before_it_is_parsed(tmp_path, small_files):
    """8.9 million numbers would take gigabytes once parsed."""
    big = tmp_path / "big.json"
    big.write_text("[" + "0," * (17 * 2 ** 19) + "0]")
    refused("simulate", small_files["bvh"], "-o", tmp_path / "x.csv", "--layout", big,
            fragments=("big.json: cannot read the layout: more than 16 MiB",))
    refused(*_synthesize_with_mounts(small_files, big, tmp_path / "x.bvh"),
            fragments=("big.json: cannot read the sensor mounts: more than 16 MiB",))


@pytest.mark.parametrize("seed, fragment", [
    (10 ** 30, "meta field 'seed' must be an integer 0 to 4294967295"),
    (-1, "meta field 'seed' must be an integer 0 to 4294967295"),
    (1.5, "meta field 'seed' must be an integer"),
])
def test_a_database_whose_seed_is_out_of_range(tmp_path, small_files, seed, fragment):
    stored = npz_arrays(small_files["database"])
    meta = meta_of(stored)
    meta["seed"] = seed
    database = write_npz(tmp_path / "db.npz", stored, meta)
    refused("info", database, fragments=(fragment,))
    refused("train", database, "-o", tmp_path / "m.npz", "--method", "mean",
            fragments=(fragment,))


@pytest.mark.parametrize("raw", [LONG_INTEGER[:90], "1e-300", "1e400"])
def test_a_model_whose_frame_rate_is_no_frame_rate(tmp_path, small_files, raw):
    stored = npz_arrays(small_files["knn"])
    stored["meta"] = np.array(_json_with(meta_of(stored), ["fps"], raw))
    model = write_npz(tmp_path / "model.npz", stored)
    refused("synthesize", model, small_files["csv"], "-o", tmp_path / "x.bvh",
            fragments=("model.npz: field 'meta.fps'",))


def test_a_model_parameter_of_90_digits_is_one_line(tmp_path, small_files):
    stored = npz_arrays(small_files["knn"])
    stored["meta"] = np.array(_json_with(meta_of(stored), ["params", "n_neighbors"],
                                         LONG_INTEGER[:90]))
    model = write_npz(tmp_path / "model.npz", stored)
    refused("synthesize", model, small_files["csv"], "-o", tmp_path / "x.bvh",
            fragments=("field 'meta.params.n_neighbors'", "an integer of about 90 digits"))


def test_a_train_option_of_4000_digits_is_one_line(tmp_path, small_files):
    refused("train", small_files["database"], "-o", tmp_path / "m.npz", "--method", "knn",
            "--neighbors", LONG_INTEGER, fragments=("train: --neighbors", "is outside 1"))


# ---- serials and mounts accepted without a word ---------------------------------------------

def test_an_assignment_mount_calibrated_on_another_remote_is_refused(tmp_path):
    document = _assignment_document()
    document["sensors"][0]["remote"] = "00:1F:32:AA:BB:01"
    document["sensors"][0]["mount"]["serial"] = "00:1F:32:AA:BB:99"
    assignment = tmp_path / "assignment.json"
    assignment.write_text(json.dumps(document))
    refused(*_record_with_assignment(assignment, tmp_path / "t.csv"),
            fragments=("sensors[0].mount.serial is '00:1F:32:AA:BB:99', another remote",))
    document["sensors"][0]["mount"]["serial"] = "00:1F:32:AA:BB:01"  # its own: fine
    assignment.write_text(json.dumps(document))
    entry = SensorAssignment.load(assignment).entries[0]
    assert entry.mount is not None and entry.remote == "00:1F:32:AA:BB:01"


def test_a_mount_serial_given_to_a_player_number_entry_is_refused(tmp_path):
    document = _assignment_document()
    document["sensors"][2]["mount"]["serial"] = "00:1F:32:AA:BB:01"
    assignment = tmp_path / "assignment.json"
    assignment.write_text(json.dumps(document))
    refused(*_record_with_assignment(assignment, tmp_path / "t.csv"),
            fragments=("sensors[2].mount.serial", "(player 2)"))


def test_a_one_megabyte_serial_is_refused_in_assignments_and_mounts(tmp_path, small_files):
    document = _assignment_document()
    document["sensors"][0]["remote"] = "S" * 2 ** 20
    assignment = tmp_path / "assignment.json"
    assignment.write_text(json.dumps(document))
    refused(*_record_with_assignment(assignment, tmp_path / "t.csv"),
            fragments=("sensors[0].remote has 1048576 characters, more than the 128",))
    mounts = tmp_path / "mounts.json"
    mounts.write_text(json.dumps(_mounts_document(serial="S" * 2 ** 20)))
    out = tmp_path / "take.csv"
    refused("devices", "record", "--simulate", small_files["bvh"], "-o", out, "--mounts", mounts,
            "--seconds", "0.2", fragments=("'sensors[0].serial' has 1048576 characters",))
    assert not out.exists() and not (tmp_path / "take.mounts.json").exists()


@pytest.mark.parametrize("serial", ["\x1b[2J", "line\nbreak", ""])
def test_serials_that_would_drive_the_terminal(tmp_path, serial):
    document = _assignment_document()
    document["sensors"][0]["remote"] = serial
    assignment = tmp_path / "assignment.json"
    assignment.write_text(json.dumps(document))
    result = mocap(*_record_with_assignment(assignment, tmp_path / "t.csv"))
    assert_refused(result, "sensors[0].remote")
    assert "\x1b" not in result.stderr


# ---- scheduler addresses -----------------------------------------------------------------------

def _fresh(*argv, timeout=120):
    """``python -m mocap_core *argv`` in a fresh interpreter, waited for to its very end (so
    anything printed at exit, e.g. by a Dask client's ``__del__``, is seen)."""
    return subprocess.run([sys.executable, "-m", "mocap_core", *map(str, argv)],
                          capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("address, fragment", [
    ("garbage", "cannot connect (unknown host"), ("", "not a scheduler address (no host"),
    ("http://127.0.0.1:1", "scheme 'http' is not one of tcp, tls, ws, wss"),
    ("tcp://127.0.0.1:99999", "port '99999' is not a number from 1 to 65535"),
    ("tcp://127.0.0.1:abc", "port 'abc'"), ("inproc://x", "scheme 'inproc'"),
    ("tcp://127.0.0.1:8786/path", "only host and port may follow the scheme"),
    ("tcp://[::1", "an IPv6 address goes in brackets"),
    ("tcp://127.0.0.1:1", "tcp://127.0.0.1:1: cannot connect"),
])
def test_scheduler_addresses_are_checked_before_connecting(tmp_path, small_files, address,
                                                           fragment):
    result = _fresh("build-db", small_files["bvh"], "-o", tmp_path / "x.npz", "--no-progress",
                    "--scheduler", address)
    assert_refused(result, fragment)  # the whole stderr, to the interpreter's exit: one line
    assert not (tmp_path / "x.npz").exists()


def test_a_server_that_accepts_and_never_answers_is_not_a_scheduler(tmp_path, small_files):
    """A port that accepts connections and stays silent: Dask's client would wait forever."""
    import socket
    import threading

    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    accepted = []
    threading.Thread(target=lambda: [accepted.append(server.accept()) for _ in range(8)],
                     daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    try:
        result = _fresh("evaluate", small_files["mean"], "--test", TEST_TAKE, "--seeds", "1",
                        "--scheduler", address)
    finally:
        server.close()
    assert_refused(result, f"scheduler {address}: cannot connect")


# ---- a full disk while recording ---------------------------------------------------------------

@pytest.mark.parametrize("limit", [0, 600, 4096, 12_000])
def test_recording_onto_a_full_disk_says_what_was_saved(tmp_path, small_files, limit):
    out = tmp_path / "take.csv"
    result = mocap("devices", "record", "--simulate", small_files["bvh"], "-o", out,
                   file_size=limit)
    line = assert_refused(result, "take.csv: cannot write: File too large")
    if "nothing was saved" in line:
        assert not out.exists()
    else:
        saved = int(line.split("the take is saved up to there, ")[1].split(" frames")[0])
        recording = read_sensor_csv(out)  # every row complete: no torn last line
        assert recording.n_frames == saved > 0
        assert out.stat().st_size <= max(limit, 1)


def test_recording_over_an_old_take_onto_a_full_disk_keeps_the_old_take(tmp_path, small_files):
    out = tmp_path / "take.csv"
    out.write_bytes(b"the old take\n")
    with kept(out):
        result = mocap("devices", "record", "--simulate", small_files["bvh"], "-o", out,
                       "--force", file_size=8000)
        assert_refused(result, "take.csv: cannot write: File too large",
                       "the new take was not saved, the old file is kept as it was")


# ---- devices, pipes and folders as files --------------------------------------------------------

@pytest.fixture()
def fifo(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("no named pipes here")
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


def test_a_pipe_given_as_any_input_is_refused_without_blocking(tmp_path, small_files, fifo):
    out = tmp_path / "x"
    for argv in (["info", fifo], ["simulate", fifo, "-o", out],
                 ["synthesize", small_files["mean"], fifo, "-o", out],
                 ["synthesize", fifo, small_files["csv"], "-o", out],
                 ["simulate", small_files["bvh"], "-o", out, "--layout", fifo],
                 ["synthesize", small_files["mean"], small_files["csv"], "-o", out, "--mounts",
                  fifo],
                 ["devices", "decode", fifo, "-o", out]):
        refused(*argv, fragments=(f"{fifo}: cannot read", "a device, a pipe or a socket"),
                timeout=60)


def test_a_device_as_a_json_input_is_refused_without_reading_it(tmp_path, small_files):
    refused("simulate", small_files["bvh"], "-o", tmp_path / "x.csv", "--layout", "/dev/zero",
            fragments=("/dev/zero: cannot read the layout", "a device"), timeout=60)


def test_a_pipe_as_an_output_is_not_replaced_by_a_file(tmp_path, small_files, fifo):
    refused("simulate", small_files["bvh"], "-o", fifo, "--force",
            fragments=(f"{fifo}: is a device, a pipe or a socket",))
    assert fifo.is_fifo()


# ---- the cases still open from the last round ---------------------------------------------------

def _one_frame_take(tmp_path, small_files, frames=1):
    """09_02 cut to its T-pose frame and ``frames`` - 1 more (dropped as a T-pose: one left)."""
    head, _, motion = small_files["bvh"].read_text().partition("MOTION")
    lines = motion.strip().splitlines()
    take = tmp_path / "one.bvh"
    take.write_text(f"{head}MOTION\nFrames: {frames}\n{lines[1]}\n"
                    + "\n".join(lines[2:2 + frames]) + "\n")
    return take


@pytest.mark.parametrize("frames", [1, 2, 3])
def test_a_one_frame_take_with_seed_3_simulates_and_builds(tmp_path, small_files, frames):
    """Sensor 3 lost its only packet with seed 3 (ValueError: stream 3 has no samples)."""
    take = _one_frame_take(tmp_path, small_files, frames)
    out = tmp_path / "x.csv"
    assert_succeeded(mocap("simulate", take, "-o", out, "--seed", "3"))
    recording = read_sensor_csv(out)
    assert recording.n_frames >= 1 and np.all(np.isfinite(recording.frames))
    assert_succeeded(mocap("build-db", take, "-o", tmp_path / "x.npz", "--seed", "3",
                           "--no-progress"))


def test_an_empty_sensor_csv_beside_a_take(tmp_path, small_files):
    take = tmp_path / "take.bvh"
    take.write_bytes(small_files["bvh"].read_bytes())
    beside = tmp_path / "take.csv"
    beside.write_text(",".join(["time"] + SensorLayout.default().channel_names) + "\n")
    with kept(beside, take):
        refused("build-db", take, "-o", tmp_path / "x.npz", "--no-progress",
                fragments=("take.csv: no frames", "remove it to simulate the take"))


@pytest.mark.parametrize("kind", ["knn"])
def test_a_model_with_an_empty_training_set(tmp_path, small_files, kind):
    stored = npz_arrays(small_files[kind])
    for name in ("model/x_train", "model/q_train"):
        stored[name] = stored[name][:0]
    model = write_npz(tmp_path / "model.npz", stored)
    for argv in (["synthesize", model, small_files["csv"], "-o", tmp_path / "x.bvh"],
                 ["evaluate", model, "--test", TEST_TAKE, "--seeds", "1"]):
        refused(*argv, fragments=("field 'model/x_train': has no rows: the model holds no "
                                  "training frames",))


# ---- gaps in a recording's times, times beyond what a program can wait -----------------------

def _with_gap(small_files, path, gap, at=30):
    recording = read_sensor_csv(small_files["csv"])
    times = recording.times.copy()
    times[at:] += gap
    from mocap_core.sensorfile import write_sensor_csv

    write_sensor_csv(path, times, recording.frames, recording.sensor_names)
    return path


@pytest.mark.parametrize("gap", [5.0, 1000.0])
def test_a_recording_beside_a_take_with_a_gap_is_refused(tmp_path, small_files, gap):
    """Its readings would be interpolated across the missing frames."""
    take = tmp_path / "take.bvh"
    take.write_bytes(small_files["bvh"].read_bytes())
    _with_gap(small_files, tmp_path / "take.csv", gap)
    refused("build-db", take, "-o", tmp_path / "x.npz", "--no-progress",
            fragments=("take.csv: a gap of", "frames are missing"))


def test_a_recording_beside_a_take_at_a_hundredth_of_a_hertz_is_refused(tmp_path, small_files):
    take = tmp_path / "take.bvh"
    take.write_bytes(small_files["bvh"].read_bytes())
    recording = read_sensor_csv(small_files["csv"])
    from mocap_core.sensorfile import write_sensor_csv

    write_sensor_csv(tmp_path / "take.csv", recording.times * 6000.0, recording.frames,
                     recording.sensor_names)
    refused("build-db", take, "-o", tmp_path / "x.npz", "--no-progress",
            fragments=("take.csv: the recording's frame rate 0.0099998 Hz is outside 1 to",))


def test_synthesize_warns_of_a_gap(tmp_path, small_files):
    sensors = _with_gap(small_files, tmp_path / "gap.csv", 1e9)
    result = mocap("synthesize", small_files["mean"], sensors, "-o", tmp_path / "x.bvh")
    assert_succeeded(result)
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: ") and "a gap of 1e+09 s" in lines[0]


@pytest.mark.parametrize("option", ["--interval", "--seconds"])
def test_times_beyond_what_a_program_can_wait_are_refused(small_files, option):
    refused("devices", "monitor", "--replay", small_files["csv"], option, "1e308",
            fragments=(f"argument {option}", "at most 1e+06"))


def test_a_full_disk_cuts_a_new_take_back_to_its_last_synced_row(tmp_path, monkeypatch):
    """Non-ASCII sensor names too: the cut is at the bytes synced, not at a character count."""
    from mocap_core.errors import SensorFileError
    from mocap_core.sensorfile import SensorCSVWriter

    path = tmp_path / "take.csv"
    writer = SensorCSVWriter(path, ["épaule", "genou"], flush_interval=1e9)
    for i in range(5):
        writer.write(i / 60.0, np.full(6, 0.5, dtype=np.float32))
    writer.flush()
    synced = path.read_bytes()
    for i in range(5, 9):
        writer.write(i / 60.0, np.full(6, 0.25, dtype=np.float32))

    def full(*_args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(SensorFileError, match="No space left on device; the take is saved up "
                                              r"to there, 5 frames \(0.07 s\)"):
        writer.flush()
    assert path.read_bytes() == synced and read_sensor_csv(path).n_frames == 5
    writer.write(1.0, np.zeros(6))  # after the failure: nothing happens
    writer.close()
    assert path.read_bytes() == synced


@pytest.mark.parametrize("text, address", [
    ("127.0.0.1", "tcp://127.0.0.1:8786"), ("tcp://host.example.com:9000",
                                             "tcp://host.example.com:9000"),
    ("TLS://[::1]:8786", "tls://[::1]:8786"), ("localhost:8786", "tcp://localhost:8786"),
])
def test_scheduler_addresses_are_written_in_full(text, address):
    from mocap_core.parallel import scheduler_address

    assert scheduler_address(text) == address


@pytest.mark.parametrize("text", ["a" * 100_000, "tcp://" + "9" * 5000, "\x1b[31m", "ws://",
                                  "tcp://0.0.0.0:0", "ucx://127.0.0.1:1", "tcp://[zz]:1"])
def test_scheduler_addresses_that_do_not_parse(text):
    from mocap_core.errors import MocapError
    from mocap_core.parallel import scheduler_address

    with pytest.raises(MocapError, match="not a scheduler address") as raised:
        scheduler_address(text)
    assert len(str(raised.value)) < 300 and "\x1b" not in str(raised.value)


# ---- Ctrl+C while the commands' modules are imported -------------------------------------------

def test_ctrl_c_while_the_commands_are_imported_is_interrupted(monkeypatch, capsys, small_files):
    """The signal arrives during the imports (numpy's among them): held, then the run ends as
    an interrupted command does, not with a traceback from inside an import."""
    import signal

    from mocap_core import cli

    real = cli.build_parser

    def interrupted_while_importing():
        os.kill(os.getpid(), signal.SIGINT)
        return real()

    monkeypatch.setattr(cli, "build_parser", interrupted_while_importing)
    assert cli.main(["info", str(small_files["database"])]) == 130
    captured = capsys.readouterr()
    assert captured.err == "interrupted\n" and captured.out == ""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
