"""The training child process without Blender: the child's protocol on the command line, and a
child that ends when its parent dies (no orphans)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import asdict
from pathlib import Path

import pytest

from mocap_core import load_model
from mocap_core.data import cmu_index
from mocap_core.training.job import STAGES, TrainingSpec
from mocap_core.training.process import CHILD_MODULE, child_environment

REPO_ROOT = Path(__file__).resolve().parents[1]


def shortest(n):
    return [str(info.path) for info in sorted(cmu_index(), key=lambda info: info.frames)[:n]]


def test_the_child_speaks_one_json_message_a_line_while_its_stdin_is_open(tmp_path):
    output = tmp_path / "model.npz"
    spec = TrainingSpec(inputs=shortest(2), method="mean", output=str(output), seed=1)
    child = subprocess.Popen([sys.executable, "-m", CHILD_MODULE], env=child_environment(),
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child.stdin.write(json.dumps(asdict(spec)) + "\n")
    child.stdin.flush()
    messages = [json.loads(line) for line in child.stdout]  # until the child closes stdout
    assert child.wait(60) == 0
    child.stdin.close()
    assert messages[0] == {"stage": STAGES[0]} and messages[1] == {"takes": [0, 2, ""]}
    assert messages[3] == {"takes": [2, 2, Path(spec.inputs[1]).name]}
    assert messages[-3:] == [{"stage": stage} for stage in STAGES[1:]]
    assert load_model(output).method == "mean"


def running(pid):
    """True while the process ``pid`` runs (a zombie waiting for its parent has ended)."""
    stat = Path(f"/proc/{pid}/stat")
    if stat.parent.parent.is_dir() and Path("/proc/self").exists():
        return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("stage", ["reading data", "fitting the model"])
def test_the_child_ends_when_its_parent_dies(tmp_path, cmu_dir, stage):
    """A parent that starts a training and dies (as Blender quitting or crashing) while the
    takes are read or the networks train: the child sees its stdin close, stops, and writes
    no model and no partial file."""
    output = tmp_path / "model.npz"
    inputs = [str(cmu_dir)] if stage == "reading data" else shortest(2)
    parent = textwrap.dedent(f"""
        import os, time
        from mocap_core.training.job import TrainingSpec
        from mocap_core.training.process import TrainingProcess
        job = TrainingProcess(TrainingSpec(inputs={inputs!r}, method="guided",
                                           params={{"members": 1, "epochs": 1000}},
                                           output={str(output)!r}))
        job.start()
        while job.stage != {stage!r} or job.takes[0] < 1:
            assert not job.finished, job.error
            time.sleep(0.01)
        time.sleep(1.0)
        print(job.process.pid, flush=True)
        os._exit(0)
        """)
    result = subprocess.run([sys.executable, "-c", parent], cwd=REPO_ROOT, capture_output=True,
                            text=True, timeout=120, check=True)
    child = int(result.stdout.split()[0])
    deadline = time.monotonic() + 60.0
    try:
        while running(child):
            assert time.monotonic() < deadline, "the training child outlived its parent"
            time.sleep(0.05)
    finally:
        if running(child):
            os.kill(child, signal.SIGKILL)
    assert list(tmp_path.iterdir()) == []


def test_a_stopping_child_is_not_killed_by_its_parents_late_sigterms(tmp_path):
    """The parent cancels by closing stdin and sending SIGTERM; the child stops by itself
    (exit status 130) however late the SIGTERMs come, even while Python shuts down (whose
    clean-up puts the default handlers back: a SIGTERM there killed the child, status -15)."""
    output = tmp_path / "model.npz"
    spec = TrainingSpec(inputs=shortest(2), method="guided", output=str(output),
                        params={"members": 1, "epochs": 1000})
    child = subprocess.Popen([sys.executable, "-m", CHILD_MODULE], env=child_environment(),
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child.stdin.write(json.dumps(asdict(spec)) + "\n")
    child.stdin.flush()
    for line in child.stdout:
        if json.loads(line) == {"stage": "fitting the model"}:
            break
    time.sleep(1.0)  # the networks are training
    child.stdin.close()
    deadline = time.monotonic() + 60.0
    while child.poll() is None:
        assert time.monotonic() < deadline, "the child did not stop"
        child.send_signal(signal.SIGTERM)
        time.sleep(0.0005)
    child.stdout.close()
    assert child.returncode == 130
    assert list(tmp_path.iterdir()) == []
