"""Command: ``demo``, the main job on the embedded default data.

Builds the database from the embedded CMU takes except the held-out test takes, trains the
default method, simulates the sensors of one held-out take (another seed, perturbed mounts),
synthesizes it, prints its accuracy beside the mean-pose baseline, and writes what the Blender
bake needs: the sensor CSV, and the captured take at the model's rate, frame for frame with the
CSV (``make demo`` then runs ``scripts/batch_synthesize.py`` on them: the synthesized and the
captured take side by side on two armatures).
"""

from pathlib import Path

import numpy as np

from .arguments import check_outputs, random_seed

#: The held-out take the demo synthesizes by default (a walk: easy to judge by eye).
DEMO_TAKE = "08_03"


def register(subparsers):
    """Add ``demo`` to ``subparsers``."""
    from ..methods.registry import DEFAULT_METHOD

    parser = subparsers.add_parser(
        "demo", help="train on the embedded data, synthesize a held-out take, print accuracy",
        description="The whole pipeline on the embedded CMU data: build the database from the "
        "training takes (every embedded take but the held-out test takes), train a model, "
        "simulate the sensors of a held-out test take (another seed, perturbed mounts), "
        "synthesize it and print its accuracy beside the mean-pose baseline. Writes the "
        "database, the model, the take's sensor CSV, the synthesized BVH and the captured take "
        "(its ground truth, at the model's rate) to the output folder.")
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="DIR",
                        help="output folder (default out/)")
    parser.add_argument("--method", default=DEFAULT_METHOD,
                        help=f"method to train (default {DEFAULT_METHOD})")
    parser.add_argument("--take", default=DEMO_TAKE,
                        help=f"held-out test take to synthesize (default {DEMO_TAKE})")
    parser.add_argument("--seed", type=random_seed, default=0, help="database simulation seed")
    parser.add_argument("--force", action="store_true",
                        help="overwrite the demo's files in DIR if they exist")
    parser.set_defaults(func=run_demo)


def demo_outputs(folder):
    """The files ``demo`` writes into ``folder``: database, model, sensor CSV, synthesized and
    captured BVH -> dict of Path."""
    return {"database": folder / "demo_database.npz", "model": folder / "demo_model.npz",
            "sensors": folder / "demo_sensors.csv", "synthesized": folder / "demo_synthesized.bvh",
            "captured": folder / "demo_captured.bvh"}


def run_demo(args):
    """``demo``: see the module docstring."""
    from ..bvh import write_bvh
    from ..build import build_database
    from ..copies import DEFAULT_COPIES
    from ..errors import MocapError
    from ..evaluation.reports import format_comparison
    from ..evaluation.runner import DEFAULT_SEEDS, evaluate_packages
    from ..evaluation.takes import load_split, load_test_takes, split_take_paths
    from ..methods.registry import MEAN_METHOD, METHODS
    from ..modelfile import save_model
    from ..root_motion import synthesize_take
    from ..sensorfile import write_sensor_csv
    from ..training.fit import fit_package
    from .model import posed_motion

    if args.method not in METHODS:
        raise MocapError(f"demo: unknown method {args.method!r} (known: {', '.join(METHODS)})")
    test_takes = load_split()["test"]
    if args.take not in test_takes:
        raise MocapError(f"demo: take {args.take} is not a held-out test take "
                         f"(test takes: {', '.join(test_takes)})")
    if args.out.exists() and not args.out.is_dir():
        raise MocapError(f"{args.out}: not a folder (--out names the folder to write to)")
    args.out.mkdir(parents=True, exist_ok=True)
    outputs = demo_outputs(args.out)
    check_outputs(outputs.values(), force=args.force)
    database = build_database(split_take_paths(("train", "validation")), seed=args.seed,
                              copies=DEFAULT_COPIES)
    database.save(outputs["database"])
    print(f"database: {database.n_frames} frames of {database.n_takes} training takes")
    package = fit_package(args.method, database, source=outputs["database"].name)
    save_model(outputs["model"], package)
    print(f"model: {args.method}, written to {outputs['model']}")

    take_path = split_take_paths(("test",), {"test": [args.take]})[0]
    take = load_test_takes([take_path])[0]
    seed = DEFAULT_SEEDS[0]
    frames = take.sensor_frames(package.layout, package.fps, seed)
    times = np.arange(len(frames)) / package.fps
    sensors_path, synthesized_path = outputs["sensors"], outputs["synthesized"]
    captured_path = outputs["captured"]
    write_sensor_csv(sensors_path, times, frames, package.layout.names, overwrite=True)
    track = synthesize_take(package, frames)
    write_bvh(synthesized_path, posed_motion(package, track.poses, package.fps, args.take,
                                             track.root_positions))
    write_bvh(captured_path, take.motion.resample(package.fps))

    mean = fit_package(MEAN_METHOD, database, source=outputs["database"].name)
    evaluation = evaluate_packages([package, mean], [take], seeds=(seed,))
    print(f"\nheld-out take {args.take} ({take.action}), sensors simulated with seed {seed} "
          "and perturbed mounts:")
    print(format_comparison(evaluation.reports, [args.method, "mean pose"]))
    print(f"\nwrote {sensors_path} (take {args.take}), {synthesized_path} and {captured_path}")
