"""Argument helpers shared by the command modules: argparse value types, the guard of output
files, the ``--layout`` option's layout and the mapping of optional flags onto the keywords a
callee accepts."""

import argparse
import os
from pathlib import Path

from .. import limits
from ..errors import MocapError
from ..fileio import not_a_regular_file


def _integer(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def positive_int(text):
    """argparse type: an integer >= 1."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer: {text!r}")
    return value


#: Most local processes ``--jobs`` starts.
MAX_JOBS = 256


def jobs_count(text):
    """argparse type: a number of local processes, 1 to :data:`MAX_JOBS`."""
    value = positive_int(text)
    if value > MAX_JOBS:
        raise argparse.ArgumentTypeError(f"at most {MAX_JOBS} processes: {text!r}")
    return value


def copies_count(text):
    """argparse type: a number of simulated copies, 0 to ``limits.MAX_COPIES``."""
    value = _integer(text)
    if not 0 <= value <= limits.MAX_COPIES:
        raise argparse.ArgumentTypeError(f"must be 0 to {limits.MAX_COPIES}: {text!r}")
    return value


def add_parallel_options(parser):
    """``--jobs N`` and ``--scheduler ADDRESS``: how the takes are spread (see
    :mod:`mocap_core.parallel`)."""
    parser.add_argument("--jobs", type=jobs_count, default=None, metavar="N",
                        help="local processes working on takes at once (default: every core; "
                             "the output is the same for any N)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="spread the takes over the workers of this running Dask "
                             "scheduler instead (tcp://host:8786; pip install "
                             "'lowcost-mocap[cluster]'); the workers read the takes by the "
                             "same paths")


def random_seed(text):
    """argparse type: a random seed, an integer 0 to 2**32 - 1 (what numpy and scikit-learn
    accept)."""
    value = _integer(text)
    if not 0 <= value <= limits.MAX_SEED:
        raise argparse.ArgumentTypeError(f"a seed must be 0 to {limits.MAX_SEED}: {text!r}")
    return value


def _number(text):
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def positive_float(text):
    """argparse type: a number > 0 of at most ``limits.MAX_DURATION_S`` (every such option is a
    time in seconds: a duration, an interval, a half-life)."""
    value = _number(text)
    if not 0 < value <= limits.MAX_DURATION_S:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, at most "
                                         f"{limits.MAX_DURATION_S:g}: {text!r}")
    return value


def non_negative_float(text):
    """argparse type: a number >= 0 of at most ``limits.MAX_DURATION_S`` (seconds, as
    :func:`positive_float`)."""
    value = _number(text)
    if not 0.0 <= value <= limits.MAX_DURATION_S:
        raise argparse.ArgumentTypeError(f"must be a non-negative number of seconds, at most "
                                         f"{limits.MAX_DURATION_S:g}: {text!r}")
    return value


def frame_rate(text):
    """argparse type: a frame rate in Hz within ``limits.MIN_FPS`` to ``limits.MAX_FPS``."""
    value = _number(text)
    problem = limits.fps_problem(value)
    if problem:
        raise argparse.ArgumentTypeError(f"frame rate {text!r}: {problem}")
    return value


def unit_interval(text):
    """argparse type: a number in [0, 1)."""
    value = non_negative_float(text)
    if not value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1): {text!r}")
    return value


def joint_list(text):
    """argparse type: comma-separated joint names -> list of str (at least one)."""
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise argparse.ArgumentTypeError("give at least one joint name")
    return names


def refuse_overwrite(path, force, overwrite="--force"):
    """MocapError if ``path`` exists and ``force`` is not set (never lose the user's data);
    ``overwrite``: what the message tells to give to overwrite it."""
    if os.path.lexists(path) and not force:
        raise MocapError(f"{path}: already exists (use {overwrite} to overwrite it)")


def check_outputs(outputs, inputs=(), force=False, overwrite="--force"):
    """Refuse, before any work is done, output files that would lose data or fail at the end.

    ``outputs``/``inputs``: paths (None entries are options not given; input folders are
    allowed). MocapError naming the file for an output that is one of the inputs (even with
    ``force``), two outputs naming one file, an output that is a folder, a device or a pipe (it
    would be replaced by a file) or whose folder does not exist or is not writable, and an
    existing output without ``force`` (``overwrite``: the option the message names).
    """
    outputs = [Path(path) for path in outputs if path is not None]
    inputs = [Path(path) for path in inputs if path is not None]
    for index, path in enumerate(outputs):
        for source in inputs:
            if _same_file(path, source):
                raise MocapError(f"{path}: is an input of this command ({source}); "
                                 "write the output to another file")
        for other in outputs[:index]:
            if _same_file(path, other):
                raise MocapError(f"{path}: named for two outputs ({other} too)")
        problem = not_a_regular_file(path)
        if problem:
            raise MocapError(f"{path}: {problem}")
        folder = path.parent
        if not folder.is_dir():
            raise MocapError(f"{path}: folder {folder} does not exist")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise MocapError(f"{path}: cannot write: folder {folder} is not writable")
        refuse_overwrite(path, force, overwrite)


def _same_file(a, b):
    """True when the paths ``a`` and ``b`` name one file (links and ``..`` resolved)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def load_layout(path):
    """The sensor layout of the ``--layout`` file ``path``; the default layout when not given."""
    from ..sensing.layout import SensorLayout

    return SensorLayout.load(path) if path else SensorLayout.default()


def chosen_options(args, options, accepted, command, target):
    """``{keyword: value}`` of the options given in ``args`` (those not None).

    ``options``: ``{args attribute: keyword}``; ``accepted``: the keywords the callee has. A
    given option whose keyword is not accepted raises MocapError
    ``"<command>: <flag> does not apply to <target>"``.
    """
    chosen = {}
    for option, keyword in options.items():
        value = getattr(args, option)
        if value is None:
            continue
        if keyword not in accepted:
            flag = "--" + option.replace("_", "-")
            raise MocapError(f"{command}: {flag} does not apply to {target}")
        chosen[keyword] = value
    return chosen
