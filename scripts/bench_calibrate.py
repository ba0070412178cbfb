"""Speed of ``calibrate`` on the routine performed once and again and again.

Usage::

    python scripts/bench_calibrate.py [--repeats 1 2 5 20 34] [--seed 3]

The routine (17.4 s at 60 Hz) is simulated on the embedded CMU skeleton and the default layout
and repeated end to end; ``calibrate`` (the core function, no file reading) is timed on each
length, and on one past :data:`~mocap_core.calibration.MAX_RECORDING_S` (refused at
once). Figures are printed, not asserted: the promise is time linear in the recording's length.
"""

import argparse
import time

import numpy as np


def main():
    from mocap_core import (MAX_RECORDING_S, CalibrationError, SensorLayout, calibrate,
                            default_skeleton, routine_motion, simulate_readings)

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, nargs="+", default=[1, 2, 5, 20, 34])
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    fps = 60.0
    skeleton = default_skeleton()
    layout = SensorLayout.default(skeleton)
    once = simulate_readings(routine_motion(skeleton, fps=fps), layout, seed=args.seed, fps=fps)
    longest = int(MAX_RECORDING_S * fps / len(once)) + 1
    print(f"{'repeats':>8} {'frames':>8} {'length s':>9} {'calibrate s':>12}  result")
    for repeats in [*args.repeats, longest]:
        frames = np.tile(once, (repeats, 1))
        start = time.perf_counter()
        try:
            result = calibrate(frames, fps, layout, skeleton)
            outcome = (f"poses at {', '.join(f'{a:.1f}' for _, a, _ in result.phases)} s, "
                       f"largest residual {max(f.residual_deg for f in result.fits):.2f} deg")
        except CalibrationError as error:
            outcome = f"refused: {error}"
        seconds = time.perf_counter() - start
        print(f"{repeats:8d} {len(frames):8d} {len(frames) / fps:9.0f} {seconds:12.2f}  {outcome}")


if __name__ == "__main__":
    main()
