"""The README's "strapped by a user" table: held-out takes read through mountings a user could
produce, without and with calibration from the simulated routine through the same mountings.

Usage::

    python scripts/calibration_study.py [--model out/demo_model.npz]
                                        [--database out/demo_database.npz]
                                        [--takes 08_03 09_03 ...] [--seeds 3] [--json OUT.json]

The model and its training database come from ``make demo`` (the default method trained on the
train and validation takes). For each simulation seed (1001, 1002, ...) and each strapping:

- (a) the trained mounting, (b) every sensor turned 90 deg about its limb, (c) 180 deg,
  (d) every sensor tilted 30 deg about a random axis;
- each also perturbed as ``evaluate`` does (moved 3 cm, turned 5 deg, with that seed);

each held-out take is simulated through that strapping (seed), and so is the calibration
routine done by the take's performer (``calibration.routine.routine_motion`` on the take's own
skeleton, seed + 500); ``calibrate`` solves the mounts against the model's skeleton, as the
``calibrate`` command does, and every take is synthesized from its raw readings (without
calibration) and from the readings with its performer's mounts applied (with calibration).
The error is the evaluation module's body angle error (mean joint angle, root excluded) pooled
over the takes' frames, mean over the seeds; the mean pose of the training database is the
reference. The target: calibrated error within 3 % of the trained-mounting error (row a,
without calibration). Also checks that swapping the two forearm remotes is detected and named.
Exit status 0 when both hold, 1 otherwise.
"""

import argparse
import json
import sys
from pathlib import Path

#: Held-out test takes, a handful across actions: walk, run, swordplay, basketball, jump, dance.
DEFAULT_TAKES = ("08_03", "09_03", "02_08", "06_05", "13_40", "05_08")
ROUTINE_SEED_OFFSET = 500
TILT_SEED_OFFSET = 7919
TARGET_RATIO = 1.03


def strappings(layout, seed):
    """``[(label, layout)]``: the four strappings of the study for ``seed``, before the
    evaluation's 3 cm / 5 deg perturbation."""
    from mocap_core.sensing.layout import turned_about_limbs

    return [("exactly as in training", layout),
            ("each turned 90 deg about its limb", turned_about_limbs(layout, 90.0)),
            ("each turned 180 deg about its limb (upside down)", turned_about_limbs(layout, 180.0)),
            ("each tilted 30 deg at random",
             layout.perturbed(seed + TILT_SEED_OFFSET, offset_m=0.0, angle_deg=30.0))]


def body_error(packages, takes, readings, seed):
    """Body angle error (deg) of each package on ``takes`` read as ``readings`` (one array per
    take, in the model's mounting): the evaluation module's pooled ``joint_angle_deg_body``."""
    from mocap_core import evaluate_packages
    from mocap_core.evaluation.takes import TestTake

    package = packages[0]
    stored = [TestTake(name=take.name, action=take.action, source=take.source,
                       readings=frames, poses=take.true_poses(package.joint_names, package.fps),
                       pose_joints=tuple(package.joint_names), layout=package.layout,
                       fps=package.fps)
              for take, frames in zip(takes, readings)]
    reports = evaluate_packages(packages, stored, seeds=(seed,)).reports
    return [report["joint_angle_deg_body"] for report in reports]


def calibration(package, routine, strapping, seed):
    """What ``calibrate`` finds in the ``routine`` (a Motion) simulated through ``strapping``."""
    from mocap_core.calibration.solver import calibrate
    from mocap_core import simulate_readings

    frames = simulate_readings(routine, strapping, seed=seed + ROUTINE_SEED_OFFSET,
                               fps=package.fps)
    return calibrate(frames, package.fps, package.layout, package.skeleton, source="routine")


def swap_check(package, routine, seed):
    """The warnings of a calibration whose two forearm remotes are swapped (their channels
    exchanged), and whether one names both with the word "swapped"."""
    from mocap_core.calibration.solver import calibrate
    from mocap_core import simulate_readings

    layout = package.layout
    frames = simulate_readings(routine, layout.perturbed(seed), seed=seed, fps=package.fps)
    left, right = (3 * layout.names.index(name) for name in ("left_forearm", "right_forearm"))
    frames[:, [*range(left, left + 3), *range(right, right + 3)]] = \
        frames[:, [*range(right, right + 3), *range(left, left + 3)]]
    result = calibrate(frames, package.fps, layout, package.skeleton, source="swapped routine")
    named = any("swapped" in w and "left_forearm" in w and "right_forearm" in w
                for w in result.warnings)
    return result.warnings, named


def measure_strapping(package, mean, takes, routines, strapping, seed):
    """One row's figures for one seed: ``{"without", "with", "mean_pose", "residual_deg"}``
    (body angle errors in deg, the largest calibration residual in deg)."""
    from mocap_core.evaluation.takes import PERTURB_ANGLE_DEG, PERTURB_OFFSET_M
    from mocap_core.mounts import apply_mounts
    from mocap_core import simulate_readings

    mounted = strapping.perturbed(seed, offset_m=PERTURB_OFFSET_M, angle_deg=PERTURB_ANGLE_DEG)
    raw = [simulate_readings(take.motion, mounted, seed=seed, fps=package.fps) for take in takes]
    results = [calibration(package, routine, mounted, seed) for routine in routines]
    fixed = [apply_mounts(frames, package.layout, result.mounts)
             for frames, result in zip(raw, results)]
    without, mean_error = body_error([package, mean], takes, raw, seed)
    (with_calibration,) = body_error([package], takes, fixed, seed)
    residual = max(fit.residual_deg for result in results for fit in result.fits)
    return {"without": without, "with": with_calibration, "mean_pose": mean_error,
            "residual_deg": residual}


def main(argv=None):
    from mocap_core.calibration.routine import routine_motion
    from mocap_core import (fit_package, load_database, load_model, load_test_takes,
                            simulation_seeds, split_take_paths)
    from mocap_core.commands.arguments import check_outputs
    from mocap_core.fileio import write_text
    from mocap_core.methods.registry import MEAN_METHOD

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", type=Path, default=Path("out/demo_model.npz"))
    parser.add_argument("--database", type=Path, default=Path("out/demo_database.npz"),
                        help="the model's training database (for the mean-pose reference)")
    parser.add_argument("--takes", nargs="+", default=list(DEFAULT_TAKES),
                        help="held-out test takes (clip ids of the split's test part)")
    parser.add_argument("--seeds", type=int, default=3, help="simulation seeds 1001..1000+N")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    parser.add_argument("--force", action="store_true", help="overwrite the --json file")
    args = parser.parse_args(argv)
    check_outputs([args.json], [args.model, args.database], args.force)

    package = load_model(args.model)
    mean = fit_package(MEAN_METHOD, load_database(args.database), source=str(args.database))
    takes = load_test_takes(split_take_paths(("test",), {"test": args.takes}))
    routines = [routine_motion(take.motion.skeleton, fps=package.fps) for take in takes]
    seeds = simulation_seeds(args.seeds)
    rows = {}
    for seed in seeds:
        for label, strapping in strappings(package.layout, seed):
            figures = measure_strapping(package, mean, takes, routines, strapping, seed)
            for key, value in figures.items():
                rows.setdefault(label, {}).setdefault(key, []).append(value)
            print(f"seed {seed}: {label}: {figures['without']:.2f} deg without, "
                  f"{figures['with']:.2f} deg with calibration", file=sys.stderr, flush=True)
    warnings, named = swap_check(package, routines[0], seeds[0])
    summary = {label: {key: float(sum(values) / len(values)) for key, values in row.items()}
               for label, row in rows.items()}
    print(markdown(summary, takes, seeds, args))
    print(f"\nswapped forearm remotes detected and named: {'yes' if named else 'NO'}")
    for warning in warnings:
        print(f"  warning: {warning}")
    if args.json is not None:
        write_text(args.json, json.dumps({
            "takes": [take.name for take in takes], "seeds": list(seeds), "rows": summary,
            "per_seed": rows, "swap_named": named, "swap_warnings": warnings}, indent=2) + "\n")
    reference = summary["exactly as in training"]["without"]
    ok = named and all(row["with"] <= TARGET_RATIO * reference for row in summary.values())
    return 0 if ok else 1


def markdown(summary, takes, seeds, args):
    """The Markdown table of the study."""
    reference = summary["exactly as in training"]["without"]
    lines = [f"Model {args.model}; held-out takes {', '.join(take.name for take in takes)} "
             f"({', '.join(sorted({take.action for take in takes}))}); seeds "
             f"{', '.join(str(s) for s in seeds)}; body angle error (deg), every strapping also "
             f"moved 3 cm and turned 5 deg per seed.", "",
             "| sensors strapped | without calibration | with calibration | with / trained "
             "mounting | largest calibration residual (deg) |",
             "|---|---|---|---|---|"]
    for label, row in summary.items():
        lines.append(f"| {label} | {row['without']:.2f} | {row['with']:.2f} | "
                     f"{row['with'] / reference:.3f} | {row['residual_deg']:.2f} |")
    mean_pose = next(iter(summary.values()))["mean_pose"]
    lines.append(f"| (the mean pose, for reference) | {mean_pose:.2f} | | | |")
    return "\n".join(lines)


if __name__ == "__main__":
    from mocap_core import guarded

    sys.exit(guarded(main))
