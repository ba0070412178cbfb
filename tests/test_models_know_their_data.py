"""Models know their data: the database's joint order, a non-CMU skeleton's names and the frame
rate change nothing they should not (every registered method)."""

import numpy as np
import pytest

from mocap_core import (METHODS, Motion, Skeleton, build_database, evaluate_packages,
                        fit_package, load_test_takes, read_bvh, write_bvh)
from mocap_core.data import cmu_index
from mocap_core.evaluation.metrics import joint_angle_error
from mocap_core.methods.matching import MotionMatchingModel
from mocap_core.methods.synthesis import PoseFilter
from mocap_core.skeleton import CMU_DEFAULT_JOINTS
from contract_params import small_params

TRAIN_TAKES = ("02_01", "07_01", "08_01", "09_01", "02_04")
TEST_TAKE = "02_02"  # a held-out walk of the fixed split
SEEDS = (1001,)
#: The default joints with the arms first, then the spine, then the legs.
REORDERED = list(CMU_DEFAULT_JOINTS[15:] + CMU_DEFAULT_JOINTS[9:15] + CMU_DEFAULT_JOINTS[:9])
#: CMU joint -> a Daz (CMU Daz-friendly / Genesis) name.
DAZ_NAMES = {
    "Hips": "hip", "LowerBack": "abdomen", "Spine": "abdomen2", "Spine1": "chest",
    "Neck": "neck", "Neck1": "neckUpper", "Head": "head",
    **{f"{side}{cmu}": f"{letter}{daz}" for side, letter in (("Left", "l"), ("Right", "r"))
       for cmu, daz in (("Shoulder", "Collar"), ("Arm", "Shldr"), ("ForeArm", "ForeArm"),
                        ("Hand", "Hand"), ("UpLeg", "Thigh"), ("Leg", "Shin"), ("Foot", "Foot"),
                        ("ToeBase", "Toe"))},
    "LHipJoint": "lButtock", "RHipJoint": "rButtock", "LeftFingerBase": "lIndex1",
    "LeftHandIndex1": "lIndex2", "LThumb": "lThumb1", "RightFingerBase": "rIndex1",
    "RightHandIndex1": "rIndex2", "RThumb": "rThumb1",
}  # fmt: skip


def embedded(*clips):
    by_clip = {info.clip_id: info.path for info in cmu_index()}
    return [by_clip[clip] for clip in clips]


@pytest.fixture(scope="module")
def test_take():
    return load_test_takes(embedded(TEST_TAKE))


def per_joint_errors(method, database, takes, **options):
    """``{joint: mean angle error deg}`` of ``method`` trained on ``database`` with the contract
    tests' small parameters and ``options``."""
    package = fit_package(method, database, **{**small_params(method), **options})
    report = evaluate_packages([package], takes, seeds=SEEDS).reports[0]
    return {joint: entry["joint_angle_deg"] for joint, entry in report["per_joint"].items()}


# ------------------------------------------------------------------- the joints' order

@pytest.fixture(scope="module")
def databases(take_database):
    """The same takes with the default joint order and with the arms first."""
    return take_database(*TRAIN_TAKES), take_database(*TRAIN_TAKES, joint_names=REORDERED)


#: Largest change of a per-joint error (deg) that a new joint order may make: the summation
#: order of pose-space sums changes with the columns (rounding only); a joint read in another's
#: place would change its error by degrees.
REORDER_TOLERANCE_DEG = 0.01

#: Methods that cluster an eigen-decomposed embedding of the poses. LLE's bottom eigenvalues
#: are nearly degenerate on these takes, so a rounding-level change (a column permutation, a
#: BLAS thread count, another CPU) turns the embedding's basis and with it the Gaussian
#: mixture's clusters: per-joint errors moved by up to 5.7 deg on this machine. Their reordering
#: test fits one cluster, where every step that handles joints (the mean pose, the hemisphere
#: alignment, the RBF targets, the per-joint renormalization, the names) still runs; the
#: mean pose is checked with the defaults by the test after it.
CLUSTERED_EMBEDDINGS = {"lle": {"n_clusters": 1}, "pca": {"n_clusters": 1}}


@pytest.mark.parametrize("method", list(METHODS))
def test_reordering_the_joints_leaves_every_per_joint_error_unchanged(method, databases,
                                                                      test_take):
    default, reordered = databases
    assert default.joint_names != reordered.joint_names
    options = CLUSTERED_EMBEDDINGS.get(method, {})
    before = per_joint_errors(method, default, test_take, **options)
    after = per_joint_errors(method, reordered, test_take, **options)
    assert set(before) == set(after) == set(CMU_DEFAULT_JOINTS)
    for joint in CMU_DEFAULT_JOINTS:
        assert after[joint] == pytest.approx(before[joint], abs=REORDER_TOLERANCE_DEG), joint


@pytest.mark.parametrize("embedding", sorted(CLUSTERED_EMBEDDINGS))
def test_reordering_the_joints_reorders_what_an_embedding_method_learns_of_the_poses(
        embedding, databases):
    """With its defaults (clusters by BIC), an embedding method learns the same sensor
    standardization and the same mean pose, its columns in the new joint order: what its fit
    learns before the (not rounding-stable) embedding."""
    default, reordered = databases
    first, second = (fit_package(embedding, database).model for database in databases)
    joints = [default.joint_names.index(name) for name in reordered.joint_names]
    columns = (4 * np.array(joints)[:, None] + np.arange(4)).reshape(-1)
    np.testing.assert_allclose(first.pose_reference_[columns], second.pose_reference_,
                               atol=1e-6)
    for name in ("c_mean_", "c_scale_"):
        np.testing.assert_allclose(getattr(first, name), getattr(second, name), rtol=1e-6)
    assert first.n_outputs_ == second.n_outputs_ == 4 * len(CMU_DEFAULT_JOINTS)


# ------------------------------------------------------------------- a Daz skeleton

def rewritten_take(source, target, daz):
    """Write the CMU take ``source`` as ``target``; with ``daz``, on a Daz-named skeleton whose
    hierarchy lists the spine and arms before the legs (as Daz's does): same motion, other
    names and order (both written alike, so they round the same)."""
    motion = read_bvh(source)
    skeleton = motion.skeleton
    order = _spine_first(skeleton) if daz else list(range(skeleton.n_joints))
    position = {old: new for new, old in enumerate(order)}
    names = [DAZ_NAMES[skeleton.names[j]] if daz else skeleton.names[j] for j in order]
    renamed = Skeleton(names, [-1 if skeleton.parents[j] < 0 else position[skeleton.parents[j]]
                               for j in order], skeleton.offsets[order],
                       {position[j]: offset for j, offset in skeleton.end_sites.items()})
    write_bvh(target, Motion(renamed, motion.root_positions, motion.rotations[:, order],
                             motion.fps, name=motion.name))
    return target


def _spine_first(skeleton):
    """Joint indices in a depth-first order that visits each joint's LowerBack-side child
    (the spine) before the legs."""
    def visit(joint):
        children = sorted(skeleton.children(joint),
                          key=lambda c: skeleton.names[c] != "LowerBack")
        return [joint] + [j for child in children for j in visit(child)]
    return visit(0)


@pytest.fixture(scope="module")
def daz_and_cmu(tmp_path_factory):
    """Databases of the same takes on the CMU skeleton and on the Daz one (joints in Daz's
    order), both with the default sensor layout (CMU bone names), and each one's test take."""
    folder = tmp_path_factory.mktemp("daz")
    found = {}
    for kind in ("cmu", "daz"):
        takes = [rewritten_take(path, folder / f"{kind}_{path.name.split('.')[0]}.bvh",
                                daz=kind == "daz") for path in embedded(*TRAIN_TAKES, TEST_TAKE)]
        skeleton = read_bvh(takes[0]).skeleton
        wanted = {DAZ_NAMES[name] if kind == "daz" else name for name in CMU_DEFAULT_JOINTS}
        joints = [name for name in skeleton.names if name in wanted]
        found[kind] = (build_database(takes[:-1], progress=False, joint_names=joints),
                       load_test_takes(takes[-1:]))
    return found["cmu"], found["daz"]


def test_on_a_daz_skeleton_the_leg_sensors_drive_the_legs(daz_and_cmu):
    (cmu, _), (daz, _) = daz_and_cmu
    assert daz.joint_names[:2] == ["hip", "abdomen"] and daz.joint_names[-1] == "rToe"
    np.testing.assert_array_equal(daz.c, cmu.c)  # the sensors find their Daz bones
    model = fit_package("parts", daz).model
    (legs,) = model.limb_joints_
    assert [daz.joint_names[j] for j in legs] == ["lThigh", "lShin", "lFoot", "lToe",
                                                  "rThigh", "rShin", "rFoot", "rToe"]
    (sensors,) = model.limb_sensors_
    assert [daz.sensor_names[s] for s in sensors] == ["left_shin", "left_thigh", "right_shin",
                                                      "right_thigh"]
    # the legs follow the leg sensors only: other arm readings leave them as they are
    frames = daz.c[daz.take_slice(2)]
    other_arms = frames.copy()
    other_arms[:, :12] = daz.c[daz.take_slice(0)][:len(frames), :12]
    columns = (4 * legs[:, None] + np.arange(4)).reshape(-1)
    plain = model.synthesizer().run(frames)
    changed = model.synthesizer().run(other_arms)
    np.testing.assert_array_equal(changed[:, columns], plain[:, columns])
    assert not np.allclose(changed, plain)  # the trunk (and the arms) did read them
    other_legs = frames.copy()
    other_legs[:, 12:] = daz.c[daz.take_slice(0)][:len(frames), 12:]
    assert joint_angle_error(model.synthesizer().run(other_legs)[:, columns],
                             plain[:, columns]).mean() > 5.0


def test_a_daz_skeleton_gives_the_cmu_skeletons_errors_joint_for_joint(daz_and_cmu):
    (cmu, cmu_test), (daz, daz_test) = daz_and_cmu
    on_cmu = per_joint_errors("parts", cmu, cmu_test)
    on_daz = per_joint_errors("parts", daz, daz_test)
    for joint, error in on_cmu.items():
        assert on_daz[DAZ_NAMES[joint]] == pytest.approx(error, abs=REORDER_TOLERANCE_DEG), joint


# ------------------------------------------------------------------- the frame rate

@pytest.fixture(scope="module")
def rates(take_database):
    """``{fps: database}`` of the same takes at 60 and 30 Hz."""
    return {fps: take_database(*TRAIN_TAKES, "05_03", "06_08", fps=fps) for fps in (60.0, 30.0)}


@pytest.mark.parametrize("method", list(METHODS))
def test_a_30_fps_database_trains_a_model_that_behaves_like_the_60_fps_one(method, rates,
                                                                           test_take):
    """The same held-out take at 30 and 60 Hz: the 30 Hz model is about as accurate as the
    60 Hz one, and its output is close to the 60 Hz output at the same instants (frames 0, 2,
    4, ... of the 60 Hz output), closer than either is to the truth."""
    (take,) = test_take
    outputs, errors = {}, {}
    for fps, database in rates.items():
        package = fit_package(method, database, **small_params(method))
        readings = take.sensor_frames(package.layout, fps, SEEDS[0])
        outputs[fps] = package.model.synthesizer().run(readings)
        truth = take.true_poses(package.joint_names, fps)
        errors[fps] = joint_angle_error(outputs[fps], truth)[:, 1:].mean()
    n = min(len(outputs[30.0]), len(outputs[60.0][::2]))
    apart = joint_angle_error(outputs[30.0][:n], outputs[60.0][::2][:n])[:, 1:].mean()
    assert abs(errors[30.0] - errors[60.0]) < 1.5
    assert apart < errors[60.0]


@pytest.mark.parametrize("fps", [30.0, 60.0, 120.0])
def test_the_lead_is_the_same_time_ahead_at_every_rate(fps, take_database):
    """A database take played back to a matcher with a lead of 0.1 s shows the pose 0.1 s on,
    whatever the rate (6 frames at 60 Hz, 3 at 30 Hz). (The first 0.05 s are left out: at a
    high rate the first frames can repeat one reading, and then tie.)"""
    database = take_database("09_01", "02_03", fps=fps)
    model = MotionMatchingModel(lead=0.1, smoothing=0.0).fit(database)
    frames = database.take_slice(1)
    out = model.synthesizer().run(database.c[frames])
    ahead, start = round(0.1 * fps), round(0.05 * fps)
    q = database.q[frames]
    assert joint_angle_error(out[start:-ahead], q[start + ahead:]).max() < 0.05


@pytest.mark.parametrize("fps", [30.0, 60.0, 120.0])
def test_a_smoothing_half_life_is_in_seconds(fps):
    """A frame 1/30 s old weighs a quarter of the current one's weight after a half-life of
    1/60 s, at any rate: the filter's per-frame factor is 0.5 ** (1 / (half-life * fps))."""
    pose_filter = PoseFilter.of_half_life(1 / 60, passes=1, fps=fps)
    frames_back = round(fps / 30)
    assert pose_filter.smoothing ** frames_back == pytest.approx(0.25)
