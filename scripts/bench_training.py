"""Training benchmark: time and peak memory of ``fit`` for 17k, 58k and 231k frames per method.

Usage::

    python scripts/bench_training.py [--methods lle pca knn ...] [--sizes 17000 58000 231000]
                                     [--work DIR] [--json OUT.json [--force]] [--jobs N]

The data is the embedded CMU set (89 takes, 57,778 frames at 60 Hz) as a database simulated
with seed 0; for sizes beyond it the takes are simulated again with seeds 1000, 2000, ... and the
databases concatenated (the same motion with other sensor noise and dropouts; 231k frames are
four such copies, the largest this 24 GiB machine holds comfortably for every method). A size
``N`` is the first ``N`` frames. The databases are built by ``--jobs`` processes (default:
every core). Each (method, size) is fitted in its own subprocess, one at a time, so
its peak resident memory (``ru_maxrss``, which includes Python, numpy, scikit-learn and the
loaded database) is its own. Figures are printed, not asserted. ``--json`` is written through
the safe-replace helper; an existing file needs ``--force``, and the benchmark database (an
input once built) is never written over.
"""

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_SIZES = (17000, 58000, 231000)
EXTRA_SEED_STEP = 1000
#: The benchmark database's file in ``--work``.
DATABASE_NAME = "bench_training_db.npz"


def build_data(path, n_frames, jobs=None):
    """Write a database of at least ``n_frames`` frames (embedded takes, several seeds) to
    ``path``; returns its frame count."""
    from mocap_core import build_database, default_takes

    parts = []
    while sum(p.n_frames for p in parts) < n_frames:
        seed = EXTRA_SEED_STEP * len(parts)
        parts.append(build_database(default_takes(), seed=seed, progress=True, jobs=jobs))
    database = concatenate(parts)
    database.save(path)
    return database.n_frames


def concatenate(databases):
    """One database of the frames and takes of ``databases`` (same joints and layout), in order."""
    from dataclasses import replace

    first = databases[0]
    offsets = np.cumsum([0] + [d.n_takes for d in databases[:-1]])
    return replace(
        first,
        c=np.concatenate([d.c for d in databases]),
        q=np.concatenate([d.q for d in databases]),
        root_position=np.concatenate([d.root_position for d in databases]),
        take=np.concatenate([d.take + o for d, o in zip(databases, offsets)]).astype(np.int32),
        take_names=[f"{name}@{d.seed}" for d in databases for name in d.take_names],
        take_actions=[a for d in databases for a in d.take_actions],
        metadata={"parts": [d.metadata for d in databases]},
    )


def child(method, n_frames, database_path):
    """Fit ``method`` on the first ``n_frames`` frames of the database; print a JSON line with
    the fit time (s) and this process's peak RSS (MiB)."""
    from dataclasses import replace

    from mocap_core import create_model, load_database

    database = load_database(database_path)
    first = replace(database, c=database.c[:n_frames], q=database.q[:n_frames],
                    take=database.take[:n_frames], root_position=database.root_position[:n_frames])
    start = time.perf_counter()
    create_model(method).fit(first)
    seconds = time.perf_counter() - start
    rss_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"method": method, "frames": first.n_frames, "fit_s": seconds,
                      "peak_rss_mib": rss_mib}))


def measure(method, n_frames, database_path, timeout_s):
    """Run :func:`child` in a subprocess -> its figures (``error`` set if it failed)."""
    command = [sys.executable, __file__, "--child", method, str(n_frames), str(database_path)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return {"method": method, "frames": n_frames, "error": f"over {timeout_s:g} s"}
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["failed"])[-1]
        return {"method": method, "frames": n_frames, "error": last}
    return json.loads(done.stdout.strip().splitlines()[-1])


def table(rows, methods, sizes):
    """A Markdown table: one row per method, per size ``fit s / peak MiB``."""
    lines = ["| method | " + " | ".join(f"{n} frames" for n in sizes) + " |",
             "|---|" + "---|" * len(sizes)]
    for method in methods:
        cells = []
        for n in sizes:
            row = next(r for r in rows if r["method"] == method and r["frames"] == n)
            cells.append(row["error"] if "error" in row
                         else f"{row['fit_s']:.2f} s / {row['peak_rss_mib']:.0f} MiB")
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    from mocap_core import METHODS
    from mocap_core.commands.arguments import check_outputs
    from mocap_core.fileio import write_text

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--sizes", nargs="+", type=int, default=list(DEFAULT_SIZES))
    parser.add_argument("--work", type=Path, help="folder for the benchmark database "
                        "(default: a temporary folder; an existing database there is reused)")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per fit")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    parser.add_argument("--jobs", type=int, default=None,
                        help="processes building the database (default: every core)")
    parser.add_argument("--force", action="store_true", help="overwrite the --json file")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        work = args.work or Path(scratch)
        work.mkdir(parents=True, exist_ok=True)
        database_path = work / DATABASE_NAME
        check_outputs([args.json], [database_path], args.force)
        available = _frames_in(database_path)
        if available < max(args.sizes):
            available = build_data(database_path, max(args.sizes), args.jobs)
        print(f"database {database_path}: {available} frames at 60 Hz", flush=True)
        rows = []
        for method in args.methods:
            for n_frames in args.sizes:
                row = measure(method, n_frames, database_path, args.timeout)
                rows.append(row)
                print(json.dumps(row), flush=True)
    print()
    print(table(rows, args.methods, args.sizes))
    if args.json is not None:
        write_text(args.json, json.dumps(rows, indent=2) + "\n")


def _frames_in(database_path):
    if not database_path.is_file():
        return 0
    from mocap_core import load_database

    return load_database(database_path).n_frames


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), Path(sys.argv[4]))
    else:
        from mocap_core import guarded

        sys.exit(guarded(main))
