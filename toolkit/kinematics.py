"""Differential-drive kinematics: the model of the paper's Eqs 2-4 and Eqs 28-31.

Conventions (docs/formats.md): SI units, pose ``(x, y, theta)`` with ``theta`` counter-clockwise
from +x, ``V_R`` / ``V_L`` the right / left wheel rim speeds (m/s), ``W_R`` / ``W_L`` the
wheel angular rates (rad/s), ``D`` the wheel base (m, distance between the wheels) and
``r`` the wheel radius (m).

Continuous model (Eqs 2-4 without the sample time)::

    x'     = (V_R + V_L) / 2 * cos(theta)
    y'     = (V_R + V_L) / 2 * sin(theta)
    theta' = (V_R - V_L) / D                      # erratum 1, see below

**Erratum 1.** The paper's Eq 4 writes ``theta' = (V_L - V_R) / D``. With ``theta``
counter-clockwise and ``V_R`` the right wheel, a faster right wheel turns the robot to the
left (counter-clockwise), so the standard and here implemented form is
``theta' = (V_R - V_L) / D``.

Two discrete integrators are offered for wheel speeds held constant over each sample:

* :func:`integrate_euler` -- the discrete Euler form of Eqs 2-4 (forward Euler by default:
  the heading at the start of the step moves the position; ``heading="end"`` uses the
  heading after the Eq 4 update, which is how the paper's Eqs 2-3 read literally, as
  they use ``theta(t)`` rather than ``theta(t-1)``). Its position error is first order in
  the step (about ``v Ts * omega Ts / 2`` per step).
* :func:`integrate_arcs` -- exact: with constant wheel speeds over a sample the robot
  drives an arc of a circle (or a straight line, or turns in place), and this integrator
  follows that arc without discretisation error.

The wheel-profile CSV is made consistent with :func:`integrate_arcs` (the exact
integrator): its wheel speeds over ``[t_k, t_k+1)`` take the pose of row ``k`` to the pose
of row ``k+1`` on an arc; :func:`toolkit.profile.check_profile` reports the re-integration
error of both integrators.

Eqs 28-31 (:func:`body_to_wheel_speeds`, :func:`wheel_speeds_to_rates`, ...)::

    V_R = (2 v + D omega) / 2        V_L = (2 v - D omega) / 2
    W_R = V_R / r                    W_L = V_L / r
"""
from __future__ import annotations

import math

import numpy as np

__all__ = [
    "body_to_wheel_speeds",
    "wheel_to_body_speeds",
    "wheel_speeds_to_rates",
    "wheel_rates_to_speeds",
    "body_to_wheel_rates",
    "wheel_rates_to_body",
    "pose_rates",
    "integrate_euler",
    "integrate_arcs",
    "arc_commands",
    "track_arcs",
    "unwrap_heading",
]


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _dt(dt) -> np.ndarray | float:
    d = np.asarray(dt, dtype=float)
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise ValueError(f"time step must be finite and > 0, got {dt!r}")
    return d


# ----------------------------------------------------------------------------- Eqs 28-31


def body_to_wheel_speeds(v, omega, wheel_base_m: float):
    """Eqs 28-29: body speed ``v`` (m/s) and yaw rate ``omega`` (rad/s) -> ``(V_R, V_L)`` (m/s).

    ``V_R = (2 v + D omega) / 2``, ``V_L = (2 v - D omega) / 2``. Arrays broadcast.
    """
    D = _positive(wheel_base_m, "wheel_base_m")
    v = np.asarray(v, dtype=float)
    omega = np.asarray(omega, dtype=float)
    return 0.5 * (2.0 * v + D * omega), 0.5 * (2.0 * v - D * omega)


def wheel_to_body_speeds(v_right, v_left, wheel_base_m: float):
    """Inverse of Eqs 28-29: ``(V_R, V_L)`` -> ``(v, omega)`` with ``omega = (V_R - V_L) / D``."""
    D = _positive(wheel_base_m, "wheel_base_m")
    vr = np.asarray(v_right, dtype=float)
    vl = np.asarray(v_left, dtype=float)
    return 0.5 * (vr + vl), (vr - vl) / D


def wheel_speeds_to_rates(v_right, v_left, wheel_radius_m: float):
    """Eqs 30-31: wheel rim speeds (m/s) -> wheel angular rates ``(W_R, W_L)`` (rad/s), ``W = V / r``."""
    r = _positive(wheel_radius_m, "wheel_radius_m")
    return np.asarray(v_right, dtype=float) / r, np.asarray(v_left, dtype=float) / r


def wheel_rates_to_speeds(w_right, w_left, wheel_radius_m: float):
    """Inverse of Eqs 30-31: ``(W_R, W_L)`` (rad/s) -> ``(V_R, V_L)`` (m/s), ``V = W r``."""
    r = _positive(wheel_radius_m, "wheel_radius_m")
    return np.asarray(w_right, dtype=float) * r, np.asarray(w_left, dtype=float) * r


def body_to_wheel_rates(v, omega, wheel_radius_m: float, wheel_base_m: float):
    """Eqs 28-31 in one: ``(v, omega)`` -> ``(W_R, W_L)`` = ``(2v +- D omega) / (2 r)``."""
    vr, vl = body_to_wheel_speeds(v, omega, wheel_base_m)
    return wheel_speeds_to_rates(vr, vl, wheel_radius_m)


def wheel_rates_to_body(w_right, w_left, wheel_radius_m: float, wheel_base_m: float):
    """Inverse of :func:`body_to_wheel_rates`: ``(W_R, W_L)`` -> ``(v, omega)``."""
    vr, vl = wheel_rates_to_speeds(w_right, w_left, wheel_radius_m)
    return wheel_to_body_speeds(vr, vl, wheel_base_m)


# ----------------------------------------------------------------------------- Eqs 2-4


def pose_rates(theta, v_right, v_left, wheel_base_m: float):
    """Continuous Eqs 2-4 (erratum 1 applied): ``(x', y', theta')`` for heading ``theta``.

    ``x' = (V_R + V_L)/2 cos(theta)``, ``y' = (V_R + V_L)/2 sin(theta)``,
    ``theta' = (V_R - V_L)/D`` (the paper's Eq 4 has the opposite sign; erratum 1).
    """
    v, omega = wheel_to_body_speeds(v_right, v_left, wheel_base_m)
    theta = np.asarray(theta, dtype=float)
    return v * np.cos(theta), v * np.sin(theta), omega


def _commands(pose0, v_right, v_left, dt, wheel_base_m):
    p0 = np.asarray(pose0, dtype=float).reshape(-1)
    if p0.shape != (3,) or not np.all(np.isfinite(p0)):
        raise ValueError(f"pose0 must be a finite (x, y, theta), got {pose0!r}")
    vr = np.atleast_1d(np.asarray(v_right, dtype=float))
    vl = np.atleast_1d(np.asarray(v_left, dtype=float))
    if vr.ndim != 1 or vr.shape != vl.shape:
        raise ValueError("v_right and v_left must be 1-D arrays of the same length")
    if not (np.all(np.isfinite(vr)) and np.all(np.isfinite(vl))):
        raise ValueError("wheel speeds must be finite")
    d = np.broadcast_to(_dt(dt), vr.shape)
    v, omega = wheel_to_body_speeds(vr, vl, wheel_base_m)
    return p0, v, omega, d


def integrate_euler(pose0, v_right, v_left, dt, wheel_base_m: float, heading: str = "start") -> np.ndarray:
    """Discrete Euler form of Eqs 2-4 (erratum 1 applied).

    Parameters
    ----------
    pose0 : (3,) initial pose ``(x, y, theta)``.
    v_right, v_left : (N,) wheel rim speeds (m/s) held over each step.
    dt : step (s), scalar or (N,).
    wheel_base_m : D (m).
    heading : ``"start"`` (forward Euler: ``x_k+1 = x_k + v_k dt cos(theta_k)``) or
        ``"end"`` (the paper's literal Eqs 2-3, which use ``theta(t)``, the heading after
        the Eq 4 update of the same step).

    Returns
    -------
    (N + 1, 3) poses, the first being ``pose0``. Heading is not wrapped.
    """
    p0, v, omega, d = _commands(pose0, v_right, v_left, dt, wheel_base_m)
    if heading not in ("start", "end"):
        raise ValueError(f"heading must be 'start' or 'end', got {heading!r}")
    theta = p0[2] + np.concatenate([[0.0], np.cumsum(omega * d)])
    th = theta[:-1] if heading == "start" else theta[1:]
    step = v * d
    x = p0[0] + np.concatenate([[0.0], np.cumsum(step * np.cos(th))])
    y = p0[1] + np.concatenate([[0.0], np.cumsum(step * np.sin(th))])
    return np.stack([x, y, theta], axis=1)


def _sinc_half(dtheta: np.ndarray) -> np.ndarray:
    """sin(a)/a with a = dtheta/2, accurate near 0."""
    a = 0.5 * np.asarray(dtheta, dtype=float)
    small = np.abs(a) < 1e-4
    safe = np.where(small, 1.0, a)
    return np.where(small, 1.0 - a * a / 6.0, np.sin(safe) / safe)


def integrate_arcs(pose0, v_right, v_left, dt, wheel_base_m: float) -> np.ndarray:
    """Exact integration of Eqs 2-4 (erratum 1 applied) for wheel speeds constant over each step.

    Over a step of length ``dt`` with constant ``v`` and ``omega`` the robot drives an arc:
    the heading changes by ``dtheta = omega dt`` and the position by the chord
    ``v dt sinc(dtheta/2) (cos(theta + dtheta/2), sin(theta + dtheta/2))``
    (a straight line when ``omega = 0``, a turn in place when ``v = 0``).

    Returns (N + 1, 3) poses, the first being ``pose0``. Heading is not wrapped.
    """
    p0, v, omega, d = _commands(pose0, v_right, v_left, dt, wheel_base_m)
    return _arcs_body(p0, v, omega, d)


def integrate_body_arcs(pose0, v_mps, omega_radps, dt_s) -> np.ndarray:
    """:func:`integrate_arcs` from body commands: ``v`` (m/s) and ``omega`` (rad/s) held
    over steps ``dt_s``; returns (N + 1, 3) poses, the first being ``pose0``."""
    p0 = np.asarray(pose0, dtype=float).reshape(3)
    v = np.atleast_1d(np.asarray(v_mps, dtype=float))
    return _arcs_body(p0, v, np.atleast_1d(np.asarray(omega_radps, dtype=float)),
                      np.broadcast_to(np.asarray(dt_s, dtype=float), v.shape))


def _arcs_body(p0: np.ndarray, v: np.ndarray, omega: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Exact arcs from body commands (see :func:`integrate_arcs`)."""
    dth = omega * d
    theta = p0[2] + np.concatenate([[0.0], np.cumsum(dth)])
    mid = theta[:-1] + 0.5 * dth
    chord = v * d * _sinc_half(dth)
    x = p0[0] + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = p0[1] + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return np.stack([x, y, theta], axis=1)


def unwrap_heading(theta) -> np.ndarray:
    """Headings made continuous (no 2 pi jumps), as :func:`numpy.unwrap`."""
    return np.unwrap(np.asarray(theta, dtype=float))


def arc_commands(poses, dt):
    """Constant ``(v, omega)`` per step that drive pose ``k`` to pose ``k+1`` on an arc.

    The heading change is matched exactly (``omega_k = (theta_k+1 - theta_k) / dt`` on the
    unwrapped headings); the arc length is the least-squares fit of the chord,
    ``l_k = (chord_k . u_k) / sinc(dtheta_k / 2)`` with ``u_k`` the unit vector at the mean
    heading ``theta_k + dtheta_k / 2``. Two poses sampled from a smooth path are connected
    exactly by an arc only up to a small lateral residual (third order in the step); the
    residual of each step is returned so that callers can report it.

    Parameters
    ----------
    poses : (N + 1, 3) poses ``(x, y, theta)``.
    dt : step (s), scalar or (N,).

    Returns
    -------
    v : (N,) m/s, omega : (N,) rad/s, lateral_residual : (N,) m.
    """
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise ValueError("poses must be an (N + 1 >= 2, 3) array")
    d = np.broadcast_to(_dt(dt), (len(p) - 1,))
    theta = unwrap_heading(p[:, 2])
    dth = np.diff(theta)
    mid = theta[:-1] + 0.5 * dth
    ux, uy = np.cos(mid), np.sin(mid)
    cx, cy = np.diff(p[:, 0]), np.diff(p[:, 1])
    along = cx * ux + cy * uy
    lateral = -cx * uy + cy * ux
    length = along / _sinc_half(dth)
    return length / d, dth / d, lateral


def track_arcs(poses, dt, beta: float = 0.5):
    """Arc commands that follow a sampled pose track with feedback on the reached pose.

    :func:`arc_commands` matches each step's heading change exactly, so its small lateral
    residuals add up along the track. Here each step starts from the pose actually
    reached (the exact-arc integration of the commands so far) and aims at the next
    reference pose with the blend ``(1 - beta) * heading arc + beta * position arc`` of
    two arcs: the one that matches the reference heading and the one that passes
    through the reference position. With ``e`` the heading error and ``y`` the lateral
    error (in step lengths) this feedback has poles 0 and ``1 - 2 beta``; ``beta = 0.5``
    is deadbeat: errors settle at about 2.5 times the per-step residual of
    :func:`arc_commands` (``beta = 1``, the position-only arc, oscillates; ``beta = 0``
    drifts like :func:`arc_commands`). The price is that the commands are no longer
    the interval averages of the reference motion: where the curvature changes within a
    step the correction perturbs the wheel speeds (by about 1 % on a tangent-arc path at
    Ts = 0.2 s). A step without displacement (turn in place, or standing) matches the
    heading.

    Parameters
    ----------
    poses : (N + 1, 3) reference poses ``(x, y, theta)`` at the sample times.
    dt : step (s), scalar or (N,).

    Returns
    -------
    v : (N,) m/s, omega : (N,) rad/s, reached : (N + 1, 3) poses the commands reach
    (exactly :func:`integrate_arcs` of the commands from ``poses[0]``).
    """
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise ValueError("poses must be an (N + 1 >= 2, 3) array")
    beta = float(beta)
    if not 0.0 <= beta <= 1.0:
        raise ValueError(f"beta must be in [0, 1], got {beta}")
    n = len(p) - 1
    d = np.broadcast_to(_dt(dt), (n,)).astype(float)
    theta_ref = unwrap_heading(p[:, 2])
    v = np.empty(n)
    omega = np.empty(n)
    x, y, th = float(p[0, 0]), float(p[0, 1]), float(theta_ref[0])
    scale = max(1.0, float(np.max(np.abs(p[:, :2]))))
    for k in range(n):
        cx, cy = p[k + 1, 0] - x, p[k + 1, 1] - y
        d_head = theta_ref[k + 1] - th
        chord = math.hypot(cx, cy)
        if chord > 1e-12 * scale:
            phi = math.atan2(cy, cx)
            d_pos = 2.0 * ((phi - th + math.pi) % (2.0 * math.pi) - math.pi)
            # a chord pointing backwards means the reference reverses: keep the heading arc
            dth = (1.0 - beta) * d_head + beta * d_pos if abs(d_pos - d_head) < math.pi else d_head
        else:
            dth = d_head
        mid = th + 0.5 * dth
        a = 0.5 * dth
        sinc = 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a
        length = (cx * math.cos(mid) + cy * math.sin(mid)) / sinc
        v[k] = length / d[k]
        omega[k] = dth / d[k]
        step = length * sinc
        x += step * math.cos(mid)
        y += step * math.sin(mid)
        th += dth
    return v, omega, _arcs_body(np.array([p[0, 0], p[0, 1], theta_ref[0]]), v, omega, d)
