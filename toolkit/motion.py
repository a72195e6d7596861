"""Certificate of an executed motion: the exact arcs that wheel commands produce.

A wheel profile or an avoidance run is a list of wheel speeds, each held constant over
one sample interval. Between samples the robot then drives an exact arc of the
kinematic model (Eqs 2-4, erratum 1 applied: ``theta' = (V_R - V_L)/D``): a circle of
signed radius ``v/omega``, a straight segment when ``omega = 0``, a turn in place when
``v = 0``. :func:`certify_motion` checks that whole continuous motion, not only its
samples, against every static obstacle (exact point-to-arc distance), the bounds (the
arc's extreme points) and the goal (final position). It is the check for what is
executed, where :func:`toolkit.geometry.certify` checks a planned polyline.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import CERT_TOL_M
from .kinematics import integrate_arcs, integrate_body_arcs, wheel_to_body_speeds
from .scenario import Scenario

__all__ = ["MotionCertificate", "Arcs", "arcs_from_commands", "arc_point_distance", "certify_motion",
           "GOAL_TOL_M"]

#: Default tolerance (m) on the final position of an executed motion.
GOAL_TOL_M = 0.01

#: An arc whose sagitta is below this (m) is measured as its chord, and the sagitta is
#: subtracted from its clearance: the circle formula ``| |Q - C| - R |`` cancels
#: catastrophically as ``R = v/omega`` grows (an error of about R * 2e-16).
_STRAIGHT_SAGITTA_M = 1e-6

#: Against polygons and map cells each arc is cut into pieces whose sagitta is at most
#: this (m); the pieces' chords are certified exactly and the sagitta subtracted.
_POLYGON_SAGITTA_M = 1e-5

#: At most this many pieces per interval (a safeguard; the sagitta bound still holds, larger).
_MAX_PIECES = 4096

#: Pairs (interval x obstacle) per chunk of the vectorised distance: bounds memory.
_CHUNK_PAIRS = 1 << 20

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Arcs:
    """The motion between samples: interval ``i`` starts at ``poses[i]`` and ends at ``poses[i+1]``.

    ``v_mps``, ``omega_radps`` and ``dt_s`` are (K,) and constant over each interval;
    ``poses`` is (K + 1, 3), heading unwrapped.
    """

    poses: np.ndarray
    v_mps: np.ndarray
    omega_radps: np.ndarray
    dt_s: np.ndarray

    @property
    def sweep_rad(self) -> np.ndarray:
        """Heading change over each interval (rad), signed."""
        return self.omega_radps * self.dt_s

    @property
    def length_m(self) -> np.ndarray:
        """Distance driven over each interval (m)."""
        return np.abs(self.v_mps) * self.dt_s


def arcs_from_commands(pose0, v_right_mps, v_left_mps, dt_s, wheel_base_m: float) -> Arcs:
    """The exact arcs that constant wheel speeds produce from ``pose0`` (x_m, y_m, theta_rad)."""
    poses = integrate_arcs(pose0, v_right_mps, v_left_mps, dt_s, wheel_base_m)
    v, omega = wheel_to_body_speeds(np.asarray(v_right_mps, float), np.asarray(v_left_mps, float), wheel_base_m)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), np.shape(v)).astype(float)
    return Arcs(poses, np.atleast_1d(v).astype(float), np.atleast_1d(omega).astype(float), dt)


def _in_sweep(angle: np.ndarray, start: np.ndarray, sweep: np.ndarray) -> np.ndarray:
    """Whether polar ``angle`` lies on the arc that starts at ``start`` and turns by ``sweep``."""
    ahead = np.where(sweep >= 0, angle - start, start - angle) % _TWO_PI
    return (ahead <= np.abs(sweep)) | (np.abs(sweep) >= _TWO_PI)


def _arc_geometry(arcs: Arcs):
    """Per interval: circle centre (K, 2), radius (K,), start polar angle, and a 'curved' mask."""
    p = arcs.poses[:-1]
    sweep = arcs.sweep_rad
    sagitta = arcs.length_m * np.abs(sweep) / 8.0  # small-angle sagitta, an upper bound
    curved = (sagitta >= _STRAIGHT_SAGITTA_M) & (arcs.v_mps != 0.0)
    rho = np.where(curved, arcs.v_mps / np.where(curved, arcs.omega_radps, 1.0), 0.0)
    centre = p[:, :2] + rho[:, None] * np.stack([-np.sin(p[:, 2]), np.cos(p[:, 2])], axis=1)
    # p - C = rho (sin th, -cos th): polar angle th - pi/2 for rho > 0, th + pi/2 for rho < 0
    start_angle = p[:, 2] - np.sign(rho) * (0.5 * math.pi)
    polar_sweep = sweep  # the polar angle turns with the heading
    straight_err = np.where(curved, 0.0, sagitta)
    return centre, np.abs(rho), start_angle, polar_sweep, curved, straight_err


def arc_point_distance(arcs: Arcs, points_m) -> np.ndarray:
    """Exact distance (m) from each interval's arc to each point: (K, M).

    A point whose polar angle about the arc's circle falls inside the swept range is
    ``| |Q - C| - R |`` away; otherwise the nearer end is closest. Near-straight arcs
    (sagitta below 1 nm) are measured as chords minus their sagitta (conservative).
    """
    q = np.asarray(points_m, dtype=float).reshape(-1, 2)
    k, m = len(arcs.v_mps), len(q)
    rows, cols = np.repeat(np.arange(k), m), np.tile(np.arange(m), k)
    return _pair_distance(arcs, rows, q[cols]).reshape(k, m)


def _pair_distance(arcs: Arcs, rows: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Exact distance from the arc of interval ``rows[j]`` to point ``q[j]``, chunked: (J,)."""
    centre, radius, a0, sweep, curved, err = _arc_geometry(arcs)
    out = np.empty(len(rows))
    for s in range(0, len(rows), _CHUNK_PAIRS):
        i, p = rows[s:s + _CHUNK_PAIRS], q[s:s + _CHUNK_PAIRS]
        a, b = arcs.poses[i, :2], arcs.poses[i + 1, :2]
        ab, ap = b - a, p - a
        t = np.clip(np.einsum("ij,ij->i", ap, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
        d_chord = np.hypot(*(ap - t[:, None] * ab).T) - err[i]
        rel = p - centre[i]
        on_arc = _in_sweep(np.arctan2(rel[:, 1], rel[:, 0]), a0[i], sweep[i])
        d_circle = np.abs(np.hypot(rel[:, 0], rel[:, 1]) - radius[i])
        d_ends = np.minimum(np.hypot(*(p - a).T), np.hypot(*(p - b).T))
        out[s:s + _CHUNK_PAIRS] = np.where(curved[i], np.where(on_arc, d_circle, d_ends), d_chord)
    return out


def _arc_extent(arcs: Arcs) -> tuple[np.ndarray, np.ndarray]:
    """Per interval, the (K, 2) lowest and highest x, y the arc reaches."""
    centre, radius, a0, sweep, curved, err = _arc_geometry(arcs)
    ends = np.stack([arcs.poses[:-1, :2], arcs.poses[1:, :2]])
    lo, hi = ends.min(axis=0) - err[:, None], ends.max(axis=0) + err[:, None]
    for axis, angle, sign in ((0, 0.0, 1), (0, math.pi, -1), (1, 0.5 * math.pi, 1), (1, 1.5 * math.pi, -1)):
        reach = curved & _in_sweep(np.full_like(a0, angle), a0, sweep)
        extreme = centre[:, axis] + sign * radius
        if sign > 0:
            hi[:, axis] = np.where(reach, np.maximum(hi[:, axis], extreme), hi[:, axis])
        else:
            lo[:, axis] = np.where(reach, np.minimum(lo[:, axis], extreme), lo[:, axis])
    return lo, hi


@dataclass(frozen=True)
class MotionCertificate:
    """Result of :func:`certify_motion`; every length in m, times in s.

    ``min_clearance_m``: smallest clearance over the whole continuous motion and every
    static obstacle (circles: distance to centre - radius - clearance; polygons and map
    cells: signed distance - clearance), +inf with none, negative inside.
    ``worst_obstacle`` / ``worst_t_s``: the circle and time where that happens (None when
    the nearest obstacle is a polygon or a map cell).
    ``polygon_clearance_m``: the same against polygons and occupied or unknown map cells
    (+inf with none; a lower bound within 10 um of the exact value). ``bounds_margin_m``: how far
    the motion stays inside the bounds (negative outside). ``goal_error_m``: final
    position to goal. ``valid`` needs all three within tolerance and every number finite.
    """

    valid: bool
    min_clearance_m: float
    worst_obstacle: int | None
    worst_t_s: float | None
    bounds_margin_m: float
    goal_error_m: float
    reason: str = ""
    polygon_clearance_m: float = math.inf

    def to_dict(self) -> dict:
        def num(x):
            return float(x) if x is not None and math.isfinite(x) else None

        return {"valid": self.valid, "min_clearance_m": num(self.min_clearance_m),
                "worst_obstacle": self.worst_obstacle, "worst_t_s": num(self.worst_t_s),
                "bounds_margin_m": num(self.bounds_margin_m), "goal_error_m": num(self.goal_error_m),
                "polygon_clearance_m": num(self.polygon_clearance_m), "reason": self.reason}


def _static_clearance(arcs: Arcs, scenario: Scenario) -> tuple[float, int | None, int | None]:
    """Minimum clearance over all arcs and circles, with the obstacle and interval where it occurs."""
    if not len(scenario.obstacles) or not len(arcs.v_mps):
        return math.inf, None, None
    # Prefilter: the start point bounds the arc distance from above, minus the length from below.
    centres, infl = scenario.centers_m, scenario.inflated_radii_m
    start, length = arcs.poses[:-1, :2], arcs.length_m
    step = max(1, _CHUNK_PAIRS // len(centres))

    def upper(s):  # (rows, M) distance from each interval's start, less the inflated radius
        d = start[s:s + step, None, :] - centres[None]
        return np.hypot(d[..., 0], d[..., 1]) - infl[None]

    best = min(upper(s).min() for s in range(0, len(start), step))
    rows, cols = [], []
    for s in range(0, len(start), step):
        r, c = np.nonzero(upper(s) - length[s:s + step, None] <= best)
        rows.append(r + s)
        cols.append(c)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    gaps = _pair_distance(arcs, rows, centres[cols]) - infl[cols]
    k = int(np.argmin(gaps))
    return float(gaps[k]), int(cols[k]), int(rows[k])


def _polygon_clearance(arcs: Arcs, scenario: Scenario) -> tuple[float, int | None]:
    """A lower bound (within ``_POLYGON_SAGITTA_M``) on the clearance from polygons and map
    cells over the whole motion, and the obstacle attaining it (None without any)."""
    if scenario.polygon_set is None or not len(arcs.v_mps):
        return math.inf, None
    from .polygons import certify_polygons

    bend = arcs.length_m * np.abs(arcs.sweep_rad) / 8.0  # sagitta of the whole interval (small-angle bound)
    pieces = np.clip(np.ceil(np.sqrt(bend / _POLYGON_SAGITTA_M)), 1, _MAX_PIECES).astype(int)
    sweep = np.abs(arcs.sweep_rad) / pieces
    pieces = np.where(sweep > 0.5, np.minimum(np.ceil(np.abs(arcs.sweep_rad) / 0.5), _MAX_PIECES), pieces).astype(int)
    piece_sagitta = float(np.max(arcs.length_m / pieces * np.abs(arcs.sweep_rad / pieces) / 8.0))
    dense = integrate_body_arcs(arcs.poses[0], np.repeat(arcs.v_mps, pieces), np.repeat(arcs.omega_radps, pieces),
                                np.repeat(arcs.dt_s / pieces, pieces))
    # the pieces restart from the integrated poses, so re-anchor them on the exact sample poses
    starts = np.concatenate([[0], np.cumsum(pieces)])
    dense[starts] = arcs.poses
    cert = certify_polygons(dense[:, :2], scenario.polygon_set, scenario.clearance_m)
    return float(cert.min_clearance_m) - piece_sagitta, cert.closest_polygon


def certify_motion(arcs: Arcs, scenario: Scenario, *, t0_s: float = 0.0, goal_tol_m: float = GOAL_TOL_M,
                   tol_m: float = CERT_TOL_M, check_goal: bool = True) -> MotionCertificate:
    """Certify the continuous executed motion ``arcs`` against ``scenario``'s static world.

    Valid means every number finite, the whole motion (between samples too) at distance
    >= radius + clearance from every static obstacle centre and inside the bounds (both
    within ``tol_m``), and, with ``check_goal``, the final position within ``goal_tol_m``
    of the goal. ``t0_s`` is the time of the first pose (for ``worst_t_s``).
    """
    finite = all(np.all(np.isfinite(x)) for x in (arcs.poses, arcs.v_mps, arcs.omega_radps, arcs.dt_s))
    if not finite or not len(arcs.poses):
        return MotionCertificate(False, -math.inf, None, None, -math.inf, math.inf, "motion has non-finite values")
    clear, worst, interval = _static_clearance(arcs, scenario)
    worst_t = None if interval is None else float(t0_s + np.sum(arcs.dt_s[:interval]))
    if len(arcs.v_mps):
        lo, hi = _arc_extent(arcs)
        margin = float(min((lo - scenario.lower_m).min(), (scenario.upper_m - hi).min()))
    else:
        p = arcs.poses[:, :2]
        margin = float(min((p - scenario.lower_m).min(), (scenario.upper_m - p).min()))
    goal_err = float(np.hypot(*(arcs.poses[-1, :2] - scenario.goal_m)))
    poly_clear, poly_k = _polygon_clearance(arcs, scenario)
    reasons = []
    if poly_clear < -tol_m:
        what = f"polygon {poly_k}" if poly_k is not None and poly_k < len(scenario.polygons) else "an occupied map cell"
        reasons.append(f"the executed motion comes within the clearance of {what} by {-poly_clear:.3g} m")
    if clear < -tol_m:
        reasons.append(f"the executed motion enters obstacle {worst}'s clearance by {-clear:.3g} m "
                       f"at t = {worst_t:.2f} s")
    if margin < -tol_m:
        reasons.append(f"the executed motion leaves the bounds by {-margin:.3g} m")
    if check_goal and not goal_err <= goal_tol_m:
        reasons.append(f"the executed motion ends {goal_err:.3g} m from the goal (tolerance {goal_tol_m:g} m)")
    if not all(math.isfinite(x) or x == math.inf for x in (clear, margin, goal_err, poly_clear)):
        reasons.append("the certificate has non-finite values")
    if poly_clear < clear:  # the nearest static obstacle is a polygon or a map cell
        clear, worst, worst_t = poly_clear, None, None
    return MotionCertificate(not reasons, clear, worst, worst_t, margin, goal_err, "; ".join(reasons), poly_clear)
