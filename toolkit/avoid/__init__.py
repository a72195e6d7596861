"""Moving-obstacle avoidance (the paper's Section III.A and beyond), one module per part.

* :mod:`~toolkit.avoid.types`: plans (:class:`Trajectory`), observations, options, the
  settings (:class:`AvoidanceSettings`, every tunable with its unit), the robot's state at a
  decision and the decision context.
* :mod:`~toolkit.avoid.nominal`: the nominal plan (toppra at a cruise fraction of the limits).
* :mod:`~toolkit.avoid.estimate`: obstacle position and velocity from observations.
* :mod:`~toolkit.avoid.monitor`: the safety monitor (Eqs 5-6) and the contact distance.
* :mod:`~toolkit.avoid.rescale`: velocity rescaling (the paper's first method, a QP).
* :mod:`~toolkit.avoid.replan`: local re-optimisation (the second method, a CasADi NLP).
* :mod:`~toolkit.avoid.cover`: the static obstacles as the NLP sees them (circles, and
  chains of discs on the edges of polygons and map cells).
* :mod:`~toolkit.avoid.evade`: evasive manoeuvres to a refuge and the return (beyond the paper).
* :mod:`~toolkit.avoid.decision`: the decision at a trigger.
* :mod:`~toolkit.avoid.filter`: wheel commands (deadbeat arc, clip, jerk-limited filter).
* :mod:`~toolkit.avoid.controller`: :class:`AvoidanceController`, the online controller.
* :mod:`~toolkit.avoid.simulator`: :func:`run_avoidance`, the closed-loop simulator.
* :mod:`~toolkit.avoid.study`: seeded encounter studies.
* :mod:`~toolkit.avoid.plot`: figures.

The public names are exported from :mod:`toolkit`, the one import surface; import the
rest from their modules (``from toolkit.avoid.types import Trajectory``).
"""
