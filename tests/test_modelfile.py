"""Model files: the file's layout and every error path (the round trip and numpy-only loading of
every method are in ``test_methods.py``)."""

import json
import zipfile

import numpy as np
import pytest
from model_data import rewrite_model_file as rewrite
from model_data import synthetic_data

from mocap_core import SensorLayout
from mocap_core.errors import ModelFileError
from mocap_core.methods.data import ModelContext, TrainingData
from mocap_core.methods.registry import METHODS, create_model
from mocap_core.modelfile import FORMAT, VERSION, ModelPackage, load_model, save_model
from mocap_core.skeleton import Skeleton

JOINTS = ["Hips", "Spine", "Neck", "Head"]
SMALL_PARAMS = {"lle": {"n_clusters": 2, "rbf_centers": 30, "n_neighbors": 8}, "mean": {}}


def small_skeleton():
    offsets = np.array([[0.0, 1.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.3, 0.0], [0.0, 0.1, 0.0],
                        [0.2, 0.3, 0.0]])
    return Skeleton(JOINTS + ["LeftArm"], [-1, 0, 1, 2, 1], offsets, {3: [0.0, 0.15, 0.0]})


@pytest.fixture(scope="module")
def data():
    return synthetic_data(n_frames=300, n_joints=4, n_sensors=8, seed=11)


def package_of(method, data):
    c, q = data
    layout = SensorLayout.default()
    context = ModelContext(JOINTS, layout.names, [spec.bone for spec in layout.sensors], 60.0)
    model = create_model(method, **SMALL_PARAMS[method]).fit(
        TrainingData.checked(c, q, None, context))
    return ModelPackage(model=model, skeleton=small_skeleton(), joint_names=list(JOINTS),
                        layout=layout, fps=60.0,
                        rest_root_position=np.array([0.1, 0.95, -0.2]),
                        metadata={"frames": len(c), "takes": ["synthetic"], "seed": 0})


@pytest.fixture(scope="module")
def lle_file(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("models") / "lle.npz"
    save_model(path, package_of("lle", data))
    return path


def test_methods_and_create_model():
    assert set(METHODS) >= {"lle", "pca", "knn", "mean", "match", "wknn", "parts"}
    assert create_model("pca").embedding == "pca" and create_model("lle").embedding == "lle"
    assert create_model("knn", n_neighbors=4).get_params()["n_neighbors"] == 4
    with pytest.raises(ValueError, match="unknown method"):
        create_model("magic")
    with pytest.raises(ValueError, match="fixes embedding='pca'"):
        create_model("pca", embedding="lle")


def test_file_layout(lle_file):
    with np.load(lle_file, allow_pickle=False) as npz:
        assert str(npz["format"]) == FORMAT and int(npz["version"]) == VERSION
        meta = json.loads(str(npz["meta"]))
        assert meta["method"] == "lle" and meta["params"]["n_clusters"] == 2
        assert meta["joint_names"] == JOINTS and meta["skeleton_names"][-1] == "LeftArm"
        layout = SensorLayout.from_json(json.dumps(meta["layout"]))
        assert layout.names == SensorLayout.default().names
        assert meta["training"]["frames"] == 300
        assert "model/rbf_centers" in npz.files and "skeleton/parents" in npz.files
        assert all(npz[key].dtype != object for key in npz.files)


def test_save_replaces_an_existing_file_atomically(tmp_path, data):
    path = tmp_path / "model.npz"
    path.write_bytes(b"old contents")
    save_model(path, package_of("mean", data))
    assert load_model(path).method == "mean"
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]


def error_of(path, layout=None):
    with pytest.raises(ModelFileError) as info:
        load_model(path, layout=layout)
    message = str(info.value)
    assert str(path) in message
    return message


def test_missing_file(tmp_path):
    assert "no such file" in error_of(tmp_path / "absent.npz")


def test_truncated_file(tmp_path, lle_file):
    data = lle_file.read_bytes()
    path = tmp_path / "truncated.npz"
    path.write_bytes(data[: len(data) // 2])
    assert "damaged or truncated" in error_of(path)


def test_damaged_member(tmp_path, lle_file):
    path = tmp_path / "damaged.npz"
    data = bytearray(lle_file.read_bytes())
    with zipfile.ZipFile(lle_file) as archive:
        info = archive.getinfo("model/rbf_weights.npy")
    start = info.header_offset + 30 + len(info.filename) + 200
    data[start:start + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))
    message = error_of(path)
    assert "damaged" in message and "model/rbf_weights" in message


def test_not_an_npz_or_not_ours(tmp_path, lle_file):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    assert "model file" in error_of(text)
    npy = tmp_path / "array.npz"
    np.save(npy.with_suffix(".npy"), np.zeros(3))
    npy.write_bytes(npy.with_suffix(".npy").read_bytes())
    assert "not an .npz" in error_of(npy)
    database_like = rewrite(lle_file, tmp_path / "db.npz", {"format": np.array("mocap-database")})
    assert "field 'format'" in error_of(database_like)
    no_format = rewrite(lle_file, tmp_path / "noformat.npz", drop=("format",))
    assert "field 'format'" in error_of(no_format)


def test_pickled_field_is_refused(tmp_path, lle_file):
    path = tmp_path / "pickled.npz"
    with np.load(lle_file, allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files}
    arrays["model/extra"] = np.array([{"a": 1}], dtype=object)
    np.savez(path, **arrays)
    assert "pickle" in error_of(path)


def test_newer_version(tmp_path, lle_file):
    path = rewrite(lle_file, tmp_path / "v2.npz", {"version": np.array(VERSION + 1)})
    message = error_of(path)
    assert "field 'version'" in message and "newer" in message
    bad = rewrite(lle_file, tmp_path / "vtext.npz", {"version": np.array("one")})
    assert "field 'version'" in error_of(bad)


def test_unknown_method(tmp_path, lle_file):
    path = rewrite(lle_file, tmp_path / "method.npz",
                   meta_change=lambda meta: meta.update(method="telepathy"))
    message = error_of(path)
    assert "field 'method'" in message and "telepathy" in message


def test_bad_meta(tmp_path, lle_file):
    path = rewrite(lle_file, tmp_path / "meta.npz", {"meta": np.array("{not json")})
    assert "field 'meta'" in error_of(path)
    no_joints = rewrite(lle_file, tmp_path / "nojoints.npz",
                        meta_change=lambda meta: meta.pop("joint_names"))
    assert "meta.joint_names" in error_of(no_joints)
    bad_layout = rewrite(lle_file, tmp_path / "layout.npz",
                         meta_change=lambda meta: meta.update(layout={"sensors": "x"}))
    assert "meta.layout" in error_of(bad_layout)
    wrong_params = rewrite(lle_file, tmp_path / "params.npz",
                           meta_change=lambda meta: meta["params"].update(colour="red"))
    assert "field 'model'" in error_of(wrong_params)
    other_joint = rewrite(lle_file, tmp_path / "joint.npz",
                          meta_change=lambda meta: meta.update(
                              joint_names=["Hips", "Spine", "Neck", "Tail"]))
    assert "field 'joint_names'" in error_of(other_joint)


def test_missing_and_inconsistent_arrays(tmp_path, lle_file):
    missing = rewrite(lle_file, tmp_path / "missing.npz", drop=("model/rbf_weights",))
    assert "field 'model/rbf_weights': missing" in error_of(missing)
    no_parents = rewrite(lle_file, tmp_path / "noparents.npz", drop=("skeleton/parents",))
    assert "field 'skeleton/parents' missing" in error_of(no_parents)
    no_rest = rewrite(lle_file, tmp_path / "norest.npz", drop=("rest_root_position",))
    assert "field 'rest_root_position' missing" in error_of(no_rest)
    with np.load(lle_file, allow_pickle=False) as npz:
        weights = npz["model/rbf_weights"]
    wrong_shape = rewrite(lle_file, tmp_path / "shape.npz",
                          {"model/rbf_weights": weights[:, :-4]})
    assert "rbf_weights" in error_of(wrong_shape)
    nan = weights.copy()
    nan[0, 0] = np.nan
    not_finite = rewrite(lle_file, tmp_path / "nan.npz", {"model/rbf_weights": nan})
    assert "non-finite" in error_of(not_finite)
    bad_tree = rewrite(lle_file, tmp_path / "tree.npz",
                       {"skeleton/parents": np.array([-1, 0, 5, 2, 1])})
    assert "skeleton/parents" in error_of(bad_tree)


def test_layout_mismatch(lle_file):
    default = SensorLayout.default()
    assert load_model(lle_file, layout=default).layout.names == default.names
    reordered = SensorLayout([default.sensors[i] for i in (1, 0, 2, 3, 4, 5, 6, 7)])
    message = error_of(lle_file, layout=reordered)
    assert "field 'layout'" in message and "left_forearm" in message
    fewer = SensorLayout(default.sensors[:6])
    assert "field 'layout'" in error_of(lle_file, layout=fewer)
