"""The live loop's per-tick work and take recording, as plain classes (no operator code).

:class:`LiveSession` is what the modal operator calls on every timer event: take the newest
frame from a :class:`~mocap_core.devices.sources.SensorSource`, synthesize the pose, retarget it
and write the rig's bones. While recording, every frame since the previous tick is synthesized
(so the take is keyed at the sensor rate) and handed to a :class:`TakeRecorder`, which writes
the take's sensor CSV as it goes and keys one action at the end.
"""

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..mocap_core import quat
from ..mocap_core.sensorfile import SensorCSVWriter
from . import keying

#: Window over which the achieved frame rate is measured, s.
RATE_WINDOW_S = 1.0


@dataclass
class LiveStats:
    """What the panel shows: ``rate_hz`` frames shown per second (over the last second),
    ``tick_ms`` time from picking up a frame to the pose written (last tick, ms),
    ``frames_shown`` and ``frames_skipped`` (newer frames arrived before the older were shown)
    and ``frames_waiting`` (frames dropped because a sensor had no reading yet)."""

    rate_hz: float = 0.0
    tick_ms: float = 0.0
    frames_shown: int = 0
    frames_skipped: int = 0
    frames_waiting: int = 0


class TakeRecorder:
    """One take: the sensor CSV written as frames arrive, the bone rotations kept for the action.

    CSV times start at 0 s at the first recorded frame. ``csv_path``: the take's sensor CSV
    (must not exist); ``sensor_names``: the layout's S names;
    ``bone_names``: the M bones keyed. The CSV is flushed at least once a second, so a crash loses
    at most a second of the take.
    """

    def __init__(self, csv_path, sensor_names, bone_names):
        self.csv_path = Path(csv_path)
        self.bone_names = list(bone_names)
        self._writer = SensorCSVWriter(self.csv_path, sensor_names)
        self._times = []
        self._rotations = []
        self._t0 = 0.0

    @property
    def n_frames(self):
        """Frames recorded so far."""
        return len(self._times)

    def add(self, frames, rotations):
        """Record ``frames`` (Frame objects, in order) and their bone ``rotations (n, M, 4)``."""
        for frame, rotation in zip(frames, rotations):
            if not self._times:
                self._t0 = frame.time
            self._writer.write(frame.time - self._t0, frame.values)
            self._times.append(frame.time)
            self._rotations.append(np.asarray(rotation, dtype=np.float64))

    def finish(self, obj, action_name, scene_fps, start_frame):
        """Close the CSV and key the take onto ``obj`` as a new action on its own NLA track.

        Key ``i`` lands on scene frame ``start_frame + (t_i - t_0) * scene_fps`` (``scene_fps``
        Hz), one key per sensor frame. Returns the action, or None if no frame was recorded.
        """
        self._writer.close()
        if not self._times:
            return None
        times = np.asarray(self._times, dtype=np.float64)
        frames = start_frame + (times - times[0]) * scene_fps
        rotations = quat.make_continuous(np.stack(self._rotations))
        return keying.bake_rotations(obj, action_name, self.bone_names, frames, rotations)

    def abort(self):
        """Close the CSV without keying anything (the CSV stays on disk)."""
        self._writer.close()


class LiveSession:
    """Drives a rig from a sensor source, one :meth:`tick` per timer event.

    ``source``: a started-or-not SensorSource; ``synthesizer``: the model's online Synthesizer
    (its layout's frames ``(C,)`` g -> ``(4K,)``); ``retargeter``: :class:`~.rig.Retargeter`;
    ``writer``: :class:`~.rig.PoseWriter` of the retargeter's bones; ``clock``: seconds,
    monotonic.
    """

    def __init__(self, source, synthesizer, retargeter, writer, clock=time.monotonic):
        self.source = source
        self.synthesizer = synthesizer
        self.retargeter = retargeter
        self.writer = writer
        self.clock = clock
        self.stats = LiveStats()
        self.recorder = None
        self._last_index = None
        self._shown_at = []

    def start(self):
        """Start the source."""
        self.source.start()

    def stop(self):
        """Stop the source (a running recording is aborted, its CSV kept). The pose stays."""
        if self.recorder is not None:
            self.recorder.abort()
            self.recorder = None
        self.source.stop()

    def start_recording(self, csv_path):
        """Record every frame after the newest one seen into a new take (see TakeRecorder)."""
        if self.recorder is not None:
            raise RuntimeError("already recording")
        self.recorder = TakeRecorder(csv_path, self.source.layout.names,
                                     self.retargeter.bone_names)
        return self.recorder

    def stop_recording(self, obj, action_name, scene_fps, start_frame):
        """End the take and key it (see :meth:`TakeRecorder.finish`); returns the action."""
        recorder, self.recorder = self.recorder, None
        if recorder is None:
            return None
        return recorder.finish(obj, action_name, scene_fps, start_frame)

    def tick(self):
        """Show the newest frame (and record the new ones); True if the pose was written."""
        started = self.clock()
        frames = self._new_frames()
        if not frames:
            return False
        if self.recorder is None:
            poses = self.synthesizer.step(frames[-1].values)[None]
        else:
            poses = self.synthesizer.run(np.stack([f.values for f in frames]))
        rotations = self.retargeter.local_rotations(poses)
        self.writer.write(rotations[-1])
        if self.recorder is not None:
            self.recorder.add(frames, rotations)
        self._count(started)
        return True

    def _new_frames(self):
        """Frames to synthesize this tick, oldest first: only the newest one unless recording."""
        if self.recorder is None or self._last_index is None:
            newest = self.source.latest_frame()
            frames = [] if newest is None or newest.index == self._last_index else [newest]
            if frames and self._last_index is not None:
                self.stats.frames_skipped += max(newest.index - self._last_index - 1, 0)
        else:
            frames = list(self.source.frames_after(self._last_index))
        if frames:
            self._last_index = frames[-1].index
        ready = [f for f in frames if np.all(np.isfinite(f.values))]
        self.stats.frames_waiting += len(frames) - len(ready)
        return ready

    def _count(self, started):
        now = self.clock()
        self.stats.tick_ms = (now - started) * 1000.0
        self.stats.frames_shown += 1
        self._shown_at = [t for t in self._shown_at if now - t < RATE_WINDOW_S] + [now]
        span = now - self._shown_at[0]
        self.stats.rate_hz = (len(self._shown_at) - 1) / span if span > 0 else 0.0
