"""The simulations by name: which one made a database's readings, and which one reads a test.

- ``ideal``: the project's own simulation (:func:`.ideal.simulate_readings`), what
  ``build-db`` (and so the demo and the add-on's training), ``simulate``, the simulated source
  and ``evaluate`` use by default;
- ``randomized``: :class:`.randomized.RandomizedSimulation`, every take through another
  body, strapping and set of devices (``build-db --simulation randomized``); on the validation
  takes it did not beat ``ideal`` on either test simulation (README, "Measured: another
  simulator"), so it is not the default;
- ``other``: :class:`.other.OtherSimulation`, another plausible simulation that no
  training uses, for testing (``evaluate --simulation other``).

Every simulation has ``name``, ``readings(motion, layout, seed, fps) -> (frames (n, 3S) float32
g, details dict)`` and ``describe() -> dict`` (``{"name": ...}`` and its settings), which a
database's metadata keeps (``metadata["simulation"]["simulator"]``) and
:func:`simulation_from_metadata` reads back.
"""

from ..errors import MocapError

#: Every simulation's name.
SIMULATIONS = ("ideal", "randomized", "other")
#: The simulations a training database may be built with (never ``other``: it tests).
TRAINING_SIMULATIONS = ("ideal", "randomized")
#: What ``build-db`` uses unless told otherwise.
DEFAULT_TRAINING_SIMULATION = "ideal"


def simulation_named(name, ranges=None):
    """The simulation called ``name`` (:data:`SIMULATIONS`); ``ranges``: the
    :class:`~.randomized.Ranges` of ``randomized`` (None: the defaults)."""
    if name == "ideal":
        from .ideal import IdealSimulation

        return IdealSimulation()
    if name == "randomized":
        from .randomized import RandomizedSimulation

        return RandomizedSimulation(ranges)
    if name == "other":
        from .other import OtherSimulation

        return OtherSimulation()
    raise MocapError(f"unknown simulation {name!r} (known: {', '.join(SIMULATIONS)})")


def simulation_from_metadata(document, source="the database"):
    """The simulation a database's ``metadata["simulation"]["simulator"]`` describes (a
    database without it was built by the ideal simulation); MocapError naming ``source``."""
    if document is None:
        return simulation_named("ideal")
    if not isinstance(document, dict) or document.get("name") not in TRAINING_SIMULATIONS:
        raise MocapError(f"{source}: metadata 'simulation.simulator' does not describe a "
                         f"training simulation ({', '.join(TRAINING_SIMULATIONS)})")
    if document["name"] == "randomized":
        from .randomized import Ranges

        return simulation_named("randomized", Ranges.from_dict(document.get("ranges", {}),
                                                                source))
    return simulation_named(document["name"])
