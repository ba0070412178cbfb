"""Accelerometer device models: what the host receives from a Wii Remote and a Nunchuk.

A :class:`DeviceModel` describes range, resolution, noise, band limit, sample rate, timing jitter
and packet loss; :mod:`.ideal` runs mocap through it and :mod:`.layout` names the device of
each sensor. Numpy only.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DeviceModel:
    """An accelerometer as the host sees it.

    ``range_g``: saturation, +-g; ``counts_per_g`` (3,): converter counts per g per axis;
    ``bits`` (3,): significant bits per axis of the 10-bit counts (an axis with fewer bits has its
    low bits never sent: its step is ``2 ** (10 - bits)`` counts); ``noise_g`` (3,): white noise
    RMS per axis, g; ``bandwidth_hz``: causal 2nd-order low-pass of the sensor; ``rate_hz``:
    nominal sample rate; ``jitter_s``: RMS jitter of the sample times, s; ``drop_probability``:
    chance that a sample (packet) is lost; ``gain`` (3,) and ``bias_g`` (3,) g: what is left of
    the factory calibration's error, the reading being ``gain * true + bias_g`` before noise
    (the nominal devices: 1 and 0).
    """

    name: str
    range_g: float
    counts_per_g: tuple
    bits: tuple
    noise_g: tuple
    bandwidth_hz: float = 30.0
    rate_hz: float = 100.0
    jitter_s: float = 0.002
    drop_probability: float = 0.02
    gain: tuple = (1.0, 1.0, 1.0)
    bias_g: tuple = (0.0, 0.0, 0.0)

    def miscalibrated(self, values):
        """``values (m, 3)`` g as this device's calibration error turns them: ``gain * values +
        bias_g`` (unchanged, bit for bit, for the nominal gain 1 and bias 0)."""
        if self.gain == (1.0, 1.0, 1.0) and self.bias_g == (0.0, 0.0, 0.0):
            return values
        return values * np.asarray(self.gain) + np.asarray(self.bias_g)

    def step_counts(self):
        """Quantization step per axis in counts, ``(3,)``: ``2 ** (10 - bits)``."""
        return 2.0 ** (10 - np.asarray(self.bits, dtype=np.float64))

    def step_g(self):
        """Quantization step per axis, ``(3,)`` g: ``step_counts / counts_per_g``."""
        return self.step_counts() / np.asarray(self.counts_per_g, dtype=np.float64)

    def digitize(self, values):
        """Clip ``values (m, 3)`` g at the range and quantize to the steps: ``(m, 3)`` float64 g.

        The clip limit is the largest step multiple within ``range_g``, so no output exceeds it.
        """
        counts_per_g = np.asarray(self.counts_per_g, dtype=np.float64)
        step = self.step_counts()
        top = np.floor(self.range_g * counts_per_g / step + 1e-9)
        steps = np.round(np.asarray(values, dtype=np.float64) * counts_per_g / step)
        g = np.clip(steps, -top, top) * step / counts_per_g
        return np.clip(g, -self.range_g, self.range_g)


#: Wii Remote (ADXL330): +-3 g, about 105 counts per g (EEPROM calibration: zero 0x209,
#: 1 g 0x273), 10-bit X, 9-bit Y and Z (their LSB is never sent), about 100 reports/s.
WIIMOTE = DeviceModel(
    name="wiimote",
    range_g=3.0,
    counts_per_g=(105.0, 105.0, 105.0),
    bits=(10, 9, 9),
    noise_g=(0.01, 0.01, 0.012),
)

#: Nunchuk (LIS3L02AL class): +-2 g, 10 bits on every axis, about 200 counts per g, read in the
#: same reports as its Wii Remote.
NUNCHUK = DeviceModel(
    name="nunchuk",
    range_g=2.0,
    counts_per_g=(200.0, 200.0, 200.0),
    bits=(10, 10, 10),
    noise_g=(0.01, 0.01, 0.01),
)

DEVICES = {WIIMOTE.name: WIIMOTE, NUNCHUK.name: NUNCHUK}
