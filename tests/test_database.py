"""The motion database: building from real BVH takes, the file format, and every error path."""

import gzip
import json
import lzma
import shutil
import time

import numpy as np
import pytest

from mocap_core import data
from mocap_core.bvh import read_bvh
from mocap_core.cleaning import clean_outliers
from mocap_core.build import build_database, has_tpose_frame, read_take
from mocap_core.database import Database, load_database
from mocap_core.errors import BVHError, DatabaseError
from mocap_core.sensorfile import write_sensor_csv
from mocap_core import SensorLayout, simulate_readings
from mocap_core.skeleton import CMU_DEFAULT_JOINTS
from mocap_core.sync import mocap_strike

from conftest import CMU_TEST_TAKES

INDEX = {info.clip_id: info for info in CMU_TEST_TAKES}
SHARED_NAMES = sorted(INDEX)


def expected_frames(file_frames, fps=60.0):
    """Frames at ``fps`` of a 120 fps CMU take of ``file_frames`` frames once its T-pose is gone."""
    return int(np.floor((file_frames - 2) / 120.0 * fps + 1e-9)) + 1


def quaternion_norms(q):
    return np.linalg.norm(q.reshape(len(q), -1, 4).astype(np.float64), axis=2)


@pytest.fixture(scope="module")
def all_takes(cmu_dir):
    """The database of the 42 test CMU takes (built once; the build time is printed)."""
    start = time.perf_counter()
    database = build_database([cmu_dir], progress=False)
    print(f"\nbuilt 42 takes in {time.perf_counter() - start:.1f} s")
    return database


@pytest.fixture(scope="module")
def small(cmu_dir):
    """Two short real takes (run 09_03, walk 08_01)."""
    return build_database([cmu_dir / "09_03.bvh", cmu_dir / "08_01.bvh"],
                          progress=False)


def test_all_shared_takes(all_takes):
    db = all_takes
    assert db.take_names == SHARED_NAMES
    assert db.take_actions == [INDEX[name].action for name in SHARED_NAMES]
    assert len(set(db.take_actions)) == 7
    per_take = np.bincount(db.take, minlength=42)
    assert list(per_take) == [expected_frames(INDEX[name].frames) for name in SHARED_NAMES]
    assert db.n_frames == per_take.sum() and db.fps == 60.0
    assert db.c.shape == (db.n_frames, 24) and db.c.dtype == np.float32
    assert db.q.shape == (db.n_frames, 4 * 21) and db.q.dtype == np.float32
    assert db.joint_names == list(CMU_DEFAULT_JOINTS)
    assert db.skeleton.n_joints == 31
    assert np.all(np.isfinite(db.c)) and np.all(np.isfinite(db.root_position))
    assert np.allclose(quaternion_norms(db.q), 1.0, atol=1e-5)
    assert all(t["tpose_dropped"] and t["sensors"] == "simulated" for t in db.metadata["takes"])
    assert [t["seed"] for t in db.metadata["takes"]] == list(range(42))
    # Metres: CMU hips ride about 0.9 m above the floor; sensors read about 1 g on average.
    assert 0.7 < np.median(db.root_position[:, 1]) < 1.2
    sensor_norms = np.linalg.norm(db.c.reshape(db.n_frames, 8, 3), axis=2)
    assert np.allclose(np.median(sensor_norms, axis=0), 1.0, atol=0.15)


def test_all_takes_duration_and_actions(all_takes):
    frames = all_takes.action_frames()
    assert set(frames) == {"walk", "run", "jump", "boxing", "swing", "basketball", "dance"}
    assert sum(frames.values()) == all_takes.n_frames
    assert all_takes.duration == pytest.approx(all_takes.n_frames / 60.0)
    assert all_takes.outliers_replaced() == sum(
        t["outliers_replaced"] for t in all_takes.metadata["takes"])


@pytest.mark.parametrize("index", range(42), ids=SHARED_NAMES)
def test_each_take_alone_equals_its_part_of_the_whole(index, all_takes, cmu_dir):
    """Take i of the whole database is simulated with seed 0 + i: alone with seed i it is the same."""
    name = SHARED_NAMES[index]
    alone = build_database([cmu_dir / f"{name}.bvh"], seed=index, progress=False)
    part = all_takes.take_slice(index)
    assert alone.take_names == [name] and alone.take_actions == [INDEX[name].action]
    assert alone.n_frames == expected_frames(INDEX[name].frames)
    assert np.array_equal(alone.c, all_takes.c[part])
    assert np.array_equal(alone.q, all_takes.q[part])
    assert np.array_equal(alone.root_position, all_takes.root_position[part])


def test_pose_is_the_resampled_motion_without_tpose(cmu_dir, small):
    motion = read_bvh(cmu_dir / "09_03.bvh").drop_frames(1).resample(60.0)
    part = small.take_slice(0)
    assert np.array_equal(small.q[part], motion.pose_vectors(small.joint_names))
    assert np.array_equal(small.root_position[part], motion.root_positions.astype(np.float32))


def test_tpose_rule_on_cmu_takes_and_other_files(cmu_dir, repo_root):
    """Every CMU take's T-pose is found (test_all_shared_takes); none is left once dropped."""
    for path in sorted(cmu_dir.glob("*.bvh"))[::8]:
        motion = read_bvh(path)
        assert has_tpose_frame(motion), path.name
        assert not has_tpose_frame(motion.drop_frames(1)), path.name
    assert has_tpose_frame(read_bvh(repo_root / "tests/data/db_positions_yxz_cm.bvh"))
    assert not has_tpose_frame(read_bvh(repo_root / "tests/data/db_blender_xyz.bvh"))


def test_same_seed_same_database_other_seed_other_readings(cmu_dir, small):
    inputs = [cmu_dir / "09_03.bvh", cmu_dir / "08_01.bvh"]
    again = build_database(inputs, progress=False)
    other = build_database(inputs, seed=5, progress=False)
    assert np.array_equal(again.c, small.c)
    assert not np.array_equal(other.c, small.c)
    assert np.array_equal(other.q, small.q)
    assert other.seed == 5 and [t["seed"] for t in other.metadata["takes"]] == [5, 6]


def test_other_exporters(repo_root):
    """A 30 fps XYZ file with CRLF and tabs, and a 100 fps YXZ file in cm with a T-pose frame."""
    blender = repo_root / "tests/data/db_blender_xyz.bvh"
    cm = repo_root / "tests/data/db_positions_yxz_cm.bvh"
    db = build_database([blender], progress=False)
    assert db.n_frames == int(np.floor(74 / 30 * 60 + 1e-9)) + 1
    assert db.metadata["takes"][0]["tpose_dropped"] is False
    assert db.take_actions == [""]
    assert "Chest" in db.joint_names and db.c.shape == (db.n_frames, 24)
    db_cm = build_database([cm], fps=50.0, progress=False)
    assert db_cm.metadata["takes"][0]["tpose_dropped"] is True
    assert db_cm.n_frames == int(np.floor(219 / 100 * 50 + 1e-9)) + 1
    assert 0.85 < db_cm.root_position[0, 1] < 1.05  # 95 cm read as metres
    assert np.allclose(quaternion_norms(db_cm.q), 1.0, atol=1e-5)


def test_mixamo_export_with_a_layout_of_its_bones(repo_root):
    """A Mixamo-style file (``mixamorig:`` names, CRLF): sensor bones resolve through aliases."""
    default = SensorLayout.default()
    layout = SensorLayout([spec for spec in default.sensors if not spec.name.startswith("right_")
                           or spec.name.endswith(("shin", "thigh"))])
    db = build_database([repo_root / "tests/data/mixamo_like_crlf.bvh"], layout=layout,
                        progress=False)
    assert db.c.shape == (7, 18)  # 4 frames at 30 fps: 0.1 s at 60 fps
    assert db.skeleton.names[0] == "mixamorig:Hips"
    assert not any("HeadTop_End" in name or "Index" in name for name in db.joint_names)
    assert np.all(np.isfinite(db.c))


def test_a_take_without_the_sensor_bones_names_the_file(tmp_path):
    take = tmp_path / "arm_only.bvh"
    take.write_text("HIERARCHY\nROOT Base\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
                    "Zposition Zrotation Yrotation Xrotation\n JOINT Elbow\n {\n  OFFSET 0 1 0\n"
                    "  CHANNELS 3 Zrotation Yrotation Xrotation\n  End Site\n  {\n   OFFSET 0 1 0"
                    "\n  }\n }\n}\nMOTION\nFrames: 3\nFrame Time: 0.01\n"
                    + "0 0 0 0 0 0 0 0 0\n" * 3)
    with pytest.raises(DatabaseError, match="arm_only.bvh.*left_forearm"):
        build_database([take], progress=False)


def test_mixed_hierarchies_are_refused_naming_the_file(cmu_dir, repo_root):
    other = repo_root / "tests/data/db_blender_xyz.bvh"
    with pytest.raises(DatabaseError, match="db_blender_xyz.bvh.*hierarchy"):
        build_database([cmu_dir / "09_03.bvh", other], progress=False)


def test_folders_are_searched_recursively_for_compressed_takes(tmp_path, cmu_dir, small):
    (tmp_path / "a" / "b").mkdir(parents=True)
    original = cmu_dir / "09_03.bvh"
    (tmp_path / "a" / "09_03.bvh.gz").write_bytes(gzip.compress(original.read_bytes()))
    (tmp_path / "a" / "b" / "08_01.bvh.xz").write_bytes(
        lzma.compress((cmu_dir / "08_01.bvh").read_bytes()))
    (tmp_path / "a" / "notes.txt").write_text("not a take")
    db = build_database([tmp_path], progress=False)
    assert db.take_names == ["09_03", "08_01"]  # sorted by path: a/09_03... before a/b/08_01...
    assert db.take_actions == ["run", "walk"]
    assert np.array_equal(db.q, small.q)


def test_embedded_default_takes_build(small):
    paths = [p for p in data.default_takes() if p.name in ("08_01.bvh.xz", "09_03.bvh.xz")]
    db = build_database(paths, progress=False)
    assert db.take_names == ["08_01", "09_03"]
    assert np.array_equal(db.q[db.take_slice(1)], small.q[small.take_slice(0)])


def test_joint_selection_and_unknown_joint(cmu_dir):
    take = cmu_dir / "09_03.bvh"
    db = build_database([take], joint_names=["Hips", "LeftForeArm"], progress=False)
    assert db.joint_names == ["Hips", "LeftForeArm"] and db.q.shape[1] == 8
    with pytest.raises(DatabaseError, match="09_03.bvh.*Tail"):
        build_database([take], joint_names=["Hips", "Tail"], progress=False)
    with pytest.raises(DatabaseError, match="09_03.bvh.*no joints"):
        build_database([take], joint_names=[], progress=False)


def test_custom_layout_sets_the_channels(cmu_dir):
    default = SensorLayout.default()
    layout = SensorLayout(default.sensors[:2])
    db = build_database([cmu_dir / "09_03.bvh"], layout=layout, progress=False)
    assert db.c.shape == (db.n_frames, 6)
    assert db.layout.names == default.names[:2]


def test_malformed_bvh_names_the_file(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    with pytest.raises(BVHError, match="broken.bvh"):
        build_database([bad], progress=False)


def test_missing_input_and_empty_folder(tmp_path):
    with pytest.raises(DatabaseError, match="nothing_here.bvh"):
        build_database([tmp_path / "nothing_here.bvh"], progress=False)
    with pytest.raises(DatabaseError, match="no BVH files"):
        build_database([tmp_path], progress=False)


def test_real_recording_beside_the_take_is_aligned_by_the_strike(tmp_path, cmu_dir):
    """take.csv beside take.bvh replaces the simulation; the strike offset lines it up."""
    take = tmp_path / "02_05.bvh"
    shutil.copy(cmu_dir / "02_05.bvh", take)
    motion, _ = read_take(take)
    resampled = motion.resample(60.0)
    hand = resampled.forward_kinematics()[0][:, resampled.skeleton.index("RightHand")]
    contact = mocap_strike(hand, 60.0)
    lag = 45  # the recording started 45 frames (0.75 s) before the mocap
    layout = SensorLayout.default()
    readings = simulate_readings(motion, layout, seed=3, fps=60.0).astype(np.float64)
    # the recording started 45 frames before the mocap and runs on 5 frames after it (the
    # detected offset may be off by a frame or two: the pulse has two edges)
    recorded = np.concatenate([np.repeat(readings[:1], lag, axis=0), readings,
                               np.repeat(readings[-1:], 5, axis=0)])
    recorded[contact + lag : contact + lag + 2, 6:9] += 2.5  # the fist strike on right_forearm
    times = 10.0 + np.arange(len(recorded)) / 60.0
    write_sensor_csv(tmp_path / "02_05.csv", times, recorded.astype(np.float32), layout.names)

    db = build_database([take], progress=False)
    meta = db.metadata["takes"][0]
    assert meta["sensors"] == "recording" and meta["recording"].endswith("02_05.csv")
    assert abs(meta["strike_offset"] - lag) <= 2
    offset = meta["strike_offset"]
    expected = clean_outliers(recorded[offset : offset + db.n_frames], layout.range_g()).frames
    assert np.allclose(db.c, expected, atol=1e-4)


# ----------------------------------------------------------------------------- file format


def test_save_load_round_trip_is_bit_for_bit(tmp_path, small):
    path = tmp_path / "db.npz"
    small.save(path)
    loaded = Database.load(path)
    for field in ("c", "q", "root_position", "take"):
        original, read = getattr(small, field), getattr(loaded, field)
        assert read.dtype == original.dtype and np.array_equal(read, original), field
    assert loaded.take_names == small.take_names and loaded.take_actions == small.take_actions
    assert loaded.fps == small.fps and loaded.seed == small.seed
    assert loaded.joint_names == small.joint_names
    assert loaded.metadata == json.loads(json.dumps(small.metadata))
    assert loaded.skeleton.names == small.skeleton.names
    assert np.array_equal(loaded.skeleton.parents, small.skeleton.parents)
    assert np.array_equal(loaded.skeleton.offsets, small.skeleton.offsets)
    assert loaded.skeleton.end_sites.keys() == small.skeleton.end_sites.keys()
    assert all(np.array_equal(loaded.skeleton.end_sites[j], small.skeleton.end_sites[j])
               for j in small.skeleton.end_sites)
    assert loaded.layout.to_json() == small.layout.to_json()
    assert loaded.summary() == small.summary()
    with np.load(path, allow_pickle=False) as npz:
        assert str(npz["format"]) == "mocap-database" and int(npz["version"]) == 1
        assert all(npz[key].dtype != object for key in npz.files)


def test_take_slice_and_select_takes(small):
    first, second = small.take_slice(0), small.take_slice(1)
    assert first.start == 0 and first.stop == second.start and second.stop == small.n_frames
    picked = small.select_takes([1, 0])
    assert picked.take_names == ["08_01", "09_03"] and picked.take_actions == ["walk", "run"]
    assert np.array_equal(picked.c, np.concatenate([small.c[second], small.c[first]]))
    assert np.array_equal(picked.take[: second.stop - second.start], np.zeros(
        second.stop - second.start, dtype=np.int32))
    assert [t["name"] for t in picked.metadata["takes"]] == ["08_01", "09_03"]
    alone = small.select_takes([1])
    assert alone.n_frames == second.stop - second.start and alone.n_takes == 1
    with pytest.raises(IndexError):
        small.take_slice(2)


def test_summary_lists_the_figures(small):
    text = small.summary()
    assert f"frames:   {small.n_frames} at 60 fps" in text
    assert "takes:    2" in text
    assert f"run {small.take_slice(0).stop}" in text and "walk" in text
    assert "joints:   21 of 31" in text and "sensors:  8 (24 channels" in text
    assert "seed:     0" in text


def _rewrite(path, target, change):
    """Copy the npz ``path`` to ``target`` with ``change(arrays)`` applied."""
    with np.load(path, allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files}
    change(arrays)
    np.savez(target, **arrays)
    return target


@pytest.fixture()
def saved(tmp_path, small):
    path = tmp_path / "good.npz"
    small.save(path)
    return path


def test_not_an_npz(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("time,a_x\n0,1\n")
    with pytest.raises(DatabaseError, match="text.npz.*not a"):
        load_database(path)
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as stream:
        np.save(stream, np.zeros(3))
    with pytest.raises(DatabaseError, match="array.npz.*not an .npz"):
        load_database(npy)
    with pytest.raises(DatabaseError, match="absent.npz.*no such file"):
        load_database(tmp_path / "absent.npz")


def test_a_pickle_inside_is_refused(tmp_path, saved):
    def add_object(arrays):
        arrays["take_names"] = np.array([{"evil": 1}], dtype=object)
    path = _rewrite(saved, tmp_path / "pickled.npz", add_object)
    with pytest.raises(DatabaseError, match="pickled.npz.*take_names.*pickles"):
        load_database(path)


def test_not_ours(tmp_path, saved):
    def model_format(arrays):
        arrays["format"] = np.array("mocap-model")
    with pytest.raises(DatabaseError, match="model.npz.*format"):
        load_database(_rewrite(saved, tmp_path / "model.npz", model_format))
    np.savez(tmp_path / "plain.npz", x=np.zeros(3))
    with pytest.raises(DatabaseError, match="plain.npz.*format"):
        load_database(tmp_path / "plain.npz")


def test_bad_layout_and_version(tmp_path, saved):
    def float_version(arrays):
        arrays["version"] = np.array(1.0)
    with pytest.raises(DatabaseError, match="v.npz.*'version'"):
        load_database(_rewrite(saved, tmp_path / "v.npz", float_version))

    def no_layout(arrays):
        meta = json.loads(str(arrays["meta"]))
        meta["layout"] = {"sensors": "none"}
        arrays["meta"] = np.array(json.dumps(meta))
    with pytest.raises(DatabaseError, match="lay.npz.*'layout'"):
        load_database(_rewrite(saved, tmp_path / "lay.npz", no_layout))


def test_newer_version(tmp_path, saved):
    def newer(arrays):
        arrays["version"] = np.array(3)
    with pytest.raises(DatabaseError, match="newer.npz.*version 3 is newer"):
        load_database(_rewrite(saved, tmp_path / "newer.npz", newer))


@pytest.mark.parametrize("key", ["c", "q", "take", "meta", "offsets", "version"])
def test_missing_key(tmp_path, saved, key):
    def drop(arrays):
        del arrays[key]
    with pytest.raises(DatabaseError, match=f"missing.npz.*'{key}'"):
        load_database(_rewrite(saved, tmp_path / "missing.npz", drop))


def test_bad_quaternions(tmp_path, saved):
    def stretch(arrays):
        arrays["q"] = arrays["q"].copy()
        arrays["q"][7, 4:8] *= 1.5
    with pytest.raises(DatabaseError, match="badq.npz.*'q'.*frame 7, joint LeftUpLeg"):
        load_database(_rewrite(saved, tmp_path / "badq.npz", stretch))


@pytest.mark.parametrize("key, change, message", [
    ("c", lambda a: a[:, :20], "'c' has shape"),
    ("c", lambda a: np.where(np.arange(len(a))[:, None] == 3, np.nan, a), "'c' has non-finite"),
    ("root_position", lambda a: a[:-1], "'root_position' has shape"),
    ("take", lambda a: a + 5, "'take' has indices"),
    ("take", lambda a: a[::-1].copy(), "'take' is not in take order"),
    ("meta", lambda a: np.array("{not json"), "'meta' is not JSON"),
    ("parents", lambda a: a[::-1].copy(), "'parents'"),
])
def test_damaged_fields(tmp_path, saved, key, change, message):
    def damage(arrays):
        arrays[key] = change(arrays[key])
    with pytest.raises(DatabaseError, match=f"damaged.npz.*{message}"):
        load_database(_rewrite(saved, tmp_path / "damaged.npz", damage))


def test_damaged_meta_fields(tmp_path, saved):
    def drop_fps(arrays):
        meta = json.loads(str(arrays["meta"]))
        del meta["fps"]
        arrays["meta"] = np.array(json.dumps(meta))
    with pytest.raises(DatabaseError, match="nofps.npz.*'fps' missing"):
        load_database(_rewrite(saved, tmp_path / "nofps.npz", drop_fps))


def test_truncated_file(tmp_path, saved):
    cut = tmp_path / "cut.npz"
    cut.write_bytes(saved.read_bytes()[: saved.stat().st_size // 2])
    with pytest.raises(DatabaseError, match="cut.npz"):
        load_database(cut)


def test_corrupted_member(tmp_path, saved):
    raw = bytearray(saved.read_bytes())
    middle = len(raw) // 2
    raw[middle : middle + 64] = bytes(b ^ 0xFF for b in raw[middle : middle + 64])
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(bytes(raw))
    with pytest.raises(DatabaseError, match="corrupt.npz.*(damaged|not a)"):
        load_database(corrupt)
