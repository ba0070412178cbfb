"""Every registered method, generated from the registry: declared parameters, fit on a real
database, the save/load round trip, numpy-only loading and synthesis, the not-fitted error, the
``train`` options, and crafted model files refused before anything is allocated."""

import argparse
import json
import subprocess
import sys
import threading

import numpy as np
import pytest

from mocap_core import METHODS, build_database, fit_package, load_model, save_model
from mocap_core.cli import build_parser
from mocap_core.commands.model import training_params
from mocap_core.data import cmu_index
from mocap_core.errors import MocapError, ModelFileError
from mocap_core.methods.estimator import Estimator, NotFittedError
from mocap_core.methods.params import Param
from mocap_core.methods.synthesis import TERMS_BLOCK, term_blocks
from model_data import rewrite_model_file as rewrite

#: A few short embedded takes of several actions: a small, real training database.
TRAIN_TAKES = ("02_01", "07_01", "09_01", "02_04")


@pytest.fixture(scope="module")
def database():
    by_clip = {info.clip_id: info.path for info in cmu_index()}
    return build_database([by_clip[clip] for clip in TRAIN_TAKES], progress=False)


@pytest.fixture(scope="module")
def trained(database):
    """``{method: ModelPackage}``: every registered method trained with its defaults."""
    return {method: fit_package(method, database, source="test") for method in METHODS}


@pytest.fixture(scope="module")
def model_files(trained, tmp_path_factory):
    """``{method: model file}`` of :func:`trained`."""
    folder = tmp_path_factory.mktemp("methods")
    files = {}
    for method, package in trained.items():
        files[method] = folder / f"{method}.npz"
        save_model(files[method], package)
    return files


@pytest.mark.parametrize("method", list(METHODS))
def test_every_constructor_parameter_is_declared(method):
    spec = METHODS[method]
    assert issubclass(spec.model, Estimator)
    assert set(spec.model.params) == set(spec.model.param_names())
    assert all(isinstance(p, Param) and p.help for p in spec.model.params.values())
    defaults = spec.model.defaults()
    for name, param in spec.model.params.items():
        param.validate(name, defaults[name])  # the defaults are inside their bounds
    for option in spec.options():
        assert option.name not in spec.fixed
        assert option.param.kind in (int, float, str)  # what the CLI and the panel can show
        if option.param.kind is int and option.param.optional:
            assert option.param.low >= 1  # the panel shows None as 0
    assert METHODS[method].describes(spec.create())


def test_a_flag_shared_by_methods_has_one_kind():
    kinds = {}
    for spec in METHODS.values():
        for option in spec.options():
            kinds.setdefault(option.flag, set()).add(option.param.kind)
    assert all(len(found) == 1 for found in kinds.values()), kinds


@pytest.mark.parametrize("method", list(METHODS))
def test_round_trip_is_bit_for_bit(method, trained, model_files, database):
    frames = database.c[database.take_slice(1)]
    trained = trained[method]
    loaded = load_model(model_files[method], layout=database.layout)
    assert loaded.method == method
    assert loaded.model.get_params() == json.loads(json.dumps(trained.model.get_params()))
    assert loaded.model.context == trained.model.context
    np.testing.assert_array_equal(loaded.model.predict(frames), trained.model.predict(frames))
    np.testing.assert_array_equal(loaded.model.synthesizer().run(frames),
                                  trained.model.synthesizer().run(frames))
    saved, restored = trained.model.to_arrays(), loaded.model.to_arrays()
    assert saved.keys() == restored.keys()
    for name, value in saved.items():
        np.testing.assert_array_equal(value, restored[name], err_msg=name)


def test_loading_and_synthesis_need_numpy_only(model_files, database, tmp_path):
    """Every method's model file loads and synthesizes with scipy and scikit-learn missing."""
    frames_path = tmp_path / "frames.npy"
    np.save(frames_path, database.c[:40])
    script = (
        "import sys\n"
        "sys.modules['scipy'] = None\n"
        "sys.modules['sklearn'] = None\n"
        "import numpy as np\n"
        "from mocap_core import load_model\n"
        f"frames = np.load({str(frames_path)!r})\n"
        "for path in sys.argv[1:]:\n"
        "    package = load_model(path)\n"
        "    synth = package.model.synthesizer()\n"
        "    out = synth.run(frames)\n"
        "    step = synth.step(frames[0])\n"
        "    package.model.predict(frames)\n"
        "    width = 4 * len(package.joint_names)\n"
        "    assert out.shape == (40, width) and step.shape == (width,), path\n"
        "    print(package.method)\n"
    )
    result = subprocess.run([sys.executable, "-c", script, *map(str, model_files.values())],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == list(METHODS)


def test_importing_the_package_and_its_api_is_numpy_only():
    script = (
        "import sys\n"
        "import mocap_core\n"
        "assert set(sys.modules) & {'mocap_core.bvh', 'numpy'} == set(), 'import is lazy'\n"
        "for name in mocap_core.__all__:\n"
        "    getattr(mocap_core, name)\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'sklearn'))\n"
        "assert not heavy, heavy\n"
        "print(len(mocap_core.__all__))\n"
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert int(result.stdout) >= 20


@pytest.mark.parametrize("method", list(METHODS))
def test_a_model_used_before_fit_says_so(method):
    model = METHODS[method].create()
    with pytest.raises(NotFittedError, match="not fitted yet: call fit"):
        model.predict(np.zeros((1, 24)))
    with pytest.raises(NotFittedError):
        model.synthesizer()
    with pytest.raises(NotFittedError):
        model.to_arrays()


def _train_args(*argv):
    return build_parser().parse_args(["train", "db.npz", "-o", "m.npz", *argv])


@pytest.mark.parametrize("method", list(METHODS))
def test_train_takes_each_methods_own_options_and_refuses_the_others(method):
    spec = METHODS[method]
    own = {option.flag for option in spec.options()}
    given = []
    for option in spec.options():
        value = option.default if option.default is not None else 2
        given += [f"--{option.flag}", str(value)]
    params = training_params(method, _train_args("--method", method, *given))
    expected = {o.name: (o.default if o.default is not None else 2) for o in spec.options()}
    if "random_state" in spec.model.params:
        expected["random_state"] = 0
    assert params == expected
    others = {option.flag: option for other in METHODS.values() for option in other.options()}
    for flag, option in others.items():
        if flag in own:
            continue
        value = option.default if option.default is not None else 2
        with pytest.raises(MocapError, match=f"--{flag} does not apply to --method {method}"):
            training_params(method, _train_args("--method", method, f"--{flag}", str(value)))


def test_train_help_lists_every_method_and_option(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for spec in METHODS.values():
        assert spec.name in text
        for option in spec.options():
            assert f"--{option.flag}" in text


def test_train_refuses_a_value_outside_the_bounds():
    with pytest.raises(MocapError,
                       match=r"train: --lead: parameter 'lead': 1000000000.0 is outside 0 .. 10 s"):
        training_params("match", _train_args("--method", "match", "--lead", "1e9"))
    with pytest.raises(MocapError, match="--neighbors: parameter 'n_neighbors': 0 is outside"):
        training_params("knn", _train_args("--method", "knn", "--neighbors", "0"))
    with pytest.raises(MocapError, match="--weights: parameter 'weights': 'far' is not one of"):
        training_params("knn", _train_args("--method", "knn", "--weights", "far"))
    assert isinstance(_train_args("--method", "knn"), argparse.Namespace)


# ------------------------------------------------------------------- crafted model files

def refusal(path):
    """The one-line ModelFileError of loading ``path``."""
    with pytest.raises(ModelFileError) as info:
        load_model(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    return message


def _set_param(name, value):
    """A meta change setting the parameter ``name`` to ``value``."""
    return lambda meta: meta["params"].update({name: value})


@pytest.mark.parametrize("method, name, value", [
    ("match", "lead", 1e12), ("match", "smoothing_passes", 10**9),
    ("match", "n_components", 10**12), ("match", "horizon", 1e9), ("lle", "n_components", 10**9),
    ("knn", "n_neighbors", 0), ("wknn", "n_neighbors", 0), ("lle", "top_k", 10**10),
    ("wknn", "window", 1e9), ("lle", "landmarks", 10**11), ("match", "lead", -1.0),
    ("match", "lead", "soon"), ("knn", "weights", "psychic"),
])  # fmt: skip
def test_parameters_outside_their_bounds_are_refused(method, name, value, model_files,
                                                      tmp_path):
    path = rewrite(model_files[method], tmp_path / "crafted.npz",
                   meta_change=_set_param(name, value))
    assert f"field 'meta.params.{name}'" in refusal(path)


def test_a_parts_models_nested_parameters_are_checked(model_files, tmp_path):
    for key in ("body_params", "limb_params"):
        path = rewrite(model_files["parts"], tmp_path / f"{key}.npz",
                       meta_change=_set_param(key, {"lead": 1e12, "smoothing_passes": 10**9}))
        assert f"field 'meta.params.{key}'" in refusal(path)
    unknown = rewrite(model_files["parts"], tmp_path / "limbs.npz",
                      meta_change=_set_param("limbs", ["tentacles"]))
    assert "field 'meta.params.limbs'" in refusal(unknown)


def test_crafted_arrays_are_refused(model_files, tmp_path):
    with np.load(model_files["match"], allow_pickle=False) as npz:
        q, take_lengths = npz["model/q"], npz["model/take_lengths"]
        scale = npz["model/c_scale"]
    zero_quaternion = q.copy()
    zero_quaternion[5, 4:8] = 0.0
    path = rewrite(model_files["match"], tmp_path / "zero.npz", {"model/q": zero_quaternion})
    assert "field 'model/q': quaternion" in refusal(path)
    zero_scale = scale.copy()
    zero_scale[3] = 0.0
    path = rewrite(model_files["match"], tmp_path / "scale.npz", {"model/c_scale": zero_scale})
    assert "field 'model/c_scale': has values <= 0" in refusal(path)
    for bad in (take_lengths[0] + 5, 0):
        lengths = take_lengths.copy()
        lengths[0] = bad
        path = rewrite(model_files["match"], tmp_path / "lengths.npz",
                       {"model/take_lengths": lengths})
        assert "field 'model/take_lengths'" in refusal(path)
    path = rewrite(model_files["parts"], tmp_path / "parts-lengths.npz",
                   {"model/take_lengths": take_lengths[:2]})
    assert "field 'model/take_lengths'" in refusal(path)
    path = rewrite(model_files["parts"], tmp_path / "parts-q.npz",
                   {"model/limb0.q": np.zeros((3, 32), dtype=np.float32)})
    assert "field 'model/limb0.q'" in refusal(path)
    with np.load(model_files["lle"], allow_pickle=False) as npz:
        counts = npz["model/rbf_counts"]
    path = rewrite(model_files["lle"], tmp_path / "counts.npz",
                   {"model/rbf_counts": counts + 1})
    assert "field 'model/rbf_counts'" in refusal(path)
    with np.load(model_files["mean"], allow_pickle=False) as npz:
        mean = npz["model/mean_pose"]
    path = rewrite(model_files["mean"], tmp_path / "mean.npz",
                   {"model/mean_pose": np.zeros_like(mean)})
    assert "field 'model/mean_pose'" in refusal(path)


@pytest.mark.parametrize("method", list(METHODS))
def test_offline_run_is_the_live_step_loop_bit_for_bit(method, trained, database):
    """``run`` batches what does not depend on the output so far; it must still give exactly
    what ``step`` gives frame after frame, also when run in pieces and after a reset."""
    check_run_equals_steps(trained[method].model, _realistic_frames(database))


def test_offline_run_of_the_indexed_matchers_is_the_live_step_loop(database):
    """The same through the inverted-list index (the embedded default's search)."""
    index = {"index_lists": 12, "index_probe": 3}
    for method, params in (("match", index), ("parts", {"body_params": index,
                                                        "limb_params": index})):
        model = fit_package(method, database, **params).model
        assert model.neighbour_index().backend == "lists" if method == "match" else \
            model.body_.neighbour_index().backend == "lists"
        check_run_equals_steps(model, _realistic_frames(database, dropout=True))


def _realistic_frames(database, dropout=False):
    """Two takes' readings, the second with noise (and with ``dropout`` a sensor not heard
    from, NaN, for a while: the matchers' features hold its last reading)."""
    first, second = database.c[database.take_slice(0)], database.c[database.take_slice(2)]
    noisy = second + np.random.default_rng(8).normal(scale=0.05, size=second.shape)
    if dropout:
        noisy[40:60, 3:6] = np.nan
    return np.concatenate([first, noisy.astype(np.float32)])


def check_run_equals_steps(model, frames):
    synthesizer = model.synthesizer()
    offline = synthesizer.run(frames)
    synthesizer.reset()
    live = np.array([synthesizer.step(frame) for frame in frames])
    np.testing.assert_array_equal(offline, live)
    synthesizer.reset()
    pieces = [synthesizer.run(frames[a:b]) for a, b in ((0, 1), (1, 38), (38, 200),
                                                        (200, len(frames)))]
    np.testing.assert_array_equal(np.concatenate(pieces), offline)
    check_chunked_run_equals(synthesizer, frames, offline)


def check_chunked_run_equals(synthesizer, frames, offline):
    """``run_chunks`` in chunks of 37 frames gives ``offline`` chunk by chunk (the terms in
    blocks of 37, 74, 148 ... frames); a synthesizer that offloads computes its offloaded terms
    in another thread, block by block in order."""
    threads, offload = [], synthesizer.offload

    def recorded(part):
        threads.append((threading.current_thread() is threading.main_thread(), len(part)))
        return offload(part)
    synthesizer.offload = recorded
    synthesizer.reset()
    chunks = list(synthesizer.run_chunks(frames, 37))
    del synthesizer.offload
    assert [start for start, _ in chunks] == list(range(0, len(frames), 37))
    np.testing.assert_array_equal(np.concatenate([poses for _, poses in chunks]), offline)
    blocks = term_blocks(len(frames), 37)
    assert len(blocks) >= 3  # blocks of three sizes
    expected = [(False, stop - start) for start, stop in blocks] if synthesizer.offloads else []
    assert threads == expected
    with pytest.raises(ValueError, match="chunk must be at least 1"):
        next(synthesizer.run_chunks(frames, 0))


@pytest.mark.parametrize("n, chunk", [(0, 5), (1, 256), (256, 256), (10_000, 256),
                                      (10_000, 1000), (9_999, 37), (5_000, 3_000)])
def test_term_blocks_tile_the_frames_in_whole_chunks_growing_to_the_largest_block(n, chunk):
    blocks = term_blocks(n, chunk)
    bounds = [0] + [stop for _, stop in blocks]
    assert blocks == list(zip(bounds[:-1], bounds[1:])) and bounds[-1] == n
    sizes = [stop - start for start, stop in blocks]
    assert all(size > 0 for size in sizes) and all(size % chunk == 0 for size in sizes[:-1])
    largest = max(chunk, TERMS_BLOCK // chunk * chunk)
    assert sizes[:1] == ([min(chunk, n)] if n else [])
    assert all(b == min(2 * a, largest) for a, b in zip(sizes[:-2], sizes[1:-1]))
    assert max(sizes, default=0) <= largest


def test_an_older_model_file_asks_to_retrain(model_files, tmp_path):
    path = rewrite(model_files["knn"], tmp_path / "v1.npz", {"version": np.array(1)})
    message = refusal(path)
    assert "field 'version'" in message and "older release" in message and "retrain" in message
