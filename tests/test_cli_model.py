"""``train`` and ``synthesize`` end to end on a small database built from two real CMU takes."""

import numpy as np
import pytest

from mocap_core import cli, quat
from mocap_core.bvh import read_bvh
from mocap_core import load_database
from mocap_core import load_model
from mocap_core.sensorfile import write_sensor_csv

TAKES = ("08_01", "02_02")


@pytest.fixture(scope="module")
def database_file(take_database_file):
    return take_database_file(*TAKES)


@pytest.fixture(scope="module")
def trained(database_file, tmp_path_factory):
    """Model files of every method trained by the command line, with their printed output."""
    models, folder = {}, tmp_path_factory.mktemp("cli_model")
    options = {"lle": ["--clusters", "2", "--rbf-centers", "50", "--neighbors", "10"],
               "pca": ["--components", "4", "--clusters", "3"], "knn": ["--neighbors", "3"],
               "mean": []}
    for method, extra in options.items():
        path = folder / f"{method}.npz"
        assert cli.main(["train", str(database_file), "-o", str(path), "--method", method,
                         *extra]) == 0
        models[method] = path
    return models


def test_train_writes_loadable_models_and_a_summary(trained, database_file, capsys, tmp_path):
    database = load_database(database_file)
    package = load_model(trained["lle"], layout=database.layout)
    assert package.method == "lle" and package.model.n_clusters_ == 2
    assert package.model.get_params()["rbf_centers"] == 50
    assert package.model.get_params()["n_neighbors"] == 10
    assert package.joint_names == list(database.joint_names)
    assert package.skeleton.names == database.skeleton.names
    assert package.metadata["frames"] == database.n_frames
    assert package.metadata["takes"] == list(database.take_names)
    assert package.metadata["fps"] == database.fps and "date" in package.metadata
    assert load_model(trained["pca"]).model.n_components == 4
    assert load_model(trained["knn"]).model.n_neighbors == 3
    path = tmp_path / "again.npz"
    assert cli.main(["train", str(database_file), "-o", str(path), "--method", "pca"]) == 0
    out = capsys.readouterr().out
    clusters = load_model(path).model.n_clusters_
    assert "Trained pca on" in out and f"{database.n_frames} frames" in out
    assert f"{clusters} clusters (chosen by BIC)" in out and str(path) in out


def test_an_optional_count_at_0_is_the_methods_choice_and_help_says_so(database_file, capsys,
                                                                      tmp_path):
    """``--clusters 0`` is the default, chosen by BIC; ``--components 0`` is match without PCA;
    ``train --help`` says what 0 and the default mean."""
    path = tmp_path / "auto.npz"
    assert cli.main(["train", str(database_file), "-o", str(path), "--method", "pca",
                     "--clusters", "0"]) == 0
    assert load_model(path).model.n_clusters is None
    assert "clusters (chosen by BIC)" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "lle, pca: clusters of the embedding (default and 0: auto (BIC))" in text
    assert "match: PCA dimensions of a feature window (default 40; 0: no PCA)" in text
    from mocap_core.commands.model import training_params

    args = cli.build_parser().parse_args(["train", "db.npz", "-o", "x.npz", "--method", "match",
                                          "--components", "0"])
    assert training_params("match", args) == {"n_components": None}


def test_synthesize_a_database_take_matches_the_synthesizer(trained, database_file, tmp_path):
    database = load_database(database_file)
    take = database.take_names[1]
    out = tmp_path / "take.bvh"
    assert cli.main(["synthesize", str(trained["lle"]), str(database_file), "-o", str(out),
                     "--take", take]) == 0
    package = load_model(trained["lle"])
    expected = package.model.synthesizer().run(database.c[database.take_slice(1)])
    motion = read_bvh(out)
    assert motion.n_frames == len(expected) and motion.fps == pytest.approx(database.fps)
    indices = motion.skeleton.subset_indices(package.joint_names)
    written = motion.rotations[:, indices]
    angles = quat.angle_between(written, expected.reshape(len(expected), -1, 4))
    assert np.degrees(angles).max() < 1e-3
    assert np.allclose(motion.root_positions, package.rest_root_position, atol=1e-5)


def test_synthesize_a_sensor_csv_with_smoothing(trained, database_file, tmp_path):
    database = load_database(database_file)
    frames = database.c[database.take_slice(0)]
    csv = tmp_path / "sensors.csv"
    names = database.layout.names
    order = [3, 1, 2, 0, 4, 5, 6, 7]  # columns in another order: reordered to the model's
    columns = np.concatenate([frames[:, 3 * i:3 * i + 3] for i in order], axis=1)
    write_sensor_csv(csv, np.arange(len(frames)) / 60.0, columns, [names[i] for i in order])
    out = tmp_path / "csv.bvh"
    assert cli.main(["synthesize", str(trained["knn"]), str(csv), "-o", str(out),
                     "--smoothing", "0.5"]) == 0
    package = load_model(trained["knn"])
    expected = package.model.synthesizer(smoothing=0.5).run(frames)
    motion = read_bvh(out)
    indices = motion.skeleton.subset_indices(package.joint_names)
    angles = quat.angle_between(motion.rotations[:, indices],
                                expected.reshape(len(expected), -1, 4))
    assert np.degrees(angles).max() < 1e-3


def test_whole_database_with_the_mean_model(trained, database_file, tmp_path):
    out = tmp_path / "all.bvh"
    assert cli.main(["synthesize", str(trained["mean"]), str(database_file), "-o", str(out)]) == 0
    motion = read_bvh(out)
    assert motion.n_frames == load_database(database_file).n_frames
    package = load_model(trained["mean"])
    indices = motion.skeleton.subset_indices(package.joint_names)
    angles = quat.angle_between(motion.rotations[:, indices],
                                package.model.mean_pose_.reshape(-1, 4))
    assert np.degrees(angles).max() < 1e-3


@pytest.mark.parametrize("arguments, message", [
    (["train", "{db}", "-o", "{tmp}/k.npz", "--method", "knn", "--clusters", "3"],
     "--clusters does not apply to --method knn"),
    (["train", "{db}", "-o", "{lle}"], "already exists"),
    (["synthesize", "{lle}", "{db}", "-o", "{tmp}/a.bvh", "--take", "nope"], "no take 'nope'"),
    (["synthesize", "{lle}", "{db}", "-o", "{tmp}/a.bvh", "--smoothing", "0.2"],
     "--smoothing does not apply to method lle"),
    (["synthesize", "{knn}", "{db}", "-o", "{tmp}/a.bvh", "--history-weight", "0.2"],
     "--history-weight does not apply to method knn"),
    (["synthesize", "{db}", "{db}", "-o", "{tmp}/a.bvh"], "not a model file"),
])
def test_errors_are_one_line_and_exit_2(trained, database_file, tmp_path, capsys, arguments,
                                        message):
    values = {"db": database_file, "tmp": tmp_path, "lle": trained["lle"], "knn": trained["knn"]}
    argv = [argument.format(**values) for argument in arguments]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and err.count("\n") == 1


def test_csv_missing_a_sensor_or_take_with_csv(trained, database_file, tmp_path, capsys):
    database = load_database(database_file)
    csv = tmp_path / "partial.csv"
    write_sensor_csv(csv, np.arange(5) / 60.0, database.c[:5, :21], database.layout.names[:7])
    assert cli.main(["synthesize", str(trained["lle"]), str(csv), "-o",
                     str(tmp_path / "p.bvh")]) == 2
    assert "right_thigh" in capsys.readouterr().err
    assert cli.main(["synthesize", str(trained["lle"]), str(csv), "-o",
                     str(tmp_path / "p.bvh"), "--take", "x"]) == 2
    assert "--take needs a database" in capsys.readouterr().err
    assert not (tmp_path / "p.bvh").exists()
