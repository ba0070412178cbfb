"""Headless batch synthesis: bake sensor takes onto an armature and save the .blend.

In Blender (the script's own options come after ``--``)::

    blender -b scene.blend --python-exit-code 1 --python scripts/batch_synthesize.py -- \\
        --model MODEL.npz --sensors TAKE.csv [--sensors TAKE2.csv ...] --armature NAME \\
        --output OUT.blend [--action NAME] [--bone-map MAP.json] [--create-armature] \\
        [--mounts MOUNTS.json]

With plain Python and the ``bpy`` module (``--blend IN.blend`` opens the scene; without it the
default startup scene is used)::

    python scripts/batch_synthesize.py --blend scene.blend --model MODEL.npz \\
        --sensors TAKE.csv --armature Armature --output OUT.blend

Each ``--sensors`` file becomes one action on its own NLA track of the armature, keyed from
the scene's start frame at the scene's frame rate (one key per sensor frame). Each take is
solved offline as a whole (``guided``, ``parts``, ``match``: looking ahead over the take), or,
with ``--causal``, exactly as Live gives it. Action names:
``--action NAME`` for a single take, ``NAME_<file stem>`` for several; default the file stem.
Each take's readings are turned into the model's mounting first (``mounts.apply_mounts``): with
``--mounts MOUNTS.json`` (from ``calibrate``) for every take, else with each take's own mounts
(``TAKE.mounts.json`` beside it, as a recording writes them) when it has them.
The takes are synthesized by ``--jobs N`` local processes at once (default: every core; the
keys are the same for any N), then keyed one after the other.
``--create-armature`` adds the model's own skeleton as an armature (named by ``--armature``,
default "MocapSkeleton"). Without ``--bone-map`` the map is filled in automatically from the
bone names. ``--captured TAKE.bvh`` adds the captured take (e.g. the held-out BVH whose sensors
were synthesized) on its own skeleton, keyed frame for frame beside the synthesized armature,
each under a text label, so the result can be judged by eye. ``--empty-scene`` starts from an
empty scene instead of the default one (no cube, camera or light). Errors print ``error: <message>`` and exit with status 2 (pass
``--python-exit-code 1`` to blender so that an unexpected exception also exits non-zero:
``blender -b`` otherwise exits 0 when a script fails). The .blend is written through the
safe-replace helper (an existing one survives a failure) and never over one of the inputs.
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # blender --python does not add it
from repo_package import import_repository_package  # noqa: E402


def script_arguments(argv):
    """The script's own arguments: those after ``--`` (Blender's convention), else all."""
    return argv[argv.index("--") + 1:] if "--" in argv else argv[1:]


def parse_args(arguments):
    """The script's options (errors one line, as the command line's: ``OneLineParser``)."""
    from lowcost_mocap.mocap_core import OneLineParser

    parser = OneLineParser(
        prog="batch_synthesize.py",
        description="Bake sensor takes onto an armature with a trained model and save a .blend.")
    parser.add_argument("--model", required=True, type=Path, help="model file (.npz)")
    parser.add_argument("--sensors", required=True, action="append", type=Path,
                        help="sensor CSV take (repeatable: one action each)")
    parser.add_argument("--armature", default=None,
                        help="armature object to bake onto (with --create-armature: its name)")
    parser.add_argument("--output", required=True, type=Path, help=".blend file to write")
    parser.add_argument("--action", default=None, help="action name (prefix for several takes)")
    parser.add_argument("--bone-map", type=Path, default=None,
                        help="bone map preset (.json); default: filled in from bone names")
    parser.add_argument("--mounts", type=Path, default=None, metavar="MOUNTS.json",
                        help="sensor mounts from calibrate, applied to every take (default: "
                        "each take's own, TAKE.mounts.json beside it, if any)")
    parser.add_argument("--create-armature", action="store_true",
                        help="add the model's own skeleton as a new armature")
    parser.add_argument("--blend", type=Path, default=None,
                        help="open this .blend first (for plain Python with the bpy module)")
    parser.add_argument("--empty-scene", action="store_true",
                        help="start from an empty scene (not with --blend)")
    parser.add_argument("--captured", type=Path, default=None, metavar="TAKE.bvh",
                        help="also key this captured take on its own skeleton, beside the "
                             "synthesized armature, to compare")
    parser.add_argument("--causal", action="store_true",
                        help="solve each take as Live does (default: the offline solve)")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="local processes synthesizing takes at once (default: every core)")
    args = parser.parse_args(arguments)
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"--jobs must be a positive integer, got {args.jobs}")
    if args.armature is None and not args.create_armature:
        parser.error("--armature NAME is required (or --create-armature)")
    if args.empty_scene and args.blend is not None:
        parser.error("--empty-scene and --blend exclude each other")
    return args


def action_names(args):
    """One action name per ``--sensors`` file."""
    stems = [path.name.split(".")[0] for path in args.sensors]
    if args.action is None:
        return stems
    if len(stems) == 1:
        return [args.action]
    return [f"{args.action}_{stem}" for stem in stems]


def target_armature(bpy, args, package, rig):
    """The armature to bake onto, created from the model's skeleton with --create-armature."""
    if args.create_armature:
        return rig.build_armature(package.skeleton, args.armature or "MocapSkeleton",
                                  bpy.context.scene.collection, package.rest_root_position)
    obj = bpy.data.objects.get(args.armature)
    if obj is None or obj.type != 'ARMATURE':
        names = [o.name for o in bpy.data.objects if o.type == 'ARMATURE']
        raise rig.BoneMapError(f"no armature named {args.armature!r} in the scene "
                               f"(armatures: {', '.join(names) or 'none'}; "
                               "or pass --create-armature)")
    return obj


#: How far the captured take's armature stands from the synthesized one (Blender's -X), m.
CAPTURED_SPACING_M = 1.2


def add_label(bpy, text, location, collection):
    """A text object reading ``text`` at ``location`` (m), facing the front view."""
    curve = bpy.data.curves.new(text, type='FONT')
    curve.body = text
    curve.size = 0.12
    curve.align_x = 'CENTER'
    label = bpy.data.objects.new(text, curve)
    label.location = location
    label.rotation_euler = (1.5708, 0.0, 0.0)
    collection.objects.link(label)
    return label


def show_captured(bpy, args, synthesized, package, fps):
    """Key ``args.captured`` on its own skeleton beside ``synthesized``, label both; returns
    the captured take's action."""
    from lowcost_mocap.addon import bake, rig
    from lowcost_mocap.mocap_core import read_bvh

    scene = bpy.context.scene
    motion = read_bvh(args.captured)
    captured = rig.build_armature(motion.skeleton, "Captured", scene.collection,
                                  package.rest_root_position)
    x, y, z = synthesized.location
    captured.location = (x - CAPTURED_SPACING_M, y, z)
    action = bake.bake_motion(captured, motion, motion.name, scene.frame_start, fps)
    top = float(package.rest_root_position[1]) + 1.0
    add_label(bpy, "Captured (BVH)", (captured.location[0], 0.0, top), scene.collection)
    add_label(bpy, f"Synthesized ({package.method})", (synthesized.location[0], 0.0, top),
              scene.collection)
    print(f"keyed {args.captured} -> action {action.name!r} on {captured.name!r}", flush=True)
    return action


def run(args):
    """Bake every take and save; returns the list of ``(action name, frames)`` baked."""
    import bpy

    from lowcost_mocap.addon import bake, rig
    from lowcost_mocap.mocap_core import check_outputs, load_model, replacing, take_mounts

    output = args.output.resolve()
    check_outputs([output], [args.model, *args.sensors, args.bone_map, args.mounts, args.blend,
                             args.captured], force=True)
    if args.blend is not None:
        open_blend(bpy, args.blend)
    if args.empty_scene:
        bpy.ops.wm.read_homefile(use_empty=True)
    package = load_model(args.model)
    scene = bpy.context.scene
    obj = target_armature(bpy, args, package, rig)
    bones = [bone.name for bone in obj.data.bones]
    if args.bone_map is not None:
        bone_map = rig.BoneMap.load(args.bone_map)
    else:
        bone_map = rig.BoneMap.auto_fill(package.joint_names, bones)
    fps = scene.render.fps / scene.render.fps_base
    baked = []
    poses = synthesized_takes(args)
    for path, name, take_poses in zip(args.sensors, action_names(args), poses):
        mounts, mounts_file = take_mounts(path, package.layout, args.mounts)
        action = bake.bake_sensor_file(obj, package, bone_map, path, name, scene.frame_start, fps,
                                       mounts=mounts, poses=take_poses)
        first, last = action.frame_range
        scene.frame_end = max(scene.frame_end, int(last + 0.999))
        baked.append((action.name, path, first, last))
        print(f"baked {path} -> action {action.name!r} on {obj.name!r}, frames "
              f"{first:.0f}-{last:.0f}" + (f", mounts {mounts_file}" if mounts_file else ""),
              flush=True)
    if args.captured is not None:
        last = show_captured(bpy, args, obj, package, fps).frame_range[1]
        scene.frame_end = max(scene.frame_end, int(last + 0.999))
    if args.empty_scene:  # nothing else in the scene: play exactly the takes
        scene.frame_end = int(max(action.frame_range[1] for action in bpy.data.actions) + 0.999)
    with replacing(output) as partial:
        os.remove(partial)  # else Blender keeps the empty file as a backup version (.part1)
        bpy.ops.wm.save_as_mainfile(filepath=partial, check_existing=False, copy=True)
    print(f"wrote {output}", flush=True)
    return baked


#: The first bytes of a .blend file: plain, gzip- or zstd-compressed.
BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def open_blend(bpy, path):
    """Open the .blend file ``path`` in Blender; MocapError (one line) for a missing file or one
    Blender cannot read (not a .blend, damaged, empty)."""
    from lowcost_mocap.mocap_core import MocapError
    from lowcost_mocap.mocap_core import printable

    if not path.is_file():
        raise MocapError(f"{path}: no such .blend file")
    with open(path, "rb") as stream:
        if not stream.read(7).startswith(BLEND_MAGIC):
            raise MocapError(f"{path}: not a .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=str(path.resolve()))
    except RuntimeError as error:
        reason = next((line for line in str(error).splitlines() if line.strip()), "")
        raise MocapError(f"{path}: cannot open it as a .blend file "
                         f"({printable(reason.removeprefix('Error: ').strip())})") from None


def synthesized_takes(args):
    """The poses of every ``--sensors`` take, in order, synthesized by ``--jobs`` processes."""
    from lowcost_mocap.mocap_core import map_in_order

    chosen = None if args.mounts is None else str(args.mounts)
    return map_in_order(take_poses, [str(path) for path in args.sensors], jobs=args.jobs,
                        shared=(str(args.model), chosen, args.causal),
                        costs=[file_size(path) for path in args.sensors])


def file_size(path):
    """Bytes of the file ``path`` (0 if there is none: the take's own reading reports it)."""
    path = Path(path)
    return path.stat().st_size if path.is_file() else 0


def take_poses(shared, csv_path):
    """Poses ``(n, 4K)`` of one sensor CSV, with the model file, the ``--mounts`` file (or
    None: the take's own, if any) and ``--causal`` of ``shared``, as the bake solves them (numpy
    only, no Blender): runs in worker processes too, where it first imports the repository's
    core."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from repo_package import import_repository_package

    import_repository_package()
    from lowcost_mocap.mocap_core import (apply_mounts, load_model, read_sensor_csv, solve_take,
                                          take_mounts)

    model_path, chosen, causal = shared
    package = load_model(model_path)
    mounts, _ = take_mounts(csv_path, package.layout, chosen)
    frames = read_sensor_csv(csv_path, layout=package.layout).frames
    return solve_take(package, apply_mounts(frames, package.layout, mounts), causal=causal).poses


def main(argv=None):
    import_repository_package()
    args = parse_args(script_arguments(sys.argv if argv is None else argv))
    from lowcost_mocap.mocap_core import MocapError

    try:
        run(args)
    except (MocapError, OSError, ValueError, KeyError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"error: {message}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
