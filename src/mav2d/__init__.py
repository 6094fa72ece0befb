"""mav2d: simulate, control and analyse a planar two-rotor MAV.

The report's cascaded PD controller (guidance, position controller, attitude
controller, control allocation), its bi-rotor dynamics and RK4, exactly and fast.
"""

from .analysis import analyze, leg_metrics
from .animate import save_animation
from .batch import BatchResult, read_table, simulate_batch
from .engine import simulate
from .errors import ScenarioError
from .flight import Flight, read_telemetry
from .planning import Plan, PlanningError, plan, plan_and_fly
from .scenario import Scenario, load_scenario, parse_scenario, seed_scenario
from .world import World, random_world

__all__ = [
    "BatchResult",
    "Flight",
    "Plan",
    "PlanningError",
    "Scenario",
    "ScenarioError",
    "World",
    "analyze",
    "leg_metrics",
    "load_scenario",
    "parse_scenario",
    "plan",
    "plan_and_fly",
    "random_world",
    "read_table",
    "read_telemetry",
    "save_animation",
    "seed_scenario",
    "simulate",
    "simulate_batch",
]
__version__ = "0.1.0"
