"""Control points -> smooth path, for a whole population at once.

A candidate path is a natural cubic spline through start, the ``n`` interior control
points and goal, on a chord-length parameter, sampled at the same number q of
points in each of its n + 1 pieces, evenly spaced in the parameter inside a piece
((n + 1) q + 1 >= ``n_samples`` points in all). The chord-length parameter (rather than the uniform one of
the MATLAB heritage) keeps the curve from looping or overshooting when control points
are unevenly spaced, which matters when they bunch up around an obstacle; the natural
end condition gives zero curvature at start and goal, so the robot starts and stops
driving straight. The sampled polyline is the path: costs, certificates and the
exported ``path_m`` all use the same points.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["spline_paths", "samples_per_interval", "n_path_points"]


def samples_per_interval(n_points: int, n_samples: int) -> int:
    """Samples q per knot interval so that the path has at least ``n_samples`` points."""
    return max(1, -(-(n_samples - 1) // (n_points + 1)))


def n_path_points(n_points: int, n_samples: int) -> int:
    """Points of a sampled path: (n_points + 1) q + 1 >= n_samples."""
    return (n_points + 1) * samples_per_interval(n_points, n_samples) + 1


@lru_cache(maxsize=16)
def _power_basis(q: int) -> np.ndarray:
    """[1, f, f^2, f^3] at f = 0, 1/q, ..., (q-1)/q, (4, q); cached (read-only)."""
    frac = np.arange(q) / q
    basis = np.stack([np.ones(q), frac, frac**2, frac**3])
    basis.flags.writeable = False
    return basis


def spline_paths(start_m, goal_m, control_points_m: np.ndarray, n_samples: int = 200,
                 coordinate_major: bool = False) -> np.ndarray:
    """Sample the chord-length natural cubic splines of a population.

    Parameters
    ----------
    start_m, goal_m : (2,) start and goal in m.
    control_points_m : (P, n, 2) interior control points (n >= 0), or (n, 2) for one path.
    n_samples : at least this many points per path, including start and goal
        (exactly :func:`n_path_points`).

    coordinate_major : return (2, P, n_samples) instead, the layout the vectorised
        cost wants (x and y as separate contiguous planes).

    Returns
    -------
    (P, N, 2) polylines in m (or (N, 2) for one path), N = n_path_points(n, n_samples).
    """
    cp = np.asarray(control_points_m, dtype=float)
    single = cp.ndim == 2
    if single:
        cp = cp[None]
    P, n = cp.shape[0], cp.shape[1]
    start, goal = np.asarray(start_m, float), np.asarray(goal_m, float)
    m = n + 2
    y = np.empty((P, m, 2))  # nodes (filled in place: broadcast_to + concatenate cost more)
    y[:, 0], y[:, 1:-1], y[:, -1] = start, cp, goal
    dy = y[:, 1:] - y[:, :-1]  # np.diff(y, axis=1), once and without its overhead
    chord = np.sqrt(dy[..., 0] ** 2 + dy[..., 1] ** 2)  # (P, m-1); the same sum as over the last axis
    # Coincident nodes would make a zero-length interval: give each a small floor.
    total = np.add.reduce(chord, axis=1, keepdims=True)  # chord.sum, less overhead
    h = np.maximum(chord, 1e-6 * np.maximum(total, 1e-12))

    slope = dy / h[..., None]  # (P, m-1, 2)
    M = np.zeros((P, m, 2))  # second derivatives, zero at both ends (natural spline)
    if m > 2:
        k = m - 2
        A = np.zeros((P, k, k))
        flat = A.reshape(P, k * k)  # diagonals as strided slices of the flat matrices
        flat[:, :: k + 1] = 2.0 * (h[:, :-1] + h[:, 1:])
        flat[:, k :: k + 1] = h[:, 1:-1]  # sub-diagonal
        flat[:, 1 :: k + 1] = h[:, 1:-1]  # super-diagonal
        rhs = 6.0 * (slope[:, 1:] - slope[:, :-1])  # (P, k, 2)
        M[:, 1:-1] = np.linalg.solve(A, rhs)

    # q samples per knot interval, evenly spaced in the parameter inside it: the
    # sample -> interval map is fixed, so evaluating every spline is one matrix
    # product of per-interval power-form coefficients with [1, f, f^2, f^3].
    q = samples_per_interval(n, n_samples)
    hh = h[..., None]
    c1 = slope - hh * (2.0 * M[:, :-1] + M[:, 1:]) / 6.0  # slope = dy / hh
    c3 = (M[:, 1:] - M[:, :-1]) / (6.0 * hh)
    # S(a) = y_i + a c1 + a^2 c2 + a^3 c3, a = f h_i: fold the powers of h_i in
    # built in the (2, P, m-1, 4) layout the product wants, without a stack and a copy
    coef = np.empty((2, P, m - 1, 4))
    terms = coef.transpose(1, 2, 0, 3)  # (P, m-1, 2, 4) view: the products write in place
    terms[..., 0] = y[:, :-1]
    np.multiply(c1, hh, out=terms[..., 1])
    np.multiply(0.5 * M[:, :-1], hh**2, out=terms[..., 2])
    np.multiply(c3, hh**3, out=terms[..., 3])
    body = coef.reshape(-1, 4) @ _power_basis(q)  # (2*P*(m-1), q)
    n_samples = (m - 1) * q + 1
    xy = np.empty((2, P, n_samples))
    xy[:, :, :-1] = body.reshape(2, P, (m - 1) * q)
    xy[:, :, 0], xy[:, :, -1] = start[:, None], goal[:, None]  # exact ends, free of rounding
    if coordinate_major:
        return xy[:, 0] if single else xy
    pts = np.ascontiguousarray(xy.transpose(1, 2, 0))
    return pts[0] if single else pts
