"""Training in a child process: build_database's progress callback, the TrainingJob's per-take
progress on 2 short takes, the Train operators' polling and Train Default Model, a child that
never imports bpy, its one-line error, Cancel Training, a file load and unregister stopping it."""

import io
import os
import shutil
import sys
import time
from types import SimpleNamespace

import pytest

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import registered  # noqa: F401  (fixture)
from addon_support import import_addon, shortest_takes, temp_dir

addon = import_addon()
import bpy  # noqa: E402

from lowcost_mocap.addon import panels, runtime  # noqa: E402
from lowcost_mocap.addon.operators import model as model_operators  # noqa: E402
from lowcost_mocap.addon.properties import DEFAULT_METHOD, METHOD_ITEMS  # noqa: E402
from lowcost_mocap.addon.training import READ_SHARE, TrainingJob, none_toggle  # noqa: E402
from lowcost_mocap.mocap_core import (METHODS, build_database, create_model,  # noqa: E402
                                      load_model)
from lowcost_mocap.mocap_core.fileio import PARTIAL_SUFFIX  # noqa: E402
from lowcost_mocap.mocap_core.progress import Progress, progress_for  # noqa: E402


@pytest.fixture(scope="module")
def two_takes():
    """The 2 shortest embedded takes (about 65 frames each at 60 Hz)."""
    return shortest_takes(2)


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


def changed_value(option):
    """A value of ``option`` (a registry Option) inside its bounds and unlike its default."""
    param, default = option.param, option.default
    if param.kind is str:
        return next(choice for choice in param.choices if choice != default)
    if default is None:
        return 2
    high = param.high if param.high is not None else 2 * default + 1
    value = min(high, default * 2 if default else (param.low or 0) + 1)
    return value if value != default else param.low  # a default at its upper bound


@pytest.mark.parametrize("method", list(METHODS))
def test_the_panel_trains_each_method_with_its_own_parameters_only(registered, method):
    """Every method's exposed parameters have their own fields (generated from the registry);
    with every field of every method changed, the job gets this method's values only."""
    model = registered.model
    model.train_input = "takes"
    model.method = method
    set_values = {}
    for name, spec in METHODS.items():
        fields = getattr(model.train_params, name)
        for option in spec.options():
            value = changed_value(option)
            setattr(fields, option.name, value)
            set_values[name, option.name] = value
    job = model_operators.panel_training_job(bpy.context, str(temp_dir() / "unused.npz"))
    own = {option.name: set_values[method, option.name] for option in METHODS[method].options()}
    assert set(job.params) == set(own)
    for name, value in own.items():
        assert job.params[name] == pytest.approx(value, rel=1e-6) if isinstance(value, float) \
            else job.params[name] == value
    create_model(method, **job.params).check_params()


@pytest.mark.parametrize("method", list(METHODS))
def test_untouched_fields_keep_the_model_defaults_and_the_panel_shows_own_fields(registered,
                                                                                 method):
    model = registered.model
    model.train_input = "takes"
    model.method = method
    job = model_operators.panel_training_job(bpy.context, str(temp_dir() / "unused.npz"))
    assert job.params == {}
    fields = getattr(model.train_params, method)
    for option in METHODS[method].options():
        shown = getattr(fields, option.name)
        default = option.param.low if option.default is None else option.default
        assert shown == pytest.approx(default, rel=1e-6) if isinstance(default, float) \
            else shown == default
        if none_toggle(option) is not None:
            assert getattr(fields, none_toggle(option)) == (option.default is None)
    drawn = []
    recorder = SimpleNamespace(prop=lambda data, name, **k: drawn.append((data, name)),
                               label=lambda **k: None, operator=lambda *a, **k: None,
                               progress=lambda **k: None)
    recorder.box = recorder.column = recorder.row = recorder.split = lambda *a, **k: recorder
    panels.VIEW3D_PT_mocap_model.draw(SimpleNamespace(layout=recorder), bpy.context)
    parameter_fields = [name for data, name in drawn if data == fields]
    assert parameter_fields == [name for option in METHODS[method].options()
                                for name in (none_toggle(option), option.name) if name]


def test_an_optional_count_shows_what_none_means_and_its_toggle_decides(registered):
    """The manifold's cluster count, None by default (chosen by BIC), is an "Auto (BIC)" toggle
    that is on beside a greyed-out number; match's PCA size (40 by default) has "No PCA"."""
    model = registered.model
    model.train_input = "takes"
    clusters = METHODS["lle"].model.params["n_clusters"]
    fields = model.train_params.lle
    toggle = fields.bl_rna.properties["n_clusters_none"]
    assert toggle.name == "Auto (BIC)" and clusters.none_label == "auto (BIC)"
    assert fields.n_clusters_none and fields.n_clusters == clusters.low
    drawn = []
    recorder = SimpleNamespace(prop=lambda data, name, **k: drawn.append((name, k)),
                               label=lambda **k: None, operator=lambda *a, **k: None,
                               progress=lambda **k: None)
    recorder.box = recorder.column = recorder.row = recorder.split = lambda *a, **k: recorder
    model.method = 'lle'
    panels.VIEW3D_PT_mocap_model.draw(SimpleNamespace(layout=recorder), bpy.context)
    assert ("n_clusters_none", {"toggle": True}) in drawn and recorder.enabled is False

    def params(method):
        model.method = method
        return model_operators.panel_training_job(bpy.context, "unused.npz").params

    assert params('lle') == {}  # untouched: the model's default, None
    fields.n_clusters_none = False
    fields.n_clusters = 6
    assert params('lle') == {"n_clusters": 6}
    fields.n_clusters_none = True
    assert params('lle') == {"n_clusters": None}
    match = model.train_params.match
    assert match.bl_rna.properties["n_components_none"].name == "No PCA"
    assert not match.n_components_none and match.n_components == 40
    match.n_components_none = True
    assert params('match') == {"n_components": None}
    create_model("match", **params('match')).check_params()
    model.train_params.pca["n_clusters"] = 0  # how a file of an earlier version stored None
    assert params('pca') == {"n_clusters": None}


def watch(job, timeout=600.0):
    """Poll ``job`` every 2 ms until it finishes -> the distinct ``poll()`` results, in order
    (``timeout`` s: a guard against a hung child, long enough for a busy shared machine)."""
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


def test_training_job_progress_moves_per_take_and_reaches_one(two_takes):
    output = temp_dir() / "job-model.npz"
    job = TrainingJob(two_takes, "knn", {}, output, seed=3)
    job.start()
    seen = watch(job)
    fractions = [fraction for _, fraction, _ in seen]
    assert fractions == sorted(fractions) and seen[-1] == (True, 1.0, "done")
    assert (False, READ_SHARE / 2, f"reading data: 1/2 takes ({two_takes[0].name})") in seen
    assert seen[0][:2] == (False, 0.0) and seen[0][2].startswith("reading data")
    assert job.error is None
    package = load_model(output)
    assert package.method == "knn" and package.metadata["database_seed"] == 3
    assert package.metadata["takes"] == [path.name.split(".")[0] for path in two_takes]
    assert package.metadata["database"] == str(two_takes[0].parent)


def run_modal(operator_class, context):
    """Drive a Train operator's modal() with TIMER events (2 ms apart) until it finishes ->
    the Model panel's (progress, status) seen, in order, and the operator's reports."""
    reports = []
    operator = SimpleNamespace(report=lambda kind, text: reports.append((kind, text)),
                               _job=runtime.state.training)
    operator._timer = context.window_manager.event_timer_add(1.0, window=context.window)
    state = runtime.state
    seen = [(state.training_progress, state.model_status)]
    deadline = time.monotonic() + 600.0  # a hung child's guard (a busy machine trains slowly)
    while True:
        finished = operator_class.modal(operator, context, SimpleNamespace(type='TIMER'))
        if seen[-1] != (state.training_progress, state.model_status):
            seen.append((state.training_progress, state.model_status))
        if finished == {'FINISHED'}:
            break
        assert finished == {'PASS_THROUGH'} and time.monotonic() < deadline
        time.sleep(0.002)
    assert operator._timer is None
    return seen, reports


def test_train_operator_shows_per_take_progress_and_loads_the_model(registered, two_takes):
    folder = temp_dir() / "two-takes"
    folder.mkdir(exist_ok=True)
    for path in two_takes:
        shutil.copy(path, folder / path.name)
    model = registered.model
    model.train_input = str(folder)
    model.method = 'knn'
    output = temp_dir() / "panel-model.npz"
    model_operators.start_training(bpy.context, str(output))
    assert runtime.state.training is not None
    assert not model_operators.MOCAP_OT_train_model.poll(bpy.context)
    seen, reports = run_modal(model_operators.MOCAP_OT_train_model, bpy.context)
    progress = [fraction for fraction, _ in seen]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    assert any(status.startswith("training: reading data: 1/2 takes") and
               fraction == pytest.approx(READ_SHARE / 2) for fraction, status in seen)
    assert runtime.state.training is None and model_operators.MOCAP_OT_train_model.poll(
        bpy.context)
    status = runtime.state.model_status
    assert model.filepath == str(output) and status == "knn model, 21 joints, 8 sensors"
    assert reports == [({'INFO'}, status)]
    assert len(registered.source.sensors) == 8


def test_train_default_model_trains_the_default_method_on_the_embedded_takes(
        registered, two_takes, monkeypatch):
    assert DEFAULT_METHOD == METHOD_ITEMS[0][0] and registered.model.method == DEFAULT_METHOD
    default_path = model_operators.default_model_path(registered.model)
    assert default_path.name == model_operators.DEFAULT_MODEL_FILE
    assert default_path.parent.is_dir() and default_path.parent.name == "lowcost_mocap"

    monkeypatch.setattr(model_operators, "default_takes", lambda: two_takes)  # tiny "embedded" data
    output = temp_dir() / "default" / "model.npz"
    registered.model.default_output = str(output)
    job = model_operators.default_training_job(bpy.context)
    assert job.inputs == two_takes and job.method == DEFAULT_METHOD and job.params == {}
    model_operators.start_job(bpy.context, job)
    drawn = []
    recorder = SimpleNamespace(prop=lambda *a, **k: None, label=lambda **k: drawn.append(k),
                               operator=lambda idname, **k: drawn.append(idname),
                               progress=lambda **k: drawn.append(("progress", k["factor"])))
    recorder.box = recorder.column = recorder.row = recorder.split = lambda *a, **k: recorder
    panels.VIEW3D_PT_mocap_model.draw(SimpleNamespace(layout=recorder), bpy.context)
    assert "mocap.train_default_model" in drawn and ("progress", 0.0) in drawn
    assert f"{DEFAULT_METHOD} on the embedded CMU takes" in [d.get("text") for d in drawn
                                                            if isinstance(d, dict)]

    seen, reports = run_modal(model_operators.MOCAP_OT_train_default_model, bpy.context)
    assert seen[-1][0] == pytest.approx(1.0) and reports[0][0] == {'INFO'}
    assert registered.model.filepath == str(output)
    assert load_model(output).method == DEFAULT_METHOD
    assert runtime.state.model_status.startswith(f"{DEFAULT_METHOD} model, ")


@pytest.fixture
def no_bpy_in_the_child(monkeypatch):
    """A ``bpy`` on the child's path that fails to import: a child importing bpy fails."""
    folder = temp_dir() / "poisoned-bpy"
    folder.mkdir(exist_ok=True)
    (folder / "bpy.py").write_text("raise ImportError('the training child imported bpy')\n")
    monkeypatch.syspath_prepend(str(folder))


def test_a_child_process_trains_lle_end_to_end_without_bpy(two_takes, no_bpy_in_the_child):
    output = temp_dir() / "child-lle.npz"
    job = TrainingJob(two_takes, "lle", {"n_clusters": 2}, output, seed=5)
    job.start()
    assert job.process.pid != os.getpid() and job.process.args[0] == sys.executable
    seen = watch(job)
    assert job.error is None and not job.cancelled and job.process.returncode == 0
    fractions = [fraction for _, fraction, _ in seen]
    assert fractions == sorted(fractions) and seen[-1] == (True, 1.0, "done")
    assert (False, READ_SHARE, "fitting the model (lle)") in seen
    package = load_model(output)
    assert package.method == "lle" and package.model.n_clusters == 2
    assert package.metadata["database_seed"] == 5


def test_an_error_in_the_child_is_one_line_and_writes_nothing(registered):
    not_a_database = temp_dir() / "not-a-database.npz"
    not_a_database.write_text("these are not arrays\n")
    output = temp_dir() / "never-written.npz"
    registered.model.train_input = str(not_a_database)
    registered.model.method = 'knn'
    model_operators.start_training(bpy.context, str(output))
    job = runtime.state.training
    seen, reports = run_modal(model_operators.MOCAP_OT_train_model, bpy.context)
    assert job.process.returncode == 2 and str(not_a_database) in job.error
    assert "\n" not in job.error and "Traceback" not in job.error
    status = runtime.state.model_status
    assert status == f"training failed: {job.error}" and reports == [({'ERROR'}, status)]
    assert not output.exists() and runtime.state.training is None


def partial_files(folder):
    return sorted(folder.glob(f"*{PARTIAL_SUFFIX}"))


def started_reading(job):
    """Wait until the child has read its first take."""
    deadline = time.monotonic() + 60.0
    while job.takes[0] < 1:
        assert not job.finished and time.monotonic() < deadline, job.error
        time.sleep(0.01)


def ended(process):
    """True when ``process`` (a Popen) has ended and no process of its id runs any more."""
    if process.poll() is None:
        return False
    try:
        os.kill(process.pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_cancel_training_stops_the_child_and_keeps_the_old_model(registered, cmu_dir):
    folder = temp_dir() / "cancelled"
    folder.mkdir(exist_ok=True)
    output = folder / "model.npz"
    output.write_bytes(b"the model trained before")
    registered.model.train_input = str(cmu_dir)
    registered.model.method = 'knn'
    model_operators.start_training(bpy.context, str(output))
    job = runtime.state.training
    started_reading(job)
    assert bpy.ops.mocap.train_cancel() == {'FINISHED'}
    assert ended(job.process) and job.finished and job.cancelled and job.error == "cancelled"
    assert job.process.returncode == 130  # stopped by itself (STOPPED_STATUS), not killed
    assert runtime.state.training is None and runtime.state.model_status == "training cancelled"
    assert output.read_bytes() == b"the model trained before" and partial_files(folder) == []
    assert not bpy.ops.mocap.train_cancel.poll()
    follower = SimpleNamespace(_job=job, _timer=bpy.context.window_manager.event_timer_add(
        1.0, window=bpy.context.window))  # the Train operator that started it
    result = model_operators.MOCAP_OT_train_model.modal(follower, bpy.context,
                                                        SimpleNamespace(type='TIMER'))
    assert result == {'CANCELLED'} and follower._timer is None


#: ``guided`` parameters whose networks train for minutes: a cancel reaches them mid-fit.
LONG_FIT = {"members": 1, "epochs": 1000}


def fitting(job):
    """Wait until the child is fitting, and a moment more (its networks are training)."""
    deadline = time.monotonic() + 60.0
    while job.stage != "fitting the model":
        assert not job.finished and time.monotonic() < deadline, job.error
        time.sleep(0.01)
    time.sleep(1.0)


def test_cancel_stops_the_child_while_its_networks_train(two_takes):
    """scikit-learn's networks catch KeyboardInterrupt and end their fit early: a cancel must
    still end the child, by itself, without a model."""
    output = temp_dir() / "cancelled-mid-fit.npz"
    job = TrainingJob(two_takes, "guided", LONG_FIT, output)
    job.start()
    fitting(job)
    job.cancel()
    assert ended(job.process) and job.process.returncode == 130 and job.error == "cancelled"
    assert not output.exists() and partial_files(output.parent) == []


def test_a_file_load_and_unregister_stop_the_child(registered, cmu_dir):
    from lowcost_mocap.addon.operators import live as live_operators

    output = temp_dir() / "stopped" / "model.npz"
    registered.model.train_input = str(cmu_dir)
    registered.model.method = 'knn'
    model_operators.start_training(bpy.context, str(output))
    job = runtime.state.training
    started_reading(job)
    live_operators.file_loading_handler()
    assert ended(job.process) and runtime.state.training is None
    assert runtime.state.model_status == "training cancelled: another file was opened"
    model_operators.start_training(bpy.context, str(output))
    job = runtime.state.training
    started_reading(job)
    addon.unregister()
    assert ended(job.process) and runtime.state.training is None
    addon.register()
    assert not output.exists() and partial_files(output.parent) == []
