"""The contract every method follows: one fit preamble on training data that knows its context,
learned arrays saved and restored from a declared schema (numpy only).

scikit-learn's conventions, without importing scikit-learn: the constructor stores its
parameters and nothing else; :meth:`Estimator.get_params` introspects the constructor's
parameters (as ``BaseEstimator`` does); :meth:`Estimator.fit` learns and sets attributes ending in
``_``; using a model before ``fit`` raises :class:`NotFittedError`.

A method is a dataclass subclass of :class:`Estimator` (``@dataclass(eq=False, repr=False)``)
that declares

- its constructor parameters as fields, each made by :func:`~.params.param` (:mod:`.params`);
- ``arrays``: one :class:`~.arrays.Array` (dtype, symbolic shape, value checks) per learned
  array saved in the model file (attribute ``<name>_``; :mod:`.arrays`);

and implements ``_fit(data)``, ``_predict(c, takes)`` and ``synthesizer(...)``, and, when it keeps
derived state, ``_restore()`` (called after fitting and after loading).

Models know their data: ``fit(data)`` takes a :class:`~mocap_core.database.Database` or a
:class:`~.data.TrainingData` (readings, poses, take ids, joint names, sensor names and bones,
frame rate), and the fitted model keeps that context (``joint_names_``, ``sensor_names_``,
``sensor_bones_``, ``fps_``, ``n_channels_``, ``n_outputs_``). Time parameters are in seconds
(or Hz); :func:`~.numeric.frames_of` and :func:`~.numeric.per_frame_factor` turn them into frame
counts and per-frame factors at the data's rate.
"""

import numpy as np

from .arrays import ArrayError
from .data import ModelContext, TrainingData
from .params import Parameterized, ParamError


class NotFittedError(ValueError, AttributeError):
    """A model used (predict, synthesize, save) before ``fit``."""


class Estimator(Parameterized):
    """Base of every method (see the module docstring)."""

    #: ``{name: Array}``, the learned arrays of the model file (attributes ``<name>_``).
    arrays = {}
    #: Parameters that model files of earlier releases carry, gone since, that changed nothing a
    #: fitted model does (training-only): dropped when a model file is read.
    retired_params = ()
    #: ``{name: value}``: parameters added since model files of earlier releases were written,
    #: with the value that meant what those files do (used when a file lacks the parameter).
    added_params = {}

    # -------------------------------------------------------------------------- fitting
    def fit(self, data):
        """Learn from ``data``: a :class:`~mocap_core.database.Database` or
        :class:`TrainingData` (readings ``c (n, 3S) g``, poses ``q (n, 4K)``, take ids, joint
        names, sensor names and bones, fps). Returns ``self``."""
        self.check_params()
        data = TrainingData.of(data)
        self._set_context(data.context)
        self._fit(data)
        self._restore()
        return self

    def _fit(self, data):
        raise NotImplementedError

    def _set_context(self, context):
        self.joint_names_ = list(context.joint_names)
        self.sensor_names_ = list(context.sensor_names)
        self.sensor_bones_ = list(context.sensor_bones)
        self.fps_ = float(context.fps)
        self.n_channels_ = 3 * len(self.sensor_names_)
        self.n_outputs_ = 4 * len(self.joint_names_)

    @property
    def context(self):
        """The fitted model's :class:`ModelContext`."""
        self.check_fitted()
        return ModelContext(self.joint_names_, self.sensor_names_, self.sensor_bones_,
                            self.fps_)

    def check_fitted(self):
        """Raise :class:`NotFittedError` unless ``fit`` (or loading) has run."""
        if not hasattr(self, "fps_"):
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet: call "
                                 f"fit(database) first")

    def _restore(self):
        """Derived state and cross-array checks after fitting or loading (default: none)."""

    # -------------------------------------------------------------------------- prediction
    def predict(self, c, takes=None):
        """Poses ``(n, 4K) float64`` (unit quaternions) of sensor frames ``c (n, C)`` g; ``takes
        (n,)`` take ids for the temporal methods (``None``: one take). Pure."""
        return self._predict(self.check_frames(c), takes)

    def _predict(self, c, takes):
        raise NotImplementedError

    def check_frames(self, c):
        """``c`` as float64 sensor frames ``(n, C)`` of this fitted model, or ValueError."""
        self.check_fitted()
        c = np.asarray(c, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != self.n_channels_:
            raise ValueError(f"expected sensor frames (n, {self.n_channels_}), got {c.shape}")
        return c

    def describe(self):
        """What the fitted model learned, one short phrase for summaries ("" if nothing)."""
        return ""

    def offline_solver(self):
        """The solver of whole recorded takes that looks ahead (an object with ``solve(frames,
        progress=None) -> (poses, matched)``, :mod:`~.offline`), or None: this method has only
        its causal synthesizer (the default)."""
        return None

    # -------------------------------------------------------------------------- model file
    def to_arrays(self):
        """The learned arrays by name (plain numeric arrays, see ``arrays``)."""
        self.check_fitted()
        return {name: getattr(self, name + "_") for name in self.arrays}

    @classmethod
    def from_arrays(cls, arrays, params, context):
        """A fitted model from :meth:`to_arrays` output, :meth:`get_params` output and its
        :class:`ModelContext`. Parameters are checked first, then every array against its
        declaration: :class:`ParamError`, :class:`ArrayError` (ValueError) or TypeError (an
        unknown parameter) name the field. :attr:`retired_params` are dropped; an
        :attr:`added_params` parameter the file lacks takes the value it meant there."""
        params = {**cls.added_params, **{name: value for name, value in params.items()
                                         if name not in cls.retired_params}}
        missing = [name for name in cls.param_names() if name not in params]
        if missing:
            raise ParamError(missing[0], "missing")
        model = cls(**params)
        model.check_params()
        model._set_context(context)
        model._load_arrays(arrays)
        searched = getattr(cls, "searched", None)
        if searched and len(getattr(model, searched + "_")) == 0:
            raise ArrayError(searched, "has no rows: the model holds no training frames")
        model._restore()
        return model

    def _load_arrays(self, arrays):
        """Set the declared arrays from ``arrays`` (checked, in declaration order)."""
        dims = {"C": self.n_channels_, "P": self.n_outputs_}
        for name, spec in self.arrays.items():
            if name not in arrays:
                raise ArrayError(name, "missing")
            setattr(self, name + "_", spec.load(name, arrays[name], dims))
