"""Runtime state, never saved in the .blend: loaded models, the live session, the training job
and its progress, the bake under way, the Wii Remote scan and what it found, the sensors' live
status, the model operations' messages, and what the panels show without reading a file. The
panels draw it; what the user sets stays in :mod:`.properties`. One module-level
:data:`state`; :meth:`RuntimeState.shutdown` ends everything (unregister).
"""

import json
import os
from pathlib import Path

import bpy

from ..mocap_core import load_model

#: The extension's folder (the repository in a checkout): the package of ``addon/``.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]
#: The pretrained default model the extension ships (``scripts/build_extension.py`` trains it;
#: absent in a checkout until built) and what the build recorded of it.
BUNDLED_MODEL = PACKAGE_ROOT / "models" / "default_model.npz"
BUNDLED_INFO = PACKAGE_ROOT / "models" / "default_model.json"
#: The add-on's pictures: the strapping, whole and a sensor at a time
#: (``scripts/draw_strapping.py``).
IMAGES = Path(__file__).resolve().parent / "images"


class RuntimeState:
    """``live``: the running :class:`~mocap_core.live.session.LiveSession` or None;
    ``ended``: the :class:`~mocap_core.live.session.EndedRun` of the last session, or None;
    ``live_ran``: a session showed a frame since the file was opened (the Getting Started
    list); ``training``: the running :class:`~.training.TrainingJob` or None,
    ``training_progress`` its fraction done (0..1), ``training_estimate_s`` the expected
    duration of Train Default Model on this machine (None until measured); ``model_status``:
    what the last model operation did (load, training, its failure); ``bake``: the
    :class:`~.bake.BakeRun` under way or None, ``bake_status`` what the last one did;
    ``scan``: the running :class:`~mocap_core.devices.scan.RemoteScan` or None
    (:attr:`scanning`), ``remotes``: the :class:`~mocap_core.devices.scan.ScannedRemote` list
    of the last Scan (None before the first), ``scan_message``: what it has to tell (setup
    hints, errors); ``sensor_status``: ``{sensor name: SensorStatus}`` of the live source as
    last polled; ``calibration``: the last :class:`~.calibration.CalibrationRun` (under way,
    or finished with its report) or None; ``status_shown_at``: monotonic time the sensor status
    was last refreshed; ``files``: ``{path: exists}`` of the files the panels mention (checked
    when a path is set or a file loaded, never while drawing); ``previews``: the add-on's
    ``bpy.utils.previews`` collection (the strapping picture); ``bundled_model``: the path of
    the pretrained model the extension ships (None: none), ``bundled_info`` what its build
    recorded (:meth:`find_bundled_model`, at register). Loaded model packages are
    cached by path and modification time. None of it is saved in the .blend."""

    def __init__(self):
        self.live = None
        self.ended = None
        self.live_ran = False
        self.training = None
        self.training_progress = 0.0
        self.training_estimate_s = None
        self.model_status = ""
        self.bake = None
        self.bake_status = ""
        self.scan = None
        self.remotes = None
        self.scan_message = ""
        self.sensor_status = {}
        self.calibration = None
        self.status_shown_at = 0.0
        self.files = {}
        self.previews = None
        self.bundled_model = None
        self.bundled_info = None
        self._models = {}
        self._timers = []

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
        for drawing and polls)."""
        cached = self._models.get(os.path.abspath(path)) if path else None
        return None if cached is None else cached[1]

    def start_timer(self, function, first_interval):
        """Register ``function`` as a ``bpy.app.timers`` timer (polling background work), kept
        so that :meth:`shutdown` can remove it if it is still registered."""
        self._timers = [timer for timer in self._timers if bpy.app.timers.is_registered(timer)]
        self._timers.append(function)
        bpy.app.timers.register(function, first_interval=first_interval)

    def stop_timers(self):
        """Remove the timers :meth:`start_timer` registered that still run."""
        for timer in self._timers:
            if bpy.app.timers.is_registered(timer):
                bpy.app.timers.unregister(timer)
        self._timers = []

    def find_bundled_model(self):
        """Look for the extension's pretrained model (once, at register; a checkout has none
        until ``scripts/build_extension.py`` built one)."""
        self.bundled_model = str(BUNDLED_MODEL) if BUNDLED_MODEL.is_file() else None
        try:
            self.bundled_info = json.loads(BUNDLED_INFO.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            self.bundled_info = None

    def file_exists(self, path):
        """Whether ``path`` existed when last checked (:meth:`check_file`); None if never."""
        return self.files.get(os.path.abspath(path)) if path else None

    def check_file(self, path):
        """Look whether ``path`` is a file now and remember it for :meth:`file_exists`."""
        if path:
            self.files[os.path.abspath(path)] = os.path.isfile(path)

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

    def cancel_bake(self, reason="bake cancelled"):
        """Stop a bake under way (nothing is keyed) and say ``reason`` in the Bake panel."""
        if self.bake is not None:
            self.bake.cancel()
            self.bake = None
            self.bake_status = reason

    def clear_messages(self):
        """Forget what the panels say about the file that was open: the last live session,
        calibration report, bake and model messages, the files checked (a file was loaded)."""
        self.ended = None
        self.live_ran = False
        self.model_status = ""
        self.bake_status = ""
        self.sensor_status = {}
        self.files.clear()
        if self.calibration is not None and self.calibration.finished:
            self.calibration = None

    def shutdown(self):
        """Stop a running scan, training, bake and calibration, forget the last run, the
        scan's findings, the sensors' status, the messages and loaded models (the live session
        is ended first by ``operators.live.end_live``) and their timers."""
        self.cancel_training()
        self.cancel_bake()
        if self.scan is not None:
            self.scan.stop()
            self.scan = None
        self.cancel_calibration()
        self.clear_messages()
        self.remotes = None
        self.scan_message = ""
        self.status_shown_at = 0.0
        self.training_estimate_s = None
        self._models.clear()
        self.stop_timers()


state = RuntimeState()
