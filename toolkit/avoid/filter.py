"""Wheel commands: the one-sample deadbeat arc to a reference pose, the speed and acceleration
clip, and the jerk-limited wheel filter (ruckig's velocity interface, one long-lived
generator updated every cycle)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SolveError
from ..scenario import Robot

__all__ = ["WheelJerkFilter", "deadbeat_command", "arc_step", "step_command", "rest_reachable", "jerk_target", "parked"]


#: the goal stop is planned within this fraction below the acceleration and jerk limits first (1)
DOCK_HEADROOM = 0.15


def _positive(value, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class WheelJerkFilter:
    """Jerk-limited filter for wheel-speed commands: ruckig's velocity interface, one DOF per
    wheel (``(V_R, V_L)``), stepped at the sample time.

    :meth:`step` takes the current wheel speeds ``v`` (m/s) and accelerations ``a`` (m/s^2)
    and a target (m/s, e.g. the deadbeat command of the simulator) and returns the state
    ``dt`` later on ruckig's trajectory towards the target (reached with zero
    acceleration). ``synchronization="time"`` (default): both wheels reach their targets
    at the same time (ruckig's ``Synchronization.Time``), so during a transient the wheel
    speeds keep close to the commanded arc (the curvature); ``"none"``: each wheel on its
    own time-optimal profile (each as soon as it can, but the arc is bent on the way).
    The limits used are the given ones times ``1 - safety``.

    Why the sampled speeds pass :func:`toolkit.profile.check_profile` (speed, first and
    second differences over ``dt``): the outputs are the samples ``w(t_k)`` of ONE
    continuous trajectory (each step starts from the state the previous one ended in),
    with ``|w''| <= a_lim`` and ``|w'''| <= j_lim`` between samples. So
    ``|w(t+dt) - w(t)| <= a_lim dt`` and, since ``w'`` is ``j_lim``-Lipschitz,
    ``|w(t+dt) - 2 w(t) + w(t-dt)| = |int_0^dt (w'(t+s) - w'(t-dt+s)) ds| <= j_lim dt^2``.
    From rest (``v = a = 0``, at rest before too) the first second difference is covered as
    well. The speed bound needs care, as ruckig's velocity interface ignores
    ``max_velocity``: with the *committed speed* ``c = v + a |a| / (2 j)`` (where the speed
    ends if the acceleration is brought to zero at full jerk), ruckig's velocity profiles
    (jerk ``+-j``, then constant acceleration, then jerk ``-+j`` down to zero acceleration:
    time-optimal, or stretched for time synchronisation) move ``c`` monotonically from
    ``c_0`` to ``v_t`` (constant while the acceleration is ramped towards zero at full
    jerk) and have their speed extremes where the acceleration is zero, so ``v`` stays
    between ``min(v_0, c_0, v_t)`` and ``max(v_0, c_0, v_t)``. Targets are clipped to
    ``+-v_lim``, so a state with ``|v|, |c| <= v_lim`` (:meth:`admissible`; rest is) stays
    admissible and every sample is within ``v_lim``. Ruckig's rounding (about 1e-12) is
    far inside the ``safety`` margin (1e-9 relative) plus the check's ``rtol`` (1e-9).

    Parameters: ``v_max`` (m/s), ``a_max`` (m/s^2), ``j_max`` (m/s^3): wheel limits;
    ``dt`` (s): the step; ``safety``: relative tightening of the limits;
    ``synchronization``: ``"time"`` or ``"none"``.
    """

    v_max: float
    a_max: float
    j_max: float
    dt: float
    safety: float = 1e-9
    synchronization: str = "time"

    def __post_init__(self):
        for name in ("v_max", "a_max", "j_max", "dt"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        s = float(self.safety)
        if not (math.isfinite(s) and 0.0 <= s < 0.5):
            raise InputError(f"safety must be in [0, 0.5), got {self.safety!r}")
        object.__setattr__(self, "safety", s)
        if self.synchronization not in ("time", "none"):
            raise InputError(f"synchronization must be 'time' or 'none', got {self.synchronization!r}")
        # one long-lived ruckig generator for both wheels, updated every cycle (ruckig's
        # examples): the trajectory from the given state, sampled ``dt`` later
        from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization

        v_lim, a_lim, j_lim = self.limits
        inp = InputParameter(2)
        inp.control_interface = ControlInterface.Velocity
        inp.synchronization = Synchronization.Time if self.synchronization == "time" else Synchronization.No
        inp.max_velocity = [v_lim] * 2  # not used by the velocity interface (see the class docstring)
        inp.max_acceleration = [a_lim] * 2
        inp.max_jerk = [j_lim] * 2
        inp.target_acceleration = [0.0] * 2
        object.__setattr__(self, "_generator", Ruckig(2, self.dt))
        object.__setattr__(self, "_input", inp)
        object.__setattr__(self, "_output", OutputParameter(2))
        object.__setattr__(self, "_accepted", (Result.Working, Result.Finished))
        # the stop at the goal: the position interface, to rest after given wheel distances,
        # planned within DOCK_HEADROOM of the acceleration and jerk limits and, if that cannot
        # stop in the distance, within the full limits (a stop planned at the limits rides the
        # braking boundary and the next sample's replan, on a slightly moved arc, falls off it)
        docks = []
        for f in (1.0 - DOCK_HEADROOM, 1.0):
            dock = InputParameter(2)
            dock.synchronization = Synchronization.Phase  # constant wheel-speed ratio (one arc) where it can
            dock.max_velocity = [v_lim] * 2
            dock.max_acceleration = [a_lim * f] * 2
            dock.max_jerk = [j_lim * f] * 2
            dock.target_velocity = [0.0] * 2
            dock.target_acceleration = [0.0] * 2
            docks.append(dock)
        object.__setattr__(self, "_dock_generator", Ruckig(2, self.dt))
        object.__setattr__(self, "_dock_inputs", tuple(docks))
        object.__setattr__(self, "_dock_output", OutputParameter(2))

    @classmethod
    def for_robot(cls, robot: Robot, safety: float = 1e-9, synchronization: str = "time") -> "WheelJerkFilter":
        """The filter with ``robot``'s wheel speed, acceleration and jerk limits and sample time."""
        return cls(robot.max_wheel_speed_mps, robot.max_wheel_accel_mps2, robot.max_wheel_jerk_mps3,
                   robot.sample_time_s, safety, synchronization)

    @property
    def limits(self) -> tuple[float, float, float]:
        """``(v_lim, a_lim, j_lim)``: the limits tightened by ``safety`` (m/s, m/s^2, m/s^3)."""
        f = 1.0 - self.safety
        return self.v_max * f, self.a_max * f, self.j_max * f

    def committed_speed(self, v, a) -> np.ndarray:
        """Speed (m/s) reached when the acceleration ``a`` is brought to zero at full jerk."""
        a = np.asarray(a, dtype=float)
        return np.asarray(v, dtype=float) + a * np.abs(a) / (2.0 * self.limits[2])

    def admissible(self, v, a, rtol: float = 1e-6) -> bool:
        """True if the state ``(v, a)`` can be driven without exceeding the limits (see above)."""
        v_lim, a_lim, _ = self.limits
        v = np.asarray(v, dtype=float)
        a = np.asarray(a, dtype=float)
        tol = 1.0 + rtol
        return bool(np.all(np.abs(v) <= v_lim * tol) and np.all(np.abs(a) <= a_lim * tol)
                    and np.all(np.abs(self.committed_speed(v, a)) <= v_lim * tol))

    def step(self, v, a, target) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Wheel speeds (m/s) and accelerations (m/s^2) ``dt`` later: ``(v_next, a_next)``.

        ``v``, ``a``, ``target``: one value per wheel (m/s, m/s^2, m/s). The target is
        clipped to the speed limit; a state that is not :meth:`admissible` is a ValueError.
        """
        v = np.asarray(v, dtype=float).reshape(-1)
        a = np.asarray(a, dtype=float).reshape(-1)
        vt = np.asarray(target, dtype=float).reshape(-1)
        n = len(v)
        if n != 2 or len(a) != n or len(vt) != n:
            raise InputError(f"v, a and target need one value per wheel (2), got {len(v)}, {len(a)}, {len(vt)}")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(a)) and np.all(np.isfinite(vt))):
            raise InputError("v, a and target must be finite")
        if not self.admissible(v, a):
            raise InputError(f"state v={v.tolist()} m/s, a={a.tolist()} m/s^2 cannot be held within the "
                             f"limits (|v|, |v + a|a|/(2 j)| <= {self.limits[0]:.6g}, |a| <= {self.limits[1]:.6g})")
        v_lim, a_lim, _ = self.limits
        inp, out = self._input, self._output
        inp.current_position = [0.0] * n
        inp.current_velocity = v.tolist()
        inp.current_acceleration = np.clip(a, -a_lim, a_lim).tolist()
        inp.target_velocity = np.clip(vt, -v_lim, v_lim).tolist()
        try:
            res = self._generator.update(inp, out)
        except Exception as exc:  # ruckig raises RuckigError on invalid input
            raise SolveError(f"ruckig failed: {exc}") from None
        if res not in self._accepted:
            raise SolveError(f"ruckig failed: {res}")
        return tuple(float(x) for x in out.new_velocity), tuple(float(x) for x in out.new_acceleration)

    def braking_distances(self, v, a) -> np.ndarray:
        """Distance (m) each wheel still travels if braked to rest now, time-optimally
        within the limits (signed, like its speed)."""
        v = np.asarray(v, dtype=float).reshape(2)
        a = np.asarray(a, dtype=float).reshape(2)
        if not self.admissible(v, a):
            return np.full(2, np.inf)
        _, a_lim, _ = self.limits
        inp, out = self._input, self._output
        inp.current_position = [0.0, 0.0]
        inp.current_velocity = v.tolist()
        inp.current_acceleration = np.clip(a, -a_lim, a_lim).tolist()
        inp.target_velocity = [0.0, 0.0]
        self._generator.update(inp, out)
        traj = out.trajectory
        return np.asarray(traj.at_time(traj.duration)[0], dtype=float)

    def dock(self, v, a, distances_m):
        """Wheel speeds and accelerations ``dt`` later on the jerk-limited trajectory that
        brings each wheel to rest after ``distances_m`` (m) more, or None if that needs a
        wheel to reverse (its speed would change sign: too fast to stop in the distance, or
        a distance against its motion; from rest either sign is a move, e.g. a turn on the
        spot). The limits hold as for :meth:`step`."""
        v = np.asarray(v, dtype=float).reshape(2)
        a = np.asarray(a, dtype=float).reshape(2)
        d = np.asarray(distances_m, dtype=float).reshape(2)
        if not (np.all(np.isfinite(d)) and self.admissible(v, a)) or np.any(d * np.where(np.abs(v) > 1e-9, np.sign(v), 0.0) < 0):
            return None
        _, a_lim, _ = self.limits
        out = self._dock_output
        sgn = np.sign(d)
        for inp in self._dock_inputs:
            inp.current_position = [0.0, 0.0]
            inp.current_velocity = v.tolist()
            inp.current_acceleration = np.clip(a, -a_lim, a_lim).tolist()
            inp.target_position = d.tolist()
            try:
                res = self._dock_generator.update(inp, out)
            except Exception:  # an input ruckig refuses: no docking, the caller stops otherwise
                continue
            if res not in self._accepted:
                continue
            # a wheel that would reverse on the way (sampled finely; the profile has few phases)
            traj = out.trajectory
            ts = np.linspace(0.0, traj.duration, 64)
            vs = np.array([traj.at_time(float(t))[1] for t in ts])
            if np.any(vs * sgn[None, :] < -1e-9):
                continue
            now = tuple(float(x) for x in out.new_velocity), tuple(float(x) for x in out.new_acceleration)
            if not self.admissible(*now):  # from a state at the edge ruckig can overshoot the speed limit
                continue
            return now
        return None


def deadbeat_command(pose: np.ndarray, ref: np.ndarray, robot: Robot) -> tuple[float, float]:
    """Constant wheel speeds ``(V_R, V_L)`` (m/s) that take ``pose`` to the reference pose in
    one sample on one arc (deadbeat), unclipped: one step of
    :func:`toolkit.kinematics.track_arcs` (``beta = 0.5``) in scalar arithmetic (it runs
    every sample and in every prediction of the executed motion)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    # heading reference continuous with the actual heading
    th_ref = th + (float(ref[2]) - th + math.pi) % (2 * math.pi) - math.pi
    cx, cy = float(ref[0]) - x, float(ref[1]) - y
    d_head = th_ref - th
    chord = math.hypot(cx, cy)
    if chord > 1e-12 * max(1.0, abs(x), abs(y), abs(float(ref[0])), abs(float(ref[1]))):
        d_pos = 2.0 * ((math.atan2(cy, cx) - th + math.pi) % (2.0 * math.pi) - math.pi)
        # a chord pointing backwards means the reference reverses: keep the heading arc
        dth = 0.5 * d_head + 0.5 * d_pos if abs(d_pos - d_head) < math.pi else d_head
    else:
        dth = d_head
    mid = th + 0.5 * dth
    a = 0.5 * dth
    sinc = 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a
    Ts = robot.sample_time_s
    v = (cx * math.cos(mid) + cy * math.sin(mid)) / sinc / Ts
    w = dth / Ts
    half = 0.5 * robot.wheel_base_m * w
    return v + half, v - half


def arc_step(pose, vr: float, vl: float, dt_s: float, wheel_base_m: float) -> np.ndarray:
    """The pose ``dt_s`` later on the exact arc of constant wheel speeds ``vr``, ``vl`` (m/s):
    :func:`toolkit.kinematics.integrate_arcs` for one step in scalar arithmetic (equal to
    rounding), for the prediction of the executed motion."""
    v = 0.5 * (vr + vl)
    dth = (vr - vl) / wheel_base_m * dt_s
    a = 0.5 * dth
    sinc = 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a
    mid = float(pose[2]) + a
    chord = v * dt_s * sinc
    return np.array([float(pose[0]) + chord * math.cos(mid), float(pose[1]) + chord * math.sin(mid),
                     float(pose[2]) + dth])


def step_command(pose: np.ndarray, ref: np.ndarray, prev: tuple[float, float], robot: Robot):
    """One-step arc command from ``pose`` to the reference pose, clipped to the wheel speed
    limit and to the acceleration limit relative to the previous command."""
    Ts = robot.sample_time_s
    vr, vl = deadbeat_command(pose, ref, robot)
    vmax = robot.max_wheel_speed_mps * (1 - 1e-9)
    dmax = robot.max_wheel_accel_mps2 * Ts * (1 - 1e-9)
    out = []
    for val, p in ((float(vr), prev[0]), (float(vl), prev[1])):
        val = min(max(val, p - dmax), p + dmax)
        out.append(min(max(val, -vmax), vmax))
    return out[0], out[1], bool(abs(out[0] - float(vr)) > 1e-12 or abs(out[1] - float(vl)) > 1e-12)


def rest_reachable(prev: tuple[float, float], prev2: tuple[float, float], robot: Robot, jerk: bool) -> bool:
    """True if an at-rest row can follow the last command ``prev`` (the one before it:
    ``prev2``; m/s) within the limits of :func:`toolkit.profile.check_profile`: the speed
    step ``|prev| <= a Ts`` and, with ``jerk``, the second difference
    ``|0 - 2 prev + prev2| = |prev + (prev - prev2)| <= j Ts^2`` (a small speed AND a small
    acceleration)."""
    Ts = robot.sample_time_s
    ok = max(abs(prev[0]), abs(prev[1])) <= robot.max_wheel_accel_mps2 * Ts * (1 - 1e-9)
    if jerk:
        ok = ok and max(abs(prev2[0] - 2.0 * prev[0]), abs(prev2[1] - 2.0 * prev[1])) \
            <= robot.max_wheel_jerk_mps3 * Ts * Ts * (1 - 1e-9)
    return ok


def jerk_target(pose: np.ndarray, ref_now: np.ndarray, ref: np.ndarray, robot: Robot,
                 gain: float) -> tuple[float, float]:
    """Target wheel speeds (m/s) for the jerk-limited filter.

    ``ff + gain (deadbeat - ff)``: ``ff`` is the plan's own one-step arc (from the plan's
    pose at ``t_k``, ``ref_now``, to ``ref`` at ``t_k+1``), ``deadbeat`` the arc from the
    actual pose to ``ref``; ``gain = 1`` is the deadbeat command. The filter lags a step
    change by about a sample, and deadbeat feedback through a one-sample lag has its
    error poles on the unit circle (``e_k+1 = e_k - e_k-1``): it rings, and with the
    filter's rate limits it locks into a limit cycle. With ``gain < 1`` the poles are
    ``|z| = sqrt(gain)`` through a full sample of lag and ``1 - gain`` without lag. A
    target above the speed limit is scaled down on both wheels together, which keeps the
    arc's curvature (clipping each wheel alone would straighten it).
    """
    vr, vl = deadbeat_command(pose, ref, robot)
    if gain != 1.0:
        fr, fl = deadbeat_command(np.asarray(ref_now, dtype=float), ref, robot)
        vr, vl = fr + gain * (vr - fr), fl + gain * (vl - fl)
    big = max(abs(vr), abs(vl))
    lim = robot.max_wheel_speed_mps * (1 - 1e-9)
    if big > lim:
        vr, vl = vr * lim / big, vl * lim / big
    return vr, vl


def parked(pose, ref, tol_m: float = 0.05, tol_rad: float = 0.3) -> bool:
    """The robot is within ``tol_m`` and ``tol_rad`` of a rest pose ``ref``."""
    dth = (ref[2] - pose[2] + math.pi) % (2 * math.pi) - math.pi
    return bool(math.hypot(ref[0] - pose[0], ref[1] - pose[1]) < tol_m and abs(dth) < tol_rad)
