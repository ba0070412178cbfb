"""Simulated copies of a database's readings: made by the database build (``build-db --copies``),
kept in the database file, the training data of ``guided`` beside the readings."""

import numpy as np
import pytest

from mocap_core import build_database, fit_package, load_database, load_model, save_model
from mocap_core.cli import main
from mocap_core.copies import copy_seed, simulate_copy
from mocap_core.errors import DatabaseError
from mocap_core.methods.data import TrainingData
from mocap_core.methods.guided import GuidedModel
from model_data import rewrite_model_file

TAKES = ("09_03.bvh", "09_02.bvh")  # runs, 129 and 131 frames at 120 Hz
SMALL = {"members": 1, "hidden": 8, "epochs": 1, "batch": 32}


@pytest.fixture(scope="module")
def database(cmu_dir):
    return build_database([cmu_dir / name for name in TAKES], progress=False, copies=2)


def test_each_copy_is_the_takes_poses_read_through_a_moved_strapping(database):
    assert database.copies.shape == (2,) + database.c.shape
    assert database.copies.dtype == np.float32
    for k in range(2):
        for i in range(database.n_takes):
            rows = database.take_slice(i)
            expected = simulate_copy(database.skeleton, database.joint_names, database.q[rows],
                                     database.root_position[rows], database.layout, database.fps,
                                     copy_seed(database.seed, k, i, database.n_takes), copy=k)
            np.testing.assert_array_equal(database.copies[k, rows], expected)
    # other readings than the database's own, of the same motion: about as strong
    assert not np.array_equal(database.copies[0], database.c)
    assert not np.array_equal(database.copies[0], database.copies[1])
    ratio = np.std(database.copies[0]) / np.std(database.c)
    assert 0.8 < ratio < 1.25


def test_copies_leave_the_rest_of_the_database_as_it_was(database, cmu_dir):
    plain = build_database([cmu_dir / name for name in TAKES], progress=False)
    assert plain.n_copies == 0 and plain.copies.shape == (0,) + plain.c.shape
    for field in ("c", "q", "root_position", "take"):
        np.testing.assert_array_equal(getattr(plain, field), getattr(database, field))
    assert database.metadata["simulation"]["copies"]["count"] == 2
    assert "copies" not in plain.metadata["simulation"]


def test_the_file_keeps_the_copies_and_a_database_without_them_stays_version_1(database,
                                                                               tmp_path):
    database.save(tmp_path / "copies.npz")
    loaded = load_database(tmp_path / "copies.npz")
    np.testing.assert_array_equal(loaded.copies, database.copies)
    with np.load(tmp_path / "copies.npz") as npz:
        assert int(npz["version"]) == 2
    database.select_takes([1]).save(tmp_path / "second.npz")
    second = load_database(tmp_path / "second.npz")
    np.testing.assert_array_equal(second.copies, database.copies[:, database.take_slice(1)])
    plain = load_database(tmp_path / "copies.npz")
    plain.copies = plain.copies[:0]
    plain.save(tmp_path / "plain.npz")
    with np.load(tmp_path / "plain.npz") as npz:
        assert int(npz["version"]) == 1 and "copies" not in npz.files
    assert load_database(tmp_path / "plain.npz").n_copies == 0


def _rewritten(source, target, copies):
    with np.load(source, allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files}
    arrays["copies"] = copies
    np.savez(target, **arrays)
    return target


@pytest.mark.parametrize("bad, message", [
    (lambda c: c[:, :-1], "field 'copies' has shape"),
    (lambda c: np.repeat(c[:1], 21, axis=0), "holds 21 copies, expected 1 to 20"),
    (lambda c: np.where(np.arange(c.size).reshape(c.shape) == 5, np.nan, c),
     "field 'copies' has non-finite values"),
    (lambda c: c * 2000.0, "field 'copies' has readings beyond"),
])
def test_damaged_copies_are_one_line_naming_the_field(database, tmp_path, bad, message):
    database.save(tmp_path / "good.npz")
    path = _rewritten(tmp_path / "good.npz", tmp_path / "bad.npz",
                      bad(database.copies).astype(np.float32))
    with pytest.raises(DatabaseError, match=message):
        load_database(path)


def test_guided_trains_on_the_copies_a_database_holds(database):
    plain = TrainingData.of(database)
    without = TrainingData(plain.c, plain.q, plain.take, plain.context, plain.skeleton)
    one = TrainingData(plain.c, plain.q, plain.take, plain.context, plain.skeleton,
                       database.copies[:1])
    fitted = [GuidedModel(**SMALL).fit(data) for data in (without, one, plain)]
    # the copies change what the network learns (its input standardization saw them)
    means = [model.pos_in_mean_ for model in fitted]
    assert not np.array_equal(means[0], means[1]) and not np.array_equal(means[1], means[2])
    np.testing.assert_array_equal(GuidedModel(**SMALL).fit(database).pos_in_mean_, means[2])


def test_guided_needs_the_skeleton_not_the_source_takes(database):
    plain = TrainingData.of(database)
    arrays_only = TrainingData(plain.c, plain.q, plain.take, plain.context)
    with pytest.raises(ValueError, match="skeleton"):
        GuidedModel(**SMALL).fit(arrays_only)
    GuidedModel(**SMALL).fit(TrainingData(plain.c, plain.q, plain.take, plain.context,
                                          plain.skeleton))


def test_a_guided_model_file_of_an_earlier_release_with_augment_loads(database, tmp_path):
    save_model(tmp_path / "guided.npz", fit_package("guided", database, **SMALL))

    def with_augment(meta):
        meta["params"]["augment"] = 2

    path = rewrite_model_file(tmp_path / "guided.npz", tmp_path / "old.npz",
                              meta_change=with_augment)
    package = load_model(path)
    assert "augment" not in package.model.get_params()
    frames = database.c[database.take_slice(0)]
    np.testing.assert_array_equal(package.model.synthesizer().run(frames),
                                  load_model(tmp_path / "guided.npz").model.synthesizer()
                                  .run(frames))


def test_build_db_makes_the_default_copies_and_zero_on_request(cmu_dir, tmp_path, capsys):
    takes = [str(cmu_dir / TAKES[0])]
    assert main(["build-db", *takes, "-o", str(tmp_path / "db.npz"), "--no-progress",
                 "--jobs", "1"]) == 0
    assert "copies:   2 simulated copies" in capsys.readouterr().out
    assert load_database(tmp_path / "db.npz").n_copies == 2
    assert main(["build-db", *takes, "-o", str(tmp_path / "none.npz"), "--no-progress",
                 "--jobs", "1", "--copies", "0"]) == 0
    assert load_database(tmp_path / "none.npz").n_copies == 0
    with pytest.raises(SystemExit) as exit_status:
        main(["build-db", *takes, "-o", str(tmp_path / "x.npz"), "--copies", "21"])
    assert exit_status.value.code == 2
    assert "--copies: must be 0 to 20" in capsys.readouterr().err


def test_copies_are_the_same_built_by_several_processes(cmu_dir, database):
    parallel = build_database([cmu_dir / name for name in TAKES], progress=False, copies=2,
                              jobs=2)
    np.testing.assert_array_equal(parallel.copies, database.copies)
