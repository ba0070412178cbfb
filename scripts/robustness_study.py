"""The robustness table of a model: its body error on readings as other devices would give them.

Usage::

    python scripts/robustness_study.py --model MODEL.npz [--model MODEL2.npz ...]
                                       [--split validation|test]
                                       [--seeds 3] [--first-seed 2001] [--offline]
                                       [--rows ideal nolp120 ...] [--jobs 1] [--json OUT.json]

Every model is evaluated on the held-out takes of ``--split`` (``validation``: the 9 validation
takes, for a model trained on the training takes; ``test``: the 14 test takes, for one trained
on training and validation), each take read with seeds ``--first-seed``, ``+1``, ... (every
mounting moved 3 cm and turned 5 deg per seed, as ``evaluate`` does; default 2001.. on
validation, 1001.. on test) by each row's simulation:

- the project's simulations (``mocap_core.sensing.catalogue``): ``ideal`` (what training uses,
  the reference of every ratio), ``randomized`` and ``other``;
- the variations of the ideal simulation (``mocap_core.sensing.variations.VARIATIONS``): the
  bandwidth (no low-pass, differences at 120 or 60 Hz, three-point differences), the strap
  position (20, 50, 85 % of the bone), the noise (0, 0.02, 0.05 g), the quantization (none,
  8 bits) and one combination.

The takes are solved as Live does (causal, ``evaluate --causal``), or with ``--offline`` as a
recorded take is (``evaluate``'s default). Printed: per row and model the body angle error
(deg, mean over seeds, ± their spread) and its ratio to the model's ``ideal`` row; with
several models, also each model's ideal error relative to the first's. The target (issue 24):
every row at most :data:`TARGET_RATIO` times ``ideal``. Exit status 0 when every model meets it
on every row, 1 otherwise (2 for bad input).
"""

import argparse
import json
import sys
from pathlib import Path

#: Every row at most this times the ideal reading's body error (issue 24).
TARGET_RATIO = 1.08
#: The project's simulations, the first of them the reference.
SIMULATION_ROWS = ("ideal", "randomized", "other")
#: The first simulation seed by split (validation: the tuning seeds, never the test's).
FIRST_SEEDS = {"validation": 2001, "test": 1001}


def rows_of(names):
    """``[(name, label, simulation)]`` of the row ``names`` (None: every row)."""
    from mocap_core import VARIATIONS, MocapError, simulation_named, variation_named

    known = list(SIMULATION_ROWS) + [variation.name for variation in VARIATIONS]
    names = known if names is None else names
    if "ideal" not in names:
        names = ["ideal"] + list(names)
    rows = []
    for name in names:
        if name in SIMULATION_ROWS:
            rows.append((name, f"{name} simulation", simulation_named(name)))
        elif name in known:
            variation = variation_named(name)
            rows.append((name, variation.label, variation))
        else:
            raise MocapError(f"--rows: unknown row {name!r} (known: {', '.join(known)})")
    return rows


def measure(packages, rows, split, seeds, causal, jobs):
    """``{row name: [report per package]}``: every model evaluated on the split's held-out
    takes read by each row's simulation (one pass per row: each take's readings simulated once
    for every model)."""
    from mocap_core import evaluate_packages, load_test_takes, split_take_paths

    takes = load_test_takes(split_take_paths((split,)))
    figures = {}
    for name, label, simulation in rows:
        reports = evaluate_packages(packages, takes, seeds, simulation=simulation,
                                    causal=causal, jobs=jobs).reports
        figures[name] = reports
        cells = ", ".join(f"{body(report):.2f}" for report in reports)
        print(f"{label}: {cells}", file=sys.stderr, flush=True)
    return figures, [take.name for take in takes]


def body(report):
    """The report's body angle error (deg)."""
    return report["joint_angle_deg_body"]


def ratios(figures):
    """``{row: [ratio to the model's ideal row per model]}``."""
    ideal = [body(report) for report in figures["ideal"]]
    return {name: [body(report) / reference for report, reference in zip(reports, ideal)]
            for name, reports in figures.items()}


def markdown(figures, rows, labels):
    """The Markdown table: a row per simulation, per model its error and ratio to ideal."""
    by_row = ratios(figures)
    head = "| readings | " + " | ".join(f"{label} (deg) | × ideal" for label in labels) + " |"
    lines = [head, "|---|" + "---|---|" * len(labels)]
    for name, label, _ in rows:
        cells = " | ".join(f"{body(report):.2f} ± {report['spread']['joint_angle_deg_body']:.2f}"
                           f" | {ratio:.3f}"
                           for report, ratio in zip(figures[name], by_row[name]))
        lines.append(f"| {label} | {cells} |")
    worst = [max(by_row[name][m] for name, _, _ in rows) for m in range(len(labels))]
    lines.append("| **worst row** | " + " | ".join(f" | **{w:.3f}**" for w in worst) + " |")
    if len(labels) > 1:
        first = body(figures["ideal"][0])
        lines += ["", "Ideal reading against the first model's: " + ", ".join(
            f"{label} {body(report) / first:.3f}"
            for label, report in zip(labels, figures["ideal"]))]
    return "\n".join(lines)


def main(argv=None):
    from mocap_core import check_outputs, load_model, write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", dest="models", type=Path, action="append", required=True,
                        metavar="MODEL.npz", help="a model file (repeat for several)")
    parser.add_argument("--split", choices=sorted(FIRST_SEEDS), default="validation",
                        help="the held-out takes (default: validation)")
    parser.add_argument("--seeds", type=int, default=3, help="simulation seeds per take")
    parser.add_argument("--first-seed", type=int, help="the first simulation seed (default: "
                        "2001 on validation, 1001 on test)")
    parser.add_argument("--offline", action="store_true",
                        help="solve the takes as recorded takes (default: as Live)")
    parser.add_argument("--rows", nargs="+", help="the rows to measure (default: all; ideal "
                        "is always measured)")
    parser.add_argument("--jobs", type=int, default=1, help="local processes (default: 1)")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    parser.add_argument("--force", action="store_true", help="overwrite the --json file")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds: at least 1")
    check_outputs([args.json], args.models, args.force)
    rows = rows_of(args.rows)
    packages = [load_model(path) for path in args.models]
    first = FIRST_SEEDS[args.split] if args.first_seed is None else args.first_seed
    seeds = list(range(first, first + args.seeds))
    figures, takes = measure(packages, rows, args.split, seeds, not args.offline, args.jobs)
    labels = [path.stem for path in args.models]
    print(f"Held-out takes ({args.split}): {', '.join(takes)}; seeds "
          f"{', '.join(map(str, seeds))}; solved {'offline' if args.offline else 'as Live'}; "
          "body angle error (deg), mean over seeds ± their spread, and its ratio to the "
          "ideal reading's.\n")
    print(markdown(figures, rows, labels))
    worst = [max(values) for values in zip(*ratios(figures).values())]
    for label, value in zip(labels, worst):
        verdict = "met" if value <= TARGET_RATIO else "NOT met"
        print(f"\n{label}: worst row {value:.3f} x ideal (target <= {TARGET_RATIO:.2f}): "
              f"{verdict}")
    if args.json is not None:
        write_text(args.json, json.dumps({
            "models": [str(path) for path in args.models], "split": args.split,
            "seeds": seeds, "solve": "offline" if args.offline else "causal", "takes": takes,
            "rows": {name: {"label": label, "body_deg": [body(r) for r in figures[name]],
                            "ratio": ratios(figures)[name]}
                     for name, label, _ in rows}}, indent=2) + "\n")
    return 0 if max(worst) <= TARGET_RATIO else 1


if __name__ == "__main__":
    from mocap_core import guarded

    sys.exit(guarded(main))
