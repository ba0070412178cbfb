"""Commands of the mounting calibration: ``calibration-take`` (the routine as a BVH take) and
``calibrate`` (a recording of the routine -> the sensors' mounts)."""

from pathlib import Path

from .arguments import check_outputs, frame_rate


def register(subparsers):
    """Add ``calibration-take`` and ``calibrate`` to ``subparsers``."""
    from ..calibration.routine import calibration_poses, routine_duration

    poses = "; ".join(f"{i + 1}. {pose.name}" for i, pose in enumerate(calibration_poses()))
    take = subparsers.add_parser(
        "calibration-take", help="write the calibration routine as a BVH take",
        description=f"Write the calibration routine ({routine_duration():.0f} s, still poses: "
        f"{poses}; natural movements between them) as a BVH take on the model's skeleton (the "
        "embedded CMU skeleton without --model). 'simulate CAL.bvh --layout L.json -o CAL.csv' "
        "then gives what sensors strapped as in L.json record during the routine.")
    take.add_argument("--model", type=Path, metavar="MODEL.npz",
                      help="pose the model's skeleton (default: the embedded CMU skeleton)")
    take.add_argument("-o", "--output", type=Path, required=True, metavar="CAL.bvh",
                      help="BVH file to write")
    take.add_argument("--fps", type=frame_rate, default=60.0,
                      help="frame rate of the take in Hz (default 60)")
    take.add_argument("--force", action="store_true", help="overwrite CAL.bvh if it exists")
    take.set_defaults(func=run_calibration_take)

    calibrate = subparsers.add_parser(
        "calibrate", help="solve each sensor's mounting from a recording of the routine",
        description="Find the still poses of the calibration routine in a sensor recording "
        "(any timing), solve each sensor's mounting rotation on its bone from the direction of "
        "gravity, print one line per sensor (its mounting against the model's, the fit "
        "residual) and any warnings (an accelerometer that does not read 1 g, sensors "
        "swapped), and write the mounts file that synthesize, evaluate and the add-on apply.")
    calibrate.add_argument("model", type=Path, metavar="MODEL.npz", help="model file")
    calibrate.add_argument("recording", type=Path, metavar="CAL.csv",
                           help="sensor CSV of the routine")
    calibrate.add_argument("-o", "--output", type=Path, required=True, metavar="MOUNTS.json",
                           help="mounts file to write")
    calibrate.add_argument("--force", action="store_true",
                           help="overwrite MOUNTS.json if it exists")
    calibrate.set_defaults(func=run_calibrate)


def run_calibration_take(args):
    """``calibration-take``: write the routine as a BVH take."""
    from ..bvh import write_bvh
    from ..calibration.routine import calibration_poses, default_skeleton, routine_motion
    from ..modelfile import load_model

    check_outputs([args.output], [args.model], args.force)
    skeleton = load_model(args.model).skeleton if args.model else default_skeleton()
    motion = routine_motion(skeleton, fps=args.fps)
    write_bvh(args.output, motion)
    names = ", ".join(pose.name for pose in calibration_poses())
    where = f"the skeleton of {args.model}" if args.model else "the embedded CMU skeleton"
    print(f"wrote {args.output}: {motion.duration:.1f} s at {args.fps:g} fps on {where}; "
          f"still poses: {names}")


def run_calibrate(args):
    """``calibrate``: print the sensors' mountings and warnings, write the mounts file."""
    from ..calibration.solver import calibrate, recording_rate
    from ..modelfile import load_model
    from ..sensorfile import read_sensor_csv

    check_outputs([args.output], [args.model, args.recording], args.force)
    package = load_model(args.model)
    recording = read_sensor_csv(args.recording, layout=package.layout)
    fps = recording_rate(recording.times, source=str(args.recording))
    result = calibrate(recording.frames, fps, package.layout, package.skeleton,
                       source=str(args.recording))
    for line in result.lines():
        print(line)
    result.mounts.save(args.output)
    poses = "; ".join(f"{name} {start:.1f}-{stop:.1f} s" for name, start, stop in result.phases)
    print(f"still poses: {poses}. Wrote {args.output} ({len(result.mounts)} sensors)")
