"""The README's robustness table: how much a model has learned its own simulator.

Usage::

    python scripts/robustness_study.py [--method parts] [--split test|validation] [--seeds 3]
                                       [--training ideal randomized] [--ranges R.json ...]
                                       [--out DIR] [--json OUT.json]

For each training simulation (``ideal``: the project's own; ``randomized``: the randomized
simulation, once per ``--ranges`` file, each overriding the default ranges), the method (any
registered one; default the default method) is trained with its defaults on a database of the
split's training takes (``--split test``: train + validation, the final figures;
``--split validation``: train only, for choosing ranges: ranges are never tuned on the test
takes), simulated with seed 0 (take i with seed i). Every model is then evaluated in one pass
on the same held-out takes (the split's test or validation takes) and seeds (1001, 1002, ...;
every mounting moved 3 cm and turned 5 deg per seed, as ``evaluate`` does), read by

- ``own``: the project's own simulation (``evaluate``'s default), and
- ``other``: another plausible simulation that no training uses
  (``mocap_core/sensing/other.py``: other strap positions, a smoothing spline's
  second derivative instead of the low-pass, another device response, noise and report
  model).

Figures: body angle error (mean joint angle error without the root, pooled over the takes'
frames, mean over seeds), its ratio to the mean pose's (the mean pose of the training poses),
and per action. The target (issue 9): with the randomized training, readings of the other
simulation cost at most 8 % more body error than the project's own simulation. Exit status 0
when it holds for every randomized training, 1 otherwise (2 for bad input).

Databases are cached in ``DIR`` (default ``evaluation/robustness/``) by split, simulation and
ranges, so screening ranges reruns only what changed.
"""

import argparse
import hashlib
import json
import sys
from pathlib import Path

TRAINING_PARTS = {"test": ("train", "validation"), "validation": ("train",)}
DATABASE_SEED = 0
TESTS = (("own", "ideal"), ("other", "other"))
TARGET_RATIO = 1.08


def training_database(split, simulation, folder):
    """The training database of ``split`` built by ``simulation`` (cached in ``folder``)."""
    from mocap_core import build_database, load_database, split_take_paths

    settings = json.dumps(simulation.describe(), sort_keys=True)
    key = hashlib.sha256(settings.encode()).hexdigest()[:10]
    path = folder / f"database-{split}-{simulation.name}-{key}.npz"
    if path.is_file():
        return load_database(path), path
    database = build_database(split_take_paths(TRAINING_PARTS[split]), seed=DATABASE_SEED,
                              simulation=simulation, progress=True)
    database.save(path)
    return database, path


def load_ranges(path):
    """The randomization ranges of the JSON file ``path``."""
    from mocap_core.fileio import parse_json, read_text
    from mocap_core.sensing.randomized import Ranges
    from mocap_core import MocapError

    return Ranges.from_dict(parse_json(read_text(path, MocapError, "the ranges"), str(path),
                                       MocapError), str(path))


def training_simulations(args):
    """``[(label, simulation)]``: every ``--training`` simulation; ``randomized`` once per
    ``--ranges`` file (labelled ``randomized (stem)``), or with the default ranges."""
    from mocap_core import simulation_named

    simulations = []
    for name in args.training:
        if name == "randomized" and args.ranges:
            simulations += [(f"randomized ({path.stem})",
                             simulation_named(name, load_ranges(path))) for path in args.ranges]
        else:
            simulations.append((name, simulation_named(name)))
    return simulations


def measure(args):
    """Train and evaluate -> ``{"rows": {training: {test: report}}, "mean": report, ...}``.
    Every model is evaluated in one pass per test simulation, so each take's readings are
    simulated once for all of them."""
    from mocap_core import (evaluate_packages, fit_package, load_test_takes, simulation_named,
                            simulation_seeds, split_take_paths)
    from mocap_core.methods.registry import MEAN_METHOD

    args.out.mkdir(parents=True, exist_ok=True)
    simulations = training_simulations(args)
    packages, mean = [], None
    for label, simulation in simulations:
        database, path = training_database(args.split, simulation, args.out)
        print(f"{label}: {path} ({database.n_takes} takes, {database.n_frames} frames)",
              file=sys.stderr, flush=True)
        packages.append(fit_package(args.method, database, source=path.name))
        if mean is None:
            mean = fit_package(MEAN_METHOD, database, source=path.name)
    takes = load_test_takes(split_take_paths((args.split,)))
    seeds = simulation_seeds(args.seeds)
    rows = {label: {} for label, _ in simulations}
    for test_label, test in TESTS:
        reports = evaluate_packages(packages + [mean], takes, seeds, progress=True,
                                    simulation=simulation_named(test)).reports
        for (label, _), report in zip(simulations, reports):
            rows[label][test_label] = report
        mean_report = reports[-1]
    return {"rows": rows, "mean": mean_report, "takes": [take.name for take in takes],
            "seeds": list(seeds),
            "ranges": {label: simulation.describe().get("ranges")
                       for label, simulation in simulations}}


def body(report):
    return report["joint_angle_deg_body"]


def markdown(result, args):
    """The Markdown tables of the study: overall, then per action."""
    mean = body(result["mean"])
    lines = [f"Method {args.method}, trained on the {args.split} split's training takes; "
             f"held-out takes {', '.join(result['takes'])}; seeds "
             f"{', '.join(str(s) for s in result['seeds'])}; body angle error (deg), mean "
             "over seeds (± std), and its ratio to the mean pose's.", "",
             "| training simulation | own simulation | / mean pose | other simulation | "
             "/ mean pose | other / own |", "|---|---|---|---|---|---|"]
    for name, tests in result["rows"].items():
        own, other = tests["own"], tests["other"]
        lines.append(f"| {name} | {_with_spread(own)} | {body(own) / mean:.3f} | "
                     f"{_with_spread(other)} | {body(other) / mean:.3f} | "
                     f"{body(other) / body(own):.3f} |")
    lines.append(f"| (the mean pose, for reference) | {mean:.2f} | 1 | {mean:.2f} | 1 | |")
    actions = list(result["mean"]["per_action"])
    lines += ["", "Body angle error (deg) by action:", "",
              "| training simulation | test simulation | " + " | ".join(actions) + " |",
              "|---|---|" + "---|" * len(actions)]
    for name, tests in result["rows"].items():
        for label, report in tests.items():
            cells = " | ".join(f"{report['per_action'][a]['joint_angle_deg_body']:.2f}"
                               for a in actions)
            lines.append(f"| {name} | {label} | {cells} |")
    cells = " | ".join(f"{result['mean']['per_action'][a]['joint_angle_deg_body']:.2f}"
                       for a in actions)
    lines.append(f"| (the mean pose) | | {cells} |")
    return "\n".join(lines)


def _with_spread(report):
    spread = report["spread"]["joint_angle_deg_body"]
    return f"{body(report):.2f} ± {spread:.2f}"


def main(argv=None):
    from mocap_core import METHODS, DEFAULT_METHOD
    from mocap_core.commands.arguments import check_outputs
    from mocap_core.fileio import write_text
    from mocap_core.sensing.catalogue import TRAINING_SIMULATIONS

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default=DEFAULT_METHOD, choices=list(METHODS))
    parser.add_argument("--split", choices=sorted(TRAINING_PARTS), default="test")
    parser.add_argument("--seeds", type=int, default=3, help="simulation seeds 1001..1000+N")
    parser.add_argument("--training", nargs="+", choices=TRAINING_SIMULATIONS,
                        default=["ideal", "randomized"], help="training simulations to compare")
    parser.add_argument("--ranges", type=Path, nargs="+", metavar="RANGES.json",
                        help="randomization ranges to compare (JSON objects; missing keys "
                             "keep the defaults of mocap_core.sensing.randomized.Ranges)")
    parser.add_argument("--out", type=Path, default=Path("evaluation/robustness"))
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    parser.add_argument("--force", action="store_true", help="overwrite the --json file")
    args = parser.parse_args(argv)
    check_outputs([args.json], args.ranges or [], args.force)
    result = measure(args)
    print(markdown(result, args))
    if args.json is not None:
        write_text(args.json, json.dumps({"method": args.method, "split": args.split,
                                          **result}, indent=2) + "\n")
    met = True
    for label, tests in result["rows"].items():
        if label.startswith("randomized"):
            ratio = body(tests["other"]) / body(tests["own"])
            met = met and ratio <= TARGET_RATIO
            print(f"\n{label} training: other / own simulation = {ratio:.3f} (target <= "
                  f"{TARGET_RATIO:.2f}): {'met' if ratio <= TARGET_RATIO else 'NOT met'}")
    return 0 if met else 1


if __name__ == "__main__":
    from mocap_core import guarded

    sys.exit(guarded(main))
