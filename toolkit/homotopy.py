"""Homotopy-class signatures of paths among circular obstacles.

A path from start to goal and the straight segment back from goal to start close
a loop; its winding number round each obstacle centre says on which side (and how
many times round) the path passes that obstacle, relative to the straight line.
Two collision-free paths with equal winding vectors go round every obstacle the
same way: the signature used to tell homotopy classes apart (the winding vector is
the abelianised class; paths that differ only in the order of their windings
share it, which no shortest path does).
"""
from __future__ import annotations

import numpy as np

__all__ = ["crossing_signatures", "swept_angles", "winding_signatures", "signature_points_m"]


def signature_points_m(scenario) -> np.ndarray:
    """Points the signatures wind round: (K, 2), m.

    The circle centres, then one interior point per polygon
    (:func:`toolkit.polygons.interior_point`) and one cell centre per connected piece
    of a map's obstacle cells. A circle-only scene gives its centres unchanged.
    """
    pts = [np.asarray(scenario.centers_m, dtype=float).reshape(-1, 2)]
    if scenario.polygons:
        from .polygons import interior_point

        pts.append(np.array([interior_point(p) for p in scenario.polygons]))
    if scenario.occupancy_grid is not None:
        pts.append(scenario.occupancy_grid.component_points_m)
    return pts[0] if len(pts) == 1 else np.concatenate(pts)


def swept_angles(paths_m: np.ndarray, centers_m: np.ndarray) -> np.ndarray:
    """Total signed angle (rad) each polyline sweeps round each centre: (P, K).

    ``paths_m`` (P, S, 2); each step's angle is that of the chord seen from the
    centre, in (-pi, pi] (arctan2 of the cross and dot products).
    """
    p = np.asarray(paths_m, dtype=float)
    c = np.asarray(centers_m, dtype=float)
    ux = p[None, :, :, 0] - c[:, 0, None, None]  # (K, P, S)
    uy = p[None, :, :, 1] - c[:, 1, None, None]
    cross = ux[..., :-1] * uy[..., 1:] - uy[..., :-1] * ux[..., 1:]
    dot = ux[..., :-1] * ux[..., 1:] + uy[..., :-1] * uy[..., 1:]
    return np.arctan2(cross, dot).sum(axis=2).T


def winding_signatures(paths_m: np.ndarray, start_m, goal_m, centers_m: np.ndarray) -> np.ndarray:
    """Winding number (int8) of each path closed by the straight goal-start segment
    round each centre: (P, K). Rows are the paths' homotopy signatures."""
    c = np.asarray(centers_m, dtype=float)
    if not len(c):
        return np.zeros((len(paths_m), 0), dtype=np.int8)
    line = np.array([[start_m, goal_m]], dtype=float)
    turns = (swept_angles(paths_m, c) - swept_angles(line, c)) / (2.0 * np.pi)
    return np.rint(turns).astype(np.int8)


def crossing_signatures(paths_m: np.ndarray, start_m, goal_m, centers_m: np.ndarray) -> np.ndarray:
    """:func:`winding_signatures` by counting crossings instead of summing angles: (P, K) int8.

    The winding number of the closed loop round a centre is the signed number of
    times the loop crosses the vertical ray up from it (a crossing above the centre
    moving left counts +1, moving right -1). Only the sign of ``x - c_x`` is
    computed over all (K, P, S); the few crossings are then located exactly, so it
    is several times cheaper than the swept angles for large pools. Equal to
    :func:`winding_signatures` for every path that passes through no centre.
    """
    p = np.asarray(paths_m, dtype=float)
    c = np.asarray(centers_m, dtype=float)
    n_paths, n_centres = p.shape[0], len(c)
    out = np.zeros((n_paths, n_centres), dtype=np.int32)
    if not n_centres:
        return out.astype(np.int8)
    loop_x = p[..., 0]
    right = loop_x[None] > c[:, 0, None, None]  # (K, P, S)
    k, i, j = np.nonzero(right[..., 1:] != right[..., :-1])  # segment j of path i crosses x = c_x[k]
    x0, y0, x1, y1 = p[i, j, 0], p[i, j, 1], p[i, j + 1, 0], p[i, j + 1, 1]
    y_cross = y0 + (c[k, 0] - x0) * (y1 - y0) / (x1 - x0)
    above = y_cross > c[k, 1]
    np.add.at(out, (i[above], k[above]), np.where(x1[above] > x0[above], -1, 1))
    # the closing segment, goal back to start
    (sx, sy), (gx, gy) = np.asarray(start_m, float), np.asarray(goal_m, float)
    crosses = (gx > c[:, 0]) != (sx > c[:, 0])
    if crosses.any():
        yc = gy + (c[:, 0] - gx) * (sy - gy) / np.where(crosses, sx - gx, 1.0)
        out += np.where(crosses & (yc > c[:, 1]), np.where(sx > gx, -1, 1), 0)[None, :]
    return out.astype(np.int8)
