"""A guided mounting calibration as a plain class (no operator code, no Blender data).

:class:`CalibrationRun` is what the Calibrate operator polls from a timer: it starts a sensor
source, waits until every sensor reads, then walks the user through the routine's steps
(``mocap_core.calibration.routine.guided_steps``: a countdown that names each pose, its instruction,
the seconds left) while it collects the frames, and at the end solves every sensor's mounting
with the core's ``calibrate``. A recorded routine (a sensor file) is solved at once, without
the countdown. Everything here is runtime state; the operator copies the mounts it found into
the sensor rows.
"""

import math
import time

import numpy as np

from ..mocap_core.calibration.routine import guided_steps, step_at
from ..mocap_core.calibration.solver import calibrate
from ..mocap_core.errors import MocapError

#: Errors that end a run with a message (a source that cannot be made or read, a recording
#: without usable still phases) rather than a traceback.
RUN_ERRORS = (MocapError, OSError, ValueError)

#: How long a run waits for every sensor to read before it gives up, s.
WAIT_S = 20.0


class CalibrationRun:
    """One calibration of ``package``'s sensors from ``source`` (a not yet started
    :class:`~mocap_core.devices.sources.SensorSource` whose frames are in the model layout's
    channel order).

    ``guided``: True for a live or simulated source (frames collected in real time, by
    ``clock``, along the guided steps), False for a recording (every frame available at once:
    solved at the first :meth:`poll`). ``serials``: optional callable returning ``{sensor:
    remote serial}`` while the source runs (the remotes that were measured); ``label`` names the
    source in errors; ``key``: what the result is for (the operator's device key).

    ``state`` is ``"waiting"`` (the source is being prepared, or a sensor has no reading yet),
    ``"running"`` (a step of :attr:`steps` under way), ``"done"`` (:attr:`result` is the core's
    :class:`~mocap_core.calibration.solver.CalibrationResult`), ``"failed"`` (:attr:`error` says why)
    or ``"cancelled"``.
    """

    def __init__(self, source, package, guided=True, serials=None, label="the sensors", key="",
                 clock=time.monotonic, wait_s=WAIT_S):
        self.source = source
        self.package = package
        self.guided = guided
        self.label = label
        self.key = key
        self.clock = clock
        self.wait_s = wait_s
        self.steps = guided_steps() if guided else []
        self.state = "waiting"
        self.result = None
        self.error = None
        self.serials = {}
        self._serials = serials
        self._started_at = None
        self._running_at = None
        self._last_index = None
        self._frames = []

    @property
    def finished(self):
        """True once the run is done, failed or cancelled."""
        return self.state in ("done", "failed", "cancelled")

    @property
    def duration_s(self):
        """Length of the guided steps, s (0 for a recording)."""
        return self.steps[-1].stop_s if self.steps else 0.0

    @property
    def elapsed_s(self):
        """Seconds since the steps began (0 while waiting)."""
        return 0.0 if self._running_at is None else self.clock() - self._running_at

    @property
    def progress(self):
        """Fraction of the steps done, 0..1."""
        return min(1.0, self.elapsed_s / self.duration_s) if self.steps else 0.0

    @property
    def step(self):
        """The :class:`~mocap_core.calibration.routine.Step` under way, or None while waiting."""
        return step_at(self.steps, self.elapsed_s) if self.state == "running" else None

    @property
    def preparing(self):
        """True while the source is still being made (a simulation on its thread)."""
        return not getattr(self.source, "ready", True)

    def silent_sensors(self):
        """The sensors without a fresh reading in the newest frame (all of them before one)."""
        frame = self.source.latest_frame()
        names = list(self.source.layout.names)
        return names if frame is None else [n for n, stale in zip(names, frame.stale) if stale]

    def start(self):
        """Start the source; returns self."""
        self._started_at = self.clock()
        self.source.start()
        return self

    def poll(self):
        """Advance the run: collect the new frames, begin the steps once every sensor reads,
        solve when they are over (or the recording ends). Returns :attr:`state`."""
        if self.finished:
            return self.state
        try:
            if self.state == "waiting":
                self._wait()
            if self.state == "running":
                self._collect()
                if not self.guided or self.elapsed_s >= self.duration_s or self.source.finished:
                    self._solve()
        except RUN_ERRORS as error:
            self._end("failed", str(error))
        return self.state

    def cancel(self):
        """Stop the source; nothing is solved."""
        if not self.finished:
            self._end("cancelled", "cancelled")

    def _wait(self):
        silent = self.silent_sensors()
        if not silent:
            self._last_index = self.source.latest_frame().index - 1 if self.guided else -1
            self._running_at = self.clock()
            self.state = "running"
        elif self.clock() - self._started_at > self.wait_s:
            raise MocapError(f"{self.label}: no readings from {', '.join(silent)} after "
                             f"{self.wait_s:.0f} s: connect them and calibrate again")

    def _collect(self):
        frames = self.source.frames_after(self._last_index)
        if frames:
            self._last_index = frames[-1].index
            self._frames.extend(frame.values for frame in frames)
        if self._serials is not None:
            self.serials = self._serials()

    def _solve(self):
        channels = self.package.layout.n_channels
        frames = np.array(self._frames, dtype=np.float64).reshape(-1, channels)
        self.source.stop()
        self.result = calibrate(frames, self.source.fps, self.package.layout,
                                self.package.skeleton, source=self.label, serials=self.serials)
        self.state = "done"

    def _end(self, state, error):
        self.source.stop()
        self.state, self.error = state, error


def step_text(run):
    """What the Source panel says during ``run``: ``(title, details)``, the title naming the
    step and its pose, the details the seconds left and what to do (each a line to wrap)."""
    if run.state == "waiting":
        if run.preparing:
            return "Preparing the simulated routine...", []
        return "Waiting for readings", [", ".join(run.silent_sensors())]
    step = run.step
    left = max(0, math.ceil(step.stop_s - run.elapsed_s - 1e-6))
    poses = len([s for s in run.steps if s.kind == "hold"])
    number = f"{step.number}/{poses}"
    if step.kind == "ready":
        return f"Get ready: {step.pose.name}", [f"starts in {left} s", step.pose.instruction]
    if step.kind == "hold":
        following = next((s.pose for s in run.steps if s.kind == "hold"
                          and s.number == step.number + 1), None)
        return (f"{number} Hold still: {step.pose.name}",
                [f"{left} s left"] + ([f"then: {following.name}"] if following else []))
    if step.kind == "move":
        return f"{number} Now: {step.pose.name}", [step.pose.instruction]
    return "Hold still, finishing...", []
