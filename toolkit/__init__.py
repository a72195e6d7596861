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
    "scenario_to_dict": "scenario", "save_scenario": "scenario",
    "bundled_path": "bundled", "bundled_names": "bundled", "resolve_scenario": "bundled",
    "certify": "geometry", "Certificate": "geometry", "path_length": "geometry",
    "discrete_curvature": "geometry", "spline_paths": "paths", "samples_per_interval": "paths",
    "winding_signatures": "homotopy",
    "certify_motion": "motion", "arcs_from_commands": "motion", "MotionCertificate": "motion",
    "plan": "planning", "PathCost": "planning", "PlanResult": "planning",
    "minimize": "optimizers", "ALGORITHMS": "optimizers", "get_optimizer": "optimizers",
    "study": "studies", "write_study_csv": "studies", "STUDY_COLUMNS": "studies", "OPTIMAL_CLASS_TOL": "studies",
    "random_scenario": "generate",
    "exact_shortest_path": "exact", "ExactPath": "exact", "Arc": "exact", "Segment": "exact",
    "UnreachableError": "exact", "refine": "refinement", "PipelineSettings": "pipeline",
    "smooth_path": "timing", "toppra_time_law": "timing", "TimingError": "timing",
    "fit_reference": "reference", "NotMonotoneError": "reference",
    "make_profile": "profile", "certify_executed": "profile", "check_profile": "profile", "write_profile_csv": "profile",
    "read_profile_csv": "profile", "WheelProfile": "profile",
    "run_avoidance": "avoid.simulator", "nominal_trajectory": "avoid.nominal", "random_encounter": "avoid.study",
    "AvoidanceController": "avoid.controller", "AvoidanceSettings": "avoid.types",
    "run_encounters": "avoid.study", "encounter_table": "avoid.study", "STUDY_STRATEGIES": "avoid.study",
    "ReplanNLP": "avoid.replan", "DirectNLP": "avoid.replan", "bspline2": "avoid.replan",
    "draw_scenario": "plot", "draw_grid": "plot", "plot_paths": "plot", "plot_convergence": "plot",
    "plot_wheel_profile": "plot",
    "plot_avoidance": "avoid.plot", "plot_snapshots": "avoid.plot",
    "avoidance_animation": "avoid.animate", "write_animation": "avoid.animate",
}

# polygons and maps (issue 13)
_EXPORTS.update({
    "Polygon": "polygons", "PolygonSet": "polygons", "certify_polygons": "polygons",
    "polygon_penetration": "polygons", "OccupancyGrid": "maps", "load_map": "maps",
    "grid_edges": "maps", "grid_polygons": "maps", "exact_map_path": "exact_maps",
    "random_polygon_scenario": "generate", "segment_violations": "polygons", "grid_route": "grid_route",
    "polish": "refinement", "signature_points_m": "homotopy",
})


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'toolkit' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The lazy exports too, so that ``dir(toolkit)`` and tab completion see them."""
    return sorted(set(globals()) | set(_EXPORTS))


__all__ = sorted(_EXPORTS)
