"""The figures of a live session, over a window of ticks: how often the rig was shown a new
pose, how long a tick took, and what became of the frames that arrived between two ticks."""

from collections import deque

#: Ticks over which the tick time is averaged.
TICK_WINDOW = 60
#: Longest span of shown frames the frame rate is measured over, s.
RATE_WINDOW_S = 2.0
#: Shortest span of shown frames that gives a frame rate (shorter ones give None), s.
MIN_RATE_SPAN_S = 0.5


class LiveStats:
    """What a live panel shows, over a window of ticks.

    ``rate_hz``: poses shown per second over the last :data:`RATE_WINDOW_S` s (None until they
    span :data:`MIN_RATE_SPAN_S` s): the host's redraw rate when it redraws slower than the
    sensors' frames come; ``tick_ms`` / ``tick_max_ms``: mean and longest time from picking up
    a frame to the pose written over the last :data:`TICK_WINDOW` ticks that showed one (ms);
    ``frames_shown``, ``frames_skipped`` (newer frames arrived before the older were shown:
    never shown, still recorded), ``frames_stepped`` (of the skipped ones, those synthesized
    unseen so the root's travel counts them: a model with root motion) and ``frames_waiting`` (dropped
    because a sensor had no reading yet).
    """

    def __init__(self):
        self.frames_shown = 0
        self.frames_skipped = 0
        self.frames_waiting = 0
        self.frames_stepped = 0
        self._shown_at = deque()
        self._ticks = deque(maxlen=TICK_WINDOW)

    def count(self, started, now):
        """One tick that showed a frame: picked up at ``started``, written at ``now`` (s)."""
        self.frames_shown += 1
        self._ticks.append(now - started)
        self._shown_at.append(now)
        while now - self._shown_at[0] > RATE_WINDOW_S:
            self._shown_at.popleft()

    @property
    def frames_seen(self):
        """Every frame the session saw arrive: shown, skipped or waiting."""
        return self.frames_shown + self.frames_skipped + self.frames_waiting

    @property
    def rate_hz(self):
        span = self._shown_at[-1] - self._shown_at[0] if self._shown_at else 0.0
        return (len(self._shown_at) - 1) / span if span >= MIN_RATE_SPAN_S else None

    @property
    def tick_ms(self):
        return 1000.0 * sum(self._ticks) / len(self._ticks) if self._ticks else None

    @property
    def tick_max_ms(self):
        return 1000.0 * max(self._ticks) if self._ticks else None
