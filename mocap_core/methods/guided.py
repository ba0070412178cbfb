"""Motion matching guided by a learned pose network (``--method guided``).

Per frame, causally:

1. a causal window of the sensor features (:mod:`.features`: tilt, dynamic residual,
   standardized reading, all of the readings through the input stage :mod:`.input_stage`, as
   the matcher's; entries ``stride`` seconds apart over ``window`` seconds) goes through the
   two-stage network ensemble of :mod:`.learned` (positions, then rotations): a pose
   ``lead`` seconds ahead, with the root's heading removed (accelerometers cannot see heading);
2. that pose is the *prior* of the part-based matcher (:mod:`.parts`: the trunk on every
   sensor, the legs on the leg sensors): each candidate's cost gets ``prior_weight`` (per rad)
   times the mean angle (rad) between the candidate's shown pose and the prior over the part's
   joints (the root left out), so the pool follows the database frames that look like the
   network's pose among those whose recent sensor features match;
3. the output is, joint by joint, the normalized blend ``(1 - network_weight) * matched +
   network_weight * network`` (both roots heading-free), through the causal cascaded
   exponential filter (``smoothing`` half-life, ``smoothing_passes``), renormalized.

The network is trained in ``fit`` through scikit-learn on the database's readings and on the
simulated copies of them it holds (:mod:`~mocap_core.copies`: the database's own poses read again
through other straps, along the bones and perturbed as the evaluation perturbs held-out takes', and
at two bandwidths; ``build-db --copies``), its joints in the skeleton's order (so the database's
joint order changes nothing). Runtime numpy only; the feature windows, the network's poses and the
matchers' fresh neighbours of a block of frames are computed at once
(:meth:`GuidedSynthesizer.frame_terms`), the pools, blends and filter frame by frame: ``run`` gives
bit for bit what ``step`` gives. Offline the network is :meth:`GuidedSynthesizer.offload`: ``run``
computes the next chunk's poses in a second thread while this one works through the current chunk.

Measured with ``scripts/tune_methods.py`` (seeds 2001-2003; body angle error, deg): on the
validation takes 12.15 (``parts`` 13.62, the mean pose 22.45: 0.54 of it), in 5-fold
cross-validation over the 75 non-test takes 12.16 ± 0.05 (``parts`` 13.50, the mean pose 21.28:
0.57 of it), jitter 0.47 and 0.53 of the ground truth's, output best matching the truth 1 frame
after it. The defaults are the research prototype's best on validation and cross-validation
(README, "what was tried"). Those figures predate the input stage and the copies strapped along
the bones at two bandwidths, which make readings of other bandwidths and strap positions cost at
most 4.7 % more, for 12.31 on the validation takes read by the project's simulation, Live
(docs/robustness.md).
"""

from dataclasses import dataclass

import numpy as np

from ..poses import mean_pose, normalize_pose
from .. import quat
from ..progress import fit_reporting, fit_step
from .arrays import STANDARDIZATION, Array, ArrayError, prefixed
from .estimator import Estimator
from .numeric import columns_of, frames_of, standardization
from .params import nested_params, param
from .features import FeatureExtractor, LookaheadExtractor, take_ranges
from .input_stage import INPUT_LOWPASS, INPUT_LOWPASS_HZ, InputStage
from .learned import PoseNetwork, fit_stage, stacked, stage_arrays
from .matching import SMOOTHING, SMOOTHING_PASSES, STRIDE, WINDOW
from .parts import PartsModel, PartsSynthesizer
from .synthesis import PoseFilter, Synthesizer

#: The network's features: low-pass cutoff (Hz), weights of the dynamic residual and of the
#: standardized reading.
FEATURES = {"cutoff_hz": 3.0, "dynamic_scale": 1.0, "raw_scale": 1.0}
#: The array name prefix of the part-based matcher's arrays.
PARTS_PREFIX = "parts."
#: The array name prefix of the look-ahead network's arrays.
AHEAD_PREFIX = "ahead_"
#: Added to ``seed`` for the look-ahead network's members (apart from the causal ones').
AHEAD_SEED = 100


#: The check of the nested :class:`~.parts.PartsModel` parameters.
_check_parts_params = nested_params(PartsModel, "parts")


@dataclass(eq=False, repr=False)
class GuidedModel(Estimator):
    """Part-based motion matching guided by a learned pose network (see the module docstring).

    Network: ``members`` networks averaged, ``hidden`` units in each of their two hidden layers,
    trained ``epochs`` passes in mini-batches of ``batch`` frames with Adam at
    ``learning_rate``, L2 penalty ``alpha``, on the readings and the database's simulated copies,
    stage 2 seeing the true positions plus ``position_noise`` (m) of Gaussian noise; random
    states from ``seed``. ``input_lowpass_hz`` (Hz): the cutoff of the input stage
    (:mod:`.input_stage`) every reading of the networks and the matcher goes through (None:
    none). Window: ``window`` (s) and ``stride`` (s); ``lead`` (s): how far ahead
    the network's pose is. ``prior_weight`` (per rad), ``network_weight`` (0..1),
    ``smoothing`` (half-life, s) and ``smoothing_passes``: see the module docstring;
    ``parts_params``: :class:`~.parts.PartsModel` parameters of the matcher.
    The offline solve's look-ahead network (:mod:`.offline`): ``ahead_members`` networks of the
    same shape, each trained ``ahead_epochs`` passes, on windows centred on the frame reaching
    ``ahead_reach`` seconds each way, entries ``ahead_stride`` apart (zero-phase features,
    :class:`~.features.LookaheadExtractor`), to the pose of the frame itself. Four members of
    six epochs were chosen on the validation takes (offline body angle 11.06 deg, against 11.19
    with three of three, 11.13 with three of eight, 11.06 with six of four, 11.00 with six of
    eight at twice the training time); each member costs the offline solve about 0.02 ms a
    frame of one core.
    Learned: ``c_mean_``, ``c_scale_`` (C,) g; ``root_joint_ (1,) int64`` the skeleton root's
    joint index (-1: not a model joint); the network arrays ``pos_*`` and ``rot_*``
    (:func:`~.learned.stage_arrays`), the look-ahead network's ``ahead_pos_*`` and
    ``ahead_rot_*``; ``parts_``, the fitted :class:`~.parts.PartsModel`.
    """

    members: int = param(3, int, 1, 16, help="networks averaged")
    hidden: int = param(256, int, 1, 4096, help="units of each of a network's two hidden layers")
    epochs: int = param(6, int, 1, 1000, help="training passes over the frames")
    batch: int = param(256, int, 1, 1_000_000, help="frames per training step")
    learning_rate: float = param(1e-3, float, 1e-7, 1.0, help="Adam's step size")
    alpha: float = param(1e-4, float, 0.0, 100.0, help="L2 penalty of the network weights")
    position_noise: float = param(0.05, float, 0.0, 10.0, unit="m",
                                  help="noise on the positions stage 2 is trained on")
    input_lowpass_hz: float = param(INPUT_LOWPASS_HZ, declaration=INPUT_LOWPASS)
    window: float = param(8 / 60, declaration=WINDOW)
    stride: float = param(1 / 30, declaration=STRIDE)
    lead: float = param(0.05, float, 0.0, 10.0, unit="s", help="how far ahead the network's "
                        "pose is")
    prior_weight: float = param(30.0, float, 0.0, 1e6, unit="1/rad",
                                help="cost per rad between a candidate and the network's pose")
    network_weight: float = param(0.35, float, 0.0, 1.0,
                                  help="weight of the network's pose in the output")
    smoothing: float = param(1 / 60, declaration=SMOOTHING)
    smoothing_passes: int = param(3, declaration=SMOOTHING_PASSES)
    parts_params: dict = param(None, dict, optional=True, check=_check_parts_params,
                               help="parameters of the part-based matcher")
    seed: int = param(0, int, 0, 2**31 - 1, help="random state of the networks")
    ahead_members: int = param(4, int, 1, 16, help="look-ahead networks averaged (offline)")
    ahead_epochs: int = param(6, int, 1, 1000,
                              help="training passes of each look-ahead network")
    ahead_reach: float = param(16 / 60, float, 0.0, 2.0, unit="s",
                               help="how far the look-ahead window reaches each way")
    ahead_stride: float = param(4 / 60, declaration=STRIDE)

    #: ``augment``, the copies earlier releases simulated in ``fit`` (the database holds them
    #: now): it changed nothing a fitted model does, so model files that carry it load.
    retired_params = ("augment",)
    #: Files written before the input stage had none (their networks and matchers read the
    #: readings as they came).
    added_params = {"input_lowpass_hz": None}
    arrays = {**STANDARDIZATION, "root_joint": Array("int64", (1,)),
              **stage_arrays("pos", "D", "Q"), **stage_arrays("rot", "E", "P"),
              **stage_arrays(AHEAD_PREFIX + "pos", "A", "Q", members="N"),
              **stage_arrays(AHEAD_PREFIX + "rot", "B", "P", members="N")}

    def extractor(self):
        """The network's :class:`~.features.FeatureExtractor` of this fitted model."""
        return FeatureExtractor(fps=self.fps_, window=self.window, stride=self.stride,
                                channel_mean=self.c_mean_, channel_scale=self.c_scale_,
                                input_stage=self.input_stage(), **FEATURES)

    def lookahead_extractor(self):
        """The look-ahead network's :class:`~.features.LookaheadExtractor` of this fitted
        model."""
        return LookaheadExtractor(fps=self.fps_, reach=self.ahead_reach, stride=self.ahead_stride,
                                  channel_mean=self.c_mean_, channel_scale=self.c_scale_,
                                  input_stage=self.input_stage(), **FEATURES)

    def input_stage(self):
        """The :class:`~.input_stage.InputStage` of this fitted model's readings (None: none),
        the same for its networks and its matcher."""
        return InputStage.of(self.input_lowpass_hz, self.fps_)

    def parts_model(self):
        """The unfitted matcher: a :class:`~.parts.PartsModel` of ``parts_params`` whose trunk
        and limb models read through this model's input stage (``input_lowpass_hz``, unless
        ``parts_params`` give them their own)."""
        params = dict(self.parts_params or {})
        for key in ("body_params", "limb_params"):
            params[key] = {"input_lowpass_hz": self.input_lowpass_hz, **(params.get(key) or {})}
        return PartsModel(**params)

    # -------------------------------------------------------------------------- fitting
    def _fit(self, data):
        """The matcher, then the network on the readings of ``data`` and its simulated copies;
        ``data.skeleton``: the skeleton of the takes (ValueError without one: the network's
        position targets are posed on it)."""
        if data.skeleton is None:
            raise ValueError("guided trains on a motion database (the skeleton of its takes poses "
                             "the network's position targets), not on bare arrays")
        skeleton = data.skeleton
        fit_step("the matcher")
        self.parts_ = self.parts_model().fit(data)
        self.c_mean_, self.c_scale_ = standardization(data.c)
        skeleton_joints = skeleton.subset_indices(self.joint_names_)
        order = np.argsort(skeleton_joints, kind="stable")  # the network's joint order
        root = np.flatnonzero(np.asarray(skeleton.parents)[skeleton_joints] < 0)
        self.root_joint_ = np.array([root[0] if len(root) else -1], dtype=np.int64)
        readings = [data.c] + ([] if data.copies is None else list(data.copies))
        joints = skeleton_joints[order]
        causal = self._fit_network(self.extractor(), readings, data, skeleton, joints, order,
                                   frames_of(self.lead, self.fps_), range(self.members),
                                   self.epochs, 0)
        ahead = self._fit_network(self.lookahead_extractor(), readings, data, skeleton, joints,
                                  order, 0, range(AHEAD_SEED, AHEAD_SEED + self.ahead_members),
                                  self.ahead_epochs, 1)
        ahead = {AHEAD_PREFIX + name: value for name, value in ahead.items()}
        for name, value in {**causal, **ahead}.items():
            setattr(self, name + "_", value)

    def _targets(self, data, order, lead):
        """``(n, K, 4)`` the poses ``lead`` frames on (within each take), joints in ``order``,
        root heading-free, every joint in the hemisphere of its mean."""
        rows = np.arange(len(data.q))
        for start, stop in take_ranges(len(rows), data.take):
            rows[start:stop] = np.minimum(rows[start:stop] + lead, stop - 1)
        joints = normalize_pose(data.q[rows]).reshape(len(rows), -1, 4)
        root = int(self.root_joint_[0])
        if root >= 0:
            joints[:, root] = heading_free(joints[:, root])
        joints = joints[:, order]
        mean = mean_pose(joints.reshape(len(rows), -1)).reshape(-1, 4)
        return quat.align_to(joints, mean[None])

    def _fit_network(self, extractor, readings, data, skeleton, joints, order, lead, members,
                     epochs, network):
        """The ``pos_*`` and ``rot_*`` arrays of a two-stage ensemble (a dict, names without
        ``_``): the windows of ``extractor`` over each of ``readings`` (the database's and its
        simulated copies, ``(n, C)`` g) to the poses ``lead`` frames on (:meth:`_targets`) of
        the skeleton's ``joints`` (in ``order``, the network's joint order), one member per
        seed offset of ``members``, each trained ``epochs`` passes; ``network``: 0 the causal
        ensemble, 1 the look-ahead one (for the progress :meth:`_epochs` tells)."""
        x = np.concatenate([extractor.transform(c, data.take).astype(np.float32)
                            for c in readings])
        target = self._targets(data, order, lead)
        positions = np.tile(_positions(skeleton, joints, target), (len(readings), 1))
        target = np.tile(target.reshape(len(target), -1), (len(readings), 1))
        options = {"hidden": self.hidden, "alpha": self.alpha, "epochs": epochs,
                   "batch": self.batch, "learning_rate": self.learning_rate}
        stage1, stage2 = [], []
        for m, offset in enumerate(members):
            seed = self.seed + offset
            stage1.append(fit_stage(x, positions, seed=seed + 1, pooled_scale=True,
                                    progress=self._epochs(network, m, 0), **options))
            noise = np.random.default_rng(seed).normal(0.0, self.position_noise,
                                                       positions.shape)
            seen = np.concatenate([x, (positions + noise).astype(np.float32)], axis=1)
            stage2.append(fit_stage(seen, target, seed=seed, progress=self._epochs(network, m, 1),
                                    **options))
            del seen
        back = columns_of(np.argsort(order))  # model joint j is network joint inverse[j]
        for net in stage2:
            net["w3"] = np.ascontiguousarray(net["w3"][:, back])
            for name in ("b3", "out_mean", "out_scale"):
                net[name] = net[name][back]
        return {**stacked("pos", stage1), **stacked("rot", stage2)}

    def _epochs(self, network, member, stage):
        """The ``progress(epoch)`` of ``member`` of ensemble ``network`` (0: the causal one, 1:
        the look-ahead one), ``stage`` (0: positions, 1: rotations), telling the fit's reporter
        (``progress.fit_step``) the epochs done of both ensembles' epochs, or None without
        one."""
        if not fit_reporting():
            return None
        sizes = [(self.members, self.epochs), (self.ahead_members, self.ahead_epochs)]
        members, epochs = sizes[network]
        what = (f"{('network', 'look-ahead network')[network]} {member + 1} of {members}, "
                f"{('positions', 'rotations')[stage]}")
        before = sum(2 * m * e for m, e in sizes[:network]) + (2 * member + stage) * epochs
        total = sum(2 * m * e for m, e in sizes)
        return lambda epoch: fit_step(f"{what}: epoch {epoch} of {epochs}", before + epoch, total)

    def _restore(self):
        """The networks of the arrays, checked against each other and the context."""
        if not -1 <= int(self.root_joint_[0]) < len(self.joint_names_):
            raise ArrayError("root_joint", f"{int(self.root_joint_[0])} is no joint index")
        self.network_ = self._network("", self.extractor())
        self.ahead_network_ = self._network(AHEAD_PREFIX, self.lookahead_extractor())

    def _network(self, prefix, extractor):
        """The :class:`~.learned.PoseNetwork` of the arrays named ``<prefix>pos_*`` and
        ``<prefix>rot_*``, checked against the windows of ``extractor`` and the joints."""
        def array(name):
            return getattr(self, prefix + name + "_")

        width = extractor.n_features(self.n_channels_)
        inputs, positions = array("pos_in_mean").shape[1], array("pos_out_mean").shape[1]
        if inputs != width:
            raise ArrayError(prefix + "pos_in_mean", f"{inputs} inputs, the feature window "
                                                     f"has {width}")
        if positions != 3 * len(self.joint_names_):
            raise ArrayError(prefix + "pos_out_mean", f"{positions} outputs for "
                                                      f"{len(self.joint_names_)} joints")
        if array("rot_in_mean").shape[1] != inputs + positions:
            raise ArrayError(prefix + "rot_in_mean", f"{array('rot_in_mean').shape[1]} inputs, "
                                                     f"expected {inputs + positions}")
        if len(array("rot_in_mean")) != len(array("pos_in_mean")):
            raise ArrayError(prefix + "rot_in_mean", "not one network per member of stage 1")
        names = [name for name in self.arrays
                 if name.startswith(prefix + "pos_") or name.startswith(prefix + "rot_")]
        by_name = columns_of(np.argsort(np.array(self.joint_names_), kind="stable"))
        return PoseNetwork({name: getattr(self, name + "_") for name in names}, prefix,
                           output_order=by_name)

    # -------------------------------------------------------------------------- prediction
    def _predict(self, c, takes):
        """Poses ``(n, 4K) float64`` of sensor frames ``c (n, C)`` g, take by take, without the
        exponential filter."""
        out = np.empty((len(c), self.n_outputs_))
        for start, stop in take_ranges(len(c), takes):
            out[start:stop] = self.synthesizer(smoothing=0.0).run(c[start:stop])
        return out

    def synthesizer(self, smoothing=None):
        """A :class:`GuidedSynthesizer`; ``smoothing`` (half-life, s) ``None`` takes the
        model's."""
        return GuidedSynthesizer(self, smoothing=smoothing)

    def root_motion(self):
        """The matcher's root motion per database row
        (:meth:`~.matching.MotionMatchingModel.root_motion`; None: none)."""
        return self.parts_.root_motion()

    def offline_solver(self):
        """The :class:`~.offline.GuidedTakeSolver` of this fitted model (the offline solve of
        a recorded take)."""
        from .offline import GuidedTakeSolver

        return GuidedTakeSolver(self)

    def describe(self):
        return (f"{len(self.rot_in_mean_)} networks of 2 x {self.rot_w1_.shape[2]} units, "
                f"{len(self.ahead_rot_in_mean_)} look-ahead networks")

    # -------------------------------------------------------------------------- model file
    def to_arrays(self):
        """The network's arrays and the matcher's under ``parts.``."""
        arrays = super().to_arrays()
        arrays.update({PARTS_PREFIX + key: value for key, value in self.parts_.to_arrays().items()})
        return arrays

    def _load_arrays(self, arrays):
        super()._load_arrays(arrays)
        params = self.parts_model().get_params()
        try:
            self.parts_ = PartsModel.from_arrays(prefixed(arrays, PARTS_PREFIX), params,
                                                 self.context)
        except ArrayError as error:
            raise ArrayError(PARTS_PREFIX + error.name, error.detail) from error


def heading_free(q):
    """Root quaternions ``(..., 4)`` turned about the vertical (world Y) so that their +Z axis
    points into the Y-Z half-plane of positive Z: the heading removed. Element by element (a
    row gets the same numbers alone or in a batch)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    half = -0.5 * np.arctan2(2.0 * (x * z + w * y), 1.0 - 2.0 * (x * x + y * y))
    c, s = np.cos(half), np.sin(half)
    out = np.empty(q.shape)
    out[..., 0] = c * w - s * y
    out[..., 1] = c * x + s * z
    out[..., 2] = c * y + s * w
    out[..., 3] = c * z - s * x
    return out


def _positions(skeleton, joints, poses):
    """Positions ``(n, 3 K) float32`` m of the skeleton joints ``joints (K,)`` for ``poses (n,
    K, 4)`` of them (the skeleton's other joints at rest, the root at the origin)."""
    rotations = quat.identity((len(poses), skeleton.n_joints))
    rotations[:, joints] = poses
    positions, _ = skeleton.forward_kinematics(np.zeros((len(poses), 3)), rotations)
    return positions[:, joints].reshape(len(poses), -1).astype(np.float32)


class GuidedTerms:
    """The per-frame part of a block of frames for a :class:`GuidedSynthesizer`: ``parts`` the
    matcher's terms (their priors set), ``poses (n, 4K) float64`` the network's, root
    heading-free."""

    def __init__(self, parts, poses):
        self.parts = parts
        self.poses = poses


class GuidedSynthesizer(Synthesizer):
    """The online synthesizer of a :class:`GuidedModel` (see the module docstring).

    ``smoothing``: half-life (s) of the output's exponential filter (``None``: the model's).
    """

    def __init__(self, model, smoothing=None):
        model.check_fitted()
        self.root = int(model.root_joint_[0])
        self.weight = float(model.network_weight)
        self.parts = PartsSynthesizer(model.parts_, smoothing=0.0,
                                      prior_weight=model.prior_weight, prior_skip=self.root)
        smoothing = model.smoothing if smoothing is None else smoothing
        self.filter = PoseFilter.of_half_life(smoothing, model.smoothing_passes, model.fps_)
        super().__init__(model)

    def reset(self):
        super().reset()
        self.parts.reset()
        self.filter.reset()
        self._features = self.model.extractor().stream()

    offloads = True  # the network's products leave the interpreter to the sequential part

    def offload(self, frames):
        """The network's poses ``(n, 4K) float64`` of the next sensor frames ``frames (n, C)``
        g, root heading-free (advances the network's feature stream)."""
        return self._root_free(self.model.network_.poses(self._features.steps(frames)))

    def frame_terms(self, frames, offloaded=None):
        """The :class:`GuidedTerms` of the next sensor frames ``frames (n, C)`` g (advances the
        feature streams, not the pools); ``offloaded``: a callable returning their
        :meth:`offload`, called after the matcher's terms (the other thread meanwhile finishes
        the network)."""
        terms = self.parts.frame_terms(frames)
        poses = self.offload(frames) if offloaded is None else offloaded()
        self.parts.set_priors(terms, poses)
        return GuidedTerms(terms, poses)

    def advance(self, terms, i):
        """Frame ``i`` -> pose ``(4K,) float64`` unit quaternions."""
        matched = self._root_free(self.parts.blended(terms.parts, i)[None])[0]
        pose = self._finish(self.filter(mix(matched, terms.poses[i], self.weight)))
        self.parts.follow(pose)
        return pose

    def matchers(self):
        """The matcher's parts (:meth:`~.parts.PartsSynthesizer.matchers`), the trunk first."""
        return self.parts.matchers()

    def _root_free(self, poses):
        """``poses (n, 4K)`` with the root joint's heading removed (in place)."""
        if self.root >= 0:
            columns = slice(4 * self.root, 4 * self.root + 4)
            poses[:, columns] = heading_free(poses[:, columns])
        return poses


def mix(a, b, weight):
    """Joint by joint ``normalize((1 - weight) a + weight b)`` of poses ``(4K,)``, ``b`` first
    flipped into ``a``'s hemisphere."""
    ja, jb = a.reshape(-1, 4), b.reshape(-1, 4)
    sign = np.where(quat.dots(ja, jb) < 0.0, -weight, weight)
    joints = (1.0 - weight) * ja + sign[:, None] * jb
    return (joints / np.sqrt(quat.dots(joints, joints))[:, None]).reshape(-1)
