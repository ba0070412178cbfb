"""The README's table of methods: train every method on the embedded data, evaluate on held-out
takes of the fixed split (``mocap_core/data/splits.json``), over three simulation seeds.

Usage::

    python scripts/evaluate_methods.py [--methods lle pca knn mean ...] [--split test|validation]
                                       [--seeds 3] [--out DIR]

``--split test`` (the default, final numbers): the models train on the split's training and
validation takes and are evaluated on the test takes. ``--split validation`` (while tuning
hyper-parameters): they train on the training takes only and are evaluated on the validation
takes; hyper-parameters are never chosen on the test takes. Each method uses its defaults. The
training database is simulated with seed 0 (take i with seed i, the database's rule); the test
takes are simulated with seeds 1001, 1002, 1003 through the sensor layout perturbed per seed.

Writes to ``DIR`` (default ``evaluation/``; each run replaces its own files there, through the
safe-replace helper, and refuses a file that is one of its inputs): the training database
``database-<split>.npz`` (rebuilt every run, a few seconds), one model file per method
``<method>-<split>.npz``, ``results-<split>.json`` (every report) and ``table-<split>.md``
(the project's metrics, the field's metrics (TransPose/PIP), the body angle by action); prints
the text tables and the Markdown tables.
"""

import argparse
import json
import sys
import time
from pathlib import Path

TRAINING_PARTS = {"test": ("train", "validation"), "validation": ("train",)}
DATABASE_SEED = 0


def training_database(path, parts):
    """The training database of the split ``parts``, built from the embedded takes (seed
    :data:`DATABASE_SEED`) and saved to ``path``."""
    from mocap_core import build_database, split_take_paths

    database = build_database(split_take_paths(parts), seed=DATABASE_SEED, progress=True)
    database.save(path)
    return database


def output_paths(folder, split, methods):
    """``{name: path}`` of every file a run writes into ``folder``."""
    return {"database": folder / f"database-{split}.npz",
            **{method: folder / f"{method}-{split}.npz" for method in methods},
            "results": folder / f"results-{split}.json", "table": folder / f"table-{split}.md"}


def markdown_tables(reports, labels):
    """The Markdown of ``table-<split>.md``: the project's metrics, the field's, the body angle
    by action (every action of the held-out takes)."""
    from mocap_core.evaluation.reports import FIELD_COLUMNS, markdown_action_table, markdown_table

    return "\n\n".join([markdown_table(reports, labels),
                         "The field's metrics (TransPose / PIP, on the reduced pose):",
                         markdown_table(reports, labels, FIELD_COLUMNS),
                         "Body angle (deg) by action:", markdown_action_table(reports, labels)])


def main(argv=None):
    from mocap_core import (METHODS, evaluate_packages, fit_package, format_comparison,
                            load_test_takes, save_model, simulation_seeds, split_take_paths)
    from mocap_core.commands.arguments import check_outputs
    from mocap_core.evaluation.takes import SPLITS_PATH
    from mocap_core.fileio import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--split", choices=sorted(TRAINING_PARTS), default="test")
    parser.add_argument("--seeds", type=int, default=3, help="simulation seeds 1001..1000+N")
    parser.add_argument("--out", type=Path, default=Path("evaluation"))
    args = parser.parse_args(argv)
    methods = args.methods if "mean" in args.methods else args.methods + ["mean"]
    seeds = simulation_seeds(args.seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    outputs = output_paths(args.out, args.split, methods)
    test_paths = split_take_paths((args.split,))
    check_outputs(outputs.values(), [SPLITS_PATH, *split_take_paths(TRAINING_PARTS[args.split]),
                                     *test_paths], force=True)

    database = training_database(outputs["database"], TRAINING_PARTS[args.split])
    print(f"training database {outputs['database']}: {database.n_frames} frames, "
          f"{database.n_takes} takes", flush=True)
    packages, fit_seconds = [], {}
    for method in methods:
        start = time.perf_counter()
        package = fit_package(method, database, source=outputs["database"])
        fit_seconds[method] = time.perf_counter() - start
        save_model(outputs[method], package)
        packages.append(package)
        print(f"trained {method} in {fit_seconds[method]:.1f} s", flush=True)

    takes = load_test_takes(test_paths)
    result = evaluate_packages(packages, takes, seeds, labels=methods, progress=True)
    print(format_comparison(result.reports, methods))
    tables = markdown_tables(result.reports, methods)
    print()
    print(tables)
    write_text(outputs["table"], tables + "\n")
    document = {"split": args.split, "training_takes": list(database.take_names),
                "training_frames": database.n_frames,
                "test_takes": [take.name for take in takes], "seeds": list(seeds),
                "fit_seconds": fit_seconds,
                "results": [{"model": m, **r} for m, r in zip(methods, result.reports)]}
    write_text(outputs["results"], json.dumps(document, indent=2) + "\n")
    print(f"wrote {outputs['results']} and {outputs['table']}")


if __name__ == "__main__":
    from mocap_core import guarded

    sys.exit(guarded(main))
