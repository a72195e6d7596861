"""Wheel profiles: the sampled trajectory a robot executes, its check and its CSV.

A :class:`WheelProfile` holds one row per sample time ``Ts`` (the robot's
``sample_time_s``) with the columns of docs/formats.md
``t_s,x_m,y_m,theta_rad,v_mps,omega_radps,v_right_mps,v_left_mps,w_right_radps,w_left_radps``.

Row semantics: row ``k`` is the pose at ``t_k = k Ts`` and the wheel speeds commanded over
``[t_k, t_k+1)``; the last row is the final pose with the speeds at the end (zero for a
stop). The commands are the constant wheel speeds that take pose ``k`` to pose ``k+1``
exactly on an arc (the exact integrator :func:`toolkit.kinematics.integrate_arcs`), and the
poses are that integration itself, so re-integrating the CSV's wheel speeds with exact
arcs reproduces ``x, y, theta`` to rounding; the forward-Euler form of Eqs 2-4 (also
reported) is off by its first-order discretisation error. The commanded speeds are
the interval averages of the continuous motion (to third order), so the sampled speeds,
their differences over ``Ts`` (accelerations) and second differences (jerks) stay within
the continuous motion's bounds.

Certified on what is executed: :func:`check_profile` with a scenario integrates the
wheel columns exactly (constant speeds over each interval: arcs) from the first pose and
certifies that continuous motion against the static obstacles, the bounds and the goal
(:func:`toolkit.motion.certify_motion`). The time law is planned on a smoothed curve, and
the arcs of the sampled commands cut its bends by about ``l^2 dkappa / 16`` (``l`` the
distance per sample): 0.5 mm at Ts = 0.2 s, centimetres at 1 s. The choice made here
(:class:`RetimingSettings`): toppra and ruckig profiles whose executed motion enters a
clearance are re-timed on a curve smoothed with a margin grown by the measured
intrusion; a run that drifts more than 1 cm from the goal gets closed-loop commands
(:func:`toolkit.kinematics.track_arcs`). What still fails (a sample time too long for the
scene, e.g. 5 s among the 28 circles of ``cluttered_28``) is returned with ``check.ok``
False and the reason; the CLI exits 1. A sample time that would need more than
``RetimingSettings.max_rows`` rows is refused up front (:class:`toolkit.errors.InputError`
naming ``robot.sample_time``).

Entry point: :func:`make_profile` with ``method="toppra" | "ruckig" | "polyfit"``.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from .kinematics import (
    arc_commands,
    body_to_wheel_speeds,
    integrate_arcs,
    integrate_euler,
    track_arcs,
    wheel_speeds_to_rates,
)
from .errors import InputError
from .geometry import path_length
from .motion import GOAL_TOL_M, Arcs, arcs_from_commands, certify_motion
from .scenario import Robot, Scenario
from .timing import (
    Curve,
    PathLimits,
    SmoothedPath,
    path_limits_for_curve,
    ruckig_move,
    ruckig_piecewise,
    TimingError,
    smooth_path,
    default_gridpoints,
    toppra_time_law,
    validate_robot,
)

__all__ = [
    "PROFILE_COLUMNS",
    "WheelProfile",
    "ProfileCheck",
    "check_profile",
    "sample_time_law",
    "profile_toppra",
    "profile_ruckig",
    "profile_polyfit",
    "make_profile",
    "write_profile_csv",
    "read_profile_csv",
    "METHODS",
    "certify_executed",
    "executed_arcs",
    "RetimingSettings",
    "RETIMING",
]

#: The CSV columns (docs/formats.md), in order.
PROFILE_COLUMNS = ("t_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps",
                   "v_right_mps", "v_left_mps", "w_right_radps", "w_left_radps")


@dataclass(frozen=True, eq=False)
class WheelProfile:
    """A sampled wheel profile; every field an (N,) float array (read-only), SI units."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    v_mps: np.ndarray
    omega_radps: np.ndarray
    v_right_mps: np.ndarray
    v_left_mps: np.ndarray
    w_right_radps: np.ndarray
    w_left_radps: np.ndarray

    def __post_init__(self):
        n = None
        for name in PROFILE_COLUMNS:
            a = np.array(getattr(self, name), dtype=float).reshape(-1) if np.ndim(getattr(self, name)) <= 1 \
                else None
            if a is None:
                raise ValueError(f"WheelProfile.{name} must be 1-D")
            if n is None:
                n = len(a)
            if len(a) != n:
                raise ValueError(f"WheelProfile.{name} has {len(a)} rows, expected {n}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"WheelProfile.{name} has non-finite values")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not n:
            raise ValueError("WheelProfile needs at least one row")
        if n > 1 and np.any(np.diff(self.t_s) <= 0):
            raise ValueError("WheelProfile.t_s must increase")

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def as_array(self) -> np.ndarray:
        """(N, 10) array in :data:`PROFILE_COLUMNS` order."""
        return np.column_stack([getattr(self, c) for c in PROFILE_COLUMNS])

    @classmethod
    def from_array(cls, array) -> "WheelProfile":
        a = np.asarray(array, dtype=float)
        if a.ndim != 2 or a.shape[1] != len(PROFILE_COLUMNS):
            raise ValueError(f"expected an (N, {len(PROFILE_COLUMNS)}) array, got shape {a.shape}")
        return cls(*(a[:, i] for i in range(a.shape[1])))

    @classmethod
    def from_commands(cls, t_s, poses, v_mps, omega_radps, robot: Robot) -> "WheelProfile":
        """Rows from poses (N, 3) and body commands (N,), wheel columns by Eqs 28-31."""
        poses = np.asarray(poses, dtype=float)
        vr, vl = body_to_wheel_speeds(v_mps, omega_radps, robot.wheel_base_m)
        wr, wl = wheel_speeds_to_rates(vr, vl, robot.wheel_radius_m)
        return cls(t_s, poses[:, 0], poses[:, 1], poses[:, 2], v_mps, omega_radps, vr, vl, wr, wl)


# ----------------------------------------------------------------------------- check


@dataclass(frozen=True)
class ProfileCheck:
    """Result of :func:`check_profile`. ``ok`` is True when there is no violation.

    Speeds are the wheel rim speeds of the rows; accelerations their differences over
    ``Ts`` (from ``initial_wheel_speeds`` when given), jerks second differences over
    ``Ts^2`` (only when asked). ``*_violations``: number of samples beyond the limit;
    ``*_excess``: the largest amount beyond it (0 when none). ``reintegration_error_m``:
    largest position error when the wheel speeds are integrated with exact arcs from the
    first pose (``..._euler_m``: with the forward-Euler form of Eqs 2-4);
    ``column_error``: largest inconsistency between the v/omega, wheel speed and wheel
    rate columns (Eqs 28-31).

    ``executed_*`` (None unless a scenario was given): the certificate of the motion the
    wheel columns produce (:func:`toolkit.motion.certify_motion`: exact arcs from the first
    pose, continuous between samples): smallest clearance to a static obstacle, margin to
    the bounds, distance from the last pose to the goal. ``ok`` needs ``executed_valid``.
    """

    ok: bool
    n_samples: int
    duration_s: float
    sample_time_s: float
    uniform_time: bool
    max_wheel_speed_mps: float
    wheel_speed_limit_mps: float
    speed_violations: int
    speed_excess_mps: float
    max_wheel_accel_mps2: float
    wheel_accel_limit_mps2: float
    accel_violations: int
    accel_excess_mps2: float
    max_wheel_jerk_mps3: float | None
    wheel_jerk_limit_mps3: float | None
    jerk_violations: int | None
    jerk_excess_mps3: float | None
    reintegration_error_m: float
    reintegration_heading_error_rad: float
    reintegration_error_euler_m: float
    reintegration_heading_error_euler_rad: float
    column_error: float
    reasons: tuple[str, ...] = field(default_factory=tuple)
    executed_valid: bool | None = None
    executed_min_clearance_m: float | None = None
    executed_bounds_margin_m: float | None = None
    executed_goal_error_m: float | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["reasons"] = list(self.reasons)
        for k, x in d.items():  # strict JSON: no inf (no obstacle) / NaN
            if isinstance(x, float) and not math.isfinite(x):
                d[k] = None
        return d


def _count(values: np.ndarray, limit: float, rtol: float):
    over = np.abs(values) - limit
    bad = over > rtol * limit + 1e-12
    return int(np.count_nonzero(bad)), float(max(0.0, over.max())) if len(over) else 0.0


def executed_arcs(profile: WheelProfile, robot: Robot) -> Arcs:
    """The exact arcs the profile's wheel columns drive, from its first pose (m, s)."""
    pose0 = (profile.x_m[0], profile.y_m[0], profile.theta_rad[0])
    if len(profile) < 2:
        return Arcs(np.array([pose0], dtype=float), np.zeros(0), np.zeros(0), np.zeros(0))
    return arcs_from_commands(pose0, profile.v_right_mps[:-1], profile.v_left_mps[:-1], np.diff(profile.t_s),
                              robot.wheel_base_m)


def certify_executed(profile: WheelProfile, scenario: Scenario, *, goal_tol_m: float = GOAL_TOL_M):
    """:func:`toolkit.motion.certify_motion` of what the profile's wheel columns execute."""
    return certify_motion(executed_arcs(profile, scenario.robot), scenario, goal_tol_m=goal_tol_m)


def check_profile(profile: WheelProfile, robot: Robot, *, jerk: bool = False,
                  initial_wheel_speeds: tuple[float, float] | None = None,
                  rtol: float = 1e-9, reintegration_tol_m: float = 0.01,
                  scenario: Scenario | None = None, goal_tol_m: float = GOAL_TOL_M) -> ProfileCheck:
    """Check ``profile`` against the robot's wheel limits and the kinematic model.

    Parameters
    ----------
    profile : the sampled profile (e.g. read back from the CSV).
    robot : limits, wheel base and radius, sample time.
    jerk : also check the wheel jerk (second differences).
    initial_wheel_speeds : ``(V_R, V_L)`` before the first row (e.g. ``(0, 0)`` from rest);
        None: the first row's speeds are not checked against a previous state.
    rtol : relative tolerance on the limits.
    reintegration_tol_m : position error of the exact-arc re-integration above which
        the profile is not ok.
    scenario : if given, also certify the executed motion (:func:`certify_executed`)
        against its static obstacles, bounds and goal (within ``goal_tol_m``, m).
    """
    validate_robot(robot)
    if not isinstance(profile, WheelProfile):
        raise ValueError(f"expected a WheelProfile, got {type(profile).__name__}")
    Ts = robot.sample_time_s
    D, r = robot.wheel_base_m, robot.wheel_radius_m
    n = len(profile)
    reasons = []
    dt = np.diff(profile.t_s)
    uniform = bool(n < 2 or np.all(np.abs(dt - Ts) <= 1e-9 * max(1.0, Ts) + 1e-9))
    if not uniform:
        reasons.append(f"rows are not spaced by the sample time {Ts} s")

    vr, vl = profile.v_right_mps, profile.v_left_mps
    both = np.concatenate([vr, vl])
    vmax = float(np.max(np.abs(both)))
    sv, se = _count(both, robot.max_wheel_speed_mps, rtol)
    if sv:
        reasons.append(f"wheel speed exceeds {robot.max_wheel_speed_mps} m/s at {sv} samples (by up to {se:.3g})")

    def seq(a, idx):
        if initial_wheel_speeds is not None:
            return np.concatenate([[float(initial_wheel_speeds[idx])], a])
        return a

    sr, sl = seq(vr, 0), seq(vl, 1)
    acc = np.concatenate([np.diff(sr), np.diff(sl)]) / Ts
    amax = float(np.max(np.abs(acc))) if len(acc) else 0.0
    av, ae = _count(acc, robot.max_wheel_accel_mps2, rtol) if len(acc) else (0, 0.0)
    if av:
        reasons.append(f"wheel acceleration exceeds {robot.max_wheel_accel_mps2} m/s^2 at {av} samples "
                       f"(by up to {ae:.3g})")
    jmax = jv = je = jlim = None
    if jerk:
        jlim = robot.max_wheel_jerk_mps3
        jr = np.concatenate([np.diff(sr, 2), np.diff(sl, 2)]) / Ts**2
        jmax = float(np.max(np.abs(jr))) if len(jr) else 0.0
        jv, je = _count(jr, jlim, rtol) if len(jr) else (0, 0.0)
        if jv:
            reasons.append(f"wheel jerk exceeds {jlim} m/s^3 at {jv} samples (by up to {je:.3g})")

    # columns consistent with Eqs 28-31
    v_c = 0.5 * (vr + vl)
    w_c = (vr - vl) / D
    col = float(max(np.max(np.abs(v_c - profile.v_mps)), np.max(np.abs(w_c - profile.omega_radps)),
                    np.max(np.abs(profile.w_right_radps * r - vr)), np.max(np.abs(profile.w_left_radps * r - vl))))
    if col > 1e-6:
        reasons.append(f"columns inconsistent with Eqs 28-31 (by {col:.3g})")

    pose0 = (profile.x_m[0], profile.y_m[0], profile.theta_rad[0])
    ref = np.column_stack([profile.x_m, profile.y_m, profile.theta_rad])
    if n > 1:
        dts = np.diff(profile.t_s)
        arc = integrate_arcs(pose0, vr[:-1], vl[:-1], dts, D)
        eul = integrate_euler(pose0, vr[:-1], vl[:-1], dts, D)
        err_arc = float(np.max(np.hypot(*(arc[:, :2] - ref[:, :2]).T)))
        err_eul = float(np.max(np.hypot(*(eul[:, :2] - ref[:, :2]).T)))
        h_arc = float(np.max(np.abs(arc[:, 2] - ref[:, 2])))
        h_eul = float(np.max(np.abs(eul[:, 2] - ref[:, 2])))
    else:
        err_arc = err_eul = h_arc = h_eul = 0.0
    if err_arc > reintegration_tol_m:
        reasons.append(f"re-integrating the wheel speeds misses the poses by {err_arc:.3g} m")
    executed = {}
    if scenario is not None:
        mc = certify_executed(profile, scenario, goal_tol_m=goal_tol_m)
        if not mc.valid:
            reasons.append(mc.reason)
        executed = {"executed_valid": mc.valid, "executed_min_clearance_m": mc.min_clearance_m,
                    "executed_bounds_margin_m": mc.bounds_margin_m, "executed_goal_error_m": mc.goal_error_m}
    return ProfileCheck(
        ok=not reasons, n_samples=n, duration_s=profile.duration_s, sample_time_s=Ts, uniform_time=uniform,
        max_wheel_speed_mps=vmax, wheel_speed_limit_mps=robot.max_wheel_speed_mps, speed_violations=sv,
        speed_excess_mps=se, max_wheel_accel_mps2=amax, wheel_accel_limit_mps2=robot.max_wheel_accel_mps2,
        accel_violations=av, accel_excess_mps2=ae, max_wheel_jerk_mps3=jmax, wheel_jerk_limit_mps3=jlim,
        jerk_violations=jv, jerk_excess_mps3=je, reintegration_error_m=err_arc,
        reintegration_heading_error_rad=h_arc, reintegration_error_euler_m=err_eul,
        reintegration_heading_error_euler_rad=h_eul, column_error=col, reasons=tuple(reasons), **executed)


# ----------------------------------------------------------------------------- sampling


def sample_time_law(curve: Curve, law: Callable, duration_s: float, robot: Robot, *,
                    param: str = "u", v_end: float = 0.0, commands: str = "average"):
    """Sample a time law along ``curve`` at the robot's sample time into a :class:`WheelProfile`.

    Parameters
    ----------
    curve : the curve driven.
    law : ``law(t)`` -> curve parameter ``u`` (``param="u"``) or arc length ``s``
        (``param="s"``) at times ``t`` in ``[0, duration_s]``.
    duration_s : duration of the motion.
    robot : wheel base and radius, sample time.
    v_end : body speed at the end of the motion (0 for a stop).
    commands : ``"average"`` (default): each step's arc matches the heading change of the
        reference exactly and its chord length (:func:`toolkit.kinematics.arc_commands`),
        so the commands are the interval averages of the continuous motion and respect
        its limits; the small lateral residuals of the steps add up to a drift bounded by
        about ``l^2 |delta kappa|`` (``l`` the step length), about 1 mm at Ts = 0.2 s.
        ``"tracking"``: :func:`toolkit.kinematics.track_arcs`, which removes the drift at
        the price of perturbing the commands where the curvature changes quickly.

    The rows are at ``t_k = k Ts``, ``k = 0..N``, ``N = ceil(duration / Ts)``. A stop that
    ends between two samples waits at the goal until ``t_N``. A motion that ends moving
    (``v_end > 0``) cannot wait: it is stretched to end exactly at ``t_N = N Ts`` by the
    smooth time warp ``d tau/dt = 1 - A sin^2(pi t / t_N)``, ``A = 2 (t_N - duration) / t_N``
    (at most about ``2 Ts / duration``): both boundary speeds are kept exactly, speeds in
    between are lowered by at most ``A`` (accelerations by about ``2 A``), and the extra
    acceleration term of the warp is below ``v 2 pi^2 A t / t_N^2`` near the ends (well inside
    toppra's margin). ``info["time_warp"]`` reports ``A``. (A motion shorter than about
    ``2 Ts`` is slowed uniformly instead, ``info["time_scale"]``.)

    Returns ``(profile, info)``; ``info`` has ``time_scale``, ``motion_duration_s``,
    ``tracking_deviation_m`` (largest distance between the exported poses and the curve
    at the sample times: the exported poses are the exact-arc integration of the
    exported commands) and ``max_lateral_residual_m`` (per-step arc fit residual).
    """
    validate_robot(robot)
    T = float(duration_s)
    if not math.isfinite(T) or T <= 0:
        raise ValueError(f"duration_s must be finite and > 0, got {duration_s!r}")
    if param not in ("u", "s"):
        raise ValueError(f"param must be 'u' or 's', got {param!r}")
    if commands not in ("average", "tracking"):
        raise ValueError(f"commands must be 'average' or 'tracking', got {commands!r}")
    v_end = float(v_end)
    Ts = robot.sample_time_s
    if T / Ts > RETIMING.max_rows:
        raise InputError(f"robot.sample_time: {Ts:g} s would need {T / Ts:.3g} profile rows for a {T:.3g} s motion "
                         f"(limit {RETIMING.max_rows:,}); use a larger sample time")
    N = max(1, int(math.ceil(T / Ts - 1e-9)))
    t = np.arange(N + 1) * Ts
    Tp = N * Ts
    deficit = Tp - T
    scale, warp = 1.0, 0.0
    if v_end > 0 and deficit > 1e-12 * max(1.0, T):
        warp = 2.0 * deficit / Tp
        if warp < 0.5:
            # law time tau(t) = t - A (t/2 - Tp sin(2 pi t / Tp) / (4 pi)): d tau/dt = 1 - A sin^2(pi t/Tp)
            t_eval = t - warp * (0.5 * t - Tp * np.sin(2.0 * np.pi * t / Tp) / (4.0 * np.pi))
        else:  # a very short motion: slow it uniformly
            warp = 0.0
            scale = T / Tp
            t_eval = t * scale
        t_eval = np.minimum(t_eval, T)
        t_eval[-1] = T
    else:
        t_eval = np.minimum(t, T)
    q = np.asarray(law(t_eval), dtype=float).reshape(-1)
    u = q if param == "u" else curve.u_of_s(q)
    u = np.clip(u, 0.0, curve.u_end)
    u[-1] = curve.u_end
    u = np.maximum.accumulate(u)  # forward progress only (guards rounding)
    poses = curve.pose(u)
    v, omega, lateral = arc_commands(poses, Ts)
    if commands == "tracking":
        v, omega, _ = track_arcs(poses, Ts)
    v_last = v_end * scale
    omega_last = v_last * float(curve.curvature(curve.u_end))
    v = np.concatenate([v, [v_last]])
    omega = np.concatenate([omega, [omega_last]])
    vr, vl = body_to_wheel_speeds(v, omega, robot.wheel_base_m)
    integ = integrate_arcs(poses[0], vr[:-1], vl[:-1], Ts, robot.wheel_base_m)
    prof = WheelProfile.from_commands(t, integ, v, omega, robot)
    info = {
        "time_scale": scale,
        "time_warp": warp,
        "motion_duration_s": T,
        "profile_duration_s": float(t[-1]),
        "samples": int(N + 1),
        "tracking_deviation_m": float(np.max(np.hypot(*(integ[:, :2] - poses[:, :2]).T))),
        "max_lateral_residual_m": float(np.max(np.abs(lateral))) if len(lateral) else 0.0,
        "final_position_error_m": float(np.hypot(*(integ[-1, :2] - curve(curve.u_end)))),
    }
    return prof, info


# ----------------------------------------------------------------------------- methods


def _robot(scenario: Scenario) -> Robot:
    if not isinstance(scenario, Scenario):
        raise ValueError(f"expected a Scenario, got {type(scenario).__name__}")
    return validate_robot(scenario.robot)


def _start_wheel_speeds(curve: Curve, v: float, D: float) -> tuple[float, float]:
    k = float(curve.curvature(0.0))
    vr, vl = body_to_wheel_speeds(v, v * k, D)
    return float(vr), float(vl)


def _smoothed(path_m, scenario, smoothing_m, smoothed, require_valid,
              clearance_target_m: float | None = None) -> SmoothedPath:
    if smoothed is not None:
        if not isinstance(smoothed, SmoothedPath):
            raise ValueError("smoothed must be a SmoothedPath from toolkit.timing.smooth_path")
        return smoothed
    target = RETIMING.clearance_target_m if clearance_target_m is None else clearance_target_m
    return smooth_path(path_m, scenario, smoothing_m=smoothing_m, clearance_target_m=target,
                       require_valid=require_valid)


@dataclass(frozen=True)
class RetimingSettings:
    """How a profile is re-timed until its executed motion keeps the clearance (lengths in m).

    ``clearance_target_m``: margin the smoothed curve keeps at first (2 mm: the drift of
    the arc commands at Ts = 0.2 s). When the executed arcs enter an obstacle's clearance
    by ``d``, the path is smoothed again with the margin ``margin + growth d + slack_m`` and
    re-timed, at most ``max_retimes`` times. ``goal_tol_m``: the executed motion must end
    this close to the goal. ``max_rows``: the largest profile (rows) made at all.
    """

    clearance_target_m: float = 2e-3
    growth: float = 1.5
    slack_m: float = 1e-3
    max_retimes: int = 4
    goal_tol_m: float = GOAL_TOL_M
    max_rows: int = 5_000_000


RETIMING = RetimingSettings()


def _ends_scenario(path_m, scenario: Scenario) -> Scenario:
    """``scenario`` with start and goal at the path's ends (a sub-path is certified to its end)."""
    p = np.asarray(path_m, dtype=float)
    return scenario.with_changes(start_m=(float(p[0, 0]), float(p[0, 1])), goal_m=(float(p[-1, 0]), float(p[-1, 1])))


def _guard_rows(length_m: float, robot: Robot) -> None:
    """Refuse up front a sample time that would need more than ``RETIMING.max_rows`` rows."""
    rows = length_m / robot.max_wheel_speed_mps / robot.sample_time_s
    if math.isfinite(length_m) and rows > RETIMING.max_rows:
        raise InputError(f"robot.sample_time: {robot.sample_time_s:g} s would need at least {rows:.3g} profile rows "
                         f"for this {length_m:.3g} m path (limit {RETIMING.max_rows:,}); use a larger sample time")


def _retimed(build: Callable, path_m, scenario: Scenario, smoothing_m: float, smoothed, require_valid: bool):
    """``build(smoothed_path, ends_scenario)`` until the executed motion keeps the clearance.

    The time law is planned on the smoothed curve, but the robot drives the arcs of the
    sampled wheel commands, which cut the curve's bends by about ``l^2 dkappa / 16`` (``l``
    the distance per sample). Each attempt's executed motion is certified exactly
    (``build`` passes ``scenario=ends`` to :func:`check_profile`); where it enters an
    obstacle's clearance the path is smoothed again with a larger margin and re-timed
    (:class:`RetimingSettings`). A curve given by the caller (``smoothed``) is not
    re-smoothed. The first ok attempt is returned with its executed certificate (or, if
    none is, the one that came closest: ``check.ok`` is False and ``check.reasons`` says
    why); ``info["retiming"]`` lists every attempt.
    """
    ends = _ends_scenario(path_m, scenario)
    target = RETIMING.clearance_target_m
    sm = _smoothed(path_m, scenario, smoothing_m, smoothed, require_valid, target)
    attempts, results = [], []
    commands = "average"
    while True:
        prof, chk, info = build(sm, ends, commands)
        results.append((prof, chk, info))
        attempts.append({"clearance_target_m": target, "commands": commands, "executed_valid": chk.executed_valid,
                         "executed_min_clearance_m": _finite_or_none(chk.executed_min_clearance_m),
                         "executed_goal_error_m": chk.executed_goal_error_m})
        if chk.executed_valid or len(attempts) > RETIMING.max_retimes:
            break
        deficit = -chk.executed_min_clearance_m
        if not deficit > 0:
            if commands == "tracking" or not chk.executed_goal_error_m > RETIMING.goal_tol_m:
                break
            commands = "tracking"  # the drift of the average commands misses the goal: close the loop
            continue
        if smoothed is not None:
            break
        target = target + RETIMING.growth * deficit + RETIMING.slack_m
        try:
            sm = smooth_path(path_m, scenario, smoothing_m=smoothing_m, clearance_target_m=target,
                             require_valid=require_valid)
        except (TimingError, ValueError) as exc:  # no certified smoothing with that margin, or a cusp
            attempts.append({"clearance_target_m": target, "failed": str(exc)})
            break
    # the last attempt when it is ok; else the one that came closest
    prof, chk, info = max(reversed(results), key=lambda r: (r[1].ok, bool(r[1].executed_valid), min(
        r[1].executed_min_clearance_m, RETIMING.goal_tol_m - r[1].executed_goal_error_m)))
    mc = certify_executed(prof, ends, goal_tol_m=RETIMING.goal_tol_m)
    info.update(executed=mc.to_dict(), retiming=attempts)
    return prof, chk, info


def _finite_or_none(x):
    return float(x) if x is not None and math.isfinite(x) else None


def _smooth_info(sm: SmoothedPath) -> dict:
    c = sm.certificate
    return {
        "timed_path_valid": sm.valid,
        "timed_path_min_clearance_m": None if c is None else c.min_clearance_m,
        "timed_path_reason": "" if c is None else c.reason,
        "timed_path_length_m": sm.length_m,
        "planned_length_m": sm.planned_length_m,
        "smoothing_m": sm.smoothing_m,
        "smoothing_offset_m": sm.offset_m,
        "smoothing_deviation_m": sm.max_deviation_m,
        "max_kink_deg": math.degrees(sm.max_kink_rad),
        "kappa_max_1pm": sm.curve.kappa_max,
        "smoothing_notes": list(sm.notes),
    }


#: Finest toppra grid the re-runs of :func:`profile_toppra` go to.
_MAX_GRIDPOINTS = 20_000


def profile_toppra(path_m, scenario: Scenario, *, v_start: float = 0.0, v_end: float = 0.0,
                   accel: bool = True, smoothing_m: float = 0.05, gridpoints: int | None = None,
                   margin: float = 1e-3, max_reruns: int = 5, smoothed: SmoothedPath | None = None,
                   require_valid: bool = True):
    """Time-optimal wheel profile along the (smoothed, certified) path with toppra.

    Wheel speed and (unless ``accel=False``) wheel acceleration limits of the scenario's
    robot. The exported profile is checked; if it breaches a limit (toppra enforces them
    at gridpoints only) toppra is re-run with the limits tightened by the measured
    overshoot and twice as many gridpoints, up to ``max_reruns`` times (``info["runs"]``);
    a profile still beyond a limit is returned with ``check.ok`` False. Defaults: one
    gridpoint per 7 mm of path (about 1000 on 7 m, ~20 ms), limits tightened by
    ``margin = 1e-3``. ``v_start``, ``v_end``: body speeds at the ends (m/s).

    What is certified is what the robot executes: the exact arcs of the sampled wheel
    commands (:func:`check_profile` with the scenario), re-timed with a larger smoothing
    margin or closed-loop commands until they keep the clearance and end within 1 cm of
    the path's end (see :func:`_retimed`); ``info["executed"]`` is the certificate and
    ``info["retiming"]`` the attempts. Where that fails (a sample time too long for the
    scene's gaps), ``check.ok`` is False and ``check.reasons`` says why.

    Returns ``(profile, check, info)``.
    """
    t0 = time.perf_counter()
    robot = _robot(scenario)
    _guard_rows(path_length(np.asarray(path_m, dtype=float)), robot)

    def build(sm, ends, commands):
        init = _start_wheel_speeds(sm.curve, float(v_start), robot.wheel_base_m)
        speed_scale = accel_scale = 1.0
        runs = []
        grid = default_gridpoints(sm.curve.u_end) if gridpoints is None else int(gridpoints)
        for attempt in range(int(max_reruns) + 1):
            law, tinfo = toppra_time_law(sm.curve, robot, v_start=v_start, v_end=v_end, accel=accel,
                                         gridpoints=grid, margin=margin, speed_scale=speed_scale,
                                         accel_scale=accel_scale)
            prof, sinfo = sample_time_law(sm.curve, law, law.duration, robot, param="u",
                                          v_end=tinfo["v_end_used_mps"], commands=commands)
            chk = check_profile(prof, robot, initial_wheel_speeds=init, scenario=ends,
                                goal_tol_m=RETIMING.goal_tol_m)
            runs.append({"speed_scale": speed_scale, "accel_scale": accel_scale, "gridpoints": grid,
                         "duration_s": law.duration,
                         "max_wheel_speed_mps": chk.max_wheel_speed_mps,
                         "max_wheel_accel_mps2": chk.max_wheel_accel_mps2})
            redo = False
            # closed-loop commands perturb the speeds beyond the law's: tighten with room
            extra = 1e-4 if commands == "average" else 1e-2
            if chk.speed_violations:
                speed_scale /= (chk.max_wheel_speed_mps / robot.max_wheel_speed_mps) * (1 + extra)
                redo = True
            if accel and chk.accel_violations:
                accel_scale /= (chk.max_wheel_accel_mps2 / robot.max_wheel_accel_mps2) * (1 + extra)
                redo = True
            if not redo:
                break
            # toppra keeps the limits at its gridpoints only: where the curvature changes
            # faster than their spacing (a 1 cm scene), a finer grid is what helps
            grid = min(_MAX_GRIDPOINTS, 2 * grid)
        info = {"method": "toppra", "duration_s": law.duration, "v_start_mps": float(v_start),
                "v_end_mps": float(v_end), **tinfo, **sinfo, **_smooth_info(sm), "runs": runs,
                "accel_limited": bool(accel)}
        return prof, chk, info

    prof, chk, info = _retimed(build, path_m, scenario, smoothing_m, smoothed, require_valid)
    info["wall_time_s"] = time.perf_counter() - t0
    return prof, chk, info


def profile_ruckig(path_m, scenario: Scenario, *, v_start: float = 0.0, a_start: float = 0.0,
                   v_end: float = 0.0, smoothing_m: float = 0.05, scheme: str = "piecewise",
                   share: float | None = None, smoothed: SmoothedPath | None = None,
                   require_valid: bool = True, limits: PathLimits | None = None):
    """Jerk-limited wheel profile: ruckig on the path progress s(t) (one degree of freedom).

    ``scheme="piecewise"`` (default): :func:`toolkit.timing.ruckig_piecewise`, speed caps that
    follow the local curvature, global path acceleration and jerk limits, ruckig speed
    changes between zones (``share`` default 0.4 of the wheel budgets for the
    curvature-derivative terms). ``scheme="global"``: one ruckig call from start to goal
    with the conservative global mapping of :func:`toolkit.timing.path_limits_from_wheels`
    (speed ``v_wheel / (1 + D kappa_max / 2)`` everywhere; ``share`` default 0.5), or
    ``limits`` if given; its duration is a multiple of the sample time (ruckig's discrete
    duration). Returns ``(profile, check, info)``.
    """
    t0 = time.perf_counter()
    robot = _robot(scenario)
    if scheme not in ("piecewise", "global"):
        raise ValueError(f"scheme must be 'piecewise' or 'global', got {scheme!r}")
    _guard_rows(path_length(np.asarray(path_m, dtype=float)), robot)

    def build(sm, ends, commands):
        curve = sm.curve
        extra: dict[str, Any] = {"scheme": scheme}
        if scheme == "global" or limits is not None:
            lim = path_limits_for_curve(curve, robot, 0.5 if share is None else share) if limits is None else limits
            motion = ruckig_move(0.0, float(v_start), float(a_start), curve.length_m, float(v_end), lim,
                                 dt=robot.sample_time_s)
            extra["scheme"] = "global"
        else:
            motion = ruckig_piecewise(curve, robot, v_start=v_start, a_start=a_start, v_end=v_end,
                                      share=0.4 if share is None else share)
            lim = motion.limits
            edges, caps, plateaus = motion.zones
            extra.update(zones=len(caps), zone_edges_m=edges.tolist(), zone_caps_mps=caps.tolist(),
                         zone_plateaus_mps=plateaus.tolist(), pieces=len(motion.pieces))
        prof, sinfo = sample_time_law(curve, motion, motion.duration_s, robot, param="s", v_end=float(v_end),
                                      commands=commands)
        init = _start_wheel_speeds(curve, float(v_start), robot.wheel_base_m)
        chk = check_profile(prof, robot, jerk=True, initial_wheel_speeds=init, scenario=ends,
                            goal_tol_m=RETIMING.goal_tol_m)
        info = {"method": "ruckig", "duration_s": motion.duration_s, "v_start_mps": float(v_start),
                "v_end_mps": float(v_end), "path_limits": asdict(lim), "ruckig_calc_time_s": motion.calc_time_s,
                **extra, **sinfo, **_smooth_info(sm)}
        return prof, chk, info

    prof, chk, info = _retimed(build, path_m, scenario, smoothing_m, smoothed, require_valid)
    info["wall_time_s"] = time.perf_counter() - t0
    return prof, chk, info


def profile_polyfit(path_m, scenario: Scenario, *, degree: int = 6, form: str = "y(x)",
                    time_law: str = "trapezoid", cruise_speed: float | None = None,
                    accel: float | None = None, endpoints: str = "pin", v_start: float = 0.0,
                    v_end: float = 0.0):
    """The paper's method (Eqs 24-31): polynomial fit of the path, a time law, wheel speeds.

    See :mod:`toolkit.reference` for the fit, the time law (erratum 5) and the corrected
    Eq 27 (erratum 4). The exported profile is sampled from the fitted curve with the
    same arc-consistent sampler as the other methods; the continuous Eqs 26-31 values at
    the sample times are in ``info["reference"]``. The fitted curve is certified
    (erratum 9): ``info["fit_collision_free"]`` and ``info["fit_message"]`` say whether it
    cuts an obstacle. Returns ``(profile, check, info)``.
    """
    from . import reference

    t0 = time.perf_counter()
    robot = _robot(scenario)
    _guard_rows(path_length(np.asarray(path_m, dtype=float)), robot)
    fit = reference.fit_reference(path_m, scenario, degree=degree, form=form, endpoints=endpoints)
    law = reference.reference_time_law(fit.curve, robot, time_law=time_law, cruise_speed=cruise_speed,
                                       accel=accel, v_start=v_start, v_end=v_end)
    # a constant-speed law starts and stops instantly: the robot is at rest before and after
    stop_speed = float(v_end) if time_law == "constant" else law.v1
    prof, sinfo = sample_time_law(fit.curve, law, law.duration_s, robot, param="s", v_end=stop_speed)
    init = _start_wheel_speeds(fit.curve, float(v_start) if time_law == "constant" else law.v0,
                               robot.wheel_base_m)
    ends = _ends_scenario(path_m, scenario)
    chk = check_profile(prof, robot, initial_wheel_speeds=init, scenario=ends, goal_tol_m=RETIMING.goal_tol_m)
    ref = reference.reference_velocities(fit.curve, law, np.minimum(prof.t_s, law.duration_s), robot)
    info = {"method": "polyfit", "duration_s": law.duration_s, "form": fit.form, "degree": fit.degree,
            "time_law": time_law, "cruise_speed_mps": law.v_cruise, "path_accel_mps2": law.a,
            "v_start_mps": law.v0, "v_end_mps": law.v1,
            **fit.report(), **sinfo, "reference": ref,
            "executed": certify_executed(prof, ends, goal_tol_m=RETIMING.goal_tol_m).to_dict(),
            "wall_time_s": time.perf_counter() - t0}
    return prof, chk, info


METHODS = {"toppra": profile_toppra, "ruckig": profile_ruckig, "polyfit": profile_polyfit}


def make_profile(path_m, scenario: Scenario, method: str = "toppra", **opts):
    """One entry point: ``(WheelProfile, ProfileCheck, info dict)`` for ``method`` in
    ``"toppra"``, ``"ruckig"``, ``"polyfit"``; ``opts`` go to :func:`profile_toppra`,
    :func:`profile_ruckig` or :func:`profile_polyfit`.

    ``info`` is JSON-ready (plain numbers, strings, lists) except
    ``info["reference"]`` of the polyfit method (numpy arrays); ``check.to_dict()`` is too.
    Common keys: ``method``, ``duration_s`` (motion), ``profile_duration_s`` (last row),
    ``tracking_deviation_m``, ``wall_time_s``; toppra and ruckig add the timed path's
    certificate (``timed_path_valid``, ``timed_path_min_clearance_m``) and smoothing
    figures, polyfit the fit report (``fit_collision_free``, ``fit_message``, ...).
    """
    try:
        fn = METHODS[method]
    except (KeyError, TypeError):
        raise InputError(f"method: must be one of {', '.join(METHODS)}, got {method!r}") from None
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    try:
        p = np.asarray(path_m, dtype=float)
    except (TypeError, ValueError):
        raise InputError("path_m: expected an (N >= 2, 2) array of numbers (m)") from None
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
        raise InputError(f"path_m: expected a finite (N >= 2, 2) array (m), got shape {p.shape}")
    return fn(p, scenario, **opts)


def write_profile_csv(profile: WheelProfile, path) -> None:
    """Write the profile CSV (docs/formats.md header) atomically; see :func:`toolkit.export.write_profile_csv`."""
    from .export import write_profile_csv as _w

    _w(profile, path)


def read_profile_csv(path) -> WheelProfile:
    """Read a profile CSV written by :func:`write_profile_csv`; see :func:`toolkit.export.read_profile_csv`."""
    from .export import read_profile_csv as _r

    return _r(path)
