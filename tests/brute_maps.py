"""Brute-force bounds on the shortest path among polygons, map cells and circles.

Independent of the toolkit's geometry: obstacles are shapely geometries (a map is
the union of shapely boxes built here from the grid's cells), distances are shapely's
(GEOS) and the plain point-segment formula for circles. Used by the tests and by
``bench/maps.py``.

Nodes are points on the boundary of the obstacles inflated by the clearance: the
vertices of ``O.buffer(c, quad_segs=q)`` (on the arcs around the corners, spacing at
most ``step = pi / (2 q)``) and points at that spacing on every inflated circle.

* Upper bound: nodes pushed out to ``c / cos(step)`` (chords between neighbours up to
  ``2 step`` apart on an arc then keep the clearance; GEOS may space its fillet
  vertices slightly wider than ``step``), edges kept only if they keep the real
  clearance: every graph path is a valid path.
* Lower bound: nodes on the true boundary, edges checked against obstacles shrunk by
  the sampling error ``R (1 - cos(2 step))`` (R the largest inflated radius): the
  polyline through the nodes that lie on the true optimum (inscribed, hence no
  longer) passes this relaxed test.

Only edges nearly tangent at both ends (direction within ``2 step`` of the tangent of
the node's arc, judged from the node's nearest obstacle point) are tried: enough for
both arguments, and it keeps the graph small. Start and goal connect in every
direction.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra


def obstacle_geometry(scenario):
    """Polygons and map cells of ``scenario`` as one shapely geometry (or None)."""
    parts = [shapely.Polygon(p.vertices_m) for p in scenario.polygons]
    grid = scenario.occupancy_grid
    if grid is not None:
        rows, cols = np.nonzero(grid.cells)
        res, (ox, oy) = grid.resolution_m, grid.origin_m
        parts.append(shapely.union_all(shapely.box(ox + cols * res, oy + rows * res,
                                                   ox + (cols + 1) * res, oy + (rows + 1) * res)))
    return shapely.union_all(parts) if parts else None


def _nodes(scenario, geom, scale: float, quad_segs: int):
    """Boundary nodes (N, 2) and their outward radial unit vectors (N, 2)."""
    c = scenario.clearance_m
    pts, radial = [], []
    if geom is not None:
        buf = geom.buffer(c * scale, quad_segs=quad_segs)
        coords = shapely.get_coordinates(buf.boundary)
        # shortest_line runs from the point to the boundary: the odd rows are the boundary ends
        near = shapely.get_coordinates(shapely.shortest_line(shapely.points(coords), geom.boundary))[1::2]
        v = coords - near
        pts.append(coords)
        radial.append(v / np.linalg.norm(v, axis=1, keepdims=True))
    step = math.pi / (2 * quad_segs)
    for o in scenario.obstacles:
        th = np.arange(0.0, 2 * math.pi, step)
        u = np.column_stack([np.cos(th), np.sin(th)])
        pts.append(np.asarray(o.center_m) + (o.radius_m + c) * scale * u)
        radial.append(u)
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    p, r = np.concatenate(pts), np.concatenate(radial)
    lo, hi = scenario.lower_m, scenario.upper_m
    inside = np.all((p >= lo) & (p <= hi), axis=1)
    p, r = p[inside], r[inside]
    _, keep = np.unique(np.round(p, 12), axis=0, return_index=True)
    return p[np.sort(keep)], r[np.sort(keep)]


def _near_tangent_pairs(p, radial, max_angle):
    """Pairs (i, j), i < j, whose direction is within max_angle of tangent at both ends."""
    lim = math.sin(max_angle)
    out_i, out_j = [], []
    for start in range(0, len(p), 512):
        d = p[None, :, :] - p[start:start + 512, None, :]
        n = np.linalg.norm(d, axis=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = d / n[..., None]
            ci = np.abs(np.sum(u * radial[start:start + 512, None, :], axis=2))
            cj = np.abs(np.sum(u * radial[None, :, :], axis=2))
        ok = (ci <= lim) & (cj <= lim) & (n > 0)
        i, j = np.nonzero(ok)
        i = i + start
        keep = i < j
        out_i.append(i[keep])
        out_j.append(j[keep])
    return np.concatenate(out_i), np.concatenate(out_j)


def _clear(a, b, scenario, geom, poly_clear, circle_shrink):
    """Segments [a, b] keeping poly_clear from geom and R - circle_shrink from circle centres."""
    ok = np.ones(len(a), dtype=bool)
    if geom is not None and len(a):
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        ok &= shapely.distance(lines, geom) >= poly_clear - 1e-12
    for o in scenario.obstacles:
        cx = np.asarray(o.center_m)
        d = b - a
        t = np.clip(np.sum((cx - a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0, 1)
        dist = np.linalg.norm(a + t[:, None] * d - cx, axis=1)
        ok &= dist >= o.radius_m + scenario.clearance_m - circle_shrink - 1e-12
    return ok


def _graph_length(scenario, geom, scale, quad_segs, poly_clear, circle_shrink, max_angle):
    p, radial = _nodes(scenario, geom, scale, quad_segs)
    ends = np.array([scenario.start_m, scenario.goal_m], float)
    i, j = _near_tangent_pairs(p, radial, max_angle)
    n = len(p)
    # start (n) and goal (n + 1) connect to every node and to each other
    si = np.r_[i, np.full(n, n), np.full(n, n + 1), n]
    sj = np.r_[j, np.arange(n), np.arange(n), n + 1]
    allp = np.concatenate([p, ends])
    a, b = allp[si], allp[sj]
    ok = _clear(a, b, scenario, geom, poly_clear, circle_shrink)
    w = np.linalg.norm(b - a, axis=1)[ok]
    si, sj = si[ok], sj[ok]
    mat = csr_matrix((np.r_[w, w], (np.r_[si, sj], np.r_[sj, si])), shape=(n + 2, n + 2))
    dist = dijkstra(mat, directed=True, indices=n)
    return float(dist[n + 1]), n, int(ok.sum())


def brute_bounds(scenario, quad_segs: int = 32) -> dict:
    """``{"lower", "upper", "nodes", "edges"}`` for the shortest path of ``scenario``."""
    geom = obstacle_geometry(scenario)
    step = math.pi / (2 * quad_segs)
    c = scenario.clearance_m
    radii = [o.radius_m + c for o in scenario.obstacles] + [c]
    shrink = max(radii) * (1.0 - math.cos(2 * step))
    # GEOS may space fillet vertices a little wider than the quantum: allow twice it
    scale_up = 1.0 / math.cos(step) * (1 + 1e-9)
    upper, n_up, e_up = _graph_length(scenario, geom, scale_up, quad_segs, c, 0.0, 3 * step)
    lower, n_lo, e_lo = _graph_length(scenario, geom, 1.0, quad_segs, c - shrink, shrink, 3 * step)
    return {"lower": lower, "upper": upper, "nodes": n_up + n_lo, "edges": e_up + e_lo}
