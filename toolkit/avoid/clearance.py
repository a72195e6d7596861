"""Distances of the executed run to the moving obstacles, continuous in time at any speed.

Between samples the robot drives an exact arc (constant wheel speeds; Eqs 2-4 with
erratum 1) at constant speed ``|v|``, and an obstacle moves with speed at most its
``max_speed_mps``, so the centre distance ``f(t)`` is Lipschitz with ``L = |v| + v_obs`` on
each interval. On ``[a, b]`` it is then at least ``(f(a) + f(b) - L (b - a)) / 2``: intervals
whose bound is below the smallest distance found so far are halved until none is (to
``tol_m``), so the minimum is resolved however fast the obstacle (an obstacle at 300 m/s
that passes 1.6 cm from the robot is found).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["positions_on_arcs", "min_distance_continuous"]


def positions_on_arcs(poses: np.ndarray, vr: np.ndarray, vl: np.ndarray, Ts: float, D: float,
                      t: np.ndarray) -> np.ndarray:
    """Robot positions ``(M, 2)`` (m) at times ``t`` (s) on the executed arcs (interval ``i``
    from ``poses[i]`` over ``[i Ts, (i + 1) Ts]``; held at the last pose after the end)."""
    t = np.asarray(t, dtype=float)
    n = len(vr)
    if n == 0:
        return np.repeat(poses[:1, :2], len(t), axis=0)
    i = np.clip(np.floor(t / Ts).astype(int), 0, n - 1)
    dt = np.clip(t - i * Ts, 0.0, Ts)
    v = 0.5 * (vr[i] + vl[i])
    w = (vr[i] - vl[i]) / D
    a = 0.5 * w * dt
    small = np.abs(a) < 1e-6
    sinc = np.where(small, 1.0 - a * a / 6.0, np.sin(np.where(small, 1.0, a)) / np.where(small, 1.0, a))
    chord = v * dt * sinc
    th0 = poses[i, 2]
    xy = np.column_stack([poses[i, 0] + chord * np.cos(th0 + a), poses[i, 1] + chord * np.sin(th0 + a)])
    after = t > n * Ts
    xy[after] = poses[-1, :2]
    return xy


def min_distance_continuous(poses: np.ndarray, vr: np.ndarray, vl: np.ndarray, Ts: float, D: float,
                            obstacles, spans=None, sub: int = 10, tol_m: float = 1e-6,
                            max_rounds: int = 80) -> tuple[np.ndarray, np.ndarray]:
    """Closest centre-to-centre approach ``(d_min (K,), t_min (K,))`` (m, s) of the executed
    run to each obstacle over the whole run (or over ``spans[k] = (t_from, t_to)``: the time
    the obstacle exists), exact to ``tol_m`` (see the module docstring)."""
    vr = np.asarray(vr, dtype=float)
    vl = np.asarray(vl, dtype=float)
    n = len(vr)
    t_end = n * Ts
    speed = np.abs(0.5 * (vr + vl)) if n else np.zeros(1)
    d_out = np.full(len(obstacles), math.inf)
    t_out = np.full(len(obstacles), math.nan)
    for k, m in enumerate(obstacles):
        lo, hi = (0.0, t_end) if spans is None else (max(0.0, spans[k][0]), min(t_end, spans[k][1]))
        if hi < lo:
            continue
        # grid: sample boundaries and ``sub`` points per sample, so each interval lies in one arc
        grid = np.unique(np.concatenate([np.linspace(0.0, t_end, max(n, 1) * sub + 1), [lo, hi]]))
        grid = grid[(grid >= lo) & (grid <= hi)]
        v_obs = float(m.max_speed_mps)

        def f(tt):
            rel = positions_on_arcs(poses, vr, vl, Ts, D, tt) - np.asarray(m.position(tt)).reshape(-1, 2)
            return np.hypot(rel[:, 0], rel[:, 1])

        fg = f(grid)
        j = int(np.argmin(fg))
        best, t_best = float(fg[j]), float(grid[j])
        a, b, fa, fb = grid[:-1], grid[1:], fg[:-1], fg[1:]
        for _ in range(max_rounds):
            if not len(a):
                break
            mid = 0.5 * (a + b)
            idx = np.clip(np.floor(mid / Ts).astype(int), 0, max(n - 1, 0))
            L = (speed[idx] if n else 0.0) + v_obs
            keep = 0.5 * (fa + fb - L * (b - a)) < best - tol_m
            a, b, fa, fb, mid = a[keep], b[keep], fa[keep], fb[keep], mid[keep]
            if not len(a):
                break
            fm = f(mid)
            jm = int(np.argmin(fm))
            if fm[jm] < best:
                best, t_best = float(fm[jm]), float(mid[jm])
            a, b = np.concatenate([a, mid]), np.concatenate([mid, b])
            fa, fb = np.concatenate([fa, fm]), np.concatenate([fm, fb])
        d_out[k], t_out[k] = best, t_best
    return d_out, t_out
