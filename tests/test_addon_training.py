"""Training from the Model panel: each method's own parameter fields, the Train operators polled
by a timer (never a modal operator: Blender autosaves meanwhile), Train Default Model saying how
long it takes before it starts, its progress and elapsed time, its one-line error, Cancel
Training, a file load and unregister stopping the child. (The job itself, without Blender:
test_training_progress.py.)"""

import os
import shutil
import time
from types import SimpleNamespace

import pytest

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import registered  # noqa: F401  (fixture)
from addon_support import PanelRecorder, import_addon, shortest_takes, temp_dir

addon = import_addon()
import bpy  # noqa: E402

from lowcost_mocap.addon import panels, runtime  # noqa: E402
from lowcost_mocap.addon.operators import model as model_operators  # noqa: E402
from lowcost_mocap.addon.properties import DEFAULT_METHOD, METHOD_ITEMS  # noqa: E402
from lowcost_mocap.mocap_core import (METHODS, create_model, load_model,  # noqa: E402
                                      none_toggle)
from lowcost_mocap.mocap_core.fileio import PARTIAL_SUFFIX  # noqa: E402


@pytest.fixture(scope="module")
def two_takes():
    """The 2 shortest embedded takes (about 65 frames each at 60 Hz)."""
    return shortest_takes(2)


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
    panels.draw_training(recorder, bpy.context, model)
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
    panels.draw_training(recorder, bpy.context, model)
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


def run_timer(job, scene_name="Scene"):
    """Call the training's timer function (timers never fire in background mode) every 2 ms
    until it stops -> the Model panel's (progress, status) seen, in order."""
    state = runtime.state
    seen = [(state.training_progress, state.model_status)]
    deadline = time.monotonic() + 600.0  # a hang guard (a busy machine is slow)
    while model_operators.poll_training(job, scene_name) is not None:
        if seen[-1] != (state.training_progress, state.model_status):
            seen.append((state.training_progress, state.model_status))
        assert time.monotonic() < deadline, seen
        time.sleep(0.002)
    seen.append((state.training_progress, state.model_status))
    return seen


def test_train_operator_shows_per_take_progress_and_loads_the_model(registered, two_takes):
    folder = temp_dir() / "two-takes"
    folder.mkdir(exist_ok=True)
    for path in two_takes:
        shutil.copy(path, folder / path.name)
    model = registered.model
    model.train_input = str(folder)
    model.method = 'knn'
    output = temp_dir() / "panel-model.npz"
    assert bpy.ops.lowcost_mocap.train_model(filepath=str(output)) == {'FINISHED'}
    job = runtime.state.training
    assert job is not None and any(bpy.app.timers.is_registered(timer)  # polled by a timer
                                   for timer in runtime.state._timers)
    assert not model_operators.LOWCOST_MOCAP_OT_train_model.poll(bpy.context)
    seen = run_timer(job)
    progress = [fraction for fraction, _ in seen]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    assert any(status.startswith("training: reading data: 1/2 takes") and
               fraction == pytest.approx(0.3 / 2) for fraction, status in seen)
    assert runtime.state.training is None and model_operators.LOWCOST_MOCAP_OT_train_model.poll(
        bpy.context)
    status = runtime.state.model_status
    assert model.filepath == str(output)
    assert status.startswith("knn model, 21 joints, 8 sensors (trained in ")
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
    runtime.state.training_estimate_s = 1234.0  # as Train Default Model's dialog measured it
    model_operators.start_job(bpy.context, job)
    recorder = PanelRecorder()
    registered.model.show_training = True  # the Training subpanel opened
    panels.VIEW3D_PT_mocap_model.draw(SimpleNamespace(layout=recorder), bpy.context)
    assert "lowcost_mocap.train_default_model" in recorder.drawn
    assert "lowcost_mocap.train_cancel" in recorder.drawn and "progress" in recorder.drawn
    assert any(label.endswith(" of about 21 min") for label in recorder.labels)  # progress bar
    assert "Takes about 21 min on this computer" in recorder.labels
    assert f"{DEFAULT_METHOD} on the embedded CMU takes" in recorder.labels
    seen = run_timer(job)
    assert seen[-1][0] == pytest.approx(1.0)
    assert registered.model.filepath == str(output)
    assert load_model(output).method == DEFAULT_METHOD
    assert runtime.state.model_status.startswith(f"{DEFAULT_METHOD} model, ")


def test_an_error_in_the_child_is_one_line_and_writes_nothing(registered):
    not_a_database = temp_dir() / "not-a-database.npz"
    not_a_database.write_text("these are not arrays\n")
    output = temp_dir() / "never-written.npz"
    registered.model.train_input = str(not_a_database)
    registered.model.method = 'knn'
    model_operators.start_job(bpy.context, model_operators.panel_training_job(
        bpy.context, str(output)))
    job = runtime.state.training
    run_timer(job)
    assert job.process.returncode == 2 and str(not_a_database) in job.error
    assert "\n" not in job.error and "Traceback" not in job.error
    assert runtime.state.model_status == f"training failed: {job.error}"
    assert not output.exists() and runtime.state.training is None


def partial_files(folder):
    return sorted(folder.glob(f"*{PARTIAL_SUFFIX}"))


def started_reading(job):
    """Wait until the child has read its first take."""
    deadline = time.monotonic() + 600.0  # a hang guard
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
    model_operators.start_job(bpy.context, model_operators.panel_training_job(
        bpy.context, str(output)))
    job = runtime.state.training
    started_reading(job)
    assert bpy.ops.lowcost_mocap.train_cancel() == {'FINISHED'}
    assert ended(job.process) and job.finished and job.cancelled and job.error == "cancelled"
    assert job.process.returncode == 130  # stopped by itself (STOPPED_STATUS), not killed
    assert runtime.state.training is None and runtime.state.model_status == "training cancelled"
    assert output.read_bytes() == b"the model trained before" and partial_files(folder) == []
    assert not bpy.ops.lowcost_mocap.train_cancel.poll()
    assert model_operators.poll_training(job, "Scene") is None  # its timer stops


def test_a_file_load_and_unregister_stop_the_child(registered, cmu_dir):
    from lowcost_mocap.addon.operators import live as live_operators

    output = temp_dir() / "stopped" / "model.npz"
    registered.model.train_input = str(cmu_dir)
    registered.model.method = 'knn'
    model_operators.start_job(bpy.context, model_operators.panel_training_job(
        bpy.context, str(output)))
    job = runtime.state.training
    started_reading(job)
    live_operators.file_loading_handler()
    assert ended(job.process) and runtime.state.training is None
    assert runtime.state.model_status == "training cancelled: another file was opened"
    model_operators.start_job(bpy.context, model_operators.panel_training_job(
        bpy.context, str(output)))
    job = runtime.state.training
    started_reading(job)
    addon.unregister()
    assert ended(job.process) and runtime.state.training is None
    addon.register()
    assert not output.exists() and partial_files(output.parent) == []
