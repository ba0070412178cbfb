"""Sensor input: Wii Remote + Nunchuk over hidapi, replayed and simulated sources, recording,
HID captures and the sensor-to-body assignment.

- :mod:`.hid_transport`: discovery (vendor 057E, products 0306/0330), opening, checked I/O, the
  platform hints (:data:`~.hid_transport.LINUX_HELP`).
- :mod:`.wiimote`: the protocol (report bytes, calibration) and one remote's state machine.
- :mod:`.reader`: :class:`WiimoteReader`, up to four remotes, one thread each.
- :mod:`.sources`: :class:`SensorSource` and its implementations.
- :mod:`.recording`, :mod:`.capture`, :mod:`.assignment`.

hidapi itself is imported only when a reader first enumerates.
"""

from .assignment import SensorAssignment
from .reader import WiimoteReader
from .recording import Recorder, record
from .sources import Frame, ReplaySource, SensorSource, SensorStatus, SimulatedSource, WiiSource

__all__ = ["Frame", "Recorder", "ReplaySource", "SensorAssignment", "SensorSource",
           "SensorStatus", "SimulatedSource", "WiiSource", "WiimoteReader", "record"]
