"""Runtime state, never saved in the .blend: loaded models, the live session, the training job
and its progress, the Wii Remote scan and what it found, the sensors' live status, the model
operations' messages. The panels draw it; what the user sets stays in :mod:`.properties`. One
module-level :data:`state`; :meth:`RuntimeState.shutdown` ends everything (unregister).
"""

import os
from dataclasses import dataclass

from ..mocap_core import load_model


class EndedRun:
    """How the last live session ended, for the Live panel: ``message`` (why, and what became
    of its take), its final :class:`~.live.LiveStats`, ``ended`` (a replay ran to its end),
    ``error`` (it was stopped by a problem: a deleted rig, a failed tick, a file load) and
    ``mounting`` (the :class:`~.live.Mounting` its readings were turned with)."""

    def __init__(self, message, stats, ended=False, error=False, mounting=None):
        self.message = message
        self.stats = stats
        self.ended = ended
        self.error = error
        self.mounting = mounting


@dataclass
class ScannedRemote:
    """One Wii Remote the last Scan found: ``serial`` ("" if it gave none), its HID ``path``,
    the ``player`` number (LED) it was given (0 if it was not opened), its ``extension`` (none,
    nunchuk, unknown, failed or initialising), ``battery`` (fraction of full, None when
    unknown), ``battery_low`` and ``connected``."""

    serial: str
    path: str
    player: int = 0
    extension: str = ""
    battery: float = None
    battery_low: bool = False
    connected: bool = False


class RuntimeState:
    """``live``: the running :class:`~.live.LiveSession` or None; ``ended``: the
    :class:`EndedRun` of the last session, or None; ``training``: the running
    :class:`~.training.TrainingJob` or None, ``training_progress`` its fraction done (0..1);
    ``model_status``: what the last model operation did (load, training, its failure);
    ``scan``: the running Wii Remote scan (:class:`~.operators.devices.RemoteScan`) or None
    (:attr:`scanning`), ``remotes``: the :class:`ScannedRemote` list of the last Scan (None
    before the first), ``scan_message``: what it has to tell (setup hints, errors);
    ``sensor_status``: ``{sensor name: SensorStatus}`` of the live source as last polled;
    ``calibration``: the last :class:`~.calibration.CalibrationRun` (under way, or finished
    with its report) or None; ``status_shown_at``: monotonic time the sensor status was last
    refreshed; loaded model packages are cached by path and modification time. None of it is
    saved in the .blend."""

    def __init__(self):
        self.live = None
        self.ended = None
        self.training = None
        self.training_progress = 0.0
        self.model_status = ""
        self.scan = None
        self.remotes = None
        self.scan_message = ""
        self.sensor_status = {}
        self.calibration = None
        self.status_shown_at = 0.0
        self._models = {}

    @property
    def scanning(self):
        """True while a Scan waits for the remotes."""
        return self.scan is not None

    def scanned_players(self):
        """``{serial: player}`` of the remotes the last Scan opened."""
        return {remote.serial: remote.player for remote in self.remotes or ()
                if remote.serial and remote.player}

    def model(self, path):
        """The :class:`~mocap_core.modelfile.ModelPackage` of ``path`` (re-read if it changed).

        Raises :class:`~mocap_core.errors.ModelFileError` naming the file if it cannot be read.
        """
        path = os.path.abspath(path)
        stamp = os.path.getmtime(path) if os.path.exists(path) else None
        cached = self._models.get(path)
        if cached is None or cached[0] != stamp:
            self._models[path] = (stamp, load_model(path))
        return self._models[path][1]

    def loaded_model(self, path):
        """The package of ``path`` if it is loaded already, else None (never reads a file:
        for drawing)."""
        cached = self._models.get(os.path.abspath(path)) if path else None
        return None if cached is None else cached[1]

    def cancel_calibration(self):
        """Stop a calibration under way and forget the last one's report."""
        if self.calibration is not None:
            self.calibration.cancel()
            self.calibration = None

    def cancel_training(self, reason="training cancelled"):
        """Stop a training under way (its child process ends; the model file stays as it was)
        and say ``reason`` in the Model panel."""
        if self.training is not None:
            self.training.cancel()
            self.training = None
            self.training_progress = 0.0
            self.model_status = reason

    def shutdown(self):
        """Stop a running scan, training and calibration, forget the last run, the scan's
        findings, the sensors' status, the messages and loaded models (the live session is
        ended first by ``operators.live.end_live``)."""
        self.cancel_training()
        if self.scan is not None:
            self.scan.stop()
            self.scan = None
        self.cancel_calibration()
        self.ended = None
        self.remotes = None
        self.scan_message = ""
        self.sensor_status = {}
        self.model_status = ""
        self.status_shown_at = 0.0
        self._models.clear()


state = RuntimeState()
