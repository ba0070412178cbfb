"""Training a model in a background thread, so Blender's interface stays responsive.

:class:`TrainingJob` builds (or loads) a database, fits a model of the chosen method and writes
the model file, all with the core (no bpy: a thread must never touch Blender data). The Train
operator starts it and polls :meth:`TrainingJob.poll` from a timer.
"""

import inspect
import threading
from pathlib import Path

from ..mocap_core.commands.evaluation import fit_package
from ..mocap_core.database import build_database, load_database
from ..mocap_core.modelfile import METHODS, save_model


def method_params(method, candidates):
    """The entries of ``candidates`` that ``method``'s model constructor accepts.

    ``candidates``: ``{parameter: value}``; a value of None is left out (the model's default).
    """
    accepted = inspect.signature(METHODS[method].__init__).parameters
    return {k: v for k, v in candidates.items() if k in accepted and v is not None}


class TrainingJob:
    """Train ``method`` with ``params`` on ``input_path`` and save the model to ``output_path``.

    ``input_path``: a database file (``.npz``) or a folder / BVH file(s) (then a database is
    built with the sensor simulation seeded by ``seed``). ``stage`` names the current step;
    ``error`` is the exception text if the job failed; ``package`` the trained ModelPackage.
    """

    STAGES = ("reading data", "fitting the model", "saving", "done")

    def __init__(self, input_path, method, params, output_path, seed=0):
        self.input_path = Path(input_path)
        self.method = method
        self.params = dict(params)
        self.output_path = Path(output_path)
        self.seed = int(seed)
        self.stage = self.STAGES[0]
        self.error = None
        self.package = None
        self._thread = threading.Thread(target=self._run, name="mocap-train", daemon=True)

    def start(self):
        """Start training in the background."""
        self._thread.start()

    def poll(self):
        """``(finished, fraction done 0..1, stage)`` without blocking."""
        finished = not self._thread.is_alive() and (self.error is not None or self.package)
        return bool(finished), self.STAGES.index(self.stage) / (len(self.STAGES) - 1), self.stage

    def join(self, timeout=None):
        """Wait for the job to end (tests and headless use)."""
        self._thread.join(timeout)

    def _run(self):
        try:
            database = self._database()
            self.stage = self.STAGES[1]
            package = fit_package(self.method, database, source=str(self.input_path),
                                  **self.params)
            self.stage = self.STAGES[2]
            save_model(self.output_path, package)
            self.package = package
            self.stage = self.STAGES[3]
        except Exception as error:  # reported in the interface, never raised in the thread
            self.error = f"{type(error).__name__}: {error}"

    def _database(self):
        if self.input_path.is_file() and self.input_path.suffix == ".npz":
            return load_database(self.input_path)
        return build_database([self.input_path], seed=self.seed, progress=False)
