"""Model files: a fitted model with everything needed to drive a skeleton from sensor frames.

File format (``.npz`` written by :func:`save_model`, read with ``allow_pickle=False``):

- ``format``: 0-d string ``"mocap-model"``; ``version``: 0-d integer (``VERSION``; files of
  an older version are refused with a request to retrain);
- ``meta``: 0-d string of JSON with ``method``, ``params`` (the model's ``get_params()``),
  ``joint_names`` (the K joints of the pose vectors), ``skeleton_names``, ``layout`` (the sensor
  layout's JSON), ``fps`` and ``training`` (training metadata: frames, takes, seed, date, fps,
  database file, ...); joint names, layout and fps are the model's context;
- ``model/<name>``: the model's ``to_arrays()``, checked on loading against the method's array
  schema (:class:`~mocap_core.methods.arrays.Array`) after its parameters were checked against
  their declarations (:class:`~mocap_core.methods.params.Param`), so a crafted file is refused
  before anything is allocated from it;
- ``skeleton/parents`` (J,) int, ``skeleton/offsets`` (J, 3) float64 m,
  ``skeleton/end_site_joints`` (E,) int, ``skeleton/end_site_offsets`` (E, 3) float64 m;
- ``rest_root_position`` (3,) float64 m: where synthesized motion of a method without root
  motion puts the root;
- ``foot_heights`` (4,) float64, absent when unknown (training data without legs): the
  standing height above the floor of the left foot, left toe, right foot and right toe joints,
  in leg lengths (:func:`~mocap_core.root_features.root_features`).

Loading needs numpy only. Every problem raises :class:`~mocap_core.errors.ModelFileError` naming
the file and the field.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import jsonfields, limits
from .errors import MocapError, ModelFileError
from .methods.arrays import ArrayError, prefixed
from .methods.data import ModelContext
from .methods.params import ParamError
from .methods.registry import METHODS, method_of
from .npzfile import header_arrays, read_array, read_header, read_npz, read_skeleton, \
    skeleton_arrays, write_npz
from .sensing.layout import SensorLayout
from .skeleton import Skeleton

FORMAT = "mocap-model"
#: 2: models know their context, time parameters in seconds, arrays checked by schema; 3: the
#: matchers' inverted-list index, poses in float16, take lengths stored once per model; 4: the
#: matchers' root motion per database row (``root_motion``, ``foot_heights``) and guided's
#: look-ahead network (the offline solve).
VERSION = 4

#: What a model file is called in error messages.
NOUN = "model file"

_MODEL_PREFIX = "model/"
_SKELETON_PREFIX = "skeleton/"


@dataclass
class ModelPackage:
    """A fitted model and the context it was trained in.

    ``model``: a fitted model of a method of :data:`~mocap_core.methods.registry.METHODS`;
    ``skeleton``: the full :class:`~mocap_core.skeleton.Skeleton` of the training takes;
    ``joint_names``: the K joints of the model's pose vectors ``(4K,)``; ``layout``: the
    :class:`~mocap_core.sensing.layout.SensorLayout` of its sensor frames; ``fps``: frame rate
    (Hz) of the training data (joint names, layout names and fps are the model's context);
    ``rest_root_position (3,) m``: root position for synthesized motion that stays in place;
    ``metadata``: JSON-able training metadata; ``foot_heights (4,)`` leg lengths or None: the
    floor's geometry (see the module docstring).
    """

    model: object
    skeleton: Skeleton
    joint_names: list
    layout: SensorLayout
    fps: float
    rest_root_position: np.ndarray
    metadata: dict = field(default_factory=dict)
    foot_heights: np.ndarray = None

    @property
    def method(self):
        """The model's method name (a key of :data:`~mocap_core.methods.registry.METHODS`)."""
        return method_of(self.model)


def save_model(path, package):
    """Write ``package`` to ``path`` (``.npz``, see the module docstring).

    Written through ``fileio.replacing``, so an existing file is never left half-written.
    """
    path = Path(path)
    model = package.model
    _check_context(model, package)
    skeleton = package.skeleton
    meta = {
        "method": method_of(model),
        "params": model.get_params(),
        "joint_names": [str(name) for name in package.joint_names],
        "skeleton_names": list(skeleton.names),
        "layout": json.loads(package.layout.to_json()),
        "fps": float(package.fps),
        "training": package.metadata,
    }
    arrays = {
        **header_arrays(FORMAT, VERSION, meta),
        **skeleton_arrays(skeleton, _SKELETON_PREFIX),
        "rest_root_position": np.asarray(package.rest_root_position,
                                         dtype=np.float64).reshape(3),
    }
    if package.foot_heights is not None:
        arrays["foot_heights"] = np.asarray(package.foot_heights, dtype=np.float64).reshape(4)
    arrays.update({_MODEL_PREFIX + name: np.asarray(value)
                   for name, value in model.to_arrays().items()})
    write_npz(path, arrays)


def load_model(path, layout=None):
    """Read a model file -> :class:`ModelPackage`.

    ``layout``: the :class:`~mocap_core.sensing.layout.SensorLayout` of the input the model will
    see; when given, its sensor names and order must equal the model's. Raises
    :class:`~mocap_core.errors.ModelFileError` naming the file and field for a missing, damaged
    or truncated file, a file that is not a model file, an older or newer version, an unknown
    method, parameters outside their bounds, missing or inconsistent arrays, or a layout
    mismatch.
    """
    arrays = read_npz(path, ModelFileError, NOUN)
    meta = read_header(path, arrays, ModelFileError, NOUN, FORMAT, VERSION)
    if int(arrays["version"]) < VERSION:
        raise ModelFileError(f"{path}: field 'version': model file version "
                             f"{int(arrays['version'])} was written by an older release "
                             f"(this one reads version {VERSION}); retrain the model")
    method = _meta_value(path, meta, "method", str)
    if method not in METHODS:
        raise ModelFileError(f"{path}: field 'method': unknown method {method!r} "
                             f"(this program knows {', '.join(METHODS)})")
    params = _meta_value(path, meta, "params", dict)
    joint_names = _names(path, meta, "joint_names")
    fps = jsonfields.number(_meta_value(path, meta, "fps", (int, float)),
                            f"{path}: field 'meta.fps'", ModelFileError, limits.MIN_FPS,
                            limits.MAX_FPS, "Hz")
    training = _meta_value(path, meta, "training", dict)
    package_layout = _layout(path, meta)
    skeleton = read_skeleton(path, arrays, _names(path, meta, "skeleton_names"), ModelFileError,
                             NOUN, _SKELETON_PREFIX)
    missing = [name for name in joint_names if name not in skeleton.names]
    if missing:
        raise ModelFileError(f"{path}: field 'joint_names': {missing} not in the skeleton")
    context = ModelContext(joint_names, package_layout.names,
                           [spec.bone for spec in package_layout.sensors], fps)
    model = _model(path, arrays, method, params, context)
    if layout is not None and list(layout.names) != list(package_layout.names):
        raise ModelFileError(
            f"{path}: field 'layout': the model expects sensors "
            f"{', '.join(package_layout.names)} (in this order), the input has "
            f"{', '.join(layout.names)}")
    rest = read_array(path, arrays, "rest_root_position", "f", (3,), ModelFileError, NOUN)
    heights = read_array(path, arrays, "foot_heights", "f", (4,), ModelFileError, NOUN) \
        if "foot_heights" in arrays else None
    return ModelPackage(model=model, skeleton=skeleton, joint_names=joint_names,
                        layout=package_layout, fps=float(fps),
                        rest_root_position=rest.astype(np.float64), metadata=training,
                        foot_heights=None if heights is None else heights.astype(np.float64))


def _meta_value(path, meta, key, kind):
    """``meta[key]`` checked to be an instance of ``kind`` (bools are not numbers)."""
    if key not in meta:
        raise ModelFileError(f"{path}: field 'meta.{key}' missing")
    value = meta[key]
    if not isinstance(value, kind) or isinstance(value, bool):
        raise ModelFileError(f"{path}: field 'meta.{key}' is not valid")
    return value


def _names(path, meta, key):
    """A list of strings from ``meta[key]``."""
    names = _meta_value(path, meta, key, list)
    if not names or not all(isinstance(name, str) for name in names):
        raise ModelFileError(f"{path}: field 'meta.{key}' is not a list of names")
    return names


def _layout(path, meta):
    """The sensor layout of ``meta['layout']``."""
    try:
        return SensorLayout.from_json(json.dumps(_meta_value(path, meta, "layout", dict)))
    except MocapError as error:
        raise ModelFileError(f"{path}: field 'meta.layout': {error}") from error


def _model(path, arrays, method, params, context):
    """The fitted model of ``method`` from the ``model/<name>`` arrays, in ``context`` (each
    array read from the file only when the model's schema asks for it, after the parameters
    were checked)."""
    spec = METHODS[method]
    try:
        model = spec.model.from_arrays(prefixed(arrays, _MODEL_PREFIX), params, context)
    except ParamError as error:
        raise ModelFileError(f"{path}: field 'meta.params.{error.name}': {error.detail}") \
            from error
    except ArrayError as error:
        raise ModelFileError(f"{path}: field 'model/{error.name}': {error.detail}") from error
    except (TypeError, ValueError) as error:
        raise ModelFileError(f"{path}: field 'model' (method {method!r}): {error}") from error
    if not spec.describes(model):
        raise ModelFileError(f"{path}: field 'meta.params': method {method!r} fixes "
                             f"{spec.fixed}, the parameters say otherwise")
    return model


def _check_context(model, package):
    """ValueError unless the model was fitted on the package's joints, sensors and rate."""
    context = model.context
    if (context.joint_names != list(package.joint_names)
            or context.sensor_names != list(package.layout.names)
            or abs(context.fps - float(package.fps)) > 1e-9 * context.fps):
        raise ValueError("the model's joints, sensors or rate differ from the package's")
