"""path-toolkit: planning, refinement, timing and moving-obstacle avoidance for differential-drive robots.

The public API is imported lazily so that ``import toolkit`` stays cheap; heavy
packages (casadi, toppra, cvxpy) load only in the stages that use them.
"""
from __future__ import annotations

from importlib import import_module

__version__ = "0.1.0"

_EXPORTS = {
    "ToolkitError": "errors", "InputError": "errors", "SolveError": "errors",
    "Scenario": "scenario", "Robot": "scenario", "Circle": "scenario", "MovingObstacle": "scenario",
    "ScenarioError": "scenario", "load_scenario": "scenario", "scenario_from_dict": "scenario",
    "save_scenario": "scenario", "certify": "geometry", "certify_motion": "motion", "arcs_from_commands": "motion",
    "MotionCertificate": "motion", "path_length": "geometry",
    "plan": "planning", "PathCost": "planning", "PlanResult": "planning",
    "minimize": "optimizers", "ALGORITHMS": "optimizers",
    "study": "study", "write_study_csv": "study", "random_scenario": "generate",
    "exact_shortest_path": "exact", "refine": "refine",
    "make_profile": "profile", "check_profile": "profile", "write_profile_csv": "profile",
    "read_profile_csv": "profile", "WheelProfile": "profile", "run_avoidance": "avoid.simulator", "plot_avoidance": "avoid.plot",
    "AvoidanceController": "avoid.controller", "AvoidanceSettings": "avoid.types",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'toolkit' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)
