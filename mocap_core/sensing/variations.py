"""Variations of the project's simulation, one change at a time: how a model's error depends on
the readings' bandwidth, the strap positions, the noise and the devices' quantization.

The ideal simulation (:mod:`.ideal`) makes choices a real device does not share: its sensor
trajectories are low-passed at :data:`~.physics.LOWPASS_HZ` before they are differentiated, its
sensors sit mid-bone, its devices have the Wii Remote's and Nunchuk's noise and resolution. A
:class:`ReadingVariation` is that simulation with some of those choices changed, and
:data:`VARIATIONS` the ones of the robustness table (``scripts/robustness_study.py``,
docs/robustness.md):

- bandwidth: no low-pass, the second difference taken at 120 Hz (central differences at
  CMU's rate) or at 60 Hz, or by three-point differences at 120 Hz (twice the band again);
- strap position: every sensor moved along its bone to 20, 50 or 85 % of it
  (:func:`~.straps.along_bones`);
- noise: white noise of 0, 0.02 or 0.05 g RMS per axis instead of the devices' 0.01 g;
- quantization: none at all (steps of a millionth of a g), or 8 bits per axis;
- combined: no low-pass and straps at 85 % (a wide-band device near the wrist and the ankle).

A variation is a simulation like those of :mod:`.catalogue`: ``readings(motion, layout, seed,
fps) -> (frames (n, 3S) float32 g, {})`` and ``describe() -> dict``. The layout it is given
(the evaluation's: every mounting moved and turned per seed) is changed only where the variation
says. Numpy (scipy inside the device simulation).
"""

from dataclasses import asdict, dataclass, replace

from .ideal import simulate_readings
from .physics import LOWPASS_HZ, STENCILS
from .straps import along_bones

#: Counts per g of "no quantization" (steps of a millionth of a g).
UNQUANTIZED_COUNTS_PER_G = 1e6


@dataclass(frozen=True)
class ReadingVariation:
    """The ideal simulation with some choices changed (None: the simulation's own).

    ``name``: a short key; ``label``: a few words for the table; ``lowpass_hz``: the zero-phase
    low-pass of the trajectories (Hz; ``"none"``: no low-pass); ``differentiation_fps``: the rate
    the second difference is taken at (Hz); ``stencil``: :data:`~.physics.STENCILS`;
    ``strap_fraction``: every sensor at this fraction of its bone; ``noise_g``: white noise RMS
    per axis (g); ``quantization``: ``"device"`` (the devices' own), ``"none"`` or ``"8bit"``
    (8 significant bits per axis).
    """

    name: str
    label: str
    lowpass_hz: object = None
    differentiation_fps: float = None
    stencil: str = "central"
    strap_fraction: float = None
    noise_g: float = None
    quantization: str = "device"

    def __post_init__(self):
        if self.stencil not in STENCILS:
            raise ValueError(f"stencil must be one of {STENCILS}, got {self.stencil!r}")
        if self.quantization not in ("device", "none", "8bit"):
            raise ValueError(f"quantization must be 'device', 'none' or '8bit', got "
                             f"{self.quantization!r}")

    def placed(self, layout, skeleton):
        """``layout`` with every sensor at ``strap_fraction`` of its bone (as it is if None)."""
        if self.strap_fraction is None:
            return layout
        return along_bones(layout, skeleton, [self.strap_fraction] * len(layout.sensors))

    def devices(self, layout):
        """The :class:`~.accelerometers.DeviceModel` of each sensor of ``layout``, changed."""
        return [self._device(device) for device in layout.device_models()]

    def _device(self, device):
        if self.noise_g is not None:
            device = replace(device, noise_g=(float(self.noise_g),) * 3)
        if self.quantization == "none":
            device = replace(device, counts_per_g=(UNQUANTIZED_COUNTS_PER_G,) * 3,
                             bits=(10, 10, 10))
        elif self.quantization == "8bit":
            device = replace(device, bits=(8, 8, 8))
        return device

    def differentiation(self):
        """The options of :func:`~.ideal.simulate_streams` that say how it differentiates."""
        lowpass = {None: LOWPASS_HZ, "none": None}.get(self.lowpass_hz, self.lowpass_hz)
        return {"lowpass_hz": lowpass, "differentiation_fps": self.differentiation_fps,
                "stencil": self.stencil}

    def readings(self, motion, layout, seed, fps=60.0):
        """``(frames (n, 3S) float32 g, {})`` of ``motion`` through ``layout`` (see the class)."""
        placed = self.placed(layout, motion.skeleton)
        frames = simulate_readings(motion, placed, seed, fps, devices=self.devices(placed),
                                   **self.differentiation())
        return frames, {}

    def describe(self):
        """Every field, by name."""
        return asdict(self)


#: The variations of the robustness table, in its order.
VARIATIONS = (
    ReadingVariation("nolp120", "no low-pass, central differences at 120 Hz",
                     lowpass_hz="none", differentiation_fps=120.0),
    ReadingVariation("nolp60", "no low-pass, central differences at 60 Hz",
                     lowpass_hz="none", differentiation_fps=60.0),
    ReadingVariation("nolp120-3pt", "no low-pass, three-point differences at 120 Hz",
                     lowpass_hz="none", differentiation_fps=120.0, stencil="three_point"),
    ReadingVariation("strap20", "straps at 20 % of the bone", strap_fraction=0.20),
    ReadingVariation("strap50", "straps at 50 % of the bone", strap_fraction=0.50),
    ReadingVariation("strap85", "straps at 85 % of the bone", strap_fraction=0.85),
    ReadingVariation("noise0", "noise 0 g", noise_g=0.0),
    ReadingVariation("noise0.02", "noise 0.02 g", noise_g=0.02),
    ReadingVariation("noise0.05", "noise 0.05 g", noise_g=0.05),
    ReadingVariation("unquantized", "no quantization", quantization="none"),
    ReadingVariation("8bit", "8-bit quantization", quantization="8bit"),
    ReadingVariation("nolp120+strap85", "combined: no low-pass at 120 Hz, straps at 85 %",
                     lowpass_hz="none", differentiation_fps=120.0, strap_fraction=0.85),
)


def variation_named(name):
    """The :data:`VARIATIONS` entry called ``name``; KeyError naming the known ones."""
    for variation in VARIATIONS:
        if variation.name == name:
            return variation
    raise KeyError(f"unknown variation {name!r} (known: "
                   f"{', '.join(v.name for v in VARIATIONS)})")
