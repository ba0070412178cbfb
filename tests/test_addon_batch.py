"""The headless batch script end to end, under plain Python with the bpy module: every take
keyed on whole scene frames, each on its own NLA track, with its root's travel (offline, or as
Live with --causal; over the origin with --in-place)."""

import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")  # without bpy the add-on tests are skipped

from addon_support import remove_addon_temp_dir  # noqa: F401  (session fixture)
from addon_support import (REPO_ROOT, cmu_rig, empty_scene, import_addon, small_model_files,
                           world_rotations,
                           temp_dir)

import_addon()
from lowcost_mocap.addon import keying, rig  # noqa: E402
from lowcost_mocap.mocap_core import (BoneMap, Mount, Mounts, apply_mounts,  # noqa: E402
                                      load_model, mounts_path, quat, read_bvh, read_sensor_csv,
                                      synthesize_take, turned_about_limbs, write_sensor_csv)
from lowcost_mocap.mocap_core.retarget import Y_UP_TO_Z_UP, core_to_blender  # noqa: E402

SCRIPT = REPO_ROOT / "scripts" / "batch_synthesize.py"


def run_script(*arguments):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, arguments)],
                          capture_output=True, text=True, timeout=300)


def expected_rotations(obj, package, bone_map, csv_path, mounts=None, **solve):
    """What the bake must key: the retargeted whole take as the core solves it
    (``synthesize_take`` with ``solve``'s ``causal`` and ``in_place``; its readings turned by
    ``mounts`` first), one row per sensor frame -> ``(retargeter, rotations, n)``."""
    retargeter, rotations, _, n = expected_keys(obj, package, bone_map, csv_path, mounts, **solve)
    return retargeter, rotations, n


def expected_keys(obj, package, bone_map, csv_path, mounts=None, **solve):
    """``(retargeter, rotations (n, B, 4), root locations (n, 3), n)`` of
    :func:`expected_rotations`."""
    recording = read_sensor_csv(csv_path, layout=package.layout)
    retargeter = rig.retargeter_for(obj, package, bone_map)
    frames = apply_mounts(recording.frames, package.layout, mounts)
    track = synthesize_take(package, frames, **solve)
    return (retargeter, retargeter.local_rotations(track.poses),
            retargeter.root_locations(track.root_positions), len(recording.frames))


def on_samples(keyed, expected, rate=60.0):
    """The keys that fall on a sample of the take and those samples: at the scene's 24 fps
    every 2nd frame is on a 60 Hz sample (every 5th)."""
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    step = round(2 * rate / fps)
    assert step == 2 * rate / fps  # the scene's default 24 fps
    return keyed[::2], expected[::step][:len(keyed[::2])]


def test_create_armature_bakes_each_take_and_saves(tmp_path):
    model_path, csv_path, _ = small_model_files("match")  # a matcher: its root travels
    output = tmp_path / "out.blend"
    result = run_script("--", "--model", model_path, "--sensors", csv_path, "--sensors", csv_path,
                        "--create-armature", "--action", "Walk", "--output", output)  # as blender
    assert result.returncode == 0, result.stderr
    assert output.is_file()
    bpy.ops.wm.open_mainfile(filepath=str(output))
    obj = bpy.data.objects["MocapSkeleton"]
    tracks = [t.name for t in obj.animation_data.nla_tracks]
    assert tracks == ["Walk_take", "Walk_take.001"]
    package = load_model(model_path)
    bone_map = BoneMap({j: j for j in package.joint_names})
    retargeter, expected, roots, n = expected_keys(obj, package, bone_map, csv_path)  # offline
    action = bpy.data.actions["Walk_take"]
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    covered = int(np.floor((n - 1) / 60.0 * fps + 1e-3)) + 1
    for b, name in enumerate(retargeter.bone_names):
        frames, values = keying.read_rotation_keys(action, name)
        assert np.array_equal(frames, bpy.context.scene.frame_start + np.arange(covered))
        keyed, sampled = on_samples(values, quat.make_continuous(expected[:, b]))
        assert np.all(np.abs(np.sum(keyed * sampled, axis=-1)) > 1 - 1e-5)
    _, locations = keying.read_keys(action, retargeter.root_bone, "location", 3)
    keyed, sampled = on_samples(locations, roots)
    assert np.allclose(keyed, sampled, atol=1e-5)
    assert np.ptp(locations, axis=0).max() > 0.05  # the root travels


def test_causal_and_in_place_solve_as_live_over_the_origin(tmp_path):
    model_path, csv_path, _ = small_model_files("match")
    output = tmp_path / "still.blend"
    result = run_script("--model", model_path, "--sensors", csv_path, "--create-armature",
                        "--causal", "--in-place", "--output", output)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(output))
    obj, package = bpy.data.objects["MocapSkeleton"], load_model(model_path)
    bone_map = BoneMap({j: j for j in package.joint_names})
    retargeter, expected, roots, _ = expected_keys(obj, package, bone_map, csv_path,
                                                   causal=True, in_place=True)
    action = bpy.data.actions["take"]
    _, values = keying.read_rotation_keys(action, retargeter.bone_names[0])
    keyed, sampled = on_samples(values, quat.make_continuous(expected[:, 0]))
    assert np.all(np.abs(np.sum(keyed * sampled, axis=-1)) > 1 - 1e-5)
    _, locations = keying.read_keys(action, retargeter.root_bone, "location", 3)
    keyed, sampled = on_samples(locations, roots)
    assert np.allclose(keyed, sampled, atol=1e-5)
    origin = retargeter.root_locations([0.0, 0.0, 0.0])[0]
    # the model's own skeleton: its root bone points up, so its x and z are the floor's
    assert np.allclose(locations[:, [0, 2]], origin[[0, 2]], atol=1e-5)


def test_the_captured_take_stands_beside_the_synthesized_one_in_an_empty_scene(tmp_path):
    model_path, csv_path, bvh_path = small_model_files()
    output = tmp_path / "compare.blend"
    result = run_script("--empty-scene", "--model", model_path, "--sensors", csv_path,
                        "--create-armature", "--armature", "Synthesized", "--captured", bvh_path,
                        "--output", output)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(output))
    assert sorted((o.name, o.type) for o in bpy.data.objects) == [
        ("Captured", 'ARMATURE'), ("Captured (BVH)", 'FONT'), ("Synthesized", 'ARMATURE'),
        ("Synthesized (knn)", 'FONT')]  # no default cube, camera or light
    captured = bpy.data.objects["Captured"]
    assert captured.location.x == pytest.approx(-1.2) and tuple(captured.location)[1:] == (0, 0)
    motion = read_bvh(bvh_path)
    action = bpy.data.actions[motion.name]
    keys, _ = keying.read_rotation_keys(action, "LeftUpLeg")
    scene = bpy.context.scene
    covered = int(np.floor((motion.n_frames - 1) / motion.fps * 24.0 + 1e-3)) + 1
    assert np.array_equal(keys, 1 + np.arange(covered)) and scene.frame_end == keys[-1]
    k = 10  # the take's frame k = 2 x 120 / 24 on scene frame 3: the BVH's world deltas
    scene.frame_set(3)
    names = ["Hips", "LeftUpLeg", "RightForeArm", "Head"]
    posed, rest = world_rotations(captured, names)
    deltas = quat.multiply(posed, quat.conjugate(rest))
    _, world = motion.skeleton.forward_kinematics(motion.root_positions[k:k + 1],
                                                  motion.rotations[k:k + 1])
    c = Y_UP_TO_Z_UP
    w = world[0, motion.skeleton.subset_indices(names)]
    expected = quat.multiply(quat.multiply(c, w), quat.conjugate(c))
    assert np.max(quat.angle_between(deltas, expected)) < 1e-3
    # its root travels as captured, from over its armature's origin (as a synthesized take)
    hips = captured.pose.bones["Hips"]
    here = np.array(captured.matrix_world @ hips.head)
    scene.frame_set(1)
    start = np.array(captured.matrix_world @ hips.head)
    roots = motion.root_positions
    assert np.allclose(here - start, core_to_blender(roots[k] - roots[0]), atol=1e-4)  # m
    assert np.allclose(start[:2], captured.location[:2], atol=1e-4)
    assert start[2] == pytest.approx(roots[0, 1], abs=1e-4)  # the captured height


def test_bake_onto_a_rig_in_a_blend_with_a_bone_map(tmp_path):
    model_path, csv_path, _ = small_model_files()
    empty_scene()
    cmu_rig("Hero")
    scene_path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_path))
    package = load_model(model_path)
    bone_map = BoneMap({"LeftArm": "mixamorig:LeftArm", "LeftForeArm": "mixamorig:LeftForeArm"})
    map_path = tmp_path / "map.json"
    bone_map.save(map_path)
    output = tmp_path / "hero.blend"
    result = run_script("--blend", scene_path, "--model", model_path, "--sensors", csv_path,
                        "--armature", "Hero", "--bone-map", map_path, "--output", output)
    assert result.returncode == 0, result.stderr
    bpy.ops.wm.open_mainfile(filepath=str(output))
    obj = bpy.data.objects["Hero"]
    action = bpy.data.actions["take"]
    assert {fc.data_path for fc in keying.action_fcurves(action)} == {
        keying.rotation_path("mixamorig:LeftArm"), keying.rotation_path("mixamorig:LeftForeArm")}
    retargeter, expected, n = expected_rotations(obj, package, bone_map, csv_path)
    for b, name in enumerate(retargeter.bone_names):
        _, values = keying.read_rotation_keys(action, name)
        keyed, sampled = on_samples(values, quat.make_continuous(expected[:, b]))
        assert np.all(np.abs(np.sum(keyed * sampled, axis=-1)) > 1 - 1e-5)


def test_two_jobs_bake_the_keys_of_one(tmp_path):
    """Takes synthesized by two processes (--jobs 2) give the keys one process gives."""
    model_path, csv_path, bvh_path = small_model_files("parts")
    other = tmp_path / "other.csv"
    from lowcost_mocap.mocap_core import SensorLayout, read_take, simulate_readings
    from lowcost_mocap.mocap_core.sensorfile import write_sensor_csv

    frames = simulate_readings(read_take(bvh_path)[0], SensorLayout.default(), seed=2, fps=60.0)
    write_sensor_csv(other, np.arange(len(frames)) / 60.0, frames, SensorLayout.default().names)
    keys = {}
    for jobs in ("1", "2"):
        output = tmp_path / f"jobs{jobs}.blend"
        result = run_script("--model", model_path, "--sensors", csv_path, "--sensors", other,
                            "--create-armature", "--output", output, "--jobs", jobs)
        assert result.returncode == 0, result.stderr
        bpy.ops.wm.open_mainfile(filepath=str(output))
        package = load_model(model_path)
        keys[jobs] = {(action.name, bone): keying.read_rotation_keys(action, bone)
                      for action in bpy.data.actions for bone in package.joint_names}
    assert len(keys["1"]) == 2 * len(package.joint_names) and keys["1"].keys() == keys["2"].keys()
    for key, (frames, values) in keys["1"].items():
        np.testing.assert_array_equal(frames, keys["2"][key][0])
        np.testing.assert_array_equal(values, keys["2"][key][1])


def test_mounts_from_the_option_or_beside_each_take(tmp_path):
    model_path, csv_path, _ = small_model_files()
    package = load_model(model_path)
    turned = turned_about_limbs(package.layout, 90.0)  # as if strapped turned about the limbs
    mounts = Mounts(Mount(s.name, s.bone, s.rotation) for s in turned.sensors)
    chosen = tmp_path / "mounts.json"
    mounts.save(chosen)
    recording = read_sensor_csv(csv_path, layout=package.layout)
    own = tmp_path / "own.csv"  # a second take, with its own (other) mounts beside it
    write_sensor_csv(own, recording.times, recording.frames, package.layout.names)
    Mounts([mounts.get("left_shin")]).save(mounts_path(own))
    output = tmp_path / "mounted.blend"
    result = run_script("--model", model_path, "--sensors", csv_path, "--sensors", own,
                        "--create-armature", "--mounts", chosen, "--output", output)
    assert result.returncode == 0, result.stderr
    assert result.stdout.count(f"mounts {chosen}") == 2  # the option wins for every take
    plain = tmp_path / "beside.blend"
    result = run_script("--model", model_path, "--sensors", csv_path, "--sensors", own,
                        "--create-armature", "--output", plain)
    assert result.returncode == 0, result.stderr
    assert f"mounts {mounts_path(own)}" in result.stdout and "mounts" not in \
        result.stdout.split("\n")[0]
    bone_map = BoneMap({j: j for j in package.joint_names})
    for blend, expectations in ((output, {"take": mounts, "own": mounts}),
                                (plain, {"take": None, "own": Mounts([mounts.get("left_shin")])})):
        bpy.ops.wm.open_mainfile(filepath=str(blend))
        obj = bpy.data.objects["MocapSkeleton"]
        for name, expected_mounts in expectations.items():
            retargeter, expected, _ = expected_rotations(obj, package, bone_map, csv_path,
                                                         expected_mounts)
            for b, bone in enumerate(retargeter.bone_names):
                _, values = keying.read_rotation_keys(bpy.data.actions[name], bone)
                keyed, sampled = on_samples(values, quat.make_continuous(expected[:, b]))
                assert np.all(np.abs(np.sum(keyed * sampled, axis=-1)) > 1 - 1e-5)
    result = run_script("--model", model_path, "--sensors", csv_path, "--create-armature",
                        "--mounts", tmp_path / "none.json", "--output", tmp_path / "never.blend")
    assert result.returncode == 2 and "none.json: cannot read the sensor mounts" in result.stderr


@pytest.mark.parametrize("arguments, message", [
    (["--armature", "Nobody"], "no armature named 'Nobody'"),
    (["--create-armature", "--bone-map", "missing.json"], "cannot read bone map"),
])
def test_errors_exit_non_zero_with_a_clear_message(arguments, message):
    model_path, csv_path, _ = small_model_files()
    result = run_script("--model", model_path, "--sensors", csv_path,
                        "--output", temp_dir() / "never.blend", *arguments)
    assert result.returncode == 2
    assert result.stderr.startswith("error: ") and message in result.stderr
    assert not (temp_dir() / "never.blend").exists()


def test_a_damaged_model_file_is_reported():
    _, csv_path, _ = small_model_files()
    damaged = temp_dir() / "damaged.npz"
    damaged.write_bytes(b"not a zip")
    result = run_script("--model", damaged, "--sensors", csv_path, "--create-armature",
                        "--output", temp_dir() / "never.blend")
    assert result.returncode == 2 and "damaged.npz" in result.stderr


def test_the_blend_never_replaces_an_input_and_leaves_no_partial_file(tmp_path):
    model_path, csv_path, _ = small_model_files()
    scene = tmp_path / "scene.blend"
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(scene))
    before = scene.read_bytes()
    result = run_script("--blend", scene, "--model", model_path, "--sensors", csv_path,
                        "--create-armature", "--output", scene)
    assert result.returncode == 2 and "is an input of this command" in result.stderr
    assert scene.read_bytes() == before
    output = tmp_path / "baked.blend"
    for _ in range(2):  # the second run replaces the first run's file
        result = run_script("--blend", scene, "--model", model_path, "--sensors", csv_path,
                            "--create-armature", "--output", output)
        assert result.returncode == 0, result.stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == ["baked.blend", "scene.blend"]
    bpy.ops.wm.open_mainfile(filepath=str(output))
    assert "MocapSkeleton" in bpy.data.objects
