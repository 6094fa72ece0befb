"""mav2d: simulate, control and analyse a planar two-rotor MAV.

The report's cascaded PD controller (guidance, position controller, attitude
controller, control allocation), its bi-rotor dynamics and RK4, exactly and fast.
"""

from .batch import BatchResult, read_table, simulate_batch
from .engine import simulate
from .errors import ScenarioError
from .flight import Flight, read_telemetry
from .scenario import Scenario, load_scenario, parse_scenario, seed_scenario

__all__ = [
    "BatchResult",
    "Flight",
    "Scenario",
    "ScenarioError",
    "load_scenario",
    "parse_scenario",
    "read_table",
    "read_telemetry",
    "seed_scenario",
    "simulate",
    "simulate_batch",
]
__version__ = "0.1.0"
