"""The sensor input stage: readings brought to the bandwidth the model was trained on.

A model learns from readings of the project's simulation (:mod:`mocap_core.sensing.ideal`), whose
sensor trajectories are low-passed at :data:`~mocap_core.sensing.physics.LOWPASS_HZ` before they
are differentiated. A real accelerometer's readings are not: a Wii Remote reports about 100
times a second and foot strikes and hand impacts reach it as they are, so live readings carry
more high-frequency content than any training reading. The input stage is the one place every
reading passes before a model sees it (live, record, bake, batch, ``synthesize``,
``evaluate``): a causal 2nd-order Butterworth low-pass at ``cutoff_hz`` (the design of the
simulation's filters, :func:`~.features.butterworth_lowpass`), run on the cleaned readings of
each take (started at rest on its first reading) inside the model's feature extraction
(:class:`~.features.FeatureExtractor`'s ``input_stage``). The model's training readings went
through it too, so model and input stage agree by construction; the cutoff is the model's
parameter ``input_lowpass_hz``, stored in its model file with its other parameters.

Frame by frame (:meth:`InputStage.filter`, live and ``--causal``) and for a whole take
(:meth:`InputStage.take`, the offline solve) it is the same recursion, the second computed in
blocks (:func:`~.features.lowpass_take`, within about 1e-15 g). Numpy only.
"""

from .features import Biquad, butterworth_lowpass, lowpass_take
from .params import Param

#: The input stage's cutoff of ``guided`` (Hz), the default model: readings above the
#: simulation's band are attenuated, the band itself passed with little lag (see
#: docs/robustness.md for what it and the training copies measure).
INPUT_LOWPASS_HZ = 12.0
#: The declaration of a model's ``input_lowpass_hz`` parameter.
INPUT_LOWPASS = Param(float, 1.0, 1000.0, optional=True, unit="Hz",
                      help="cutoff of the input stage's causal low-pass of the readings "
                           "(default: none)")


class InputStage:
    """The causal low-pass at ``cutoff_hz`` (Hz, below half of ``fps``) of sensor frames at
    ``fps`` Hz; ``b (3,)``, ``a (3,)`` its coefficients."""

    def __init__(self, cutoff_hz, fps):
        self.cutoff_hz = float(cutoff_hz)
        self.fps = float(fps)
        self.b, self.a = butterworth_lowpass(self.cutoff_hz, self.fps)

    @classmethod
    def of(cls, cutoff_hz, fps):
        """The input stage of a model with ``input_lowpass_hz = cutoff_hz`` at ``fps`` Hz: None
        (readings as they come) for a cutoff of None or at or above the frames' Nyquist rate
        ``fps / 2`` (the frames cannot carry more than that)."""
        if cutoff_hz is None or cutoff_hz >= 0.5 * fps:
            return None
        return cls(cutoff_hz, fps)

    @property
    def key(self):
        """``(cutoff_hz, fps)``: equal keys, equal outputs."""
        return self.cutoff_hz, self.fps

    def filter(self):
        """A new frame-by-frame filter (:class:`~.features.Biquad`, ``run(x (n, C)) -> (n, C)``)
        of one stream, started at rest on its first frame."""
        return Biquad(self.b, self.a)

    def take(self, readings):
        """A whole take's cleaned readings ``(n, C)`` g through the stage: ``(n, C) float64``
        g, what :meth:`filter` gives within rounding."""
        return lowpass_take(self.b, self.a, readings)
