"""The static obstacles as the window NLP sees them: circles, and circle chains covering the
edges of polygons and map cells.

The window NLP (:mod:`toolkit.avoid.replan`) keeps its nodes outside discs, one per static
slot: smooth constraints ``|X_j - c|^2 >= R^2``. A circular obstacle is one disc (its radius
+ clearance + the NLP's static margin ``m``). A polygon, or the boundary of a map's occupied
cells (:attr:`toolkit.scenario.Scenario.polygon_set`), is covered by a *chain* of discs
centred on its boundary edges: on every edge of length ``L``, ``ceil(L / h) + 1`` centres
equally spaced from end to end (the vertices included, shared vertices once), each of radius
``R = b + e``, with

* ``b = max(c + m, sqrt((c + s)^2 + (l / 2)^2))`` the band kept: ``c`` the clearance,
  ``l = v_wheel Ts`` the longest step between two nodes and ``s = v_wheel^2 Ts^2 / (16 D)``
  the largest sagitta of the arc driven over one step (``|v| + |omega| D / 2 <= v_wheel``
  makes ``|v| |omega| <= v_wheel^2 / (2 D)``, and an arc of length ``|v| Ts`` turning
  ``|omega| Ts`` bulges at most ``|v| |omega| Ts^2 / 8`` from its chord);
* ``e`` the over-reach allowed (``nlp_chain_overreach_m``): no disc reaches farther than
  ``b + e`` from the boundary;
* ``h = 2 sqrt(e (2 b + e))`` the spacing.

Cover: a point ``p`` within ``b`` of the boundary has a nearest boundary point ``q`` on some
edge; if ``q`` is a vertex, that vertex is a centre and ``|p - q| < b < R``; otherwise
``p - q`` is normal to the edge and a centre lies within ``h / 2`` of ``q`` along it, so its
distance to ``p`` is below ``sqrt(b^2 + h^2 / 4) = R``. So a node outside every disc of the
chain (and outside the region) keeps ``b`` from the region. Chords: two nodes at least
``b`` from every point ``x`` of the region, at most ``l`` apart, span a chord whose points
are at least ``sqrt(b^2 - l^2 / 4)`` from ``x`` (the nearest chord point to ``x`` is at worst
its midpoint), so the chord keeps ``c + s`` and the arc driven between them keeps ``c``: no
chord cuts between two discs into the clearance. With the default clearance (0.1 m) and
margin (0.02 m) ``b = c + m``, so the polygons keep the same margin as the circles, and
``e = 0.02`` m gives ``h = 0.144`` m.

Every disc (circles first, in the scenario's order, so a circle's index is its obstacle
index; then the chains) is a candidate for the NLP's static slots; the NLP takes the nearest
to its window (:meth:`toolkit.avoid.replan.ReplanNLP.solve`). The cover is computed once per
scenario, margin and robot (:func:`static_cover`, cached on the scenario's edge set).
"""
from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..geometry import polyline_point_distance
from ..polygons import PolygonSet, point_signed_distance

__all__ = ["StaticCover", "static_cover", "chain_band_m", "chain_circles", "disc_gaps", "points_in_discs",
           "entered_discs"]


@dataclass(frozen=True, eq=False)
class StaticCover:
    """The discs the window NLP keeps its nodes out of.

    ``centers_m`` (n, 2) and ``radii_m`` (n,), m: the scenario's circles first
    (``n_circles`` rows, radius + clearance + margin), then the chain discs of the polygons
    and map cells (``radii_m = band_m + overreach``, spaced ``spacing_m`` along the edges);
    ``band_m``: every point within it of a polygon or map-cell boundary lies inside a chain
    disc (0 without polygons)."""

    centers_m: np.ndarray
    radii_m: np.ndarray
    n_circles: int
    band_m: float = 0.0
    spacing_m: float = math.inf

    @property
    def n_chain(self) -> int:
        return len(self.radii_m) - self.n_circles


def chain_band_m(clearance_m: float, margin_m: float, robot) -> float:
    """The band ``b`` (m) the chains keep the nodes out of (module docstring): the clearance
    plus the margin, or more if one step's chord and arc need it."""
    step_m = robot.max_wheel_speed_mps * robot.sample_time_s
    sag_m = (robot.max_wheel_speed_mps * robot.sample_time_s) ** 2 / (16.0 * robot.wheel_base_m)
    return max(clearance_m + margin_m, math.hypot(clearance_m + sag_m, 0.5 * step_m))


def chain_circles(obst: PolygonSet, band_m: float, overreach_m: float) -> tuple[np.ndarray, float, float]:
    """Chain centres ``(n, 2)`` on the edges of ``obst``, their radius and their spacing (m),
    so that the discs cover every point within ``band_m`` of the edges (module docstring)."""
    if not (band_m > 0 and overreach_m > 0):
        raise InputError(f"nlp_chain_overreach_m and the band must be > 0, got {overreach_m!r} and {band_m!r}")
    radius_m = band_m + overreach_m
    spacing_m = 2.0 * math.sqrt(overreach_m * (2.0 * band_m + overreach_m))
    a, b = obst.edge_start_m, obst.edge_end_m
    if len(a) == 0:
        return np.zeros((0, 2)), radius_m, spacing_m
    n = np.maximum(np.ceil(np.hypot(*(b - a).T) / spacing_m), 1.0).astype(int)
    edge = np.repeat(np.arange(len(a)), n + 1)
    t = (np.arange(len(edge)) - np.repeat(np.cumsum(n + 1) - (n + 1), n + 1)) / np.repeat(n, n + 1)
    # a (1 - t) + b t: the ends exactly at the vertices, so a shared vertex is one centre
    pts = a[edge] * (1.0 - t)[:, None] + b[edge] * t[:, None]
    return np.unique(pts, axis=0), radius_m, spacing_m


_COVERS: "weakref.WeakKeyDictionary[PolygonSet, dict]" = weakref.WeakKeyDictionary()


def static_cover(scenario, margin_m: float, overreach_m: float = 0.02) -> StaticCover:
    """The NLP's candidate discs for ``scenario`` with static margin ``margin_m`` (m); the
    chains (if the scenario has polygons or a map) are cached on its edge set."""
    circles_c = scenario.centers_m
    circles_r = scenario.inflated_radii_m + margin_m
    obst = scenario.polygon_set
    if obst is None or obst.n_edges == 0:
        return StaticCover(circles_c, circles_r, len(circles_r))
    # the edge set is the scenario's own (a cached property), so its circles are fixed too
    key = (float(scenario.clearance_m), float(margin_m), float(overreach_m), scenario.robot)
    per_set = _COVERS.setdefault(obst, {})
    if key not in per_set:
        band = chain_band_m(float(scenario.clearance_m), float(margin_m), scenario.robot)
        pts, radius, spacing = chain_circles(obst, band, float(overreach_m))
        per_set[key] = StaticCover(np.concatenate([circles_c, pts]),
                                   np.concatenate([circles_r, np.full(len(pts), radius)]),
                                   len(circles_r), band, spacing)
    return per_set[key]


def disc_gaps(cover: StaticCover, path_m: np.ndarray, reach_m: float) -> np.ndarray:
    """Distance (m) from the polyline ``path_m`` (n, 2) to each disc of ``cover`` (to its
    centre, less its radius), (rows,); chain discs whose centre lies farther than ``reach_m``
    plus their radius outside the path's bounding box are not measured (+inf: their gap is
    above ``reach_m``)."""
    p = np.asarray(path_m, dtype=float)
    n0 = cover.n_circles
    gap = np.full(len(cover.radii_m), np.inf)
    if n0:
        gap[:n0] = polyline_point_distance(p, cover.centers_m[:n0]) - cover.radii_m[:n0]
    if cover.n_chain:
        near = n0 + _chain_near(cover, p, reach_m)
        gap[near] = polyline_point_distance(p, cover.centers_m[near]) - cover.radii_m[near]
    return gap


def _chain_near(cover: StaticCover, points_m: np.ndarray, pad_m: float) -> np.ndarray:
    """Chain rows (from 0 at the first chain disc) whose centre lies within ``pad_m`` plus
    its radius of the bounding box of ``points_m`` (n >= 1, 2)."""
    n0 = cover.n_circles
    c, pad = cover.centers_m[n0:], cover.radii_m[n0:, None] + pad_m
    return np.flatnonzero(np.all((c >= points_m.min(axis=0) - pad) & (c <= points_m.max(axis=0) + pad), axis=1))


def points_in_discs(cover: StaticCover, points_m: np.ndarray, depth_m: float = 1e-6) -> list[int]:
    """Rows of the chain discs of ``cover`` that some of ``points_m`` (n, 2) lie more than
    ``depth_m`` inside (m)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if not cover.n_chain or not len(p):
        return []
    near = cover.n_circles + _chain_near(cover, p, 0.0)
    c, r = cover.centers_m[near], cover.radii_m[near]
    d = np.hypot(p[:, None, 0] - c[None, :, 0], p[:, None, 1] - c[None, :, 1]) - r[None]
    return near[np.any(d < -depth_m, axis=0)].tolist()


def entered_discs(cover: StaticCover, scenario, path_m: np.ndarray) -> list[int]:
    """Rows of ``cover`` to constrain after ``path_m`` (n, 2) failed the certificate: the
    circle it enters deepest (if it enters one), and for every point of the path closer than
    ``cover.band_m`` to a polygon or map cell, the chain disc that point enters deepest."""
    p = np.asarray(path_m, dtype=float).reshape(-1, 2)
    out = set()
    if cover.n_circles and len(p):
        gap = polyline_point_distance(p, scenario.centers_m) - scenario.inflated_radii_m
        if float(gap.min()) < 0:
            out.add(int(np.argmin(gap)))
    obst = scenario.polygon_set
    if obst is not None and cover.n_chain and len(p):
        close = p[np.min(point_signed_distance(p, obst, cap_m=cover.band_m), axis=1) < cover.band_m]
        near = cover.n_circles + _chain_near(cover, close, 0.0) if len(close) else np.zeros(0, int)
        c, r = cover.centers_m[near], cover.radii_m[near]
        for q in close:  # a point within the band lies inside some disc: the deepest of those near it
            rows = np.flatnonzero(np.all(np.abs(c - q) <= r[:, None], axis=1))
            if len(rows):
                out.add(int(near[rows[np.argmin(np.hypot(*(c[rows] - q).T) - r[rows])]]))
    return sorted(out)
