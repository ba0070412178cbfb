"""Commands: ``evaluate`` (one model on held-out takes), ``compare`` (several models side by side,
always with the mean-pose baseline) and ``bench`` (synthesis latency, throughput, memory)."""

import json
import sys
from pathlib import Path

from .. import limits
from ..errors import MocapError
from ..fileio import write_text
from ..methods.registry import MEAN_METHOD
from ..sensing.catalogue import SIMULATIONS
from ..terminal import printable_lines
from ..training.fit import fit_package
from .arguments import add_parallel_options, check_outputs

#: Most simulation seeds ``--seeds`` accepts (each one simulates every take again).
MAX_SEEDS = 1000


def register(subparsers):
    """Add ``evaluate``, ``compare`` and ``bench`` to ``subparsers``."""
    evaluate = subparsers.add_parser(
        "evaluate", help="evaluate a model on held-out takes (NRMS, joint angles, jitter)",
        description="Synthesize held-out takes with MODEL and compare with the captured poses. "
                    "BVH takes get sensors simulated with seeds 1001, 1002, ... through a "
                    "perturbed sensor layout (mounts moved 3 cm, turned 5 deg), by the "
                    "project's own simulation or the one --simulation names; database takes "
                    "use their stored readings. Each take is solved as a whole (guided, parts, "
                    "match: offline, looking ahead; as Live with --causal; the report says "
                    "which), its root solved, and drives each BVH take's own skeleton: the "
                    "root's travel, height and heading and the planted feet's skate and float "
                    "are measured against the capture.")
    evaluate.add_argument("model", type=Path, metavar="MODEL.npz", help="model file")
    _add_common(evaluate)
    evaluate.set_defaults(func=run_evaluate)

    compare = subparsers.add_parser(
        "compare", help="compare several models side by side on the same takes",
        description="Evaluate every MODEL on the same takes with the same simulated readings "
                    "and print them side by side. The mean-pose baseline is always in the "
                    "table: pass a mean model file (train --method mean) among the models, or "
                    "--database DB.npz to fit it on the fly from that training database.")
    compare.add_argument("models", type=Path, nargs="+", metavar="MODEL.npz", help="model files")
    compare.add_argument("--database", type=Path, metavar="DB.npz",
                         help="training database to fit the mean-pose baseline on, when no "
                              "mean model is given")
    _add_common(compare)
    compare.set_defaults(func=run_compare)

    bench = subparsers.add_parser(
        "bench", help="measure synthesis latency, throughput, load time and memory",
        description="Per-frame latency of synthesizer.step (median, 99th percentile), the "
                    "throughput of the causal synthesizer.run and of the offline solve of a "
                    "whole take, model load time and peak memory, on sensor frames simulated "
                    "from embedded test takes.")
    bench.add_argument("model", type=Path, metavar="MODEL.npz", help="model file")
    bench.add_argument("--frames", type=int, default=3000,
                       help="sensor frames to synthesize (default 3000)")
    bench.add_argument("--json", type=Path, metavar="OUT.json", help="write the figures as JSON")
    _add_force(bench)
    bench.set_defaults(func=run_bench)


def _add_common(parser):
    parser.add_argument("--test", type=Path, nargs="+", required=True, metavar="TEST",
                        help="held-out BVH takes (.bvh, .bvh.gz, .bvh.xz) or databases (.npz)")
    parser.add_argument("--seeds", type=int, default=3, metavar="N",
                        help="number of simulation seeds (1001..1000+N; default 3)")
    parser.add_argument("--json", type=Path, metavar="OUT.json", help="write the report as JSON")
    parser.add_argument("--in-place", action="store_true",
                        help="solve the root in place (x = z = 0), as synthesize --in-place")
    parser.add_argument("--plot", type=Path, metavar="OUT.png",
                        help="plot the per-frame error of each method over the first take")
    parser.add_argument("--mounts", type=Path, metavar="MOUNTS.json",
                        help="sensor mounts from calibrate, applied to every take's readings "
                             "(simulated or stored) before synthesis")
    parser.add_argument("--causal", action="store_true",
                        help="solve each take as Live does, frame by frame without looking "
                             "ahead (default: the offline solve of the methods that have one)")
    parser.add_argument("--simulation", "--simulator", choices=SIMULATIONS, default="ideal",
                        help="how BVH takes are simulated: ideal (default: the project's own "
                             "simulation), other (another plausible simulation that no "
                             "training uses: other strap positions, differences without the "
                             "low-pass, another device and noise model) or randomized (the "
                             "training's randomized simulation, drawn with the test seeds)")
    add_parallel_options(parser)
    _add_force(parser)


def _add_force(parser):
    parser.add_argument("--force", action="store_true",
                        help="overwrite the --json / --plot files if they exist")


def _write_json(path, document):
    write_text(path, json.dumps(document, indent=2) + "\n")
    print(f"wrote {path}")


def _evaluate(packages, labels, args):
    """Run the evaluation of ``packages`` on ``args.test``; write the plot if asked."""
    from ..evaluation.reports import plot_frame_errors
    from ..evaluation.runner import evaluate_packages, simulation_seeds
    from ..evaluation.takes import load_test_takes
    from ..mounts import Mounts
    from ..sensing.catalogue import simulation_named

    if args.seeds > MAX_SEEDS:
        raise MocapError(f"--seeds must be at most {MAX_SEEDS}, got {args.seeds}")
    seeds = simulation_seeds(args.seeds)
    takes = load_test_takes(args.test)
    _warn_training_overlap(packages, labels, takes)
    mounts = None if args.mounts is None else Mounts.load(args.mounts, packages[0].layout)
    result = evaluate_packages(packages, takes, seeds, labels=labels, progress=True,
                               in_place=args.in_place, causal=args.causal,
                               mounts=mounts, simulation=simulation_named(args.simulation),
                               jobs=args.jobs, scheduler=args.scheduler)
    if args.plot is not None:
        plot_frame_errors(result, args.plot)
        print(f"wrote {args.plot}")
    return result


def _warn_training_overlap(packages, labels, takes):
    """Warn on stderr about test takes whose name is among a model's training takes."""
    for package, label in zip(packages, labels):
        trained = package.metadata.get("takes")
        if not isinstance(trained, list):
            continue
        seen = sorted({take.name for take in takes} & {str(name) for name in trained})
        if seen:
            print(f"warning: {label} was trained on {', '.join(seen)}: those errors are "
                  "training errors, not held-out ones", file=sys.stderr)


def run_evaluate(args):
    """``evaluate MODEL.npz --test TEST...``: print the report, optionally JSON and plot."""
    from ..evaluation.reports import format_report
    from ..modelfile import load_model

    check_outputs([args.json, args.plot], [args.model, *args.test, args.mounts], args.force)
    package = load_model(args.model)
    result = _evaluate([package], [package.method], args)
    report = result.reports[0]
    print(printable_lines(format_report(report, label=f"{package.method} ({args.model})")))
    if args.json is not None:
        _write_json(args.json, report)


def mean_baseline(database_path):
    """The mean-pose baseline fitted on the database file ``database_path`` -> ModelPackage."""
    from ..database import load_database

    return fit_package(MEAN_METHOD, load_database(database_path), source=database_path)


def run_compare(args):
    """``compare MODEL.npz... --test TEST...``: all methods side by side, mean pose included."""
    from ..evaluation.reports import format_comparison
    from ..modelfile import load_model

    check_outputs([args.json, args.plot], [*args.models, *args.test, args.database, args.mounts],
                  args.force)
    packages = [load_model(path) for path in args.models]
    labels = [f"{p.method} ({path.name})" for p, path in zip(packages, args.models)]
    if not any(p.method == MEAN_METHOD for p in packages):
        if args.database is None:
            raise MocapError("compare always includes the mean-pose baseline: give a mean "
                             "model file (train --method mean) or --database DB.npz")
        packages.append(mean_baseline(args.database))
        labels.append(f"mean ({args.database.name})")
    _check_compatible(packages, labels)
    result = _evaluate(packages, labels, args)
    print(printable_lines(format_comparison(result.reports, labels)))
    if args.json is not None:
        _write_json(args.json, {"seeds": list(result.reports[0]["seeds"]),
                                "test": [str(path) for path in args.test],
                                "results": [{"model": label, **report}
                                            for label, report in zip(labels, result.reports)]})


def _check_compatible(packages, labels):
    """Every model must read the same sensors at the same rate (same readings for all)."""
    first = packages[0]
    for package, label in zip(packages[1:], labels[1:]):
        if list(package.layout.names) != list(first.layout.names):
            raise MocapError(f"{label}: sensors {', '.join(package.layout.names)} differ from "
                             f"{labels[0]}'s ({', '.join(first.layout.names)})")
        if abs(package.fps - first.fps) > 1e-6:
            raise MocapError(f"{label}: {package.fps:g} fps differs from {labels[0]}'s "
                             f"{first.fps:g} fps")


def run_bench(args):
    """``bench MODEL.npz``: print latency, throughput, load time and memory (and targets)."""
    from ..evaluation.bench import benchmark_model, format_benchmark

    if not 10 <= args.frames <= limits.MAX_FRAMES:
        raise MocapError(f"bench: --frames must be 10 to {limits.MAX_FRAMES}, got {args.frames}")
    check_outputs([args.json], [args.model], args.force)
    figures = benchmark_model(args.model, n_frames=args.frames)
    print(format_benchmark(figures))
    if args.json is not None:
        _write_json(args.json, figures)
