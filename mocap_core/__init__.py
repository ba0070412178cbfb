"""Low-cost motion capture core: BVH, simulated Wii sensors, the methods, synthesis, evaluation.

Pure Python (numpy, scipy, scikit-learn); never imports ``bpy``. See ``docs/architecture.md``.

The public API (what scripts and the Blender add-on use; everything else is internal):

- motion data: :func:`read_bvh`, :func:`write_bvh`, :class:`Motion`, :class:`Skeleton`,
  :func:`make_continuous` (a quaternion track kept in one hemisphere);
- sensors: :class:`SensorLayout`, :class:`SensorSpec`, :func:`turned_about_limbs`,
  :func:`simulate_readings`, :func:`simulation_named` (the simulations: ``ideal``,
  ``randomized``, ``other``; :data:`TRAINING_SIMULATIONS`, :class:`Ranges` of ``randomized``),
  :func:`read_sensor_csv`, :func:`write_sensor_csv`, :class:`ReplaySource`;
- calibration and mounts: :func:`routine_motion` (on :func:`default_skeleton`), :func:`calibrate`
  (recordings up to :data:`MAX_RECORDING_S`; :class:`CalibrationError`), :func:`apply_mounts`,
  :func:`take_mounts`;
- databases: :class:`Database`, :func:`build_database` (:data:`DEFAULT_COPIES`),
  :func:`load_database`, :func:`read_take`, :func:`default_takes` and :func:`cmu_index` (the
  embedded CMU takes);
- methods and models: :data:`METHODS`, :data:`DEFAULT_METHOD`, :data:`MEAN_METHOD`,
  :func:`create_model`, :func:`method_of`, :func:`fit_package`, :class:`ModelPackage`,
  :func:`save_model`, :func:`load_model`; the neighbour indexes :class:`NeighbourIndex`,
  :class:`ListIndex`;
- root motion: :class:`RootMotionSynthesizer` (live, frame by frame), :func:`synthesize_take`
  and :func:`solve_root_motion` (a whole take), :class:`RootTrack`, :class:`MatchedFrames`,
  :func:`leg_length` (what root positions scale with);
- evaluation: :func:`load_split`, :data:`SPLITS_PATH`, :func:`split_take_paths`,
  :func:`load_test_takes`, :class:`TestTake` (held-out takes are read through a layout moved
  :data:`PERTURB_OFFSET_M`, turned :data:`PERTURB_ANGLE_DEG`), :func:`simulation_seeds`,
  :func:`evaluate_packages`, the metrics (:func:`joint_angle_error`, :func:`body_angle_error`,
  :func:`root_column`, :func:`pose_positions`, :func:`third_difference_norms`), reports
  (:func:`format_comparison`, :func:`markdown_table`, :data:`FIELD_COLUMNS`,
  :func:`markdown_action_table`), :func:`realistic_frames` (benchmark input);
- files and runs: :func:`check_outputs` (an output's guard), :func:`replacing`,
  :func:`write_text`, :func:`read_text`, :func:`parse_json`, :func:`map_in_order` (work over
  takes in processes or a cluster);
- errors: :class:`MocapError` (every error of bad input is one), :func:`guarded` (a script's
  main under the command line's one-line error policy) and :class:`OneLineParser` (a script's
  options, their errors one line as the command line's); :func:`printable` (text from a file
  made safe to print on one line);
- the add-on's shell (none of it needs Blender): retargeting onto a rig (:class:`BoneMap`,
  :class:`RigRest`, :class:`Retargeter`, :func:`armature_bones`, :func:`resample_keys`: keys
  on whole scene frames), the live path (:class:`LiveSession`, :class:`TakeRecorder`,
  :class:`BackgroundSource`, :class:`LiveStats`, :func:`synthesis_of`: a fresh
  :class:`RootMotionSynthesizer` per run; :class:`TakeSynthesis`: a take in a child process),
  the sources and the scan (:class:`WiiSource`,
  :class:`SimulatedSource`, :class:`SensorAssignment`, :class:`RemoteScan`), :class:`Mounting`,
  calibration and training as a host runs them (:class:`CalibrationRun`, :class:`TrainingJob`:
  its progress per take, stage and epoch; :func:`form_params`, :func:`speed_probe` and
  :func:`expected_seconds`: how long a training takes here), and a training job in this process
  (:class:`TrainingSpec`, checked by the job's schema, run by :func:`train`).

Importing the package imports nothing (each name is loaded on first use), and every name above
needs numpy only to import, so ``import mocap_core`` stays light inside Blender.
"""

from importlib import import_module

__version__ = "0.1.0"

#: Public name -> the module (relative to this package) that defines it.
_EXPORTS = {
    "read_bvh": ".bvh", "write_bvh": ".bvh",
    "Motion": ".motion", "Skeleton": ".skeleton", "make_continuous": ".quat",
    "SensorLayout": ".sensing.layout", "SensorSpec": ".sensing.layout",
    "turned_about_limbs": ".sensing.layout",
    "simulate_readings": ".sensing.ideal",
    "simulation_named": ".sensing.catalogue", "TRAINING_SIMULATIONS": ".sensing.catalogue",
    "Ranges": ".sensing.randomized",
    "VARIATIONS": ".sensing.variations", "variation_named": ".sensing.variations",
    "ReadingVariation": ".sensing.variations",
    "read_sensor_csv": ".sensorfile", "write_sensor_csv": ".sensorfile",
    "ReplaySource": ".devices.sources",
    "routine_motion": ".calibration.routine", "calibrate": ".calibration.solver",
    "default_skeleton": ".calibration.routine", "MAX_RECORDING_S": ".calibration.solver",
    "CalibrationError": ".errors",
    "apply_mounts": ".mounts", "take_mounts": ".mounts",
    "Database": ".database", "load_database": ".database",
    "build_database": ".build", "read_take": ".build", "DEFAULT_COPIES": ".copies",
    "default_takes": ".data", "cmu_index": ".data",
    "METHODS": ".methods.registry", "DEFAULT_METHOD": ".methods.registry",
    "MEAN_METHOD": ".methods.registry", "create_model": ".methods.registry",
    "method_of": ".methods.registry",
    "NeighbourIndex": ".methods.neighbours", "ListIndex": ".methods.neighbours",
    "fit_package": ".training.fit",
    "ModelPackage": ".modelfile", "save_model": ".modelfile", "load_model": ".modelfile",
    "RootMotionSynthesizer": ".root_motion", "synthesize_take": ".root_motion",
    "solve_root_motion": ".root_motion", "RootTrack": ".root_motion",
    "MatchedFrames": ".root_motion", "leg_length": ".leg_ik",
    "solve_take": ".solve", "TakeSolution": ".solve",
    "load_split": ".evaluation.takes", "split_take_paths": ".evaluation.takes",
    "load_test_takes": ".evaluation.takes", "TestTake": ".evaluation.takes",
    "SPLITS_PATH": ".evaluation.takes", "PERTURB_OFFSET_M": ".evaluation.takes",
    "PERTURB_ANGLE_DEG": ".evaluation.takes",
    "evaluate_packages": ".evaluation.runner", "simulation_seeds": ".evaluation.runner",
    "joint_angle_error": ".evaluation.metrics", "body_angle_error": ".evaluation.metrics",
    "root_column": ".evaluation.metrics", "pose_positions": ".evaluation.metrics",
    "third_difference_norms": ".evaluation.metrics",
    "format_comparison": ".evaluation.reports", "markdown_table": ".evaluation.reports",
    "FIELD_COLUMNS": ".evaluation.reports", "markdown_action_table": ".evaluation.reports",
    "realistic_frames": ".evaluation.bench",
    "check_outputs": ".commands.arguments",
    "replacing": ".fileio", "write_text": ".fileio", "read_text": ".fileio",
    "parse_json": ".fileio",
    "map_in_order": ".parallel",
    "MocapError": ".errors", "guarded": ".errors", "OneLineParser": ".cli",
    "printable": ".terminal",
    # the add-on's shell: retargeting, the live path, devices, mounts, calibration and
    # training as a host runs them
    "BoneMap": ".retarget", "BoneMapError": ".retarget", "RigRest": ".retarget",
    "Retargeter": ".retarget", "armature_bones": ".retarget", "core_to_blender": ".retarget",
    "resample_keys": ".retarget", "Keys": ".retarget", "LiveSession": ".live.session",
    "LiveEnded": ".live.session", "EndedRun": ".live.session", "LiveStats": ".live.stats",
    "TakeRecorder": ".live.recorder", "RecordedTake": ".live.recorder",
    "BackgroundSource": ".live.background",
    "synthesis_of": ".host_synthesis", "TakeSynthesis": ".host_synthesis",
    "SensorSource": ".devices.sources", "SensorStatus": ".devices.sources",
    "WiiSource": ".devices.sources", "SimulatedSource": ".devices.sources",
    "SensorAssignment": ".devices.assignment", "AssignmentEntry": ".devices.assignment",
    "RemoteScan": ".devices.scan", "ScannedRemote": ".devices.scan",
    "scanned_remotes": ".devices.scan", "live_remotes": ".devices.scan", "Mount": ".mounts",
    "Mounts": ".mounts", "Mounting": ".mounts", "NO_MOUNTING": ".mounts",
    "mounts_path": ".mounts", "guided_steps": ".calibration.routine",
    "step_at": ".calibration.routine", "guided_routine": ".calibration.routine",
    "strapping_words": ".calibration.wording", "CalibrationRun": ".calibration.run",
    "step_text": ".calibration.run", "TrainingJob": ".training.progress",
    "TrainingSpec": ".training.job", "train": ".training.job",
    "stage_shares": ".training.progress", "none_toggle": ".training.options",
    "form_params": ".training.options", "speed_probe": ".training.estimate",
    "expected_seconds": ".training.estimate",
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
