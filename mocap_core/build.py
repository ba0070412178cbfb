"""Building a motion database from BVH takes (:func:`build_database`), and reading takes.

Per take, in the order of the sorted inputs:

1. ``read_bvh``; the synthetic T-pose frame 0 is dropped when present (see :func:`has_tpose_frame`:
   the root rotation of frame 0 is zero and frame 0 jumps away from the rest of the take; every
   CMU file has one). :func:`read_take` is this step alone (evaluation and sources use it too).
   For the database, a joint's half-turn twist flips about its bone (the CMU conversion's, on
   feet) are then turned back (:func:`~.twist_flips.repair_twist_flips`; the frames turned per
   joint in ``metadata["takes"][i]["twist_flips_repaired"]``); the evaluation's ground truth is
   read as it is.
2. The sensor frames: if a sensor CSV with the same stem lies beside the BVH (``take.csv`` next to
   ``take.bvh``), that real synchronized recording is used: it is aligned to the mocap by the fist
   strike (``sync.align_by_strike``, the fist being the joint ``strike_joint``, default
   ``RightHand``) and resampled to the frame times. Otherwise the readings are simulated by the
   database's simulation (``sensing.catalogue``: by default ``ideal``, the project's own
   ``sensing.ideal.simulate_readings``; ``randomized``: every take through its own drawn
   body, strapping and devices) with ``seed + take_index``: each take has its own
   deterministic seed, the database seed plus the take's index (0-based). The simulation's
   settings are kept in ``metadata["simulation"]["simulator"]``, what it drew for a take in
   ``metadata["takes"][i]["variation"]``.
3. The pose ``motion.resample(fps).pose_vectors(joint_names)``.
4. Outliers in ``c`` are replaced by ``cleaning.clean_outliers``; the count is kept in
   ``metadata["takes"][i]["outliers_replaced"]``.
5. With ``copies``, the take's poses and root positions are read ``copies`` more times through
   other straps (moved a little, then along the bones) and other bandwidths
   (:func:`~.copies.simulate_copy`, seeds :func:`~.copies.copy_seed`), kept in
   ``Database.copies`` (how in ``metadata["simulation"]["copies"]``).
6. The subject's leg length (thigh plus shin of the take's own skeleton, m:
   :func:`~.leg_ik.leg_length`) is kept in ``metadata["takes"][i]["leg_length_m"]``: root
   motion is learned in leg lengths (:mod:`.root_features`), so subjects of any size mix.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import limits
from .bvh import read_bvh
from .cleaning import clean_outliers
from .copies import (COPY_ANGLE_DEG, COPY_BANDWIDTHS, COPY_OFFSET_M, COPY_SEED,
                     COPY_STRAP_RANGE, copy_seed, simulate_copy)
from .data import action_of, take_stem
from .database import Database
from .errors import DatabaseError, MocapError
from .parallel import map_in_order
from .progress import progress_for
from .quat import angle_between
from .sensorfile import gap_problem, read_sensor_csv
from .sensing.layout import SensorLayout
from .sensing.catalogue import (DEFAULT_TRAINING_SIMULATION, TRAINING_SIMULATIONS,
                                 simulation_named)
from .skeleton import default_joint_set
from .sync import align_by_strike
from .twist_flips import repair_twist_flips
from .leg_ik import leg_length

BVH_PATTERNS = ("*.bvh", "*.bvh.gz", "*.bvh.xz")
#: T-pose rule of :func:`has_tpose_frame`: minimum jump (degrees, mean over joints) and ratio
#: to the median frame-to-frame change of the rest of the take.
TPOSE_MIN_JUMP_DEG = 2.0
TPOSE_JUMP_RATIO = 5.0


def find_takes(inputs):
    """BVH files of ``inputs`` (files, or folders searched recursively for ``*.bvh``,
    ``*.bvh.gz``, ``*.bvh.xz``), in the given order, each folder's files sorted -> list[Path]."""
    files = []
    for item in inputs:
        item = Path(item)
        if item.is_dir():
            found = sorted({p for pattern in BVH_PATTERNS for p in item.rglob(pattern)
                            if p.is_file()})
            if not found:
                raise DatabaseError(f"{item}: no BVH files (*.bvh, *.bvh.gz, *.bvh.xz) found")
            files.extend(found)
        elif item.is_file():
            files.append(item)
        else:
            raise DatabaseError(f"{item}: no such file or folder")
    if not files:
        raise DatabaseError("no input takes given")
    return files


def has_tpose_frame(motion):
    """True when frame 0 of ``motion`` is a synthetic T-pose inserted before the capture.

    The rule: the root's rotation in frame 0 is the identity (its rotation channels are all zero),
    and frame 0 is a discontinuity: the mean joint rotation change from frame 0 to frame 1 exceeds
    both :data:`TPOSE_MIN_JUMP_DEG` and :data:`TPOSE_JUMP_RATIO` times the median of the mean
    change between consecutive later frames. Every CMU file has such a frame: root rotation zero,
    a few joints at whole-degree angles (-21, 21, -16, 11, -8, 8), every other channel zero; its
    jump is 17-37 degrees against a median change of 0.3-1.1 degrees per frame at 120 fps.
    """
    if motion.n_frames < 2:
        return False
    rotations = np.asarray(motion.rotations, dtype=np.float64)
    if not np.allclose(np.abs(rotations[0, 0, 0]), 1.0, atol=1e-9):
        return False
    changes = np.degrees(angle_between(rotations[1:], rotations[:-1])).mean(axis=1)
    later = float(np.median(changes[1:])) if len(changes) > 1 else 0.0
    return bool(changes[0] > max(TPOSE_MIN_JUMP_DEG, TPOSE_JUMP_RATIO * later))


def read_take(path):
    """``read_bvh(path)`` with the synthetic T-pose frame dropped -> (Motion, dropped: bool)."""
    motion = read_bvh(path)
    if has_tpose_frame(motion):
        return motion.drop_frames(1), True
    return motion, False


def sensor_csv_beside(path):
    """The sensor recording ``<stem>.csv`` beside the BVH ``path``, or None if there is none."""
    path = Path(path)
    candidate = path.with_name(take_stem(path.name) + ".csv")
    return candidate if candidate.is_file() else None


def same_hierarchy(a, b):
    """True when skeletons ``a`` and ``b`` have the same joint names and parents."""
    return list(a.names) == list(b.names) and np.array_equal(
        np.asarray(a.parents), np.asarray(b.parents)
    )


def build_database(inputs, fps=60.0, seed=0, layout=None, joint_names=None, progress=True,
                   strike_joint="RightHand", simulation=DEFAULT_TRAINING_SIMULATION, copies=0,
                   jobs=1, scheduler=None):
    """Build a :class:`Database` from BVH takes (see the module docstring for the steps).

    ``inputs``: BVH files (``.bvh``, ``.bvh.gz``, ``.bvh.xz``) or folders (searched recursively);
    ``fps``: frame rate of the database (Hz); ``seed``: take ``i`` is simulated with
    ``seed + i``; ``layout``: :class:`~.sensing.layout.SensorLayout` (None: the default 8 sensors);
    ``joint_names``: joints of ``q`` (None: ``default_joint_set`` of the first take's skeleton);
    ``progress``: True draws a progress bar on stderr, False nothing, a callable
    ``progress(done, total, item)`` is called at the start (0 done) and after each take (``item``
    the take's file name) instead; ``strike_joint``: the fist joint used to align
    real sensor recordings; ``simulation``: a name of
    ``sensing.catalogue.TRAINING_SIMULATIONS`` or a simulation object (default
    :data:`~.sensing.catalogue.DEFAULT_TRAINING_SIMULATION`) for takes without a recording;
    ``copies``: simulated copies of every take's readings to keep (0 to
    :data:`~.limits.MAX_COPIES`; ``guided`` trains on them, :data:`~.copies.DEFAULT_COPIES` is
    what it was tuned with); ``jobs``: local processes building takes at once (``None``: every
    core), or ``scheduler``: the address of a Dask scheduler whose workers build them
    (:mod:`.parallel`); the database is the same whichever way. Errors in an input file
    propagate naming the file; takes with a different hierarchy than the first raise
    :class:`DatabaseError` naming the file.
    """
    if isinstance(simulation, str):
        if simulation not in TRAINING_SIMULATIONS:
            raise DatabaseError(f"simulation {simulation!r} does not train (training "
                                f"simulations: {', '.join(TRAINING_SIMULATIONS)})")
        simulation = simulation_named(simulation)
    files = find_takes(inputs)
    layout = SensorLayout.default() if layout is None else layout
    if not fps > 0:
        raise DatabaseError(f"fps must be positive, got {fps}")
    if not 0 <= copies <= limits.MAX_COPIES:
        raise DatabaseError(f"copies must be 0 to {limits.MAX_COPIES}, got {copies}")
    skeleton = read_take(files[0])[0].skeleton
    joint_names = _checked_joints(
        files[0], skeleton, default_joint_set(skeleton) if joint_names is None else joint_names)
    recipe = TakeRecipe(layout, joint_names, fps, seed, strike_joint, skeleton, files[0],
                        simulation, copies, len(files))
    parts, takes_meta = [], []
    with progress_for(progress, len(files), "build-db") as bar:
        built = map_in_order(_take_part, enumerate(files), jobs=jobs, scheduler=scheduler,
                             shared=recipe, costs=[path.stat().st_size for path in files])
        for path, (part, take_meta) in zip(files, built):
            parts.append(part)
            takes_meta.append(take_meta)
            bar.update(1, item=path.name)
    return _assemble(parts, takes_meta, files, recipe)


@dataclass
class TakeRecipe:
    """What every take of one database is built with (sent with every take to a local process,
    once to each Dask worker): the layout, joint names, frame rate (Hz), database seed, strike
    joint, the first take's skeleton and file (every take must share its hierarchy), the
    simulation of the takes without a recording, the simulated copies to make of each take and
    the number of takes."""

    layout: SensorLayout
    joint_names: list
    fps: float
    seed: int
    strike_joint: str
    skeleton: object
    first_file: Path
    simulation: object
    copies: int
    n_takes: int


def _take_part(recipe, indexed_path):
    """Arrays and metadata of take ``index`` at ``path`` (``indexed_path``), built by
    ``recipe`` (a :class:`TakeRecipe`)."""
    index, path = indexed_path
    motion, dropped = read_take(path)
    if not same_hierarchy(recipe.skeleton, motion.skeleton):
        raise DatabaseError(f"{path}: joint hierarchy differs from the first take "
                            f"({recipe.first_file}); all takes of a database must share it")
    motion, flips = repair_twist_flips(motion)
    part, take_meta = _build_take(path, motion, recipe.layout, recipe.joint_names, recipe.fps,
                                  recipe.seed + index, recipe.strike_joint, recipe.simulation)
    take_meta["tpose_dropped"] = dropped
    take_meta["twist_flips_repaired"] = flips
    return part + (_take_copies(path, recipe, index, part),), take_meta


def _checked_joints(path, skeleton, joint_names):
    joint_names = list(joint_names)
    missing = [name for name in joint_names if name not in skeleton.names]
    if missing:
        raise DatabaseError(f"{path}: joints {', '.join(missing)} not in the skeleton")
    if not joint_names:
        raise DatabaseError(f"{path}: no joints chosen for the poses")
    return joint_names


def _build_take(path, motion, layout, joint_names, fps, take_seed, strike_joint, simulation):
    """Arrays (c, q, root_position) and metadata of one take."""
    resampled = motion.resample(fps)
    recording = sensor_csv_beside(path)
    if recording is None:
        c, variation = simulate_take(path, motion, layout, take_seed, fps, simulation)
        meta = {"sensors": "simulated", "seed": take_seed}
        if variation:
            meta["variation"] = variation
    else:
        c, offset = _recorded_frames(path, recording, resampled, layout, strike_joint)
        meta = {"sensors": "recording", "recording": str(recording), "strike_offset": offset,
                "strike_joint": strike_joint}
    try:
        cleaned = clean_outliers(c, layout.range_g())
    except ValueError as error:
        raise DatabaseError(f"{recording or path}: sensor frames cannot be cleaned: {error}") \
            from error
    meta.update(name=take_stem(path.name), source=str(path), frames=resampled.n_frames,
                outliers_replaced=int(cleaned.count),
                leg_length_m=round(leg_length(motion.skeleton), 6))
    arrays = (
        np.asarray(cleaned.frames, dtype=np.float32),
        resampled.pose_vectors(joint_names),
        resampled.root_positions.astype(np.float32),
    )
    return arrays, meta


def _take_copies(path, recipe, index, part):
    """``(copies, n, 3S) float32`` g: the simulated copies of take ``index`` of ``recipe``
    (read from ``path``), from its poses and root positions ``part[1:3]``, on the database's
    skeleton and layout."""
    _, q, root = part
    copies = np.empty((recipe.copies, len(q), recipe.layout.n_channels), dtype=np.float32)
    try:
        for k in range(recipe.copies):
            copies[k] = simulate_copy(recipe.skeleton, recipe.joint_names, q, root, recipe.layout,
                                      recipe.fps, copy_seed(recipe.seed, k, index, recipe.n_takes),
                                      copy=k)
    except MocapError as error:
        raise DatabaseError(f"{path}: {error}") from error
    return copies


def simulate_take(path, motion, layout, seed, fps=60.0, simulation=None):
    """The readings of the take ``motion`` read from ``path`` by ``simulation`` (None: the
    ideal ``simulate_readings``) -> ``(frames (n, 3S) float32 g at fps, details dict)``, frame
    k pairing with frame k of ``motion.resample(fps)``. A take that does not fit the layout (a
    sensor's bone missing) raises :class:`DatabaseError` naming ``path``."""
    simulation = simulation_named("ideal") if simulation is None else simulation
    try:
        return simulation.readings(motion, layout, seed, fps)
    except MocapError as error:
        raise DatabaseError(f"{path}: {error}") from error


def _check_recording_times(csv_path, times):
    """DatabaseError naming ``csv_path`` for a recording whose rate (its median step's) is no
    frame rate (``limits.fps_problem``) or that has a gap over ``limits.MAX_GAP_S``: its
    readings would be interpolated across the missing frames."""
    if len(times) < 2:
        return
    problem = limits.fps_problem(1.0 / float(np.median(np.diff(times))))
    if problem:
        raise DatabaseError(f"{csv_path}: the recording's frame rate {problem}")
    problem = gap_problem(times)
    if problem:
        raise DatabaseError(f"{csv_path}: {problem}")


def _recorded_frames(path, csv_path, resampled, layout, strike_joint):
    """Sensor frames of the recording ``csv_path`` aligned to the mocap ``resampled`` by the fist
    strike and resampled (linearly) to its frame times -> ((n, 3S) float32 g, offset frames).

    Mocap frames beyond either end of the recording repeat the recording's edge frame.
    """
    if strike_joint not in resampled.skeleton.names:
        raise DatabaseError(f"{path}: strike joint {strike_joint!r} not in the skeleton")
    record = read_sensor_csv(csv_path, layout=layout)
    if record.n_frames == 0:
        raise DatabaseError(f"{csv_path}: no frames: the recording beside {path} holds no "
                            "readings (remove it to simulate the take)")
    fps = resampled.fps
    start, stop = float(record.times[0]), float(record.times[-1])
    problem = limits.frames_problem(np.floor((stop - start) * fps + 1e-9) + 1)
    if problem:
        raise DatabaseError(f"{csv_path}: {stop - start:g} s of recording at {fps:g} Hz: "
                            f"{problem}")
    _check_recording_times(csv_path, record.times)
    grid = start + np.arange(int(np.floor((stop - start) * fps + 1e-9)) + 1) / fps
    on_grid = _interpolate(record.times, record.frames, grid)
    positions, _ = resampled.forward_kinematics()
    hand = positions[:, resampled.skeleton.index(strike_joint)]
    try:
        offset = int(align_by_strike(on_grid, hand, fps))
    except ValueError as error:
        raise DatabaseError(f"{csv_path}: cannot align to {path} by the strike: {error}") \
            from error
    frame_times = start + (np.arange(resampled.n_frames) + offset) / fps
    return _interpolate(record.times, record.frames, frame_times), offset


def _interpolate(times, frames, at):
    """Linear interpolation of ``frames (m, C)`` given at ``times (m,)`` s to ``at (n,)`` s;
    beyond the ends the edge frames repeat -> (n, C) float32."""
    frames = np.asarray(frames, dtype=np.float64)
    return np.stack([np.interp(at, times, frames[:, k]) for k in range(frames.shape[1])],
                    axis=1).astype(np.float32)


def _assemble(parts, takes_meta, files, recipe):
    """Concatenate the takes (``parts``: c, q, root positions, copies) into one
    :class:`Database`."""
    c, q, root = (np.concatenate([part[k] for part in parts]) for k in range(3))
    copies = np.concatenate([part[3] for part in parts], axis=1)
    take = np.concatenate([np.full(len(part[0]), i, dtype=np.int32)
                           for i, part in enumerate(parts)])
    names = [meta["name"] for meta in takes_meta]
    simulation = {"fps": float(recipe.fps), "seed": int(recipe.seed),
                  "take_seed": "seed + take index (0-based, sorted input order)",
                  "simulator": recipe.simulation.describe(),
                  "tpose_rule": "frame 0 dropped when its root rotation is zero and it jumps "
                                "away from the rest of the take"}
    if recipe.copies:
        simulation["copies"] = {"count": recipe.copies, "offset_m": COPY_OFFSET_M,
                                "angle_deg": COPY_ANGLE_DEG,
                                "strap_range": list(COPY_STRAP_RANGE),
                                "bandwidths": [dict(b) for b in COPY_BANDWIDTHS],
                                "seed": f"{COPY_SEED} + seed + copy * takes + take index"}
    metadata = {"sources": [str(path) for path in files], "takes": takes_meta,
                "simulation": simulation}
    return Database(c=c, q=q, root_position=root, take=take, take_names=names,
                    take_actions=[action_of(name) for name in names], fps=float(recipe.fps),
                    joint_names=list(recipe.joint_names), skeleton=recipe.skeleton,
                    layout=recipe.layout, seed=int(recipe.seed), metadata=metadata,
                    copies=copies)
