"""mav2d: simulate, control and analyse a planar two-rotor MAV.

The report's cascaded PD controller (guidance, position controller, attitude
controller, control allocation), its bi-rotor dynamics and RK4, exactly and fast.
"""

from .analysis import analyze, leg_metrics
from .animate import save_animation
from .engine import simulate
from .errors import ScenarioError
from .flight import Flight, read_telemetry
from .scenario import Scenario, load_scenario, parse_scenario, seed_scenario

__all__ = [
    "Flight",
    "Scenario",
    "ScenarioError",
    "analyze",
    "leg_metrics",
    "load_scenario",
    "parse_scenario",
    "read_telemetry",
    "save_animation",
    "seed_scenario",
    "simulate",
]
__version__ = "0.1.0"
