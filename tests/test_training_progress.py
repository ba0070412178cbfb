"""A training as the add-on follows it, without Blender: the TrainingJob's progress per take, per
stage and per epoch of guided's networks, its elapsed time, a child that never imports bpy, a
cancel mid-fit that ends the child by itself without a traceback, a method's parameters read
from a form, and how long a training will take on this machine."""

import io
import os
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from mocap_core import (METHODS, TrainingJob, build_database, expected_seconds, form_params,
                        load_model, none_toggle, speed_probe, stage_shares)
from mocap_core.data import cmu_index
from mocap_core.fileio import PARTIAL_SUFFIX
from mocap_core.methods.learned import fit_stage
from mocap_core.progress import Progress, fit_step, progress_for, reporting_fit
from mocap_core.training.job import STAGES, TrainingSpec, train

#: guided with the smallest networks that still train two stages of several members.
TINY_GUIDED = {"members": 2, "hidden": 8, "epochs": 3, "batch": 32, "ahead_members": 1,
               "ahead_epochs": 2}
#: guided parameters whose networks train for minutes: a cancel reaches them mid-fit.
LONG_FIT = {"members": 1, "epochs": 1000}


@pytest.fixture(scope="module")
def two_takes():
    """The 2 shortest embedded takes (about 65 frames each at 60 Hz)."""
    return [info.path for info in sorted(cmu_index(), key=lambda info: info.frames)[:2]]


def watch(job, timeout=600.0):
    """Poll ``job`` every 2 ms until it finishes -> the distinct ``poll()`` results, in order."""
    seen = []
    deadline = time.monotonic() + timeout
    while True:
        result = job.poll()
        if not seen or seen[-1] != result:
            seen.append(result)
        if result[0]:
            return seen
        assert time.monotonic() < deadline, seen
        time.sleep(0.002)


def test_build_database_calls_the_progress_callback_per_take(two_takes, capsys):
    calls = []
    database = build_database(two_takes, progress=lambda *args: calls.append(args))
    assert calls == [(0, 2, ""), (1, 2, two_takes[0].name), (2, 2, two_takes[1].name)]
    assert database.take_names == [path.name.split(".")[0] for path in two_takes]
    assert capsys.readouterr().err == ""  # a callback replaces the bar


def test_progress_option_true_false_and_callable():
    stream = io.StringIO()
    with Progress(2, "build-db", stream=stream, callback=None) as bar:
        bar.update(2)
    assert stream.getvalue().startswith("build-db: 2/2 in ")  # the CLI's line, unchanged
    assert progress_for(True, 3, "x").enabled and not progress_for(False, 3, "x").enabled
    calls = []
    bar = progress_for(lambda *args: calls.append(args), 3, "x")
    bar.update(1, item="a")
    bar.close()
    assert not bar.enabled and calls == [(0, 3, ""), (1, 3, "a")]


def test_a_networks_epochs_are_heard_and_change_no_number(capsys):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 6)).astype(np.float32)
    y = rng.normal(size=(300, 2)).astype(np.float32)
    epochs = []
    quiet = fit_stage(x, y, 8, 1e-4, 3, 64, 1e-3, seed=0)
    heard = fit_stage(x, y, 8, 1e-4, 3, 64, 1e-3, seed=0, progress=epochs.append)
    assert epochs == [1, 2, 3] and all(np.array_equal(quiet[k], heard[k]) for k in quiet)
    assert capsys.readouterr().out == ""  # scikit-learn's epoch lines are read, not printed
    steps = []
    with reporting_fit(lambda *step: steps.append(step)):
        fit_step("the matcher")
    fit_step("nobody hears this")
    assert steps == [("the matcher", 0, 0)]


def test_the_training_tells_each_take_stage_and_epoch(two_takes, tmp_path):
    """The child's messages, from the one training path run in this process."""
    messages = []
    spec = TrainingSpec(inputs=[str(path) for path in two_takes], method="guided",
                        output=str(tmp_path / "guided.npz"), params=TINY_GUIDED, seed=3)
    train(spec, messages.append)
    steps = [tuple(m["step"]) for m in messages if "step" in m]
    assert steps[0] == ("the matcher", 0, 0)
    epochs = [step for step in steps if "epoch" in step[0]]
    total = 2 * 2 * 3 + 1 * 2 * 2  # the causal ensemble's epochs, then the look-ahead one's
    assert len(epochs) == total and [done for _, done, _ in epochs] == list(range(1, total + 1))
    assert epochs[8] == ("network 2 of 2, positions: epoch 3 of 3", 9, total)
    assert epochs[12:] == [(f"look-ahead network 1 of 1, {stage}: epoch {epoch} of 2", done,
                            total) for done, (stage, epoch) in enumerate(
                               [(stage, epoch) for stage in ("positions", "rotations")
                                for epoch in (1, 2)], start=13)]
    assert [m["stage"] for m in messages if "stage" in m] == list(STAGES)
    assert {"takes": [1, 2, two_takes[0].name]} in messages
    assert load_model(tmp_path / "guided.npz").metadata["database_seed"] == 3


def test_the_job_turns_takes_stages_and_steps_into_a_fraction_and_a_line(tmp_path):
    job = TrainingJob(["takes"], "guided", {}, tmp_path / "m.npz",
                      shares=stage_shares({"reading data": 10.0, "fitting the model": 30.0}))
    assert job.shares == {"reading data": 0.25, "fitting the model": 0.75}
    job.takes = (1, 4, "02_01.bvh.xz")
    assert job.poll() == (False, 0.25 / 4, "reading data: 1/4 takes (02_01.bvh.xz)")
    job.stage, job.step = "fitting the model", ("network 2 of 2, positions: epoch 3 of 3", 9, 12)
    assert job.poll() == (False, 0.25 + 0.75 * 9 / 12, "fitting the model (guided): network 2 "
                                                        "of 2, positions: epoch 3 of 3")
    job.stage = "saving"
    assert job.poll() == (False, 1.0, "saving") and job.elapsed_s == 0.0


@pytest.mark.slow  # a real training child process
def test_a_child_trains_with_its_progress_reaching_one(two_takes, tmp_path):
    job = TrainingJob(two_takes, "guided", TINY_GUIDED, tmp_path / "guided.npz", seed=3)
    job.start()
    seen = watch(job)
    fractions = [fraction for _, fraction, _ in seen]
    assert fractions == sorted(fractions) and seen[-1] == (True, 1.0, "done")
    assert job.error is None and job.elapsed_s > 0.0 and job.process.returncode == 0


@pytest.fixture
def no_bpy_in_the_child(monkeypatch, tmp_path):
    """A ``bpy`` on the child's path that fails to import: a child importing bpy fails."""
    (tmp_path / "bpy.py").write_text("raise ImportError('the training child imported bpy')\n")
    monkeypatch.syspath_prepend(str(tmp_path))


@pytest.mark.slow  # a real training child process
def test_a_child_process_trains_lle_without_bpy(two_takes, tmp_path, no_bpy_in_the_child):
    job = TrainingJob(two_takes, "lle", {"n_clusters": 2}, tmp_path / "lle.npz", seed=5)
    job.start()
    assert job.process.pid != os.getpid() and job.process.args[0] == sys.executable
    seen = watch(job)
    assert job.error is None and not job.cancelled and job.process.returncode == 0
    assert (False, 0.3, "fitting the model (lle)") in seen  # no steps: the stage's start
    assert load_model(tmp_path / "lle.npz").model.n_clusters == 2


def fitting(job):
    """Wait until the child's networks are training (an epoch was heard)."""
    deadline = time.monotonic() + 600.0  # a hang guard
    while "epoch" not in job.step[0]:
        assert not job.finished and time.monotonic() < deadline, job.error
        time.sleep(0.01)


@pytest.mark.slow  # a real training child process
def test_a_cancel_mid_fit_ends_the_child_by_itself_without_a_traceback(two_takes, tmp_path,
                                                                        capfd):
    """scikit-learn's networks catch KeyboardInterrupt and end their fit early: a cancel must
    still end the child, by itself (130), without a model, and quietly: the child's stderr
    (passed on to Blender's console) holds no traceback, nor joblib's cores warning."""
    output = tmp_path / "cancelled.npz"
    job = TrainingJob(two_takes, "guided", LONG_FIT, output)
    job.start()
    fitting(job)
    job.cancel()
    assert job.process.returncode == 130 and job.error == "cancelled" and job.cancelled
    assert not output.exists() and list(tmp_path.glob(f"*{PARTIAL_SUFFIX}")) == []
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Signal" not in err and "physical cores" not in err


class Fields(SimpleNamespace):
    """A form's fields: attributes, and the names the user set."""

    def __init__(self, user_set=(), **values):
        super().__init__(**values)
        self._set = set(user_set)

    def is_property_set(self, name):
        return name in self._set


def test_a_form_gives_the_fields_the_user_set_and_its_toggle_decides_none():
    options = {option.name: option for option in METHODS["lle"].options()}
    assert none_toggle(options["n_clusters"]) == "n_clusters_none"
    values = {name: option.default for name, option in options.items()}
    values.update(n_clusters=4, n_clusters_none=True)
    assert form_params("lle", Fields(**values)) == {}  # untouched: the model's defaults
    assert form_params("lle", Fields({"n_clusters"}, **values)) == {"n_clusters": 4}
    assert form_params("lle", Fields({"n_clusters", "n_clusters_none"}, **values)) == \
        {"n_clusters": None}
    values["n_clusters"] = 0  # how a file of an earlier version stored None
    assert form_params("lle", Fields({"n_clusters"}, **values)) == {"n_clusters": None}


def test_the_expected_time_scales_each_stage_by_its_probe():
    probe = speed_probe(repeats=1)
    assert set(probe) == {"reading data", "fitting the model"}
    assert all(0.0 < seconds < 30.0 for seconds in probe.values())
    there = {"reading data": 0.1, "fitting the model": 0.2}
    here = {"reading data": 0.3, "fitting the model": 0.2}
    stages = {"reading data": 100.0, "fitting the model": 50.0, "saving": 1.0}
    assert expected_seconds(stages, there, here) == pytest.approx(300.0 + 50.0 + 1.0)
    assert stage_shares(None) == {"reading data": 0.3, "fitting the model": 0.7}


def test_the_childs_openmp_threads_are_the_physical_cores_found_without_lscpu(tmp_path):
    from mocap_core.child_process import child_environment, physical_cores

    smt = tmp_path / "cpuinfo"
    smt.write_text("".join(f"processor\t: {cpu}\nphysical id\t: 0\ncore id\t\t: {cpu // 2}\n\n"
                           for cpu in range(4)))
    assert physical_cores(smt) in (1, 2)  # two cores of two threads (this process's affinity)
    bare = tmp_path / "bare"
    bare.write_text("processor\t: 0\nmodel name\t: a virtual CPU\n\n")
    assert physical_cores(bare) is None and physical_cores(tmp_path / "none") is None
    environment = child_environment()
    assert environment.get("OMP_NUM_THREADS") == os.environ.get(
        "OMP_NUM_THREADS", str(physical_cores()) if physical_cores() else None)
