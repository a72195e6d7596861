"""The exact shortest valid path among circles, polygons and map cells.

The free space is the bounds box minus every obstacle inflated by the clearance c: a
circle of radius r becomes a disc of radius r + c; a polygon (or the obstacle cells
of a map) becomes its Minkowski sum with a disc of radius c, whose boundary is the
edges offset outward by c joined by circular arcs of radius c around the *convex*
corners (only over the corner's cone of outward normals; at a reflex corner the
offset edges simply meet). A shortest path is a taut string: straight segments
tangent to these arcs and discs, joined by pieces of them (an offset edge is the
outer bitangent of the arcs at its two ends). So the graph is a tangent graph over
generalised circles: the inflated discs, and one circle of radius c per convex
corner, usable only inside its cone.

* nodes: start, goal, and the end points of every valid tangent segment;
* segment edges: start-goal, start/goal tangents to every circle, outer and inner
  bitangents of every pair; kept when both ends lie in the box, an end on a corner
  circle lies in its cone, the segment keeps r + c from every disc centre (exact
  segment-point distance) and c from every polygon edge (exact segment-segment
  distance, :func:`toolkit.polygons.segments_clear`);
* arc edges: counter-clockwise between consecutive nodes of a circle, kept when the
  arc lies inside its cone (corner circles), keeps r + c from every disc and c from
  every polygon edge (exact arc-segment distance, below), and stays in the box.

Dijkstra gives the optimum over the graph, which is the true optimum (every graph
path is valid; the taut string is a graph path). The box only removes pieces (its
corners are convex corners of the free space, where a taut string does not bend).
The output polyline draws arcs as circumscribed polygons (every chord tangent to the
arc, so it stays outside it) and is certified by :func:`toolkit.geometry.certify`;
the arc step is refined up to three times if that fails, then
:class:`toolkit.exact.CertificationError` is raised: an invalid path is never returned.

Limits: the graph has O(n^2) candidate tangents for n circles and convex corners; a
scene needing more than :data:`MAX_CANDIDATES` is refused up front (InputError) rather
than exhausting memory (a 2000 x 2000-cell office floor has ~3800 corners: refused; the
bundled office map has 88). Polygons and maps need ``clearance > 0`` (with c = 0 the corner circles are
points and the tests above degenerate; refused with InputError). Exactly touching
inflated obstacles (zero-width pinches) are handled within a 1e-10 m tolerance, not a
tested guarantee. Nothing moves: the static scene only.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .errors import InputError
from .exact import TOL_M, CertificationError, UnreachableError
from .geometry import Certificate, certify, path_length, segment_point_distance
from .polygons import PolygonSet, arc_segment_distance, segments_clear
from .scenario import Scenario

__all__ = ["MapPathPiece", "ExactMapPath", "exact_map_path"]

TWO_PI = 2.0 * math.pi
#: Angular tolerance (rad) of the cone tests (TOL_M, from toolkit.exact, is the length one).
TOL_RAD = 1e-9
#: Weight of zero-length graph edges (scipy drops explicit zeros).
_TINY = 1e-300
#: Most candidate tangent segments one call builds (about 100 bytes each in flight).
MAX_CANDIDATES = 10_000_000


@dataclass(frozen=True)
class MapPathPiece:
    """One piece of the exact path: a segment (``radius_m == 0`` ... see ``kind``) or an arc.

    ``kind``: "segment" (from ``start_m`` to ``end_m``), "circle" (arc on inflated
    circle ``index``) or "corner" (arc of radius c around polygon corner ``index``
    of the scenario's :class:`~toolkit.polygons.PolygonSet`). Arcs: ``center_m``,
    ``radius_m``, ``start_rad``, ``sweep_rad`` (> 0 counter-clockwise).
    """

    kind: str
    start_m: tuple[float, float]
    end_m: tuple[float, float]
    index: int = -1
    center_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0
    start_rad: float = 0.0
    sweep_rad: float = 0.0

    @property
    def length_m(self) -> float:
        if self.kind == "segment":
            return math.hypot(self.end_m[0] - self.start_m[0], self.end_m[1] - self.start_m[1])
        return self.radius_m * abs(self.sweep_rad)


@dataclass(frozen=True, eq=False)
class ExactMapPath:
    """Result of :func:`exact_map_path`.

    ``length_m``: analytic length (the optimum); ``path_m``: dense certified polyline;
    ``polyline_length_m`` its length; ``pieces``; ``certificate``; ``arc_step_rad``
    used; ``graph_nodes``, ``graph_edges``; ``wall_time_s`` (the whole call).
    """

    length_m: float
    path_m: np.ndarray
    polyline_length_m: float
    wall_time_s: float
    certificate: Certificate
    pieces: tuple[MapPathPiece, ...]
    arc_step_rad: float
    graph_nodes: int
    graph_edges: int

    @property
    def valid(self) -> bool:
        return self.certificate.valid

    def to_dict(self) -> dict:
        """JSON-ready summary (``length_m``, ``path_m`` as ``exact --out``)."""
        return {"length_m": self.length_m, "path_m": self.path_m.tolist(),
                "polyline_length_m": self.polyline_length_m, "valid": self.certificate.valid,
                "min_clearance_m": self.certificate.min_clearance_m, "wall_time_s": self.wall_time_s}


# ----------------------------------------------------------------------------- circles


@dataclass(frozen=True, eq=False)
class _Circles:
    """Generalised circles: inflated discs (cone sweep 2 pi) then corner circles."""

    center: np.ndarray  # (n, 2)
    radius: np.ndarray  # (n,)
    cone_from: np.ndarray  # (n,)
    cone_sweep: np.ndarray  # (n,)
    n_discs: int

    def in_cone(self, i: np.ndarray, ang: np.ndarray) -> np.ndarray:
        off = np.mod(ang - self.cone_from[i] + TOL_RAD, TWO_PI) - TOL_RAD
        return off <= self.cone_sweep[i] + TOL_RAD

    def point(self, i: np.ndarray, ang: np.ndarray) -> np.ndarray:
        return self.center[i] + self.radius[i, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)


def _circles(scenario: Scenario, obst: PolygonSet | None) -> _Circles:
    c = scenario.centers_m
    r = scenario.inflated_radii_m
    k = len(r)
    if obst is None or len(obst.corner_m) == 0:
        return _Circles(c, r, np.zeros(k), np.full(k, TWO_PI), k)
    v = len(obst.corner_m)
    return _Circles(np.concatenate([c, obst.corner_m]), np.r_[r, np.full(v, scenario.clearance_m)],
                    np.r_[np.zeros(k), obst.corner_from_rad], np.r_[np.full(k, TWO_PI), obst.corner_sweep_rad], k)


def _candidates(s, g, circ: _Circles):
    """Candidate segments (P, Q, end codes, end angles): code -1 start, -2 goal, >= 0 circle."""
    n = len(circ.radius)
    P, Q, cp, ap, cq, aq = [s[None]], [g[None]], [np.array([-1])], [np.zeros(1)], [np.array([-2])], [np.zeros(1)]
    idx = np.arange(n)
    c, r = circ.center, circ.radius
    if n:
        for code, x in ((-1, s), (-2, g)):
            dv = x - c
            d = np.hypot(dv[:, 0], dv[:, 1])
            th = np.arctan2(dv[:, 1], dv[:, 0])
            al = np.arccos(np.clip(r / np.where(d > 0, d, 1.0), -1.0, 1.0))
            for sign in (1.0, -1.0):
                ang = th + sign * al
                P.append(np.broadcast_to(x, (n, 2)))
                Q.append(circ.point(idx, ang))
                cp.append(np.full(n, code))
                ap.append(np.zeros(n))
                cq.append(idx)
                aq.append(ang)
    if n >= 2:
        i, j = np.triu_indices(n, 1)
        dv = c[j] - c[i]
        d = np.hypot(dv[:, 0], dv[:, 1])
        keep = d > TOL_M  # two cones of one diagonal grid corner share a centre
        i, j, dv, d = i[keep], j[keep], dv[keep], d[keep]
        phi = np.arctan2(dv[:, 1], dv[:, 0])
        outer = d > np.abs(r[i] - r[j])
        beta = np.arccos(np.clip((r[i] - r[j])[outer] / d[outer], -1.0, 1.0))
        inner = d >= r[i] + r[j]
        gam = np.arccos(np.clip((r[i] + r[j])[inner] / d[inner], -1.0, 1.0))
        for sign in (1.0, -1.0):
            a_o = phi[outer] + sign * beta
            a_i = phi[inner] + sign * gam
            for sel, a1, a2 in ((outer, a_o, a_o), (inner, a_i, a_i + math.pi)):
                P.append(circ.point(i[sel], a1))
                Q.append(circ.point(j[sel], a2))
                cp.append(i[sel])
                ap.append(a1)
                cq.append(j[sel])
                aq.append(a2)
    return [np.concatenate(x) for x in (P, Q, cp, ap, cq, aq)]


def _segments_ok(P, Q, cp, ap, cq, aq, circ, scenario, obst):
    lo, hi = scenario.lower_m, scenario.upper_m
    ok = np.all((P >= lo - TOL_M) & (P <= hi + TOL_M) & (Q >= lo - TOL_M) & (Q <= hi + TOL_M), axis=1)
    on_p, on_q = cp >= 0, cq >= 0
    ok[on_p] &= circ.in_cone(cp[on_p], ap[on_p])
    ok[on_q] &= circ.in_cone(cq[on_q], aq[on_q])
    k = circ.n_discs
    if k:
        idx = np.flatnonzero(ok)
        d = segment_point_distance(P[idx], Q[idx], circ.center[:k])
        ok[idx] = np.all(d >= circ.radius[:k] - TOL_M, axis=1)
    if obst is not None:
        idx = np.flatnonzero(ok)
        ok[idx] = segments_clear(P[idx], Q[idx], obst, scenario.clearance_m, TOL_M)
    return ok


def _arcs_ok(ci, a0, sweep, circ: _Circles, scenario: Scenario, obst: PolygonSet | None) -> np.ndarray:
    """(A,) bool: the ccw arcs (circle ci, from a0, sweep) are valid pieces of a path."""
    full = circ.cone_sweep[ci] >= TWO_PI
    ok = full | (circ.in_cone(ci, a0) & (np.mod(a0 - circ.cone_from[ci] + TOL_RAD, TWO_PI) - TOL_RAD + sweep
                                         <= circ.cone_sweep[ci] + TOL_RAD))
    k = circ.n_discs
    c, r = circ.center, circ.radius
    lo, hi = scenario.lower_m, scenario.upper_m
    # each disc (and each box side) cuts one open interval out of the circle; the arc ends
    # are valid, so the arc meets it iff the interval's centre angle lies inside the arc
    centres = []
    if k:
        dv = c[None, :k, :] - c[ci][:, None, :]
        d = np.hypot(dv[..., 0], dv[..., 1])
        overlap = (d < r[ci][:, None] + r[None, :k] - TOL_M) & (d > 0)
        centres.append(np.where(overlap, np.arctan2(dv[..., 1], dv[..., 0]), np.nan))
    rc, cc = r[ci], c[ci]
    centres.append(np.column_stack([
        np.where(cc[:, 0] - rc < lo[0] - TOL_M, math.pi, np.nan),
        np.where(cc[:, 0] + rc > hi[0] + TOL_M, 0.0, np.nan),
        np.where(cc[:, 1] - rc < lo[1] - TOL_M, -0.5 * math.pi, np.nan),
        np.where(cc[:, 1] + rc > hi[1] + TOL_M, 0.5 * math.pi, np.nan)]))
    fc = np.concatenate(centres, axis=1)
    with np.errstate(invalid="ignore"):
        t = np.mod(fc - a0[:, None], TWO_PI)
        ok &= ~np.any((t > 0.0) & (t < sweep[:, None]), axis=1)
    if obst is not None and np.any(ok):
        idx = np.flatnonzero(ok)
        reach = scenario.clearance_m - TOL_M
        qi, ei = obst.candidate_pairs(cc[idx] - rc[idx, None] - reach, cc[idx] + rc[idx, None] + reach)
        if len(qi):
            a = idx[qi]
            d = arc_segment_distance(c[ci[a]], r[ci[a]], a0[a], sweep[a], obst.edge_start_m[ei], obst.edge_end_m[ei])
            ok[a[d < reach]] = False
    return ok


@dataclass
class _Graph:
    n: int
    xy: np.ndarray
    circ: np.ndarray
    ang: np.ndarray
    eu: np.ndarray
    ev: np.ndarray
    ew: np.ndarray
    es: np.ndarray


def _graph(scenario: Scenario, circ: _Circles, obst: PolygonSet | None) -> _Graph:
    s, g = np.asarray(scenario.start_m, float), np.asarray(scenario.goal_m, float)
    P, Q, cp, ap, cq, aq = _candidates(s, g, circ)
    ok = _segments_ok(P, Q, cp, ap, cq, aq, circ, scenario, obst)
    P, Q, cp, ap, cq, aq = P[ok], Q[ok], cp[ok], ap[ok], cq[ok], aq[ok]
    on_p, on_q = cp >= 0, cq >= 0
    n_p = int(on_p.sum())
    u = np.where(cp == -1, 0, 1)
    v = np.where(cq == -1, 0, 1)
    u[on_p] = 2 + np.arange(n_p)
    v[on_q] = 2 + n_p + np.arange(int(on_q.sum()))
    xy = np.concatenate([s[None], g[None], P[on_p], Q[on_q]])
    node_circ = np.concatenate([[-1, -1], cp[on_p], cq[on_q]]).astype(int)
    ang = np.mod(np.concatenate([[0.0, 0.0], ap[on_p], aq[on_q]]), TWO_PI)
    seg_w = np.hypot(*(Q - P).T) if len(P) else np.zeros(0)
    nodes = np.flatnonzero(node_circ >= 0)
    order = nodes[np.lexsort((ang[nodes], node_circ[nodes]))]
    oc = node_circ[order]
    a_from = a_to = np.zeros(0, int)
    sweep = np.zeros(0)
    if len(order) >= 2:
        first = np.r_[True, oc[1:] != oc[:-1]]
        last = np.r_[oc[1:] != oc[:-1], True]
        gstart = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
        nxt = np.where(last, gstart, np.arange(len(order)) + 1)
        multi = ~(first & last)
        a_from, a_to = order[multi], order[nxt[multi]]
        sweep = np.mod(ang[a_to] - ang[a_from], TWO_PI)
        good = _arcs_ok(node_circ[a_from], ang[a_from], sweep, circ, scenario, obst)
        a_from, a_to, sweep = a_from[good], a_to[good], sweep[good]
    arc_w = circ.radius[node_circ[a_from]] * sweep
    return _Graph(n=len(xy), xy=xy, circ=node_circ, ang=ang,
                  eu=np.r_[u, a_from].astype(int), ev=np.r_[v, a_to].astype(int),
                  ew=np.r_[seg_w, arc_w], es=np.r_[np.zeros(len(seg_w)), sweep])


def _shortest_steps(graph: _Graph) -> list[tuple[int, bool]]:
    """(edge index, traversed forward) of the shortest path from node 0 to node 1."""
    ne = len(graph.ew)
    rows = np.r_[graph.eu, graph.ev]
    cols = np.r_[graph.ev, graph.eu]
    w = np.maximum(np.r_[graph.ew, graph.ew], _TINY)
    eid = np.r_[np.arange(ne), np.arange(ne)]
    # keep the lightest of parallel edges, remembering which it was
    key = rows.astype(np.int64) * graph.n + cols
    order = np.lexsort((w, key))
    first = np.r_[True, key[order][1:] != key[order][:-1]][:len(order)]
    pick = order[first]
    mat = csr_matrix((w[pick], (rows[pick], cols[pick])), shape=(graph.n, graph.n))
    dist, pred = dijkstra(mat, directed=True, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        raise UnreachableError("goal is unreachable: the obstacles inflated by the clearance and the bounds "
                          "separate it from the start")
    lookup = dict(zip(key[pick].tolist(), pick.tolist()))
    nodes = [1]
    while nodes[-1] != 0:
        nodes.append(int(pred[nodes[-1]]))
    nodes.reverse()
    steps = []
    for a, b in zip(nodes[:-1], nodes[1:]):
        j = lookup[a * graph.n + b]
        steps.append((int(eid[j]), bool(j < ne)))
    return steps


# ----------------------------------------------------------------------------- polyline


def _arc_points(piece: MapPathPiece, step: float) -> np.ndarray:
    """Circumscribed polygon of an arc (after its start), split at the axis directions."""
    sgn = 1.0 if piece.sweep_rad >= 0 else -1.0
    total = abs(piece.sweep_rad)
    axes = np.mod(sgn * (np.arange(4) * 0.5 * math.pi - piece.start_rad), TWO_PI)
    cuts = np.unique(np.r_[axes[(axes > 1e-12) & (axes < total - 1e-12)], total])
    cx, cy = piece.center_m
    out, t0 = [], 0.0
    for t1 in cuts:
        nseg = max(1, math.ceil((t1 - t0) / step - 1e-9))
        h = (t1 - t0) / (2 * nseg)
        a = piece.start_rad + sgn * (t0 + (2 * np.arange(nseg) + 1) * h)
        rad = piece.radius_m / math.cos(h)
        out.append(np.column_stack([cx + rad * np.cos(a), cy + rad * np.sin(a)]))
        ae = piece.start_rad + sgn * t1
        out.append([[cx + piece.radius_m * math.cos(ae), cy + piece.radius_m * math.sin(ae)]])
        t0 = t1
    return np.concatenate([np.asarray(o, float) for o in out])


def _polyline(pieces, start, step, min_points) -> np.ndarray:
    pts = [np.asarray(start, float)[None]]
    for piece in pieces:
        pts.append(np.asarray([piece.end_m], float) if piece.kind == "segment" else _arc_points(piece, step))
    p = np.concatenate(pts)
    p = p[np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 0.0]]
    if len(p) == 1:
        p = np.repeat(p, 2, axis=0)
    if len(p) < min_points:  # subdivide straight runs evenly
        seg = np.hypot(*np.diff(p, axis=0).T)
        k = np.maximum(1, np.ceil(seg / (seg.sum() / (min_points - 1)) - 1e-9).astype(int))
        frac = np.concatenate([np.arange(ki) / ki for ki in k])
        p = np.concatenate([np.repeat(p[:-1], k, axis=0) + frac[:, None] * np.repeat(np.diff(p, axis=0), k, axis=0),
                            p[-1:]])
    return p


def _pieces(graph: _Graph, steps, circ: _Circles) -> list[MapPathPiece]:
    out = []
    for e, forward in steps:
        a, b = (graph.eu[e], graph.ev[e]) if forward else (graph.ev[e], graph.eu[e])
        pa, pb = tuple(map(float, graph.xy[a])), tuple(map(float, graph.xy[b]))
        if graph.es[e] == 0.0:
            if graph.ew[e] > 0.0:
                out.append(MapPathPiece("segment", pa, pb))
            continue
        ci = int(graph.circ[a])
        kind, index = ("circle", ci) if ci < circ.n_discs else ("corner", ci - circ.n_discs)
        out.append(MapPathPiece(kind, pa, pb, index, tuple(map(float, circ.center[ci])), float(circ.radius[ci]),
                                float(graph.ang[a]), float(graph.es[e] if forward else -graph.es[e])))
    return out


# ----------------------------------------------------------------------------- API


def exact_map_path(scenario: Scenario, *, arc_step_rad: float = 0.01, min_points: int = 200) -> ExactMapPath:
    """The exact shortest valid path of ``scenario``: circles, polygons, map cells, bounds.

    Parameters
    ----------
    scenario : Scenario
        Polygons or a map need ``clearance_m > 0``.
    arc_step_rad : float
        Largest angle of one chord of the output polyline along an arc.
    min_points : int
        ``path_m`` has at least this many points.

    Raises
    ------
    toolkit.exact.UnreachableError
        The goal cannot be reached.
    InputError
        Polygons or a map with zero clearance; bad options.
    toolkit.exact.CertificationError
        The polyline failed :func:`certify` even after refining the arc step.
    """
    if not (math.isfinite(arc_step_rad) and arc_step_rad > 0):
        raise InputError(f"arc_step_rad: must be a positive number, got {arc_step_rad}")
    if min_points < 2:
        raise InputError(f"min_points: must be >= 2, got {min_points}")
    obst = scenario.polygon_set
    if obst is not None and not scenario.clearance_m > 1e3 * TOL_M:
        raise InputError("clearance: the exact path among polygons or map cells needs clearance > 0")
    t_begin = time.perf_counter()
    circ = _circles(scenario, obst)
    n = len(circ.radius)
    if 2 * n * (n - 1) + 4 * n > MAX_CANDIDATES:
        raise InputError(f"exact_map_path: {n} circles and convex corners need {2 * n * (n - 1) + 4 * n:.3g} "
                         f"candidate tangents (limit {MAX_CANDIDATES:.3g}, ~100 bytes each); crop the map")
    graph = _graph(scenario, circ, obst)
    pieces = _pieces(graph, _shortest_steps(graph), circ)
    length = float(sum(p.length_m for p in pieces))
    step = float(arc_step_rad)
    for _attempt in range(4):
        path = _polyline(pieces, scenario.start_m, step, min_points)
        path[0], path[-1] = scenario.start_m, scenario.goal_m
        cert = certify(path, scenario)
        if cert.valid:
            break
        step /= 4.0
    else:
        raise CertificationError(f"exact path polyline failed certification: {cert.reason}")
    path.setflags(write=False)
    return ExactMapPath(length_m=length, path_m=path, polyline_length_m=float(path_length(path)),
                        wall_time_s=time.perf_counter() - t_begin, certificate=cert, pieces=tuple(pieces),
                        arc_step_rad=step, graph_nodes=graph.n, graph_edges=len(graph.ew))
