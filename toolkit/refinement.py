"""Local refinement of a planned path with CasADi ``Opti`` + IPOPT.

The metaheuristic planners return a valid-ish dense polyline from start to goal.
:func:`refine` makes it locally optimal in its homotopy class (the way it goes
round the obstacles), keeping the whole continuous path clear of every obstacle,
not only its vertices.

Problem solved
--------------
The input polyline is resampled to ``M = n_waypoints`` points ``p_0 .. p_{M-1}``
uniformly in arc length (``p_0`` = start and ``p_{M-1}`` = goal are fixed), and
IPOPT solves, starting from those points::

    minimise    sum_i |p_{i+1} - p_i|^2
    subject to  lower + margin <= p_i <= upper - margin          (bounds)
                dist(segment [p_i, p_{i+1}], c_k) >= R_k + margin  (near pairs)
                turn(p_{i-1}, p_i, p_{i+1}) <= max_turn_rad        (optional)

where ``R_k`` is the obstacle radius plus the scenario clearance and ``margin``
(1e-6 m by default) keeps the result strictly outside, so the certifier's check
(:func:`toolkit.geometry.certify`, tolerance 1e-9 m) passes with room for IPOPT's
own tolerances.

The measurements quoted below are on a paper-like scene: 6 x 8 m, 10 obstacles of
radius 0.2-0.6 m, clearance 0.05 m, start (0.75, 7.5), goal (4.7, 3.0) (a
reconstruction: the paper gives no obstacle positions), M = 50, 2 cores.

Objective. For ``M - 1`` segments, ``sum |d_i|^2 >= (sum |d_i|)^2 / (M - 1)``
(Cauchy-Schwarz), with equality exactly when all segments are equally long. So at
the optimum the segments are equalised and, among equally spaced polylines of the
class, the sum of squares is minimised exactly by the shortest; as ``M`` grows both
tend to the same continuous shortest path (at M = 50 the refined length was within
1.3e-4 of an M = 400 refinement on the paper-like scene). The sum of squares is a
smooth quadratic, whereas the plain sum of norms is not differentiable where a
segment has zero length and leaves the vertices free to slide along the path (a
singular Hessian): measured with the same constraints on the paper-like scene, the
plain length hit IPOPT's 500 iterations on 41 of 41 starts (a grid-search path and
40 random spline paths), while the sum of squares converged on all of them
(20 iterations from a grid-search path; median 60, worst 126 from the random ones).

Clearance of the continuous path: separating lines (the default). A segment and a
disc are disjoint exactly when some line separates them (both are convex). Per
segment-circle pair ``(i, k)`` an extra variable ``n_ik`` in R^2 with
``|n_ik|^2 <= 1`` and::

    n_ik . (p_i     - c_k) >= R_k + margin
    n_ik . (p_{i+1} - c_k) >= R_k + margin

Since ``|n_ik| <= 1``, every point ``q`` of the half-plane ``n . (q - c) >= R``
(and the segment, being convex, lies in it) is at distance ``>= R / |n| >= R`` from
``c``: the constraint is exact (no sampling along the segment), smooth (bilinear
in ``n`` and ``p``) and, for fixed ``n``, linear in the waypoints. Relaxing
``|n| = 1`` to ``|n| <= 1`` keeps it exact and makes the norm constraint convex.
``n`` starts as the unit vector from the centre to the closest point of the
initial segment. The alternative ``formulation="distance"`` uses the exact
point-segment distance, ``|a + t (b - a) - c|^2 >= (R + margin)^2`` with
``t = fmin(fmax((c - a).(b - a) / |b - a|^2, 0), 1)``; it converges too (IPOPT copes
with the clamp in practice), but the clamp makes the constraint non-smooth (its
Hessian jumps when the closest point moves between an end and the interior) and
the division makes each evaluation dearer. Measured on the paper-like scene
(times vary by ~30 % run to run): from a
grid-search path, separating lines 20 iterations / 21-37 ms, distance 29
iterations / 31-51 ms, the same length to 1e-7; over 40 random valid spline paths
both refined 40/40, median 60 vs 55 iterations but median 62-68 vs 68-91 ms and
worst 163-172 vs 183-259 ms. Hence separating lines by default. (An extra variable
``t`` per pair in [0, 1] would be wrong: the distance must hold for *every* ``t``,
not for one the solver picks.) A constraint on the vertices alone (distance from
each ``p_i``) is *not* offered: it lets a segment cut through an obstacle between
two vertices.

Only pairs near the initial path are constrained: circle ``k`` and segment ``i``
are paired when the initial segment's clearance to the circle is below
``near_m`` (default: 3 segment lengths, at least 0.2 m); on the paper-like scene
this cut one refinement from 111-168 ms (all 490 pairs) to 21-30 ms. The
solution is then checked against *all* pairs; any far pair it violates is added
(with every pair near the solution) and the problem solved again (at most
``max_rounds`` solves). The result is certified afterwards in any case.

Polygons and map cells. Each segment is paired with the polygon or map edges within
clearance + ``near_m`` of the initial segment (a bounding-box query; an STRtree on large
maps), with a separating line per pair: ``n . (p - q) >= c + margin`` for both ends
``p`` of the segment and both ends ``q`` of the edge, ``|n|^2 <= 1``. Two segments are
at least c apart exactly when such an ``n`` exists (both are convex), so this is exact
for the continuous path, corners included, and smooth like the circles' form (used
with either ``formulation``). ``n`` starts as the unit vector between the nearest
points of the pair. Edge pairs the solution violates join the set for the next round,
as circle pairs do. :func:`polish` then solves the answer again with finer waypoints
(corners of radius c need them; see there).

Turning bound. ``max_turn_rad`` bounds the angle between consecutive segments
``u``, ``v`` at every interior waypoint. Below pi/2 it is imposed as the
polynomial pair ``tan(max) u.v -+ (u x v) >= 0`` (equivalent to
``angle(u, v) <= max``; smooth, no square root or division), scaled by the squared
segment length so IPOPT's tolerance is in radians; from pi/2 up, as the normalised
``u.v / (|u||v|) >= cos(max)``. Since a turn could hide in a zero-length segment
(where ``u.v = u x v = 0``), every segment is then also kept at least half of
``|goal - start| / (M - 1)`` long, which is below any equally spaced solution's
spacing. The bounded problem is solved from the unbounded optimum (two phases).
Measured on 15 random valid paths of the paper-like scene at 0.1 rad: two phases
with the polynomial form refined 15/15 (median 86 iterations, 115 ms); two phases
with the normalised form 15/15 (104, 156 ms); the polynomial form imposed from the
resampled input directly only 7/15. With equal segments of length ``h`` the bound
limits the discrete curvature to about ``max_turn_rad / h``. The output's turning
angles are checked (within 1e-6 rad) before it is returned. A valid input that
violates the bound may come back longer: the length check below is then skipped.

Output and fallback. The refined waypoints are subdivided linearly (straight
segments between waypoints are the path) to at least ``min_points`` points and
certified. If IPOPT does not report ``Solve_Succeeded`` or
``Solved_To_Acceptable_Level``, or the result does not certify, or misses the
turning bound, or (without a turning bound) it is longer than a valid input,
the input path is returned unchanged with ``refined=False`` and the reason: a
path labelled valid has always passed :func:`certify`.

An input path that is not valid (for example through an obstacle) is still tried
as the initial guess: IPOPT starts from infeasible points without trouble, and if
the result certifies it is returned as refined (``valid=True``); otherwise the
input comes back unchanged, ``valid=False``.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .geometry import certify, path_length, segment_point_distance
from .polygons import segment_segment_distance
from .interrupt import solve_boundary
from .scenario import Scenario

__all__ = ["RefineResult", "refine", "polish", "resample_polyline", "turning_angles", "densify_polyline"]

log = logging.getLogger(__name__)

#: IPOPT return statuses accepted as a solution (the result is certified anyway).
ACCEPTED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

_FORMULATIONS = ("separating", "distance")
#: Most waypoints of :func:`polish`.
MAX_POLISH_WAYPOINTS = 400
#: IPOPT options of a warm start from a converged path (no barrier push off the constraints).
GENTLE_START = {"mu_init": 1e-6, "bound_push": 1e-8, "bound_frac": 1e-8}


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine`.

    path_m: the returned polyline (N, 2), m: the refined path (>= ``min_points``
    points) when ``refined``, else the input path unchanged. length_m: its length.
    refined: True when ``path_m`` is the optimised path. valid, min_clearance_m:
    from :func:`toolkit.geometry.certify` of ``path_m``. status: IPOPT return
    status of the last solve (e.g. ``"Solve_Succeeded"``; ``"Not_Run"`` when no
    solve was attempted). reason: why the input was returned (empty when refined).
    iterations: IPOPT iterations over all solves. wall_time_s: wall-clock time of
    the whole call. initial_length_m: length of the input path. waypoints_m: the
    ``n_waypoints`` optimised waypoints (M, 2) when refined, else the resampled
    initial guess.
    """

    path_m: np.ndarray
    length_m: float
    refined: bool
    valid: bool
    min_clearance_m: float
    status: str
    reason: str
    iterations: int
    wall_time_s: float
    initial_length_m: float
    waypoints_m: np.ndarray | None = None


# ----------------------------------------------------------------------------- helpers


def resample_polyline(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points uniformly spaced in arc length along the polyline ``path`` (N, 2).

    The first and last points are the path's own ends; zero-length segments of the
    input are harmless. A zero-length path gives ``n`` copies of its first point.
    """
    p = np.asarray(path, dtype=float)
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(p[:1], n, axis=0)
    keep = np.concatenate([[True], seg > 0])  # strictly increasing abscissae for interp
    s_k, p_k = s[keep], p[keep]
    target = np.linspace(0.0, s[-1], n)
    out = np.column_stack([np.interp(target, s_k, p_k[:, 0]), np.interp(target, s_k, p_k[:, 1])])
    out[0], out[-1] = p[0], p[-1]
    return out


def turning_angles(points: np.ndarray) -> np.ndarray:
    """Absolute turning angle (rad, in [0, pi]) at each interior vertex of (N, 2): (N-2,).

    The angle between consecutive segment directions; 0 where a segment has zero
    length.
    """
    p = np.asarray(points, dtype=float)
    u, v = p[1:-1] - p[:-2], p[2:] - p[1:-1]
    cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    dot = np.sum(u * v, axis=1)
    return np.abs(np.arctan2(cross, dot))


def densify_polyline(points: np.ndarray, min_points: int) -> np.ndarray:
    """Subdivide each segment of ``points`` (M, 2) into equal pieces: >= ``min_points`` points.

    The polyline (as a set) is unchanged; every input point is kept.
    """
    p = np.asarray(points, dtype=float)
    m = len(p)
    if m < 2 or m >= min_points:
        return p.copy()
    k = math.ceil((min_points - 1) / (m - 1))
    t = np.arange(k) / k  # (k,)
    pieces = p[:-1, None, :] + t[None, :, None] * (p[1:] - p[:-1])[:, None, :]
    return np.vstack([pieces.reshape(-1, 2), p[-1:]])


def _pair_gaps(points: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Clearance (distance - inflated radius) of each segment to each obstacle: (M-1, K)."""
    d = segment_point_distance(points[:-1], points[1:], scenario.centers_m)
    return d - scenario.inflated_radii_m[None, :]


def _initial_normals(points: np.ndarray, seg: np.ndarray, obs: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Unit vectors from each pair's centre to the closest point of its segment: (P, 2)."""
    a, b, c = points[seg], points[seg + 1], centers[obs]
    d = b - a
    dd = np.sum(d * d, axis=1)
    t = np.clip(np.sum((c - a) * d, axis=1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    w = a + t[:, None] * d - c
    norm = np.hypot(w[:, 0], w[:, 1])
    # A segment through the centre: take the segment's left normal.
    perp = np.column_stack([-d[:, 1], d[:, 0]]) / np.where(dd > 0, np.sqrt(dd), 1.0)[:, None]
    perp[dd <= 0] = (1.0, 0.0)
    return np.where((norm > 1e-9)[:, None], w / np.where(norm > 1e-9, norm, 1.0)[:, None], perp)


def _edge_gaps(points: np.ndarray, scenario: Scenario, reach_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(segment, edge, clearance) of every polygon or map edge within ``reach_m`` of a segment.

    The edges come from a bounding-box query (:meth:`toolkit.polygons.PolygonSet.candidate_pairs`,
    an STRtree on large maps); the clearance is the exact segment-edge distance minus
    the scenario clearance, kept where below ``reach_m`` - clearance.
    """
    obst = scenario.polygon_set
    a, b = points[:-1], points[1:]
    seg, edge = obst.candidate_pairs(np.minimum(a, b) - reach_m, np.maximum(a, b) + reach_m)
    d = segment_segment_distance(a[seg], b[seg], obst.edge_start_m[edge], obst.edge_end_m[edge])
    keep = d < reach_m
    return seg[keep], edge[keep], d[keep] - scenario.clearance_m


def _initial_edge_normals(points: np.ndarray, seg: np.ndarray, edge: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Unit vectors from each pair's edge to the nearest point of its segment: (Q, 2).

    The nearest pair of points is one end projected on the other segment; a segment
    that meets its edge takes the edge's normal on the side of the segment's midpoint.
    """
    obst = scenario.polygon_set
    a, b = points[seg], points[seg + 1]
    c, d = obst.edge_start_m[edge], obst.edge_end_m[edge]

    def project(p, u, v):  # nearest point of [u, v] to p
        w = v - u
        ww = np.sum(w * w, axis=1)
        t = np.clip(np.sum((p - u) * w, axis=1) / np.where(ww > 0, ww, 1.0), 0.0, 1.0)
        return u + t[:, None] * w

    # (point on the segment, point on the edge) for the four end projections
    cands = [(a, project(a, c, d)), (b, project(b, c, d)), (project(c, a, b), c), (project(d, a, b), d)]
    gap = np.stack([np.hypot(*(p - q).T) for p, q in cands])  # (4, Q)
    k = np.argmin(gap, axis=0)
    w = np.choose(k[:, None], [p - q for p, q in cands])
    norm = np.hypot(w[:, 0], w[:, 1])
    e = d - c
    left = np.column_stack([-e[:, 1], e[:, 0]]) / np.hypot(e[:, 0], e[:, 1])[:, None]
    side = np.sign(np.sum((0.5 * (a + b) - c) * left, axis=1))
    side[side == 0] = 1.0
    return np.where((norm > 1e-9)[:, None], w / np.where(norm > 1e-9, norm, 1.0)[:, None], side[:, None] * left)


def _ipopt_options(max_iter: int, extra: Mapping[str, Any] | None) -> dict:
    opts: dict[str, Any] = {"print_level": 0, "sb": "yes", "max_iter": int(max_iter)}
    for key, value in (extra or {}).items():
        opts[key[len("ipopt."):] if key.startswith("ipopt.") else key] = value
    return opts


def _solve(init: np.ndarray, scenario: Scenario, seg: np.ndarray, obs: np.ndarray,
           **kwargs: Any) -> tuple[np.ndarray, str, int]:
    """:func:`_solve_ipopt` at a solve boundary: a Ctrl-C anywhere in CasADi (set-up or
    IPOPT, which would swallow it into a status) stops the command."""
    log.debug("refinement: IPOPT solve of %d waypoints", len(init))  # tests time their Ctrl-C on this line
    with solve_boundary():
        return _solve_ipopt(init, scenario, seg, obs, **kwargs)


def _solve_ipopt(init: np.ndarray, scenario: Scenario, seg: np.ndarray, obs: np.ndarray, *,
                 formulation: str, margin_m: float, max_turn_rad: float | None,
                 ipopt_opts: dict, edge_pairs: tuple[np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, str, int]:
    """One IPOPT solve from waypoints ``init`` (M, 2) with the pairs (seg[j], obs[j]) and
    the polygon/map edge pairs ``edge_pairs`` = (segments, edges).

    Returns (waypoints (M, 2) at the last iterate, return status, iterations).
    """
    import casadi as ca

    m = len(init)
    opti = ca.Opti()
    x = opti.variable(m - 2, 2)
    pts = ca.vertcat(ca.DM(init[:1]), x, ca.DM(init[-1:]))  # (M, 2), ends fixed
    d = pts[1:, :] - pts[:-1, :]
    opti.minimize(ca.sumsqr(d))

    lo, hi = scenario.lower_m + margin_m, scenario.upper_m - margin_m
    for j in range(2):
        opti.subject_to(opti.bounded(lo[j], x[:, j], hi[j]))

    normals = None
    if len(seg):
        c = scenario.centers_m[obs]
        r = scenario.inflated_radii_m[obs] + margin_m
        a, b = pts[seg.tolist(), :], pts[(seg + 1).tolist(), :]
        cx, cy, rr = ca.DM(c[:, 0]), ca.DM(c[:, 1]), ca.DM(r)
        if formulation == "separating":
            normals = opti.variable(len(seg), 2)
            nx, ny = normals[:, 0], normals[:, 1]
            opti.subject_to(nx * (a[:, 0] - cx) + ny * (a[:, 1] - cy) >= rr)
            opti.subject_to(nx * (b[:, 0] - cx) + ny * (b[:, 1] - cy) >= rr)
            opti.subject_to(nx ** 2 + ny ** 2 <= 1)
            opti.set_initial(normals, _initial_normals(init, seg, obs, scenario.centers_m))
        else:
            dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
            wx, wy = cx - a[:, 0], cy - a[:, 1]
            t = ca.fmin(ca.fmax((wx * dx + wy * dy) / (dx ** 2 + dy ** 2), 0), 1)
            opti.subject_to((wx - t * dx) ** 2 + (wy - t * dy) ** 2 >= rr ** 2)

    if edge_pairs is not None and len(edge_pairs[0]):
        _add_edge_constraints(opti, pts, init, scenario, *edge_pairs, margin_m)

    if max_turn_rad is not None and m >= 3:
        u, v = d[:-1, :], d[1:, :]
        dot = u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1]
        cross = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
        # A hair tighter than asked, so the bound holds despite IPOPT's tolerances.
        theta = max(1e-6, max_turn_rad - 1e-7)
        if theta < math.pi / 2:
            # |angle(u, v)| <= theta  <=>  dot > 0 and |cross| <= tan(theta) dot: polynomial,
            # scaled by the initial segment length squared so IPOPT's tolerance is ~ radians.
            h2 = float(np.mean(np.sum(np.diff(init, axis=0) ** 2, axis=1)))
            tn = math.tan(theta)
            opti.subject_to((tn * dot - cross) / h2 >= 0)
            opti.subject_to((tn * dot + cross) / h2 >= 0)
        else:
            nrm = ca.sqrt((u[:, 0] ** 2 + u[:, 1] ** 2) * (v[:, 0] ** 2 + v[:, 1] ** 2) + 1e-18)
            opti.subject_to(dot / nrm >= math.cos(theta))
        # A turn could hide in a zero-length segment (u.v = u x v = 0): keep every segment
        # at least half the smallest possible equal spacing, |goal - start| / (M - 1).
        hmin2 = (0.5 * float(np.hypot(*(init[-1] - init[0]))) / (m - 1)) ** 2
        if hmin2 > 0:
            opti.subject_to((d[:, 0] ** 2 + d[:, 1] ** 2) / hmin2 >= 1)

    opti.set_initial(x, init[1:-1])
    opti.solver("ipopt", {"print_time": False, "expand": True}, ipopt_opts)
    try:
        opti.solve()
    except RuntimeError:
        pass  # the status says why; the last iterate is in opti.debug
    stats = opti.stats()
    status = str(stats.get("return_status", "Unknown"))
    iters = int(stats.get("iter_count", 0))
    xv = np.asarray(opti.debug.value(x), dtype=float).reshape(m - 2, 2)
    return np.vstack([init[:1], xv, init[-1:]]), status, iters


def _add_edge_constraints(opti, pts, init: np.ndarray, scenario: Scenario, seg: np.ndarray, edge: np.ndarray,
                          margin_m: float) -> None:
    """Separating lines between each segment and each paired polygon edge.

    Two segments are at least c apart exactly when some unit n has
    n . (p - q) >= c for both ends p of one and both ends q of the other (both are
    convex); with |n| <= 1 the constraint stays exact. The polygon or map cell region
    is the union of its edges' neighbourhoods plus its interior, which a path that
    starts outside cannot reach without nearing an edge; the certificate checks it.
    """
    import casadi as ca

    obst = scenario.polygon_set
    rr = ca.DM(np.full(len(seg), scenario.clearance_m + margin_m))
    normals = opti.variable(len(seg), 2)
    nx, ny = normals[:, 0], normals[:, 1]
    for ends in (seg, seg + 1):
        p = pts[ends.tolist(), :]
        for q in (obst.edge_start_m[edge], obst.edge_end_m[edge]):
            opti.subject_to(nx * (p[:, 0] - ca.DM(q[:, 0])) + ny * (p[:, 1] - ca.DM(q[:, 1])) >= rr)
    opti.subject_to(nx ** 2 + ny ** 2 <= 1)
    opti.set_initial(normals, _initial_edge_normals(init, seg, edge, scenario))


def _snap(wp: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Clip to the bounds (IPOPT may relax them by ~1e-8, more than the certificate's
    1e-9 tolerance) and pin the ends to the scenario's start and goal."""
    wp = np.clip(wp, scenario.lower_m, scenario.upper_m)
    wp[0], wp[-1] = scenario.start_m, scenario.goal_m
    return wp


def _solve_rounds(init: np.ndarray, *, scenario: Scenario, near: float, rounds: int,
                  **kwargs: Any) -> tuple[np.ndarray, str, int]:
    """Solve with the pairs near ``init``; re-solve with far pairs the solution violates.

    Returns (waypoints, status of the last solve, total iterations); stops at the
    first solve whose status is not accepted.
    """
    k_obs = len(scenario.obstacles)
    pairs = (_pair_gaps(init, scenario) < near) if k_obs else np.zeros((len(init) - 1, 0), dtype=bool)
    polys = scenario.polygon_set is not None
    # polygon and map edges: those within clearance + near of the initial path (a box query)
    reach = scenario.clearance_m + near
    edge_keys = np.zeros(0, dtype=np.int64)
    if polys:
        n_edges = scenario.polygon_set.n_edges
        seg_e, edge_e, _ = _edge_gaps(init, scenario, reach)
        edge_keys = np.unique(seg_e.astype(np.int64) * n_edges + edge_e)
    iterations, wp, status = 0, init, "Not_Run"
    for _ in range(rounds):
        seg, obs = np.nonzero(pairs)
        extra = {"edge_pairs": np.divmod(edge_keys, n_edges)} if polys else {}
        wp, status, it = _solve(init, scenario, seg, obs, **kwargs, **extra)
        iterations += it
        if status not in ACCEPTED_STATUSES or not np.all(np.isfinite(wp)) or not (k_obs or polys):
            break
        violated = False
        if k_obs:
            gaps = _pair_gaps(wp, scenario)
            violated = bool(np.any((gaps < 0.5 * kwargs["margin_m"]) & ~pairs))
        if polys:
            seg_e, edge_e, gap_e = _edge_gaps(wp, scenario, reach)
            keys = seg_e.astype(np.int64) * n_edges + edge_e
            violated |= bool(np.any(~np.isin(keys[gap_e < 0.5 * kwargs["margin_m"]], edge_keys)))
        if not violated:
            break
        if k_obs:
            pairs |= gaps < near  # every pair near the solution too, then solve again
        if polys:
            edge_keys = np.union1d(edge_keys, keys)
    return wp, status, iterations


# ----------------------------------------------------------------------------- API


def refine(
    path_m: np.ndarray,
    scenario: Scenario,
    *,
    n_waypoints: int = 50,
    max_turn_rad: float | None = None,
    formulation: str = "separating",
    margin_m: float = 1e-6,
    near_m: float | None = None,
    max_iter: int = 500,
    ipopt_options: Mapping[str, Any] | None = None,
    min_points: int = 200,
    max_rounds: int = 3,
) -> RefineResult:
    """Refine ``path_m`` (N, 2), in m, to a locally shortest path of its homotopy class.

    Parameters
    ----------
    path_m : array (N, 2)
        Initial path from start to goal (dense polyline), used as IPOPT's initial
        guess (a straight-line guess is not good enough round obstacles).
    scenario : Scenario
        Bounds, start, goal, static obstacles and clearance.
    n_waypoints : int
        Number ``M >= 3`` of optimised waypoints, start and goal included.
    max_turn_rad : float, optional
        Bound on the turning angle at every interior waypoint (rad, in (0, pi]).
    formulation : {"separating", "distance"}
        Continuous-clearance constraint: separating lines (default, smooth) or
        the exact point-segment distance with a clamped projection.
    margin_m : float
        Extra clearance (m) required in the problem, so the certificate passes.
    near_m : float, optional
        Pair a segment with a circle when the initial segment's clearance to it is
        below this (m); default ``max(3 * L / (M - 1), 0.2)``. Far pairs violated
        by the solution are added and the problem re-solved.
    max_iter : int
        IPOPT ``max_iter`` (``max_iter=1`` forces a failure, for tests).
    ipopt_options : mapping, optional
        Extra IPOPT options (with or without the ``ipopt.`` prefix); they override
        the quiet defaults ``print_level=0, sb='yes'``.
    min_points : int
        The refined path is subdivided to at least this many points.
    max_rounds : int
        Maximum number of solves (the first plus re-solves with added pairs).

    Returns
    -------
    RefineResult
        See the class. ``refined`` is False, with the input returned unchanged
        and ``reason`` set, when IPOPT fails, the result does not certify, or
        (without ``max_turn_rad``) it is longer than a valid input.

    Raises
    ------
    ValueError
        If ``path_m`` is not a finite (N >= 2, 2) array or an option is out of range.
    """
    t0 = time.perf_counter()
    p_in = np.asarray(path_m, dtype=float)
    if p_in.ndim != 2 or p_in.shape[1] != 2 or len(p_in) < 2:
        raise ValueError(f"path_m must be an (N >= 2, 2) array, got shape {p_in.shape}")
    if not np.all(np.isfinite(p_in)):
        raise ValueError("path_m has non-finite points")
    if int(n_waypoints) != n_waypoints or n_waypoints < 3:
        raise ValueError(f"n_waypoints must be an integer >= 3, got {n_waypoints}")
    if formulation not in _FORMULATIONS:
        raise ValueError(f"formulation must be one of {_FORMULATIONS}, got {formulation!r}")
    if max_turn_rad is not None and not (0 < max_turn_rad <= math.pi):
        raise ValueError(f"max_turn_rad must be in (0, pi], got {max_turn_rad}")
    if not margin_m >= 0:
        raise ValueError(f"margin_m must be >= 0, got {margin_m}")
    n_waypoints = int(n_waypoints)

    initial_len = float(path_length(p_in))
    cert_in = certify(p_in, scenario)

    # Initial guess: the input resampled, with the scenario's own start and goal as ends.
    init = resample_polyline(p_in, n_waypoints)
    init[0], init[-1] = scenario.start_m, scenario.goal_m

    def fallback(status: str, reason: str, iters: int) -> RefineResult:
        return RefineResult(
            path_m=p_in.copy(), length_m=initial_len, refined=False, valid=cert_in.valid,
            min_clearance_m=cert_in.min_clearance_m, status=status, reason=reason,
            iterations=iters, wall_time_s=time.perf_counter() - t0,
            initial_length_m=initial_len, waypoints_m=init,
        )

    if float(path_length(init)) <= 0:
        return fallback("Not_Run", "the path has zero length", 0)

    h = float(path_length(init)) / (n_waypoints - 1)
    near = max(3.0 * h, 0.2) if near_m is None else float(near_m)
    opts = _ipopt_options(max_iter, ipopt_options)
    solve = dict(scenario=scenario, near=near, rounds=max(1, int(max_rounds)), formulation=formulation,
                 margin_m=margin_m, ipopt_opts=opts)

    if max_turn_rad is None:
        wp, status, iterations = _solve_rounds(init, max_turn_rad=None, **solve)
    else:
        # Two phases: the shortest path of the input's class first, then the turning bound
        # from there (far more reliable than imposing it from the start: module docstring).
        wp, status, iterations = _solve_rounds(init, max_turn_rad=None, **solve)
        start_guess = wp if status in ACCEPTED_STATUSES and np.all(np.isfinite(wp)) else init
        wp, status, it2 = _solve_rounds(start_guess, max_turn_rad=max_turn_rad, **solve)
        iterations += it2
    if status not in ACCEPTED_STATUSES or not np.all(np.isfinite(wp)):
        return fallback(status, f"IPOPT failed: {status}", iterations)
    wp = _snap(wp, scenario)
    if max_turn_rad is not None:
        worst = float(turning_angles(wp).max(initial=0.0))
        if worst > max_turn_rad + 1e-6:
            return fallback(status, f"the turning bound is not met ({worst:.6g} > {max_turn_rad:.6g} rad)",
                            iterations)

    out = densify_polyline(wp, min_points)  # straight segments between waypoints are the path
    cert = certify(out, scenario)
    if not cert.valid:
        return fallback(status, f"the refined path does not certify: {cert.reason}", iterations)
    length = float(path_length(out))
    longer = lambda L: L > initial_len + 1e-9  # noqa: E731  (rounding on an already optimal input)
    if cert_in.valid and max_turn_rad is None and longer(length):
        # IPOPT's default barrier start can push a guess that grazes an obstacle across
        # it into a longer class; retry from the same guess with a gentle start.
        gentle = dict(solve, ipopt_opts=dict(opts, **GENTLE_START))
        wp2, status2, it2 = _solve_rounds(init, max_turn_rad=None, **gentle)
        iterations += it2
        if status2 in ACCEPTED_STATUSES and np.all(np.isfinite(wp2)):
            wp2 = _snap(wp2, scenario)
            out2 = densify_polyline(wp2, min_points)
            cert2 = certify(out2, scenario)
            if cert2.valid and path_length(out2) < length:
                wp, out, cert, length, status = wp2, out2, cert2, float(path_length(out2)), status2
        if longer(length):
            return fallback(status, f"the refined path ({length:.6g} m) is longer than the valid input "
                                    f"({initial_len:.6g} m)", iterations)
    return RefineResult(
        path_m=out, length_m=length, refined=True, valid=True, min_clearance_m=cert.min_clearance_m,
        status=status, reason="", iterations=iterations, wall_time_s=time.perf_counter() - t0,
        initial_length_m=initial_len, waypoints_m=wp,
    )


def polish(result: RefineResult, scenario: Scenario, *, spacing_m: float | None = None,
           margin_m: float = 1e-6, max_iter: int = 500, max_rounds: int = 3) -> RefineResult:
    """Solve a refined path again with its waypoints subdivided to about ``spacing_m``.

    A polyline kept outside the clearance arc of a corner is circumscribed round it;
    with equal spacing h its excess over the arc grows like h^2 / clearance per corner,
    and the corners of polygons and map cells have the small radius c, so the 50
    waypoints of :func:`refine` leave about 1e-3 of the length there. The refined
    waypoints are subdivided (the same polyline: a feasible start) to about
    ``spacing_m`` apart (default half the clearance, at most
    :data:`MAX_POLISH_WAYPOINTS`) and solved from there with a warm start
    (:data:`GENTLE_START`; IPOPT's default barrier start throws a converged path
    across obstacles), pairing edges within 2 clearances (circles within one). The
    result replaces ``result`` only when it certifies and is shorter; otherwise
    ``result`` comes back unchanged. Needs ``result.refined``.
    """
    t0 = time.perf_counter()
    if not (result.refined and result.valid) or result.waypoints_m is None:
        return result
    wp = np.asarray(result.waypoints_m, dtype=float)
    spacing = 0.5 * scenario.clearance_m if spacing_m is None else float(spacing_m)
    n_target = min(MAX_POLISH_WAYPOINTS, int(math.ceil(result.length_m / spacing)) + 1) if spacing > 0 else 0
    if n_target <= len(wp):
        return result
    init = densify_polyline(wp, n_target)
    solve = dict(scenario=scenario, near=max(scenario.clearance_m, 1e-3), rounds=max(1, int(max_rounds)),
                 formulation="separating", margin_m=margin_m, ipopt_opts=_ipopt_options(max_iter, GENTLE_START))
    wp2, status, iters = _solve_rounds(init, max_turn_rad=None, **solve)
    if status not in ACCEPTED_STATUSES or not np.all(np.isfinite(wp2)):
        return result
    wp2 = _snap(wp2, scenario)
    out = densify_polyline(wp2, len(result.path_m))
    cert = certify(out, scenario)
    length = float(path_length(out))
    if not cert.valid or length >= result.length_m:
        return result
    return RefineResult(
        path_m=out, length_m=length, refined=True, valid=True, min_clearance_m=cert.min_clearance_m,
        status=status, reason="", iterations=result.iterations + iters,
        wall_time_s=result.wall_time_s + time.perf_counter() - t0, initial_length_m=result.initial_length_m,
        waypoints_m=wp2,
    )
