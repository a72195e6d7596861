"""A coarse collision-free route on a grid: the refinement's fallback guess in polygon and map scenes.

Thin obstacles (the walls of a map) give the metaheuristics' penalty a plateau: a
path that crosses a wall anywhere along it violates the clearance by about the same
amount, so nothing leads the swarm towards the doors, and a run may end without a
single collision-free candidate. The refinement pipeline (``plan(..., refine=True)``)
then refines this route instead of giving up.

The route: the centres of the cells of a square grid over the bounds that keep the
clearance from every circle, polygon and map cell (exact point distances), joined to
their 8 neighbours by the segments that keep it too (exact segment tests:
:func:`toolkit.polygons.segments_clear`, segment-point distances for circles), and
Dijkstra's shortest route from start to goal over that graph (start and goal are
joined to the free centres of their 5 x 5 cells). Every segment of the route is
checked, so it is collision-free; it is a grid path, not the optimum (it zig-zags
along the grid's directions), and its homotopy class is the shortest grid route's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import segment_point_distance
from .polygons import point_signed_distance, segments_clear
from .scenario import Scenario

__all__ = ["RouteSettings", "grid_route"]


@dataclass(frozen=True)
class RouteSettings:
    """Grid of :func:`grid_route`.

    cell_m : grid spacing (m); None: the clearance, at least what keeps the grid
        within ``max_cells``.
    max_cells : most grid cells.
    """

    cell_m: float | None = None
    max_cells: int = 250_000


def _free_points(points: np.ndarray, scenario: Scenario) -> np.ndarray:
    """(N,) bool: each point keeps the clearance from every obstacle."""
    c = scenario.clearance_m
    ok = np.ones(len(points), dtype=bool)
    if scenario.polygon_set is not None:
        ok &= np.all(point_signed_distance(points, scenario.polygon_set, cap_m=c) >= c, axis=1)
    if len(scenario.obstacles):
        ok &= np.all(segment_point_distance(points, points, scenario.centers_m) >= scenario.inflated_radii_m, axis=1)
    return ok


def _clear_segments(a: np.ndarray, b: np.ndarray, scenario: Scenario) -> np.ndarray:
    """(S,) bool: each segment [a, b] keeps the clearance from every obstacle (exact)."""
    ok = np.ones(len(a), dtype=bool)
    if scenario.polygon_set is not None:
        ok &= segments_clear(a, b, scenario.polygon_set, scenario.clearance_m)
    if len(scenario.obstacles):
        ok &= np.all(segment_point_distance(a, b, scenario.centers_m) >= scenario.inflated_radii_m, axis=1)
    return ok


def grid_route(scenario: Scenario, settings: RouteSettings = RouteSettings()) -> np.ndarray | None:
    """The shortest collision-free route over the grid graph (module docstring): (N, 2) in m,
    from start to goal; None when the graph does not join them (or clearance is 0)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    if not scenario.clearance_m > 1e-9:
        return None
    lo, hi = scenario.lower_m, scenario.upper_m
    area = float(np.prod(hi - lo))
    cell = settings.cell_m or max(scenario.clearance_m, math.sqrt(area / settings.max_cells))
    nx, ny = (np.floor((hi - lo) / cell).astype(int) + 1).tolist()
    gx, gy = np.meshgrid(lo[0] + cell * np.arange(nx), lo[1] + cell * np.arange(ny))
    centres = np.column_stack([gx.ravel(), gy.ravel()])
    inside = np.all((centres >= lo) & (centres <= hi), axis=1)
    free = np.zeros(len(centres), dtype=bool)
    free[inside] = _free_points(centres[inside], scenario)
    idx = np.flatnonzero(free)
    iy, ix = np.divmod(idx, nx)
    pairs_a, pairs_b = [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):  # each undirected neighbour pair once
        jx, jy = ix + dx, iy + dy
        ok = (jx < nx) & (jy >= 0) & (jy < ny)
        j = jy[ok] * nx + jx[ok]
        keep = free[j]
        pairs_a.append(idx[ok][keep])
        pairs_b.append(j[keep])
    ends = np.array([scenario.start_m, scenario.goal_m])
    n = len(centres)
    for k, p in enumerate(ends):  # start = node n, goal = node n + 1
        cx, cy = np.round((p - lo) / cell).astype(int)
        near = [(cy + dy) * nx + cx + dx for dx in range(-2, 3) for dy in range(-2, 3)
                if 0 <= cx + dx < nx and 0 <= cy + dy < ny]
        near = np.array([j for j in near if free[j]], dtype=int)
        pairs_a.append(np.full(len(near), n + k))
        pairs_b.append(near)
    a_idx, b_idx = np.concatenate(pairs_a), np.concatenate(pairs_b)
    pts = np.vstack([centres, ends])
    clear = _clear_segments(pts[a_idx], pts[b_idx], scenario)
    a_idx, b_idx = a_idx[clear], b_idx[clear]
    w = np.hypot(*(pts[a_idx] - pts[b_idx]).T)
    graph = coo_matrix((w, (a_idx, b_idx)), shape=(n + 2, n + 2)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
    if not np.isfinite(dist[n + 1]):
        return None
    route = [n + 1]
    while route[-1] != n:
        route.append(int(pred[route[-1]]))
    return pts[route[::-1]]
