"""Hostile training jobs (the add-on's child process, ``python -m mocap_core.training.child``):
every malformed job line is one ``error:`` line from the child (exit 2, no traceback), ``inputs``
is a list of existing paths (a string is refused, not iterated), the output is never one of the
inputs, and an existing output is replaced only when the job says ``"replace": true``."""

import json
import subprocess
import sys

import pytest

from hostile import kept
from mocap_core.training.job import TrainingSpec
from mocap_core.training.process import child_environment

DEEP = "[" * 100_000 + "]" * 100_000


def run_child(line, timeout=120):
    """The child given ``line`` (one job line) on stdin, kept open as a parent does until the
    child ends -> CompletedProcess; its ``error:`` line, if any, is on stdout (the parent reads
    stdout and stderr as one)."""
    process = subprocess.Popen([sys.executable, "-m", "mocap_core.training.child"],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=child_environment())
    try:
        process.stdin.write(line + "\n")
        process.stdin.flush()
        process.wait(timeout)
        out, err = process.stdout.read(), process.stderr.read()
    finally:
        process.kill()
        process.communicate()
    return subprocess.CompletedProcess(process.args, process.returncode, out, err)


def assert_one_error_line(result, *fragments):
    """Exit 2, no traceback, exactly one text line ``error: ...`` holding every fragment (the
    protocol's JSON messages aside) -> the line."""
    text = [line for line in (result.stdout + result.stderr).splitlines()
            if line.strip() and not line.startswith("{")]
    assert "Traceback" not in result.stdout + result.stderr, result.stdout + result.stderr
    assert result.returncode == 2, (result.returncode, text)
    assert len(text) == 1 and text[0].startswith("error: "), text
    for fragment in fragments:
        assert fragment in text[0], (fragment, text[0])
    return text[0]


def job(small_files, path, **fields):
    """A job line training ``mean`` on the small database, writing ``path``, with ``fields``."""
    return json.dumps({"inputs": [str(small_files["database"])], "method": "mean",
                       "output": str(path), **fields})


@pytest.mark.parametrize("line, fragment", [
    ("not json at all", "training job:1: not valid JSON"),
    ("[1, 2]", "training job: must be a JSON object"),
    ("{}", "training job: field 'inputs' missing"),
    ('"a string"', "must be a JSON object"),
    ("null", "must be a JSON object"),
    (DEEP, "training job: not valid JSON: nested too deeply"),
    ('{"a":' * 50_000 + "1" + "}" * 50_000, "nested too deeply"),
    ("", "training job: an empty line"),
    ("   \t", "training job: an empty line"),
])
def test_lines_that_are_not_a_job(line, fragment):
    assert_one_error_line(run_child(line), fragment)


@pytest.mark.parametrize("fields, fragment", [
    ({"colour": "red"}, "training job: unknown field 'colour'"),
    ({"method": "frobnicate"}, "field 'method': unknown method 'frobnicate'"),
    ({"method": 3}, "field 'method': unknown method 3"),
    ({"params": {"nope": 1}}, "field 'params': parameter 'nope': method 'mean' has no such"),
    ({"method": "knn", "params": {"n_neighbors": -5}}, "parameter 'n_neighbors': -5 is outside"),
    ({"method": "knn", "params": {"n_neighbors": 10 ** 30}},
     "parameter 'n_neighbors': 1000000000000000000000000000000 is outside"),
    ({"method": "knn", "params": {"n_neighbors": "5"}}, "'5' is not of kind int"),
    ({"method": "knn", "params": {"n_neighbors": True}}, "True is not of kind int"),
    ({"method": "pca", "params": {"embedding": "lle"}}, "method 'pca' fixes it to 'pca'"),
    ({"params": [1, 2]}, "field 'params' must be an object"),
    ({"params": "k=3"}, "field 'params' must be an object"),
    ({"params": None}, "field 'params' must be an object"),
    ({"seed": "3"}, "field 'seed' must be an integer (got '3')"),
    ({"seed": -1}, "field 'seed' must be an integer 0 to 4294967295"),
    ({"seed": 10 ** 30}, "field 'seed' must be an integer 0 to 4294967295"),
    ({"seed": 1.5}, "field 'seed' must be an integer"),
    ({"seed": True}, "field 'seed' must be an integer"),
    ({"copies": -1}, "field 'copies' must be an integer 0 to 20"),
    ({"copies": 21}, "field 'copies' must be an integer 0 to 20"),
    ({"copies": "2"}, "field 'copies' must be an integer (got '2')"),
    ({"replace": "yes"}, "field 'replace' must be true or false"),
    ({"output": 3}, "field 'output' must be a non-empty string"),
    ({"output": ""}, "field 'output' must be a non-empty string"),
])
def test_fields_that_are_wrong(tmp_path, small_files, fields, fragment):
    output = tmp_path / "model.npz"
    assert_one_error_line(run_child(job(small_files, output, **fields)), fragment)
    assert not output.exists()


@pytest.mark.parametrize("method, name, raw, fragment", [
    ("knn", "n_neighbors", "1" + "0" * 5000, "not valid JSON: an integer of 5001 digits"),
    ("knn", "n_neighbors", "1" + "0" * 4000, "an integer of 4001 digits"),
    ("match", "lead", "NaN", "parameter 'lead': nan is not finite"),
    ("match", "lead", "1e400", "parameter 'lead': inf is not finite"),
])
def test_numbers_of_thousands_of_digits_nan_and_inf(tmp_path, small_files, method, name, raw,
                                                    fragment):
    line = job(small_files, tmp_path / "m.npz", method=method)
    assert_one_error_line(run_child(line[:-1] + f', "params": {{"{name}": {raw}}}}}'), fragment)


@pytest.mark.parametrize("inputs, fragment", [
    ("/", "field 'inputs' must be a non-empty list of paths (got '/')"),
    ([], "field 'inputs' must be a non-empty list of paths"),
    (None, "field 'inputs' must be a non-empty list of paths"),
    ({"a": 1}, "field 'inputs' must be a non-empty list of paths"),
    ([3], "field 'inputs[0]' must be a non-empty string"),
    ([["nested.npz"]], "field 'inputs[0]' must be a non-empty string"),
    ([""], "field 'inputs[0]' must be a non-empty string"),
    (["/no/such/take.bvh"], "/no/such/take.bvh: no such file or folder"),
    (["/dev/zero"], "/dev/zero: is a device, a pipe or a socket"),
])
def test_inputs_that_are_not_a_list_of_existing_paths(tmp_path, small_files, inputs, fragment):
    """A string used to be iterated by character: ``"/"`` walked the whole file system."""
    line = json.dumps({"inputs": inputs, "method": "mean", "output": str(tmp_path / "m.npz")})
    assert_one_error_line(run_child(line, timeout=60), fragment)


def test_the_output_is_never_one_of_the_inputs(tmp_path, small_files):
    database = small_files["database"]
    link = tmp_path / "link.npz"
    link.symlink_to(database)
    with kept(database):
        for output in (database, link, database.parent / ".." / database.parent.name /
                       database.name):
            assert_one_error_line(run_child(job(small_files, output, replace=True)),
                                  "is an input of this command")


def test_an_existing_output_is_replaced_only_when_the_job_says_so(tmp_path, small_files):
    output = tmp_path / "model.npz"
    output.write_bytes(b"the user's old model\n")
    with kept(output):
        assert_one_error_line(run_child(job(small_files, output)),
                              "model.npz: already exists (use \"replace\": true to overwrite it)")
    result = run_child(job(small_files, output, replace=True))
    assert result.returncode == 0, result.stdout + result.stderr
    assert output.read_bytes().startswith(b"PK") and '{"stage": "done"}' in result.stdout


@pytest.mark.parametrize("output, fragment", [
    ("{tmp}", "is a folder, not a file"),
    ("{tmp}/no/such/m.npz", "does not exist"),
])
def test_outputs_that_cannot_be_written(tmp_path, small_files, output, fragment):
    assert_one_error_line(run_child(job(small_files, output.format(tmp=tmp_path))), fragment)


def test_a_line_that_is_not_utf8(tmp_path):
    result = subprocess.run([sys.executable, "-m", "mocap_core.training.child"],
                            input=b"\xff\xfe{}\n", capture_output=True, timeout=120,
                            env=child_environment())
    text = (result.stdout + result.stderr).decode("utf-8", "replace")
    assert result.returncode == 2 and "Traceback" not in text
    assert text.strip().startswith("error: training job") and len(text.strip().splitlines()) == 1


def test_a_spec_made_in_python_with_paths_checks_as_its_line(tmp_path, small_files):
    spec = TrainingSpec(inputs=[small_files["database"]], method="mean",
                        output=tmp_path / "m.npz")
    spec.check()
    assert TrainingSpec.from_line(json.dumps({**spec.__dict__, "inputs": [str(
        small_files["database"])], "output": str(tmp_path / "m.npz")})).method == "mean"
