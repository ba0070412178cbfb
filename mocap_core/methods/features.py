"""Sensor features that carry what accelerometers measure: segment tilt, dynamics, short history.

An accelerometer strapped to a segment reads the specific force in its own frame: gravity's
direction (the segment's tilt, slowly varying) plus the segment's own acceleration (fast). Heading
is unobservable. The readings first go through the model's input stage (:mod:`.input_stage`: a
causal low-pass that brings them to the bandwidth the model was trained on; none if the model
has none). Per sensor and frame the features are

- ``tilt = g_lp / |g_lp|`` (3 numbers): the direction of the causally low-passed reading
  ``g_lp`` (2nd-order Butterworth, ``cutoff_hz`` ~3 Hz), i.e. gravity in the sensor frame;
- ``dynamic = (c - g_lp) * dynamic_scale`` (3 numbers, g): what the low-pass removed;
- optionally ``raw = (c - channel_mean) / channel_scale * raw_scale`` (3 numbers): the reading
  itself, standardized with the database's per-channel statistics (``raw_scale > 0``);

and the feature *window* of frame t concatenates the per-frame features of the frames
``t, t - s, ..., t - (m - 1) s`` (the current frame first; ``s`` the stride and ``m - 1`` times
it the window's span, both given in seconds and rounded to frames by :func:`window_frames`), so
it only looks back (causal). Before a take's first frame the window repeats that first frame,
and every take starts its filter at rest on its first reading, so windows and filters never
cross take boundaries.

:meth:`FeatureExtractor.transform` is the offline, whole-array version;
:meth:`FeatureExtractor.stream` gives a :class:`FeatureStream` whose ``step`` returns, frame by
frame, exactly the same numbers (both run the same recursion). Numpy only.
"""

import numpy as np

from .numeric import frames_of


def window_frames(window, stride, fps):
    """``(entries, stride in frames)`` of a causal window spanning ``window`` seconds with
    entries ``stride`` seconds apart, at ``fps`` Hz: the stride is at least one frame, and the
    entries cover the span to the nearest stride (the current frame alone for a span of 0)."""
    stride_frames = max(1, frames_of(stride, fps))
    return 1 + frames_of(window, fps / stride_frames), stride_frames


def butterworth_lowpass(cutoff_hz, fps):
    """2nd-order Butterworth low-pass by the bilinear transform (cutoff pre-warped).

    ``cutoff_hz`` in Hz, ``fps`` the sampling rate in Hz (cutoff below ``fps / 2``). Returns
    ``(b (3,), a (3,))`` float64 with ``a[0] == 1``, unit gain at DC, the same coefficients as
    ``scipy.signal.butter(2, cutoff_hz, fs=fps)``.
    """
    if not 0.0 < cutoff_hz < fps / 2.0:
        raise ValueError(f"cutoff_hz must lie in (0, fps/2) = (0, {fps / 2.0}), got {cutoff_hz}")
    k = np.tan(np.pi * cutoff_hz / fps)
    norm = 1.0 / (1.0 + np.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - np.sqrt(2.0) * k + k * k) * norm])
    return b, a


class FeatureExtractor:
    """Tilt / dynamic features over a short causal window, offline and streaming.

    ``fps``: frame rate of the sensor frames (Hz); ``cutoff_hz``: low-pass cutoff separating tilt
    from dynamics (Hz); ``dynamic_scale``: weight of the dynamic residual (per g) against the
    unit tilt vector; ``raw_scale``: weight of the standardized reading (0: left out), which needs
    ``channel_mean`` and ``channel_scale`` ``(3 S,)`` g (the model's standardization);
    ``window``: span of the feature window, s (>= 0); ``stride``: time between its entries, s;
    :func:`window_frames` turns them into ``entries`` and ``stride_frames`` at ``fps``;
    ``input_stage``: the model's :class:`~.input_stage.InputStage` the cleaned readings go
    through before any feature (None: none), so every feature below reads its output.
    Features of one frame: ``6 S`` numbers for S sensors (all tilts, then all dynamics), ``9 S``
    with the raw part (then the standardized readings); a window: ``entries`` of those, current
    frame first.
    """

    def __init__(self, fps, cutoff_hz=3.0, dynamic_scale=1.0, window=0.1, stride=1 / 30,
                 raw_scale=0.0, channel_mean=None, channel_scale=None, input_stage=None):
        if not (window >= 0 and stride > 0):
            raise ValueError(f"window must be >= 0 s and stride > 0 s, got {window} and "
                             f"{stride}")
        if raw_scale and (channel_mean is None or channel_scale is None):
            raise ValueError("raw_scale > 0 needs channel_mean and channel_scale")
        self.fps = float(fps)
        self.cutoff_hz = float(cutoff_hz)
        self.dynamic_scale = float(dynamic_scale)
        self.entries, self.stride_frames = window_frames(window, stride, self.fps)
        self.raw_scale = float(raw_scale)
        self.channel_mean = None if channel_mean is None else np.asarray(channel_mean, float)
        self.channel_scale = None if channel_scale is None else np.asarray(channel_scale, float)
        self.b, self.a = butterworth_lowpass(self.cutoff_hz, self.fps)
        self.input_stage = input_stage

    def n_features(self, n_channels):
        """Length of a feature window for ``n_channels`` (= 3 S) sensor channels."""
        return self.entries * (3 if self.raw_scale else 2) * n_channels

    def frame_features(self, c, takes=None):
        """Per-frame features ``(n, 6 S or 9 S) float64`` of ``c (n, 3 S)`` g, filter restarted
        at each take.

        ``takes (n,)`` int take ids (frames of one take contiguous), ``None`` for one take.
        """
        c = _as_frames(c)
        out = np.empty((c.shape[0], self.n_features(c.shape[1]) // self.entries))
        for start, stop in take_ranges(c.shape[0], takes):
            cleaned, low = self.filter_state().steps(c[start:stop])
            out[start:stop] = self.features_of(cleaned, low)
        return out

    def transform(self, c, takes=None):
        """Feature windows ``(n, n_features(3 S)) float64`` of ``c (n, 3 S)`` g, per take.

        Row t concatenates the frame features of ``t, t - stride, ...``, clamped at the start of
        t's take; equals :meth:`FeatureStream.step` called on each take's frames in turn.
        """
        frames = self.frame_features(c, takes)
        rows = window_rows(len(frames), takes, self.entries, self.stride_frames)
        return frames[rows].reshape(len(frames), -1)

    def filter_state(self):
        """A new :class:`FilterState` of one take's frames: cleaned, through the input stage,
        low-passed at ``cutoff_hz``."""
        return FilterState(self.b, self.a, self.input_stage)

    def prepared(self, cleaned):
        """A whole take's cleaned readings ``(n, C)`` g through the input stage (as they are
        without one) by :func:`lowpass_take`: what :class:`FilterState` gives, within
        rounding."""
        return cleaned if self.input_stage is None else self.input_stage.take(cleaned)

    def stream(self):
        """A new streaming extractor (:class:`FeatureStream`) with this extractor's parameters."""
        return FeatureStream(self)

    def take_windows(self, cleaned, low):
        """The feature windows ``(n, n_features(3 S)) float64`` of one whole take from its
        cleaned readings through the input stage (:meth:`prepared`) and their causal low-pass
        ``(n, 3 S)`` (:func:`lowpass_take`): what :meth:`transform` gives, within rounding (the
        offline solve's features)."""
        frames = self.features_of(cleaned, low)
        rows = window_rows(len(frames), None, self.entries, self.stride_frames)
        return frames[rows].reshape(len(frames), -1)

    def features_of(self, c, g_lp):
        """Frame features ``(n, 6 S or 9 S)`` of readings ``c (n, 3 S)`` and their low-passed
        ``g_lp (n, 3 S)``, row by row (a row gets the same numbers alone or in a batch)."""
        g = g_lp.reshape(len(g_lp), -1, 3)
        norm = np.maximum(np.sqrt(np.add.reduce(g * g, axis=-1)), 1e-6)
        parts = [(g / norm[..., None]).reshape(len(g_lp), -1), (c - g_lp) * self.dynamic_scale]
        if self.raw_scale:
            parts.append((c - self.channel_mean) / self.channel_scale * self.raw_scale)
        return np.concatenate(parts, axis=1)


class LookaheadExtractor(FeatureExtractor):
    """The features of a window centred on the frame, for a whole recorded take (``guided``'s
    look-ahead network): the frame features of :class:`FeatureExtractor` from the zero-phase
    low-pass (the causal one run forward, then backward over the take), at the frames
    ``t - reach, ..., t, ..., t + reach``, ``stride`` seconds apart (``reach`` rounded to whole
    strides), clamped at the take's ends. ``window`` is ``2 reach``; no streaming."""

    def __init__(self, fps, reach=16 / 60, stride=4 / 60, **features):
        super().__init__(fps, window=2.0 * reach, stride=stride, **features)
        self.reach_entries = (self.entries - 1) // 2
        self.entries = 2 * self.reach_entries + 1
        self.offsets = self.stride_frames * np.arange(-self.reach_entries,
                                                      self.reach_entries + 1)

    def transform(self, c, takes=None):
        """Feature windows ``(n, n_features(3 S)) float64`` of ``c (n, 3 S)`` g, take by take."""
        c = _as_frames(c)
        out = np.empty((len(c), self.n_features(c.shape[1])))
        for start, stop in take_ranges(len(c), takes):
            readings = self.prepared(cleaned_readings(c[start:stop]))
            out[start:stop] = self.take_windows(readings, lowpass_take(self.b, self.a, readings))
        return out

    def take_windows(self, cleaned, low):
        """The centred windows ``(n, n_features(3 S)) float64`` of one whole take from its
        cleaned readings and their causal low-pass ``(n, 3 S)``."""
        return self.take_windows_of(self.take_frame_features(cleaned, low), 0, len(cleaned))

    def take_frame_features(self, cleaned, low):
        """The frame features ``(n, 6 S or 9 S)`` of one whole take from the zero-phase low-pass
        (``low``, the causal one, run backward over the take)."""
        return self.features_of(cleaned, lowpass_take(self.b, self.a, low[::-1])[::-1])

    def take_windows_of(self, frames, start, stop):
        """The centred windows ``(stop - start, n_features(3 S)) float64`` of frames
        ``start:stop`` of a take whose frame features are ``frames (n, F)``."""
        rows = np.clip(np.arange(start, stop)[:, None] + self.offsets, 0, len(frames) - 1)
        return frames[rows].reshape(stop - start, -1)


#: Frames per matrix product of :func:`lowpass_take`.
LOWPASS_BLOCK = 64


def lowpass_take(b, a, x):
    """The causal second-order low-pass ``(b (3,), a (3,))`` of a whole take ``x (n, C)``
    (finite), started at rest on ``x[0]`` as :class:`FilterState` is: the same recursion
    computed :data:`LOWPASS_BLOCK` frames at a time by matrix products (the block's impulse
    response and the free response of the state it starts in), so the same numbers within
    rounding (about 1e-15 g) at a tenth of the frame loop's cost -> ``(n, C) float64``."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) == 0:
        return x.copy()
    impulse, free, carry, carry_input = _lowpass_blocks(tuple(b), tuple(a), LOWPASS_BLOCK)
    state = np.stack([(b[1] + b[2] - a[1] - a[2]) * x[0], (b[2] - a[2]) * x[0]])
    out = np.empty_like(x)
    for start in range(0, len(x), LOWPASS_BLOCK):
        block = x[start:start + LOWPASS_BLOCK]
        m = len(block)
        out[start:start + m] = impulse[:m, :m] @ block + free[:m] @ state
        state = carry @ state + carry_input @ block if m == LOWPASS_BLOCK else state
    return out


def _lowpass_blocks(b, a, size):
    """The matrices of :func:`lowpass_take` for blocks of ``size`` frames: ``impulse (size,
    size)`` (output of each input), ``free (size, 2)`` (output of the starting state), and the
    state after the block, ``carry (2, 2)`` times the starting state plus ``carry_input (2,
    size)`` times the inputs. The filter in state-space form: ``y = b0 x + s0``, ``s' = A s + B
    x`` with ``A = [[-a1, 1], [-a2, 0]]``, ``B = (b1 - a1 b0, b2 - a2 b0)``."""
    transition = np.array([[-a[1], 1.0], [-a[2], 0.0]])
    gain = np.array([b[1] - a[1] * b[0], b[2] - a[2] * b[0]])
    powers = [np.eye(2)]
    for _ in range(size):
        powers.append(transition @ powers[-1])
    response = np.array([b[0]] + [(powers[k - 1] @ gain)[0] for k in range(1, size)])
    lag = np.arange(size)[:, None] - np.arange(size)[None, :]
    impulse = np.where(lag >= 0, response[np.maximum(lag, 0)], 0.0)
    free = np.array([powers[k][0] for k in range(size)])
    carry_input = np.stack([powers[size - 1 - k] @ gain for k in range(size)], axis=1)
    return impulse, free, powers[size], carry_input


def cleaned_readings(c, last=None):
    """``c (n, C)`` float64 with each non-finite value replaced by its channel's previous
    finite one (``last (C,)`` before the first row; 0 g before any)."""
    x = np.asarray(c, dtype=np.float64)
    finite = np.isfinite(x)
    if finite.all():
        return x
    last = np.zeros(x.shape[1]) if last is None else last
    filled = np.concatenate([last[None, :], x])
    seen = np.concatenate([np.ones((1, x.shape[1]), dtype=bool), finite])
    source = np.maximum.accumulate(np.where(seen, np.arange(len(filled))[:, None], 0), axis=0)
    return np.take_along_axis(filled, source, axis=0)[1:]


class Biquad:
    """A causal second-order filter ``(b (3,), a (3,))`` over frames of any number of channels
    (direct form II transposed), started at rest on its first input; frame by frame or a block
    at a time, the same numbers (one recursion)."""

    def __init__(self, b, a):
        self.b = b
        self.a = a
        self.z = None

    def run(self, x):
        """The filter's output ``(n, C) float64`` of the next inputs ``x (n, C)`` float64."""
        if len(x) == 0:
            return x.copy()
        b, a = self.b, self.a
        if self.z is None:
            self.z = ((b[1] + b[2] - a[1] - a[2]) * x[0], (b[2] - a[2]) * x[0])
        z0, z1 = self.z
        by0, by1, by2 = b[0] * x, b[1] * x, b[2] * x
        out = np.empty_like(x)
        for t in range(len(x)):
            y = by0[t] + z0
            z0 = by1[t] - a[1] * y + z1
            z1 = by2[t] - a[2] * y
            out[t] = y
        self.z = (z0, z1)
        return out


class FilterState:
    """The causal filters of one sensor frame stream, all channels: the readings cleaned, through
    the ``input_stage`` (:class:`~.input_stage.InputStage`, None: none), and low-passed ``(b,
    a)``.

    Non-finite readings (a sensor not heard from yet) are replaced by the channel's previous
    finite reading (0 g before the first). The first reading starts each filter at rest on it.
    """

    def __init__(self, b, a, input_stage=None):
        self.low = Biquad(b, a)
        self.input = None if input_stage is None else input_stage.filter()
        self.last = None

    def steps(self, c):
        """``(readings (n, C), low-passed (n, C))`` float64 g of the next readings ``c (n, C)``
        g: ``readings`` cleaned and through the input stage; ``self.last`` is the last cleaned
        reading."""
        x = self._cleaned(np.asarray(c, dtype=np.float64))
        if self.input is not None:
            x = self.input.run(x)
        return x, self.low.run(x)

    def _cleaned(self, x):
        """``x (n, C)`` cleaned (:func:`cleaned_readings`, ``self.last`` before the first
        row); remembers its last row."""
        x = cleaned_readings(x, self.last)
        if len(x):
            self.last = x[-1].copy()
        return x


class FeatureStream:
    """Frame-by-frame feature windows; ``step`` gives row by row what ``transform`` gives."""

    def __init__(self, extractor):
        self.extractor = extractor
        self.reset()

    def reset(self):
        """Forget the history: the next frame starts a new take."""
        self._filter = self.extractor.filter_state()
        self._window = WindowBuffer(self.extractor.entries, self.extractor.stride_frames)

    def step(self, c):
        """Feature window ``(n_features(3 S),) float64`` of the newest reading ``c (3 S,)`` g."""
        return self.steps(np.asarray(c)[None, :])[0]

    def steps(self, frames):
        """Feature windows ``(n, n_features(3 S)) float64`` of the next readings ``frames (n, 3
        S)`` g: row by row what :meth:`step` gives for each in turn."""
        cleaned, low = self._filter.steps(frames)
        return self._window.push_many(self.extractor.features_of(cleaned, low))


class WindowBuffer:
    """The streaming form of :func:`window_rows`: push frames, get the windows of the newest.

    ``window`` entries ``stride`` frames apart, newest first; before the first pushed frame the
    window repeats it (as :func:`window_rows` clamps at a take's start).
    """

    def __init__(self, window, stride):
        self.window = int(window)
        self.stride = int(stride)
        self._length = (self.window - 1) * self.stride + 1
        self._offsets = self.stride * np.arange(self.window)
        self._recent = None

    def push(self, frame):
        """Add ``frame (F,)``; returns the window ``(window * F,)`` float64, newest first."""
        return self.push_many(np.asarray(frame)[None, :])[0]

    def push_many(self, frames):
        """Add ``frames (n, F)`` in order; returns the window of each ``(n, window * F)``
        float64, as :meth:`push` on each in turn."""
        frames = np.asarray(frames, dtype=np.float64)
        if len(frames) == 0:
            return np.empty((0, self.window * frames.shape[1]))
        if self._recent is None:
            self._recent = np.repeat(frames[:1], self._length - 1, axis=0)
        history = np.concatenate([self._recent, frames])
        newest = self._length - 1 + np.arange(len(frames))
        windows = history[newest[:, None] - self._offsets[None, :]].reshape(len(frames), -1)
        self._recent = history[len(history) - (self._length - 1):]
        return windows


def window_rows(n, takes, window, stride):
    """Frame indices ``(n, window) int64`` of each frame's causal window: row t holds
    ``t, t - stride, ..., t - (window - 1) stride``, clamped at the first frame of t's take
    (``takes (n,)`` ids, ``None``: one take)."""
    rows = np.empty((n, int(window)), dtype=np.int64)
    lags = int(stride) * np.arange(int(window))
    for start, stop in take_ranges(n, takes):
        t = np.arange(start, stop)
        rows[start:stop] = np.maximum(t[:, None] - lags[None, :], start)
    return rows


def _as_frames(c):
    """``c`` as a 2-D ``(n, C)`` float64 array, or ValueError."""
    c = np.asarray(c, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"expected sensor frames (n, C), got shape {c.shape}")
    return c


def take_ranges(n, takes):
    """``[(start, stop), ...]``: the runs of equal ids in ``takes (n,)`` (one run if None)."""
    if takes is None:
        return [(0, n)] if n else []
    takes = np.asarray(takes).reshape(-1)
    if takes.shape[0] != n:
        raise ValueError(f"takes has {takes.shape[0]} entries for {n} frames")
    bounds = np.flatnonzero(takes[1:] != takes[:-1]) + 1
    edges = np.concatenate([[0], bounds, [n]])
    return [(int(s), int(e)) for s, e in zip(edges[:-1], edges[1:])]
