"""Distances, path length, curvature and the collision certificate.

:func:`certify` is the single routine that decides whether a path is valid; every
path the toolkit returns as valid has passed it. It treats the path as the polyline
through its points (straight segments between them) and computes exact
segment-circle distances, so it cannot miss a segment that clips an obstacle
between two samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Scenario

__all__ = [
    "Certificate",
    "certify",
    "path_length",
    "segment_point_distance",
    "polyline_point_distance",
    "discrete_curvature",
]

#: Tolerance (m) of the certificate: a clearance above -CERT_TOL_M counts as kept.
#: One nanometre only absorbs floating-point rounding of an exactly tangent path.
CERT_TOL_M = 1e-9


def segment_point_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Exact distance from segments [a, b] to points c.

    ``a``, ``b``: (..., S, 2) segment ends; ``c``: (K, 2) points.
    Returns (..., S, K) distances in the units of the inputs.
    """
    # x and y handled as separate arrays: reductions over a length-2 axis are slow.
    ax, ay = a[..., 0, None], a[..., 1, None]  # (..., S, 1)
    dx, dy = b[..., 0, None] - ax, b[..., 1, None] - ay
    c = np.asarray(c, dtype=float).reshape(-1, 2)
    wx, wy = c[:, 0] - ax, c[:, 1] - ay  # (..., S, K)
    dd = dx * dx + dy * dy
    t = (wx * dx + wy * dy) / np.where(dd > 0, dd, 1.0)
    np.clip(t, 0.0, 1.0, out=t)
    ex, ey = wx - t * dx, wy - t * dy
    return np.sqrt(ex * ex + ey * ey)


def polyline_point_distance(path: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from a polyline (..., N, 2) to each point of c (K, 2): (..., K)."""
    path = np.asarray(path, dtype=float)
    c = np.asarray(c, dtype=float).reshape(-1, 2)
    if path.shape[-2] == 1:
        return np.sqrt(np.sum((path[..., 0, None, :] - c) ** 2, axis=-1))
    if path.ndim == 2 and (len(path) - 1) * len(c) > _CHUNK_PAIRS:  # one long polyline: chunked, same values
        step = max(1, _CHUNK_PAIRS // max(1, len(c)))
        out = np.full(len(c), np.inf)
        for s in range(0, len(path) - 1, step):
            part = path[s:s + step + 1]
            np.minimum(out, segment_point_distance(part[:-1], part[1:], c).min(axis=0), out=out)
        return out
    return segment_point_distance(path[..., :-1, :], path[..., 1:, :], c).min(axis=-2)


#: Segment-point pairs per chunk of :func:`polyline_point_distance` on one long polyline.
_CHUNK_PAIRS = 1 << 20


def path_length(path: np.ndarray) -> np.ndarray | float:
    """Length (m) of polyline(s) of shape (..., N, 2)."""
    seg = np.diff(np.asarray(path, dtype=float), axis=-2)
    return np.sqrt(np.sum(seg * seg, axis=-1)).sum(axis=-1)


def discrete_curvature(path: np.ndarray) -> np.ndarray:
    """Menger curvature (1/m) at each interior vertex of a polyline (N, 2): (N-2,).

    The curvature of the circle through three consecutive points, signed positive
    for a left (counter-clockwise) turn.
    """
    p = np.asarray(path, dtype=float)
    a, b, c = p[:-2], p[1:-1], p[2:]
    ab, bc, ca = b - a, c - b, a - c
    cross = ab[:, 0] * bc[:, 1] - ab[:, 1] * bc[:, 0]
    denom = np.linalg.norm(ab, axis=1) * np.linalg.norm(bc, axis=1) * np.linalg.norm(ca, axis=1)
    return np.where(denom > 0, 2.0 * cross / np.where(denom > 0, denom, 1.0), 0.0)


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`certify`.

    ``min_clearance_m``: the smallest (distance to centre - radius - clearance) over
    all static obstacles along the polyline, in m (+inf with no obstacles);
    negative means a collision. Polygons and map cells count with their signed
    distance - clearance (``closest_obstacle`` stays a circle index). ``reason`` is empty when valid.
    """

    valid: bool
    min_clearance_m: float
    closest_obstacle: int | None
    in_bounds: bool
    reason: str = ""


def certify(path: np.ndarray, scenario: Scenario, tol_m: float = CERT_TOL_M) -> Certificate:
    """Check that the polyline ``path`` (N, 2), in m, is a valid path of ``scenario``.

    Valid means: at least two points, finite, starts at the start and ends at the
    goal (within ``tol_m``), every point inside the bounds (so every segment is,
    the bounds being convex), and every segment at distance >= radius + clearance
    from every static obstacle centre (exact segment-circle distance). Any non-finite
    coordinate or distance makes the path not valid (a NaN never passes).
    """
    p = np.asarray(path, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        return Certificate(False, float("-inf"), None, False, "path must be an (N >= 2, 2) array")
    if not np.all(np.isfinite(p)):
        return Certificate(False, float("-inf"), None, False, "path has non-finite points")
    lo, hi = scenario.lower_m, scenario.upper_m
    in_bounds = bool(np.all(p >= lo - tol_m) and np.all(p <= hi + tol_m))
    reasons = []
    if len(scenario.obstacles):
        with np.errstate(over="ignore", invalid="ignore"):
            gaps = polyline_point_distance(p, scenario.centers_m) - scenario.inflated_radii_m
        if not np.all(np.isfinite(gaps)):  # overflow in the squares: never a pass
            k = int(np.argmin(np.isfinite(gaps)))
            min_clear, closest = float("nan"), k
            reasons.append(f"distance to obstacle {k} is not finite (coordinates too large)")
        else:
            k = int(np.argmin(gaps))
            min_clear, closest = float(gaps[k]), k
    else:
        min_clear, closest = float("inf"), None
    # written as "not (d <= tol)" so that a NaN distance fails the check
    if not np.hypot(*(p[0] - scenario.start_m)) <= tol_m:
        reasons.append("path does not start at the start")
    if not np.hypot(*(p[-1] - scenario.goal_m)) <= tol_m:
        reasons.append("path does not end at the goal")
    if not in_bounds:
        reasons.append("path leaves the bounds")
    if min_clear < -tol_m:
        reasons.append(f"path enters obstacle {closest} by {-min_clear:.4g} m")
    if scenario.polygon_set is not None:  # polygons and map cells (toolkit.polygons)
        from .polygons import certify_polygons

        poly = certify_polygons(p, scenario.polygon_set, scenario.clearance_m, tol_m=tol_m)
        if not poly.valid:
            n_user = len(scenario.polygons)
            what = f"polygon {poly.closest_polygon}" if poly.closest_polygon < n_user else "an occupied map cell"
            reasons.append(f"path comes within {poly.min_distance_m:.4g} m of {what} (clearance {scenario.clearance_m:.4g} m)"
                           if poly.min_distance_m >= 0 else f"path enters {what} by {-poly.min_distance_m:.4g} m")
        if poly.min_clearance_m < min_clear:
            min_clear = poly.min_clearance_m
    return Certificate(not reasons, min_clear, closest, in_bounds, "; ".join(reasons))
