"""The exact shortest valid path: tangent visibility graph + Dijkstra.

The free space is the bounds box minus the open discs of radius ``radius + clearance``
(overlapping discs form unions). A shortest path in it is a taut string: straight
segments tangent to the discs, joined by arcs along disc boundaries. The graph here
has exactly those pieces:

* nodes: the start, the goal, and every tangent point on a circle;
* segment edges: start-goal, start/goal-circle tangents (2 per circle), circle-circle
  bitangents (2 outer, and 2 inner when the circles are apart), each kept only if
  both ends lie in the box (the box is convex, so the whole segment does) and its
  exact distance to every disc centre is >= the inflated radius;
* arc edges: along each circle between consecutive tangent points on it, kept only
  if the arc stays out of every other disc and inside the box. The test is exact and
  cheap: the part of circle ``i`` inside disc ``j`` (or outside one box side) is one
  open angular interval; both arc ends lie outside it (they are valid tangent
  points), so the arc meets it iff the interval's centre angle lies inside the arc.

Dijkstra (scipy.sparse.csgraph) gives the optimum over the graph, and the optimum over
the graph is the true optimum: every graph path is a valid path, and the true shortest
path is a graph path.

The bounds
----------
Box corners and the points where a circle crosses a box side are *convex* corners of
the free space (interior angle < 180 degrees; at a crossing the blocked set is
locally the union of two half-planes). A taut string never bends at a convex corner,
and a flat wall cannot bend it either, so the box only *removes* pieces (segments with
an end outside, arcs that leave the box) and never adds a node: no box-corner or
wall nodes are needed, and none are used. A path may still run along a wall, as a
straight tangent segment that lies on it. The tests check this claim against a brute
force that does include box corners and sampled wall points as nodes.

Output polyline
---------------
A chord between two points of a circle cuts inside it, so arcs are drawn as a
*circumscribed* polygon: each sub-arc of sweep ``s`` is cut into ``n = ceil(s / step)``
pieces and vertices are placed at radius ``r / cos(h)``, ``h = s / (2 n)``, half-way
between tangency angles; every chord is then tangent to the circle. Arcs are first
split at the four axis directions (so the polygon stays in the bounding box of its
sub-arc, hence in the box: this matters where an arc grazes a wall) and at the
direction of every other circle centre (so the polygon is tangent at the point
closest to a neighbour; the tangent points of the bitangents to a near neighbour
bracket the narrow gap anyway). The polygon's length is ``2 n r tan(h)`` against the arc's
``2 n r h``: relative excess ``~ h^2 / 3`` (``8e-6`` for the default step 0.01 rad).
``length_m`` is the analytic length; ``polyline_length_m`` that of ``path_m``.
The polyline is certified with :func:`toolkit.geometry.certify`; if it fails (a
neighbour closer to an arc than the polygon bulge ``r h^2 / 2``) the step is refined
up to three times, then :class:`CertificationError` is raised. An invalid path is
never returned.

Not supported / limits: nothing beyond circles and the box (no polygonal obstacles,
no moving obstacles: the static scene only); exactly touching circles (a zero-width
pinch) and circles exactly touching a wall are passable in principle and handled
within a 1e-10 m tolerance, but such degenerate scenes are not a tested guarantee.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from .geometry import Certificate, certify, path_length
from .errors import InputError, SolveError
from .scenario import Scenario, ScenarioError, check_endpoints

__all__ = [
    "UnreachableError",
    "CertificationError",
    "Segment",
    "Arc",
    "ExactPath",
    "exact_shortest_path",
]

TWO_PI = 2.0 * math.pi
#: Geometric tolerance (m) of the visibility tests; well inside geometry.CERT_TOL_M.
TOL_M = 1e-10
#: Weight given to zero-length graph edges (scipy treats explicit zeros as no edge).
_TINY = 1e-300


class UnreachableError(InputError):
    """No valid path joins the start and the goal: the scenario itself admits none."""


class CertificationError(SolveError):
    """The polyline of the exact path failed :func:`certify` (should not happen)."""


@dataclass(frozen=True)
class Segment:
    """A straight piece of the exact path, from ``start_m`` to ``end_m`` (m)."""

    start_m: tuple[float, float]
    end_m: tuple[float, float]

    @property
    def length_m(self) -> float:
        return math.hypot(self.end_m[0] - self.start_m[0], self.end_m[1] - self.start_m[1])


@dataclass(frozen=True)
class Arc:
    """An arc of the exact path along obstacle ``obstacle`` (index in the scenario).

    ``radius_m`` is the inflated radius (radius + clearance); the arc starts at angle
    ``start_rad`` about ``center_m`` and sweeps ``sweep_rad`` (> 0 counter-clockwise).
    """

    obstacle: int
    center_m: tuple[float, float]
    radius_m: float
    start_rad: float
    sweep_rad: float

    @property
    def length_m(self) -> float:
        return self.radius_m * abs(self.sweep_rad)

    def point(self, angle_rad: float) -> tuple[float, float]:
        return (self.center_m[0] + self.radius_m * math.cos(angle_rad),
                self.center_m[1] + self.radius_m * math.sin(angle_rad))

    @property
    def start_m(self) -> tuple[float, float]:
        return self.point(self.start_rad)

    @property
    def end_m(self) -> tuple[float, float]:
        return self.point(self.start_rad + self.sweep_rad)


@dataclass(frozen=True, eq=False)
class ExactPath:
    """Result of :func:`exact_shortest_path`.

    ``length_m``: analytic length (segments + arcs), the true optimum.
    ``path_m``: dense (N >= ``min_points``, 2) polyline, certified valid.
    ``polyline_length_m``: length of ``path_m`` (>= ``length_m``, excess ~ h^2/3).
    ``pieces``: the path as :class:`Segment` and :class:`Arc` pieces, start to goal.
    ``certificate``: :func:`certify` of ``path_m``. ``arc_step_rad``: the step used
    (smaller than asked only if certification needed a refinement).
    ``graph_nodes``, ``graph_edges``: size of the visibility graph.
    ``wall_time_s``: the whole call, certification included.
    """

    length_m: float
    path_m: np.ndarray
    polyline_length_m: float
    wall_time_s: float
    certificate: Certificate
    pieces: tuple[Segment | Arc, ...]
    arc_step_rad: float
    graph_nodes: int
    graph_edges: int

    @property
    def valid(self) -> bool:
        return self.certificate.valid

    @property
    def obstacles_touched(self) -> tuple[int, ...]:
        """Obstacles the path wraps around (has an arc on), in path order."""
        out: list[int] = []
        for p in self.pieces:
            if isinstance(p, Arc) and p.obstacle not in out:
                out.append(p.obstacle)
        return tuple(out)

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``exact --out`` contract: ``length_m``, ``path_m``)."""
        return {
            "length_m": self.length_m,
            "path_m": self.path_m.tolist(),
            "polyline_length_m": self.polyline_length_m,
            "valid": self.certificate.valid,
            "min_clearance_m": self.certificate.min_clearance_m,
            "wall_time_s": self.wall_time_s,
        }


# ----------------------------------------------------------------------------- graph


def _keep_uncovered(c: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Indices of the circles not contained in another one (duplicates: keep the first)."""
    k = len(r)
    if k == 0:
        return np.arange(0)
    d = np.hypot(*(c[None, :, :] - c[:, None, :]).transpose(2, 0, 1))  # d[i, j]
    covers = d + r[None, :] <= r[:, None] + TOL_M  # covers[i, j]: disc j inside disc i
    np.fill_diagonal(covers, False)
    i_lt_j = np.arange(k)[:, None] < np.arange(k)[None, :]
    dropped = np.any(covers & (~covers.T | i_lt_j), axis=0)
    return np.flatnonzero(~dropped)


def _tangent_candidates(s, g, c, r):
    """All candidate segments: (P, Q, code_p, ang_p, code_q, ang_q).

    code -1 is the start, -2 the goal, >= 0 a circle (then ang is the angle of the
    end on it).
    """
    k = len(r)
    P, Q, cp, ap, cq, aq = [s[None]], [g[None]], [np.array([-1])], [np.zeros(1)], [np.array([-2])], [np.zeros(1)]
    idx = np.arange(k)

    def on(ci, ang):
        return c[ci] + r[ci, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    if k:
        for code, x in ((-1, s), (-2, g)):
            v = x - c
            d = np.hypot(v[:, 0], v[:, 1])
            th = np.arctan2(v[:, 1], v[:, 0])
            al = np.arccos(np.clip(r / np.where(d > 0, d, 1.0), -1.0, 1.0))
            for sign in (1.0, -1.0):
                ang = th + sign * al
                P.append(np.broadcast_to(x, (k, 2)))
                Q.append(on(idx, ang))
                cp.append(np.full(k, code))
                ap.append(np.zeros(k))
                cq.append(idx)
                aq.append(ang)
    if k >= 2:
        i, j = np.triu_indices(k, 1)
        dv = c[j] - c[i]
        d = np.hypot(dv[:, 0], dv[:, 1])
        phi = np.arctan2(dv[:, 1], dv[:, 0])
        ri, rj = r[i], r[j]
        outer = d > np.abs(ri - rj)
        beta = np.arccos(np.clip((ri - rj)[outer] / d[outer], -1.0, 1.0))
        inner = d >= ri + rj
        gam = np.arccos(np.clip((ri + rj)[inner] / d[inner], -1.0, 1.0))
        for sign in (1.0, -1.0):
            a_o = phi[outer] + sign * beta
            a_i = phi[inner] + sign * gam
            for sel, a1, a2 in ((outer, a_o, a_o), (inner, a_i, a_i + math.pi)):
                P.append(on(i[sel], a1))
                Q.append(on(j[sel], a2))
                cp.append(i[sel])
                ap.append(a1)
                cq.append(j[sel])
                aq.append(a2)
    return (np.concatenate(P), np.concatenate(Q), np.concatenate(cp), np.concatenate(ap),
            np.concatenate(cq), np.concatenate(aq))


def _forbidden_centres(c, r, lo, hi):
    """The open intervals of each circle that lie inside another disc or outside a box
    side, as (owner circle, centre angle) pairs: (F,) int and (F,) float, F ~ O(K)."""
    k = len(r)
    if k == 0:
        return np.zeros(0, int), np.zeros(0)
    i, j = _overlapping_pairs(c, r)
    dv = c[j] - c[i]  # c_j - c_i for the pair (i, j)
    owners = [i, np.arange(k), np.arange(k), np.arange(k), np.arange(k)]
    angles = [np.arctan2(dv[:, 1], dv[:, 0]), np.full(k, math.pi), np.zeros(k), np.full(k, -0.5 * math.pi),
              np.full(k, 0.5 * math.pi)]
    keep = [np.ones(len(i), bool), c[:, 0] - r < lo[0] - TOL_M, c[:, 0] + r > hi[0] + TOL_M,
            c[:, 1] - r < lo[1] - TOL_M, c[:, 1] + r > hi[1] + TOL_M]
    return (np.concatenate([o[m] for o, m in zip(owners, keep)]),
            np.concatenate([a[m] for a, m in zip(angles, keep)]))


def _overlapping_pairs(c, r):
    """Ordered pairs (i, j), i != j, of discs that overlap by more than TOL_M (KD-tree)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if not len(pairs):
        return np.zeros(0, int), np.zeros(0, int)
    i, j = np.concatenate([pairs[:, 0], pairs[:, 1]]), np.concatenate([pairs[:, 1], pairs[:, 0]])
    dv = c[j] - c[i]
    over = np.hypot(dv[:, 0], dv[:, 1]) < r[i] + r[j] - TOL_M
    return i[over], j[over]


def _arcs_blocked(ci, start, sweep, owner, centre_angle, k):
    """Whether each arc (circle ``ci``, ccw from ``start`` by ``sweep``) meets a forbidden
    interval of its circle: one of the circle's interval centres lies inside the arc."""
    order = np.argsort(owner, kind="stable")
    owner, centre_angle = owner[order], centre_angle[order]
    first = np.searchsorted(owner, np.arange(k + 1))
    counts = np.diff(first)[ci]
    arc = np.repeat(np.arange(len(ci)), counts)
    idx = np.arange(len(arc)) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(first[ci], counts)
    t = np.mod(centre_angle[idx] - start[arc], TWO_PI)
    hit = (t > 0.0) & (t < sweep[arc])
    return np.bincount(arc[hit], minlength=len(ci)) > 0


#: Pair distances per chunk of the exact segment test (bounds memory: ~100 MB).
_CHUNK_PAIRS = 1 << 21
#: Survivors of the sampled rejection at which the exact test takes over.
_EXACT_TEST_SURVIVORS = 20_000


def _segments_clear(P, Q, c, r, lo, hi) -> np.ndarray:
    """Whether each segment [P, Q] keeps distance >= r - TOL_M from every centre: (S,) bool.

    Exact, in O(S + K) memory per chunk. Two stages: (1) a rejection that can only be
    right: points sampled along the segment (coarse to fine) that fall in a grid cell
    lying wholly inside a disc prove the segment blocked; (2) the exact segment-centre
    distance (the formula of :func:`toolkit.geometry.segment_point_distance`) for the
    survivors, against the discs a KD-tree finds within reach of each segment.
    """
    alive = np.arange(len(P))
    grid = _CoreGrid(c, r, lo, hi)
    length = np.hypot(*(Q - P).T)
    spacing = float(max(hi - lo)) / 8.0
    while len(alive) > _EXACT_TEST_SURVIVORS and spacing >= grid.cell:
        alive = alive[~grid.blocks(P[alive], Q[alive], length[alive], spacing)]
        spacing /= 2.0
    ok = np.zeros(len(P), bool)
    ok[alive] = _exact_clear(P[alive], Q[alive], length[alive], c, r)
    return ok


class _CoreGrid:
    """Cells (side ``cell``, m) lying wholly inside some disc by more than TOL_M."""

    def __init__(self, c, r, lo, hi):
        span = hi - lo
        self.cell = float(max(r.min() / 4.0, float(max(span)) / 4096.0))
        self.lo = lo
        n = np.floor(span / self.cell).astype(int) + 1
        self.core = np.zeros(n, bool)
        half_diag = self.cell * math.sqrt(0.5)
        for (cx, cy), rad in zip(c, r):
            inner = rad - TOL_M - half_diag - 1e-9 * max(1.0, rad)
            if inner <= 0:
                continue
            i0, i1 = (np.clip(np.floor((np.array([cx - inner, cx + inner]) - lo[0]) / self.cell), 0, n[0] - 1)
                      .astype(int))
            j0, j1 = (np.clip(np.floor((np.array([cy - inner, cy + inner]) - lo[1]) / self.cell), 0, n[1] - 1)
                      .astype(int))
            xs = lo[0] + (np.arange(i0, i1 + 1) + 0.5) * self.cell
            ys = lo[1] + (np.arange(j0, j1 + 1) + 0.5) * self.cell
            inside = np.hypot(xs[:, None] - cx, ys[None, :] - cy) <= inner
            self.core[i0:i1 + 1, j0:j1 + 1] |= inside

    def blocks(self, P, Q, length, spacing) -> np.ndarray:
        """Segments with a sample point (every ``spacing`` m) in a core cell: (S,) bool."""
        out = np.zeros(len(P), bool)
        n = np.maximum(1, np.ceil(length / spacing)).astype(np.int64)
        ends = np.cumsum(n)
        flat = self.core.ravel()
        top = np.array(self.core.shape) - 1
        s0 = 0
        while s0 < len(P):  # chunks of about _CHUNK_PAIRS sample points
            s1 = max(s0 + 1, int(np.searchsorted(ends, (ends[s0 - 1] if s0 else 0) + _CHUNK_PAIRS, side="right")))
            cnt = n[s0:s1]
            start = np.cumsum(cnt) - cnt
            g0 = (P[s0:s1] - self.lo) / self.cell  # in cells
            step = (Q[s0:s1] - P[s0:s1]) / (self.cell * cnt[:, None])
            k = np.arange(int(cnt.sum())) - np.repeat(start, cnt) + 0.5
            x = np.repeat(g0, cnt, axis=0) + k[:, None] * np.repeat(step, cnt, axis=0)
            inside = np.all((x >= 0.0) & (x < top + 1), axis=1)  # a point off the grid proves nothing
            ix = np.minimum(np.maximum(x, 0.0), top).astype(np.int64)
            hit = flat[ix[:, 0] * self.core.shape[1] + ix[:, 1]] & inside
            out[s0:s1] = np.add.reduceat(hit, start) > 0
            s0 = s1
        return out


def _exact_clear(P, Q, length, c, r) -> np.ndarray:
    """Exact test of each segment against the discs within reach of it (KD-tree)."""
    from scipy.spatial import cKDTree

    ok = np.ones(len(P), bool)
    if not len(P):
        return ok
    tree = cKDTree(c)
    reach = 0.5 * length + float(r.max()) + 1e-6
    mid = 0.5 * (P + Q)
    step = max(1, _CHUNK_PAIRS // 64)
    for s0 in range(0, len(P), step):
        near = tree.query_ball_point(mid[s0:s0 + step], reach[s0:s0 + step], return_sorted=False)
        cnt = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(near))
        if not cnt.sum():
            continue
        seg = np.repeat(np.arange(s0, s0 + len(near)), cnt)
        obs = np.fromiter((j for x in near for j in x), dtype=np.int64, count=int(cnt.sum()))
        # the arithmetic of geometry.segment_point_distance, pair by pair (same rounding)
        ax, ay = P[seg, 0], P[seg, 1]
        dx, dy = Q[seg, 0] - ax, Q[seg, 1] - ay
        wx, wy = c[obs, 0] - ax, c[obs, 1] - ay
        dd = dx * dx + dy * dy
        t = (wx * dx + wy * dy) / np.where(dd > 0, dd, 1.0)
        np.clip(t, 0.0, 1.0, out=t)
        ex, ey = wx - t * dx, wy - t * dy
        bad = np.sqrt(ex * ex + ey * ey) < r[obs] - TOL_M
        ok[seg[bad]] = False
    return ok


@dataclass
class _Graph:
    n: int
    xy: np.ndarray  # (n, 2) node positions
    circ: np.ndarray  # (n,) circle (kept index) or -1
    ang: np.ndarray  # (n,) angle on the circle, in [0, 2pi)
    eu: np.ndarray  # edges: from, to, weight, sweep (0: segment; > 0: ccw arc from eu)
    ev: np.ndarray
    ew: np.ndarray
    es: np.ndarray


def _build_graph(s, g, c, r, lo, hi) -> _Graph:
    P, Q, cp, ap, cq, aq = _tangent_candidates(s, g, c, r)
    ok = np.all((P >= lo - TOL_M) & (P <= hi + TOL_M) & (Q >= lo - TOL_M) & (Q <= hi + TOL_M), axis=1)
    if len(r):
        ok[ok] = _segments_clear(P[ok], Q[ok], c, r, lo, hi)
    P, Q, cp, ap, cq, aq = P[ok], Q[ok], cp[ok], ap[ok], cq[ok], aq[ok]
    m = len(P)
    # nodes: 0 start, 1 goal, then one per circle end of a valid segment
    on_p, on_q = cp >= 0, cq >= 0
    n_p, n_q = int(on_p.sum()), int(on_q.sum())
    u = np.where(cp == -1, 0, 1)
    v = np.where(cq == -1, 0, 1)
    u[on_p] = 2 + np.arange(n_p)
    v[on_q] = 2 + n_p + np.arange(n_q)
    n = 2 + n_p + n_q
    xy = np.concatenate([s[None], g[None], P[on_p], Q[on_q]])
    circ = np.concatenate([[-1, -1], cp[on_p], cq[on_q]]).astype(int)
    ang = np.mod(np.concatenate([[0.0, 0.0], ap[on_p], aq[on_q]]), TWO_PI)
    seg_w = np.hypot(*(Q - P).T) if m else np.zeros(0)

    # arcs between consecutive tangent points on each circle (ccw)
    nodes = np.flatnonzero(circ >= 0)
    order = nodes[np.lexsort((ang[nodes], circ[nodes]))]
    oc = circ[order]
    if len(order) >= 2:
        first = np.r_[True, oc[1:] != oc[:-1]]
        last = np.r_[oc[1:] != oc[:-1], True]
        gstart = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
        nxt = np.where(last, gstart, np.arange(len(order)) + 1)
        single = first & last
        a_from, a_to = order[~single], order[nxt[~single]]
        sweep = np.mod(ang[a_to] - ang[a_from], TWO_PI)
        ci = circ[a_from]
        owner, centre_angle = _forbidden_centres(c, r, lo, hi)
        bad = _arcs_blocked(ci, ang[a_from], sweep, owner, centre_angle, len(r))
        a_from, a_to, sweep, ci = a_from[~bad], a_to[~bad], sweep[~bad], ci[~bad]
        arc_w = r[ci] * sweep
    else:
        a_from = a_to = np.zeros(0, int)
        sweep = arc_w = np.zeros(0)
    return _Graph(
        n=n, xy=xy, circ=circ, ang=ang,
        eu=np.concatenate([u, a_from]).astype(int), ev=np.concatenate([v, a_to]).astype(int),
        ew=np.concatenate([seg_w, arc_w]), es=np.concatenate([np.zeros(m), sweep]),
    )


def _shortest(graph: _Graph) -> tuple[list[int], list[tuple[int, bool]]]:
    """Node path 0 -> 1 and, per step, (edge index, traversed forward)."""
    ne = len(graph.ew)
    rows = np.concatenate([graph.eu, graph.ev])
    cols = np.concatenate([graph.ev, graph.eu])
    w = np.concatenate([graph.ew, graph.ew])
    eid = np.concatenate([np.arange(ne), np.arange(ne)])
    fwd = np.concatenate([np.ones(ne, bool), np.zeros(ne, bool)])
    key = rows.astype(np.int64) * graph.n + cols
    order = np.lexsort((w, key))
    key, rows, cols, w, eid, fwd = key[order], rows[order], cols[order], w[order], eid[order], fwd[order]
    uniq = np.r_[True, key[1:] != key[:-1]]
    key, rows, cols, w, eid, fwd = key[uniq], rows[uniq], cols[uniq], w[uniq], eid[uniq], fwd[uniq]
    mat = csr_matrix((np.maximum(w, _TINY), (rows, cols)), shape=(graph.n, graph.n))
    dist, pred = dijkstra(mat, directed=True, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        raise UnreachableError(
            "goal is unreachable: the obstacles (inflated by the clearance) and the bounds "
            "separate it from the start")
    nodes = [1]
    while nodes[-1] != 0:
        nodes.append(int(pred[nodes[-1]]))
    nodes.reverse()
    steps = []
    for a, b in zip(nodes[:-1], nodes[1:]):
        pos = int(np.searchsorted(key, a * graph.n + b))
        steps.append((int(eid[pos]), bool(fwd[pos])))
    return nodes, steps


# ----------------------------------------------------------------------------- polyline


def _arc_polygon(arc: Arc, splits: np.ndarray, step: float) -> np.ndarray:
    """Vertices after the arc start: circumscribed polygon, ending on the arc end."""
    sgn = 1.0 if arc.sweep_rad >= 0 else -1.0
    total = abs(arc.sweep_rad)
    t = np.mod(sgn * (splits - arc.start_rad), TWO_PI)
    t = np.unique(np.r_[t[(t > 1e-12) & (t < total - 1e-12)], total])
    cx, cy = arc.center_m
    out = []
    t0 = 0.0
    for t1 in t:
        s = t1 - t0
        nseg = max(1, math.ceil(s / step - 1e-9))
        h = s / (2 * nseg)
        rad = arc.radius_m / math.cos(h)
        a = arc.start_rad + sgn * (t0 + (2 * np.arange(nseg) + 1) * h)
        out.append(np.stack([cx + rad * np.cos(a), cy + rad * np.sin(a)], axis=1))
        ae = arc.start_rad + sgn * t1
        out.append(np.array([[cx + arc.radius_m * math.cos(ae), cy + arc.radius_m * math.sin(ae)]]))
        t0 = t1
    return np.concatenate(out)


def _densify(p: np.ndarray, min_points: int) -> np.ndarray:
    """Subdivide the straight edges of polyline ``p`` so it has >= ``min_points`` points."""
    seg = np.hypot(*np.diff(p, axis=0).T)
    keep = np.r_[True, seg > 0.0]
    p = p[keep]
    if len(p) == 1:
        return np.repeat(p, max(2, min_points), axis=0)
    if len(p) >= min_points:
        return p
    seg = np.hypot(*np.diff(p, axis=0).T)
    ds = seg.sum() / (min_points - 1)
    k = np.maximum(1, np.ceil(seg / ds - 1e-9).astype(int))
    start = np.repeat(p[:-1], k, axis=0)
    delta = np.repeat(np.diff(p, axis=0), k, axis=0)
    frac = np.concatenate([np.arange(ki) / ki for ki in k])
    return np.concatenate([start + frac[:, None] * delta, p[-1:]])


def _polyline(pieces, start, split_angles, step, min_points) -> np.ndarray:
    pts = [np.asarray(start, float)[None]]
    for piece in pieces:
        if isinstance(piece, Segment):
            pts.append(np.asarray(piece.end_m, float)[None])
        else:
            pts.append(_arc_polygon(piece, split_angles[piece.obstacle], step))
    return _densify(np.concatenate(pts), min_points)


# ----------------------------------------------------------------------------- API


def exact_shortest_path(scenario: Scenario, *, arc_step_rad: float = 0.01,
                        min_points: int = 200) -> ExactPath:
    """The exact shortest valid path of ``scenario`` (static obstacles, the bounds).

    Parameters
    ----------
    scenario : Scenario
    arc_step_rad : float
        Largest angle of one polygon piece along an arc of the output polyline; the
        polyline is longer than the analytic path by about ``(arc_step_rad/2)**2/3``
        relatively.
    min_points : int
        Straight pieces are subdivided so that ``path_m`` has at least this many points.

    Returns
    -------
    ExactPath
        ``length_m`` analytic optimum, ``path_m`` certified dense polyline (an
        :class:`toolkit.exact_maps.ExactMapPath` with the same fields when the scenario
        has polygons or a map).

    Raises
    ------
    UnreachableError
        No valid path exists (goal enclosed, a wall of obstacles across the box).
    ScenarioError
        Start or goal outside the bounds or inside an inflated obstacle.
    CertificationError
        The polyline failed :func:`certify` even after refining the arc step.
    """
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    if not (isinstance(arc_step_rad, (int, float)) and math.isfinite(arc_step_rad) and arc_step_rad > 0):
        raise InputError(f"arc_step_rad: must be a positive number, got {arc_step_rad!r}")
    if isinstance(min_points, bool) or not isinstance(min_points, int) or min_points < 2:
        raise InputError(f"min_points: must be an integer >= 2, got {min_points!r}")
    check_endpoints(scenario)  # also refuses start == goal (nothing to plan)
    if scenario.polygon_set is not None:  # polygons or a map: the tangent graph over their corners too
        from .exact_maps import exact_map_path  # imports this module: loaded on demand

        return exact_map_path(scenario, arc_step_rad=arc_step_rad, min_points=min_points)
    t_begin = time.perf_counter()
    s = np.asarray(scenario.start_m, float)
    g = np.asarray(scenario.goal_m, float)
    lo, hi = scenario.lower_m, scenario.upper_m
    c_all = scenario.centers_m
    r_all = scenario.inflated_radii_m
    for label, x in (("start", s), ("goal", g)):
        if np.any(x < lo - TOL_M) or np.any(x > hi + TOL_M):
            raise ScenarioError(f"{label}: lies outside the bounds")
        if len(r_all):
            gap = np.hypot(*(c_all - x).T) - r_all
            if gap.min() < -TOL_M:
                raise ScenarioError(f"{label}: lies inside obstacles[{int(np.argmin(gap))}] inflated by the clearance")

    kept = _keep_uncovered(c_all, r_all)
    c, r = c_all[kept], r_all[kept]
    graph = _build_graph(s, g, c, r, lo, hi)
    _, steps = _shortest(graph)

    pieces: list[Segment | Arc] = []
    for e, forward in steps:
        a, b = (graph.eu[e], graph.ev[e]) if forward else (graph.ev[e], graph.eu[e])
        sweep = graph.es[e]
        if sweep == 0.0:
            if graph.ew[e] > 0.0:
                pieces.append(Segment(tuple(map(float, graph.xy[a])), tuple(map(float, graph.xy[b]))))
        else:
            ci = int(graph.circ[a])
            pieces.append(Arc(obstacle=int(kept[ci]), center_m=(float(c[ci, 0]), float(c[ci, 1])),
                              radius_m=float(r[ci]), start_rad=float(graph.ang[a]),
                              sweep_rad=float(sweep if forward else -sweep)))
    length = float(sum(p.length_m for p in pieces))

    # split angles of every arc: axis directions and directions to other circle centres
    split_angles = {}
    for p in pieces:
        if isinstance(p, Arc) and p.obstacle not in split_angles:
            dv = c_all - np.asarray(p.center_m)
            others = np.arctan2(dv[:, 1], dv[:, 0])[np.hypot(dv[:, 0], dv[:, 1]) > 0]
            split_angles[p.obstacle] = np.r_[0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi, others]

    step = float(arc_step_rad)
    for _attempt in range(4):
        path = _polyline(pieces, s, split_angles, step, min_points)
        path[0], path[-1] = s, g
        cert = certify(path, scenario)
        if cert.valid:
            break
        step /= 4.0
    else:
        raise CertificationError(f"exact path polyline failed certification: {cert.reason}")
    path.setflags(write=False)
    return ExactPath(
        length_m=length, path_m=path, polyline_length_m=float(path_length(path)),
        wall_time_s=time.perf_counter() - t_begin, certificate=cert, pieces=tuple(pieces),
        arc_step_rad=step, graph_nodes=graph.n, graph_edges=len(graph.ew),
    )
