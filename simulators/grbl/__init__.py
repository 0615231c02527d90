"""A Grbl 1.1h controller simulated on a pseudo-terminal.

``GrblSimulator(SimConfig(...)).start()`` returns a pty path that pyserial (or any
sender) opens like a USB-serial port; the controller speaks the Grbl 1.1h
protocol, runs motion through :mod:`cellctl.motion` in simulated time and logs
every executed block (``sim.executed``, optional JSONL). ``cellctl sim grbl``
runs it from the command line; :mod:`simulators.grbl.testing` has a fixture helper.
"""

from simulators.grbl.config import Faults, SimConfig, load_settings_file
from simulators.grbl.controller import GrblController
from simulators.grbl.simulator import GrblSimulator

__all__ = ["GrblSimulator", "SimConfig", "Faults", "GrblController", "load_settings_file"]
