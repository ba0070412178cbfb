"""What the bpy-free tests of the add-on's logic share: a small real model and a take's sensor
CSV (no Blender needed)."""

from types import SimpleNamespace

import numpy as np

from mocap_core import (SensorLayout, build_database, cmu_index, fit_package, read_take,
                        save_model, simulate_readings, write_sensor_csv)


def shortest_takes(n):
    """Paths of the ``n`` shortest embedded CMU takes (few frames: fast databases)."""
    return [info.path for info in sorted(cmu_index(), key=lambda info: info.frames)[:n]]


def small_model_files(folder, method="knn"):
    """A ``method`` model of the 2 shortest embedded takes and a sensor CSV of the 3rd, in
    ``folder`` -> ``SimpleNamespace(model, csv, bvh)`` paths."""
    takes = shortest_takes(3)
    save_model(folder / "model.npz", fit_package(method, build_database(takes[:2],
                                                                        progress=False)))
    motion, _ = read_take(takes[2])
    layout = SensorLayout.default()
    frames = simulate_readings(motion, layout, seed=1, fps=60.0)
    write_sensor_csv(folder / "take.csv", np.arange(len(frames)) / 60.0, frames, layout.names)
    return SimpleNamespace(model=folder / "model.npz", csv=folder / "take.csv", bvh=takes[2])


class Clock:
    """A settable clock, s."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now
