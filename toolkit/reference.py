"""The paper's reference-velocity method (Eqs 24-31), with its errata corrected.

The paper fits a degree-6 polynomial ``y(x)`` to the planned path (Eq 24), differentiates
it along a time law ``x(t)`` and gets the body speed ``v_r`` (Eq 26), the yaw rate
``omega_r`` (Eq 27) and the wheel speeds and rates (Eqs 28-31).

* **Fit, numerically conditioned.** The printed Eq 24 coefficients (x, y in cm, powers up
  to x^6 ~ 1e16) are not usable as printed: rounded to five digits, the terms cancel to
  hundreds of cm. Here the fit is a least-squares polynomial in a scaled variable
  (``numpy.polynomial``, domain mapped to [-1, 1]) on points spaced evenly in arc length.
  By default the fit is pinned to the path's start and goal (``endpoints="pin"``:
  ``y = l(x) + (z^2 - 1) q(z)``, ``l`` the chord, ``q`` a Chebyshev series of degree
  ``degree - 2``); ``endpoints="free"`` is the paper's plain least squares
  (``Polynomial.fit``), whose curve misses start and goal.
* **y(x) needs a path monotone in x.** Otherwise :class:`NotMonotoneError` (a ValueError)
  says so; ``form="parametric"`` fits ``x(u)``, ``y(u)`` (``u`` the arc length of the
  planned path), the general form.
* **Time law (erratum 5).** The paper does not state ``x(t)``. Here the robot moves along
  the fitted curve with a trapezoidal speed law in arc length ``s(t)`` (accelerate,
  cruise, decelerate; ``time_law="trapezoid"``, the default) or at constant speed
  (``time_law="constant"``: start and stop are instantaneous, as differentiating a
  constant-speed ``x(t)`` implies); ``x(t)`` follows by inverting the arc length. The
  default cruise speed and acceleration are the largest that keep both wheels within
  the robot's speed and acceleration limits everywhere on the fitted curve
  (:func:`toolkit.timing.path_limits_from_wheels`).
* **Eq 27 (erratum 4)** is garbled in the paper; the curvature-based yaw rate
  ``omega = (x' y'' - y' x'') / (x'^2 + y'^2)`` is used (:func:`eq27_yaw_rate`).
* **Erratum 9.** The fit cuts corners (the paper's fit is 637 cm long against a 737 cm
  path), so it is certified with :func:`toolkit.geometry.certify` and the result says
  whether it cuts an obstacle (:attr:`ReferenceFit.collision_free`, :meth:`ReferenceFit.message`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Chebyshev, Polynomial

from .errors import InputError
from .geometry import Certificate, certify, path_length, polyline_point_distance
from .kinematics import body_to_wheel_speeds, wheel_speeds_to_rates
from .scenario import Robot, Scenario
from .timing import Curve, TrapezoidLaw, as_path, path_limits_from_wheels, validate_robot

__all__ = [
    "NotMonotoneError",
    "PAPER_EQ24_CM",
    "PolynomialCurve",
    "ReferenceFit",
    "fit_reference",
    "reference_time_law",
    "reference_velocities",
    "eq26_speed",
    "eq27_yaw_rate",
]

#: The paper's printed Eq 24 (x, y in cm), coefficients of x^6 ... x^0. For reference
#: only: with five printed digits the x^6..x^3 terms (up to ~1e4 cm at x = 470) cancel
#: badly, so they do not reproduce the path.
PAPER_EQ24_CM = (-4.8791e-13, 5.6773e-10, -2.4954e-7, 4.886e-5, -0.0053179, 0.14714, 753.15)


class NotMonotoneError(InputError):
    """The path is not monotone in x, so it is no graph y(x): use ``form="parametric"``."""


# ----------------------------------------------------------------------------- Eqs 26-27


def eq26_speed(xd, yd):
    """Eq 26: ``v_r = sqrt(x'^2 + y'^2)`` (m/s)."""
    return np.hypot(np.asarray(xd, dtype=float), np.asarray(yd, dtype=float))


def eq27_yaw_rate(xd, yd, xdd, ydd):
    """Eq 27 corrected (erratum 4): ``omega_r = (x' y'' - y' x'') / (x'^2 + y'^2)`` (rad/s).

    Positive for a counter-clockwise turn; ``omega_r / v_r`` is the signed curvature.
    The paper's printed form ``(y' x' - x'' y') / (x^2 + y^2)`` is garbled. Zero where the
    speed is zero.
    """
    xd, yd, xdd, ydd = (np.asarray(a, dtype=float) for a in (xd, yd, xdd, ydd))
    sp2 = xd * xd + yd * yd
    return np.where(sp2 > 0, (xd * ydd - yd * xdd) / np.where(sp2 > 0, sp2, 1.0), 0.0)


# ----------------------------------------------------------------------------- fit


class PolynomialCurve(Curve):
    """A fitted polynomial curve.

    ``form="y(x)"``: ``c(u) = (x0 + sign u, P(x0 + sign u))``, ``u`` in ``[0, |x1 - x0|]``.
    ``form="parametric"``: ``c(u) = (X(u), Y(u))``, ``u`` in ``[0, L]`` (planned arc length).
    Polynomials are :class:`numpy.polynomial.Polynomial` with a scaled domain.
    """

    def __init__(self, form: str, polys: tuple, u_end: float, x0: float = 0.0, sign: float = 1.0):
        self.form = form
        self.polys = polys
        self.x0, self.sign = float(x0), float(sign)
        self._der = [[p.deriv(k) if k else p for k in range(4)] for p in polys]
        super().__init__(u_end)

    def _eval(self, u: np.ndarray, order: int) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if self.form == "y(x)":
            x = self.x0 + self.sign * u
            P = self._der[0]
            if order == 0:
                return np.column_stack([x, P[0](x)])
            sx = self.sign if order == 1 else 0.0
            return np.column_stack([np.full_like(x, sx), self.sign**order * P[order](x)])
        X, Y = self._der
        return np.column_stack([X[order](u), Y[order](u)])


def _pinned_fit(t: np.ndarray, y: np.ndarray, degree: int, domain) -> Polynomial:
    """Least-squares polynomial of ``degree`` through ``(t[0], y[0])`` and ``(t[-1], y[-1])``."""
    lo, hi = domain
    z = (2.0 * t - (lo + hi)) / (hi - lo)
    ya, yb = y[0], y[-1]
    za, zb = z[0], z[-1]
    line = ya + (yb - ya) * (z - za) / (zb - za)
    bubble = (z - za) * (z - zb)
    m = degree - 2
    if m < 0:
        coef_z = Polynomial([ya - (yb - ya) * za / (zb - za), (yb - ya) / (zb - za)])
    else:
        A = np.column_stack([bubble * Chebyshev.basis(j)(z) for j in range(m + 1)])
        a, *_ = np.linalg.lstsq(A, y - line, rcond=None)
        q = Chebyshev(a).convert(kind=Polynomial)
        lin = Polynomial([ya - (yb - ya) * za / (zb - za), (yb - ya) / (zb - za)])
        coef_z = lin + Polynomial([za * zb, -(za + zb), 1.0]) * q
    return Polynomial(coef_z.coef, domain=[lo, hi], window=[-1.0, 1.0])


@dataclass(frozen=True, eq=False)
class ReferenceFit:
    """A fitted reference path (Eq 24) and its report.

    ``max_deviation_m``: largest distance between the planned polyline and the fitted
    curve, both ways (Hausdorff). ``fit_length_m`` / ``path_length_m``: the two lengths.
    ``certificate``: :func:`certify` of the fitted curve against the scenario (with start
    and goal set to the fitted curve's own ends; ``start_error_m`` / ``goal_error_m``
    give how far those are from the planned ones). ``collision_free`` is False when the
    fit cuts an obstacle or leaves the bounds (erratum 9).
    """

    form: str
    degree: int
    endpoints: str
    curve: PolynomialCurve
    polyline: np.ndarray
    max_deviation_m: float
    fit_length_m: float
    path_length_m: float
    certificate: Certificate | None
    start_error_m: float
    goal_error_m: float

    @property
    def collision_free(self) -> bool:
        return self.certificate is None or self.certificate.valid

    def message(self) -> str:
        c = self.certificate
        head = (f"polynomial fit ({self.form}, degree {self.degree}): length {self.fit_length_m:.4g} m "
                f"vs planned {self.path_length_m:.4g} m, worst deviation {self.max_deviation_m:.3g} m")
        if c is None:
            return head + "; not certified (no scenario)"
        if c.valid:
            return head + f"; collision-free (min clearance {c.min_clearance_m:.3g} m)"
        return head + f"; NOT collision-free: the fitted curve {c.reason.replace('path ', '', 1)} (erratum 9)"

    def power_coefficients(self) -> list[np.ndarray]:
        """Coefficients (highest power first) in the unscaled variable (x for y(x), u for
        parametric), in m -- ill-conditioned, for comparison with the paper's Eq 24 only."""
        return [p.convert(domain=[-1.0, 1.0], window=[-1.0, 1.0]).coef[::-1] for p in self.curve.polys]

    def report(self) -> dict:
        c = self.certificate
        return {
            "fit_form": self.form,
            "fit_degree": self.degree,
            "fit_endpoints": self.endpoints,
            "fit_max_deviation_m": self.max_deviation_m,
            "fit_length_m": self.fit_length_m,
            "path_length_m": self.path_length_m,
            "fit_collision_free": self.collision_free,
            "fit_min_clearance_m": None if c is None else c.min_clearance_m,
            "fit_start_error_m": self.start_error_m,
            "fit_goal_error_m": self.goal_error_m,
            "fit_message": self.message(),
        }


def _check_monotone(p: np.ndarray) -> float:
    dx = np.diff(p[:, 0])
    sign = 1.0 if p[-1, 0] > p[0, 0] else -1.0
    bad = np.nonzero(sign * dx <= 0.0)[0]
    if p[-1, 0] == p[0, 0] or len(bad):
        i = int(bad[0]) if len(bad) else 0
        raise NotMonotoneError(
            f"path is not monotone in x (x {'stops increasing' if sign > 0 else 'stops decreasing'} at point "
            f"{i + 1}, ({p[i + 1, 0]:.4g}, {p[i + 1, 1]:.4g}) m), so it cannot be written y(x) as Eq 24 "
            "does; use form='parametric' (x(s), y(s))")
    return sign


def fit_reference(path_m, scenario: Scenario | None = None, *, degree: int = 6, form: str = "y(x)",
                  endpoints: str = "pin", n_fit: int | None = None) -> ReferenceFit:
    """Fit the paper's Eq 24 polynomial (or its parametric form) to a planned path.

    Parameters
    ----------
    path_m : (N, 2) planned polyline (m).
    scenario : certify the fit against it (None: not certified).
    degree : polynomial degree (the paper: 6).
    form : ``"y(x)"`` (the paper's; the path must be monotone in x) or ``"parametric"``.
    endpoints : ``"pin"`` (through start and goal) or ``"free"`` (plain least squares).
    n_fit : number of points, evenly spaced in arc length, fitted (default max(N, 400)).
    """
    p = as_path(path_m)
    if form not in ("y(x)", "parametric"):
        raise ValueError(f"form must be 'y(x)' or 'parametric', got {form!r}")
    if endpoints not in ("pin", "free"):
        raise ValueError(f"endpoints must be 'pin' or 'free', got {endpoints!r}")
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)) or not 1 <= degree <= 15:
        raise ValueError(f"degree must be an integer in 1..15, got {degree!r}")
    degree = int(degree)
    seg = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    L = float(s[-1])
    n = int(n_fit) if n_fit is not None else max(len(p), 400)
    if n < degree + 1:
        raise ValueError(f"n_fit must be >= degree + 1, got {n}")
    su = np.linspace(0.0, L, n)
    q = np.column_stack([np.interp(su, s, p[:, 0]), np.interp(su, s, p[:, 1])])

    if form == "y(x)":
        sign = _check_monotone(p)
        x0, x1 = float(p[0, 0]), float(p[-1, 0])
        dom = (min(x0, x1), max(x0, x1))
        if endpoints == "pin":
            P = _pinned_fit(q[:, 0], q[:, 1], degree, dom)
        else:
            P = Polynomial.fit(q[:, 0], q[:, 1], degree, domain=list(dom))
        curve = PolynomialCurve("y(x)", (P,), abs(x1 - x0), x0=x0, sign=sign)
    else:
        dom = (0.0, L)
        if endpoints == "pin":
            X = _pinned_fit(su, q[:, 0], degree, dom)
            Y = _pinned_fit(su, q[:, 1], degree, dom)
        else:
            X = Polynomial.fit(su, q[:, 0], degree, domain=list(dom))
            Y = Polynomial.fit(su, q[:, 1], degree, domain=list(dom))
        curve = PolynomialCurve("parametric", (X, Y), L)

    dense = curve.polyline()
    if endpoints == "pin":
        dense[0], dense[-1] = p[0], p[-1]
    # Hausdorff distance on a 1000-point version of the fit (chord error < 1e-5 m here)
    coarse = dense[np.unique(np.linspace(0, len(dense) - 1, 1000).round().astype(int))]
    dev = float(max(polyline_point_distance(coarse, p).max(), polyline_point_distance(p, coarse).max()))
    cert = None
    if scenario is not None:
        if not isinstance(scenario, Scenario):
            raise ValueError(f"expected a Scenario, got {type(scenario).__name__}")
        local = scenario.with_changes(start_m=(float(dense[0, 0]), float(dense[0, 1])),
                                      goal_m=(float(dense[-1, 0]), float(dense[-1, 1])))
        cert = certify(dense, local)
    return ReferenceFit(form=form, degree=degree, endpoints=endpoints, curve=curve, polyline=dense,
                        max_deviation_m=dev, fit_length_m=float(path_length(dense)), path_length_m=L,
                        certificate=cert, start_error_m=float(np.hypot(*(dense[0] - p[0]))),
                        goal_error_m=float(np.hypot(*(dense[-1] - p[-1]))))


# ----------------------------------------------------------------------------- time law


def reference_time_law(curve: Curve, robot: Robot, *, time_law: str = "trapezoid",
                       cruise_speed: float | None = None, accel: float | None = None,
                       v_start: float = 0.0, v_end: float = 0.0) -> TrapezoidLaw:
    """The time law along the fitted curve (erratum 5): arc length ``s(t)``.

    ``"trapezoid"``: accelerate from ``v_start``, cruise, decelerate to ``v_end``.
    ``"constant"``: constant speed from t = 0 (instant start and stop; wheel accelerations
    are then unbounded at the ends). Defaults: the cruise speed and acceleration from
    :func:`toolkit.timing.path_limits_from_wheels` on the curve (wheel speed and
    acceleration kept within the limits everywhere). ``x(t)`` is ``x(u(s(t)))``.
    """
    validate_robot(robot)
    if time_law not in ("trapezoid", "constant"):
        raise ValueError(f"time_law must be 'trapezoid' or 'constant', got {time_law!r}")
    lim = path_limits_from_wheels(robot, curve.kappa_max, curve.dkappa_max, 0.0)
    vc = lim.v_max if cruise_speed is None else float(cruise_speed)
    if not math.isfinite(vc) or vc <= 0:
        raise ValueError(f"cruise_speed must be finite and > 0, got {cruise_speed!r}")
    if time_law == "constant":
        return TrapezoidLaw(curve.length_m, vc, math.inf)
    a = lim.a_max if accel is None else float(accel)
    if not math.isfinite(a) or a <= 0:
        raise ValueError(f"accel must be finite and > 0, got {accel!r}")
    return TrapezoidLaw(curve.length_m, vc, a, float(v_start), float(v_end))


def reference_velocities(curve: Curve, law, t, robot: Robot) -> dict:
    """Eqs 26-31 along ``curve`` with the arc-length law ``law`` (``law.state(t) -> (s, v, a)``).

    Returns arrays at times ``t``: ``t_s``, ``x_m``, ``y_m``, ``xd``, ``yd``, ``xdd``, ``ydd``
    (time derivatives), ``v_mps`` (Eq 26), ``omega_radps`` (Eq 27 corrected),
    ``v_right_mps``, ``v_left_mps`` (Eqs 28-29), ``w_right_radps``, ``w_left_radps`` (Eqs 30-31).
    """
    validate_robot(robot)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    s, sd, sdd = law.state(t)
    u = curve.u_of_s(s)
    c0, c1, c2 = curve(u, 0), curve(u, 1), curve(u, 2)
    sp = np.hypot(c1[:, 0], c1[:, 1])
    ud = sd / sp
    udd = (sdd - ud**2 * np.sum(c1 * c2, axis=1) / sp) / sp
    vel = c1 * ud[:, None]
    acc = c2 * (ud**2)[:, None] + c1 * udd[:, None]
    v = eq26_speed(vel[:, 0], vel[:, 1])
    w = eq27_yaw_rate(vel[:, 0], vel[:, 1], acc[:, 0], acc[:, 1])
    vr, vl = body_to_wheel_speeds(v, w, robot.wheel_base_m)
    wr, wl = wheel_speeds_to_rates(vr, vl, robot.wheel_radius_m)
    return {"t_s": t, "x_m": c0[:, 0], "y_m": c0[:, 1], "xd": vel[:, 0], "yd": vel[:, 1],
            "xdd": acc[:, 0], "ydd": acc[:, 1], "v_mps": v, "omega_radps": w,
            "v_right_mps": vr, "v_left_mps": vl, "w_right_radps": wr, "w_left_radps": wl}
