"""The simulator: a simulated ArduSub autopilot with BlueROV2-class dynamics.

* :mod:`drivers.sim.dynamics` — 4-DOF vehicle dynamics and the true state.
* :mod:`drivers.sim.autopilot` — :class:`SimulatedAutopilot`, MAVLink over UDP.
* :mod:`drivers.sim.lockstep` — :class:`Lockstep`, autopilot + driver on one SimClock.
"""

from .autopilot import AutopilotParams, SimulatedAutopilot
from .dynamics import DynamicsParams, VehicleDynamics, VehicleState, Wrench
from .lockstep import Lockstep

__all__ = ["AutopilotParams", "DynamicsParams", "Lockstep", "SimulatedAutopilot", "VehicleDynamics",
           "VehicleState", "Wrench"]
