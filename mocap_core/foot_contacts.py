"""Foot contacts: which foot and toe joints are planted, in a capture and in synthesized motion.

*Planted* (issue 20's definition, the one the labels and the metrics share): a foot or toe joint
within :data:`PLANTED_HEIGHT_M` of its floor and slower than :data:`PLANTED_SPEED_M_S`
horizontally. A joint's *floor* in a capture is the height it stands at when planted, found per
take as a low percentile of its height (:func:`joint_floors`: a capture's floor need not be at
y = 0, nor flat from take to take; the ankle stands some centimetres higher than the toe).

- :func:`planted` labels every frame of a capture (the database's contact labels, the metrics'
  planted frames);
- :class:`ContactSwitch` decides, frame by frame, whether a foot counts as planted from a
  contact probability (the matched database frames' blended labels), with hysteresis so a foot
  does not flicker; :func:`offline_contacts` makes the same decision over a whole take with a
  centred window (it may look ahead) and drops contacts and gaps too short to be steps.
"""

import numpy as np

#: A joint is planted within this height of its floor (m) ...
PLANTED_HEIGHT_M = 0.03
#: ... and slower than this horizontally (m/s).
PLANTED_SPEED_M_S = 0.20
#: A joint's floor: this percentile of its heights over the take.
FLOOR_PERCENTILE = 5.0


def horizontal_speeds(positions, fps):
    """Horizontal (x, z) speed of points ``positions (n, P, 3)`` m at ``fps`` Hz -> ``(n, P)``
    m/s (central differences, one-sided at the ends; zeros for a single frame)."""
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) < 2:
        return np.zeros(positions.shape[:-1])
    velocity = np.gradient(positions[..., [0, 2]], axis=0) * float(fps)
    return np.sqrt(np.sum(velocity * velocity, axis=-1))


def joint_floors(heights):
    """Floor of each point: the :data:`FLOOR_PERCENTILE` percentile of ``heights (n, P)`` m
    over the frames -> ``(P,)`` m."""
    return np.percentile(np.asarray(heights, dtype=np.float64), FLOOR_PERCENTILE, axis=0)


def planted(positions, fps, floors=None):
    """Planted frames of points ``positions (n, P, 3)`` m (Y up) at ``fps`` Hz -> ``(n, P)``
    bool: within :data:`PLANTED_HEIGHT_M` of their ``floors (P,)`` m (None: each point's
    :func:`joint_floors`) and slower than :data:`PLANTED_SPEED_M_S`."""
    positions = np.asarray(positions, dtype=np.float64)
    heights = positions[..., 1]
    floors = joint_floors(heights) if floors is None else np.asarray(floors, dtype=np.float64)
    return ((heights - floors < PLANTED_HEIGHT_M)
            & (horizontal_speeds(positions, fps) < PLANTED_SPEED_M_S))


class ContactSwitch:
    """Causal contact decision of ``feet`` feet with hysteresis: a foot becomes planted when its
    contact probability reaches ``on``, is released when it falls below ``off`` (``off <= on``).
    :meth:`step` takes one frame's probabilities ``(feet,)`` -> ``(feet,) bool``."""

    def __init__(self, feet=2, on=0.5, off=0.5):
        if not 0.0 <= off <= on <= 1.0:
            raise ValueError(f"expected 0 <= off <= on <= 1, got off {off}, on {on}")
        self.on, self.off, self.feet = float(on), float(off), int(feet)
        self.reset()

    def reset(self):
        """Every foot released."""
        self.state = np.zeros(self.feet, dtype=bool)

    def step(self, probabilities):
        """The feet planted this frame, from ``probabilities (feet,)`` in [0, 1]."""
        p = np.asarray(probabilities, dtype=np.float64)
        self.state = np.where(self.state, p >= self.off, p >= self.on)
        return self.state.copy()


def offline_contacts(probabilities, fps, window_s=0.1, threshold=0.5, min_contact_s=0.05,
                     min_gap_s=0.05):
    """Contact decisions over a whole take from per-frame ``probabilities (n, F)`` -> ``(n, F)``
    bool: each foot's probability averaged over a centred window of ``window_s`` s, thresholded
    at ``threshold``, then contacts shorter than ``min_contact_s`` dropped and gaps between
    contacts shorter than ``min_gap_s`` filled."""
    p = np.asarray(probabilities, dtype=np.float64)
    width = max(1, int(round(window_s * fps)) | 1)
    if width > 1 and len(p) > 1:
        kernel = np.ones(width) / width
        padded = np.pad(p, ((width // 2, width // 2), (0, 0)), mode="edge")
        p = np.stack([np.convolve(padded[:, f], kernel, mode="valid") for f in range(p.shape[1])],
                     axis=1)
    contacts = p >= threshold
    for f in range(contacts.shape[1]):
        contacts[:, f] = _fill_runs(contacts[:, f], False, int(round(min_gap_s * fps)))
        contacts[:, f] = _fill_runs(contacts[:, f], True, int(round(min_contact_s * fps)))
    return contacts


def _fill_runs(flags, value, shortest):
    """``flags (n,) bool`` with the inner runs of ``value`` shorter than ``shortest`` frames
    flipped (a run touching either end of the take is kept)."""
    flags = flags.copy()
    if shortest <= 1 or len(flags) < 3:
        return flags
    edges = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    bounds = np.concatenate([[0], edges, [len(flags)]])
    for start, stop in zip(bounds[:-1], bounds[1:]):
        if flags[start] == value and 0 < start and stop < len(flags) and stop - start < shortest:
            flags[start:stop] = not value
    return flags
