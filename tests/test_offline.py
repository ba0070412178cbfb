"""The offline solve of a recorded take (issue 20): ``solve_take``, the best paths through the
matcher's candidates, the look-ahead network, the zero-phase features and smoothing, on real
embedded takes and real scikit-learn (small networks, so it stays fast)."""

import itertools

import numpy as np
import pytest

from mocap_core import build_database, fit_package, load_test_takes, quat, solve_take
from mocap_core.evaluation.metrics import body_angle_error, joint_angle_error, root_column
from mocap_core.methods.features import (FeatureExtractor, FilterState, LookaheadExtractor,
                                         butterworth_lowpass, cleaned_readings, lowpass_take)
from mocap_core.methods.offline import mix_poses, smooth_poses
from mocap_core.methods.tracks import (Candidates, angle_of_cosine, best_path_costs,
                                       candidate_tracks, cheapest)
from mocap_core.solve import CAUSAL, OFFLINE
from model_data import rotation_vectors_to_quaternions

TAKES = ("02_01.bvh", "07_01.bvh", "09_01.bvh", "02_04.bvh")
#: guided with small networks: 2 causal and 2 look-ahead members, 24 units, 2 epochs.
SMALL = {"members": 2, "hidden": 24, "epochs": 2, "ahead_members": 2,
         "ahead_epochs": 2}


@pytest.fixture(scope="module")
def database(cmu_dir):
    return build_database([cmu_dir / name for name in TAKES], progress=False, copies=1)


@pytest.fixture(scope="module")
def packages(database):
    return {"guided": fit_package("guided", database, **SMALL),
            "parts": fit_package("parts", database), "match": fit_package("match", database)}


@pytest.fixture(scope="module")
def walk(cmu_dir, database, packages):
    """``(readings (n, C), truth (n, 4K))`` of a held-out walk (07_02, in no training take),
    its sensors simulated as the evaluation does (seed 1001, the layout perturbed by it)."""
    take = load_test_takes([cmu_dir / "07_02.bvh"])[0]
    frames = take.sensor_frames(packages["guided"].layout, database.fps, 1001)
    return frames, take.true_poses(database.joint_names, database.fps)


def body_error_deg(database, poses, truth):
    root = root_column(database.skeleton, database.joint_names)
    return float(body_angle_error(joint_angle_error(poses, truth), root).mean())


@pytest.mark.parametrize("method", ["guided", "parts", "match"])
def test_causal_gives_the_live_step_loop_bit_for_bit(packages, walk, method):
    frames = walk[0][:400]
    package = packages[method]
    synthesizer = package.model.synthesizer()
    live = np.array([synthesizer.step(frame) for frame in frames])
    solution = solve_take(package, frames, causal=True)
    assert solution.solve == CAUSAL and solution.causal and solution.matched is None
    np.testing.assert_array_equal(solution.poses, live)
    fractions = []
    with_progress = solve_take(package, frames, causal=True, progress=fractions.append)
    np.testing.assert_array_equal(with_progress.poses, live)
    assert fractions[-1] == 1.0


@pytest.mark.parametrize("method", ["guided", "parts", "match"])
def test_the_offline_solve_is_deterministic_continuous_and_unit(packages, walk, method):
    frames = walk[0]
    first = solve_take(packages[method], frames)
    again = solve_take(packages[method], frames.copy())
    assert first.solve == OFFLINE and not first.causal and first.method == method
    np.testing.assert_array_equal(first.poses, again.poses)
    for a, b in zip(first.matched, again.matched):
        np.testing.assert_array_equal(a.rows, b.rows)
        np.testing.assert_array_equal(a.weights, b.weights)
    joints = first.poses.reshape(len(frames), -1, 4)
    np.testing.assert_allclose(np.linalg.norm(joints, axis=-1), 1.0, atol=1e-12)
    assert np.all(np.sum(joints[1:] * joints[:-1], axis=-1) >= 0.0)  # each joint continuous
    steps = np.degrees(quat.angle_between(joints[1:], joints[:-1]))
    assert np.percentile(steps, 99) < 10.0  # no jumps between frames (60 Hz)


def test_the_offline_solve_follows_a_held_out_walk(database, packages, walk):
    """On a walk no training take holds, the offline solve of guided is within 12 deg of the
    capture (the body joints, mean over frames) and no worse than Live by more than 1 deg."""
    frames, truth = walk
    offline = body_error_deg(database, solve_take(packages["guided"], frames).poses, truth)
    causal = body_error_deg(database, solve_take(packages["guided"], frames,
                                                 causal=True).poses, truth)
    assert offline < 12.0
    assert offline < causal + 1.0


@pytest.mark.parametrize("method", ["guided", "parts", "match"])
def test_the_matched_rows_and_weights_are_per_part_and_normalized(database, packages, walk,
                                                                   method):
    frames = walk[0][:300]
    solution = solve_take(packages[method], frames)
    model = packages[method].model
    parts = {"guided": 2, "parts": 2, "match": 1}[method]
    assert len(solution.matched) == parts
    for matched in solution.matched:
        assert matched.rows.shape == matched.weights.shape == (len(frames), 15)
        assert matched.rows.dtype == np.int64
        assert np.all((matched.rows >= 0) & (matched.rows < database.n_frames))
        np.testing.assert_allclose(matched.weights.sum(axis=1), 1.0, atol=1e-12)
        assert np.all(matched.weights >= 0.0) and np.all(matched.weights[:, 0] > 0.0)
        assert np.all(matched.rows[matched.weights == 0.0] == 0)
    if method == "match":  # one part: the smoothed blend of its rows is the output
        from mocap_core.methods.tracks import blend_rows

        blended = blend_rows(model, solution.matched[0].rows, solution.matched[0].weights)
        smoothed = smooth_poses(blended, model.fps_)
        np.testing.assert_allclose(np.abs(np.sum(smoothed.reshape(len(frames), -1, 4) *
                                                 solution.poses.reshape(len(frames), -1, 4),
                                                 axis=-1)), 1.0, atol=1e-9)


def test_a_take_of_one_frame_and_an_empty_take(packages, walk):
    for package in packages.values():
        one = solve_take(package, walk[0][:1])
        assert one.poses.shape == (1, package.model.n_outputs_)
        empty = solve_take(package, walk[0][:0])
        assert empty.poses.shape == (0, package.model.n_outputs_)


def test_a_silent_sensor_is_filled_in_as_live_fills_it(packages, walk):
    frames = walk[0][:200].astype(np.float64)
    frames[20:60, 3:6] = np.nan
    solution = solve_take(packages["guided"], frames)
    assert np.all(np.isfinite(solution.poses))


def test_the_take_network_gives_the_live_network_within_float32_rounding(packages, walk):
    model = packages["guided"].model
    windows = model.extractor().transform(walk[0])
    np.testing.assert_allclose(model.network_.take_poses(windows),
                               model.network_.poses(windows), atol=1e-5)
    ahead = model.lookahead_extractor().transform(walk[0])
    np.testing.assert_allclose(model.ahead_network_.take_poses(ahead),
                               model.ahead_network_.poses(ahead), atol=1e-5)


def test_the_block_lowpass_is_the_frame_loop_within_rounding():
    b, a = butterworth_lowpass(3.0, 60.0)
    rng = np.random.default_rng(0)
    for n in (1, 2, 63, 64, 65, 1000):
        x = rng.normal(size=(n, 6)).cumsum(axis=0) * 0.05 + 1.0
        _, loop = FilterState(b, a).steps(x)
        np.testing.assert_allclose(lowpass_take(b, a, x), loop, atol=1e-12)


def test_the_cleaned_readings_fill_gaps_with_the_last_finite_reading():
    x = np.array([[np.nan, 1.0], [2.0, np.nan], [np.nan, np.nan], [4.0, 5.0]])
    np.testing.assert_array_equal(cleaned_readings(x), [[0, 1], [2, 1], [2, 1], [4, 5]])
    state = FilterState(*butterworth_lowpass(3.0, 60.0))
    np.testing.assert_array_equal(state.steps(x)[0], cleaned_readings(x))


def test_the_take_windows_are_the_streamed_windows_within_rounding(walk):
    frames = walk[0][:300]
    extractor = FeatureExtractor(60.0, window=8 / 60, raw_scale=1.0,
                                 channel_mean=np.zeros(frames.shape[1]),
                                 channel_scale=np.ones(frames.shape[1]))
    cleaned = cleaned_readings(frames)
    windows = extractor.take_windows(cleaned, lowpass_take(extractor.b, extractor.a, cleaned))
    np.testing.assert_allclose(windows, extractor.transform(frames), atol=1e-12)


def test_the_lookahead_window_is_centred_clamped_and_zero_phase():
    n = 400
    extractor = LookaheadExtractor(60.0, reach=16 / 60, stride=4 / 60)
    assert list(extractor.offsets) == [-16, -12, -8, -4, 0, 4, 8, 12, 16]
    t = np.arange(n) / 60.0
    tilt = np.stack([np.sin(2 * np.pi * 0.5 * t), np.cos(2 * np.pi * 0.5 * t),
                     np.zeros(n)], axis=1)  # one sensor turning slowly, 1 g
    windows = extractor.transform(tilt).reshape(n, 9, -1)
    np.testing.assert_array_equal(windows[0, 0], windows[0, 4])  # clamped at the start
    np.testing.assert_array_equal(windows[-1, -1], windows[-1, 4])  # and at the end
    np.testing.assert_array_equal(windows[100, 5], windows[104, 4])  # entry +4 frames
    # zero phase: the low-passed tilt does not lag the reading (a causal filter lags ~5 frames)
    inner = slice(50, 350)
    lag = [np.abs(windows[inner, 4, :3] - tilt[np.arange(50, 350) - k]).mean() for k in range(6)]
    assert int(np.argmin(lag)) == 0


def test_the_tracks_cover_every_hit_once_within_their_takes():
    class Model:  # three database takes of 10, 5 and 8 frames
        take_start_ = np.repeat([0, 10, 15], [10, 5, 8])
        take_end_ = np.repeat([9, 14, 22], [10, 5, 8])

    n, reach = 12, 2
    searched = np.array([0, 3, 4, 11])
    hits = np.array([[1, 12], [4, 20], [5, 16], [9, 22]])
    candidates = candidate_tracks(Model, n, searched, hits, reach)
    pairs = set(zip(candidates.frame.tolist(), candidates.row.tolist()))
    assert len(pairs) == len(candidates.frame)  # none twice
    expected = set()
    for t, rows in zip(searched, hits):
        for r in rows:
            for h in range(-reach, reach + 1):
                if 0 <= t + h < n and Model.take_start_[r] <= r + h <= Model.take_end_[r]:
                    expected.add((int(t + h), int(r + h)))
    assert pairs == expected
    assert np.all(np.diff(candidates.frame) >= 0)
    np.testing.assert_array_equal(candidates.bounds,
                                  np.searchsorted(candidates.frame, np.arange(n + 1)))
    for i, (t, r, p) in enumerate(zip(candidates.frame, candidates.row, candidates.previous)):
        if p < len(candidates.frame):
            assert (candidates.frame[p], candidates.row[p]) == (t - 1, r - 1)
        else:
            assert (t - 1, r - 1) not in pairs or Model.take_start_[r] == r


def test_the_best_paths_are_the_cheapest_of_all_paths():
    """On small random candidate sets, every candidate's cost is that of the cheapest path
    through it, found by trying every path."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        n = int(rng.integers(1, 5))
        counts = rng.integers(1, 4, size=n)
        frame = np.repeat(np.arange(n), counts)
        row = np.concatenate([rng.choice(8, size=c, replace=False) for c in counts])
        order = np.lexsort((row, frame))
        frame, row = frame[order], row[order]
        bounds = np.searchsorted(frame, np.arange(n + 1))
        previous = np.full(len(frame), len(frame))
        for i in range(len(frame)):
            match = np.flatnonzero((frame == frame[i] - 1) & (row == row[i] - 1))
            if len(match):
                previous[i] = match[0]
        candidates = Candidates(frame, row, previous, bounds)
        costs = rng.uniform(0.0, 3.0, size=len(frame))
        switch = float(rng.uniform(0.0, 2.0))
        totals = best_path_costs(candidates, costs, n, switch)
        brute = np.full(len(frame), np.inf)
        for path in itertools.product(*[range(bounds[t], bounds[t + 1]) for t in range(n)]):
            cost = sum(costs[i] for i in path) + sum(
                switch for a, b in zip(path[:-1], path[1:]) if previous[b] != a)
            for i in path:
                brute[i] = min(brute[i], cost)
        np.testing.assert_allclose(totals, brute, atol=1e-12)


def test_the_cheapest_candidates_are_weighted_by_their_path_cost():
    frame = np.array([0, 0, 0, 1])
    row = np.array([5, 3, 7, 2])
    candidates = Candidates(frame, row, np.full(4, 4), np.array([0, 3, 4]))
    rows, weights = cheapest(candidates, np.array([2.0, 1.0, 2.0, 4.0]), 2, 2, 1.0)
    np.testing.assert_array_equal(rows, [[3, 5], [2, 0]])  # cheapest first, ties by row
    np.testing.assert_allclose(weights, [[2 / 3, 1 / 3], [1.0, 0.0]])


def test_the_angle_of_a_cosine_is_within_a_percent_of_the_arccos():
    c = np.linspace(0.0, 1.0, 10001)
    exact = 2.0 * np.arccos(c)
    approx = angle_of_cosine(c)
    assert np.max(np.abs(approx - exact) / np.maximum(exact, 1e-12)) < 0.008
    near = c > np.cos(np.pi / 4)
    assert np.max(np.abs(approx - exact)[near] / exact[near].clip(1e-12)) < 2e-4
    assert angle_of_cosine(np.array([1.0, 1.0 + 1e-7]))[0] == 0.0


def test_the_zero_phase_smoothing_keeps_a_still_pose_and_does_not_lag():
    still = np.tile(rotation_vectors_to_quaternions(np.array([0.3, -0.2, 0.5])), (50, 1))
    flipped = still * np.where(np.arange(50) % 2, -1.0, 1.0)[:, None]  # signs alternate
    np.testing.assert_allclose(np.abs(smooth_poses(flipped, 60.0)), np.abs(still), atol=1e-12)
    t = np.arange(300) / 60.0
    turning = rotation_vectors_to_quaternions(
        np.stack([np.sin(2 * np.pi * t), np.zeros(300), np.zeros(300)], axis=1))
    smoothed = smooth_poses(turning, 60.0)
    agreement = [np.abs(np.sum(smoothed[10 + k:290 + k] * turning[10:290], axis=1)).mean()
                 for k in (-1, 0, 1)]
    assert int(np.argmax(agreement)) == 1  # best aligned without a shift


def test_mix_poses_weighs_each_joint_and_ignores_the_sign():
    a = rotation_vectors_to_quaternions(np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]))
    b = rotation_vectors_to_quaternions(np.array([[0.0, 0.6, 0.0], [0.5, 0.0, 0.0]]))
    out = mix_poses(a.reshape(1, -1), -b.reshape(1, -1), 0.5).reshape(-1, 4)
    np.testing.assert_allclose(out[0], rotation_vectors_to_quaternions(
        np.array([0.0, 0.3, 0.0])), atol=1e-12)
    np.testing.assert_allclose(np.abs(out[1] @ a[1]), 1.0, atol=1e-12)


# ------------------------------------------------------------------- the command line

@pytest.fixture(scope="module")
def cli_files(packages, walk, tmp_path_factory):
    """A guided and a knn model file and a sensor CSV of the held-out walk's first 240 frames."""
    from mocap_core import save_model, write_sensor_csv

    folder = tmp_path_factory.mktemp("offline_cli")
    files = {"guided": folder / "guided.npz", "knn": folder / "knn.npz",
             "csv": folder / "walk.csv"}
    save_model(files["guided"], packages["guided"])
    frames = walk[0][:240]
    write_sensor_csv(files["csv"], np.arange(len(frames)) / 60.0, frames,
                     packages["guided"].layout.names)
    return files


def synthesized(files, capsys, *options):
    from mocap_core import cli, read_bvh

    out = files["csv"].parent / f"out{'-'.join(options)}.bvh"
    assert cli.main(["synthesize", str(files["guided"]), str(files["csv"]), "-o", str(out),
                     "--force", *options]) == 0
    return read_bvh(out), capsys.readouterr().out


def test_synthesize_solves_offline_by_default_and_as_live_with_causal(cli_files, packages,
                                                                      capsys):
    from mocap_core import load_model, read_sensor_csv, synthesize_take

    offline, said = synthesized(cli_files, capsys)
    assert "(offline solve)" in said
    causal, said = synthesized(cli_files, capsys, "--causal")
    assert "(causal solve)" in said
    package = load_model(cli_files["guided"])
    frames = read_sensor_csv(cli_files["csv"], layout=package.layout).frames
    for motion, causal_flag in ((offline, False), (causal, True)):
        track = synthesize_take(package, frames, causal=causal_flag)
        # the solve's poses, then the root's heading and the legs' IK on them
        np.testing.assert_array_equal(track.synthesized,
                                      solve_take(package, frames, causal=causal_flag).poses)
        poses = track.poses
        columns = [motion.skeleton.names.index(name) for name in package.joint_names]
        written = motion.rotations[:, columns].reshape(len(frames), -1, 4)
        # the BVH stores Euler angles: the same rotations within its printed precision
        angles = quat.angle_between(written, poses.reshape(len(frames), -1, 4))
        assert np.degrees(angles).max() < 0.01


def test_synthesize_refuses_a_causal_filter_option_on_the_offline_solve(cli_files, capsys):
    from mocap_core import cli

    out = cli_files["csv"].parent / "never.bvh"
    status = cli.main(["synthesize", str(cli_files["guided"]), str(cli_files["csv"]), "-o",
                       str(out), "--smoothing", "0.05"])
    error = capsys.readouterr().err
    assert status == 2 and "--smoothing" in error and "--causal" in error
    assert error.count("\n") == 1 and not out.exists()
    _, said = synthesized(cli_files, capsys, "--causal", "--smoothing", "0.05")
    assert "(causal solve)" in said


def test_evaluate_says_which_solve_and_bench_measures_the_offline_solve(cli_files, cmu_dir,
                                                                        tmp_path, capsys):
    import json

    from mocap_core import cli

    reports = {}
    for options in ([], ["--causal"]):
        path = tmp_path / f"report{len(options)}.json"
        assert cli.main(["evaluate", str(cli_files["guided"]), "--test",
                         str(cmu_dir / "07_02.bvh"), "--seeds", "1", "--json", str(path),
                         *options]) == 0
        reports[bool(options)] = json.loads(path.read_text())
        said = capsys.readouterr().out
        assert f"({'causal' if options else 'offline'} solve)" in said
    assert reports[False]["solve"] == "offline" and reports[True]["solve"] == "causal"
    assert reports[False]["joint_angle_deg_body"] != reports[True]["joint_angle_deg_body"]
    figures_path = tmp_path / "bench.json"
    assert cli.main(["bench", str(cli_files["guided"]), "--frames", "200", "--json",
                     str(figures_path)]) == 0
    said = capsys.readouterr().out
    figures = json.loads(figures_path.read_text())
    assert figures["offline_fps"] > 0.0 and figures["offline_solve"] == "offline"
    assert figures["target_offline_fps"] == 5000.0
    assert "offline solve" in said and "target >= 5,000" in said
