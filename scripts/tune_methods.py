"""Hyper-parameter search for the synthesis methods, on the VALIDATION takes only.

Trains every variant on the training takes of ``mocap_core/data/splits.json`` (database seed 0,
the default layout) and synthesizes the validation takes from sensors simulated the way
``evaluate`` does it (another seed, mounts perturbed by that seed), through each model's default
online synthesizer (``model.synthesizer().run``, reset per take). Test takes are never read.

Printed per variant: body joint-angle error (deg, mean geodesic error over all joints but the
root, pooled over frames and seeds), jitter ratio (mean third difference of joint positions,
synthesized / ground truth), output lag (the shift in frames, 0..8, at which the output best
matches the truth: 0 = no added delay), and per-frame ``step`` cost (median / p99 ms).

Usage::

    python scripts/tune_methods.py [--grid quick|full] [--seeds 2001 2002] [--json out.json]
        [--cache DIR] [--only LABEL_SUBSTRING]

``--cache`` keeps the training database (``train-db.npz``) between runs. ``--benchmark`` instead
fits the chosen default on every embedded take and prints its per-frame cost.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mocap_core.baselines import MeanPoseModel, NearestNeighbourModel
from mocap_core.database import Database, build_database
from mocap_core.evaluation import (body_angle_error, jitter, joint_angle_error, load_test_takes,
                                   pose_positions, root_column, split_take_paths)
from mocap_core.matching import MotionMatchingModel
from mocap_core.windowed import WindowedKNNModel

MAX_LAG = 8


def variants(grid):
    """``[(label, model)]`` to compare: the baselines, then matching and windowed variants."""
    out = [("mean", MeanPoseModel()), ("knn k=10", NearestNeighbourModel()),
           ("wknn w=5", WindowedKNNModel()),
           ("wknn w=5 smoothing=0.7", WindowedKNNModel(smoothing=0.7)),
           ("wknn w=5 smoothing=0.5x3", WindowedKNNModel(smoothing=0.5, smoothing_passes=3)),
           ("match default", MotionMatchingModel())]
    if grid == "quick":
        return out
    base = MotionMatchingModel().get_params()
    grid_points = {
        "smoothing": [0.0, 0.7],
        "smoothing_passes": [1, 2],
        "raw_scale": [0.0, 0.5, 2.0],
        "dynamic_scale": [0.5, 2.0],
        "cutoff_hz": [1.5, 6.0],
        "window": [2, 4],
        "n_components": [24, None],
        "n_blend": [5, 10, 30],
        "horizon": [1, 4, 12],
        "decay": [0.3, 0.8],
    }
    for name, values in grid_points.items():
        for value in values:
            out.append((f"match {name}={value}", MotionMatchingModel(**{**base, name: value})))
    out.append(("match old (w=4 s=2 raw=0 h=12 d=0.8 k=5 s=0.7x1)", MotionMatchingModel(
        **{**base, "window": 4, "raw_scale": 0.0, "horizon": 12, "decay": 0.8, "n_fresh": 10,
           "n_blend": 5, "n_components": 32, "smoothing": 0.7, "smoothing_passes": 1})))
    return out


def training_database(cache):
    """The training takes' database (seed 0), from ``cache/train-db.npz`` if present."""
    path = Path(cache) / "train-db.npz" if cache else None
    if path is not None and path.is_file():
        return Database.load(path)
    database = build_database(split_take_paths(("train",)), seed=0, progress=False)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        database.save(path)
    return database


def validation_sets(database, seeds):
    """``[(name, readings (n, C), truth (n, 4K))]`` of every validation take and seed."""
    sets = []
    for take in load_test_takes(split_take_paths(("validation",))):
        truth = take.true_poses(database.joint_names, database.fps)
        for seed in seeds:
            sets.append((f"{take.name}/{seed}", take.sensor_frames(database.layout,
                                                                   database.fps, seed), truth))
    return sets


def score(model, database, sets):
    """Validation figures of a fitted ``model`` -> dict (see the module docstring)."""
    root = root_column(database.skeleton, database.joint_names)
    errors, jitters, truth_jitters, step_ms = [], [], [], []
    lag_errors = np.zeros(MAX_LAG + 1)
    for _, readings, truth in sets:
        synthesizer = model.synthesizer()
        out = np.empty(truth.shape)
        for i, frame in enumerate(readings):
            start = time.perf_counter()
            out[i] = synthesizer.step(frame)
            step_ms.append(1e3 * (time.perf_counter() - start))
        errors.append(body_angle_error(joint_angle_error(out, truth), root))
        jitters.append(jitter(pose_positions(database.skeleton, database.joint_names, out)))
        truth_jitters.append(jitter(pose_positions(database.skeleton, database.joint_names,
                                                   truth)))
        for lag in range(MAX_LAG + 1):
            lag_errors[lag] += body_angle_error(
                joint_angle_error(out[lag:], truth[:len(truth) - lag]), root).sum()
    frames = np.concatenate(errors)
    return {"body_deg": float(frames.mean()),
            "jitter_ratio": float(np.sum(jitters) / np.sum(truth_jitters)),
            "lag_frames": int(np.argmin(lag_errors)),
            "step_ms_median": float(np.median(step_ms)),
            "step_ms_p99": float(np.percentile(step_ms, 99))}


def benchmark(cache):
    """Fit the default ``match`` model on every embedded take; print per-frame step cost."""
    from mocap_core.data import default_takes

    path = Path(cache) / "all-db.npz" if cache else None
    if path is not None and path.is_file():
        database = Database.load(path)
    else:
        database = build_database(default_takes(), seed=0, progress=False)
        if path is not None:
            database.save(path)
    model = MotionMatchingModel().fit(database.c, database.q, database.take)
    frames = validation_sets(database, [4242])
    for use_kdtree in (True, False):
        synthesizer = model.synthesizer(use_kdtree=use_kdtree)
        times = []
        for _, readings, _ in frames:
            synthesizer.reset()
            for frame in readings:
                start = time.perf_counter()
                synthesizer.step(frame)
                times.append(1e3 * (time.perf_counter() - start))
        times = np.asarray(times[50:])
        print(f"match on {database.n_frames} frames ({database.n_takes} takes), "
              f"backend {synthesizer._index.backend}: step median {np.median(times):.3f} ms, "
              f"p99 {np.percentile(times, 99):.3f} ms over {len(times)} frames")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grid", choices=("quick", "full"), default="quick")
    parser.add_argument("--seeds", type=int, nargs="+", default=[2001])
    parser.add_argument("--json", help="write the table as JSON here")
    parser.add_argument("--cache", help="folder to keep the training database in")
    parser.add_argument("--only", help="run only variants whose label contains this")
    parser.add_argument("--benchmark", action="store_true",
                        help="per-frame cost of the default match model on all embedded takes")
    args = parser.parse_args(argv)
    if args.benchmark:
        benchmark(args.cache)
        return 0
    database = training_database(args.cache)
    sets = validation_sets(database, args.seeds)
    print(f"train: {database.n_frames} frames, {database.n_takes} takes; validation: "
          f"{sum(len(s[1]) for s in sets)} frames ({len(sets)} take-seeds)", flush=True)
    rows = []
    print(f"{'variant':34s} {'body deg':>8s} {'jitter x':>8s} {'lag':>4s} {'ms med':>7s} "
          f"{'ms p99':>7s}")
    for label, model in variants(args.grid):
        if args.only and args.only not in label:
            continue
        model.fit(database.c, database.q, database.take)
        row = {"variant": label, "method": model.method, "params": model.get_params(),
               **score(model, database, sets)}
        rows.append(row)
        print(f"{label:34s} {row['body_deg']:8.2f} {row['jitter_ratio']:8.2f} "
              f"{row['lag_frames']:4d} {row['step_ms_median']:7.3f} {row['step_ms_p99']:7.3f}",
              flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
