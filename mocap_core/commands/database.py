"""Commands of the motion database: ``build-db``, ``info`` and ``simulate``."""

from pathlib import Path

from ..errors import MocapError
from ..sensing.catalogue import DEFAULT_TRAINING_SIMULATION, SIMULATIONS, TRAINING_SIMULATIONS
from ..terminal import printable
from .arguments import (add_parallel_options, check_outputs, frame_rate, joint_list,
                        load_layout, random_seed)


def register(subparsers):
    """Add ``build-db``, ``info`` and ``simulate`` to ``subparsers``."""
    _register_build(subparsers)
    _register_info(subparsers)
    _register_simulate(subparsers)


def _register_build(subparsers):
    parser = subparsers.add_parser(
        "build-db",
        help="build a motion database (sensor frames + poses) from BVH takes",
        description="Build a motion database from BVH takes (files or folders, searched "
        "recursively for *.bvh, *.bvh.gz, *.bvh.xz). Frame 0 is dropped when it is a synthetic "
        "T-pose (CMU). Sensor frames are simulated per take with seed SEED + take index, unless "
        "a sensor CSV with the same stem lies beside the BVH (take.csv next to take.bvh): that "
        "real recording is then aligned to the mocap by the fist strike and used instead. "
        "The simulation is the project's own by default; with --simulation randomized, per "
        "take the limbs are scaled (+-15%), each strap sits anywhere in the middle 80% of its "
        "segment on the limb's surface, and the devices' noise, calibration error, bandwidth, "
        "rate, packet loss and the differentiation's low-pass are drawn from realistic ranges "
        "(recorded in the database). "
        "Prints the database summary at the end.",
    )
    parser.add_argument("inputs", nargs="*", type=Path, metavar="INPUT",
                        help="BVH files or folders of BVH files")
    parser.add_argument("--default", action="store_true",
                        help="add the embedded default data (89 CMU takes)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="DB.npz",
                        help="database file to write")
    parser.add_argument("--fps", type=frame_rate, default=60.0,
                        help="frame rate of the database in Hz (default 60)")
    parser.add_argument("--seed", type=random_seed, default=0,
                        help="simulation seed; take i uses SEED + i (default 0)")
    parser.add_argument("--simulation", choices=TRAINING_SIMULATIONS,
                        default=DEFAULT_TRAINING_SIMULATION,
                        help="how takes without a recording are simulated: ideal (default: "
                             "the project's own simulation) or randomized (drawn body, "
                             "strapping and devices per take, deterministic in the seed)")
    parser.add_argument("--layout", type=Path, metavar="L.json",
                        help="sensor layout JSON (default: the 8-sensor Wii layout)")
    parser.add_argument("--joints", type=joint_list, metavar="J1,J2,...",
                        help="joints of the poses (default: the default joint set)")
    parser.add_argument("--strike-joint", default="RightHand", metavar="JOINT",
                        help="fist joint used to align real sensor recordings (default RightHand)")
    parser.add_argument("--no-progress", action="store_true",
                        help="do not draw the progress bar on stderr")
    add_parallel_options(parser)
    parser.add_argument("--force", action="store_true", help="overwrite DB.npz if it exists")
    parser.set_defaults(func=run_build)


def _register_info(subparsers):
    parser = subparsers.add_parser(
        "info", help="describe a motion database file",
        description="Print a database's frames, takes, actions (with frame counts), joints, "
        "sensors, duration, fps and seed.",
    )
    parser.add_argument("database", type=Path, metavar="DB.npz", help="database file")
    parser.add_argument("--takes", action="store_true",
                        help="also list every take with its action, frames and sensor source")
    parser.set_defaults(func=run_info)


def _register_simulate(subparsers):
    parser = subparsers.add_parser(
        "simulate", help="simulate the sensor readings of a BVH take into a sensor CSV",
        description="Simulate the sensor readings of a BVH take (the database's simulation: "
        "same T-pose rule, device model and snapshot resampling) and write them as a sensor "
        "CSV (time in s, readings in g). Note: build-db takes a TAKE.csv lying beside TAKE.bvh "
        "for a real recording, so write simulated readings elsewhere.",
    )
    parser.add_argument("take", type=Path, metavar="TAKE.bvh", help="BVH take")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="SENSORS.csv",
                        help="sensor CSV to write")
    parser.add_argument("--seed", type=random_seed, default=0, help="simulation seed (default 0)")
    parser.add_argument("--simulation", choices=SIMULATIONS, default="ideal",
                        help="ideal (default: the project's simulation, as build-db's), "
                             "randomized (as build-db --simulation randomized, drawn with the "
                             "seed) or other (another plausible simulation, for tests)")
    parser.add_argument("--layout", type=Path, metavar="L.json",
                        help="sensor layout JSON (default: the 8-sensor Wii layout)")
    parser.add_argument("--fps", type=frame_rate, default=60.0,
                        help="frame rate of the CSV in Hz (default 60)")
    parser.add_argument("--force", action="store_true",
                        help="overwrite SENSORS.csv if it exists")
    parser.set_defaults(func=run_simulate)


def run_build(args):
    """``build-db``: build, save and summarize a database."""
    from ..data import default_takes
    from ..build import build_database

    inputs = list(args.inputs) + (default_takes() if args.default else [])
    if not inputs:
        raise MocapError("build-db: give INPUT files or folders, or --default")
    check_outputs([args.output], inputs + [args.layout], args.force)
    database = build_database(inputs, fps=args.fps, seed=args.seed,
                              layout=load_layout(args.layout), joint_names=args.joints,
                              progress=not args.no_progress, strike_joint=args.strike_joint,
                              simulation=args.simulation, jobs=args.jobs,
                              scheduler=args.scheduler)
    database.save(args.output)
    print(f"wrote {args.output} ({args.output.stat().st_size / 1e6:.1f} MB)")
    print(database.summary())


def run_info(args):
    """``info``: print the summary of a database file."""
    from ..database import load_database

    database = load_database(args.database)
    print(f"file:     {args.database} ({args.database.stat().st_size / 1e6:.1f} MB)")
    print(database.summary())
    if args.takes:
        takes = database.metadata.get("takes", [])
        for i, name in enumerate(database.take_names):
            frames = database.take_slice(i)
            source = takes[i].get("sensors", "?") if i < len(takes) else "?"
            action = database.take_actions[i] or "(unknown)"
            print(f"  {i:3d} {printable(name):<24} {printable(action):<12} "
                  f"{frames.stop - frames.start:6d} frames  sensors {printable(source)}")


def run_simulate(args):
    """``simulate``: write the simulated sensor readings of one take as a sensor CSV."""
    from ..build import read_take, simulate_take
    from ..sensing.catalogue import simulation_named
    from ..sensorfile import write_sensor_csv

    check_outputs([args.output], [args.take, args.layout], args.force)
    layout = load_layout(args.layout)
    motion, dropped = read_take(args.take)
    frames, _ = simulate_take(args.take, motion, layout, args.seed, args.fps,
                              simulation_named(args.simulation))
    times = motion.resample(args.fps).times
    write_sensor_csv(args.output, times, frames, layout.names, overwrite=True)
    print(f"wrote {args.output}: {len(frames)} frames at {args.fps:g} fps, "
          f"{len(layout.names)} sensors" + (" (T-pose frame 0 dropped)" if dropped else ""))
