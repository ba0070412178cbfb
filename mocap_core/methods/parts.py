"""Part-based motion matching (``--method parts``): each limb matched on its own sensors.

Whole-body matching (:mod:`.matching`) can only output poses the database holds as a whole; a
performance that combines a known arm motion with a known leg motion never seen together (dance)
falls between them. Here the body is split into parts:

- each *limb* is driven by its own sensors only (by default one limb, ``"legs"``: both legs on
  the shin and thigh sensors): a :class:`~mocap_core.methods.matching.MotionMatchingModel`
  fitted on those sensors' channels and that limb's joints, with its own candidate pool tracking
  its own place in the database;
- the *trunk* (every joint in no limb: root, spine, neck, head, and by default the arms) comes
  from a whole-body :class:`~mocap_core.methods.matching.MotionMatchingModel` on all sensors,
  fitted on those joints;

and each frame's pose assembles the parts' outputs. Everything each part does is the causal
matcher of :mod:`.matching` (its filter and lead included), so the method is as causal as
``match``. Runtime numpy only.

Limbs are found by name, on any skeleton and layout: a named limb (:data:`LIMBS`) is a set of
body parts (side and part of :func:`~mocap_core.sensing.bones.bone_key`); its joints are the
model's joints of those parts and its sensors the layout's sensors strapped to bones of those
parts, whatever the joint order, the sensor order or the naming scheme (CMU, Mixamo, Daz ...). A
limb may also be given as ``{"joints": [joint names], "sensors": [sensor names]}`` (joint names
resolved through the same aliases).
"""

from collections import ChainMap
from dataclasses import dataclass

import numpy as np

from ..sensing.bones import bone_key, resolve_bone
from .arrays import ArrayError, prefixed
from .estimator import Estimator
from .numeric import channels_of, columns_of
from .params import nested_params, param
from .matching import MatchingSynthesizer, MotionMatchingModel
from .synthesis import PoseFilter, Synthesizer

_LEG = ("upleg", "leg", "foot", "toebase")
_ARM = ("arm", "forearm", "hand")

#: Named limbs: the ``(side, part)`` body parts (see :func:`~mocap_core.sensing.bones.bone_key`)
#: of each.
LIMBS = {
    "legs": frozenset((side, part) for side in "LR" for part in _LEG),
    "left_leg": frozenset(("L", part) for part in _LEG),
    "right_leg": frozenset(("R", part) for part in _LEG),
    "left_arm": frozenset(("L", part) for part in _ARM),
    "right_arm": frozenset(("R", part) for part in _ARM),
}

#: The default ``limbs``: one part, both legs on the four leg sensors; the trunk and the arms
#: come from the whole-body match. Measured (body error, deg; ``scripts/tune_methods.py``): on
#: the validation takes 13.43 (``match`` 14.49), in 5-fold cross-validation 14.59 (``match``
#: 15.64). Each leg alone (15.02 in cross-validation), each arm on its own two sensors
#: (upper arms up to 6 deg worse) and the other sensors at a small weight
#: (``context_weight``) all measured worse.
DEFAULT_LIMBS = ("legs",)


def _check_limbs(limbs):
    """ValueError unless every entry names a limb of :data:`LIMBS` or is ``{"joints": [...],
    "sensors": [...]}`` (lists of names)."""
    for i, limb in enumerate(limbs):
        if isinstance(limb, str):
            if limb not in LIMBS:
                raise ValueError(f"limb {i}: {limb!r} is not one of {', '.join(LIMBS)}")
        elif not (isinstance(limb, dict) and set(limb) == {"joints", "sensors"} and all(
                isinstance(names, list) and all(isinstance(n, str) for n in names)
                for names in limb.values())):
            raise ValueError(f"limb {i}: expected a limb name or {{'joints': [names], "
                             f"'sensors': [names]}}, got {limb!r}")


#: The check of the nested :class:`MotionMatchingModel` parameters.
_check_matching_params = nested_params(MotionMatchingModel, "match")


@dataclass(eq=False, repr=False)
class PartsModel(Estimator):
    """Motion matching per body part (see the module docstring).

    ``limbs``: the limbs, each a name of :data:`LIMBS` or ``{"joints": [...], "sensors":
    [...]}``, no joint in two limbs; ``body_params`` and ``limb_params``:
    :class:`~mocap_core.methods.matching.MotionMatchingModel` parameters (dicts, ``None``: its
    defaults) of the trunk and of every limb; ``context_weight``: 0 (each limb reads its own
    sensors only) or the weight of the other sensors' features in each limb's match (the limb's
    own sensors weigh 1).
    Learned: ``body_`` (the trunk's fitted model: all sensors, the joints in no limb) and
    ``limbs_`` (one fitted model per limb: the sensors it reads, its joints); derived:
    ``trunk_joints_ (J,) int64`` the joints in no limb, ``limb_joints_`` and ``limb_sensors_``
    (per limb, ``(j,)`` and ``(s,)`` int64: the joints it writes, the sensors it reads).
    """

    limbs: list = param(DEFAULT_LIMBS, list, max_items=20, check=_check_limbs,
                        help=f"limbs matched on their own sensors ({', '.join(LIMBS)})")
    body_params: dict = param(None, dict, optional=True, check=_check_matching_params,
                              help="match parameters of the trunk")
    limb_params: dict = param(None, dict, optional=True, check=_check_matching_params,
                              help="match parameters of every limb")
    context_weight: float = param(0.0, float, 0.0, 1000.0,
                                  help="weight of the other sensors in each limb's match (0: "
                                       "none)")

    # -------------------------------------------------------------------------- the parts
    def _find_limbs(self):
        """Set ``trunk_joints_``, ``limb_joints_`` and ``limb_sensors_`` from the context;
        ValueError naming the limb when one has no joint or sensor here, a joint is in two
        limbs or no joint is left for the trunk."""
        taken = np.zeros(len(self.joint_names_), dtype=bool)
        self.limb_joints_, self.limb_sensors_ = [], []
        for i, limb in enumerate(self.limbs):
            joints, sensors = self._limb_members(i, limb)
            if taken[joints].any():
                raise ValueError(f"limb {i} ({_label(limb)}): joints "
                                 f"{[self.joint_names_[j] for j in joints[taken[joints]]]} "
                                 f"already in another limb")
            taken[joints] = True
            self.limb_joints_.append(joints)
            self.limb_sensors_.append(sensors)
        if taken.all():
            raise ValueError("every joint is in a limb: none left for the trunk")
        self.trunk_joints_ = np.flatnonzero(~taken)

    def _limb_members(self, i, limb):
        """``(joints (j,), sensors (s,))`` int64 of limb ``i`` in the context, in order."""
        if isinstance(limb, str):
            parts = LIMBS[limb]
            joints = [j for j, name in enumerate(self.joint_names_) if _part(name) in parts]
            sensors = [s for s, bone in enumerate(self.sensor_bones_) if _part(bone) in parts]
        else:
            joints = [self._joint_index(i, name) for name in limb["joints"]]
            sensors = [self._sensor_index(i, name) for name in limb["sensors"]]
        if not joints:
            raise ValueError(f"limb {i} ({_label(limb)}): none of the model's joints "
                             f"({', '.join(self.joint_names_)}) is in it")
        if not sensors:
            raise ValueError(f"limb {i} ({_label(limb)}): no sensor is on its bones (sensor "
                             f"bones {', '.join(self.sensor_bones_)})")
        if len(set(joints)) != len(joints):
            raise ValueError(f"limb {i} ({_label(limb)}): a joint is named twice")
        return np.array(joints, dtype=np.int64), np.array(sensors, dtype=np.int64)

    def _joint_index(self, i, name):
        index = resolve_bone(self.joint_names_, name)
        if index is None:
            raise ValueError(f"limb {i}: joint {name!r} is not among the model's joints")
        return index

    def _sensor_index(self, i, name):
        if name not in self.sensor_names_:
            raise ValueError(f"limb {i}: sensor {name!r} is not in the layout "
                             f"({', '.join(self.sensor_names_)})")
        return self.sensor_names_.index(name)

    def _limb_reading(self, sensors):
        """``(sensor indices the limb's model reads (s,) int64, its sensor_weights or None)``:
        the limb's own sensors, or with ``context_weight > 0`` every sensor, the others weighted
        ``context_weight``."""
        if not self.context_weight:
            return sensors, None
        weights = np.full(len(self.sensor_names_), float(self.context_weight))
        weights[sensors] = 1.0
        return np.arange(len(self.sensor_names_)), weights.tolist()

    def _body_model(self):
        return MotionMatchingModel(**(self.body_params or {}))

    def _limb_model(self, sensors):
        """The unfitted :class:`MotionMatchingModel` of a limb with ``sensors (s,)``."""
        weights = self._limb_reading(sensors)[1]
        return MotionMatchingModel(**{**(self.limb_params or {}), "sensor_weights": weights})

    def part_layout(self):
        """``[(joints (j,) int64, sensors (s,) int64 or None)]`` per part, the trunk first: the
        joints each part writes and the sensors it reads (None: every sensor, in order)."""
        layout = [(self.trunk_joints_, None)]
        for joints, sensors in zip(self.limb_joints_, self.limb_sensors_):
            read = self._limb_reading(sensors)[0]
            all_sensors = len(read) == len(self.sensor_names_)
            layout.append((joints, None if all_sensors else read))
        return layout

    def _sub_contexts(self):
        """The :class:`~.data.ModelContext` of each part, the trunk first."""
        every = np.arange(len(self.sensor_names_))
        return [self.context.subset(joints, every if sensors is None else sensors)
                for joints, sensors in self.part_layout()]

    # -------------------------------------------------------------------------- fitting
    def _fit(self, data):
        """Fit the trunk on every sensor and its joints, each limb on its sensors and joints;
        ``data.take`` as for :class:`MotionMatchingModel`."""
        self._find_limbs()
        models = [self._body_model()] + [self._limb_model(s) for s in self.limb_sensors_]
        fitted = [model.fit(data.subset(joints, sensors))
                  for model, (joints, sensors) in zip(models, self.part_layout())]
        self.body_, self.limbs_ = fitted[0], fitted[1:]

    def _restore(self):
        self._find_limbs()

    def _predict(self, c, takes):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, take by take (``takes
        (n,)`` ids, ``None``: one take), every part without its exponential filter."""
        out = np.empty((len(c), self.n_outputs_))
        for model, (joints, sensors) in zip([self.body_] + self.limbs_, self.part_layout()):
            frames = c if sensors is None else c[:, channels_of(sensors)]
            out[:, columns_of(joints)] = model.predict(frames, takes)
        return out

    def root_motion(self):
        """The parts' shared root motion per database row
        (:meth:`~.matching.MotionMatchingModel.root_motion`; None: none)."""
        return self.body_.root_motion()

    def offline_solver(self):
        """The :class:`~.offline.MatcherTakeSolver` of this fitted model (the offline solve of
        a recorded take)."""
        from .offline import MatcherTakeSolver

        return MatcherTakeSolver.of(self)

    def synthesizer(self, smoothing=None):
        """A :class:`PartsSynthesizer`; ``smoothing`` (half-life, s) ``None`` takes each part's
        default."""
        return PartsSynthesizer(self, smoothing=smoothing)

    # -------------------------------------------------------------------------- model file
    def to_arrays(self):
        """The parts' arrays under ``body.<name>`` and ``limb<i>.<name>``; the arrays all parts
        share (``MotionMatchingModel.shared_arrays``: the take lengths) once, unprefixed."""
        self.check_fitted()
        arrays = {}
        for prefix, model in zip(self._prefixes(), [self.body_] + self.limbs_):
            for key, value in model.to_arrays().items():
                if key not in MotionMatchingModel.shared_arrays:
                    arrays[prefix + key] = value
                elif key not in arrays:
                    arrays[key] = value
                elif not np.array_equal(arrays[key], value):
                    raise ValueError(f"the parts disagree on {key}")
        return arrays

    def _prefixes(self):
        """The array name prefix of each part, the trunk first."""
        return ["body."] + [f"limb{i}." for i in range(len(self.limbs))]

    def _load_arrays(self, arrays):
        """The parts from their prefixed arrays (``body.``, ``limb<i>.``) and the shared ones,
        each in its part's context; an :class:`~.arrays.ArrayError` names the stored array."""
        self._find_limbs()
        models = [self._body_model()] + [self._limb_model(s) for s in self.limb_sensors_]
        shared = {key: arrays[key] for key in MotionMatchingModel.shared_arrays if key in arrays}
        loaded = []
        for model, prefix, context in zip(models, self._prefixes(), self._sub_contexts()):
            try:
                loaded.append(type(model).from_arrays(ChainMap(prefixed(arrays, prefix), shared),
                                                      model.get_params(), context))
            except ArrayError as error:
                name = error.name if error.name in shared or error.name in \
                    MotionMatchingModel.shared_arrays else prefix + error.name
                raise ArrayError(name, error.detail) from error
        self.body_, self.limbs_ = loaded[0], loaded[1:]


def _part(name):
    """``(side, part)`` of a joint or bone name."""
    key = bone_key(name)
    return key.side, key.part


def _label(limb):
    return limb if isinstance(limb, str) else "custom"


class PartsSynthesizer(Synthesizer):
    """The online synthesizer of a :class:`PartsModel`: one
    :class:`~mocap_core.methods.matching.MatchingSynthesizer` per part, outputs assembled per
    frame.

    ``smoothing``: every part's exponential filter half-life, s (``None``: each part model's);
    ``prior_weight`` (per rad) and ``prior_skip`` (a joint index or None): each part's prior
    cost (:class:`~mocap_core.methods.matching.MatchingSynthesizer`) over its joints but
    ``prior_skip``, the priors set by :meth:`set_priors`.
    ``parts`` lists the trunk's synthesizer, then the limbs'. ``frame_terms`` is each part's for
    its sensors' channels (one batch per part offline). When every part has the same filter, the
    parts' blends are assembled first and filtered and renormalized once, as one pose
    (``filter``; the same numbers, as both act joint by joint); otherwise ``filter`` is None and
    each part finishes its own output.
    """

    def __init__(self, model, smoothing=None, prior_weight=0.0, prior_skip=None):
        model.check_fitted()
        layout = model.part_layout()
        self.parts = [MatchingSynthesizer(part, smoothing=smoothing, prior_weight=prior_weight,
                                          prior_joints=joints != prior_skip)
                      for part, (joints, _) in zip([model.body_] + model.limbs_, layout)]
        self._part_columns = [columns_of(joints) for joints, _ in layout]
        self._part_channels = [None if sensors is None else channels_of(sensors)
                               for _, sensors in layout]
        filters = {(part.filter.smoothing, part.filter.passes) for part in self.parts}
        self.filter = PoseFilter(*filters.pop()) if len(filters) == 1 else None
        super().__init__(model)

    def reset(self):
        super().reset()
        for part in self.parts:
            part.reset()
        if self.filter is not None:
            self.filter.reset()

    def frame_terms(self, frames):
        """Each part's :meth:`~.matching.MatchingSynthesizer.frame_terms` of its channels of
        ``frames (n, C)`` g, the trunk first."""
        return [part.frame_terms(frames if channels is None else frames[:, channels])
                for part, channels in zip(self.parts, self._part_channels)]

    def set_priors(self, terms, poses):
        """Give each part's :meth:`frame_terms` its joints of the prior ``poses (n, 4K)``."""
        for part_terms, columns in zip(terms, self._part_columns):
            part_terms.prior = poses[:, columns]

    def advance(self, terms, i):
        """Frame ``i`` -> pose ``(4K,) float64`` unit quaternions (each joint renormalized and
        in its previous output's hemisphere)."""
        pose = np.empty(self.model.n_outputs_)
        if self.filter is None:
            for part, part_terms, columns in zip(self.parts, terms, self._part_columns):
                pose[columns] = part.advance(part_terms, i)
            return pose
        pose = self._finish(self.filter(self.blended(terms, i)))
        self.follow(pose)
        return pose

    def blended(self, terms, i):
        """Every part advanced to frame ``i`` of ``terms``, their blends (before any filter)
        assembled into one pose ``(4K,) float64``."""
        pose = np.empty(self.model.n_outputs_)
        for part, part_terms, columns in zip(self.parts, terms, self._part_columns):
            pose[columns] = part.blended(part_terms, i)
        return pose

    def matchers(self):
        """The parts' :class:`~.matching.MatchingSynthesizer` s, the trunk first."""
        return list(self.parts)

    def follow(self, pose):
        """Take ``pose (4K,)`` (unit, float64) as the last output of every part."""
        for part, columns in zip(self.parts, self._part_columns):
            part.follow(pose[columns])
