"""Time parameterisation of a planned path: toppra (wheel speed + acceleration) and ruckig (jerk).

Pipeline
--------
1. :func:`smooth_path` turns the planned dense polyline into a C4 curve (a quintic
   interpolating B-spline through Gaussian-smoothed points) and certifies it with
   :func:`toolkit.geometry.certify`. A polyline has infinite curvature at its vertices and
   a tangent-arc path (the exact optimum) has curvature jumps; with finite wheel
   accelerations a curvature jump forces the robot to stop, so the path must be C2.
   An interpolating spline through many waypoints rings in curvature; Gaussian
   smoothing along arc length (a positive kernel) does not: the smoothed curvature is a
   local average of the original one, without overshoot. Kinks are rounded, with a
   radius of about the smoothing length (default sigma = 5 cm). Smoothing cuts corners,
   and the exact optimum hugs the inflated obstacles, so points of the planned path
   near an obstacle are first pushed outward (per obstacle ``k`` by ``m_k exp(-g / (8
   m_k))``, ``g`` the point's clearance: smooth, and it keeps every pushed clearance
   ``>= m_k``; away from a circle's centre, or from the nearest edge or vertex of a
   polygon or of a connected component of the map's obstacle cells, by its exact
   distance), with ``m_k`` found by a short fixed-point iteration until the smoothed curve
   keeps ``clearance_target_m`` (ramped to 0 at the two ends, which may touch an
   obstacle); if the curve still fails the certificate the smoothing length is halved
   (down to ``min_smoothing_m``). The returned curve is certified valid (or a
   :class:`TimingError` says why not); a planned path that is itself invalid is
   rejected (or, with ``require_valid=False``, smoothed without pushes and reported
   invalid).
2. :func:`toppra_time_law` maps the curve to wheel space,
   ``q_R(u) = s(u) + D theta(u) / 2``, ``q_L(u) = s(u) - D theta(u) / 2``
   (so ``dq_R/ds = 1 + D kappa/2``, ``dq_L/ds = 1 - D kappa/2``), where the wheel speed and
   acceleration limits are toppra's joint velocity and acceleration constraints
   (``DiscretizationType.Interpolation``; collocation can breach limits between
   gridpoints), and solves with ``toppra.algorithm.TOPPRA(..., parametrizer=
   "ParametrizeConstAccel")``. toppra enforces the limits at the gridpoints only
   (default: one per 7 mm of path, at least 200), so the limits given to it are
   tightened by ``margin`` and the caller (:func:`toolkit.profile.profile_toppra`) checks
   the exported profile and re-runs with limits tightened by the measured overshoot.
   ``compute_trajectory`` returns None on failure: this is checked and raised as
   :class:`TimingError`.
3. ruckig: the path progress ``s(t)`` is ONE degree of freedom with speed, acceleration
   and jerk limits mapped conservatively from the wheel limits. Two schemes:
   :func:`path_limits_from_wheels` (global: one speed limit ``v_wheel / (1 + D kappa_max/2)``
   for the whole path, one ruckig call, :func:`ruckig_move`) and
   :func:`ruckig_piecewise` (speed caps that follow the local curvature, zones, ruckig
   speed changes between them; the default for profiles). The open-source ruckig has no
   intermediate waypoints and ignores position limits: asked to stop (or to reach a
   speed) in a distance shorter than its braking distance, it overshoots and reverses.
   :func:`ruckig_move` therefore checks the distance first (:func:`speed_change_distance`)
   and raises :class:`BrakingDistanceError`; it also verifies that the result never
   reverses. :func:`ruckig_speed_change` is the speed-change primitive for moving-obstacle
   avoidance.

All quantities are SI. ``u`` denotes the curve parameter (the arc length of the planned
polyline), ``s`` the arc length of the smoothed curve.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.ndimage import gaussian_filter1d

from .errors import InputError, SolveError
from .geometry import Certificate, certify, path_length
from .scenario import Robot, Scenario

__all__ = [
    "as_path",
    "TimingError",
    "BrakingDistanceError",
    "Curve",
    "SplineCurve",
    "SmoothedPath",
    "smooth_path",
    "WheelSpacePath",
    "ConstAccelLaw",
    "toppra_time_law",
    "speed_lower_bound",
    "PathLimits",
    "path_limits_from_wheels",
    "PathMotion",
    "speed_change_distance",
    "ruckig_speed_change",
    "ruckig_move",
    "trapezoid_law",
    "TrapezoidLaw",
    "validate_robot",
]


class TimingError(SolveError):
    """A time parameterisation could not be computed (toppra returned None, ruckig failed,
    or no certified smoothing of the path was found). The message says which."""


class BrakingDistanceError(InputError):
    """The requested stop (or speed change) does not fit in the distance available:
    ruckig, which ignores position limits, would overshoot the point and reverse."""


def _finite_positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _finite_nonneg(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def validate_robot(robot: Robot) -> Robot:
    """Raise ValueError unless every limit and dimension of ``robot`` is finite and > 0."""
    if not isinstance(robot, Robot):
        raise ValueError(f"expected a Robot, got {type(robot).__name__}")
    for name in ("wheel_radius_m", "wheel_base_m", "max_wheel_speed_mps", "max_wheel_accel_mps2",
                 "max_wheel_jerk_mps3", "sample_time_s"):
        _finite_positive(getattr(robot, name), f"robot.{name}")
    return robot


def as_path(path_m) -> np.ndarray:
    """The path as a finite ``(N >= 2, 2)`` float array in m, repeated points dropped.

    Raises :class:`~toolkit.errors.InputError` for a wrong shape, a non-finite point or a
    path of zero length."""
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise InputError(f"path must be an (N >= 2, 2) array in m, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InputError("path has non-finite points")
    # drop repeated points (zero-length segments)
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-12])
    p = p[keep]
    if len(p) < 2 or path_length(p) <= 1e-9:
        raise InputError("path has zero length")
    return p


# ----------------------------------------------------------------------------- curves


class Curve:
    """A C2 plane curve ``c(u)``, ``u`` in ``[0, u_end]``, with arc-length tables.

    Subclasses implement :meth:`_eval` (``(M, 2)`` derivative of order 0..3 at ``u``).
    The tables (``table_spacing`` in u, default 1 mm) give ``s(u)`` (trapezoid rule on
    ``|c'(u)|``), its inverse, the unwrapped heading, and the signed curvature with its
    first two arc-length derivatives (finite differences of the analytic curvature).
    """

    def __init__(self, u_end: float, table_spacing: float = 1e-3):
        self.u_end = float(u_end)
        n = int(min(200_001, max(2001, math.ceil(self.u_end / table_spacing) + 1)))
        u = np.linspace(0.0, self.u_end, n)
        d1 = self._eval(u, 1)
        d2 = self._eval(u, 2)
        sp = np.hypot(d1[:, 0], d1[:, 1])
        if np.any(sp <= 1e-12 * max(1.0, float(sp.max()))):
            raise ValueError("curve has a cusp (zero speed |c'(u)|)")
        s = np.concatenate([[0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1]) * np.diff(u))])
        kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp**3
        self._u = u
        self._s = s
        self._theta = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
        self._kappa = kappa
        self._dkappa = np.gradient(kappa, s)
        self._d2kappa = np.gradient(self._dkappa, s)

    # -- to implement
    def _eval(self, u: np.ndarray, order: int) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    # -- evaluation
    def __call__(self, u, order: int = 0) -> np.ndarray:
        """Point (order 0) or derivative w.r.t. ``u``; shape (M, 2) (or (2,) for a scalar)."""
        uu = np.asarray(u, dtype=float)
        out = self._eval(np.atleast_1d(uu), order)
        return out[0] if uu.ndim == 0 else out

    @property
    def length_m(self) -> float:
        return float(self._s[-1])

    def s_of_u(self, u) -> np.ndarray:
        return np.interp(u, self._u, self._s)

    def u_of_s(self, s) -> np.ndarray:
        return np.interp(s, self._s, self._u)

    def heading(self, u) -> np.ndarray:
        """Unwrapped heading (rad) at ``u``, continuous with the table."""
        uu = np.atleast_1d(np.asarray(u, dtype=float))
        d1 = self._eval(uu, 1)
        raw = np.arctan2(d1[:, 1], d1[:, 0])
        ref = np.interp(uu, self._u, self._theta)
        th = ref + (raw - ref + np.pi) % (2 * np.pi) - np.pi
        return th[0] if np.ndim(u) == 0 else th

    def curvature(self, u) -> np.ndarray:
        """Signed curvature (1/m, positive turning left) at ``u``."""
        uu = np.atleast_1d(np.asarray(u, dtype=float))
        d1, d2 = self._eval(uu, 1), self._eval(uu, 2)
        k = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / np.hypot(d1[:, 0], d1[:, 1]) ** 3
        return k[0] if np.ndim(u) == 0 else k

    def pose(self, u) -> np.ndarray:
        """(M, 3) poses ``(x, y, theta)`` at ``u`` (heading along the tangent)."""
        uu = np.atleast_1d(np.asarray(u, dtype=float))
        p = self._eval(uu, 0)
        return np.column_stack([p, self.heading(uu)])

    def polyline(self, spacing_m: float = 2e-3, min_points: int = 2000) -> np.ndarray:
        """Dense samples of the curve (evenly in u), end points exact."""
        n = int(max(min_points, math.ceil(self.u_end / spacing_m) + 1))
        return self(np.linspace(0.0, self.u_end, n))

    @property
    def kappa_max(self) -> float:
        """max |kappa| over the table (1/m)."""
        return float(np.max(np.abs(self._kappa)))

    @property
    def dkappa_max(self) -> float:
        """max |d kappa / ds| over the table (1/m^2)."""
        return float(np.max(np.abs(self._dkappa)))

    @property
    def d2kappa_max(self) -> float:
        """max |d^2 kappa / ds^2| over the table (1/m^3)."""
        return float(np.max(np.abs(self._d2kappa)))

    def wheel_speed_factor_max(self, wheel_base_m: float) -> float:
        """max over the curve of 1 + D |kappa| / 2 (wheel rim speed per unit body speed)."""
        return 1.0 + 0.5 * wheel_base_m * self.kappa_max


class SplineCurve(Curve):
    """A curve given by a :class:`scipy.interpolate.BSpline` with 2-D coefficients."""

    def __init__(self, spline: BSpline, table_spacing: float = 1e-3):
        self.spline = spline
        t = spline.t
        self._lo, self._hi = float(t[spline.k]), float(t[-spline.k - 1])
        self._start = np.asarray(spline(self._lo), dtype=float)
        self._end = np.asarray(spline(self._hi), dtype=float)
        self._derivs = {k: spline.derivative(k) for k in range(1, min(3, spline.k) + 1)}
        super().__init__(self._hi - self._lo, table_spacing)

    def _eval(self, u: np.ndarray, order: int) -> np.ndarray:
        x = np.clip(u, 0.0, self.u_end) + self._lo
        if order == 0:
            out = self.spline(x)
            out[u <= 0.0] = self._start
            out[u >= self.u_end] = self._end
            return out
        if order in self._derivs:
            return self._derivs[order](x)
        return np.zeros((len(u), 2))


# ----------------------------------------------------------------------------- smoothing


@dataclass(frozen=True)
class SmoothedPath:
    """Result of :func:`smooth_path`.

    ``curve``: the C4 curve the robot is timed along (parameter ``u`` = arc length of
    the planned polyline). ``certificate``: :func:`certify` of its dense polyline
    (``polyline``) against the scenario with start and goal set to the path's ends (so
    a sub-path can be certified too). ``max_deviation_m``: upper bound of the distance
    between planned and smoothed path (pointwise at equal parameter).
    ``smoothing_m``: Gaussian sigma along arc length actually used; ``offset_m``:
    largest outward offset applied to the planned points near an obstacle.
    """

    curve: Curve
    polyline: np.ndarray
    certificate: Certificate | None
    max_deviation_m: float
    smoothing_m: float
    offset_m: float
    planned_length_m: float
    max_kink_rad: float
    iterations: int
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def valid(self) -> bool:
        return self.certificate is None or self.certificate.valid

    @property
    def length_m(self) -> float:
        return self.curve.length_m


#: decay length of the outward push, in units of the offset (see smooth_path)
_PUSH_DECAY = 8.0


def _odd_extend_smooth(data: np.ndarray, sigma_n: float) -> np.ndarray:
    """Gaussian smoothing along the first axis, ends kept exactly by point reflection."""
    n = len(data)
    pad = int(min(n - 1, math.ceil(5.0 * sigma_n) + 1))
    if pad < 1 or sigma_n <= 0:
        return data.copy()
    left = 2.0 * data[0] - data[1:pad + 1][::-1]
    right = 2.0 * data[-1] - data[-pad - 1:-1][::-1]
    ext = np.concatenate([left, data, right])
    sm = gaussian_filter1d(ext, sigma_n, axis=0, mode="nearest", truncate=5.0)[pad:pad + n]
    sm[0], sm[-1] = data[0], data[-1]
    return sm


def _turning_angles(p: np.ndarray) -> np.ndarray:
    d = np.diff(p, axis=0)
    a = np.arctan2(d[:, 1], d[:, 0])
    return np.abs((np.diff(a) + np.pi) % (2 * np.pi) - np.pi)


#: The smoothing sigma is at most the path length over this.
_SIGMA_PER_LENGTH = 20.0

#: The outward push of an obstacle is neglected beyond this many decay lengths (e^-40).
_PUSH_CUTOFF = 40.0


class _NearPairs:
    """Point-obstacle pairs within reach, found with a KD-tree: O(pairs) memory, not O(N K)."""

    def __init__(self, points: np.ndarray, centers: np.ndarray, radii: np.ndarray):
        from scipy.spatial import cKDTree

        self.points, self.centers, self.radii = points, centers, radii
        self.tree = cKDTree(points)

    def pairs(self, obstacles: np.ndarray, reach: np.ndarray):
        """(point index, obstacle index, gap, unit direction obstacle -> point) of the pairs
        whose gap (distance - inflated radius) is at most ``reach`` (m)."""
        lists = self.tree.query_ball_point(self.centers[obstacles], self.radii[obstacles] + reach,
                                           return_sorted=False)
        cnt = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
        ob = np.repeat(obstacles, cnt)
        pt = np.fromiter((i for x in lists for i in x), dtype=np.int64, count=int(cnt.sum()))
        dv = self.points[pt] - self.centers[ob]
        dist = np.hypot(dv[:, 0], dv[:, 1])
        return pt, ob, dist - self.radii[ob], dv / np.where(dist > 0, dist, 1.0)[:, None]

    def push(self, offsets: np.ndarray) -> np.ndarray:
        """(N, 2) sum of the smooth outward pushes ``m exp(-g / (8 m))`` (``m - g`` inside)."""
        idx = np.flatnonzero(offsets > 0)
        pt, ob, g, unit = self.pairs(idx, _PUSH_DECAY * _PUSH_CUTOFF * offsets[idx])
        m = offsets[ob]
        lam = _PUSH_DECAY * np.maximum(m, 1e-12)
        # m exp(-g / (c m)) keeps the pushed gap g + push >= m everywhere (c > 1) without
        # the kink of max(0, m - g)
        push = np.where(g >= 0, m * np.exp(-np.maximum(g, 0.0) / lam), m - g)
        n = len(self.points)
        return np.column_stack([np.bincount(pt, push * unit[:, 0], minlength=n),
                                np.bincount(pt, push * unit[:, 1], minlength=n)])

    def deficit(self, need: np.ndarray, target: float, cap: np.ndarray) -> np.ndarray:
        """Per obstacle, the largest ``min(need, cap) - gap`` over the points (-inf where
        none is short); ``cap`` (K,) is the clearance each obstacle can be asked for."""
        k = len(self.centers)
        pt, ob, g, _ = self.pairs(np.arange(k), np.full(k, target + 1e-9))
        out = np.full(k, -np.inf)
        np.maximum.at(out, ob, np.minimum(need[pt], cap[ob]) - g)
        return out


def _pinch_caps(centers: np.ndarray, radii: np.ndarray, target: float) -> np.ndarray:
    """Per obstacle, the clearance the smoothed curve can be asked to keep from it: the
    target, or a third of the gap to a neighbouring disc when that is narrower (a path
    threading a gap cannot keep the target from both sides; asking it makes the pushes
    of the two discs fight and the smoothing fail). Overlapping discs do not pinch."""
    from scipy.spatial import cKDTree

    cap = np.full(len(centers), float(target))
    if len(centers) < 2 or target <= 0:
        return cap
    reach = radii + float(radii.max()) + 3.0 * target
    for k, near in enumerate(cKDTree(centers).query_ball_point(centers, reach)):
        near = np.asarray([j for j in near if j != k], dtype=int)
        if len(near):
            gap = np.hypot(*(centers[near] - centers[k]).T) - radii[near] - radii[k]
            gap = gap[gap > 0]
            if len(gap):
                cap[k] = min(cap[k], float(gap.min()) / 3.0)
    return cap


class _NearPolygons:
    """Point-polygon pairs (exact nearest boundary points, :func:`toolkit.polygons.boundary_directions`):
    the polygon counterpart of :class:`_NearPairs`, gaps measured from the inflated polygons."""

    def __init__(self, points: np.ndarray, polygons, clearance_m: float, outside_known: bool = False):
        self.points, self.polygons, self.clearance_m = points, polygons, float(clearance_m)
        self.outside_known = outside_known  # points of the certified planned path
        self._cached = (-1.0, None)  # (reach, pairs) of the fixed points, reused by push

    def pairs(self, reach: float):
        """(point index, polygon index, gap, unit outward direction) of the pairs whose gap
        (signed distance - clearance) is at most ``reach`` (m)."""
        from .polygons import boundary_directions

        pt, ob, signed, unit = boundary_directions(self.points, self.polygons, self.clearance_m + reach,
                                                   outside_known=self.outside_known)
        return pt, ob, signed - self.clearance_m, unit

    def push(self, offsets: np.ndarray) -> np.ndarray:
        """(N, 2) sum of the pushes ``m exp(-g / (8 m))`` away from the nearest edge or vertex."""
        n = len(self.points)
        if not np.any(offsets > 0):
            return np.zeros((n, 2))
        reach = _PUSH_DECAY * _PUSH_CUTOFF * float(offsets.max())
        if self._cached[0] < reach:  # the offsets grow over the iterations: measure ahead
            self._cached = (2.0 * reach, self.pairs(2.0 * reach))
        pt, ob, g, unit = self._cached[1]
        m = offsets[ob]
        keep = (m > 0) & (g <= _PUSH_DECAY * _PUSH_CUTOFF * m)
        pt, ob, g, unit, m = pt[keep], ob[keep], g[keep], unit[keep], m[keep]
        lam = _PUSH_DECAY * np.maximum(m, 1e-12)
        push = np.where(g >= 0, m * np.exp(-np.maximum(g, 0.0) / lam), m - g)
        return np.column_stack([np.bincount(pt, push * unit[:, 0], minlength=n),
                                np.bincount(pt, push * unit[:, 1], minlength=n)])

    def deficit(self, need: np.ndarray, target: float, cap: np.ndarray) -> np.ndarray:
        """Per polygon, the largest ``min(need, cap) - gap`` over the points (-inf where none is short)."""
        pt, ob, g, _ = self.pairs(target + 1e-9)
        out = np.full(self.polygons.n_owners, -np.inf)
        np.maximum.at(out, ob, np.minimum(need[pt], cap[ob]) - g)
        return out


def _polygon_pinch_caps(polygons, clearance_m: float, centers: np.ndarray, radii: np.ndarray,
                        target: float) -> tuple[np.ndarray, np.ndarray]:
    """(circle caps, polygon caps): :func:`_pinch_caps` across polygons and circles.

    A gap narrower than ``3 target`` between two inflated polygons, or an inflated polygon
    and an inflated disc, caps the clearance asked near both at a third of it. Gaps inside
    one polygon (or one map component) are not pinches here. Returns the caps of the
    circles (K_c,) from polygons alone and of the polygons (K_p,).
    """
    from .polygons import owner_gaps, point_signed_distance

    cap_p = np.full(polygons.n_owners, float(target))
    cap_c = np.full(len(centers), float(target))
    if target <= 0:
        return cap_c, cap_p
    gap = owner_gaps(polygons, 2.0 * clearance_m + 3.0 * target) - 2.0 * clearance_m
    cap_p = np.where((gap > 0) & np.isfinite(gap), np.minimum(cap_p, gap / 3.0), cap_p)
    if len(centers):
        reach = float(radii.max()) + clearance_m + 3.0 * target
        cgap = point_signed_distance(centers, polygons, cap_m=reach) - radii[:, None] - clearance_m
        pinch = np.where((cgap > 0) & np.isfinite(cgap), cgap / 3.0, np.inf)
        cap_c = np.minimum(cap_c, pinch.min(axis=1))
        cap_p = np.minimum(cap_p, pinch.min(axis=0))
    return cap_c, cap_p


def _push_polygons(scenario: Scenario):
    """The polygons the smoothing pushes away from: the user's, then the map's obstacle cells
    merged into components (:attr:`toolkit.maps.OccupancyGrid.polygons`), one offset each."""
    from .polygons import PolygonSet

    grid = scenario.occupancy_grid
    polys = tuple(scenario.polygons) + (tuple(grid.polygons) if grid is not None else ())
    return PolygonSet.from_polygons(polys) if polys else None


def smooth_path(path_m, scenario: Scenario | None = None, *, smoothing_m: float = 0.05,
                clearance_target_m: float = 2e-3, min_smoothing_m: float = 2e-3,
                max_offset_iter: int = 12, require_valid: bool = True) -> SmoothedPath:
    """Smooth a planned polyline into a certified C4 curve (see the module docstring).

    Parameters
    ----------
    path_m : (N, 2) planned dense polyline (m).
    scenario : obstacles and bounds to certify against (None: no certification).
    smoothing_m : Gaussian sigma along arc length (m), about the radius kinks get.
    clearance_target_m : clearance the smoothed curve is pushed to keep where the planned
        path is closer to an obstacle than that (m), ramped to 0 over ``max(3 sigma, 1 cm)``
        at the two ends. The default 2 mm covers the drift (about 1 mm) of the exported
        arc commands from the curve (see :func:`toolkit.profile.sample_time_law`).
    min_smoothing_m : smallest sigma tried before giving up. Both sigmas are capped in
        proportion to the path length (``L / 20`` and ``L / 80``): a 1 cm path is smoothed
        over 0.5 mm, not 5 cm (which would shrink it toward its middle).
    require_valid : raise :class:`TimingError` if no certified curve is found, and
        ValueError if the planned path itself is not valid.
    """
    p = as_path(path_m)
    sigma = _finite_nonneg(smoothing_m, "smoothing_m")
    target = _finite_nonneg(clearance_target_m, "clearance_target_m")
    planned_len = float(path_length(p))
    seg = np.hypot(*np.diff(p, axis=0).T)
    s_p = np.concatenate([[0.0], np.cumsum(seg)])
    L = float(s_p[-1])
    # a sigma comparable to the path would shrink it toward its middle (a tiny scene):
    # at most L / 20, and the halving may go below min_smoothing_m in proportion
    sigma = min(sigma, L / _SIGMA_PER_LENGTH)
    min_smoothing_m = min(float(min_smoothing_m), L / (4.0 * _SIGMA_PER_LENGTH))
    kinks = _turning_angles(p)
    max_kink = float(kinks.max()) if len(kinks) else 0.0

    local, polys = None, None
    if scenario is not None:
        local = scenario.with_changes(start_m=(float(p[0, 0]), float(p[0, 1])),
                                      goal_m=(float(p[-1, 0]), float(p[-1, 1])))
        planned_cert = certify(p, local)
        if not planned_cert.valid and require_valid:
            raise ValueError(f"the planned path is not valid: {planned_cert.reason}")
        centers = local.centers_m
        radii = local.inflated_radii_m
        polys = _push_polygons(local)
        if not planned_cert.valid:  # do not "repair" an invalid path by pushing it around
            centers, radii, polys = centers[:0], radii[:0], None
            notes_invalid = f"planned path not valid ({planned_cert.reason}): smoothed without offsets"
        else:
            notes_invalid = ""
        lo, hi = local.lower_m, local.upper_m
    notes = [notes_invalid] if local is not None and notes_invalid else []

    while True:
        delta = min(0.005, max(sigma / 5.0, 5e-4), L / 200.0)
        n = int(max(len(p), min(100_000, math.ceil(L / delta) + 1)))
        u = np.linspace(0.0, L, n)
        data = np.column_stack([np.interp(u, s_p, p[:, 0]), np.interp(u, s_p, p[:, 1])])
        sigma_n = sigma / (u[1] - u[0])
        offsets = np.zeros(len(centers)) if local is not None and len(centers) else np.zeros(0)
        poly_offsets = np.zeros(polys.n_owners) if local is not None and polys is not None else np.zeros(0)
        inset = 0.0
        iterations = 0
        if local is not None and len(centers):
            near_data = _NearPairs(data, centers, radii)
            caps = _pinch_caps(centers, radii, target)
        if poly_offsets.size:
            near_poly = _NearPolygons(data, polys, local.clearance_m, outside_known=True)
            caps_from_polys, poly_caps = _polygon_pinch_caps(polys, local.clearance_m, centers, radii, target)
            if len(centers):
                caps = np.minimum(caps, caps_from_polys)
        if (local is not None and len(centers)) or poly_offsets.size:
            # clearance asked of the smoothed curve: the target, ramped down to 0 at the two
            # ends (an end may itself touch an inflated obstacle)
            ramp = max(3.0 * sigma, 0.01)
            need = target * np.clip(np.minimum(u, L - u) / ramp, 0.0, 1.0)
        for iterations in range(1, max_offset_iter + 1):
            target_pts = data
            if offsets.size and np.any(offsets > 0):
                target_pts = data + near_data.push(offsets)
            if poly_offsets.size and np.any(poly_offsets > 0):
                target_pts = target_pts + near_poly.push(poly_offsets)
            if inset > 0:
                target_pts = np.clip(target_pts, lo + inset, hi - inset)
            if target_pts is not data:
                target_pts[0], target_pts[-1] = p[0], p[-1]
            sm = _odd_extend_smooth(target_pts, sigma_n)
            if local is None:
                break
            changed = False
            if offsets.size:
                deficit = _NearPairs(sm, centers, radii).deficit(need, target, caps)
                short = deficit > 0
                if np.any(short):
                    offsets = np.where(short, offsets + 1.2 * deficit, offsets)
                    changed = True
            if poly_offsets.size:
                deficit = _NearPolygons(sm, polys, local.clearance_m).deficit(need, target, poly_caps)
                short = deficit > 0
                if np.any(short):
                    poly_offsets = np.where(short, poly_offsets + 1.2 * deficit, poly_offsets)
                    changed = True
            out = max(float(np.max(lo - sm)), float(np.max(sm - hi)))
            if out > 0:  # left the bounds: move the points near them inward
                inset = inset + out + 1e-6
                changed = True
            if not changed:
                break
        spline = make_interp_spline(u, sm, k=5)
        curve = SplineCurve(spline)
        dense = curve.polyline()
        dense[0], dense[-1] = p[0], p[-1]
        cert = certify(dense, local) if local is not None else None
        if cert is None or cert.valid:
            break
        if sigma / 2.0 < min_smoothing_m:
            if require_valid:
                raise TimingError(f"no certified smoothing of the path found (last sigma {sigma:.3g} m: "
                                  f"{cert.reason})")
            notes.append(f"smoothed path not certified: {cert.reason}")
            break
        notes.append(f"sigma {sigma:.3g} m gave an invalid curve ({cert.reason}); halved")
        sigma /= 2.0
    dev = float(np.max(np.hypot(*(sm - data).T)))
    return SmoothedPath(curve=curve, polyline=dense, certificate=cert, max_deviation_m=dev,
                        smoothing_m=sigma, offset_m=float(np.max(np.r_[0.0, offsets, poly_offsets])),
                        planned_length_m=planned_len, max_kink_rad=max_kink, iterations=iterations,
                        notes=tuple(notes))


# ----------------------------------------------------------------------------- toppra


def _toppra():
    import toppra  # noqa: F401  (imported lazily: it is slow to import)
    import toppra.algorithm
    import toppra.constraint

    return toppra


def _make_wheel_space_path_class():
    toppra = _toppra()

    class _WSP(toppra.interpolator.AbstractGeometricPath):
        def __init__(self, curve: Curve, wheel_base_m: float):
            self.curve = curve
            self.half_base = 0.5 * float(wheel_base_m)

        @property
        def dof(self) -> int:
            return 2

        @property
        def path_interval(self):
            return np.array([0.0, self.curve.u_end])

        @property
        def duration(self):
            return self.curve.u_end

        def __call__(self, path_positions, order=0):
            uu = np.asarray(path_positions, dtype=float)
            u = np.atleast_1d(uu)
            c = self.curve
            d = self.half_base
            if order == 0:
                s = c.s_of_u(u)
                th = c.heading(u)
                out = np.column_stack([s + d * th, s - d * th])
            else:
                d1 = c._eval(u, 1)
                d2 = c._eval(u, 2)
                sp2 = d1[:, 0] ** 2 + d1[:, 1] ** 2
                sp = np.sqrt(sp2)
                cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
                if order == 1:
                    thd = cross / sp2
                    out = np.column_stack([sp + d * thd, sp - d * thd])
                elif order == 2:
                    d3 = c._eval(u, 3)
                    dot = d1[:, 0] * d2[:, 0] + d1[:, 1] * d2[:, 1]
                    spd = dot / sp
                    thdd = (d1[:, 0] * d3[:, 1] - d1[:, 1] * d3[:, 0]) / sp2 - 2.0 * cross * dot / sp2**2
                    out = np.column_stack([spd + d * thdd, spd - d * thdd])
                else:
                    raise ValueError(f"order {order} not supported")
            return out[0] if uu.ndim == 0 else out

    return _WSP


_WSP_CLASS = None


def WheelSpacePath(curve: Curve, wheel_base_m: float):
    """The curve mapped to wheel space for toppra: ``q(u) = (s + D theta/2, s - D theta/2)``.

    A :class:`toppra.interpolator.AbstractGeometricPath` with 2 dof; derivatives are
    analytic (``q' = |c'| +- D theta'/2``, ``q'' = (c'.c'')/|c'| +- D theta''/2``), so the
    joint limits of toppra are the wheel rim speed and acceleration limits.
    """
    global _WSP_CLASS
    if _WSP_CLASS is None:
        _WSP_CLASS = _make_wheel_space_path_class()
    return _WSP_CLASS(curve, wheel_base_m)


class ConstAccelLaw:
    """Path parameter ``u(t)`` with constant ``u''`` between gridpoints (toppra's
    ``ParametrizeConstAccel``), evaluated vectorised.

    ``__call__(t) -> u``; :meth:`state` gives ``(u, u', u'')``. Beyond the duration the
    law continues at the final path speed (zero for a stop).
    """

    def __init__(self, gridpoints: np.ndarray, sd: np.ndarray):
        g = np.asarray(gridpoints, dtype=float)
        v = np.maximum(np.asarray(sd, dtype=float), 0.0)
        dg = np.diff(g)
        vs = v[:-1] + v[1:]
        if np.any(vs <= 0):
            raise TimingError("toppra returned a zero path speed over a whole grid interval")
        self.gridpoints, self.sd = g, v
        self.dt = 2.0 * dg / vs
        self.ts = np.concatenate([[0.0], np.cumsum(self.dt)])
        self.acc = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * dg)

    @property
    def duration(self) -> float:
        return float(self.ts[-1])

    def state(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        T = self.duration
        tc = np.clip(t, 0.0, T)
        i = np.clip(np.searchsorted(self.ts, tc, side="right") - 1, 0, len(self.dt) - 1)
        tau = tc - self.ts[i]
        u = self.gridpoints[i] + self.sd[i] * tau + 0.5 * self.acc[i] * tau**2
        ud = self.sd[i] + self.acc[i] * tau
        udd = self.acc[i].copy()
        after = t > T
        u = np.where(after, self.gridpoints[-1] + self.sd[-1] * (t - T), np.minimum(u, self.gridpoints[-1]))
        ud = np.where(after, self.sd[-1], ud)
        udd = np.where(after, 0.0, udd)
        return u, ud, udd

    def __call__(self, t):
        return self.state(t)[0]


def default_gridpoints(u_end: float) -> int:
    """One toppra gridpoint per 7 mm of path (about 1000 on a 7 m path), 200..5000."""
    return int(min(5000, max(200, math.ceil(u_end / 0.007) + 1)))


def toppra_time_law(curve: Curve, robot: Robot, *, v_start: float = 0.0, v_end: float = 0.0,
                    accel: bool = True, gridpoints: int | None = None, margin: float = 1e-3,
                    speed_scale: float = 1.0, accel_scale: float = 1.0):
    """Time-optimal ``u(t)`` along ``curve`` under wheel speed (and acceleration) limits.

    Parameters
    ----------
    curve : C2 curve (e.g. :attr:`SmoothedPath.curve`).
    robot : wheel base and wheel limits.
    v_start, v_end : body speed (m/s) along the path at start and end (>= 0).
    accel : include the wheel acceleration constraint (False: speed limits only).
    gridpoints : number of toppra gridpoints (default :func:`default_gridpoints`).
    margin : the limits given to toppra are ``(1 - margin)`` times the robot's.
    speed_scale, accel_scale : further factors on the limits (used by re-runs that
        tighten by a measured overshoot).

    Returns
    -------
    (law, info): ``law`` a :class:`ConstAccelLaw` for ``u(t)``; ``info`` a dict with
    ``duration_s``, ``gridpoints``, ``toppra_duration_s`` (from toppra's own
    ``ParametrizeConstAccel``), ``solve_time_s``, the limits used, and the largest wheel
    speed and acceleration of the continuous law sampled 8 times per grid interval
    (``continuous_max_wheel_*``: how far it overshoots between gridpoints).
    """
    import time

    validate_robot(robot)
    v0 = _finite_nonneg(v_start, "v_start")
    v1 = _finite_nonneg(v_end, "v_end")
    m = _finite_nonneg(margin, "margin")
    if m >= 0.5:
        raise ValueError(f"margin must be < 0.5, got {margin}")
    toppra = _toppra()
    n = default_gridpoints(curve.u_end) if gridpoints is None else int(gridpoints)
    if n < 10:
        raise ValueError(f"gridpoints must be >= 10, got {gridpoints}")
    D = robot.wheel_base_m
    vlim = robot.max_wheel_speed_mps * (1.0 - m) * _finite_positive(speed_scale, "speed_scale")
    alim = robot.max_wheel_accel_mps2 * (1.0 - m) * _finite_positive(accel_scale, "accel_scale")

    # the requested boundary speeds must respect the wheel speed limit there; the limits
    # given to toppra are slightly tighter, so a speed at the limit is clipped to them
    used = []
    for label, v, u_b in (("v_start", v0, 0.0), ("v_end", v1, curve.u_end)):
        factor = 1.0 + 0.5 * D * abs(float(curve.curvature(u_b)))
        vmax_here = robot.max_wheel_speed_mps / factor
        if v > vmax_here * (1 + 1e-9):
            raise ValueError(f"{label} = {v:.4g} m/s exceeds the wheel-speed-limited path speed "
                             f"{vmax_here:.4g} m/s at that end of the path")
        used.append(min(v, vlim / factor))

    t0 = time.perf_counter()
    path = WheelSpacePath(curve, D)
    constraints = [toppra.constraint.JointVelocityConstraint(np.array([[-vlim, vlim], [-vlim, vlim]]))]
    if accel:
        constraints.append(toppra.constraint.JointAccelerationConstraint(
            np.array([[-alim, alim], [-alim, alim]]),
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation))
    grid = np.linspace(0.0, curve.u_end, n)
    instance = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    sp0 = float(np.hypot(*curve(0.0, 1)))
    sp1 = float(np.hypot(*curve(curve.u_end, 1)))
    sd0 = used[0] / sp0
    sd1 = used[1] / sp1
    traj = instance.compute_trajectory(sd0, sd1)
    solve = time.perf_counter() - t0
    if traj is None:
        code = instance.problem_data.return_code
        raise TimingError(f"toppra found no parameterisation ({code}); with v_start={v0:.3g} m/s, "
                          f"v_end={v1:.3g} m/s the boundary speeds may be unreachable under the "
                          "acceleration limit")
    data = instance.problem_data
    law = ConstAccelLaw(data.gridpoints, data.sd_vec)
    # the continuous law between gridpoints (toppra enforces the limits at gridpoints only)
    tt = np.linspace(0.0, law.duration, 8 * n + 1)
    uu, ud, udd = law.state(tt)
    q1 = path(uu, 1)
    q2 = path(uu, 2)
    wheel_v = np.abs(q1 * ud[:, None])
    wheel_a = np.abs(q1 * udd[:, None] + q2 * (ud**2)[:, None])
    info = {
        "duration_s": law.duration,
        "toppra_duration_s": float(traj.duration),
        "gridpoints": n,
        "solve_time_s": solve,
        "wheel_speed_limit_used_mps": vlim,
        "wheel_accel_limit_used_mps2": alim if accel else None,
        "v_start_used_mps": used[0],
        "v_end_used_mps": used[1],
        "continuous_max_wheel_speed_mps": float(wheel_v.max()),
        "continuous_max_wheel_accel_mps2": float(wheel_a.max()),
    }
    return law, info


def speed_lower_bound(curve: Curve, wheel_base_m: float, max_wheel_speed_mps: float, n: int = 20001) -> float:
    """``integral ds / v_max(s)`` with ``v_max(s) = v_wheel / (1 + D |kappa(s)| / 2)`` (s).

    The duration of any motion along the curve under the wheel speed limit alone is at
    least this (equality needs infinite acceleration).
    """
    u = np.linspace(0.0, curve.u_end, n)
    s = curve.s_of_u(u)
    k = np.abs(curve.curvature(u))
    f = (1.0 + 0.5 * wheel_base_m * k) / max_wheel_speed_mps
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(s)))


# ----------------------------------------------------------------------------- path limits


@dataclass(frozen=True)
class PathLimits:
    """Limits on the path progress s(t): speed (m/s), acceleration (m/s^2), jerk (m/s^3)."""

    v_max: float
    a_max: float
    j_max: float = math.inf

    def __post_init__(self):
        _finite_positive(self.v_max, "v_max")
        _finite_positive(self.a_max, "a_max")
        j = float(self.j_max)
        if math.isnan(j) or j <= 0:
            raise ValueError(f"j_max must be > 0 (or inf), got {self.j_max!r}")


def path_limits_from_wheels(robot: Robot, kappa_max: float, dkappa_max: float = 0.0,
                            d2kappa_max: float = 0.0, share: float = 0.5,
                            safety: float = 1e-4) -> PathLimits:
    """Conservative path-progress limits that keep both wheels within the robot's limits.

    With ``d = D/2``, ``F = 1 + d kappa_max`` and the wheel progress ``q = s +- d theta``:

    * wheel speed ``v (1 +- d kappa)`` <= ``v F``                  -> ``v_max = v_wheel / F``
    * wheel accel ``a (1 +- d kappa) +- d kappa' v^2``            -> ``a F + d |kappa'| v^2 <= a_wheel``
    * wheel jerk  ``j (1 +- d kappa) +- 3 d kappa' v a +- d kappa'' v^3``
      -> ``j F + 3 d |kappa'| v a + d |kappa''| v^3 <= j_wheel``

    The curvature-derivative terms may use at most ``share`` of the wheel acceleration and
    jerk budgets; ``v_max`` is lowered (bisection) until they do. The limits hold
    everywhere on the path (a global bound: on straight parts the robot could go
    faster). ``safety`` shrinks all three limits slightly to absorb rounding.
    """
    validate_robot(robot)
    k0 = _finite_nonneg(kappa_max, "kappa_max")
    k1 = _finite_nonneg(dkappa_max, "dkappa_max")
    k2 = _finite_nonneg(d2kappa_max, "d2kappa_max")
    if not 0 < share < 1:
        raise ValueError(f"share must be in (0, 1), got {share}")
    d = 0.5 * robot.wheel_base_m
    F = 1.0 + d * k0
    vw, aw, jw = robot.max_wheel_speed_mps, robot.max_wheel_accel_mps2, robot.max_wheel_jerk_mps3

    def limits(v):
        a = (aw - d * k1 * v * v) / F
        j = (jw - 3.0 * d * k1 * v * a - d * k2 * v**3) / F
        return a, j

    def ok(v):
        a, _ = limits(v)
        return d * k1 * v * v <= share * aw and 3.0 * d * k1 * v * a + d * k2 * v**3 <= share * jw

    v = vw / F
    if not ok(v):
        lo, hi = 0.0, v
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        v = lo
    a, j = limits(v)
    f = 1.0 - safety
    return PathLimits(v * f, a * f, j * f)


def path_limits_for_curve(curve: Curve, robot: Robot, share: float = 0.5) -> PathLimits:
    """:func:`path_limits_from_wheels` with the curvature bounds of ``curve``."""
    return path_limits_from_wheels(robot, curve.kappa_max, curve.dkappa_max, curve.d2kappa_max, share)


__all__.append("path_limits_for_curve")


# ----------------------------------------------------------------------------- ruckig


class PathMotion:
    """A 1-DOF motion ``s(t)`` computed by ruckig (or a trapezoid law).

    ``state(t) -> (s, v, a)`` (arrays); ``__call__(t) -> s``. For ``t`` beyond
    ``duration_s`` the motion continues at the final speed (``s`` grows linearly; a stop
    stays put). ``s0``, ``v0``, ``a0``: the initial state; ``s_end``, ``v_end``: the final.
    """

    def __init__(self, trajectory, s0: float, v0: float, a0: float, limits: PathLimits,
                 calc_time_s: float = 0.0):
        self.trajectory = trajectory
        self.duration_s = float(trajectory.duration)
        self.s0, self.v0, self.a0 = float(s0), float(v0), float(a0)
        self.limits = limits
        self.calc_time_s = calc_time_s
        p, v, _ = trajectory.at_time(self.duration_s)
        self.s_end, self.v_end = float(p[0]), float(v[0])

    def state(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = np.empty_like(t)
        v = np.empty_like(t)
        a = np.empty_like(t)
        T = self.duration_s
        for i, ti in enumerate(t):
            if ti >= T:
                s[i], v[i], a[i] = self.s_end + self.v_end * (ti - T), self.v_end, 0.0
            else:
                pi, vi, ai = self.trajectory.at_time(max(ti, 0.0))
                s[i], v[i], a[i] = pi[0], vi[0], ai[0]
        return s, v, a

    def __call__(self, t):
        return self.state(t)[0]

    def sample(self, dt: float):
        """``(t, s, v, a)`` at ``0, dt, 2 dt, ...`` up to and including the end."""
        dt = _finite_positive(dt, "dt")
        n = int(math.ceil(self.duration_s / dt - 1e-9))
        t = np.arange(n + 1) * dt
        return (t, *self.state(t))


def _ruckig_input(s0, v0, a0, limits: PathLimits):
    from ruckig import InputParameter

    inp = InputParameter(1)
    inp.current_position = [float(s0)]
    inp.current_velocity = [float(v0)]
    inp.current_acceleration = [float(a0)]
    inp.max_velocity = [limits.v_max]
    inp.max_acceleration = [limits.a_max]
    inp.max_jerk = [limits.j_max if math.isfinite(limits.j_max) else 1e9 * limits.a_max]
    return inp


def _ruckig_calc(inp, dt: float | None = None):
    import time

    from ruckig import DurationDiscretization, Result, Ruckig, Trajectory

    n = inp.degrees_of_freedom
    otg = Ruckig(n, dt) if dt else Ruckig(n)
    if dt:
        inp.duration_discretization = DurationDiscretization.Discrete
    traj = Trajectory(n)
    t0 = time.perf_counter()
    try:
        res = otg.calculate(inp, traj)
    except Exception as exc:  # ruckig raises RuckigError on invalid input
        raise TimingError(f"ruckig failed: {exc}") from None
    calc = time.perf_counter() - t0
    if res not in (Result.Working, Result.Finished):
        raise TimingError(f"ruckig failed: {res}")
    return traj, calc


def _check_state(v0, a0, limits: PathLimits):
    v0 = _finite_nonneg(v0, "v0")
    a0 = float(a0)
    if not math.isfinite(a0):
        raise ValueError(f"a0 must be finite, got {a0!r}")
    if not isinstance(limits, PathLimits):
        raise ValueError(f"limits must be a PathLimits, got {type(limits).__name__}")
    return v0, a0


def speed_change_distance(v0: float, a0: float, v_target: float, limits: PathLimits) -> float:
    """Distance (m) the jerk-limited, time-optimal change from ``(v0, a0)`` to speed
    ``v_target`` (with zero final acceleration) covers: the braking distance for
    ``v_target = 0``."""
    v0, a0 = _check_state(v0, a0, limits)
    vt = _finite_nonneg(v_target, "v_target")
    from ruckig import ControlInterface

    inp = _ruckig_input(0.0, v0, a0, limits)
    inp.control_interface = ControlInterface.Velocity
    inp.target_velocity = [vt]
    inp.target_acceleration = [0.0]
    traj, _ = _ruckig_calc(inp)
    return float(traj.at_time(traj.duration)[0][0])


def ruckig_speed_change(s0: float, v0: float, a0: float, v_target: float, limits: PathLimits,
                        dt: float | None = None) -> PathMotion:
    """Jerk-limited time-optimal change of the path speed from ``(v0, a0)`` to ``v_target``.

    The moving-obstacle avoidance uses this to speed up or slow down smoothly along the
    path. Returns a :class:`PathMotion` (``state(t)``; after its duration it continues at
    ``v_target``). ``dt``: make the duration a multiple of ``dt`` (ruckig's discrete
    duration). Speeds are forward (>= 0); ``v_target`` above ``limits.v_max`` is an error.
    """
    v0, a0 = _check_state(v0, a0, limits)
    vt = _finite_nonneg(v_target, "v_target")
    if vt > limits.v_max * (1 + 1e-12):
        raise ValueError(f"v_target {vt:.4g} m/s exceeds the path speed limit {limits.v_max:.4g} m/s")
    from ruckig import ControlInterface

    inp = _ruckig_input(s0, v0, a0, limits)
    inp.control_interface = ControlInterface.Velocity
    inp.target_velocity = [vt]
    inp.target_acceleration = [0.0]
    traj, calc = _ruckig_calc(inp, dt)
    return PathMotion(traj, s0, v0, a0, limits, calc)


def ruckig_move(s0: float, v0: float, a0: float, s_target: float, v_target: float, limits: PathLimits,
                dt: float | None = None, tol_m: float = 1e-6) -> PathMotion:
    """Jerk-limited time-optimal motion from ``(s0, v0, a0)`` to ``s_target`` with speed
    ``v_target`` (0: stop there) and zero acceleration.

    The open-source ruckig ignores position limits, so a target closer than the distance
    needed to reach ``v_target`` would be overshot and approached backwards: this is
    checked first (:func:`speed_change_distance`) and raised as
    :class:`BrakingDistanceError`; the result is also checked never to move backwards
    nor beyond ``s_target``.
    """
    v0, a0 = _check_state(v0, a0, limits)
    vt = _finite_nonneg(v_target, "v_target")
    s0 = float(s0)
    st = float(s_target)
    if not (math.isfinite(s0) and math.isfinite(st)):
        raise ValueError("s0 and s_target must be finite")
    if vt > limits.v_max * (1 + 1e-12):
        raise ValueError(f"v_target {vt:.4g} m/s exceeds the path speed limit {limits.v_max:.4g} m/s")
    avail = st - s0
    need = speed_change_distance(v0, a0, vt, limits)
    if avail < -tol_m or need > avail + tol_m:
        raise BrakingDistanceError(
            f"cannot reach speed {vt:.4g} m/s within {avail:.4g} m from speed {v0:.4g} m/s "
            f"(needs {need:.4g} m under the limits v<={limits.v_max:.3g}, a<={limits.a_max:.3g}, "
            f"j<={limits.j_max:.3g}): ruckig would overshoot and reverse")
    inp = _ruckig_input(s0, v0, a0, limits)
    inp.target_position = [st]
    inp.target_velocity = [vt]
    inp.target_acceleration = [0.0]
    traj, calc = _ruckig_calc(inp, dt)
    ext = traj.position_extrema[0]
    motion = PathMotion(traj, s0, v0, a0, limits, calc)
    if ext.max > st + tol_m or ext.min < s0 - tol_m:
        raise BrakingDistanceError(f"ruckig trajectory leaves [{s0:.4g}, {st:.4g}] m "
                                   f"(extrema {ext.min:.4g}, {ext.max:.4g}): overshoot")
    tt = np.linspace(0.0, motion.duration_s, 401)
    _, vv, _ = motion.state(tt)
    if vv.min() < -1e-9:
        raise BrakingDistanceError(f"ruckig trajectory reverses (speed {vv.min():.3g} m/s)")
    return motion


# ----------------------------------------------------------------------------- trapezoid


class TrapezoidLaw:
    """Trapezoidal (or triangular) speed law along arc length: accelerate at ``a`` from
    ``v0`` to the cruise speed, cruise, decelerate at ``a`` to ``v1`` at ``length``.
    ``a = inf`` gives a constant-speed law (instant start and stop). ``state(t) -> (s, v, a)``.
    """

    def __init__(self, length: float, v_cruise: float, a_max: float, v0: float = 0.0, v1: float = 0.0):
        L = _finite_positive(length, "length")
        vc = _finite_positive(v_cruise, "v_cruise")
        a = float(a_max)
        if math.isnan(a) or a <= 0:
            raise ValueError(f"a_max must be > 0 (or inf), got {a_max!r}")
        v0 = _finite_nonneg(v0, "v0")
        v1 = _finite_nonneg(v1, "v1")
        if math.isinf(a):
            v0 = v1 = vc
            d0 = d1 = 0.0
        else:
            d0 = (vc * vc - v0 * v0) / (2 * a)
            d1 = (vc * vc - v1 * v1) / (2 * a)
            if d0 + d1 > L:  # triangular: peak speed below cruise
                vp2 = (2 * a * L + v0 * v0 + v1 * v1) / 2
                if vp2 < max(v0, v1) ** 2:
                    raise ValueError("boundary speeds cannot be joined within the length at this acceleration")
                vc = math.sqrt(vp2)
                d0 = (vc * vc - v0 * v0) / (2 * a)
                d1 = L - d0
        if v0 > vc or v1 > vc:
            raise ValueError("boundary speeds exceed the cruise speed")
        self.length, self.v_cruise, self.a, self.v0, self.v1 = L, vc, a, v0, v1
        self.t0 = 0.0 if math.isinf(a) else (vc - v0) / a
        self.t2 = 0.0 if math.isinf(a) else (vc - v1) / a
        self.t1 = (L - d0 - d1) / vc
        self.d0 = d0
        self.duration_s = self.t0 + self.t1 + self.t2

    def state(self, t):
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration_s)
        a, vc, v0 = self.a, self.v_cruise, self.v0
        s = np.empty_like(t)
        v = np.empty_like(t)
        acc = np.zeros_like(t)
        m0 = t < self.t0
        m2 = t > self.t0 + self.t1
        m1 = ~m0 & ~m2
        if np.any(m0):
            s[m0] = v0 * t[m0] + 0.5 * a * t[m0] ** 2
            v[m0] = v0 + a * t[m0]
            acc[m0] = a
        s[m1] = self.d0 + vc * (t[m1] - self.t0)
        v[m1] = vc
        if np.any(m2):
            tau = t[m2] - self.t0 - self.t1
            s[m2] = self.d0 + vc * self.t1 + vc * tau - 0.5 * a * tau**2
            v[m2] = vc - a * tau
            acc[m2] = -a
        return np.minimum(s, self.length), v, acc

    def __call__(self, t):
        return self.state(t)[0]


def trapezoid_law(length: float, limits: PathLimits, v0: float = 0.0, v1: float = 0.0) -> TrapezoidLaw:
    """:class:`TrapezoidLaw` with the cruise speed and acceleration of ``limits``."""
    return TrapezoidLaw(length, limits.v_max, limits.a_max, v0, v1)


# ----------------------------------------------------------------------------- piecewise ruckig


def local_speed_caps(curve: Curve, robot: Robot, share: float = 0.4, safety: float = 1e-3):
    """Position-dependent path speed caps for the piecewise ruckig scheme.

    The path acceleration and jerk limits are global, ``a_p = (1 - share) a_wheel / F`` and
    ``j_p = (1 - share) j_wheel / F`` with ``F = 1 + D kappa_max / 2``; the speed cap at
    arc length ``s`` is the largest ``v`` with (``d = D/2``, local curvature values)

    * ``v (1 + d |kappa|) <= v_wheel``,
    * ``d |kappa'| v^2 <= share a_wheel``,
    * ``3 d |kappa'| v a_p + d |kappa''| v^3 <= share j_wheel``,

    so any motion with ``|a| <= a_p``, ``|j| <= j_p`` and ``v(t) <= cap(s(t))`` keeps both
    wheels within the speed, acceleration and jerk limits (see
    :func:`path_limits_from_wheels` for the wheel-space expressions).

    Returns ``(s, cap, limits)``: the curve's arc-length table, the caps (m/s) there, and
    :class:`PathLimits` ``(max cap, a_p, j_p)``.
    """
    validate_robot(robot)
    if not 0 < share < 1:
        raise ValueError(f"share must be in (0, 1), got {share}")
    d = 0.5 * robot.wheel_base_m
    vw, aw, jw = robot.max_wheel_speed_mps, robot.max_wheel_accel_mps2, robot.max_wheel_jerk_mps3
    F = 1.0 + d * curve.kappa_max
    a_p = (1.0 - share) * aw / F
    j_p = (1.0 - share) * jw / F
    k0 = np.abs(curve._kappa)
    k1 = np.abs(curve._dkappa)
    k2 = np.abs(curve._d2kappa)
    v1 = vw / (1.0 + d * k0)
    with np.errstate(divide="ignore"):
        v2 = np.where(k1 > 0, np.sqrt(share * aw / (d * np.maximum(k1, 1e-300))), np.inf)
    lo = np.zeros_like(v1)
    hi = v1.copy()
    for _ in range(50):  # the jerk condition is increasing in v: bisection
        mid = 0.5 * (lo + hi)
        good = 3.0 * d * k1 * mid * a_p + d * k2 * mid**3 <= share * jw
        lo = np.where(good, mid, lo)
        hi = np.where(good, hi, mid)
    cap = np.minimum(np.minimum(v1, v2), lo) * (1.0 - safety)
    f = 1.0 - safety
    return curve._s, cap, PathLimits(float(cap.max()), a_p * f, j_p * f)


def _zones(s: np.ndarray, cap: np.ndarray, step: float, min_len: float):
    """Step-function caps: ``cap`` quantised down to levels ``top (1 - step)^k``, runs merged
    (by the minimum) until every zone is at least ``min_len`` long. Returns (edges, levels)."""
    top = float(cap.max())
    k = np.ceil(np.log(np.maximum(cap, 1e-9) / top) / np.log(1.0 - step) - 1e-12)
    q = top * (1.0 - step) ** np.maximum(k, 0.0)
    q = np.minimum(q, cap)
    change = np.nonzero(np.diff(q) != 0)[0] + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(s) - 1]])
    edges = [float(s[i]) for i in starts] + [float(s[-1])]
    levels = [float(q[a:max(b, a + 1)].min()) for a, b in zip(starts, ends)]
    while len(levels) > 1:
        lens = np.diff(edges)
        i = int(np.argmin(lens))
        if lens[i] >= min_len:
            break
        if i == 0:
            j = 1
        elif i == len(levels) - 1:
            j = i - 1
        else:
            j = i - 1 if abs(levels[i - 1] - levels[i]) <= abs(levels[i + 1] - levels[i]) else i + 1
        a, b = min(i, j), max(i, j)
        levels[a:b + 1] = [min(levels[a], levels[b])]
        del edges[b]
    return np.array(edges), np.array(levels)


class PiecewiseMotion:
    """Path progress ``s(t)`` made of ruckig speed changes and cruises (zero acceleration at
    every junction, so s, v, a are continuous). ``state(t) -> (s, v, a)``; beyond the
    duration it continues at the final speed. ``pieces``: list of dicts with ``t0``,
    ``duration``, ``s0``, ``kind`` ("change" or "cruise"), ``v0``, ``v1``."""

    def __init__(self, pieces: list[dict], limits: PathLimits, calc_time_s: float = 0.0):
        self.pieces = pieces
        self.limits = limits
        self.calc_time_s = calc_time_s
        self._t0 = np.array([p["t0"] for p in pieces])
        last = pieces[-1]
        self.duration_s = float(last["t0"] + last["duration"])
        self.s0 = float(pieces[0]["s0"])
        self.v0 = float(pieces[0]["v0"])
        self.s_end = float(last["s1"])
        self.v_end = float(last["v1"])

    def state(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = np.empty_like(t)
        v = np.empty_like(t)
        a = np.zeros_like(t)
        T = self.duration_s
        idx = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self.pieces) - 1)
        for n, (ti, i) in enumerate(zip(t, idx)):
            if ti >= T:
                s[n], v[n] = self.s_end + self.v_end * (ti - T), self.v_end
                continue
            pc = self.pieces[i]
            tau = max(ti - pc["t0"], 0.0)
            if pc["kind"] == "cruise":
                s[n], v[n] = pc["s0"] + pc["v0"] * tau, pc["v0"]
            else:
                pp, vv, aa = pc["motion"].trajectory.at_time(min(tau, pc["duration"]))
                s[n], v[n], a[n] = pc["s0"] + pp[0], vv[0], aa[0]
        return s, v, a

    def __call__(self, t):
        return self.state(t)[0]


def ruckig_piecewise(curve: Curve, robot: Robot, *, v_start: float = 0.0, a_start: float = 0.0,
                     v_end: float = 0.0, share: float = 0.4, level_step: float = 0.02,
                     min_zone_m: float = 0.05) -> PiecewiseMotion:
    """Jerk-limited path progress along ``curve`` with position-dependent speed caps.

    Zones of constant cap come from :func:`local_speed_caps` (quantised to levels
    ``level_step`` apart, zones shorter than ``min_zone_m`` merged by the minimum). Each
    zone gets a plateau speed ``w_i <= cap_i``; a speed *decrease* between zones is a
    ruckig speed change that ends at the zone boundary, an *increase* one that starts
    there (so the speed never exceeds the cap of the zone it is in), the start and end
    transitions (from ``v_start``, ``a_start``; to ``v_end``) lie inside the first and last
    zone. A backward pass lowers plateaus until every decrease fits in its zone, a
    forward pass until every zone holds its increase and its decrease; the distances are
    ruckig's own (:func:`speed_change_distance`). Raises :class:`BrakingDistanceError` if the
    start state cannot be slowed (or ``v_end`` reached) in time.
    """
    import time

    t_start = time.perf_counter()
    validate_robot(robot)
    v0 = _finite_nonneg(v_start, "v_start")
    a0 = float(a_start)
    if not math.isfinite(a0):
        raise ValueError(f"a_start must be finite, got {a_start!r}")
    v1 = _finite_nonneg(v_end, "v_end")
    s_tab, cap, lim = local_speed_caps(curve, robot, share)
    edges, caps = _zones(s_tab, cap, level_step, min_zone_m)
    n = len(caps)
    if v0 > caps[0] * (1 + 1e-9) or v1 > caps[-1] * (1 + 1e-9):
        raise ValueError(f"v_start {v0:.4g} / v_end {v1:.4g} m/s exceed the path speed caps "
                         f"{caps[0]:.4g} / {caps[-1]:.4g} m/s at the ends of the path")
    lens = np.diff(edges)
    lim_run = PathLimits(max(float(caps.max()), v0, v1, 1e-6), lim.a_max, lim.j_max)

    memo: dict = {}

    def dist(va, vb, aa=0.0):
        key = (round(va, 12), round(vb, 12), round(aa, 12))
        if key not in memo:
            memo[key] = 0.0 if (abs(va - vb) < 1e-12 and aa == 0.0) else speed_change_distance(va, aa, vb, lim_run)
        return memo[key]

    w = caps.copy()

    def d_in(i, wi):
        if i == 0:
            return dist(v0, wi, a0)
        return dist(w[i - 1], wi) if wi > w[i - 1] else 0.0

    def d_out(i, wi):
        if i == n - 1:
            return dist(wi, v1)
        return dist(wi, w[i + 1]) if w[i + 1] < wi else 0.0

    def largest(lo, hi, ok):
        if ok(hi):
            return hi
        if not ok(lo):
            return None
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo

    # backward: every decrease fits in its zone
    for i in range(n - 1, -1, -1):
        target = v1 if i == n - 1 else w[i + 1]
        if w[i] > target:
            got = largest(target, w[i], lambda x, i=i: d_out(i, x) <= lens[i])
            w[i] = got if got is not None else target
    # forward: every zone holds its increase and its decrease
    for i in range(n):
        base = v0 if i == 0 else w[i - 1]
        lo = min(base, w[i])
        got = largest(lo, w[i], lambda x, i=i: d_in(i, x) + d_out(i, x) <= lens[i] + 1e-9)
        if got is None:
            raise BrakingDistanceError(
                f"zone {i} ({edges[i]:.3f}..{edges[i + 1]:.3f} m) cannot hold the speed changes from "
                f"{base:.3g} m/s: the start state (v={v0:.3g}, a={a0:.3g}) or v_end={v1:.3g} m/s cannot "
                "be reached in the distance available")
        w[i] = got

    pieces: list[dict] = []
    t = 0.0
    s = 0.0

    def add_change(va, vb, aa=0.0):
        nonlocal t, s
        if abs(va - vb) < 1e-12 and aa == 0.0:
            return
        m = ruckig_speed_change(0.0, va, aa, vb, lim_run)
        pieces.append({"kind": "change", "t0": t, "duration": m.duration_s, "s0": s, "s1": s + m.s_end,
                       "v0": va, "v1": vb, "motion": m})
        t += m.duration_s
        s += m.s_end

    def add_cruise(v, length):
        nonlocal t, s
        if length <= 1e-12:
            return
        if v <= 0:
            raise BrakingDistanceError("zero plateau speed inside the path")
        pieces.append({"kind": "cruise", "t0": t, "duration": length / v, "s0": s, "s1": s + length,
                       "v0": v, "v1": v})
        t += length / v
        s += length

    for i in range(n):
        din, dout = d_in(i, w[i]), d_out(i, w[i])
        if i == 0:
            add_change(v0, w[0], a0)
        elif w[i] > w[i - 1]:
            add_change(w[i - 1], w[i])
        add_cruise(w[i], max(0.0, edges[i + 1] - edges[i] - din - dout) if i < n - 1 else
                   max(0.0, curve.length_m - s - dout))
        if i == n - 1:
            add_change(w[i], v1)
        elif w[i + 1] < w[i]:
            add_change(w[i], w[i + 1])
    if not pieces:
        raise TimingError("empty motion")
    motion = PiecewiseMotion(pieces, lim_run, time.perf_counter() - t_start)
    motion.zones = (edges, caps, w)
    if abs(motion.s_end - curve.length_m) > 1e-6:
        raise TimingError(f"piecewise motion ends at {motion.s_end:.6f} m, not at the path end "
                          f"{curve.length_m:.6f} m")
    return motion


__all__ += ["local_speed_caps", "PiecewiseMotion", "ruckig_piecewise"]
