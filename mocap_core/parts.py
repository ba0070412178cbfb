"""Part-based motion matching (``--method parts``): each limb matched on its own sensors.

Whole-body matching (:mod:`.matching`) can only output poses the database holds as a whole; a
performance that combines a known arm motion with a known leg motion never seen together (dance)
falls between them. Here the body is split into parts:

- each *limb* is driven by its own sensors only (by default one limb, the lower body: both
  legs on the shin and thigh sensors; :data:`LEFT_ARM` etc. name the others): a
  :class:`~mocap_core.matching.MotionMatchingModel` fitted on those sensor channels and that
  limb's joints, with its own candidate pool tracking its own place in the database;
- the *trunk* (every joint in no limb: root, spine, neck, head, and by default the arms)
  comes from a whole-body :class:`~mocap_core.matching.MotionMatchingModel` on all sensors,
  fitted on those joints;

and each frame's pose assembles the parts' outputs. Everything each part does is the causal
matcher of :mod:`.matching` (its filter and lead included), so the method is as causal as
``match``. Runtime numpy only.
"""

import numpy as np

from .matching import MotionMatchingModel
from .model import check_training_data
from .neighbours import PoseFilter, StepSynthesizer

#: Sensor indices of the default layout (left_forearm, left_upper_arm, right_forearm,
#: right_upper_arm, left_shin, left_thigh, right_shin, right_thigh) and joint indices of the
#: default joint set (Hips, LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase, RightUpLeg, RightLeg,
#: RightFoot, RightToeBase, LowerBack, Spine, Spine1, Neck, Neck1, Head, LeftArm, LeftForeArm,
#: LeftHand, RightArm, RightForeArm, RightHand).
LEFT_ARM = [[0, 1], [15, 16, 17]]
RIGHT_ARM = [[2, 3], [18, 19, 20]]
LEFT_LEG = [[4, 5], [1, 2, 3, 4]]
RIGHT_LEG = [[6, 7], [5, 6, 7, 8]]
LOWER_BODY = [[4, 5, 6, 7], [1, 2, 3, 4, 5, 6, 7, 8]]
#: The default ``limbs``: one part, both legs on the four leg sensors; the trunk and the arms
#: come from the whole-body match. Measured (body error, deg; ``scripts/tune_methods.py``): on
#: the validation takes 13.43 (``match`` 14.49), in 5-fold cross-validation 14.59 (``match``
#: 15.64). Each leg alone (15.02 in cross-validation), each arm on its own two sensors
#: (upper arms up to 6 deg worse) and the other sensors at a small weight
#: (``context_weight``) all measured worse.
DEFAULT_LIMBS = [LOWER_BODY]


class PartsModel:
    """Motion matching per body part (see the module docstring).

    ``limbs``: ``[[sensor indices], [joint indices]]`` per limb (sensor ``s`` is channels
    ``3s .. 3s+2`` of ``c``; joint ``k`` is columns ``4k .. 4k+3`` of ``q``), no joint in two
    limbs; ``body_params`` and ``limb_params``: :class:`~mocap_core.matching.MotionMatchingModel`
    parameters (dicts, ``None``: its defaults) of the trunk and of every limb;
    ``context_weight``: 0 (each limb reads its own sensors only) or the weight of the other
    sensors' features in each limb's match (the limb's own sensors weigh 1).
    Learned: ``body_`` (the trunk's fitted model, all channels, the joints in no limb) and
    ``limbs_`` (one fitted model per limb, its channels and joints); ``trunk_joints_ (J,)``
    int64 the joints in no limb; ``n_channels_``; ``n_outputs_``.
    """

    method = "parts"

    def __init__(self, limbs=None, body_params=None, limb_params=None, context_weight=0.0):
        self.limbs = limbs
        self.body_params = body_params
        self.limb_params = limb_params
        self.context_weight = context_weight

    def get_params(self):
        """Constructor parameters as a dict (JSON-ready)."""
        return {"limbs": self.limbs, "body_params": self.body_params,
                "limb_params": self.limb_params, "context_weight": self.context_weight}

    def limb_sensors(self, sensors, n_sensors):
        """``(sensor indices the limb's model reads (s,) int64, its sensor_weights or None)``:
        the limb's own sensors, or with ``context_weight > 0`` every sensor, the others weighted
        ``context_weight``."""
        if not self.context_weight:
            return sensors, None
        weights = np.full(n_sensors, float(self.context_weight))
        weights[sensors] = 1.0
        return np.arange(n_sensors), weights.tolist()

    def limb_spec(self):
        """``[(sensors (s,) int64, joints (j,) int64)]``: the ``limbs`` parameter (default
        :data:`DEFAULT_LIMBS`)."""
        limbs = DEFAULT_LIMBS if self.limbs is None else self.limbs
        return [(np.asarray(sensors, dtype=np.int64), np.asarray(joints, dtype=np.int64))
                for sensors, joints in limbs]

    def fit(self, c, q, takes=None):
        """Learn from sensor frames ``c (n, C) float32 g`` and poses ``q (n, 4K)``; ``takes
        (n,)`` int take ids (``None``: one take), as :meth:`MotionMatchingModel.fit`."""
        c, q = check_training_data(c, q)
        self.n_channels_ = c.shape[1]
        self.n_outputs_ = q.shape[1]
        spec = self.limb_spec()
        self.trunk_joints_ = _trunk_joints(spec, self.n_channels_, self.n_outputs_)
        self.body_ = MotionMatchingModel(**(self.body_params or {})).fit(
            c, q[:, _columns(self.trunk_joints_)], takes)
        self.limbs_ = [self._limb_model(sensors).fit(c[:, channels], q[:, columns], takes)
                       for (sensors, _), (channels, columns) in zip(spec, self.limb_columns())]
        return self

    def limb_columns(self):
        """``[(sensor channels (3 s,) int64, pose columns (4 j,) int64)]`` each fitted limb model
        reads and writes."""
        return [(_channels(self.limb_sensors(sensors, self.n_channels_ // 3)[0]),
                 _columns(joints)) for sensors, joints in self.limb_spec()]

    def _limb_model(self, sensors):
        """The unfitted :class:`MotionMatchingModel` of a limb with ``sensors (s,)``."""
        weights = self.limb_sensors(sensors, self.n_channels_ // 3)[1]
        return MotionMatchingModel(**{**(self.limb_params or {}), "sensor_weights": weights})

    def predict(self, c, takes=None):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, take by take (``takes
        (n,)`` ids, ``None``: one take), every part without its exponential filter. Pure."""
        c = np.asarray(c)
        out = np.empty((len(c), self.n_outputs_))
        out[:, _columns(self.trunk_joints_)] = self.body_.predict(c, takes)
        for (channels, columns), limb in zip(self.limb_columns(), self.limbs_):
            out[:, columns] = limb.predict(c[:, channels], takes)
        return out

    def synthesizer(self, smoothing=None, use_kdtree=False):
        """A :class:`PartsSynthesizer`; ``smoothing`` ``None`` takes each part's default."""
        return PartsSynthesizer(self, smoothing=smoothing, use_kdtree=use_kdtree)

    def to_arrays(self):
        """The learned state as plain numeric arrays (for the model file): the parts' arrays
        under ``body.<name>`` and ``limb<i>.<name>``, and the output width."""
        arrays = {f"body.{key}": value for key, value in self.body_.to_arrays().items()}
        for i, limb in enumerate(self.limbs_):
            arrays.update({f"limb{i}.{key}": value for key, value in limb.to_arrays().items()})
        arrays["n_outputs"] = np.asarray(self.n_outputs_, dtype=np.int64)
        return arrays

    @classmethod
    def from_arrays(cls, arrays, params):
        """A fitted model from :meth:`to_arrays` output and :meth:`get_params` output."""
        model = cls(**params)
        spec = model.limb_spec()
        model.body_ = MotionMatchingModel.from_arrays(_prefixed(arrays, "body."),
                                                      model.body_params or {})
        model.n_channels_ = model.body_.n_channels_
        model.n_outputs_ = int(arrays["n_outputs"])
        model.trunk_joints_ = _trunk_joints(spec, model.n_channels_, model.n_outputs_)
        model.limbs_ = [MotionMatchingModel.from_arrays(
            _prefixed(arrays, f"limb{i}."), model._limb_model(sensors).get_params())
            for i, (sensors, _) in enumerate(spec)]
        for i, ((channels, columns), limb) in enumerate(zip(model.limb_columns(), model.limbs_)):
            if limb.n_channels_ != len(channels) or limb.n_outputs_ != len(columns):
                raise ValueError(f"limb {i}: arrays for {limb.n_channels_} channels and "
                                 f"{limb.n_outputs_} outputs, the limb reads {len(channels)} "
                                 f"channels and writes {len(columns)} pose columns")
        if model.body_.n_outputs_ != 4 * len(model.trunk_joints_):
            raise ValueError(f"body: arrays for {model.body_.n_outputs_} outputs, the trunk has "
                             f"{len(model.trunk_joints_)} joints")
        return model


class PartsSynthesizer(StepSynthesizer):
    """The online synthesizer of a :class:`PartsModel`: one
    :class:`~mocap_core.matching.MatchingSynthesizer` per part, outputs assembled per frame.

    ``smoothing``: every part's exponential filter weight (``None``: each part model's);
    ``use_kdtree`` as for ``MatchingSynthesizer``. ``parts`` lists the trunk's synthesizer,
    then the limbs'. When every part has the same filter, the parts' blends are assembled first
    and filtered and renormalized once, as one pose (``filter``; the same numbers, as both act
    joint by joint); otherwise ``filter`` is None and each part finishes its own output.
    """

    def __init__(self, model, smoothing=None, use_kdtree=False):
        self._trunk_columns = _columns(model.trunk_joints_)
        self._limbs = model.limb_columns()
        self.parts = [part.synthesizer(smoothing=smoothing, use_kdtree=use_kdtree)
                      for part in [model.body_] + model.limbs_]
        self._part_columns = [self._trunk_columns] + [columns for _, columns in self._limbs]
        self._part_channels = [None] + [channels for channels, _ in self._limbs]
        filters = {(part.filter.smoothing, part.filter.passes) for part in self.parts}
        self.filter = PoseFilter(*filters.pop()) if len(filters) == 1 else None
        super().__init__(model)

    def reset(self):
        super().reset()
        for part in self.parts:
            part.reset()
        if self.filter is not None:
            self.filter.reset()

    def step(self, c):
        """One sensor frame ``c (C,) g`` -> pose ``(4K,) float64`` unit quaternions (each
        joint renormalized and in its previous output's hemisphere)."""
        c = self.check_frame(c)
        pose = np.empty(self.model.n_outputs_)
        if self.filter is None:
            for part, channels, columns in self._each_part():
                pose[columns] = part.step(c if channels is None else c[channels])
            return pose
        for part, channels, columns in self._each_part():
            pose[columns] = part.blended(c if channels is None else c[channels])
        pose = self._finish(self.filter(pose))
        for part, _, columns in self._each_part():
            part.follow(pose[columns])
        return pose

    def _each_part(self):
        """``(synthesizer, sensor channels (3 s,) or None for all, pose columns (4 j,))`` per
        part, the trunk first."""
        return zip(self.parts, self._part_channels, self._part_columns)


def _channels(sensors):
    """Channel indices ``(3 s,) int64`` of sensor indices ``sensors (s,)``."""
    return (3 * np.asarray(sensors, dtype=np.int64)[:, None] + np.arange(3)).reshape(-1)


def _columns(joints):
    """Pose-vector columns ``(4 j,) int64`` of joint indices ``joints (j,)``."""
    return (4 * np.asarray(joints, dtype=np.int64)[:, None] + np.arange(4)).reshape(-1)


def _trunk_joints(spec, n_channels, n_outputs):
    """Joints ``(J,) int64`` in no limb of ``spec``; ValueError if a limb's sensor or joint is
    out of range, a joint is in two limbs or no joint is left for the trunk."""
    n_sensors, n_joints = n_channels // 3, n_outputs // 4
    taken = np.zeros(n_joints, dtype=bool)
    for i, (sensors, joints) in enumerate(spec):
        if len(sensors) == 0 or len(joints) == 0:
            raise ValueError(f"limb {i} needs at least one sensor and one joint")
        if sensors.min() < 0 or sensors.max() >= n_sensors:
            raise ValueError(f"limb {i}: sensor indices {sensors.tolist()} outside 0..."
                             f"{n_sensors - 1}")
        if joints.min() < 0 or joints.max() >= n_joints:
            raise ValueError(f"limb {i}: joint indices {joints.tolist()} outside 0..."
                             f"{n_joints - 1}")
        if taken[joints].any() or len(set(joints.tolist())) != len(joints):
            raise ValueError(f"limb {i}: joints {joints[taken[joints]].tolist()} already in "
                             f"another limb")
        taken[joints] = True
    if taken.all():
        raise ValueError("every joint is in a limb: none left for the trunk")
    return np.flatnonzero(~taken)


def _prefixed(arrays, prefix):
    """The entries of ``arrays`` whose key starts with ``prefix``, the prefix removed."""
    return {key[len(prefix):]: value for key, value in arrays.items() if key.startswith(prefix)}
