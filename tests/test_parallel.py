"""Takes spread over local processes (``--jobs``) and over a Dask cluster (``--scheduler``): the
same database and the same evaluation as one process, and one-line errors. The Dask cases start
a real local cluster (slow tier; skipped where the ``cluster`` extra is not installed)."""

import json

import numpy as np
import pytest

from mocap_core import cli, load_database, parallel
from mocap_core.data import cmu_index
from mocap_core.evaluation.takes import split_take_paths

#: Short embedded takes of a few actions (a small database) and held-out takes to evaluate.
TAKES = ("02_01", "07_01", "09_01", "02_04")
HELD_OUT = 3


@pytest.fixture(scope="module")
def take_paths():
    by_clip = {info.clip_id: info.path for info in cmu_index()}
    return [str(by_clip[clip]) for clip in TAKES]


@pytest.fixture(scope="module")
def cluster():
    """A local Dask cluster of two worker processes (distributed's LocalCluster)."""
    distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as local:
        yield local


@pytest.fixture(scope="module")
def built(take_paths, tmp_path_factory):
    """``{label: database file}`` of the same takes built in one process and by two."""
    folder = tmp_path_factory.mktemp("parallel")
    files = {}
    for label, flags in (("one", ["--jobs", "1"]), ("two", ["--jobs", "2"])):
        files[label] = folder / f"{label}.npz"
        assert cli.main(["build-db", *take_paths, "-o", str(files[label]), "--no-progress",
                         *flags]) == 0
    return files


@pytest.fixture(scope="module")
def model_file(built, tmp_path_factory):
    """The default method trained small (the evaluation's spread does not depend on its size)."""
    path = tmp_path_factory.mktemp("model") / "guided.npz"
    assert cli.main(["train", str(built["one"]), "-o", str(path), "--members", "1",
                     "--hidden", "16", "--epochs", "1"]) == 0
    return path


def assert_same_database(a, b):
    a, b = load_database(a), load_database(b)
    for name in ("c", "q", "root_position", "take"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.take_names == b.take_names and a.metadata == b.metadata


def evaluation_report(model_file, tmp_path, *flags):
    out = tmp_path / f"report{len(list(tmp_path.iterdir()))}.json"
    test = [str(p) for p in split_take_paths(("validation",))[:HELD_OUT]]
    assert cli.main(["evaluate", str(model_file), "--test", *test, "--seeds", "2", "--json",
                     str(out), *flags]) == 0
    return json.loads(out.read_text())


def test_build_db_with_two_jobs_writes_the_one_process_database(built):
    assert_same_database(built["one"], built["two"])


def test_evaluate_with_two_jobs_reports_the_one_process_figures(model_file, tmp_path):
    assert evaluation_report(model_file, tmp_path, "--jobs", "2") == \
        evaluation_report(model_file, tmp_path, "--jobs", "1")


@pytest.mark.slow
def test_build_db_and_evaluate_on_a_dask_cluster_match_a_local_run(cluster, built, take_paths,
                                                                   model_file, tmp_path):
    address = cluster.scheduler_address
    on_cluster = tmp_path / "cluster.npz"
    assert cli.main(["build-db", *take_paths, "-o", str(on_cluster), "--no-progress",
                     "--scheduler", address]) == 0
    assert_same_database(built["one"], on_cluster)
    assert evaluation_report(model_file, tmp_path, "--scheduler", address) == \
        evaluation_report(model_file, tmp_path, "--jobs", "1")


@pytest.mark.parametrize("spread", ["jobs", pytest.param("scheduler", marks=pytest.mark.slow)])
def test_a_bad_take_on_a_worker_is_one_line_naming_it(spread, request, take_paths, tmp_path,
                                                      capsys):
    flags = (["--jobs", "2"] if spread == "jobs" else
             ["--scheduler", request.getfixturevalue("cluster").scheduler_address])
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n", encoding="utf-8")
    code = cli.main(["build-db", take_paths[0], str(bad), "-o", str(tmp_path / "x.npz"),
                     "--no-progress", "--force", *flags])
    message = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in message and str(bad) in message, message


def test_an_unreachable_scheduler_is_one_line(take_paths, tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed", reason="the cluster extra is not installed")
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT_S", 1)
    code = cli.main(["build-db", take_paths[0], "-o", str(tmp_path / "x.npz"), "--no-progress",
                     "--scheduler", "tcp://127.0.0.1:9"])
    message = capsys.readouterr().err.strip()
    assert code == 2 and message.startswith("error: scheduler tcp://127.0.0.1:9: cannot connect")
    assert "\n" not in message


def test_results_come_in_the_order_of_the_items():
    items = list(range(7))
    for jobs in (1, 2):
        assert list(parallel.map_in_order(_scaled, items, jobs=jobs, shared=3)) == \
            [3 * i for i in items]


@pytest.mark.parametrize("spread", ["jobs", pytest.param("scheduler", marks=pytest.mark.slow)])
def test_items_handed_out_largest_first_come_back_in_order(spread, request):
    items = list(range(7))
    costs = [1, 9, 3, 9, 0, 5, 2]
    assert parallel._largest_first(costs, items) == [1, 3, 5, 2, 6, 0, 4]
    options = ({"jobs": 2} if spread == "jobs" else
               {"scheduler": request.getfixturevalue("cluster").scheduler_address})
    assert list(parallel.map_in_order(_scaled, items, shared=3, costs=costs,
                                      **options)) == [3 * i for i in items]


def test_results_wait_for_the_earlier_items():
    results = iter(["c", "a", "b"])  # computed for items 2, 0, 1
    assert list(parallel._in_item_order(results, [2, 0, 1])) == ["a", "b", "c"]


def _scaled(factor, item):
    return factor * item
