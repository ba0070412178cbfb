"""How long a training will take on this machine, from what it took on another.

A training's time is mostly two kinds of work: reading the takes (BVH parsing and the sensor
simulation: the Python interpreter and numpy's element-wise loops) and fitting the model (the
networks' matrix products: BLAS). :func:`speed_probe` times a small piece of each (about half
a second in all); :func:`expected_seconds` scales the stage times measured on one machine (the
extension's build records them beside its pretrained model) by the ratio of the two machines'
probes. A figure within a factor of about 1.5 is what it is for: telling a user beforehand
whether a training takes two minutes or twenty.
"""

import time
from contextlib import nullcontext

import numpy as np

#: The training's stages whose time is scaled by each probe (``training.job.STAGES``).
READING_STAGE = "reading data"
FITTING_STAGE = "fitting the model"
#: The probe's take (the shortest embedded one) and its repeats (the fastest counts).
PROBE_TAKE = "09_03"
PROBE_REPEATS = 3
#: The probe's network: rows, inputs, hidden units (two layers) and epochs.
PROBE_NETWORK = (2048, 96, 128, 2)


def _fastest(work, repeats):
    """The shortest of ``repeats`` wall times of ``work()``, s."""
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        work()
        best = min(best, time.perf_counter() - started)
    return best


def _read_and_simulate():
    from ..build import read_take
    from ..data import CMU_DIR
    from ..sensing.layout import SensorLayout
    from ..sensing.ideal import simulate_readings

    motion, _ = read_take(CMU_DIR / f"{PROBE_TAKE}.bvh.xz")
    simulate_readings(motion, SensorLayout.default(), seed=0, fps=60.0)


def _fit_network():
    from ..methods.learned import fit_stage

    rows, inputs, hidden, epochs = PROBE_NETWORK
    rng = np.random.default_rng(0)
    x = rng.normal(size=(rows, inputs)).astype(np.float32)
    y = rng.normal(size=(rows, 8)).astype(np.float32)
    fit_stage(x, y, hidden=hidden, alpha=1e-4, epochs=epochs, batch=256, learning_rate=1e-3,
              seed=0)


def training_threads():
    """The BLAS threads a training child runs with (its ``OMP_NUM_THREADS``, set by
    :func:`~mocap_core.child_process.child_environment`: the physical cores), as a context
    this process's BLAS is held to meanwhile (nothing where threadpoolctl is missing)."""
    from ..child_process import physical_cores

    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return nullcontext()
    return threadpool_limits(limits=physical_cores() or None)


def speed_probe(repeats=PROBE_REPEATS):
    """This machine's speed at a training's two kinds of work -> ``{stage: seconds}``: reading
    and simulating the shortest embedded take (:data:`READING_STAGE`) and fitting a small
    network (:data:`FITTING_STAGE`) with the training child's BLAS threads
    (:func:`training_threads`: more threads than cores, on a busy machine, made the fit ten
    times slower), each the fastest of ``repeats`` runs."""
    with training_threads():
        _fit_network()  # the first fit imports scikit-learn: not timed
        return {READING_STAGE: _fastest(_read_and_simulate, repeats),
                FITTING_STAGE: _fastest(_fit_network, repeats)}


def expected_seconds(stage_seconds, probe_there, probe_here):
    """The time a training took elsewhere, scaled to this machine, s.

    ``stage_seconds``: ``{stage: seconds}`` measured there; ``probe_there`` and ``probe_here``:
    :func:`speed_probe` of both machines. A stage without a probe of its own (saving) is taken
    as it was."""
    total = 0.0
    for stage, seconds in stage_seconds.items():
        there, here = probe_there.get(stage), probe_here.get(stage)
        total += seconds * (here / there) if there and here else seconds
    return total
