"""One live session: a sensor source driving a rig, one :meth:`LiveSession.tick` per timer
event of the host (Blender's modal operator).

Each tick takes the newest frame of the :class:`~mocap_core.devices.sources.SensorSource`,
synthesizes the pose (:mod:`~mocap_core.host_synthesis`), retargets it and writes the rig. The
rig is found again on every tick through a handle (the host's data may be replaced, e.g. by an
undo; a deleted rig ends the session). While recording, every frame since the previous tick is
handed to a :class:`~.recorder.TakeRecorder`, whose own thread writes the take's sensor CSV and
synthesizes its poses, so the tick's work stays one frame however long the take. A
:class:`~mocap_core.mounts.Mounting` turns every reading into the model's mounting before
synthesis; the take's CSV keeps the raw readings and its mounts are kept beside it.
"""

import time

import numpy as np

from ..errors import MocapError
from ..mounts import NO_MOUNTING
from .stats import LiveStats

#: The most frames one tick steps through unseen when the root moves (2 s at 60 Hz): after a
#: longer stall the root's travel of the rest is lost rather than the tick made long.
MAX_CATCH_UP = 120


class LiveEnded(MocapError):
    """The session cannot go on (its rig was deleted, its source failed): says why."""


class EndedRun:
    """How a live session ended, for a live panel: ``message`` (why, and what became of its
    take), its final :class:`~.stats.LiveStats`, ``ended`` (a replay ran to its end),
    ``error`` (it was stopped by a problem: a deleted rig, a failed tick, a file load) and
    ``mounting`` (the :class:`~mocap_core.mounts.Mounting` its readings were turned with)."""

    def __init__(self, message, stats, ended=False, error=False, mounting=None):
        self.message = message
        self.stats = stats
        self.ended = ended
        self.error = error
        self.mounting = mounting


class LiveSession:
    """Drives a rig from a sensor source, one :meth:`tick` per timer event.

    ``source``: a not yet started SensorSource; ``synthesis``: a callable making a fresh
    :class:`~mocap_core.root_motion.RootMotionSynthesizer` (the session's own, and one per
    recorded take: :func:`~mocap_core.host_synthesis.synthesis_of`); ``rig``: a handle with ``require()`` (the rig's current object, or :class:`LiveEnded`
    if it is gone), ``resolve()`` (the object or None) and ``name``; ``rig_setup``:
    ``rig_setup(obj) -> (retargeter, writer)``, the :class:`~mocap_core.retarget.Retargeter` and
    a writer with ``write(obj, rotations (M, 4), location (3,) or None)`` for the rig as it is
    (called at start and again after :meth:`rig_changed`, since an undo may change its rest pose
    or bone map); ``clock``: seconds, monotonic; ``mounting``: the
    :class:`~mocap_core.mounts.Mounting` applied to every frame before synthesis (None: none),
    and handed to each take. ``ended`` becomes True when a finite source (a replay) has shown
    its last frame.
    """

    def __init__(self, source, synthesis, rig, rig_setup, clock=time.monotonic, mounting=None):
        self.source = source
        self.mounting = mounting or NO_MOUNTING
        self.rig = rig
        self.clock = clock
        self.stats = LiveStats()
        self.recorder = None
        self.ended = False
        self.timer = None
        self._new_synthesis = synthesis
        self._synthesis = synthesis()
        self._rig_setup = rig_setup
        self.retargeter, self.writer = rig_setup(rig.require())
        self._stale_rig = False
        self._last_index = None
        self._recorded_index = None

    def start(self):
        """Start the source."""
        self.source.start()

    def stop(self):
        """Stop the source (a running recording is aborted, its CSV kept). The pose stays."""
        if self.recorder is not None:
            self.recorder.abort()
            self.recorder = None
        self.source.stop()

    def rig_changed(self):
        """The host replaced its data (undo, redo): set the rig up again on the next tick."""
        self._stale_rig = True

    def start_recording(self, csv_path, action_name, scene_fps, start_frame):
        """Record every frame after the newest one seen into a new TakeRecorder."""
        from .recorder import TakeRecorder

        if self.recorder is not None:
            raise RuntimeError("already recording")
        self.recorder = TakeRecorder(csv_path, self.source.layout.names, self._new_synthesis(),
                                     self.retargeter, action_name, scene_fps, start_frame,
                                     self.mounting)
        self._recorded_index = -1 if self._last_index is None else self._last_index
        return self.recorder

    def stop_recording(self):
        """End the take -> its :class:`~.recorder.RecordedTake` (None if it has no frame) for
        the host to key onto the rig. If the rig is gone the take is only closed and
        LiveEnded says so (its CSV is kept)."""
        recorder, self.recorder = self.recorder, None
        if recorder is None:
            return None
        if self.rig.resolve() is None:
            recorder.abort()
            raise LiveEnded(f"the armature {self.rig.name!r} is gone: no action was keyed "
                            f"(the take's sensor CSV is kept: {recorder.csv_path})")
        return recorder.finish()

    def tick(self):
        """Show the newest frame (and hand the new ones to the recorder, whose thread waits
        meanwhile); True if the pose was written. LiveEnded if the rig was deleted."""
        recorder = self.recorder
        if recorder is None:
            return self._tick()
        recorder.pause()
        try:
            return self._tick()
        finally:
            recorder.resume()

    def _tick(self):
        started = self.clock()
        obj = self.rig.require()
        if self._stale_rig:
            self.retargeter, self.writer = self._rig_setup(obj)
            self._stale_rig = False
        if self.recorder is not None:
            self._record()
        shown = self._last_index
        frame = self._newest_frame()
        if frame is None:
            self.ended = self.source.finished and self._last_index is not None
            return False
        between = self._unseen(shown, frame.index) \
            if self._synthesis.solver is not None and shown is not None else []
        track = self._synthesis.run(self.mounting.apply(
            np.array([f.values for f in between] + [frame.values])), causal=True)
        location = self.retargeter.root_locations(track.root_positions[-1])
        self.writer.write(obj, self.retargeter.local_rotations(track.poses[-1])[-1],
                          None if location is None else location[-1])
        self.stats.count(started, self.clock())
        return True

    def _unseen(self, shown, newest):
        """The frames between the one ``shown`` last and the ``newest``, at most
        :data:`MAX_CATCH_UP` of them, that the synthesis solves unseen before the newest (root
        motion: each frame is travel; one run of the synthesizer, bit for bit its step loop);
        frames with a sensor not reading are passed over."""
        between = [f for f in self.source.frames_after(shown) if f.index < newest]
        self.stats.frames_stepped += len(between[-MAX_CATCH_UP:])
        return [f for f in between[-MAX_CATCH_UP:] if np.all(np.isfinite(f.values))]

    def back_to_origin(self, heading=0.0):
        """The root back at the origin facing ``heading`` (rad from +Z towards +X), the
        synthesis's history forgotten (the Live panel's Back to Origin)."""
        self._synthesis.reset(heading)

    def _record(self):
        """Hand the frames that arrived since the last tick to the recorder."""
        frames = self.source.frames_after(self._recorded_index)
        if frames:
            self._recorded_index = frames[-1].index
            self.recorder.add([f for f in frames if np.all(np.isfinite(f.values))])

    def _newest_frame(self):
        """The newest frame if it was not shown yet and every sensor has a reading, else None."""
        newest = self.source.latest_frame()
        if newest is None or newest.index == self._last_index:
            return None
        if self._last_index is not None:
            self.stats.frames_skipped += max(newest.index - self._last_index - 1, 0)
        self._last_index = newest.index
        if not np.all(np.isfinite(newest.values)):
            self.stats.frames_waiting += 1
            return None
        return newest
