"""``evaluate``, ``compare`` and ``bench`` end to end on a tiny model and one short real take."""

import json

import numpy as np
import pytest

from mocap_core.errors import MocapError
from mocap_core.evaluation import runner
from mocap_core.evaluation import takes as test_takes
from mocap_core.cli import main
from mocap_core import fit_package
from mocap_core.data import CMU_DIR
from mocap_core import build_database
from mocap_core import save_model
from mocap_core import SensorLayout

TRAIN_TAKE = CMU_DIR / "09_03.bvh.xz"  # run, 129 frames at 120 Hz
TEST_TAKE = CMU_DIR / "09_02.bvh.xz"  # run, 131 frames at 120 Hz


@pytest.fixture(scope="module")
def files(small_files, tmp_path_factory):
    """A training database of one take (09_03) with a knn and a mean model on it (the session's
    ``small_files``), a test database of another take, and a model whose sensors differ from
    the test database's."""
    folder = tmp_path_factory.mktemp("evaluation")
    paths = {**{name: small_files[name] for name in ("database", "knn", "mean")},
             "test_db": folder / "test.npz", "small": folder / "small.npz"}
    build_database([TEST_TAKE], seed=500, progress=False).save(paths["test_db"])
    four = SensorLayout(SensorLayout.default().sensors[:4])
    small = build_database([TRAIN_TAKE], seed=0, layout=four, progress=False)
    save_model(paths["small"], fit_package("knn", small, "small"))
    return paths


def run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_evaluate_writes_the_report_and_plot(files, tmp_path, capsys):
    report_path, plot_path = tmp_path / "report.json", tmp_path / "frames.png"
    status, out, _ = run(["evaluate", files["knn"], "--test", TEST_TAKE, "--seeds", "2",
                          "--json", report_path, "--plot", plot_path], capsys)
    assert status == 0
    report = json.loads(report_path.read_text())
    assert set(report) == set(runner.REPORT_KEYS)
    assert report["method"] == "knn" and report["seeds"] == [1001, 1002]
    assert report["frames"] == 65  # 131 frames at 120 Hz, T-pose dropped, 60 Hz
    assert list(report["per_take"]) == ["09_02"] and list(report["per_action"]) == ["run"]
    assert set(report["per_joint"]) == set(fit_joints(files))
    for key in runner.SCALAR_METRICS:
        assert report[key] is not None and report[key] >= 0.0, key
        assert report["spread"][key] >= 0.0
        assert report["per_take"]["09_02"][key] == pytest.approx(report[key])
    assert report["joint_angle_deg"] > 0.0 and report["spread"]["joint_angle_deg"] > 0.0
    for key in ("sip_deg", "global_angle_deg", "position_error_cm", "jitter_m_s3"):
        assert report[key] > 0.0 and report["per_action"]["run"][key] == pytest.approx(
            report[key]), key
    assert report["jitter_ground_truth_m_s3"] > 0.0
    assert plot_path.stat().st_size > 1000 and plot_path.read_bytes()[:4] == b"\x89PNG"
    assert "all takes" in out and "09_02 (run)" in out and "LeftForeArm" in out


def fit_joints(files):
    from mocap_core import load_model

    return load_model(files["knn"]).joint_names


def test_database_takes_use_their_stored_readings(files, tmp_path, capsys):
    report_path = tmp_path / "report.json"
    status, _, _ = run(["evaluate", files["mean"], "--test", files["test_db"], "--json",
                        report_path], capsys)
    assert status == 0
    report = json.loads(report_path.read_text())
    assert report["method"] == "mean" and report["frames"] == 65
    # a database take has no captured root: its root metrics are undefined, not spread
    assert report["root_travel_error_pct"] is None and report["foot_skate_cm_s"] is None
    assert all(value is None or value == pytest.approx(0.0, abs=1e-9)
               for value in report["spread"].values())


def test_compare_adds_the_mean_baseline_and_uses_the_same_readings(files, tmp_path, capsys):
    compare_path, single_path = tmp_path / "compare.json", tmp_path / "single.json"
    status, out, _ = run(["compare", files["knn"], "--database", files["database"], "--test",
                          TEST_TAKE, "--seeds", "1", "--json", compare_path], capsys)
    assert status == 0
    document = json.loads(compare_path.read_text())
    methods = [r["method"] for r in document["results"]]
    assert methods == ["knn", "mean"]
    run(["evaluate", files["knn"], "--test", TEST_TAKE, "--seeds", "1", "--json", single_path],
        capsys)
    single = json.loads(single_path.read_text())
    knn = document["results"][0]
    for key in runner.SCALAR_METRICS:
        assert knn[key] == pytest.approx(single[key], rel=1e-12), key
    mean_file = json.loads(compare_path.read_text())["results"][1]
    run(["evaluate", files["mean"], "--test", TEST_TAKE, "--seeds", "1", "--json", single_path,
         "--force"], capsys)
    assert mean_file["joint_angle_deg"] == pytest.approx(
        json.loads(single_path.read_text())["joint_angle_deg"], rel=1e-6)
    assert "knn (knn.npz)" in out and "mean (train.npz)" in out


def test_compare_without_the_mean_baseline_is_an_error(files, capsys):
    status, _, err = run(["compare", files["knn"], "--test", TEST_TAKE], capsys)
    assert status == 2
    assert err.count("\n") == 1 and "mean-pose baseline" in err


def test_missing_files_are_one_line_errors(files, tmp_path, capsys):
    status, _, err = run(["evaluate", tmp_path / "none.npz", "--test", TEST_TAKE], capsys)
    assert status == 2 and err.count("\n") == 1 and "none.npz: no such file" in err
    status, _, err = run(["evaluate", files["knn"], "--test", tmp_path / "gone.bvh"], capsys)
    assert status == 2 and err.count("\n") == 1 and "gone.bvh: no such file" in err
    status, _, err = run(["evaluate", files["knn"], "--test", TEST_TAKE, "--seeds", "0"], capsys)
    assert status == 2 and err.count("\n") == 1 and "at least one simulation seed" in err


def test_layout_mismatch_between_model_and_test_is_an_error(files, capsys):
    status, _, err = run(["evaluate", files["small"], "--test", files["test_db"]], capsys)
    assert status == 2 and err.count("\n") == 1
    assert "test.npz" in err and "does not match" in err


def test_a_seed_that_simulated_the_training_data_is_refused(files):
    from mocap_core import load_model

    package = load_model(files["knn"])  # training database seed 0, one take: seed 0
    takes = test_takes.load_test_takes([TEST_TAKE])
    with pytest.raises(MocapError, match="seed 0 also simulated"):
        runner.evaluate_takes(package, takes, seeds=(0,))


def test_bench_reports_its_figures(files, tmp_path, capsys):
    figures_path = tmp_path / "bench.json"
    status, out, _ = run(["bench", files["knn"], "--frames", "120", "--json", figures_path],
                         capsys)
    assert status == 0
    figures = json.loads(figures_path.read_text())
    assert figures["method"] == "knn" and figures["frames"] == 120
    assert figures["training_frames"] == 64
    assert 0.0 < figures["step_median_ms"] <= figures["step_p99_ms"] <= figures["step_max_ms"]
    assert figures["run_fps"] > 0.0 and figures["load_ms"] > 0.0
    assert figures["peak_traced_mib"] > 0.0 and figures["max_rss_mib"] > 0.0
    assert "target <= 0.5 ms" in out and "p99" in out


def test_evaluation_of_the_truth_itself_scores_zero(files):
    """The true poses fed back through a model that outputs them give zero error."""
    from mocap_core import load_model

    package = load_model(files["mean"])
    take = test_takes.load_test_takes([files["test_db"]])[0]
    q_true = take.true_poses(package.joint_names, package.fps)
    errors = runner._take_errors(package, q_true.astype(np.float64), *runner._truth(
        package, take))
    assert runner._pooled([errors])["joint_angle_deg"] == pytest.approx(0.0, abs=1e-3)
    assert runner._pooled([errors])["root_tilt_deg"] == pytest.approx(0.0, abs=1e-3)
    assert runner._pooled([errors])["jitter"] == pytest.approx(
        runner._pooled([errors])["jitter_ground_truth"])
    for key in ("sip_deg", "global_angle_deg", "position_error_cm"):
        assert runner._pooled([errors])[key] == pytest.approx(0.0, abs=1e-3), key
    assert runner._pooled([errors])["jitter_m_s3"] == pytest.approx(
        runner._pooled([errors])["jitter_ground_truth_m_s3"])


def test_evaluating_on_a_training_take_warns(files, capsys):
    status, _, err = run(["evaluate", files["mean"], "--test", TRAIN_TAKE, "--seeds", "1"],
                         capsys)
    assert status == 0
    assert "warning: mean was trained on 09_03" in err
