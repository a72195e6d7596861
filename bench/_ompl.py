"""OMPL planners on a toolkit scenario (shared by bench/refine.py and bench/peers.py).

``ompl`` (PyPI wheel of OMPL's Python bindings, the ``peers`` extra) is imported
lazily; :func:`ompl_available` says whether it loads. The state validity checker
tests the bounds and the inflated circles; the motion validator is exact (segment
to centre distance >= inflated radius), so every planner sees the same obstacles as
``toolkit.geometry.certify``. Runs are time-bounded, hence not repeatable bit for
bit even with a seed.
"""
from __future__ import annotations

import time

import numpy as np

PLANNERS = ("RRTstar", "InformedRRTstar", "BITstar", "PRMstar")


def ompl_available() -> tuple[bool, str]:
    """(True, version) when ``import ompl`` works, else (False, the error)."""
    try:
        import ompl
        from ompl import geometric  # noqa: F401
    except Exception as exc:  # not installed, or a broken wheel
        return False, f"{exc.__class__.__name__}: {exc}"
    ver = getattr(ompl, "__version__", None)
    if ver is None:
        try:
            from importlib.metadata import version

            ver = version("ompl")
        except Exception:
            ver = "?"
    return True, str(ver)


def ompl_plan(sc, planner_name: str, time_s: float, *, seed: int | None = None, simplify: bool = False):
    """One OMPL run on scenario ``sc``: dict with ``path`` ((N, 2) or None when no exact
    solution was found in ``time_s``), ``wall_s``, ``iterations`` (-1 if the planner has
    no counter) and, with ``simplify``, ``simplified`` (simplifySolution() applied)."""
    from ompl import base as ob, geometric as og, util as ou

    ou.setLogLevel(ou.LOG_NONE)
    if seed is not None:
        ou.RNG.setSeed(int(seed) + 1)  # OMPL rejects seed 0
    obs = [(tuple(map(float, c)), float(r) ** 2) for c, r in zip(sc.centers_m, sc.inflated_radii_m)]
    xmin, xmax, ymin, ymax = sc.bounds_m

    def state_ok(s):
        x, y = s[0], s[1]
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            return False
        for (cx, cy), r2 in obs:
            if (x - cx) ** 2 + (y - cy) ** 2 < r2:
                return False
        return True

    class SegmentValidator(ob.MotionValidator):
        """Exact: the segment's distance to each centre >= inflated radius (the box is convex)."""

        def checkMotion(self, s1, s2, *args):
            if not state_ok(s2):
                return False
            ax, ay = s1[0], s1[1]
            dx, dy = s2[0] - ax, s2[1] - ay
            dd = dx * dx + dy * dy
            for (cx, cy), r2 in obs:
                t = ((cx - ax) * dx + (cy - ay) * dy) / dd if dd > 0 else 0.0
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                ex, ey = ax + t * dx - cx, ay + t * dy - cy
                if ex * ex + ey * ey < r2:
                    return False
            return True

    space = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, xmin), b.setHigh(0, xmax), b.setLow(1, ymin), b.setHigh(1, ymax)
    space.setBounds(b)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(state_ok)
    mv = SegmentValidator(si)
    si.setMotionValidator(mv)
    si.setup()
    ss = og.SimpleSetup(si)
    start, goal = space.allocState(), space.allocState()
    start[0], start[1] = sc.start_m
    goal[0], goal[1] = sc.goal_m
    ss.setStartAndGoalStates(start, goal)
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = getattr(og, planner_name)(si)
    ss.setPlanner(planner)
    t0 = time.perf_counter()
    ss.solve(float(time_s))
    wall = time.perf_counter() - t0

    def grab():
        if not ss.haveExactSolutionPath():
            return None
        p = ss.getSolutionPath()
        return np.array([[p.getState(i)[0], p.getState(i)[1]] for i in range(p.getStateCount())])

    out = {"path": grab(), "wall_s": wall,
           "iterations": int(planner.numIterations()) if hasattr(planner, "numIterations") else -1}
    if simplify:
        out["simplified"] = None
        if out["path"] is not None:
            ss.simplifySolution()
            out["simplified"] = grab()
    return out
