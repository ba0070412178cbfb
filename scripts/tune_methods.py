"""Hyper-parameter search for the synthesis methods on validation takes (never the test takes).

Two protocols, both on the takes of ``mocap_core/data/splits.json`` outside its ``test`` part:

- default: train on the ``train`` takes (database seed 0, the default layout) and synthesize the
  ``validation`` takes from sensors simulated the way ``evaluate`` does it (another seed, mounts
  perturbed by that seed);
- ``--folds K``: K-fold cross-validation over the train + validation takes (take i is in fold
  ``i % K``): each fold's takes are synthesized by a model trained on all the others. Slower,
  but every one of the 75 takes is held out once, so the figures are steadier than the nine
  validation takes.

Every model runs through its default online synthesizer (``model.synthesizer()``, a new one
per take), frame by frame; with ``--offline`` each take is solved as a whole instead, as
``synthesize`` and ``evaluate`` solve it (``solve_take``: the offline solve of ``guided``,
``parts`` and ``match``, the causal synthesizer of the others). Printed per variant: body
joint-angle error (deg, mean geodesic error over all joints but the root, pooled over frames and
seeds), jitter ratio (pooled mean third difference of joint positions, synthesized / ground
truth), output lag (the shift in frames, 0..8, at which the output best matches the truth: 0 =
no delay), and the cost per frame (median / p99 ms of ``step``; with ``--offline``, of the
whole take's solve divided by its frames, over the takes), on whatever else the machine is
running.

Usage::

    python scripts/tune_methods.py [--grid quick|full] [--seeds 2001 2002 2003] [--folds K]
        [--offline] [--json out.json] [--cache DIR] [--only LABEL_SUBSTRING ...]
    python scripts/tune_methods.py --benchmark [--cache DIR]

``--cache`` keeps the simulated training databases between runs. ``--benchmark`` fits the
default ``match`` and ``parts`` models on every embedded take and prints their per-frame cost.
``--json`` is written through the safe-replace helper; an existing file needs ``--force``, and a
cached database (an input) is never written over.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mocap_core import (DEFAULT_COPIES, Database, ModelPackage, body_angle_error, build_database,
                        check_outputs, create_model, guarded, joint_angle_error, load_test_takes,
                        method_of, pose_positions, root_column, solve_take, split_take_paths,
                        third_difference_norms, write_text)

MAX_LAG = 8
#: The frame rate the per-frame figures of the grid refer to, Hz.
GRID_FPS = 60.0


def frames(n):
    """``n`` frames at :data:`GRID_FPS`, in seconds."""
    return n / GRID_FPS


def half_life(per_frame):
    """The half-life (s) of a decay by the factor ``per_frame`` each frame at :data:`GRID_FPS`
    (0: none)."""
    return 0.0 if per_frame == 0 else -1.0 / (GRID_FPS * np.log2(per_frame))


def variants(grid):
    """``[(label, model)]`` to compare: the baselines, then matching and windowed variants."""
    out = [("mean", create_model("mean")), ("lle (paper)", create_model("lle")),
           ("pca", create_model("pca")), ("knn k=10", create_model("knn")),
           ("wknn w=5", create_model("wknn")),
           ("wknn w=5 smoothing=0.7", create_model("wknn", smoothing=half_life(0.7))),
           ("wknn w=5 smoothing=0.5x3", create_model("wknn", smoothing=half_life(0.5),
                                                     smoothing_passes=3)),
           ("match default", create_model("match")), ("parts default", create_model("parts")),
           ("guided default", create_model("guided"))]
    if grid == "quick":
        return out
    out += [("parts legs apart", create_model("parts", limbs=["left_leg", "right_leg"])),
            ("parts legs + arms apart", create_model("parts", limbs=["left_arm", "right_arm",
                                                                     "left_leg", "right_leg"])),
            ("parts lower + arms", create_model("parts", limbs=["legs", "left_arm", "right_arm"])),
            ("parts context_weight=0.2", create_model("parts", context_weight=0.2)),
            ("parts body n_blend=10", create_model("parts", body_params={"n_blend": 10})),
            ("parts limb raw_scale=0.5", create_model("parts", limb_params={"raw_scale": 0.5})),
            ("guided members=1", create_model("guided", members=1))]
    base = create_model("match").get_params()
    grid_points = {  # labels in frames and per-frame factors at GRID_FPS, as first tuned
        "smoothing": {0.0: 0.0, 0.7: half_life(0.7)},
        "smoothing_passes": {n: n for n in (1, 2, 4)},
        "raw_scale": {x: x for x in (0.0, 0.5, 2.0)},
        "dynamic_scale": {x: x for x in (0.5, 2.0)},
        "cutoff_hz": {x: x for x in (1.5, 6.0)},
        "window": {2: frames(2), 4: frames(6)},  # entries 2 frames apart
        "n_components": {24: 24, None: None},
        "n_blend": {n: n for n in (5, 10, 20)},
        "horizon": {1: frames(0), 12: frames(11)},  # frames compared
        "lead": {n: frames(n) for n in (0, 2, 4)},
        "decay": {x: half_life(x) for x in (0.3, 0.8)},
    }
    for name, values in grid_points.items():
        for label, value in values.items():
            out.append((f"match {name}={label}", create_model("match", **{**base, name: value})))
    out.append(("match first try (issue's recipe)", create_model(
        "match", **{**base, "window": frames(6), "raw_scale": 0.0, "horizon": frames(11),
                    "decay": half_life(0.8), "n_fresh": 10, "n_blend": 5, "n_components": 32,
                    "lead": 0.0, "smoothing": half_life(0.7), "smoothing_passes": 1})))
    return out


#: Names of the databases kept in ``--cache``.
CACHED_DATABASES = ("train-db", "train-validation-db", "all-db")


def cache_paths(cache):
    """The database files kept in the folder ``cache`` (none without one)."""
    return [Path(cache) / f"{name}.npz" for name in CACHED_DATABASES] if cache else []


def cached_database(cache, name, paths):
    """The database (seed 0, the default copies) of the BVH ``paths``, kept as
    ``cache/<name>.npz`` if ``cache``
    (``name``: one of :data:`CACHED_DATABASES`)."""
    path = Path(cache) / f"{name}.npz" if cache else None
    if path is not None and path.is_file():
        database = Database.load(path)
        if database.n_copies == DEFAULT_COPIES:  # else a cache of an earlier release: rebuilt
            return database
    database = build_database(paths, seed=0, progress=False, copies=DEFAULT_COPIES)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        database.save(path)
    return database


def held_out_sets(database, paths, seeds):
    """``[(take index, readings (n, C), truth (n, 4K))]``: each BVH take of ``paths`` simulated
    with every seed as ``evaluate`` does; the index is the take's position in ``paths``."""
    sets = []
    for index, take in enumerate(load_test_takes(paths)):
        truth = take.true_poses(database.joint_names, database.fps)
        for seed in seeds:
            sets.append((index, take.sensor_frames(database.layout, database.fps, seed), truth))
    return sets


def validation_protocol(cache, seeds):
    """``[(training database, held-out sets)]`` of the train / validation split."""
    database = cached_database(cache, "train-db", split_take_paths(("train",)))
    return [(database, held_out_sets(database, split_take_paths(("validation",)), seeds))]


def fold_protocol(cache, seeds, folds):
    """``[(training database, held-out sets)]`` per fold of the train + validation takes."""
    paths = split_take_paths(("train", "validation"))
    everything = cached_database(cache, "train-validation-db", paths)
    sets = held_out_sets(everything, paths, seeds)
    protocol = []
    for fold in range(folds):
        held = [i for i in range(len(paths)) if i % folds == fold]
        kept = [i for i in range(len(paths)) if i % folds != fold]
        protocol.append((everything.select_takes(kept), [s for s in sets if s[0] in held]))
    return protocol


def score(model, database, sets, offline=False):
    """Raw figures of a fitted ``model`` on held-out ``sets`` (see :func:`held_out_sets`),
    frame by frame through its synthesizer, or each take solved as a whole (``offline``)."""
    root = root_column(database.skeleton, database.joint_names)
    errors, jitters, truth_jitters, step_ms = [], [], [], []
    lag_errors = np.zeros(MAX_LAG + 1)
    package = package_of(model, database) if offline else None
    for _, readings, truth in sets:
        out = (whole_take(package, readings, step_ms) if offline
               else frame_by_frame(model, readings, step_ms))
        errors.append(body_angle_error(joint_angle_error(out, truth), root))
        jitters.append(third_difference_norms(
            pose_positions(database.skeleton, database.joint_names, out)))
        truth_jitters.append(third_difference_norms(
            pose_positions(database.skeleton, database.joint_names, truth)))
        for lag in range(MAX_LAG + 1):
            lag_errors[lag] += body_angle_error(
                joint_angle_error(out[lag:], truth[:len(truth) - lag]), root).sum()
    return {"errors": errors, "jitters": jitters, "truth_jitters": truth_jitters,
            "lag_errors": lag_errors, "step_ms": step_ms}


def frame_by_frame(model, readings, step_ms):
    """The poses ``(n, 4K)`` of ``readings (n, C)`` g by a new synthesizer of ``model``, frame
    by frame; each ``step``'s ms appended to ``step_ms``."""
    synthesizer = model.synthesizer()
    out = np.empty((len(readings), model.n_outputs_))
    for i, frame in enumerate(readings):
        start = time.perf_counter()
        out[i] = synthesizer.step(frame)
        step_ms.append(1e3 * (time.perf_counter() - start))
    return out


def package_of(model, database):
    """The :class:`ModelPackage` of ``model`` fitted on ``database``, for ``solve_take``."""
    return ModelPackage(model=model, skeleton=database.skeleton,
                        joint_names=list(database.joint_names), layout=database.layout,
                        fps=database.fps, rest_root_position=np.zeros(3))


def whole_take(package, readings, step_ms):
    """The poses ``(n, 4K)`` of the take ``readings (n, C)`` g solved as a whole
    (``solve_take``) by the model of ``package``; the solve's ms per frame appended to
    ``step_ms``."""
    start = time.perf_counter()
    poses = solve_take(package, readings).poses
    step_ms.append(1e3 * (time.perf_counter() - start) / max(1, len(readings)))
    return poses


def summary(parts):
    """The figures of a variant from its :func:`score` parts over folds -> dict."""
    def joined(key):
        return np.concatenate([np.ravel(a) for part in parts for a in part[key]])

    return {"body_deg": float(joined("errors").mean()),
            "jitter_ratio": float(joined("jitters").mean() / joined("truth_jitters").mean()),
            "lag_frames": int(np.argmin(sum(part["lag_errors"] for part in parts))),
            "step_ms_median": float(np.median(joined("step_ms"))),
            "step_ms_p99": float(np.percentile(joined("step_ms"), 99))}


def benchmark(cache):
    """Fit the default ``match`` and ``parts`` models on every embedded take; print per-frame
    step cost."""
    from mocap_core import default_takes

    database = cached_database(cache, "all-db", default_takes())
    sets = held_out_sets(database, split_take_paths(("validation",)), [4242])
    for model in (create_model("match"), create_model("parts")):
        benchmark_model(model.fit(database), database, sets)


def benchmark_model(model, database, sets):
    """Print the per-frame step cost of a fitted ``model`` on held-out ``sets``."""
    synthesizer = model.synthesizer()
    times = []
    for _, readings, _ in sets:
        synthesizer.reset()
        for frame in readings:
            start = time.perf_counter()
            synthesizer.step(frame)
            times.append(1e3 * (time.perf_counter() - start))
    times = np.asarray(times)
    print(f"{method_of(model)} on {database.n_frames} frames ({database.n_takes} takes): step "
          f"median {np.median(times):.3f} ms, p99 {np.percentile(times, 99):.3f} ms over "
          f"{len(times)} frames")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--grid", choices=("quick", "full"), default="quick")
    parser.add_argument("--seeds", type=int, nargs="+", default=[2001, 2002, 2003])
    parser.add_argument("--folds", type=int, default=0,
                        help="cross-validate over the train + validation takes in this many folds")
    parser.add_argument("--offline", action="store_true",
                        help="solve each held-out take as a whole (as synthesize and evaluate "
                             "do), not frame by frame")
    parser.add_argument("--json", type=Path, help="write the table as JSON here")
    parser.add_argument("--force", action="store_true", help="overwrite the --json file")
    parser.add_argument("--cache", help="folder to keep the training database in")
    parser.add_argument("--only", nargs="+",
                        help="run only variants whose label contains one of these")
    parser.add_argument("--benchmark", action="store_true",
                        help="per-frame cost of the default match and parts models on all "
                             "embedded takes")
    args = parser.parse_args(argv)
    check_outputs([args.json], cache_paths(args.cache), args.force)
    if args.benchmark:
        benchmark(args.cache)
        return 0
    protocol = (fold_protocol(args.cache, args.seeds, args.folds) if args.folds
                else validation_protocol(args.cache, args.seeds))
    print(f"{len(protocol)} training set(s) (the first: {protocol[0][0].n_frames} frames); "
          f"held out: {sum(len(s[1]) for _, sets in protocol for s in sets)} frames", flush=True)
    rows = []
    print(f"{'variant':34s} {'body deg':>8s} {'jitter x':>8s} {'lag':>4s} {'ms med':>7s} "
          f"{'ms p99':>7s}")
    for label, model in variants(args.grid):
        if args.only and not any(part in label for part in args.only):
            continue
        parts = [score(model.fit(database), database, sets, args.offline)
                 for database, sets in protocol]
        row = {"variant": label, "method": method_of(model), "params": model.get_params(),
               **summary(parts)}
        rows.append(row)
        print(f"{label:34s} {row['body_deg']:8.2f} {row['jitter_ratio']:8.2f} "
              f"{row['lag_frames']:4d} {row['step_ms_median']:7.3f} {row['step_ms_p99']:7.3f}",
              flush=True)
    if args.json:
        write_text(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(guarded(main))
