"""Low-cost motion capture core: BVH, simulated Wii sensors, the methods, synthesis, evaluation.

Pure Python (numpy, scipy, scikit-learn); never imports ``bpy``. See ``docs/architecture.md``.

The public API (what scripts and the Blender add-on use; everything else is internal):

- motion data: :func:`read_bvh`, :func:`write_bvh`, :class:`Motion`, :class:`Skeleton`;
- sensors: :class:`SensorLayout`, :func:`simulate_readings`, :func:`simulation_named` (the
  simulations: ``ideal``, ``randomized``, ``other``), :func:`read_sensor_csv`,
  :func:`write_sensor_csv`;
- databases: :class:`Database`, :func:`build_database`, :func:`load_database`,
  :func:`read_take`, :func:`default_takes` (the embedded CMU takes);
- methods and models: :data:`METHODS`, :data:`DEFAULT_METHOD`, :func:`create_model`,
  :func:`fit_package`, :class:`ModelPackage`, :func:`save_model`, :func:`load_model`;
- evaluation: :func:`load_split`, :func:`split_take_paths`, :func:`load_test_takes`,
  :func:`simulation_seeds`, :func:`evaluate_packages`, :func:`format_comparison`,
  :func:`markdown_table`;
- errors: :class:`MocapError` (every error of bad input is one).

Importing the package imports nothing (each name is loaded on first use), and every name above
needs numpy only to import, so ``import mocap_core`` stays light inside Blender.
"""

from importlib import import_module

__version__ = "0.1.0"

#: Public name -> the module (relative to this package) that defines it.
_EXPORTS = {
    "read_bvh": ".bvh", "write_bvh": ".bvh",
    "Motion": ".motion", "Skeleton": ".skeleton",
    "SensorLayout": ".sensing.layout", "simulate_readings": ".sensing.ideal",
    "simulation_named": ".sensing.catalogue",
    "read_sensor_csv": ".sensorfile", "write_sensor_csv": ".sensorfile",
    "Database": ".database", "load_database": ".database",
    "build_database": ".build", "read_take": ".build",
    "default_takes": ".data",
    "METHODS": ".methods.registry", "DEFAULT_METHOD": ".methods.registry",
    "create_model": ".methods.registry",
    "fit_package": ".training.fit",
    "ModelPackage": ".modelfile", "save_model": ".modelfile", "load_model": ".modelfile",
    "load_split": ".evaluation.takes", "split_take_paths": ".evaluation.takes",
    "load_test_takes": ".evaluation.takes",
    "evaluate_packages": ".evaluation.runner", "simulation_seeds": ".evaluation.runner",
    "format_comparison": ".evaluation.reports", "markdown_table": ".evaluation.reports",
    "MocapError": ".errors", "guarded": ".errors",
}  # fmt: skip

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    """Load a public name on first use (PEP 562)."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(_EXPORTS[name], __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + __all__)
