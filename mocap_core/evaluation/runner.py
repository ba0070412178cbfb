"""Evaluation over held-out takes and simulation seeds: every model, the same readings.

:func:`evaluate_packages` (:func:`compare_packages`, and :func:`evaluate_takes` for one model)
synthesize every held-out take (:mod:`.takes`) with every model from the same readings, over
several simulation seeds, and build the JSON-ready report described in :func:`evaluate_takes`
from the metrics of :mod:`.metrics`. A BVH take is simulated per seed (:func:`simulation_seeds`:
1001, 1002, ..., never a seed that simulated the training database) through the model's layout
perturbed with that seed; a database take brings its own readings.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import MocapError
from .metrics import (body_angle_error, joint_angle_error, literature_errors, normalized_rms,
                      pose_positions, root_column, root_tilt_error, third_difference_norms)
from .root_metrics import ROOT_METRICS, driven_skeleton, root_errors
from .takes import TestTake, load_test_takes

DEFAULT_SEEDS = (1001, 1002, 1003)
#: The project's metrics, then the field's (TransPose / PIP, :mod:`.metrics`).
SCALAR_METRICS = ("normalized_rms", "joint_angle_deg", "joint_angle_deg_body", "root_tilt_deg",
                  "jitter", "jitter_ground_truth", "sip_deg", "global_angle_deg",
                  "position_error_cm", "jitter_m_s3", "jitter_ground_truth_m_s3") + ROOT_METRICS
REPORT_KEYS = SCALAR_METRICS + ("frames", "method", "solve", "per_take", "per_joint",
                                "per_action", "seeds", "spread")


@dataclass
class Evaluation:
    """What :func:`evaluate_packages` measured.

    ``reports``: one JSON-ready report per model (see :func:`evaluate_takes`); ``labels``: a
    name per model; ``frame_errors``: ``{take name: [per model {"normalized_rms": (n,),
    "joint_angle_deg_body": (n,) deg}]}`` for the first seed, for per-frame plots; ``fps``: the
    frame rate of those series (Hz).
    """

    reports: list
    labels: list
    frame_errors: dict
    fps: float


def _root_quaternions(q, root):
    return np.asarray(q, dtype=np.float64)[:, 4 * root:4 * root + 4]


def _take_errors(package, q_synth, q_true, truth_jitter):
    """Per-frame errors of one take: a dict of arrays (see :func:`_pooled` for the keys)."""
    angles = joint_angle_error(q_synth, q_true)
    root = root_column(package.skeleton, package.joint_names)
    tilt = None if root is None else root_tilt_error(_root_quaternions(q_synth, root),
                                                     _root_quaternions(q_true, root))
    return {
        "normalized_rms": normalized_rms(q_synth, q_true),
        "angles": angles,
        "joint_angle_deg_body": body_angle_error(angles, root),
        "root_tilt_deg": tilt,
        "jitter": third_difference_norms(pose_positions(package.skeleton, package.joint_names,
                                                        q_synth)),
        "jitter_ground_truth": truth_jitter,
        **literature_errors(package.skeleton, package.joint_names, q_synth, q_true, package.fps),
    }


def _mean_or_none(values):
    values = np.asarray(values, dtype=np.float64)
    return float(values.mean()) if values.size else None


def _pooled(errors):
    """Scalar metrics over the frames of several takes' errors, pooled: a dict of
    :data:`SCALAR_METRICS` (jitter in mm/frame^3, the field's jitter in m/s^3, positions in cm;
    ``None`` where undefined) and ``frames``."""
    def joined(key):
        return np.concatenate([np.ravel(e[key]) for e in errors if e.get(key) is not None]
                              or [[]])

    return {
        "normalized_rms": _mean_or_none(joined("normalized_rms")),
        "joint_angle_deg": _mean_or_none(joined("angles")),
        "joint_angle_deg_body": _mean_or_none(joined("joint_angle_deg_body")),
        "root_tilt_deg": _mean_or_none(joined("root_tilt_deg")),
        "jitter": _scaled(_mean_or_none(joined("jitter")), 1000.0),
        "jitter_ground_truth": _scaled(_mean_or_none(joined("jitter_ground_truth")), 1000.0),
        "sip_deg": _mean_or_none(joined("sip_deg")),
        "global_angle_deg": _mean_or_none(joined("global_angle_deg")),
        "position_error_cm": _scaled(_mean_or_none(joined("position_error_m")), 100.0),
        "jitter_m_s3": _mean_or_none(joined("jerk_m_s3")),
        "jitter_ground_truth_m_s3": _mean_or_none(joined("jerk_ground_truth_m_s3")),
        **{key: _mean_or_none(joined(key)) for key in ROOT_METRICS},
        "frames": int(sum(len(e["normalized_rms"]) for e in errors)),
    }


def _scaled(value, factor):
    return None if value is None else value * factor


def _across_seeds(summaries, keys=SCALAR_METRICS):
    """Mean and spread (population std) of ``keys`` across per-seed summaries -> (mean, spread);
    a key that is ``None`` in any seed stays ``None``."""
    mean, spread = {}, {}
    for key in keys:
        values = [s[key] for s in summaries]
        if any(v is None for v in values):
            mean[key] = spread[key] = None
        else:
            mean[key] = float(np.mean(values))
            spread[key] = float(np.std(values))
    return mean, spread


def _unique_names(takes):
    names, seen = [], {}
    for take in takes:
        seen[take.name] = seen.get(take.name, 0) + 1
        names.append(take.name if seen[take.name] == 1 else f"{take.name}#{seen[take.name]}")
    return names


def simulation_seeds(count):
    """The first ``count`` evaluation seeds: ``1001, 1002, ...`` (:data:`DEFAULT_SEEDS` for 3),
    far from the database's default training seeds ``0 .. n_takes - 1``."""
    if count < 1:
        raise MocapError(f"at least one simulation seed is needed, got {count}")
    return tuple(DEFAULT_SEEDS[0] + i for i in range(count))


def _check_seeds(packages, seeds):
    """Refuse an evaluation seed that simulated a model's training data."""
    if not seeds:
        raise MocapError("at least one simulation seed is needed")
    for package in packages:
        used = training_seeds(package)
        clash = sorted(int(s) for s in seeds if int(s) in used)
        if clash:
            raise MocapError(f"simulation seed {clash[0]} also simulated the training data of "
                             f"the {package.method} model; choose other seeds")


def training_seeds(package):
    """Seeds that simulated the training database of ``package``: the database seed plus each
    take's index (the database's rule), from the training metadata ``database_seed`` and
    ``takes`` (a count or a list of names) -> ``range`` (empty if unrecorded; a range holds no
    list, so a count of 10^12 costs nothing). MocapError if ``takes`` is neither."""
    seed = package.metadata.get("database_seed")
    takes = package.metadata.get("takes", 1)
    if not isinstance(seed, int) or isinstance(seed, bool):
        return range(0)
    if isinstance(takes, (list, tuple)):
        count = len(takes)
    elif isinstance(takes, int) and not isinstance(takes, bool) and takes >= 0:
        count = takes
    else:
        raise MocapError(f"the {package.method} model's training metadata 'takes' is "
                         f"not a count nor a list of take names: {takes!r:.40}")
    return range(seed, seed + count)


def evaluate_packages(packages, takes, seeds=DEFAULT_SEEDS, labels=None, progress=False,
                      mounts=None, simulation=None, jobs=1, scheduler=None, in_place=False,
                      causal=False):
    """Evaluate several models on the same takes and seeds -> :class:`Evaluation`.

    ``packages``: :class:`~mocap_core.modelfile.ModelPackage` list; ``takes``:
    :class:`TestTake` list (or
    paths for :func:`load_test_takes`); ``seeds``: simulation seeds (each BVH take is simulated
    once per seed and model layout, and every model with that layout gets the same readings; a
    database take's stored readings are used once and count for every seed). ``labels``: a name
    per model (default: the methods). ``progress``: a progress bar on stderr. ``mounts``:
    :class:`~mocap_core.mounts.Mounts` applied to every reading before synthesis
    (``mounts.apply_mounts`` into each model's layout), simulated or stored alike; checked
    against each model's layout. ``simulation``: what simulates the BVH takes (a simulation
    of ``sensing.catalogue``, e.g. ``simulation_named("other")``; None: the project's own).
    ``jobs`` (local processes, ``None``: every core) or ``scheduler`` (a Dask scheduler's
    address) spread the takes (:mod:`~mocap_core.parallel`); the figures are the same
    whichever way. Every take is solved as a whole with its root motion
    (:func:`~mocap_core.root_motion.synthesize_take`: offline, looking ahead, for the methods
    that have that solve; ``causal``: exactly as Live) on its own skeleton
    (:func:`~.root_metrics.driven_skeleton`): ``in_place`` keeps the root over the origin.
    Each report's ``solve`` says how its takes were solved.
    """
    from ..parallel import map_in_order
    from ..progress import Progress
    from ..solve import solve_kind

    if not all(isinstance(t, TestTake) for t in takes):
        takes = load_test_takes(takes)
    seeds = [int(s) for s in seeds]
    _check_seeds(packages, seeds)
    labels = list(labels) if labels is not None else [p.method for p in packages]
    for take in takes:
        for package in packages:
            take.check_fits(package)
    for package in packages if mounts else ():
        mounts.check(package.layout)
    names = _unique_names(takes)
    errors = [[[None] * len(takes) for _ in seeds] for _ in packages]
    work = TakeWork(packages, seeds, mounts, simulation, in_place, causal)
    with Progress(len(takes), "evaluate", enabled=progress) as bar:
        done = map_in_order(_take_errors_of, takes, jobs=jobs, scheduler=scheduler, shared=work,
                            costs=[take.n_frames for take in takes])
        for t, (take, per_model) in enumerate(zip(takes, done)):
            for m, per_seed in enumerate(per_model):
                for s, take_errors in enumerate(per_seed):
                    errors[m][s][t] = take_errors
            bar.update(1, item=take.name)
    reports = [_report(package, names, takes, seeds, per_seed, solve_kind(package.model, causal))
               for package, per_seed in zip(packages, errors)]
    frame_errors = {name: [{"normalized_rms": per_seed[0][t]["normalized_rms"],
                            "joint_angle_deg_body": per_seed[0][t]["joint_angle_deg_body"]}
                           for per_seed in errors]
                    for t, name in enumerate(names)}
    fps = float(packages[0].fps) if packages else 0.0
    return Evaluation(reports=reports, labels=labels, frame_errors=frame_errors, fps=fps)


@dataclass
class TakeWork:
    """What every take of one evaluation is measured with (sent with every take to a local
    process, once to each Dask worker): the model packages, the simulation seeds, the mounts
    (or None), the simulation of the BVH takes (None: the project's own), and how the takes are
    solved: ``in_place`` (root x = z = 0), ``causal`` (as Live; else the offline solve)."""

    packages: list
    seeds: list
    mounts: object
    simulation: object = None
    in_place: bool = False
    causal: bool = False


def _take_errors_of(work, take):
    """Per-frame errors of one held-out ``take``: ``[per model [per seed errors]]`` (a
    database take's stored readings count for every seed)."""
    from ..mounts import apply_mounts
    from ..root_motion import floors_of, synthesize_take

    errors = [[None] * len(work.seeds) for _ in work.packages]
    truth = [_truth(package, take) for package in work.packages]
    for s, seed in enumerate(work.seeds):
        readings = {}
        for m, package in enumerate(work.packages):
            if take.motion is None and s > 0:
                errors[m][s] = errors[m][0]
                continue
            key = (package.layout.to_json(), float(package.fps))
            if key not in readings:
                readings[key] = apply_mounts(take.sensor_frames(package.layout, package.fps,
                                                                seed, work.simulation),
                                             package.layout, work.mounts)
            skeleton = driven_skeleton(take, package)
            track = synthesize_take(package, readings[key], skeleton=skeleton,
                                    in_place=work.in_place, causal=work.causal)
            _check_frames(take, track.poses, truth[m][0])
            errors[m][s] = {**_take_errors(package, track.synthesized, *truth[m]),
                            **root_errors(take, package, track, skeleton,
                                          floors_of(package, skeleton), truth[m][0])}
    return errors


def _truth(package, take):
    """True poses of ``take`` for ``package`` and their jitter norms -> (q (n, 4K), (n-3, J))."""
    q_true = take.true_poses(package.joint_names, package.fps)
    return q_true, third_difference_norms(pose_positions(package.skeleton, package.joint_names,
                                                         q_true))


def _check_frames(take, q_synth, q_true):
    if q_synth.shape != q_true.shape:
        raise MocapError(f"{take.source}: take {take.name}: synthesized {q_synth.shape} "
                         f"poses for {q_true.shape} true ones")


def compare_packages(packages, takes, seeds=DEFAULT_SEEDS, causal=False):
    """Reports of several models on the same takes and readings -> ``list[dict]`` (one
    :func:`evaluate_takes` report per model, in order)."""
    return evaluate_packages(packages, takes, seeds, causal=causal).reports


def evaluate_takes(package, takes, seeds=DEFAULT_SEEDS, causal=False):
    """Evaluate one model on held-out takes over several simulation seeds -> report dict.

    ``package``: :class:`~mocap_core.modelfile.ModelPackage`; ``takes``: :class:`TestTake` list
    or file
    paths (BVH or database, see :func:`load_test_takes`); ``seeds``: simulation seeds (sensors
    of BVH takes simulated with each, through the layout perturbed with that seed).

    Keys (:data:`REPORT_KEYS`): ``method``; ``solve`` (``"offline"``: the take solved as a
    whole, looking ahead; ``"causal"``: as Live); ``frames`` (frames per seed); ``seeds``; the
    scalar
    metrics, each the mean over seeds of the value pooled over every frame of every take:
    ``normalized_rms``, ``joint_angle_deg`` (mean geodesic error over all joints), ``joint_angle_
    deg_body`` (all joints but the root), ``root_tilt_deg`` (heading removed), ``jitter`` and
    ``jitter_ground_truth`` (mm/frame^3), and the field's (TransPose / PIP, on the reduced pose,
    :mod:`.metrics`): ``sip_deg`` (upper arms and legs), ``global_angle_deg``,
    ``position_error_cm`` (hips aligned), ``jitter_m_s3`` and ``jitter_ground_truth_m_s3`` (mean
    jerk); the root and the feet (:mod:`.root_metrics`, the synthesized motion on the take's
    own skeleton): ``root_travel_error_pct``, ``root_height_error_cm``, ``heading_error_deg``,
    ``foot_skate_cm_s`` and ``foot_float_cm`` (on the capture's planted frames), the capture's
    own ``foot_skate_capture_cm_s`` and ``foot_float_capture_cm``, and
    ``joint_angle_deg_body_planted`` (the body angle of the output poses, the feet planted by
    the legs' IK; ``joint_angle_deg_body`` is the synthesizer's poses');
    ``spread``: their standard deviation across seeds;
    ``per_take`` and ``per_action``: ``{name: {the scalar metrics, "frames", "spread", and
    "action" or "takes"}}``; ``per_joint``:
    ``{joint: {"joint_angle_deg", "spread": {"joint_angle_deg"}}}``.
    Undefined values (no root among the joints, a SIP joint missing, takes under 4 frames for
    jitter, no captured root in a database take, no window where the capture travels, no floor
    of a model without root motion) are ``None``.
    """
    return evaluate_packages([package], takes, seeds, causal=causal).reports[0]


def _report(package, names, takes, seeds, per_seed, solve):
    """The report of one model (solved the ``solve`` way) from ``per_seed[s][t]`` take
    errors."""
    overall, spread = _across_seeds([_pooled(take_errors) for take_errors in per_seed])
    report = {"method": package.method, "solve": solve, **overall,
              "frames": _pooled(per_seed[0])["frames"], "seeds": list(seeds), "spread": spread}
    report["per_take"] = {}
    for t, name in enumerate(names):
        mean, take_spread = _across_seeds([_pooled([take_errors[t]]) for take_errors in per_seed])
        report["per_take"][name] = {"action": takes[t].action, **mean,
                                    "frames": _pooled([per_seed[0][t]])["frames"],
                                    "spread": take_spread}
    report["per_action"] = {}
    for action in sorted({take.action for take in takes}):
        members = [t for t, take in enumerate(takes) if take.action == action]
        mean, action_spread = _across_seeds(
            [_pooled([take_errors[t] for t in members]) for take_errors in per_seed])
        report["per_action"][action or "(unknown)"] = {
            "takes": [names[t] for t in members], **mean,
            "frames": _pooled([per_seed[0][t] for t in members])["frames"],
            "spread": action_spread}
    joint_means = np.array([np.concatenate([e["angles"] for e in take_errors]).mean(axis=0)
                            for take_errors in per_seed])
    report["per_joint"] = {name: {"joint_angle_deg": float(joint_means[:, k].mean()),
                                  "spread": {"joint_angle_deg": float(joint_means[:, k].std())}}
                           for k, name in enumerate(package.joint_names)}
    return {key: report[key] for key in REPORT_KEYS}
