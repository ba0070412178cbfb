"""Synthesis benchmark of a model file: per-frame latency, offline throughput, load time, memory.

Figures are measured and printed, never asserted (speed targets are checked by reading them):
on the 2-core machine with the default model of all the embedded takes the per-frame latency
should have a median of at most :data:`TARGET_MEDIAN_MS` and a 99th percentile of at most
:data:`TARGET_P99_MS`, and the offline solve of a whole take (:func:`~mocap_core.solve.
solve_take`) should reach :data:`TARGET_OFFLINE_FPS` (issue 20; the causal ``run``'s target
was :data:`TARGET_RUN_FPS`).

The input is realistic: sensor frames simulated from the embedded test takes of the fixed split
(``data/splits.json``), through the model's own layout, with a seed no training take used.
"""

import resource
import time
import tracemalloc

import numpy as np

TARGET_MEDIAN_MS = 0.5
TARGET_P99_MS = 2.0
#: Throughput targets of the causal ``run`` and of the offline solve, frames/s.
TARGET_RUN_FPS = 5000.0
TARGET_OFFLINE_FPS = 5000.0
BENCH_SEED = 4242
WARMUP_FRAMES = 50
LOAD_REPEATS = 5


def realistic_frames(package, n_frames, seed=BENCH_SEED):
    """``(n_frames, C) float32 g`` sensor frames for ``package``: the embedded test takes
    simulated with ``seed`` through the model's layout at its rate, concatenated (and repeated
    if needed)."""
    from ..build import read_take
    from ..sensing.ideal import simulate_readings
    from .takes import split_take_paths

    parts, total = [], 0
    for path in split_take_paths(("test",)):
        motion, _ = read_take(path)
        parts.append(simulate_readings(motion, package.layout, seed=seed, fps=package.fps))
        total += len(parts[-1])
        if total >= n_frames:
            break
    frames = np.concatenate(parts)
    repeats = int(np.ceil(n_frames / len(frames)))
    return np.tile(frames, (repeats, 1))[:n_frames]


def _load_seconds(path):
    """Median wall time (s) of :func:`~mocap_core.modelfile.load_model` over
    :data:`LOAD_REPEATS` loads."""
    from ..modelfile import load_model

    times = []
    for _ in range(LOAD_REPEATS):
        start = time.perf_counter()
        load_model(path)
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def step_latencies_ms(synthesizer, frames):
    """Wall time of each ``synthesizer.step`` over ``frames (n, C)``, after a warm-up of
    :data:`WARMUP_FRAMES` frames and a ``reset()`` -> ``(n,)`` ms."""
    for frame in frames[:WARMUP_FRAMES]:
        synthesizer.step(frame)
    synthesizer.reset()
    latencies = np.empty(len(frames))
    clock = time.perf_counter
    for i, frame in enumerate(frames):
        start = clock()
        synthesizer.step(frame)
        latencies[i] = clock() - start
    return latencies * 1000.0


def _peak_traced_mib(path, frames):
    """Peak Python-allocated memory (MiB, tracemalloc) of loading ``path`` and running it."""
    from ..modelfile import load_model

    tracemalloc.start()
    try:
        package = load_model(path)
        package.model.synthesizer().run(frames)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak / 2 ** 20


def benchmark_model(path, n_frames=3000):
    """Measure the model file ``path`` -> dict of figures.

    Keys: ``model`` (path), ``method``, ``training_frames`` (from the file's metadata, ``None``
    if unrecorded), ``frames`` (synthesized), ``load_ms`` (median of 5 loads),
    ``step_median_ms``, ``step_p99_ms``, ``step_max_ms`` (per-frame ``step``), ``run_fps``
    (the causal ``run``'s throughput, frames/s), ``offline_fps`` (the offline solve's,
    :func:`~mocap_core.solve.solve_take` of the frames as one take, after one warm-up solve of
    :data:`WARMUP_FRAMES`; the causal ``run``'s for a method without one), ``offline_solve``
    (``"offline"`` or ``"causal"``: which it was), ``peak_traced_mib`` (tracemalloc peak of load
    + run), ``max_rss_mib`` (the process's peak resident set so far), and the targets
    ``target_median_ms``, ``target_p99_ms``, ``target_run_fps``, ``target_offline_fps``.
    """
    from ..modelfile import load_model

    load_ms = _load_seconds(path) * 1000.0
    package = load_model(path)
    frames = realistic_frames(package, n_frames)
    latencies = step_latencies_ms(package.model.synthesizer(), frames)
    synthesizer = package.model.synthesizer()
    start = time.perf_counter()
    synthesizer.run(frames)
    run_seconds = time.perf_counter() - start
    offline_seconds, solve = offline_seconds_of(package, frames)
    training_frames = package.metadata.get("frames")
    return {
        "model": str(path),
        "method": package.method,
        "training_frames": training_frames if isinstance(training_frames, int) else None,
        "frames": int(len(frames)),
        "load_ms": load_ms,
        "step_median_ms": float(np.median(latencies)),
        "step_p99_ms": float(np.percentile(latencies, 99)),
        "step_max_ms": float(latencies.max()),
        "run_fps": float(len(frames) / run_seconds),
        "offline_fps": float(len(frames) / offline_seconds),
        "offline_solve": solve,
        "peak_traced_mib": _peak_traced_mib(path, frames),
        "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "target_median_ms": TARGET_MEDIAN_MS,
        "target_p99_ms": TARGET_P99_MS,
        "target_run_fps": TARGET_RUN_FPS,
        "target_offline_fps": TARGET_OFFLINE_FPS,
    }


def offline_seconds_of(package, frames):
    """``(wall time (s) of solve_take(package, frames), its solve)``, after one warm-up solve
    of the first :data:`WARMUP_FRAMES` frames."""
    from ..solve import solve_take

    solve_take(package, frames[:WARMUP_FRAMES])
    start = time.perf_counter()
    solution = solve_take(package, frames)
    return time.perf_counter() - start, solution.solve


def _verdict(value, target):
    return "meets" if value <= target else "MISSES"


def format_benchmark(figures):
    """The figures of :func:`benchmark_model` as readable lines, targets beside latencies."""
    trained = figures["training_frames"]
    return "\n".join([
        f"model {figures['model']}: method {figures['method']}, "
        f"{trained if trained is not None else 'unknown'} training frames; "
        f"{figures['frames']} sensor frames synthesized",
        f"per-frame step  median {figures['step_median_ms']:.3f} ms  (target <= "
        f"{figures['target_median_ms']:g} ms for the default model on 2 cores: "
        f"{_verdict(figures['step_median_ms'], figures['target_median_ms'])})",
        f"per-frame step  p99    {figures['step_p99_ms']:.3f} ms  (target <= "
        f"{figures['target_p99_ms']:g} ms: "
        f"{_verdict(figures['step_p99_ms'], figures['target_p99_ms'])}); "
        f"max {figures['step_max_ms']:.3f} ms",
        f"causal run      {figures['run_fps']:.0f} frames/s  (the live loop over a take)",
        f"offline solve   {figures['offline_fps']:.0f} frames/s  ({figures['offline_solve']}; "
        f"target >= {figures['target_offline_fps']:,.0f}: "
        f"{_verdict(figures['target_offline_fps'], figures['offline_fps'])})",
        f"model load      {figures['load_ms']:.1f} ms",
        f"peak memory     {figures['peak_traced_mib']:.1f} MiB traced (load + run), "
        f"{figures['max_rss_mib']:.0f} MiB max RSS of the process",
    ])
