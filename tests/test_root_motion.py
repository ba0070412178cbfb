"""Root motion: the database's per-row root data, foot contacts, leg IK, the root solver, live
and offline, the in-place option, and the root/feet metrics (real CMU takes, real models)."""

import numpy as np
import pytest

from mocap_core import quat
from mocap_core.build import read_take
from mocap_core.data import default_takes
from mocap_core.evaluation import root_metrics
from mocap_core.foot_contacts import ContactSwitch, offline_contacts, planted
from mocap_core.leg_ik import Legs, leg_length
from mocap_core.modelfile import load_model, save_model
from mocap_core.root_features import (ROOT_COLUMNS, RootData, from_heading_frame, headings,
                                      root_features, to_heading_frame, yaw)
from mocap_core.root_motion import (Inputs, MatchedFrames, RootMotionSynthesizer, RootSolver,
                                    solve_root_motion, synthesize_take)
from mocap_core.skeleton import default_joint_set
from mocap_core.solve import solve_take
from mocap_core.training.fit import fit_package

FPS = 60.0
#: Straight walks (07_01: 3.6 m) and a run, a jump: the database of the end-to-end tests.
CLIPS = ("07_01", "07_02", "09_01", "13_39")


def take_path(clip):
    return next(path for path in default_takes() if path.name.startswith(clip))


@pytest.fixture(scope="module")
def walk():
    """07_01 (a straight walk of 3.6 m) at 60 Hz."""
    return read_take(take_path("07_01"))[0].resample(FPS)


@pytest.fixture(scope="module")
def database(take_database):
    return take_database(*CLIPS)


@pytest.fixture(scope="module")
def package(database, tmp_path_factory):
    """A ``match`` model of the database, through its model file."""
    path = tmp_path_factory.mktemp("root") / "match.npz"
    save_model(path, fit_package("match", database))
    return load_model(path)


def take_frames(database, clip):
    return database.c[database.take_slice(database.take_names.index(clip))]


def take_roots(database, clip):
    return database.root_position[database.take_slice(database.take_names.index(clip))]


def ground_distance(roots):
    """Horizontal distance (m) from the first to the last root position."""
    return float(np.linalg.norm(roots[-1, [0, 2]] - roots[0, [0, 2]]))


# ------------------------------------------------------------------------------ legs and IK
def test_leg_kinematics_match_the_skeleton_and_ik_reaches_its_targets(walk):
    names = default_joint_set(walk.skeleton)
    poses = walk.pose_vectors(names).astype(np.float64)[:120]
    legs = Legs(walk.skeleton, names)
    positions, rotations = legs.kinematics(poses)
    full, _ = walk.with_pose_vectors(names, poses, np.zeros((len(poses), 3))).forward_kinematics()
    assert np.abs(full[:, legs.joints] - positions).max() < 1e-6  # m
    feet, hips = legs.rows[:, 2], legs.rows[:, 0]
    bent = positions[:, hips] + 0.9 * (positions[:, feet] - positions[:, hips])  # within reach
    targets = bent + np.random.default_rng(0).normal(0.0, 0.02, bent.shape)
    changed = poses.copy()
    legs.reach(changed, positions, rotations, targets, np.ones((len(poses), 2), dtype=bool))
    after, turned = legs.kinematics(changed)
    assert np.linalg.norm(after[:, feet] - targets, axis=-1).max() < 1e-4  # 0.1 mm
    assert np.abs(after - positions).max() < 1e-6  # the IK updated its kinematics in place
    assert np.abs(turned[:, feet] - legs.kinematics(poses)[1][:, feet]).max() < 1e-6  # feet kept


def test_leg_length_is_thigh_plus_shin(walk):
    skeleton = walk.skeleton
    thigh = np.linalg.norm(skeleton.offsets[skeleton.index("LeftLeg")])
    shin = np.linalg.norm(skeleton.offsets[skeleton.index("LeftFoot")])
    right = (np.linalg.norm(skeleton.offsets[skeleton.index("RightLeg")])
             + np.linalg.norm(skeleton.offsets[skeleton.index("RightFoot")]))
    assert leg_length(skeleton) == pytest.approx((thigh + shin + right) / 2.0)
    assert 0.7 < leg_length(skeleton) < 0.95  # m, an adult's


# ------------------------------------------------------------------------------ contacts
def test_planted_means_low_and_slow():
    positions = np.zeros((5, 1, 3))
    positions[:, 0, 0] = np.arange(5) * 0.001  # 6 cm/s at 60 Hz: slow
    assert planted(positions, FPS, floors=[0.0]).all()
    assert not planted(positions + [0.0, 0.05, 0.0], FPS, floors=[0.0]).any()  # 5 cm up
    positions[:, 0, 0] = np.arange(5) * 0.01  # 60 cm/s
    assert not planted(positions, FPS, floors=[0.0]).any()


def test_contact_decisions_have_hysteresis_and_drop_blips():
    switch = ContactSwitch(1, on=0.6, off=0.3)
    assert [bool(switch.step([p])[0]) for p in (0.5, 0.7, 0.4, 0.2, 0.5)] == [
        False, True, True, False, False]
    p = np.zeros((30, 1))
    p[5:20] = 1.0
    p[12] = 0.0  # a one-frame gap in a contact: filled
    p[25] = 1.0  # a one-frame contact: dropped
    contacts = offline_contacts(p, FPS, window_s=0.0, min_contact_s=0.05, min_gap_s=0.05)
    assert contacts[5:20, 0].all() and not contacts[:5, 0].any() and not contacts[20:, 0].any()


# ------------------------------------------------------------------------------ root features
def test_heading_frames_round_trip_and_match_the_yaw():
    angles = np.array([0.0, 0.5, -2.0, 3.0])
    assert headings(yaw(angles)) == pytest.approx(angles)
    world = np.array([[1.0, 0.0], [0.0, 1.0], [0.3, -0.2], [1.0, 1.0]])
    assert from_heading_frame(to_heading_frame(world, angles), angles) == pytest.approx(world)
    forward = quat.rotate(yaw(0.5), [0.0, 0.0, 1.0])  # the root's +Z after the turn
    assert to_heading_frame(forward[[0, 2]], 0.5) == pytest.approx([0.0, 1.0])


def test_root_features_of_a_straight_walk(database, walk):
    features, heights = root_features(database)
    assert features.shape == (database.n_frames, len(ROOT_COLUMNS)) and heights.shape == (4,)
    rows = features[database.take_slice(database.take_names.index("07_01"))]
    length = database.metadata["takes"][database.take_names.index("07_01")]["leg_length_m"]
    assert length == pytest.approx(leg_length(walk.skeleton), abs=1e-6)
    speed = ground_distance(walk.root_positions) / walk.duration / length  # leg lengths / s
    assert np.median(rows[:, 2]) == pytest.approx(speed, rel=0.1)  # forward
    assert abs(np.median(rows[:, 1])) < 0.1 * speed  # hardly sideways
    assert abs(np.median(rows[:, 3])) < 0.1  # rad/s: hardly turning
    assert 1.0 < np.median(rows[:, 0]) < 1.4  # the hips about 1.2 leg lengths up
    contacts = rows[:, 4:]
    assert set(np.unique(contacts)) <= {0.0, 1.0} and 0.1 < contacts.mean() < 0.9
    assert np.all(heights > 0.0) and np.all(heights < 0.2)  # ankles and toes near the floor


# ------------------------------------------------------------------------------ the solver
def capture_inputs(motion, names):
    """The solver's inputs taken from a capture itself (its velocity, turning, height and
    planted joints): what the matched rows would say if they were the capture's own."""
    legs = Legs(motion.skeleton, names)
    positions, _ = legs.kinematics(motion.pose_vectors(names).astype(np.float64))
    points = positions[:, legs.points] + motion.root_positions[:, None, :]
    angles = np.unwrap(headings(motion.rotations[:, 0]))
    velocity = np.gradient(motion.root_positions[:, [0, 2]], axis=0) * motion.fps
    return Inputs(to_heading_frame(velocity, angles), np.gradient(angles) * motion.fps,
                  motion.root_positions[:, 1], planted(points, motion.fps).reshape(-1, 2, 2)
                  .astype(float))


@pytest.mark.parametrize("offline", [False, True])
def test_a_straight_walk_of_known_length_travels_its_length(walk, database, offline):
    names = database.joint_names
    solver = RootSolver(RootData(*root_features(database)), walk.skeleton, names, FPS)
    inputs = capture_inputs(walk, names)
    if offline:
        inputs = solver.smoothed(inputs)
    planted_feet = solver.offline_contacts(inputs) if offline else solver.causal_contacts(inputs)
    track = solver.solve(walk.pose_vectors(names), inputs, planted_feet)
    known = ground_distance(walk.root_positions)
    assert known > 3.0  # m
    assert ground_distance(track.root_positions) == pytest.approx(known, rel=0.05)
    assert track.root_positions[0, [0, 2]] == pytest.approx([0.0, 0.0])  # from the origin
    assert 0.1 < track.contacts.mean() < 0.95


def planted_spans(contacts):
    """``[(foot, first, stop)]`` of the runs of planted frames."""
    spans = []
    for foot in range(contacts.shape[1]):
        flags = np.concatenate([[False], contacts[:, foot], [False]]).astype(np.int8)
        edges = np.flatnonzero(np.diff(flags))
        spans += [(foot, a, b) for a, b in zip(edges[::2], edges[1::2])]
    return spans


@pytest.mark.parametrize("causal", [True, False])
def test_a_planted_foot_stays_within_a_centimetre(package, database, causal):
    track = synthesize_take(package, take_frames(database, "07_02"), causal=causal)
    legs = Legs(package.skeleton, package.joint_names)
    positions, _ = legs.kinematics(track.poses)
    points = (positions[:, legs.points] + track.root_positions[:, None, :]).reshape(-1, 2, 2, 3)
    spans = planted_spans(track.contacts)
    assert len(spans) >= 4  # a walk of 2.7 s: a few steps
    for foot, first, stop in spans:
        # the joint the foot stands on (its foot or toe joint; it may roll from one onto the
        # other) does not move: frame to frame, one of them stays, and in all by under 1 cm
        # live (1.5 cm offline, whose look-ahead contacts release over a centred window)
        steps = np.linalg.norm(np.diff(points[first:stop, foot], axis=0), axis=-1).min(axis=1)
        assert steps.sum() < (0.01 if causal else 0.015), (foot, first, stop, steps.sum())  # m


def test_live_steps_equal_the_run_bit_for_bit_and_the_offline_solve_is_deterministic(
        package, database):
    frames = take_frames(database, "09_01")
    live = RootMotionSynthesizer(package)
    steps = [live.step(c) for c in frames]
    live.reset()
    track = live.run(frames)
    assert np.array_equal(np.array([s.pose for s in steps]), track.poses)
    assert np.array_equal(np.array([s.root_position for s in steps]), track.root_positions)
    assert np.array_equal(np.array([s.contacts for s in steps]), track.contacts)
    first, again = (synthesize_take(package, frames) for _ in range(2))
    assert np.array_equal(first.poses, again.poses)
    assert np.array_equal(first.root_positions, again.root_positions)


def test_the_synthesized_walk_travels_and_stands_on_the_floor(package, database):
    for causal in (True, False):
        track = synthesize_take(package, take_frames(database, "07_01"), causal=causal)
        captured = ground_distance(take_roots(database, "07_01"))
        assert ground_distance(track.root_positions) == pytest.approx(captured, rel=0.15)
        legs = Legs(package.skeleton, package.joint_names)
        positions, _ = legs.kinematics(track.poses)
        lowest = (positions[:, legs.points, 1] + track.root_positions[:, None, 1]).min(axis=1)
        floors = package.foot_heights * legs.length
        assert lowest.min() > floors.min() - 1e-3  # never below the floor (IK within 1 mm)
        assert np.median(lowest) == pytest.approx(floors.min(), abs=0.03)  # and on it


def test_in_place_keeps_the_root_over_the_origin_and_solves_the_rest(package, database):
    frames = take_frames(database, "07_01")
    moving = synthesize_take(package, frames)
    still = synthesize_take(package, frames, in_place=True)
    assert np.all(still.root_positions[:, [0, 2]] == 0.0)
    assert np.array_equal(still.root_positions[:, 1], moving.root_positions[:, 1])
    assert np.array_equal(still.contacts, moving.contacts)
    assert np.array_equal(still.poses, moving.poses)
    assert ground_distance(moving.root_positions) > 2.0
    live = RootMotionSynthesizer(package, in_place=True)
    assert all(np.all(live.step(c).root_position[[0, 2]] == 0.0) for c in frames[:30])


def test_another_skeleton_gets_root_motion_in_its_own_leg_lengths(package, database):
    tall = read_take(take_path("13_39"))[0].skeleton  # subject 13, longer legs than 07's
    frames = take_frames(database, "07_01")
    own = synthesize_take(package, frames)
    other = synthesize_take(package, frames, skeleton=tall)
    ratio = leg_length(tall) / leg_length(package.skeleton)
    assert abs(ratio - 1.0) > 0.02
    assert ground_distance(other.root_positions) == pytest.approx(
        ratio * ground_distance(own.root_positions), rel=0.1)
    assert np.median(other.root_positions[:, 1]) == pytest.approx(
        ratio * np.median(own.root_positions[:, 1]), rel=0.05)


def test_methods_without_matches_stay_in_place(database):
    package = fit_package("knn", database)
    frames = take_frames(database, "07_01")
    track = synthesize_take(package, frames)
    assert np.all(track.root_positions[:, [0, 2]] == 0.0)
    assert np.all(track.root_positions[:, 1] == track.root_positions[0, 1])
    assert not track.contacts.any()
    assert np.array_equal(track.poses, package.model.synthesizer().run(frames))


def test_solve_root_motion_takes_the_live_and_the_offline_solves_matches(package, database):
    frames = take_frames(database, "09_01")
    live = RootMotionSynthesizer(package)
    matcher = live.matchers()[0]
    matcher.blend_log = []
    poses = live.synthesizer.run(frames)
    matched = [MatchedFrames.of_blends(matcher.blend_log, package.model.n_blend)]
    assert matched[0].rows.shape == (len(frames), package.model.n_blend)
    assert np.allclose(matched[0].weights.sum(axis=1), 1.0)
    track = solve_root_motion(package, poses, matched, causal=True)
    expected = synthesize_take(package, frames, causal=True)
    assert np.array_equal(track.root_positions, expected.root_positions)
    solution = solve_take(package, frames)  # the offline solve's poses and matches
    track = solve_root_motion(package, solution.poses, solution.matched, causal=False)
    expected = synthesize_take(package, frames)
    assert np.array_equal(track.root_positions, expected.root_positions)
    assert np.array_equal(expected.synthesized, solution.poses)


# ------------------------------------------------------------------------------ metrics
def test_the_capture_against_itself_scores_no_error(walk):
    roots = walk.root_positions
    assert root_metrics.travel_errors(roots, roots, FPS) == pytest.approx(0.0)
    assert root_metrics.height_errors(roots + [0.0, 0.3, 0.0], roots) == pytest.approx(0.0)
    assert root_metrics.heading_errors(walk.rotations[:, 0], walk.rotations[:, 0],
                                       FPS) == pytest.approx(0.0)
    still = roots.copy()
    still[:, [0, 2]] = 0.0
    assert root_metrics.travel_errors(still, roots, FPS) == pytest.approx(100.0)
    positions, _ = walk.forward_kinematics()
    points = positions[:, root_metrics.contact_points(walk.skeleton)]
    feet = root_metrics.foot_errors(points, None, points, FPS)
    assert np.array_equal(feet["skate"], feet["skate_capture"]) and feet["float"] is None
    assert 2.0 < feet["skate_capture"].mean() < 15.0  # cm/s: the capture's own, about 8
    assert feet["float_capture"].mean() < 2.0  # cm


def test_windows_cover_the_take():
    assert root_metrics.windows(50, FPS) == [(0, 49)]
    spans = root_metrics.windows(300, FPS)
    assert spans[0] == (0, 120) and spans[-1][1] == 299
    assert all(b - a == 120 for a, b in spans)


# ------------------------------------------------------------------------------ model files
def edited_model(path, tmp_path, **changes):
    """A copy of the model file ``path`` with members replaced (None: removed)."""
    stored = dict(np.load(path))
    for key, value in changes.items():
        key = key.replace("__", "/")
        if value is None:
            stored.pop(key)
        else:
            stored[key] = value
    out = tmp_path / "edited.npz"
    np.savez(out, **stored)
    return out


@pytest.mark.parametrize("changes, fragment", [
    ({"model__root_motion": np.zeros((7, 8), dtype=np.float16)}, "model/root_motion"),
    ({"model__root_motion": np.zeros((5, 3), dtype=np.float16)}, "model/root_motion"),
    ({"foot_heights": np.zeros(3)}, "foot_heights"),
    ({"foot_heights": np.array([0.1, np.nan, 0.1, 0.1])}, "foot_heights"),
])
def test_damaged_root_data_in_a_model_file_is_named(database, tmp_path, changes, fragment):
    from mocap_core.errors import ModelFileError

    path = tmp_path / "match.npz"
    save_model(path, fit_package("match", database))
    with pytest.raises(ModelFileError, match=fragment):
        load_model(edited_model(path, tmp_path, **changes))


def test_a_model_without_foot_heights_stays_in_place(database, tmp_path):
    path = tmp_path / "match.npz"
    save_model(path, fit_package("match", database))
    package = load_model(edited_model(path, tmp_path, foot_heights=None))
    assert package.foot_heights is None
    track = synthesize_take(package, take_frames(database, "07_01")[:60])
    assert np.all(track.root_positions[:, [0, 2]] == 0.0) and not track.contacts.any()


def test_synthesize_writes_the_root_into_the_bvh(package, database, tmp_path):
    from mocap_core.bvh import read_bvh
    from mocap_core.cli import main

    model = tmp_path / "match.npz"
    save_model(model, package)
    db_path = tmp_path / "db.npz"
    database.save(db_path)
    moving, still = tmp_path / "moving.bvh", tmp_path / "still.bvh"
    assert main(["synthesize", str(model), str(db_path), "--take", "07_01", "-o",
                 str(moving)]) == 0
    assert main(["synthesize", str(model), str(db_path), "--take", "07_01", "-o",
                 str(still), "--in-place"]) == 0
    walked, stayed = read_bvh(moving), read_bvh(still)
    captured = ground_distance(take_roots(database, "07_01"))
    assert ground_distance(walked.root_positions) == pytest.approx(captured, rel=0.15)
    assert np.abs(stayed.root_positions[:, [0, 2]]).max() < 1e-5
    assert stayed.root_positions[:, 1] == pytest.approx(walked.root_positions[:, 1], abs=1e-5)
    positions, _ = walked.forward_kinematics()
    toes = [walked.skeleton.index(name) for name in ("LeftToeBase", "RightToeBase")]
    assert np.median(positions[:, toes, 1].min(axis=1)) == pytest.approx(
        package.foot_heights[[1, 3]].min() * leg_length(package.skeleton), abs=0.03)  # floor


def test_a_track_starts_facing_the_heading_it_is_given(package, database):
    frames = take_frames(database, "07_01")
    live = RootMotionSynthesizer(package)
    ahead = live.run(frames).root_positions[-1]
    live.reset(heading=np.pi / 2)  # facing +X
    turned = live.run(frames).root_positions[-1]
    assert np.hypot(*turned[[0, 2]]) == pytest.approx(np.hypot(*ahead[[0, 2]]), rel=1e-6)
    assert np.arctan2(turned[0], turned[2]) == pytest.approx(
        np.arctan2(ahead[0], ahead[2]) + np.pi / 2, abs=1e-6)


def test_legs_without_toes_stand_on_their_feet_and_no_legs_stay_in_place():
    from mocap_core.skeleton import Skeleton

    names = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot",
             "Spine"]
    parents = [-1, 0, 1, 2, 0, 4, 5, 0]
    offsets = [[0, 1, 0], [0.1, 0, 0], [0, -0.45, 0], [0, -0.4, 0], [-0.1, 0, 0],
               [0, -0.45, 0], [0, -0.4, 0], [0, 0.2, 0]]
    skeleton = Skeleton(names, parents, offsets)
    legs = Legs(skeleton, names)
    assert leg_length(skeleton) == pytest.approx(0.85)
    feet = [legs.joints[row] for row in legs.points]
    assert feet == [3, 3, 6, 6]  # each foot stands in for its missing toe
    positions, _ = legs.kinematics(quat.identity((1, len(names))).reshape(1, -1))
    assert positions[0, legs.points, 1] == pytest.approx([-0.85] * 4)
    with pytest.raises(ValueError, match="two legs"):
        Legs(Skeleton(["Hips", "Spine"], [-1, 0], [[0, 1, 0], [0, 0.2, 0]]), ["Hips"])
