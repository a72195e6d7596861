"""Cheap screening of many homotopy classes at once: taut bands in numpy.

IPOPT refinement (:func:`toolkit.refinement.refine`) costs 25-80 ms a path, most of
it CasADi's set-up, so the pipeline cannot refine every class its archive holds. A
*taut band* is a cheaper, approximate refinement vectorised over a whole batch of
paths: each path is resampled to ``n_points`` waypoints (ends fixed) and shortened by
accelerated projected gradient steps on the sum of squared segment lengths (the
objective of :mod:`toolkit.refinement`), each step followed by a push of every
segment that cuts an inflated circle back out along the normal from the centre to
the segment's closest point (both ends, weighted so that the closest point lands on
the circle). A vertex that starts inside a circle leaves it on the side it is on, so
the band keeps the class its path was in (the way it passes each obstacle).

The band's length ranks classes (a band a little longer than its class's optimum:
few waypoints, a margin); its ``penetration_m`` says whether it got clear. It is a
screen, never an answer: only :func:`toolkit.refinement.refine` output, certified,
becomes the pipeline's result. Works on circles only (polygon scenes skip it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Scenario

__all__ = ["Bands", "taut_bands", "resample_paths"]


@dataclass(frozen=True)
class Bands:
    """A batch of taut bands: waypoints_m (C, M, 2), length_m (C,), penetration_m (C,)
    (the deepest cut of a segment into an inflated circle, m; 0 when clear)."""

    waypoints_m: np.ndarray
    length_m: np.ndarray
    penetration_m: np.ndarray


def resample_paths(paths_m: np.ndarray, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """x, y (C, n_points) uniformly spaced in arc length along each polyline of (C, S, 2)."""
    p = np.asarray(paths_m, dtype=float)
    n_paths, n_samples, _ = p.shape
    seg = np.hypot(p[:, 1:, 0] - p[:, :-1, 0], p[:, 1:, 1] - p[:, :-1, 1])
    s = np.concatenate([np.zeros((n_paths, 1)), np.cumsum(seg, axis=1)], axis=1)
    s /= np.maximum(s[:, -1:], 1e-300)
    t = np.linspace(0.0, 1.0, n_points)
    idx = np.clip(np.sum(s[:, None, :] <= t[None, :, None], axis=2) - 1, 0, n_samples - 2)  # (C, M)
    row = np.arange(n_paths)[:, None]
    s0, s1 = s[row, idx], s[row, idx + 1]
    w = np.clip((t - s0) / np.maximum(s1 - s0, 1e-300), 0.0, 1.0)
    x = p[row, idx, 0] * (1.0 - w) + p[row, idx + 1, 0] * w
    y = p[row, idx, 1] * (1.0 - w) + p[row, idx + 1, 1] * w
    return x, y


def _near_pairs(x, y, centers, reach_m):
    """(path, segment, obstacle) index arrays of the segments whose nearer end is within
    reach_m (K,) of an obstacle centre: the only pairs a push can come from until the
    band has moved by the slack left in ``reach_m``."""
    d2a = (x[:, :, None] - centers[:, 0]) ** 2 + (y[:, :, None] - centers[:, 1]) ** 2  # (C, M, K)
    near = np.minimum(d2a[:, :-1], d2a[:, 1:]) < reach_m ** 2
    return np.nonzero(near)


def _push(x, y, pairs, centers, radii, lo, hi, depth_too=False):
    """One projection: move the ends of every cutting segment out; returns x, y and, with
    ``depth_too``, the deepest cut of each band before the move (C,), else None."""
    n_paths, n_points = x.shape
    ci, si, ki = pairs
    depth_of = np.zeros(n_paths) if depth_too else None
    if ci.size:
        ax, ay = x[ci, si], y[ci, si]
        dx, dy = x[ci, si + 1] - ax, y[ci, si + 1] - ay
        wx, wy = centers[ki, 0] - ax, centers[ki, 1] - ay
        t = np.clip((wx * dx + wy * dy) / np.maximum(dx * dx + dy * dy, 1e-18), 0.0, 1.0)
        qx, qy = t * dx - wx, t * dy - wy  # closest point minus centre
        dist = np.hypot(qx, qy)
        depth = radii[ki] - dist
        hit = depth > 0
        if hit.any():
            ci, si, t, qx, qy, dist, depth = (a[hit] for a in (ci, si, t, qx, qy, dist, depth))
            # a segment through the centre has no normal: push it along its own left normal
            flat = dist < 1e-12
            if flat.any():
                qx, qy = np.where(flat, -dy[hit], qx), np.where(flat, dx[hit], qy)
                dist = np.where(flat, np.maximum(np.hypot(qx, qy), 1e-12), dist)
            scale = depth / (np.maximum((1.0 - t) ** 2 + t ** 2, 0.5) * dist)
            px, py = scale * qx, scale * qy
            size = n_paths * n_points
            ia = ci * n_points + si
            mx = (np.bincount(ia, (1.0 - t) * px, size) + np.bincount(ia + 1, t * px, size)).reshape(x.shape)
            my = (np.bincount(ia, (1.0 - t) * py, size) + np.bincount(ia + 1, t * py, size)).reshape(x.shape)
            mx[:, [0, -1]] = 0.0
            my[:, [0, -1]] = 0.0
            x, y = x + mx, y + my
            if depth_too:
                np.maximum.at(depth_of, ci, depth)
    return np.clip(x, lo[0], hi[0]), np.clip(y, lo[1], hi[1]), depth_of


def taut_bands(paths_m: np.ndarray, scenario: Scenario, *, n_points: int = 24, iterations: int = 80,
               margin_m: float = 1e-3, repair_steps: int = 5, repair_every: int = 5,
               reach_slack_m: float = 0.1) -> Bands:
    """Taut bands of the polylines ``paths_m`` (C, S, 2), m (see the module docstring).

    n_points: waypoints per band, ends included; iterations: shortening steps;
    margin_m: clearance added to every inflated radius; repair_steps: projections
    without shortening at the end; repair_every: steps between recomputing which
    segment-obstacle pairs can touch.
    """
    x, y = resample_paths(paths_m, n_points)
    x[:, 0], y[:, 0] = scenario.start_m
    x[:, -1], y[:, -1] = scenario.goal_m
    lo, hi = scenario.lower_m, scenario.upper_m
    centers = scenario.centers_m
    radii = scenario.inflated_radii_m + margin_m
    no_pairs = (np.zeros(0, int),) * 3
    # momentum for the condition number of the chain's Laplacian (Nesterov's constant)
    kappa = 2.0 / (1.0 - np.cos(np.pi / (n_points - 1)))
    mu = (1.0 - kappa ** -0.5) / (1.0 + kappa ** -0.5)
    px, py = x, y
    pairs = no_pairs
    for step in range(iterations + repair_steps):
        if step % repair_every == 0 and len(centers):
            h = np.hypot(np.diff(x, axis=1), np.diff(y, axis=1)).max(axis=1).max(initial=0.0)
            pairs = _near_pairs(x, y, centers, radii + h + reach_slack_m)
        if step < iterations:
            vx, vy = x + mu * (x - px), y + mu * (y - py)
            px, py = x, y
            vx[:, 1:-1] += 0.25 * (vx[:, :-2] + vx[:, 2:] - 2.0 * vx[:, 1:-1])
            vy[:, 1:-1] += 0.25 * (vy[:, :-2] + vy[:, 2:] - 2.0 * vy[:, 1:-1])
        else:
            vx, vy = x, y
        x, y, _ = _push(vx, vy, pairs, centers, radii, lo, hi)
    depth = np.zeros(len(x))
    if len(centers):  # the final depth over every pair, not the near ones only
        _, _, depth = _push(x, y, _near_pairs(x, y, centers, np.full(len(centers), np.inf)), centers,
                            radii - margin_m, np.full(2, -np.inf), np.full(2, np.inf), depth_too=True)
    length = np.hypot(np.diff(x, axis=1), np.diff(y, axis=1)).sum(axis=1)
    return Bands(np.stack([x, y], axis=-1), length, depth)
