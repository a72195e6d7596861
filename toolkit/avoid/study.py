"""The safety study of the avoidance stage: seeded random encounters with moving obstacles."""
from __future__ import annotations

import math

import numpy as np

from ..scenario import MovingObstacle, Scenario
from .types import Trajectory

__all__ = ["random_encounter"]


def random_encounter(scenario: Scenario, nominal: Trajectory, rng: np.random.Generator, *,
                     n_obstacles: int | None = None, speed_range=(0.1, 1.0), radius_range=(0.1, 0.3),
                     t_min_s: float = 3.0) -> tuple[MovingObstacle, ...]:
    """Random constant-velocity obstacles that each breach N on the nominal run.

    Each obstacle: a time ``t*`` uniform in ``[t_min_s, T_nominal - 2 s]`` and a point within
    ``N / 2`` of the robot's nominal position at ``t*``; speed and radius uniform in the
    ranges, heading uniform in ``[0, 2 pi)``; its start is back-propagated from the point
    (constant velocity), and it is redrawn if it would start within ``N + 0.5 m`` of the
    robot's start or inside a static obstacle. ``n_obstacles`` None: 1, 2 or 3 with
    probabilities 0.5, 0.3, 0.2.
    """
    N = scenario.safety_distance_m
    start = np.asarray(scenario.start_m)
    n = int(rng.choice([1, 2, 3], p=[0.5, 0.3, 0.2])) if n_obstacles is None else int(n_obstacles)
    radii = np.array([o.radius_m for o in scenario.obstacles])
    out = []
    while len(out) < n:
        speed = rng.uniform(*speed_range)
        heading = rng.uniform(0.0, 2 * math.pi)
        radius = rng.uniform(*radius_range)
        t_star = rng.uniform(t_min_s, max(nominal.t_end - 2.0, t_min_s + 0.1))
        r, a = 0.5 * N * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p_star = nominal.sample(t_star)[0, :2] + r * np.array([math.cos(a), math.sin(a)])
        p0 = p_star - speed * t_star * np.array([math.cos(heading), math.sin(heading)])
        if np.hypot(*(p0 - start)) < N + 0.5:
            continue
        if len(radii) and np.any(np.hypot(*(scenario.centers_m - p0).T) < radii + radius):
            continue
        out.append(MovingObstacle(radius_m=float(radius), center_m=(float(p0[0]), float(p0[1])),
                                  speed_mps=float(speed), heading_rad=float(heading)))
    return tuple(out)
