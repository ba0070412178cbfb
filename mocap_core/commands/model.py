"""Commands of the model: ``train`` (database -> model file) and ``synthesize`` (sensors -> BVH)."""

import inspect
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..errors import MocapError
from .. import limits
from .arguments import check_outputs, chosen_options, non_negative_float, random_seed, \
    unit_interval

#: ``synthesize`` option -> synthesizer keyword it sets.
SYNTHESIS_OPTIONS = {"smoothing": "smoothing", "history_weight": "history_weight"}

#: Relative difference of input and model frame rates above which ``synthesize`` warns.
FPS_TOLERANCE = 0.01


def register(subparsers):
    """Add ``train`` and ``synthesize`` to ``subparsers``."""
    _register_train(subparsers)
    _register_synthesize(subparsers)


def _register_train(subparsers):
    from ..methods.registry import DEFAULT_METHOD, METHODS

    methods = "; ".join(f"{spec.name} ({spec.summary})" for spec in METHODS.values())
    parser = subparsers.add_parser(
        "train", help="fit a model on a motion database and write the model file",
        description="Fit a model (sensor frame -> pose) on every frame of a database and write "
        f"it as a model file. Methods: {methods}. Each method has its own options (below, "
        "with the methods they apply to); an option a method does not have is refused. Times "
        "are in seconds. Prints a summary.",
    )
    parser.add_argument("database", type=Path, metavar="DB.npz", help="database file")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="MODEL.npz",
                        help="model file to write")
    parser.add_argument("--method", choices=list(METHODS), default=DEFAULT_METHOD,
                        help=f"model to fit (default {DEFAULT_METHOD})")
    for flag, uses in _train_flags(METHODS).items():
        parser.add_argument(f"--{flag}", dest=_dest(flag), metavar=_dest(flag).upper(),
                            type=_argument_type(uses[0][1].param),
                            help="; ".join(_option_help(names, option)
                                           for names, option in _grouped(uses)))
    parser.add_argument("--seed", type=random_seed, default=0,
                        help="random seed of methods that use one (default 0)")
    parser.add_argument("--force", action="store_true", help="overwrite MODEL.npz if it exists")
    parser.set_defaults(func=run_train)


def _train_flags(methods):
    """``{flag: [(method name, Option)]}`` of every exposed parameter of the registry."""
    flags = {}
    for spec in methods.values():
        for option in spec.options():
            flags.setdefault(option.flag, []).append((spec.name, option))
    return flags


def _grouped(uses):
    """``[(method names, Option)]``: methods sharing one declaration and default, together."""
    groups = []
    for name, option in uses:
        for names, shared in groups:
            if shared.param is option.param and shared.default == option.default:
                names.append(name)
                break
        else:
            groups.append(([name], option))
    return groups


def _option_help(names, option):
    """``"lle, pca: embedding dimension (default 3)"``; an optional integer says what its
    None means, given as 0: ``"lle, pca: clusters of the embedding (default and 0: auto
    (BIC))"``."""
    param, default = option.param, option.default
    text = f"{', '.join(names)}: {param.help}"
    if default is None:
        text += f" (default and 0: {param.none_label})" if param.none_label else ""
    else:
        value = f"{default:.4g}" if isinstance(default, float) else str(default)
        text += f" (default {value}{' ' + param.unit if param.unit else ''}"
        text += f"; 0: {param.none_label})" if param.none_label else ")"
    return text.replace("%", "%%")


def _argument_type(param):
    """The argparse type of a parameter's values: int, float or str (bounds are checked with
    the method's declaration once the method is known)."""
    return {int: int, float: float}.get(param.kind, str)


def _dest(flag):
    return flag.replace("-", "_")


def _register_synthesize(subparsers):
    parser = subparsers.add_parser(
        "synthesize", help="synthesize a BVH from sensor frames with a model",
        description="Solve sensor frames with a model and write the motion as BVH on the "
        "model's skeleton at the frame rate of the input, with its root motion (from the "
        "origin, floor at y = 0; the matcher methods guided, parts and match; the others stay "
        "in place). The take is solved offline as a whole (guided, parts, match: looking "
        "ahead over the take; the other methods frame by frame), or exactly as Live with "
        "--causal. SENSORS is a sensor CSV (columns reordered to the model's layout) or a "
        "database .npz (all its frames as one take, or one take with --take).",
    )
    parser.add_argument("model", type=Path, metavar="MODEL.npz", help="model file")
    parser.add_argument("sensors", type=Path, metavar="SENSORS",
                        help="sensor CSV (time, readings in g) or database .npz")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT.bvh",
                        help="BVH file to write")
    parser.add_argument("--take", metavar="NAME", help="database input: synthesize this take only")
    parser.add_argument("--causal", action="store_true",
                        help="solve as Live does, frame by frame without looking ahead (default: "
                             "the offline solve of the methods that have one)")
    parser.add_argument("--smoothing", type=non_negative_float, metavar="S",
                        help="half-life in s of the output's causal exponential smoothing "
                             "(knn, mean, wknn: default 0, none; match, parts, guided: the "
                             "model's); with --causal for guided, parts and match")
    parser.add_argument("--history-weight", type=unit_interval, metavar="W",
                        help="lle/pca: weight of the quadratic history prediction (default 0.3)")
    parser.add_argument("--mounts", type=Path, metavar="MOUNTS.json",
                        help="sensor mounts from calibrate, applied to the readings first "
                        "(default for a CSV: the take's own, TAKE.mounts.json beside it, if any)")
    parser.add_argument("--in-place", action="store_true",
                        help="keep the root over the origin (x = z = 0; its height, the turning "
                             "and the planted feet are still solved): game clips")
    parser.add_argument("--force", action="store_true", help="overwrite OUT.bvh if it exists")
    parser.set_defaults(func=run_synthesize)


def training_params(method, args):
    """Model parameters from the ``train`` options; MocapError for an option the method lacks
    or a value outside the parameter's bounds."""
    from ..methods.params import ParamError
    from ..methods.registry import METHODS

    params = {}
    for flag, uses in _train_flags(METHODS).items():
        value = getattr(args, _dest(flag))
        if value is None:
            continue
        option = next((option for name, option in uses if name == method), None)
        if option is None:
            raise MocapError(f"train: --{flag} does not apply to --method {method}")
        params[option.name] = None if option.param.none_label and value == 0 else value
    if "random_state" in METHODS[method].model.params:
        params["random_state"] = args.seed
    flags = {option.name: option.flag for option in METHODS[method].options()}
    try:
        METHODS[method].check_params(params)
    except ParamError as error:
        raise MocapError(f"train: --{flags.get(error.name, 'seed')}: {error}") from None
    return params


def run_train(args):
    """``train``: fit a model on a database file, save it, print a summary."""
    from ..database import load_database
    from ..modelfile import save_model
    from ..training.fit import fit_package

    check_outputs([args.output], [args.database], args.force)
    params = training_params(args.method, args)
    database = load_database(args.database)
    start = time.perf_counter()
    package = fit_package(args.method, database, source=args.database, **params)
    seconds = time.perf_counter() - start
    package.metadata.update({
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "fps": float(database.fps), "training_seconds": round(seconds, 3),
        "seed": int(args.seed)})
    save_model(args.output, package)
    print(training_summary(package, database, args, seconds))


def training_summary(package, database, args, seconds):
    """One paragraph: method, frames, takes, clusters, training time, output file."""
    text = (f"Trained {package.method} on {database.n_frames} frames of {database.n_takes} "
            f"takes ({args.database}, {len(package.joint_names)} joints, "
            f"{database.layout.n_channels} sensor channels) in {seconds:.1f} s")
    learned = package.model.describe()
    if learned:
        text += f": {learned}"
    size = args.output.stat().st_size / 1e6
    return text + f". Wrote {args.output} ({size:.1f} MB)."


def run_synthesize(args):
    """``synthesize``: sensor CSV or database -> synthesized BVH on the model's skeleton."""
    from ..bvh import write_bvh
    from ..mounts import apply_mounts
    from ..root_motion import synthesize_take
    from ..solve import solve_kind

    check_outputs([args.output], [args.model, args.sensors, args.mounts], args.force)
    package, frames, fps, name = _synthesis_input(args)
    if len(frames) == 0:
        raise MocapError(f"{args.sensors}: no sensor frames to synthesize")
    problem = limits.fps_problem(fps)
    if problem:
        raise MocapError(f"{args.sensors}: frame rate {problem}")
    if abs(fps - package.fps) > FPS_TOLERANCE * package.fps:
        print(f"warning: {args.sensors} runs at {fps:g} fps, the model was trained at "
              f"{package.fps:g} fps", file=sys.stderr)
    mounts, mounts_file = _synthesis_mounts(args, package)
    frames = apply_mounts(frames, package.layout, mounts)
    options = _causal_options(package, args)
    track = synthesize_take(package, frames, in_place=args.in_place, causal=args.causal,
                            **options)
    solve = solve_kind(package.model, args.causal or bool(options))
    motion = posed_motion(package, track.poses, fps, name, track.root_positions)
    write_bvh(args.output, motion)
    print(f"wrote {args.output}: {motion.n_frames} frames at {fps:g} fps, "
          f"{len(package.joint_names)} joints synthesized by {package.method} ({solve} solve) "
          f"from {args.sensors}" + (f", mounts from {mounts_file}" if mounts_file else "")
          + f"; {root_summary(package, track)}")


def root_summary(package, track):
    """A few words on a :class:`~mocap_core.root_motion.RootTrack`: how far the root went (m,
    along its path on the ground), or that the method stays in place."""
    from ..root_motion import root_data_of

    if root_data_of(package) is None:
        return f"root in place ({package.method} has no root motion)"
    steps = np.diff(track.root_positions[:, [0, 2]], axis=0)
    path = float(np.sqrt((steps ** 2).sum(axis=1)).sum())
    held = float(track.contacts.any(axis=1).mean()) if len(track.contacts) else 0.0
    where = "in place" if not path else f"travels {path:.2f} m"
    return f"root {where}, a foot planted in {100 * held:.0f} % of the frames"


def _causal_options(package, args):
    """The causal synthesizer's options of ``synthesize`` (``--smoothing``,
    ``--history-weight``); MocapError for one on a method's offline solve without
    ``--causal``."""
    from ..solve import CAUSAL, solve_kind

    options = _synthesis_options(package.model, args)
    if options and solve_kind(package.model, args.causal) != CAUSAL:
        flags = ", ".join("--" + name.replace("_", "-") for name in options)
        raise MocapError(f"synthesize: {flags} sets the causal synthesizer of {package.method}; "
                         f"add --causal (the offline solve smooths with its own zero-phase "
                         f"filter)")
    return options


def _synthesis_mounts(args, package):
    """``(Mounts or None, its file or None)`` applied to the ``synthesize`` input: ``--mounts``,
    else for a sensor CSV the take's own mounts beside it (a database has none)."""
    from ..mounts import take_mounts

    if args.sensors.suffix.lower() == ".npz" and args.mounts is None:
        return None, None
    return take_mounts(args.sensors, package.layout, args.mounts)


def _synthesis_input(args):
    """``(package, frames (n, C) float32 g, fps, take name)`` of the ``synthesize`` input."""
    from ..database import load_database
    from ..modelfile import load_model
    from ..sensorfile import gap_problem, read_sensor_csv

    if args.sensors.suffix.lower() == ".npz":
        database = load_database(args.sensors)
        package = load_model(args.model, layout=database.layout)
        frames, name = _database_frames(database, args)
        return package, frames, database.fps, name
    if args.take is not None:
        raise MocapError(f"synthesize: --take needs a database input, {args.sensors} is a CSV")
    package = load_model(args.model)
    recording = read_sensor_csv(args.sensors, layout=package.layout)
    steps = np.diff(recording.times)
    fps = 1.0 / float(np.median(steps)) if len(steps) else package.fps
    problem = gap_problem(recording.times)
    if problem:
        print(f"warning: {args.sensors}: {problem}; the frames around it are synthesized as if "
              "they followed each other", file=sys.stderr)
    return package, recording.frames, fps, args.sensors.stem


def _database_frames(database, args):
    """The frames of the whole database or of the take ``args.take``, and a motion name."""
    if args.take is None:
        return database.c, args.sensors.stem
    if args.take not in database.take_names:
        raise MocapError(f"{args.sensors}: no take {args.take!r} (takes: "
                         f"{', '.join(database.take_names)})")
    return database.c[database.take_slice(database.take_names.index(args.take))], args.take


def _synthesis_options(model, args):
    """Synthesizer keywords from the options; MocapError for one the model's synthesizer lacks."""
    from ..methods.registry import method_of

    accepted = inspect.signature(model.synthesizer).parameters
    return chosen_options(args, SYNTHESIS_OPTIONS, accepted, "synthesize",
                          f"method {method_of(model)}")


def posed_motion(package, poses, fps, name, root_positions=None):
    """A :class:`~mocap_core.motion.Motion` of the package's skeleton posed by ``poses (n, 4K)``.

    Joints outside the model's ``joint_names`` stay at identity; the root follows
    ``root_positions (n, 3)`` m (a :class:`~mocap_core.root_motion.RootTrack`'s: floor y = 0),
    or, None, sits at ``package.rest_root_position`` (m) in every frame. Lengths are written in
    metres.
    """
    from ..motion import Motion
    from ..quat import identity

    skeleton = package.skeleton
    rest = np.asarray(package.rest_root_position, dtype=np.float64).reshape(1, 3)
    base = Motion(skeleton, rest, identity((1, skeleton.n_joints)), fps, name=name)
    if root_positions is None:
        root_positions = np.repeat(rest, len(poses), axis=0)
    return base.with_pose_vectors(package.joint_names, poses, root_positions=root_positions)
