"""Moving-obstacle avoidance (the paper's Section III.A and beyond), one module per part.

* :mod:`~toolkit.avoid.types`: plans (:class:`Trajectory`), observations, options, the
  settings (:class:`AvoidanceSettings`, every tunable with its unit), the robot's state at a
  decision and the decision context.
* :mod:`~toolkit.avoid.nominal`: the nominal plan (toppra at a cruise fraction of the limits).
* :mod:`~toolkit.avoid.estimate`: obstacle position and velocity from observations.
* :mod:`~toolkit.avoid.monitor`: the safety monitor (Eqs 5-6) and the contact distance.
* :mod:`~toolkit.avoid.rescale`: velocity rescaling (the paper's first method, a QP).
* :mod:`~toolkit.avoid.replan`: local re-optimisation (the second method, a CasADi NLP).
* :mod:`~toolkit.avoid.evade`: evasive manoeuvres to a refuge and the return (beyond the paper).
* :mod:`~toolkit.avoid.decision`: the decision at a trigger.
* :mod:`~toolkit.avoid.filter`: wheel commands (deadbeat arc, clip, jerk-limited filter).
* :mod:`~toolkit.avoid.controller`: :class:`AvoidanceController`, the online controller.
* :mod:`~toolkit.avoid.simulator`: :func:`run_avoidance`, the closed-loop simulator.
* :mod:`~toolkit.avoid.study`: seeded encounter studies.
* :mod:`~toolkit.avoid.plot`: figures.

The names below load lazily (the solvers are heavy).
"""
from __future__ import annotations

from importlib import import_module

_EXPORTS = {
    "Trajectory": "types", "Observation": "types", "Option": "types", "AvoidanceSettings": "types",
    "RobotState": "types", "DecisionContext": "types", "AvoidanceRun": "types", "STRATEGIES": "types",
    "ACTIONS": "types", "nominal_trajectory": "nominal", "ObstacleTracker": "estimate",
    "predict_clearance": "monitor", "observe": "monitor", "robot_radius": "monitor",
    "contact_distance": "monitor", "verify_plan": "monitor", "decide": "decision",
    "WheelJerkFilter": "filter", "AvoidanceController": "controller", "Command": "controller",
    "run_avoidance": "simulator", "random_encounter": "study", "plot_avoidance": "plot",
    "plot_snapshots": "plot",
}


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'toolkit.avoid' has no attribute {name!r}")


__all__ = sorted(_EXPORTS)
