"""A live take, recorded on its own thread: the sensor CSV as it comes, and the rig's rotations
(and root locations) of every frame, synthesized afresh from the take's first frame, so the
take is what Bake would make of its CSV."""

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mounts import NO_MOUNTING, save_take_mounts
from ..sensorfile import SensorCSVWriter
from .session import LiveEnded

#: The recording thread's pause after each frame, s: it hands the GIL to the main thread (a real
#: sleep: ``sleep(0)`` may take it straight back), so a backlog never holds the tick back.
RECORD_PAUSE_S = 0.0005


@dataclass
class RecordedTake:
    """A finished take: ``times (F,)`` s of its frames (sensor clock), the rig's ``rotations
    (F, B, 4)`` of ``bone_names`` and ``locations (F, 3)`` of ``root_bone`` (None: the
    model's root joint drives no bone), the ``action_name``, ``scene_fps`` and ``start_frame``
    frozen at Record, and the ``csv_path`` of its sensor CSV."""

    times: np.ndarray
    rotations: np.ndarray
    locations: np.ndarray
    bone_names: list
    root_bone: str
    action_name: str
    scene_fps: float
    start_frame: int
    csv_path: Path


class TakeRecorder:
    """One take, recorded on its own thread.

    ``csv_path``: the take's sensor CSV (must not exist; opened at once, so a bad path fails
    here); ``sensor_names``: the layout's S names; ``synthesis``: a fresh
    :class:`~mocap_core.root_motion.RootMotionSynthesizer`; ``retargeter``: the rig's
    :class:`~mocap_core.retarget.Retargeter`; ``action_name``, ``scene_fps`` (Hz) and
    ``start_frame`` are frozen here, so renaming the take while recording changes nothing. CSV
    times start at 0 s at the first recorded frame; the CSV is flushed at least once a second,
    so a crash loses at most a second of the take. ``mounting``: a
    :class:`~mocap_core.mounts.Mounting` (None: none); the CSV keeps the raw readings, the
    mounts are written beside it (``take.mounts.json``, before the first frame) and applied
    before synthesis, so Bake of the CSV gives the same take.
    """

    def __init__(self, csv_path, sensor_names, synthesis, retargeter, action_name, scene_fps,
                 start_frame, mounting=None):
        self.csv_path = Path(csv_path)
        self.action_name = action_name
        self.scene_fps = float(scene_fps)
        self.start_frame = start_frame
        self.bone_names = list(retargeter.bone_names)
        self.error = None
        self._synthesis = synthesis
        self._retargeter = retargeter
        self._writer = SensorCSVWriter(self.csv_path, sensor_names)
        self.mounting = mounting or NO_MOUNTING
        try:
            self.mounts_path = save_take_mounts(self.csv_path, self.mounting.mounts)
        except BaseException:
            self._writer.close()
            raise
        self._queue = queue.Queue()
        self._idle = threading.Event()  # set while the main thread is not in a tick
        self._idle.set()
        self._times, self._rotations, self._locations = [], [], []
        self._queued = 0
        self._first_time = self._last_time = None
        self._thread = threading.Thread(target=self._run, name="mocap-record", daemon=True)
        self._thread.start()

    @property
    def n_frames(self):
        """Frames recorded so far (handed to the recording thread)."""
        return self._queued

    @property
    def duration_s(self):
        """Time from the first to the last recorded frame, s."""
        return 0.0 if self._first_time is None else self._last_time - self._first_time

    def add(self, frames):
        """Record ``frames`` (Frame objects, in order); returns at once."""
        if not frames:
            return
        if self._first_time is None:
            self._first_time = frames[0].time
        self._last_time = frames[-1].time
        self._queued += len(frames)
        self._queue.put(list(frames))

    def pause(self):
        """The main thread starts a tick: the recording thread waits after its current frame."""
        self._idle.clear()

    def resume(self):
        """The tick is over: the recording thread goes on."""
        self._idle.set()

    def _run(self):
        """The recording thread: per frame its CSV row, pose and rotations, outside the ticks."""
        while (frames := self._queue.get()) is not None:
            for frame in frames:
                self._idle.wait()
                if self.error is None:
                    self._record(frame)
                time.sleep(RECORD_PAUSE_S)

    def _record(self, frame):
        try:
            self._writer.write(frame.time - self._first_time, frame.values)
            solved = self._synthesis.step(self.mounting.apply(frame.values))
            self._rotations.append(self._retargeter.local_rotations(solved.pose)[0])
            if self._retargeter.root_bone is not None:
                self._locations.append(self._retargeter.root_locations(solved.root_position)[0])
            self._times.append(frame.time)
        except Exception as error:  # reported by finish(); never raised in the thread
            self.error = f"{type(error).__name__}: {error}"

    def _end(self):
        """Let the thread finish the frames it holds, then close the CSV."""
        self._idle.set()
        self._queue.put(None)
        self._thread.join()
        self._writer.close()

    def finish(self):
        """Close the take -> its :class:`RecordedTake`, or None if no frame was recorded;
        LiveEnded if the recording thread failed (the CSV keeps what was written)."""
        self._end()
        if self.error is not None:
            raise LiveEnded(f"recording failed: {self.error} (the CSV is kept: {self.csv_path})")
        if not self._times:
            return None
        root_bone = self._retargeter.root_bone
        locations = None if root_bone is None else np.array(self._locations)
        return RecordedTake(np.asarray(self._times, dtype=np.float64), np.array(self._rotations),
                            locations, self.bone_names, root_bone, self.action_name,
                            self.scene_fps, self.start_frame, self.csv_path)

    def abort(self):
        """Close the CSV without keeping the rotations (the CSV stays on disk)."""
        self._end()
