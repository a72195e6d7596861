"""Polygon obstacles: the type, its validation, exact signed distances, certification.

An obstacle here is a closed region bounded by straight edges: a simple polygon given
by the user (``"polygons"`` in a scenario), or the occupied cells of a map
(:mod:`toolkit.maps`). Every region is held as an *edge set*: its boundary edges, each
tagged with the obstacle (``owner``) it belongs to; the region of an owner is the set of
points enclosed an odd number of times by its edges (even-odd rule), so a polygon with
holes, or a whole occupancy grid, is one owner.

Signed distance (m) from a point to an obstacle: the Euclidean distance to its boundary,
negative inside. From a segment: the minimum over the segment's points, i.e. the exact
segment-to-region distance when the segment stays outside and minus the deepest
penetration along it when it enters. The distances are computed here in numpy
(segment-segment distances, orientation tests, even-odd ray crossings); no geometry
library decides a certificate. For large edge sets (maps) the candidate edges of each
segment are picked by a bounding-box tree (shapely's ``STRtree``, the ``maps`` extra);
the distances themselves are still the exact numpy ones, and the search radius grows
until the minimum is provably found.

Degenerate case (documented, not a tested guarantee): two user polygons that share an
edge are two obstacles; with ``clearance = 0`` a path lying exactly on the shared edge
has distance 0 to both and passes.
"""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import InputError

__all__ = [
    "Polygon",
    "PolygonSet",
    "PolygonCertificate",
    "polygon_from_vertices",
    "point_signed_distance",
    "segment_signed_distance",
    "certify_polygons",
    "polygon_penetration",
    "segment_violations",
    "EdgeGrid",
    "edge_grid",
    "crossing_depths",
    "interior_point",
    "segments_clear",
    "segment_segment_distance",
    "arc_segment_distance",
    "boundary_directions",
    "owner_gaps",
]

#: Pairs (segments x edges) above which the bounding-box tree is used.
DENSE_PAIR_LIMIT = 2_000_000
#: Fraction of a cell (irrational) by which an EdgeGrid's raster is shifted off the edges' extent.
GRID_OFFSET = (math.sqrt(5.0) - 1.0) / 8.0
#: Absolute tolerance (m) of the deepest-penetration search (only for entering segments).
DEPTH_TOL_M = 1e-10


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _ring(vertices, where: str) -> np.ndarray:
    """Vertices as an (n, 2) float array, closing duplicate dropped; cheap checks."""
    if isinstance(vertices, (list, tuple)) and any(
            isinstance(c, bool) for q in vertices if isinstance(q, (list, tuple)) for c in q):
        raise InputError(f"{where}: expected a list of [x, y] numbers (not true/false)")
    try:
        v = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected a list of [x, y] numbers") from None
    if v.ndim != 2 or v.shape[1] != 2:
        raise InputError(f"{where}: expected a list of [x, y] pairs")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{where}: vertices must be finite")
    if len(v) > 1 and np.array_equal(v[0], v[-1]):
        v = v[:-1]
    if len(v) < 3:
        raise InputError(f"{where}: a polygon needs at least 3 distinct vertices, got {len(v)}")
    step = np.roll(v, -1, axis=0) - v
    if np.any(np.all(step == 0.0, axis=1)):
        k = int(np.flatnonzero(np.all(step == 0.0, axis=1))[0])
        raise InputError(f"{where}: vertex {k} is repeated (zero-length edge)")
    scale = float(np.ptp(v, axis=0).max())
    if abs(_signed_area(v)) <= 1e-12 * scale * scale:
        raise InputError(f"{where}: degenerate polygon (zero area)")
    return v


def _check_simple(v: np.ndarray, where: str) -> None:
    """Raise unless the closed ring ``v`` is simple (no edge meets a non-adjacent one)."""
    n = len(v)
    a, b = v, np.roll(v, -1, axis=0)
    # adjacent edges must not fold back onto each other
    d1, d2 = b - a, np.roll(b - a, -1, axis=0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    dot = np.sum(d1 * d2, axis=1)
    fold = (cross == 0.0) & (dot < 0.0)
    if np.any(fold):
        raise InputError(f"{where}: self-intersecting (edge folds back at vertex {(int(np.argmax(fold)) + 1) % n})")
    i, j = np.triu_indices(n, 2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return
    d = _segment_segment_distance(a[i], b[i], a[j], b[j])
    if np.any(d <= 0.0):
        k = int(np.argmax(d <= 0.0))
        raise InputError(f"{where}: self-intersecting (edges {int(i[k])} and {int(j[k])} meet)")


@dataclass(frozen=True)
class Polygon:
    """A polygonal obstacle; ``vertices_m`` (n, 2) in m, stored counter-clockwise.

    ``holes_m``: optional holes (free regions inside), stored clockwise, so the
    obstacle is on the left of every edge. The constructor checks the vertices
    (finite, >= 3 distinct, non-zero area) and normalises the orientation; the
    O(n^2) simplicity test is done by :func:`polygon_from_vertices`, the entry
    point for user input.
    """

    vertices_m: tuple[tuple[float, float], ...]
    holes_m: tuple[tuple[tuple[float, float], ...], ...] = ()

    def __post_init__(self):
        ext = _ring(self.vertices_m, "vertices_m")
        ext = ext if _signed_area(ext) > 0 else ext[::-1]
        holes = []
        for k, h in enumerate(self.holes_m):
            hv = _ring(h, f"holes_m[{k}]")
            holes.append(hv if _signed_area(hv) < 0 else hv[::-1])
        object.__setattr__(self, "vertices_m", tuple(map(tuple, ext.tolist())))
        object.__setattr__(self, "holes_m", tuple(tuple(map(tuple, h.tolist())) for h in holes))

    @property
    def rings(self) -> list[np.ndarray]:
        """Exterior then holes, each (n, 2), obstacle on the left."""
        return [np.asarray(self.vertices_m)] + [np.asarray(h) for h in self.holes_m]

    @property
    def area_m2(self) -> float:
        return float(sum(_signed_area(r) for r in self.rings))


def polygon_from_vertices(vertices, where: str = "polygon", scale: float = 1.0) -> Polygon:
    """A validated :class:`Polygon` from user input (``[[x, y], ...]`` times ``scale``).

    Raises :class:`InputError` naming ``where`` for a self-intersecting, degenerate
    or malformed polygon. Either orientation is accepted.
    """
    v = _ring(vertices, where) * scale
    _check_simple(v, where)
    return Polygon(tuple(map(tuple, v.tolist())))


def _convex_corners(ring: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convex vertices of ``ring`` (obstacle on the left) and their normal cones.

    Returns (points (V, 2), cone start angle (V,), cone sweep (V,) in rad): the
    outward normals at the corner turn counter-clockwise from the incoming edge's
    to the outgoing edge's, through the exterior turn angle.
    """
    d_in = ring - np.roll(ring, 1, axis=0)
    d_out = np.roll(ring, -1, axis=0) - ring
    cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
    convex = cross > 0.0
    start = np.arctan2(-d_in[:, 0], d_in[:, 1])  # right normal (d_y, -d_x) of the incoming edge
    turn = np.arctan2(cross, np.sum(d_in * d_out, axis=1))
    return ring[convex], np.mod(start[convex], 2 * math.pi), turn[convex]


@dataclass(frozen=True, eq=False)
class PolygonSet:
    """Boundary edges of ``n_owners`` obstacles, and their convex corners.

    ``edge_start_m``, ``edge_end_m``: (E, 2); ``edge_owner``: (E,) obstacle index.
    ``corner_m`` (V, 2) and ``corner_owner`` (V,): points where an obstacle is convex;
    ``corner_from_rad``, ``corner_sweep_rad`` (V,): the corner's cone of outward
    normals (counter-clockwise from ``from`` through ``sweep``), the directions in
    which the clearance arc around the corner is part of the inflated boundary.
    """

    edge_start_m: np.ndarray
    edge_end_m: np.ndarray
    edge_owner: np.ndarray
    n_owners: int
    corner_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    corner_owner: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    corner_from_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    corner_sweep_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def from_polygons(cls, polygons) -> "PolygonSet":
        a, b, own, corners, c_own, c_from, c_sweep = [], [], [], [], [], [], []
        for k, poly in enumerate(polygons):
            for ring in poly.rings:
                a.append(ring)
                b.append(np.roll(ring, -1, axis=0))
                own.append(np.full(len(ring), k))
                cc, cf, cs = _convex_corners(ring)
                corners.append(cc)
                c_own.append(np.full(len(cc), k))
                c_from.append(cf)
                c_sweep.append(cs)
        if not a:
            return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int), 0)
        return cls(np.concatenate(a), np.concatenate(b), np.concatenate(own), len(polygons),
                   np.concatenate(corners), np.concatenate(c_own), np.concatenate(c_from),
                   np.concatenate(c_sweep))

    def concat(self, other: "PolygonSet") -> "PolygonSet":
        """Both sets as one; ``other``'s owners are numbered after this set's."""
        return PolygonSet(
            np.concatenate([self.edge_start_m, other.edge_start_m]),
            np.concatenate([self.edge_end_m, other.edge_end_m]),
            np.concatenate([self.edge_owner, other.edge_owner + self.n_owners]),
            self.n_owners + other.n_owners,
            np.concatenate([self.corner_m, other.corner_m]),
            np.concatenate([self.corner_owner, other.corner_owner + self.n_owners]),
            np.concatenate([self.corner_from_rad, other.corner_from_rad]),
            np.concatenate([self.corner_sweep_rad, other.corner_sweep_rad]),
        )

    @property
    def n_edges(self) -> int:
        return len(self.edge_owner)

    @cached_property
    def extent_m(self) -> tuple[float, float, float, float]:
        """xmin, xmax, ymin, ymax of all edges."""
        pts = np.concatenate([self.edge_start_m, self.edge_end_m])
        return (float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max()))

    @cached_property
    def _tree(self):
        import shapely

        lo = np.minimum(self.edge_start_m, self.edge_end_m)
        hi = np.maximum(self.edge_start_m, self.edge_end_m)
        return shapely.STRtree(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))

    def candidate_pairs(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, edge) index pairs whose boxes meet: query boxes ``lo``, ``hi`` (Q, 2)."""
        q = len(lo)
        if q * self.n_edges > DENSE_PAIR_LIMIT:
            try:
                import shapely
            except ImportError:  # no maps extra: the dense test, in blocks
                shapely = None
            if shapely is not None:
                return self._tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        el = np.minimum(self.edge_start_m, self.edge_end_m)
        eh = np.maximum(self.edge_start_m, self.edge_end_m)
        block = max(1, DENSE_PAIR_LIMIT // max(1, self.n_edges))
        out_q, out_e = [], []
        for start in range(0, q, block):
            hit = np.all((lo[start:start + block, None, :] <= eh[None]) & (hi[start:start + block, None, :] >= el[None]), axis=2)
            qi, ei = np.nonzero(hit)
            out_q.append(qi + start)
            out_e.append(ei)
        if not out_q:
            return np.zeros(0, int), np.zeros(0, int)
        return np.concatenate(out_q), np.concatenate(out_e)


# ----------------------------------------------------------------------------- kernels


def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


def _point_segment_distance(p, a, b):
    """Elementwise distance from points p to segments [a, b]; arrays (..., 2)."""
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    wx, wy = p[..., 0] - a[..., 0], p[..., 1] - a[..., 1]
    dd = dx * dx + dy * dy
    t = np.clip((wx * dx + wy * dy) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.hypot(wx - t * dx, wy - t * dy)


def _segments_cross(a, b, c, d, strict: bool):
    """Elementwise: do [a, b] and [c, d] intersect (``strict``: properly, interiors only)?"""
    o1 = _cross(a[..., 0], a[..., 1], b[..., 0], b[..., 1], c[..., 0], c[..., 1])
    o2 = _cross(a[..., 0], a[..., 1], b[..., 0], b[..., 1], d[..., 0], d[..., 1])
    o3 = _cross(c[..., 0], c[..., 1], d[..., 0], d[..., 1], a[..., 0], a[..., 1])
    o4 = _cross(c[..., 0], c[..., 1], d[..., 0], d[..., 1], b[..., 0], b[..., 1])
    if strict:
        return (o1 * o2 < 0) & (o3 * o4 < 0)
    collinear = (o1 == 0) & (o2 == 0)
    return (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~collinear


def _segment_segment_distance(a, b, c, d):
    """Elementwise exact distance between segments [a, b] and [c, d]."""
    m = np.minimum(np.minimum(_point_segment_distance(a, c, d), _point_segment_distance(b, c, d)),
                   np.minimum(_point_segment_distance(c, a, b), _point_segment_distance(d, a, b)))
    return np.where(_segments_cross(a, b, c, d, strict=False), 0.0, m)


def _ray_hits(p, a, b):
    """Elementwise: does the ray from p towards +x cross edge [a, b] (half-open rule)?"""
    ay, by = a[..., 1], b[..., 1]
    straddle = (ay > p[..., 1]) != (by > p[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[..., 0] + (p[..., 1] - ay) * (b[..., 0] - a[..., 0]) / (by - ay)
    return straddle & (p[..., 0] < x_at)


def segment_segment_distance(a, b, c, d) -> np.ndarray:
    """Elementwise exact distance (m) between segments [a, b] and [c, d]; arrays (..., 2)."""
    return _segment_segment_distance(np.asarray(a, float), np.asarray(b, float),
                                     np.asarray(c, float), np.asarray(d, float))


def arc_segment_distance(center, radius, start_rad, sweep_rad, p, q) -> np.ndarray:
    """Elementwise exact distance (m) between arcs and segments [p, q].

    Arc: ``center`` (A, 2), ``radius`` (A,), from ``start_rad`` counter-clockwise
    through ``sweep_rad`` (A,) in [0, 2 pi]. The minimum is attained at an arc end,
    a segment end, an arc point whose radius is normal to the segment, or where they
    cross (distance 0); every candidate is a distance between a point of each.
    """
    o = np.asarray(center, float)
    r = np.asarray(radius, float)
    a0 = np.asarray(start_rad, float)
    sw = np.asarray(sweep_rad, float)
    p, q = np.asarray(p, float), np.asarray(q, float)

    def on_arc(x):
        v = x - o
        return np.mod(np.arctan2(v[..., 1], v[..., 0]) - a0, 2 * math.pi) <= sw

    def at(ang):
        return o + r[..., None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)

    d = np.minimum(_point_segment_distance(at(a0), p, q), _point_segment_distance(at(a0 + sw), p, q))
    for end in (p, q):
        d = np.where(on_arc(end), np.minimum(d, np.abs(np.hypot(*(end - o).T) - r)), d)
    u = q - p
    uu = np.sum(u * u, axis=-1)
    nrm = np.stack([-u[..., 1], u[..., 0]], axis=-1) / np.sqrt(np.where(uu > 0, uu, 1.0))[..., None]
    for sgn in (1.0, -1.0):
        x = o + sgn * r[..., None] * nrm
        t = np.sum((x - p) * u, axis=-1) / np.where(uu > 0, uu, 1.0)
        good = on_arc(x) & (t >= 0) & (t <= 1) & (uu > 0)
        d = np.where(good, np.minimum(d, np.abs(np.sum((x - p) * nrm, axis=-1))), d)
    w = p - o
    bq = np.sum(u * w, axis=-1)
    cq = np.sum(w * w, axis=-1) - r * r
    disc = bq * bq - uu * cq
    root = np.sqrt(np.maximum(disc, 0.0))
    for sgn in (1.0, -1.0):
        t = (-bq + sgn * root) / np.where(uu > 0, uu, 1.0)
        good = (disc >= 0) & (uu > 0) & (t >= 0) & (t <= 1) & on_arc(p + t[..., None] * u)
        d = np.where(good, 0.0, d)
    return d


# ----------------------------------------------------------------------------- distances


def _nearest_edges(obst: PolygonSet, a, b, radius0: float):
    """Exact (segment, owner) boundary distances, for every pair within the search radius.

    Returns ``(dist (S, K) with +inf where farther than the final radius, radius)``; the
    radius doubles from ``radius0`` until at least one pair is found, so the overall
    minimum over the returned matrix is the exact minimum.
    """
    s = len(a)
    lo0, hi0 = np.minimum(a, b), np.maximum(a, b)
    x0, x1, y0, y1 = obst.extent_m
    span = max(x1 - x0, y1 - y0, 1e-9)
    radius = max(radius0, 1e-9 * span)
    while True:
        qi, ei = obst.candidate_pairs(lo0 - radius, hi0 + radius)
        dist = np.full((s, obst.n_owners), np.inf)
        if len(qi):
            d = _segment_segment_distance(a[qi], b[qi], obst.edge_start_m[ei], obst.edge_end_m[ei])
            d = np.where(d <= radius, d, np.inf)
            np.minimum.at(dist, (qi, obst.edge_owner[ei]), d)
        if np.isfinite(dist).any() or radius > 4.0 * span + np.abs(np.r_[a, b]).max():
            return dist, radius
        radius *= 4.0


def _inside(obst: PolygonSet, p: np.ndarray) -> np.ndarray:
    """(N, K) even-odd inside test of points p (N, 2) for each owner (boundary: either)."""
    x1 = obst.extent_m[1]
    lo = p.copy()
    hi = np.column_stack([np.full(len(p), max(x1, float(p[:, 0].max())) + 1.0), p[:, 1]])
    qi, ei = obst.candidate_pairs(lo, hi)
    out = np.zeros((len(p), obst.n_owners), dtype=np.int64)
    if len(qi):
        hit = _ray_hits(p[qi], obst.edge_start_m[ei], obst.edge_end_m[ei])
        np.add.at(out, (qi[hit], obst.edge_owner[ei][hit]), 1)
    return (out % 2).astype(bool)


def point_signed_distance(points_m: np.ndarray, obst: PolygonSet, cap_m: float = math.inf) -> np.ndarray:
    """Signed distance (m) from points (N, 2) to each obstacle: (N, K), negative inside.

    Exact everywhere when ``cap_m`` is inf. With a finite ``cap_m``, an outside
    distance above it may be returned as +inf (enough for a penetration term, and
    much faster on large maps); inside distances are always exact.
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    inside = _inside(obst, p)
    d = np.full((len(p), obst.n_owners), np.inf)
    if obst.n_owners == 0 or len(p) == 0:
        return d
    x0, x1, y0, y1 = obst.extent_m
    span = max(x1 - x0, y1 - y0, 1e-9)
    far = span + float(np.max(np.abs(p - (0.5 * (x0 + x1), 0.5 * (y0 + y1))))) * 2.0
    radius = max(min(cap_m, 0.01 * span), 1e-9 * span)
    todo = np.ones(d.shape, dtype=bool)  # (point, owner) not yet known
    while True:
        rows = np.flatnonzero(todo.any(axis=1))
        if len(rows) == 0:
            break
        qi, ei = obst.candidate_pairs(p[rows] - radius, p[rows] + radius)
        if len(qi):
            de = _point_segment_distance(p[rows[qi]], obst.edge_start_m[ei], obst.edge_end_m[ei])
            found = np.full((len(rows), obst.n_owners), np.inf)
            np.minimum.at(found, (qi, obst.edge_owner[ei]), de)
            # every edge within the radius is a candidate: a minimum <= radius is exact
            sure = found <= radius
            d[rows] = np.where(todo[rows] & sure, found, d[rows])
            todo[rows] &= ~sure
        beyond_cap = todo & ~inside & (radius >= cap_m)
        todo &= ~beyond_cap
        if radius > far:
            break
        radius *= 4.0
    return np.where(inside, -d, d)


def _crossing_params(a, b, e_a, e_b) -> np.ndarray:
    """Parameters t in [0, 1] where segment [a, b] meets the edges (ends of overlaps too)."""
    d = b - a
    e = e_b - e_a
    w = e_a - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    par = den == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[:, 0] * e[:, 1] - w[:, 1] * e[:, 0]) / den
        u = (w[:, 0] * d[1] - w[:, 1] * d[0]) / den
    hit = ~par & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    dd = float(d @ d)
    # collinear edges: their end points' projections bound an overlap
    col = par & (np.abs(w[:, 0] * d[1] - w[:, 1] * d[0]) == 0.0)
    t_col = np.concatenate([(w[col] @ d), ((e_b[col] - a) @ d)]) / dd if dd > 0 else np.zeros(0)
    return np.concatenate([t[hit], t_col[(t_col >= 0) & (t_col <= 1)]])


def _deepest(a, b, e_a, e_b, inside_fn, tol_m: float = DEPTH_TOL_M) -> float:
    """Max over the segment [a, b] of the depth inside a region bounded by edges e_a, e_b.

    The segment is cut where it meets the boundary; on each inside piece the depth
    is the minimum over edges of functions convex in the segment parameter, so over
    an interval it is at most min_e max(d_e(s0), d_e(s1)) (branch and bound;
    intervals that cannot beat the best found by ``tol_m`` are dropped).
    ``inside_fn(points) -> bool`` gives the side of each piece.
    """
    length = float(np.hypot(*(b - a)))
    cuts = np.unique(np.r_[0.0, 1.0, _crossing_params(a, b, e_a, e_b)])
    t0, t1 = cuts[:-1], cuts[1:]
    inside = inside_fn(a + (0.5 * (t0 + t1))[:, None] * (b - a)) & (t1 > t0)
    t0, t1 = t0[inside], t1[inside]
    if len(t0) == 0:
        return 0.0

    def depth(t):
        pts = a + t[:, None] * (b - a)
        de = _point_segment_distance(pts[:, None, :], e_a[None], e_b[None])  # (n, E)
        return de.min(axis=1), de

    h0, d0 = depth(t0)
    h1, d1 = depth(t1)
    best = float(max(h0.max(), h1.max()))
    for _ in range(200):
        bound = np.min(np.maximum(d0, d1), axis=1)
        keep = bound > best + tol_m
        t0, t1, d0, d1 = t0[keep], t1[keep], d0[keep], d1[keep]
        if len(t0) == 0 or length * float(np.max(t1 - t0)) < tol_m:
            break
        tm = 0.5 * (t0 + t1)
        hm, dm = depth(tm)
        best = max(best, float(hm.max()))
        t0, t1 = np.r_[t0, tm], np.r_[tm, t1]
        d0, d1 = np.r_[d0, dm], np.r_[dm, d1]
    return best


def _entering(obst: PolygonSet, a, b, dist):
    """(S, K) bool: does segment s enter the interior of obstacle k?

    A segment at positive distance from the boundary lies wholly on one side: its
    midpoint's even-odd test decides. One that meets the boundary (distance 0) is
    cut at every point where it meets an edge of k; it enters iff the midpoint of
    one of the pieces lies inside (each piece is wholly on one side).
    """
    enter = _inside(obst, 0.5 * (a + b)) & (dist > 0.0)
    for s, k in zip(*np.nonzero(dist <= 0.0)):
        lo, hi = np.minimum(a[s], b[s])[None], np.maximum(a[s], b[s])[None]
        _, ei = obst.candidate_pairs(lo, hi)
        ei = ei[obst.edge_owner[ei] == k]
        cuts = np.unique(np.r_[0.0, 1.0, _crossing_params(a[s], b[s], obst.edge_start_m[ei], obst.edge_end_m[ei])])
        mids = a[s] + (0.5 * (cuts[:-1] + cuts[1:]))[:, None] * (b[s] - a[s])
        off = _owner_distance(obst, mids, np.full(len(mids), k)) > 0.0
        enter[s, k] = bool(np.any(_inside(obst, mids)[:, k] & off))
    return enter


def _owner_distance(obst: PolygonSet, pts: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """Distance from each point to the boundary of its own obstacle ``owner[i]``."""
    out = np.empty(len(pts))
    for i, (p, k) in enumerate(zip(pts, owner)):
        sel = obst.edge_owner == k
        out[i] = _point_segment_distance(p[None], obst.edge_start_m[sel], obst.edge_end_m[sel]).min()
    return out


def segments_clear(a_m: np.ndarray, b_m: np.ndarray, obst: PolygonSet, clearance_m: float,
                   tol_m: float = 1e-10) -> np.ndarray:
    """(S,) bool: segment [a, b] keeps >= ``clearance_m`` - ``tol_m`` from every obstacle.

    Needs ``clearance_m > tol_m`` (then a clear segment does not meet any boundary,
    and its midpoint's even-odd test tells outside from inside).
    """
    if not clearance_m > tol_m:
        raise InputError(f"clearance: segments_clear needs clearance > {tol_m} m, got {clearance_m}")
    a = np.asarray(a_m, dtype=float).reshape(-1, 2)
    b = np.asarray(b_m, dtype=float).reshape(-1, 2)
    ok = np.ones(len(a), dtype=bool)
    if obst.n_owners == 0 or len(a) == 0:
        return ok
    reach = clearance_m - tol_m
    qi, ei = obst.candidate_pairs(np.minimum(a, b) - reach, np.maximum(a, b) + reach)
    if len(qi):
        near = _segment_segment_distance(a[qi], b[qi], obst.edge_start_m[ei], obst.edge_end_m[ei]) < reach
        ok[qi[near]] = False
    idx = np.flatnonzero(ok)
    if len(idx):
        ok[idx[_inside(obst, 0.5 * (a[idx] + b[idx])).any(axis=1)]] = False
    return ok


def segment_signed_distance(a_m: np.ndarray, b_m: np.ndarray, obst: PolygonSet) -> np.ndarray:
    """Signed distance (m) from segments [a, b] (S, 2) to each obstacle: (S, K).

    Exact segment-to-region distance for a segment that stays outside; minus the
    deepest penetration along it (to :data:`DEPTH_TOL_M`) for one that enters.
    Dense over all edges; :func:`certify_polygons` is the fast path for a minimum.
    """
    a = np.asarray(a_m, dtype=float).reshape(-1, 2)
    b = np.asarray(b_m, dtype=float).reshape(-1, 2)
    dist = np.full((len(a), obst.n_owners), np.inf)
    for k in range(obst.n_owners):
        sel = obst.edge_owner == k
        ea, eb = obst.edge_start_m[sel], obst.edge_end_m[sel]
        dist[:, k] = _segment_segment_distance(a[:, None], b[:, None], ea[None], eb[None]).min(axis=1)
    return _apply_depth(obst, a, b, dist)


def _apply_depth(obst: PolygonSet, a, b, dist):
    """``dist`` (S, K) with entering pairs replaced by minus their deepest penetration."""
    out = dist.copy()
    enter = _entering(obst, a, b, dist)
    for s, k in zip(*np.nonzero(enter)):
        # depth along the segment <= depth at a + length: only edges that near matter
        reach = float(np.hypot(*(b[s] - a[s]))) + max(0.0, -float(point_signed_distance(a[s][None], obst)[0, k]))
        lo, hi = np.minimum(a[s], b[s])[None] - reach, np.maximum(a[s], b[s])[None] + reach
        _, ei = obst.candidate_pairs(lo, hi)
        ei = ei[obst.edge_owner[ei] == k]
        out[s, k] = -_deepest(a[s], b[s], obst.edge_start_m[ei], obst.edge_end_m[ei],
                              lambda pts, k=k: _inside(obst, pts)[:, k])
    return out


@dataclass(frozen=True)
class PolygonCertificate:
    """Result of :func:`certify_polygons`.

    ``min_distance_m``: smallest signed distance from the polyline to any obstacle
    (negative: it enters one, by that depth); ``min_clearance_m`` = that minus the
    clearance; ``closest_polygon`` the obstacle attaining it, ``closest_segment`` the
    path segment (None without obstacles). ``valid``: min_clearance_m >= -tol.
    """

    valid: bool
    min_distance_m: float
    min_clearance_m: float
    closest_polygon: int | None
    closest_segment: int | None


def certify_polygons(path_m: np.ndarray, polygons, clearance_m: float = 0.0, *,
                     tol_m: float = 1e-9) -> PolygonCertificate:
    """Exact minimum clearance of the polyline ``path_m`` (N, 2) from polygon obstacles.

    ``polygons``: a :class:`PolygonSet` or a sequence of :class:`Polygon`. The path is
    the straight segments between its points. Non-finite points are invalid
    (clearance -inf). Large edge sets use the bounding-box tree (see the module
    docstring); the minimum is exact either way.
    """
    obst = polygons if isinstance(polygons, PolygonSet) else PolygonSet.from_polygons(tuple(polygons))
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.all(np.isfinite(p)):
        return PolygonCertificate(False, -math.inf, -math.inf, None, None)
    if obst.n_owners == 0:
        return PolygonCertificate(True, math.inf, math.inf, None, None)
    if len(p) == 1:
        p = np.repeat(p, 2, axis=0)
    a, b = p[:-1], p[1:]
    dist, _ = _nearest_edges(obst, a, b, max(clearance_m, 0.0) + tol_m)
    signed = _apply_depth(obst, a, b, dist)
    s, k = np.unravel_index(int(np.argmin(signed)), signed.shape)
    d = float(signed[s, k])
    if not math.isfinite(d):
        return PolygonCertificate(True, math.inf, math.inf, None, None)
    return PolygonCertificate(d - clearance_m >= -tol_m, d, d - clearance_m, int(k), int(s))


def polygon_penetration(paths_m: np.ndarray, obst: PolygonSet, clearance_m: float = 0.0) -> np.ndarray:
    """Penetration (m) of a population of polylines (P, N, 2) into the inflated obstacles.

    For each path, the sum over obstacles of max(clearance - d, 0) with d the
    smallest boundary distance of the path's *points* (signed: negative inside), a
    graded term for the population cost; it is not a certificate (a segment can cut
    a corner between points), :func:`certify_polygons` is. Returns (P,).
    """
    paths = np.asarray(paths_m, dtype=float)
    n_paths, n_pts = paths.shape[:2]
    sd = point_signed_distance(paths.reshape(-1, 2), obst, cap_m=clearance_m).reshape(n_paths, n_pts, obst.n_owners)
    return np.maximum(clearance_m - sd.min(axis=1), 0.0).sum(axis=1)


@dataclass(frozen=True, eq=False)
class EdgeGrid:
    """A raster index of a :class:`PolygonSet` for many short segments (the population cost).

    Cells of ``cell_m`` over the edges' extent grown by ``reach_m``. ``ptr``/``edges``
    (CSR): the edges within ``reach_m`` + half a cell diagonal of each cell's centre, so
    every edge within ``reach_m`` of a point is listed at the point's cell.
    ``touched``: cells whose square may meet the boundary (centre within half a diagonal
    of an edge); ``inside`` (K, rows, cols): each owner's even-odd side at the cell
    centres, exact for the whole of every untouched cell (no boundary crosses it).
    Outside the raster no edge is within ``reach_m`` and no obstacle is there.
    """

    obst: PolygonSet
    reach_m: float
    cell_m: float
    origin_m: np.ndarray
    shape: tuple[int, int]
    ptr: np.ndarray
    edges: np.ndarray
    touched: np.ndarray
    inside: np.ndarray

    @classmethod
    def build(cls, obst: PolygonSet, reach_m: float, cell_m: float) -> "EdgeGrid":
        x0, x1, y0, y1 = obst.extent_m
        g = float(cell_m)
        # an irrational fraction of a cell off the extent, so no centre lies on a map's lattice
        origin = np.array([x0 - reach_m - g, y0 - reach_m - g]) - GRID_OFFSET * g
        shape = (int(math.ceil((y1 - y0 + 2 * reach_m + 2 * g) / g)) + 1,
                 int(math.ceil((x1 - x0 + 2 * reach_m + 2 * g) / g)) + 1)
        half_diag = g * math.sqrt(0.5)
        cell_e, near_d = cls._cells_near_edges(obst, origin, g, shape, reach_m + half_diag)
        order = np.argsort(cell_e[0], kind="stable")
        cell_sorted = cell_e[0][order]
        ptr = np.searchsorted(cell_sorted, np.arange(shape[0] * shape[1] + 1))
        touched = np.zeros(shape[0] * shape[1], dtype=bool)
        touched[cell_e[0][near_d <= half_diag]] = True
        inside = cls._scanline_inside(obst, origin, g, shape)
        return cls(obst, float(reach_m), g, origin, shape, ptr, cell_e[1][order],
                   touched.reshape(shape), inside)

    @staticmethod
    def _cells_near_edges(obst, origin, g, shape, radius):
        """(cell, edge) pairs whose cell centre is within ``radius`` of the edge, and that distance."""
        lo = np.floor((np.minimum(obst.edge_start_m, obst.edge_end_m) - radius - origin) / g).astype(int)
        hi = np.floor((np.maximum(obst.edge_start_m, obst.edge_end_m) + radius - origin) / g).astype(int)
        lo = np.clip(lo, 0, (shape[1] - 1, shape[0] - 1))
        hi = np.clip(hi, 0, (shape[1] - 1, shape[0] - 1))
        nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
        count = nx * ny
        e = np.repeat(np.arange(len(count)), count)
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        cy, cx = np.divmod(k, np.repeat(nx, count))
        cx, cy = cx + lo[e, 0], cy + lo[e, 1]
        centre = origin + (np.column_stack([cx, cy]) + 0.5) * g
        d = _point_segment_distance(centre, obst.edge_start_m[e], obst.edge_end_m[e])
        keep = d <= radius
        return (cy[keep] * shape[1] + cx[keep], e[keep]), d[keep]

    @staticmethod
    def _scanline_inside(obst, origin, g, shape):
        """(K, rows, cols) even-odd side of the cell centres, by a ray towards +x per row."""
        rows, cols = shape
        yc = origin[1] + (np.arange(rows) + 0.5) * g
        xc = origin[0] + (np.arange(cols) + 0.5) * g
        a, b = obst.edge_start_m, obst.edge_end_m
        straddle = (a[None, :, 1] > yc[:, None]) != (b[None, :, 1] > yc[:, None])  # (rows, E)
        r, e = np.nonzero(straddle)
        x_at = a[e, 0] + (yc[r] - a[e, 1]) * (b[e, 0] - a[e, 0]) / (b[e, 1] - a[e, 1])
        # a crossing at x toggles every centre left of it (the rule of _ray_hits: p_x < x_at)
        col = np.searchsorted(xc, x_at, side="left")
        toggles = np.zeros((obst.n_owners, rows, cols + 1), dtype=np.int64)
        np.add.at(toggles, (obst.edge_owner[e], r, col), 1)
        right = np.cumsum(toggles[..., ::-1], axis=2)[..., ::-1]  # crossings at columns >= j
        return (right[..., 1:] % 2).astype(bool)

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """Flat cell index of each point (N, 2); -1 outside the raster."""
        ij = np.floor((points - self.origin_m) / self.cell_m)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[0])
        ij = np.where(ok[:, None], ij, 0).astype(int)
        return np.where(ok, ij[:, 1] * self.shape[1] + ij[:, 0], -1)

    def near_pairs(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(query, edge) pairs: every edge listed at each query's cell (-1: none)."""
        ok = cells >= 0
        c = np.where(ok, cells, 0)
        start, count = self.ptr[c], np.where(ok, self.ptr[c + 1] - self.ptr[c], 0)
        q = np.repeat(np.arange(len(cells)), count)
        k = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        return q, self.edges[start[q] + k]

    def inside_points(self, points: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """(N, K) even-odd inside test; exact (cell look-up where no boundary crosses the cell)."""
        out = np.zeros((len(points), self.obst.n_owners), dtype=bool)
        ok = cells >= 0
        flat_touched = self.touched.reshape(-1)
        look = ok & ~flat_touched[np.where(ok, cells, 0)]
        out[look] = self.inside.reshape(self.obst.n_owners, -1)[:, cells[look]].T
        near = np.flatnonzero(ok & ~look)
        if len(near):
            out[near] = self._inside_near(points[near], cells[near])
        return out

    def _inside_near(self, p: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """(N, K) side of points in touched cells: the centre's side, flipped by each edge
        crossed on the way p -> (centre x, p y) -> centre (inside the cell, so only edges
        listed there). The horizontal leg uses the ray rule of :func:`_ray_hits` itself;
        the vertical one the same half-open rule in x (exact in general position)."""
        obst = self.obst
        rows, cols = np.divmod(cells, self.shape[1])
        centre = self.origin_m + (np.column_stack([cols, rows]) + 0.5) * self.cell_m
        side = self.inside.reshape(obst.n_owners, -1)[:, cells].T.astype(np.int64)
        q, e = self.near_pairs(cells)
        a, b = obst.edge_start_m[e], obst.edge_end_m[e]
        pq, cq = p[q], centre[q]
        with np.errstate(divide="ignore", invalid="ignore"):
            straddle_y = (a[:, 1] > pq[:, 1]) != (b[:, 1] > pq[:, 1])
            x_at = a[:, 0] + (pq[:, 1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
            flip_h = straddle_y & ((pq[:, 0] < x_at) != (cq[:, 0] < x_at))
            straddle_x = (a[:, 0] > cq[:, 0]) != (b[:, 0] > cq[:, 0])
            y_at = a[:, 1] + (cq[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
            flip_v = straddle_x & ((pq[:, 1] < y_at) != (cq[:, 1] < y_at))
        flip = flip_h ^ flip_v
        np.add.at(side, (q[flip], obst.edge_owner[e[flip]]), 1)
        return (side % 2).astype(bool)


def edge_grid(obst: PolygonSet, clearance_m: float, cell_m: float) -> EdgeGrid:
    """:meth:`EdgeGrid.build` with ``reach_m`` = clearance + 2 cells, cached per set."""
    key = (float(clearance_m), float(cell_m))
    cache = _EDGE_GRIDS.setdefault(obst, {})
    if key not in cache:
        cache[key] = EdgeGrid.build(obst, float(clearance_m) + 2.0 * float(cell_m), float(cell_m))
    return cache[key]


_EDGE_GRIDS: "weakref.WeakKeyDictionary[PolygonSet, dict]" = weakref.WeakKeyDictionary()


def segment_violations(paths_m: np.ndarray, obst: PolygonSet, clearance_m: float,
                       grid: EdgeGrid | None = None) -> np.ndarray:
    """Clearance violation (m) of every segment of a population of polylines, per obstacle.

    ``paths_m`` (P, S, 2). Returns (K, P, S - 1), each >= 0: for a segment with both
    ends outside obstacle k, max(clearance - d, 0) with d its exact distance to k's
    boundary (0 when it crosses an edge); with an end inside k, clearance plus the
    deeper end's exact depth. The segment is clear of k (distance >= clearance) exactly
    when its entry is 0 and clearance > 0, so a candidate is feasible exactly when all
    its entries are within the certificate's tolerance. The depth inside is that of
    the ends, not the deepest point along the segment (a graded term, for the cost).
    ``grid``: an :class:`EdgeGrid` of ``obst`` (much faster; the same values): the
    candidate edges of a segment are those listed at its midpoint's cell, enough for
    segments up to 2 (reach - clearance) long; longer ones use the bounding-box search.
    """
    paths = np.asarray(paths_m, dtype=float)
    n_paths, n_pts = paths.shape[:2]
    n_seg = max(n_pts - 1, 0)
    v = np.zeros((obst.n_owners, n_paths, n_seg))
    if obst.n_owners == 0 or n_seg == 0:
        return v
    a, b = paths[:, :-1].reshape(-1, 2), paths[:, 1:].reshape(-1, 2)
    reach = max(float(clearance_m), 0.0)
    flat = v.reshape(-1)
    pts = paths.reshape(-1, 2)
    if reach > 0:
        if grid is None:
            qi, ei = obst.candidate_pairs(np.minimum(a, b) - reach, np.maximum(a, b) + reach)
        else:
            # pieces of at most 2 (reach - clearance): every edge within the clearance of a
            # piece is listed at its midpoint's cell
            pieces = np.maximum(np.ceil(np.hypot(*(b - a).T) / (2.0 * (grid.reach_m - reach))), 1.0).astype(int)
            if pieces.max() == 1:
                qi, ei = grid.near_pairs(grid.cell_index(0.5 * (a + b)))
            else:
                seg = np.repeat(np.arange(len(a)), pieces)
                k = np.arange(len(seg)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
                t = (k + 0.5) / pieces[seg]
                qp, ei = grid.near_pairs(grid.cell_index(a[seg] + t[:, None] * (b[seg] - a[seg])))
                qi = seg[qp]
        if len(qi):
            d = _segment_segment_distance(a[qi], b[qi], obst.edge_start_m[ei], obst.edge_end_m[ei])
            near = d < reach
            np.maximum.at(flat, obst.edge_owner[ei[near]] * (n_paths * n_seg) + qi[near], reach - d[near])
    inside = _inside(obst, pts) if grid is None else grid.inside_points(pts, grid.cell_index(pts))
    rows, owners = np.nonzero(inside)
    if len(rows):
        depth = _inside_depth(obst, pts, rows, owners, grid)
        path_i, sample_i = np.divmod(rows, n_pts)
        for seg_i, ok in ((sample_i, sample_i < n_seg), (sample_i - 1, sample_i >= 1)):  # the two segments at a sample
            np.maximum.at(v, (owners[ok], path_i[ok], seg_i[ok]), reach + depth[ok])
    return v


def _inside_depth(obst: PolygonSet, pts, rows, owners, grid: EdgeGrid | None) -> np.ndarray:
    """Exact distance from the points ``pts[rows]`` inside ``owners`` to that owner's boundary."""
    depth = np.full(len(rows), np.inf)
    if grid is not None:  # within reach: the edges listed at the point's cell hold the nearest
        q, e = grid.near_pairs(grid.cell_index(pts[rows]))
        mine = obst.edge_owner[e] == owners[q]
        q, e = q[mine], e[mine]
        np.minimum.at(depth, q, _point_segment_distance(pts[rows[q]], obst.edge_start_m[e], obst.edge_end_m[e]))
        depth[depth >= grid.reach_m] = np.inf
    far = ~np.isfinite(depth)
    if far.any():
        uniq, back = np.unique(rows[far], return_inverse=True)
        depth[far] = -point_signed_distance(pts[uniq], obst)[back, owners[far]]
    return depth


def crossing_depths(violations_m: np.ndarray) -> np.ndarray:
    """Sum over obstacles and crossings of the deepest violation: (P,) from (K, P, S - 1).

    A crossing is a maximal run of consecutive violating segments. One obstacle here
    can be a whole map (one owner), so each run through it counts, as each circle
    counts once in the circles' penalty.
    """
    v = np.asarray(violations_m, dtype=float)
    n_own, n_paths, n_seg = v.shape
    total = np.zeros(n_paths)
    if v.size == 0:
        return total
    pos = v > 0.0
    start = pos.copy()
    start[..., 1:] &= ~pos[..., :-1]
    idx = np.flatnonzero(start)
    if len(idx):
        # each reduce runs from one start to the next: the zeros in between change no max
        peaks = np.maximum.reduceat(v.reshape(-1), idx)
        np.add.at(total, (idx // n_seg) % n_paths, peaks)
    return total


def interior_point(polygon: Polygon) -> np.ndarray:
    """A point strictly inside ``polygon``, (2,) in m.

    Just inside the midpoint of its longest exterior edge (the exterior runs
    counter-clockwise, so the inside is on the left), at a tenth of the distance
    from that midpoint to the nearest other edge: the short step crosses no edge.
    """
    rings = polygon.rings
    e0 = np.concatenate(rings)
    e1 = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
    n_ext = len(rings[0])
    d = e1[:n_ext] - e0[:n_ext]
    length = np.hypot(d[:, 0], d[:, 1])
    k = int(np.argmax(length))
    mid = 0.5 * (e0[k] + e1[k])
    others = np.arange(len(e0)) != k
    gap = float(_point_segment_distance(mid[None], e0[others], e1[others]).min())
    inward = np.array([-d[k, 1], d[k, 0]]) / length[k]
    return mid + inward * 0.1 * min(gap, float(length[k]))
#: (point x edge) pairs, and points, per block of :func:`boundary_directions`.
_BLOCK_PAIRS = 1 << 20
_BLOCK_POINTS = 512


def boundary_directions(points_m: np.ndarray, obst: PolygonSet, reach_m: float, *, outside_known: bool = False):
    """Nearest boundary point of each obstacle within ``reach_m`` of each point (m).

    Returns ``(point, owner, signed_m, unit)`` over the (point, obstacle) pairs whose
    boundary lies within ``reach_m`` of the point: the exact signed distance (negative
    inside) and the unit vector along which it grows fastest (away from the nearest
    boundary point outside, towards it inside; the edge's outward normal on the
    boundary). Used to push a path away from polygons as from circle centres.
    ``outside_known``: the caller knows that no point lies inside any obstacle (e.g.
    the points of a certified path); the even-odd inside test is then skipped.
    Blocks of consecutive points are measured against the edges near their bounding
    box, dense in numpy, so a large ``reach_m`` costs at most points x edges.
    """
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros((0, 2)))
    if obst.n_owners == 0 or len(p) == 0 or not reach_m >= 0:
        return empty
    by_owner = np.argsort(obst.edge_owner, kind="stable")
    e_a, e_b, e_own = obst.edge_start_m[by_owner], obst.edge_end_m[by_owner], obst.edge_owner[by_owner]
    e_lo, e_hi = np.minimum(e_a, e_b), np.maximum(e_a, e_b)
    # short blocks: consecutive points (a path) then have a small box, and few edges near it
    block = max(1, min(_BLOCK_PAIRS // obst.n_edges, _BLOCK_POINTS))
    parts = []
    for s in range(0, len(p), block):
        q = p[s:s + block]
        near = np.flatnonzero(np.all((e_lo <= q.max(axis=0) + reach_m) & (e_hi >= q.min(axis=0) - reach_m), axis=1))
        if len(near) == 0:
            continue
        a, d = e_a[near], e_b[near] - e_a[near]
        dd = np.sum(d * d, axis=1)
        w = q[:, None, :] - a[None]
        t = np.clip(np.einsum("bek,ek->be", w, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        rel = w - t[..., None] * d
        dist = np.hypot(rel[..., 0], rel[..., 1])  # (B, E_near), edges grouped by owner
        own = e_own[near]
        starts = np.flatnonzero(np.r_[True, own[1:] != own[:-1]])
        lowest = np.minimum.reduceat(dist, starts, axis=1)  # (B, owners near)
        at_min = (dist == np.repeat(lowest, np.diff(np.r_[starts, len(own)]), axis=1)) & (dist <= reach_m)
        rows, cols = np.nonzero(at_min)
        key = rows * obst.n_owners + own[cols]
        _, first = np.unique(key, return_index=True)  # one nearest edge per (point, owner)
        rows, cols = rows[first], cols[first]
        normal = np.column_stack([d[cols, 1], -d[cols, 0]]) / np.sqrt(np.where(dd[cols] > 0, dd[cols], 1.0))[:, None]
        parts.append((rows + s, own[cols], dist[rows, cols], rel[rows, cols], normal))
    if not parts:
        return empty
    pt, owner, dist, rel, normal = (np.concatenate(x) for x in zip(*parts))
    if len(pt) == 0:
        return empty
    unit = np.where((dist > 0)[:, None], rel / np.where(dist > 0, dist, 1.0)[:, None], normal)
    if outside_known:
        return pt, owner, dist, unit
    uniq, back = np.unique(pt, return_inverse=True)
    inside = _inside(obst, p[uniq])[back, owner]
    sign = np.where(inside, -1.0, 1.0)
    return pt, owner, sign * dist, sign[:, None] * unit


def owner_gaps(obst: PolygonSet, reach_m: float) -> np.ndarray:
    """(K,) smallest distance (m) between the boundary of each obstacle and that of any
    other, when below ``reach_m`` (+inf otherwise; 0 where two boundaries touch or cross)."""
    gap = np.full(obst.n_owners, np.inf)
    if obst.n_owners < 2:
        return gap
    lo = np.minimum(obst.edge_start_m, obst.edge_end_m)
    hi = np.maximum(obst.edge_start_m, obst.edge_end_m)
    qi, ei = obst.candidate_pairs(lo - reach_m, hi + reach_m)
    other = obst.edge_owner[qi] != obst.edge_owner[ei]
    qi, ei = qi[other], ei[other]
    if len(qi):
        d = _segment_segment_distance(obst.edge_start_m[qi], obst.edge_end_m[qi],
                                      obst.edge_start_m[ei], obst.edge_end_m[ei])
        d = np.where(d <= reach_m, d, np.inf)
        np.minimum.at(gap, obst.edge_owner[qi], d)
    return gap
