"""The safety monitor (the paper's Eqs 5-6): predicted closest approach of each moving
obstacle to the robot's planned trajectory, and the contact distance.

The prediction is constant velocity from the obstacle's present state (an
:class:`~toolkit.avoid.types.Observation`): the closest centre-to-centre distance (Eq 5),
continuous between the fine plan-grid samples; the monitor triggers when it would fall below
the safety distance ``N`` (Eq 6).
"""
from __future__ import annotations

import math

import numpy as np

from ..scenario import MovingObstacle, Robot, Scenario
from .types import SETTLE_S, Observation, Trajectory

__all__ = ["observe", "segment_min", "predict_clearance", "verify_plan", "robot_radius", "contact_distance"]


def observe(obstacles, t_s: float, dt_s: float | None) -> Observation:
    """Observe ``obstacles`` at ``t_s``: true positions, velocity by the backward difference
    over ``dt_s`` (the previous sample; ``None`` at the start: the initial velocity)."""
    pos = np.array([m.position(t_s) for m in obstacles], dtype=float).reshape(-1, 2)
    if dt_s is None or t_s - dt_s < -1e-12:
        vel = np.array([m.velocity(t_s) for m in obstacles], dtype=float).reshape(-1, 2)
    else:
        prev = np.array([m.position(t_s - dt_s) for m in obstacles], dtype=float).reshape(-1, 2)
        vel = (pos - prev) / dt_s
    radii = np.array([m.radius_m for m in obstacles], dtype=float)
    return Observation(float(t_s), pos, vel, radii)


def segment_min(rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest approach to the origin of the piecewise-linear relative motion ``rel``
    ``(K, M, 2)``: min distance ``(K,)`` and fractional sample index of it ``(K,)``."""
    d = np.hypot(rel[..., 0], rel[..., 1])
    if rel.shape[1] < 2:
        return d[:, 0], np.zeros(len(d))
    a = rel[:, :-1]
    b = rel[:, 1:]
    ab = b - a
    den = np.einsum("kmi,kmi->km", ab, ab)
    s = np.clip(-np.einsum("kmi,kmi->km", a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    p = a + s[..., None] * ab
    dm = np.hypot(p[..., 0], p[..., 1])
    j = np.argmin(dm, axis=1)
    kk = np.arange(len(dm))
    return dm[kk, j], j + s[kk, j]


def predict_clearance(plan: Trajectory, obs: Observation, t_start: float, horizon_s: float):
    """Predicted closest centre-to-centre distance (Eq 5) of each obstacle to the robot's
    planned trajectory over ``[t_start, t_start + horizon_s]`` (up to ``SETTLE_S`` after the
    plan's arrival, the robot at rest at the goal then).

    Returns ``(d_min (K,), t_min (K,))``: distance (m) and time of the closest approach,
    continuous between the fine grid samples (linear relative motion), less the
    observation's ``excess_m`` (so that ``d_min < N`` also flags a predicted contact).
    """
    t_stop = max(min(t_start + horizon_s, plan.t_end + SETTLE_S), t_start)
    t, xy = plan.xy_on_grid(t_start, t_stop)
    if len(obs.positions) == 0:
        return np.zeros(0), np.zeros(0)
    rel = xy[None] - obs.predict(t)
    d, f = segment_min(rel)
    if obs.excess_m is not None:
        d = d - obs.excess_m
    return d, t_start + f * plan.h


def robot_radius(robot: Robot) -> float:
    """Robot footprint radius used for *contact*: ``D/2 + 0.025 m`` (half the wheel base plus
    half a 5 cm wheel width; 0.22 m for the paper's D = 0.39 m)."""
    return 0.5 * robot.wheel_base_m + 0.025


def contact_distance(scenario: Scenario, obstacle: MovingObstacle, robot_radius_m: float | None = None) -> float:
    """Centre distance below which robot and ``obstacle`` touch: robot radius + obstacle
    radius + the scenario's clearance."""
    r = robot_radius(scenario.robot) if robot_radius_m is None else float(robot_radius_m)
    return r + obstacle.radius_m + scenario.clearance_m


def verify_plan(plan: Trajectory, obs: Observation, t_start: float, horizon_s: float, need_m: float):
    """Predicted min distance of ``plan`` over the horizon against ``need_m``: ``(ok, d_min)``."""
    d, _ = predict_clearance(plan, obs, t_start, horizon_s)
    dmin = float(d.min()) if len(d) else math.inf
    return dmin >= need_m, dmin


