"""The offline solve of a recorded take: every frame's pose from the whole take (numpy only).

Live synthesis (:mod:`.synthesis`) is causal: frame t's pose uses sensor frames up to t and a
filter that lags. A recorded take has its future frames too; the matcher-based methods solve it
as a whole here, looking ahead:

- ``match`` and ``parts``: each part's matched frames are the best paths through its
  candidates over the take (:class:`~.tracks.TrackSearch`), blended, assembled, then smoothed
  by a zero-phase Gaussian (:func:`smooth_poses`, ``SMOOTHING_S`` standard deviation; no lag,
  so the blended rows are shown as they are, without the live matcher's ``lead``);
- ``guided``: its look-ahead network (:class:`~.features.LookaheadExtractor` windows centred on
  the frame, zero-phase features, ``ahead_members`` two-stage networks, the pose of the frame
  itself with the root heading-free) is the prior of the paths (``prior_weight`` per rad of
  mean joint angle), and the output is, joint by joint, the blend ``(1 - w) matched + w
  network`` with the network's weight ``w`` of the joint's body part (:func:`ahead_weights`:
  the forearms the network's alone, the feet and toes mostly the matched frames', the rest
  half and half), smoothed the same way.

The solve is deterministic (the same take gives the same numbers) but not the live output:
``solve_take(..., causal=True)`` (:mod:`mocap_core.solve`) gives that. Speed: the features of
every part come from one input stage and low-pass of the readings
(:func:`~.features.lowpass_take`), the network runs by BLAS
(:meth:`~.learned.PoseNetwork.take_poses`) in a second thread while this one searches every
part's candidates (which need no prior); then this thread computes, from the last, the chunks of
the network that the second has not begun, and solves the paths block after block.
"""

from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np

from .. import quat
from .features import cleaned_readings, lowpass_take
from .numeric import channels_of, columns_of
from .synthesis import single_threaded_blas
from .tracks import TrackSearch

#: Standard deviation (s) of the zero-phase Gaussian smoothing of the output poses.
SMOOTHING_S = 0.025
#: Weight of ``guided``'s look-ahead network in its output (the matched pose's is the rest), by
#: body part (:func:`~mocap_core.sensing.bones.bone_key`), :data:`AHEAD_WEIGHT` for the others.
#: Chosen in cross-validation (folds 0 and 1 of the 5) and on the validation takes: against
#: 0.5 everywhere, body angle 12.16 against 12.38 deg, 11.69 against 11.84, 10.99 against
#: 11.09 (the forearm, sensed with its parent, is what the network sees best; the feet, which
#: carry no sensor, what the leg sensors' matched frames give best).
AHEAD_PART_WEIGHTS = {"forearm": 1.0, "foot": 0.2, "toebase": 0.2}
AHEAD_WEIGHT = 0.5
#: Frames of the look-ahead network computed at a time in the second thread.
NETWORK_CHUNK = 1024


class MatcherTakeSolver:
    """The offline solve of the matcher parts of a model: ``parts`` lists ``(model, joints (j,)
    int64, sensors (s,) int64 or None)`` per part, the trunk first (a
    :class:`~.matching.MotionMatchingModel`, the model's joints it writes, the sensors it reads:
    None, every one); ``n_outputs``: the pose width 4K; ``search``: the
    :class:`~.tracks.TrackSearch`; ``prior_skip``: a joint left out of the prior cost (the
    root), or None."""

    def __init__(self, parts, n_outputs, search=None, prior_skip=None):
        self.parts = parts
        self.n_outputs = n_outputs
        self.search = TrackSearch() if search is None else search
        self.prior_skip = prior_skip

    @classmethod
    def of(cls, model, **options):
        """The solver of a fitted :class:`~.parts.PartsModel` or
        :class:`~.matching.MotionMatchingModel`."""
        if hasattr(model, "part_layout"):
            parts = [(part, joints, sensors) for part, (joints, sensors)
                     in zip([model.body_] + model.limbs_, model.part_layout())]
        else:
            parts = [(model, np.arange(model.n_outputs_ // 4), None)]
        return cls(parts, model.n_outputs_, **options)

    def solve(self, frames, progress=None):
        """``(poses (n, 4K) float64, matched)`` of the sensor frames ``frames (n, C)`` g of
        one take: the matched poses smoothed (:func:`smooth_poses`); ``matched``: one
        :class:`~.tracks.MatchedFrames` per part, the trunk first."""
        poses, matched = self.matched_poses(TakeReadings(frames), progress=progress)
        return smooth_poses(poses, self.parts[0][0].fps_), matched

    def matched_poses(self, readings, prior=None, progress=None):
        """``(poses (n, 4K), matched)`` before smoothing: each part's best paths (through the
        prior ``prior(first, last) -> (last - first, 4K)`` poses, if given), assembled."""
        poses = np.empty((readings.n, self.n_outputs))
        features = [model.project(model.extractor().take_windows(*readings.lowpassed(
            model.extractor(), sensors))) for model, _, sensors in self.parts]
        # every part's searches first: they need no prior, so they run while another thread
        # computes it (guided's look-ahead network)
        found = [self.search.search(model, z) for (model, _, _), z in zip(self.parts, features)]
        matched = []
        for k, ((model, joints, _), z) in enumerate(zip(self.parts, features)):
            columns = columns_of(joints)
            part_prior = None if prior is None else _columns_of_prior(prior, columns)
            prior_columns = columns_of(prior_joints(model, joints != self.prior_skip))
            part_progress = None if progress is None else _scaled(progress, k, len(self.parts))
            poses[:, columns], part_matched = self.search.solve(
                model, z, part_prior, prior_columns, part_progress, found[k])
            matched.append(part_matched)
        return poses, matched


class GuidedTakeSolver:
    """The offline solve of a fitted :class:`~.guided.GuidedModel` (see the module
    docstring)."""

    def __init__(self, model, search=None):
        self.model = model
        self.root = int(model.root_joint_[0])
        self.matcher = MatcherTakeSolver.of(model.parts_, search=search,
                                            prior_skip=self.root if self.root >= 0 else None)

    def solve(self, frames, progress=None):
        """``(poses (n, 4K) float64, matched)`` of the sensor frames ``frames (n, C)`` g of
        one take (``matched``: one :class:`~.tracks.MatchedFrames` per part, trunk first)."""
        readings = TakeReadings(frames)
        extractor = self.model.lookahead_extractor()
        features = extractor.take_frame_features(*readings.lowpassed(extractor))
        chunks = [(start, min(start + NETWORK_CHUNK, readings.n))
                  for start in range(0, readings.n, NETWORK_CHUNK)]
        with ThreadPoolExecutor(1, thread_name_prefix="offline") as worker, \
                single_threaded_blas():
            compute = partial(self._network_poses, extractor, features)
            prior = ChunkedPoses(chunks, [worker.submit(compute, start, stop)
                                          for start, stop in chunks], compute)
            matched_poses, matched = self.matcher.matched_poses(readings, prior, progress)
            ahead = prior.poses(0, readings.n)
        poses = mix_poses(self._root_free(matched_poses), ahead,
                          ahead_weights(self.model.joint_names_))
        return smooth_poses(poses, self.model.fps_), matched

    def _network_poses(self, extractor, features, start, stop):
        """The look-ahead network's poses ``(stop - start, 4K)`` of frames ``start:stop``, root
        heading-free."""
        windows = extractor.take_windows_of(features, start, stop)
        return self._root_free(self.model.ahead_network_.take_poses(windows))

    def _root_free(self, poses):
        """``poses (n, 4K)`` with the root joint's heading removed (in place)."""
        from .guided import heading_free

        if self.root >= 0:
            columns = slice(4 * self.root, 4 * self.root + 4)
            poses[:, columns] = heading_free(poses[:, columns])
        return poses


class TakeReadings:
    """A take's sensor frames ``(n, C)`` g cleaned (:func:`~.features.cleaned_readings`), through
    each reader's input stage (:meth:`~.features.FeatureExtractor.prepared`) and their causal
    low-pass (:func:`~.features.lowpass_take`) by cutoff, computed once for every part and
    network that reads them."""

    def __init__(self, frames):
        self.cleaned = cleaned_readings(frames)
        self.n = len(self.cleaned)
        self._prepared = {}
        self._low = {}

    def lowpassed(self, extractor, sensors=None):
        """``(readings, low)`` ``(n, 3 s)`` of the channels of ``sensors`` (None: every one):
        the readings through ``extractor``'s input stage and their low-pass at its cutoff."""
        stage = None if extractor.input_stage is None else extractor.input_stage.key
        if stage not in self._prepared:
            self._prepared[stage] = extractor.prepared(self.cleaned)
        readings = self._prepared[stage]
        key = (stage, extractor.cutoff_hz, extractor.fps)
        if key not in self._low:
            self._low[key] = lowpass_take(extractor.b, extractor.a, readings)
        low = self._low[key]
        if sensors is None:
            return readings, low
        channels = channels_of(sensors)
        return readings[:, channels], low[:, channels]


class ChunkedPoses:
    """Poses computed chunk by chunk in another thread: ``chunks`` ``[(start, stop)]``, their
    futures ``pending`` and the function ``compute(start, stop) -> (stop - start, 4K)`` they
    run. :meth:`poses` computes the chunks it needs that the other thread has not begun itself
    (the last first, while the other thread goes on from the first), and waits for the rest:
    the same numbers whichever thread computes a chunk."""

    def __init__(self, chunks, pending, compute):
        self.chunks = chunks
        self.pending = pending
        self.compute = compute
        self._done = {}

    def poses(self, first, last):
        """The poses ``(last - first, 4K)`` of frames ``first:last``."""
        needed = [k for k, (start, stop) in enumerate(self.chunks)
                  if start < last and stop > first]
        for k in reversed(needed):
            if k not in self._done and self.pending[k].cancel():
                self._done[k] = self.compute(*self.chunks[k])
        parts = [self._chunk(k)[max(first, self.chunks[k][0]) - self.chunks[k][0]:
                                min(last, self.chunks[k][1]) - self.chunks[k][0]]
                 for k in needed]
        return np.concatenate(parts)

    def _chunk(self, k):
        """Chunk ``k``'s poses, from this thread or the other."""
        return self._done[k] if k in self._done else self.pending[k].result()

    __call__ = poses


def prior_joints(model, kept):
    """The indices of a part model's joints where ``kept (J,) bool``, in the order of their
    names: the prior cost sums their angles in that order, so the database's joint order does
    not change a number."""
    names = np.array(model.joint_names_)
    chosen = np.flatnonzero(kept)
    return chosen[np.argsort(names[chosen], kind="stable")]


def _columns_of_prior(prior, columns):
    """A prior ``(first, last) -> poses`` of the pose-vector ``columns`` only."""
    return lambda first, last: prior(first, last)[:, columns]


def _scaled(progress, k, count):
    """``progress`` of part ``k`` of ``count``: its fraction mapped into the part's share."""
    return lambda fraction: progress((k + fraction) / count)


def ahead_weights(joint_names):
    """The look-ahead network's weight ``(K,)`` in each joint of ``joint_names``
    (:data:`AHEAD_PART_WEIGHTS` by the joint's body part, found by name on any skeleton)."""
    from ..sensing.bones import bone_key

    return np.array([AHEAD_PART_WEIGHTS.get(bone_key(name).part, AHEAD_WEIGHT)
                     for name in joint_names])


def mix_poses(a, b, weight):
    """Joint by joint ``normalize((1 - w) a + w b)`` of poses ``(n, 4K)`` (``weight``: ``w``, a
    number or one per joint ``(K,)``), ``b`` flipped into ``a``'s hemisphere -> ``(n, 4K)
    float64``."""
    ja, jb = a.reshape(len(a), -1, 4), b.reshape(len(b), -1, 4)
    weight = np.asarray(weight, dtype=np.float64)
    signs = np.where(quat.dots(ja, jb) < 0.0, -weight, weight)
    joints = (1.0 - weight)[..., None] * ja + signs[..., None] * jb
    joints /= np.sqrt(quat.dots(joints, joints))[..., None]
    return joints.reshape(a.shape)


def smooth_poses(poses, fps, sigma=SMOOTHING_S):
    """Zero-phase Gaussian smoothing of a take's poses ``(n, 4K)`` (standard deviation
    ``sigma`` s at ``fps`` Hz, ``3 sigma`` each way, the take's ends repeated): every joint made
    continuous along the take first, the weighted sums renormalized -> ``(n, 4K) float64``, each
    joint in the previous frame's hemisphere."""
    joints = quat.make_continuous(np.asarray(poses, dtype=np.float64).reshape(len(poses), -1, 4))
    spread = sigma * fps
    radius = int(np.ceil(3.0 * spread))
    if radius == 0 or len(joints) == 0:
        return joints.reshape(len(poses), -1)
    weights = np.exp(-0.5 * (np.arange(-radius, radius + 1) / spread) ** 2)
    weights /= weights.sum()
    padded = np.concatenate([np.repeat(joints[:1], radius, axis=0), joints,
                             np.repeat(joints[-1:], radius, axis=0)])
    out = np.zeros_like(joints)
    for k, weight in enumerate(weights):
        out += weight * padded[k:k + len(joints)]
    out /= np.sqrt(quat.dots(out, out))[..., None]
    return out.reshape(len(poses), -1)
