"""Moving obstacles: safety monitor (Eqs 5-6), avoidance decision and the closed-loop simulator.

The paper's Section III.A in four stages, each a plain function over small objects:

* **Obstacles** move by the corrected Eqs 7-8 (erratum 2: ``x_obs += V_obs cos(theta_obs) Ts``,
  ``y_obs += V_obs sin(theta_obs) Ts``), i.e. exact constant-velocity motion sampled at the
  sample time, or along a timed track (obstacles that turn or stop), both given by
  :meth:`toolkit.scenario.MovingObstacle.position`. Any number of obstacles.
* **Monitor** (Eqs 5-6, :func:`predict_clearance`): at each sample time ``t_k`` it takes the
  robot's *planned* trajectory over a horizon (default 6 s; at most ``SETTLE_S`` = 2 s past
  the plan's arrival, the robot standing at the goal) and each obstacle's predicted
  motion, and computes the closest centre-to-centre distance (Eq 5, continuous between
  prediction samples); it triggers when that would fall below the safety distance ``N``
  (Eq 6). The prediction is constant velocity from the obstacle's present state only:
  position observed at ``t_k``, velocity the backward difference of the positions observed
  at ``t_k`` and ``t_{k-1}`` (at ``t_0`` the given initial velocity), so a timed track's
  future turns are never seen before they happen.
* **Avoidance** (:func:`decide`): the paper's first method, *velocity rescaling* (keep the
  path, change the timing: a QP in the time-warp slowness, :mod:`toolkit.rescale`; the
  robot passes each conflict zone before the obstacle reaches it, ``speed_up``, or after
  it has left, ``slow_down``), and its second, *local re-optimisation* (a CasADi/IPOPT NLP
  over a window of the path in space and time that rejoins the original path,
  :mod:`toolkit.replan`, ``replan``). ``strategy="auto"`` evaluates both and takes the
  feasible option with the smallest time loss (and says why in the event); ``"rescale"`` /
  ``"replan"`` use one method (``replan`` may start its NLP from a re-timed plan, but
  always adopts the NLP's answer); ``"none"`` drives the nominal profile (the baseline).
  An option is feasible only if the new plan keeps ``N + margin_m/2`` against the
  prediction over the window and 2 s beyond it, within the wheel limits (and, for a
  re-optimised window, certified against the static obstacles).
* **Evasive manoeuvres** (beyond the paper; ``auto`` and ``replan``): when neither method
  keeps N (typically an obstacle coming head-on where the path hugs a static obstacle or
  runs through a passage), the NLP drives the robot, reversing if need be, to a *refuge*
  off the path (to a side, diagonally back, or back along the way it came), where it holds
  until returning to the path keeps N; the return is the NLP again, from the refuge to the
  plan held before, solved anytime over successive samples (:mod:`toolkit.replan`,
  ``evade_options`` / ``resume_option``; events ``"mode": "evade"`` and ``"trigger":
  "resume"``). To keep each decision within the sample time, the manoeuvres join a decision
  only if the window NLP used few iterations; otherwise they are the next sample's decision.
* **No feasible option**: the usable plan predicted closest to N (re-timed, re-optimised or
  evasive, each passing every check but the clearance) is adopted as a *best effort* if it
  beats the current plan by 2 cm (``"best_effort": true``), otherwise the robot keeps its
  plan; it retries (every ``retry_s``, backing off), and the event log and the summary say
  that the safety distance will be / was breached, and by how much: nothing is hidden.
* **Improvement**: with ``auto`` and ``replan``, a plan that keeps N but arrives late is
  re-optimised again now and then to win time back (``"trigger": "improve"``).
* **Simulator** (:func:`run_avoidance`): steps at the robot's sample time ``Ts``. The
  nominal profile is toppra's time-optimal law along the smoothed, certified path
  (:func:`toolkit.timing.smooth_path`) at a *cruise fraction* (default 0.7) of the wheel
  speed and acceleration limits, which leaves headroom to speed up. Each step sends the
  constant wheel speeds that take the robot from its actual pose to the plan's pose at
  ``t_{k+1}`` on one arc (:func:`toolkit.kinematics.track_arcs`, one step: deadbeat feedback
  on the reached pose), clipped to the wheel speed and acceleration limits (or, with
  ``jerk_limited``, passed through ruckig's jerk-limited filter
  :class:`toolkit.timing.WheelJerkFilter`, aimed at the plan's own step plus half the
  deadbeat correction, see :func:`run_avoidance`), and the pose
  is integrated with the exact-arc model (:func:`toolkit.kinematics.integrate_arcs`, Eqs
  2-4 with erratum 1). Obstacles follow their true motion. A decision taken at ``t_k``
  (from the observations at ``t_k``) applies from ``t_{k+1}``: the command over
  ``[t_k, t_{k+1})`` was already sent, so a solve only has to finish within ``Ts``.

Output: :class:`AvoidanceRun`, with the executed run as a :class:`toolkit.profile.WheelProfile`
(DESIGN.md CSV columns, start to goal, checked with :func:`toolkit.profile.check_profile`)
and a JSON-ready ``summary`` with the DESIGN.md fields (``strategy``, ``events``,
``min_distance_m``, ``safety_kept``, ``duration_s``, ``nominal_duration_s``) and extras.

Contact
-------
``N`` is a centre-to-centre distance (Eq 5). Physical *contact* is reported separately: the
centre distance falls below ``robot radius + obstacle radius + clearance``, with the robot
radius ``D/2 + 0.025 m`` by default (half the wheel base plus half a wheel width; 0.22 m
for the paper's robot) and the scenario's clearance as the extra margin.

Plans
-----
Every plan the robot follows is a :class:`Trajectory`: poses and body speeds on a fine time
grid (``h = Ts / 5``, aligned with the sample times). Rescaling is a *time warp* of the
current plan (``t(tau)`` with slowness ``w = dt/dtau``, so on the nominal path ``u = 1/sdot
= w / sdot_plan``); re-optimisation replaces a window of it by the NLP's wheel commands
(which the exact-arc integrator reproduces exactly) and continues with the rest of the
plan, shifted in time.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .kinematics import body_to_wheel_speeds, integrate_arcs, track_arcs
from .scenario import MovingObstacle, Robot, Scenario

__all__ = [
    "STRATEGIES",
    "ACTIONS",
    "Trajectory",
    "Observation",
    "Option",
    "AvoidanceRun",
    "nominal_trajectory",
    "observe",
    "predict_clearance",
    "decide",
    "run_avoidance",
    "robot_radius",
    "contact_distance",
    "random_encounter",
]

STRATEGIES = ("auto", "rescale", "replan", "none")
ACTIONS = ("speed_up", "slow_down", "replan", "none")
#: fine plan grid: sub-steps per sample time
SUBSTEPS = 5


# ----------------------------------------------------------------------------- trajectories


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A planned motion on the fine grid ``t_j = t0 + j h`` (``t0`` a multiple of ``h``).

    ``x, y, theta`` (unwrapped), body speed ``v`` and yaw rate ``omega`` at the grid
    times; ``t_end``: the motion ends (at rest at the last pose) at this time, after which
    the robot holds the last pose. ``kind`` says where the plan came from.
    """

    t0: float
    h: float
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    t_end: float
    wheel_base_m: float
    kind: str = "nominal"

    def __post_init__(self):
        for name in ("x", "y", "theta", "v", "omega"):
            a = np.asarray(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def __len__(self) -> int:
        return len(self.x)

    @property
    def t(self) -> np.ndarray:
        return self.t0 + self.h * np.arange(len(self.x))

    @property
    def t_last(self) -> float:
        return self.t0 + self.h * (len(self.x) - 1)

    def wheel_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(V_R, V_L)`` on the grid (Eqs 28-29)."""
        return body_to_wheel_speeds(self.v, self.omega, self.wheel_base_m)

    def sample(self, t) -> np.ndarray:
        """``(M, 5)`` rows ``x, y, theta, v, omega`` at times ``t`` (cubic Hermite positions
        with the velocity vectors, linear heading and speeds; held before ``t0`` and after
        the last sample)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        n = len(self.x)
        f = np.clip((tt - self.t0) / self.h, 0.0, n - 1.0)
        j = np.minimum(np.floor(f).astype(int), max(n - 2, 0))
        s = f - j
        if n == 1:
            return np.column_stack([np.full_like(tt, self.x[0]), np.full_like(tt, self.y[0]),
                                    np.full_like(tt, self.theta[0]), np.zeros_like(tt), np.zeros_like(tt)])
        j1 = j + 1
        h00 = (1 + 2 * s) * (1 - s) ** 2
        h10 = s * (1 - s) ** 2
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        c0, s0 = np.cos(self.theta[j]), np.sin(self.theta[j])
        c1, s1 = np.cos(self.theta[j1]), np.sin(self.theta[j1])
        hv0, hv1 = self.h * self.v[j], self.h * self.v[j1]
        x = h00 * self.x[j] + h10 * hv0 * c0 + h01 * self.x[j1] + h11 * hv1 * c1
        y = h00 * self.y[j] + h10 * hv0 * s0 + h01 * self.y[j1] + h11 * hv1 * s1
        th = self.theta[j] + s * (self.theta[j1] - self.theta[j])
        v = self.v[j] + s * (self.v[j1] - self.v[j])
        w = self.omega[j] + s * (self.omega[j1] - self.omega[j])
        after = tt > self.t_end + 1e-12
        v = np.where(after, 0.0, v)
        w = np.where(after, 0.0, w)
        return np.column_stack([x, y, th, v, w])

    def xy_on_grid(self, t_start: float, t_stop: float) -> tuple[np.ndarray, np.ndarray]:
        """Grid times in ``[t_start, t_stop]`` (``t_start`` on the grid) and the positions
        there (held at the last pose beyond the end)."""
        n = int(round((t_stop - t_start) / self.h)) + 1
        t = t_start + self.h * np.arange(max(n, 1))
        j = np.rint((t - self.t0) / self.h).astype(int)
        j = np.clip(j, 0, len(self.x) - 1)
        return t, np.column_stack([self.x[j], self.y[j]])

    def polyline(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])


def _grid_time(t: float, h: float) -> float:
    return round(t / h) * h


def nominal_trajectory(path_m, scenario: Scenario, cruise_fraction: float = 0.7, *,
                       smoothed=None) -> tuple[Trajectory, Any, dict]:
    """The nominal plan: toppra's time-optimal law along the smoothed, certified path at
    ``cruise_fraction`` of the wheel speed and acceleration limits.

    Returns ``(trajectory, nominal_profile, info)``: the fine-grid :class:`Trajectory`, the
    nominal :class:`toolkit.profile.WheelProfile` at the sample time (the profile the robot
    would execute without moving obstacles) and a dict (durations, smoothing figures).
    """
    from .profile import sample_time_law
    from .timing import smooth_path, toppra_time_law, validate_robot

    robot = validate_robot(scenario.robot)
    f = float(cruise_fraction)
    if not (0.05 <= f <= 1.0):
        raise ValueError(f"cruise_fraction must be in [0.05, 1], got {cruise_fraction!r}")
    sm = smooth_path(path_m, scenario) if smoothed is None else smoothed
    cruise = replace(robot, max_wheel_speed_mps=f * robot.max_wheel_speed_mps,
                     max_wheel_accel_mps2=f * robot.max_wheel_accel_mps2)
    law, tinfo = toppra_time_law(sm.curve, cruise)
    T = law.duration
    prof, sinfo = sample_time_law(sm.curve, law, T, robot, param="u")
    Ts = robot.sample_time_s
    h = Ts / SUBSTEPS
    n = int(math.ceil(T / h - 1e-9)) + 1
    t = h * np.arange(n)
    u, ud, _ = law.state(t)
    c = sm.curve
    pose = c.pose(u)
    d1 = c(u, 1)
    sdot = np.hypot(d1[:, 0], d1[:, 1]) * ud
    sdot[t >= T] = 0.0
    omega = c.curvature(u) * sdot
    traj = Trajectory(0.0, h, pose[:, 0], pose[:, 1], np.unwrap(pose[:, 2]), sdot, omega, T,
                      robot.wheel_base_m, "nominal")
    info = {"motion_duration_s": T, "nominal_duration_s": prof.duration_s, "timed_path_length_m": c.length_m,
            "timed_path_valid": sm.valid, "cruise_fraction": f,
            "timed_path_min_clearance_m": None if sm.certificate is None else sm.certificate.min_clearance_m,
            "tracking_deviation_m": sinfo["tracking_deviation_m"], "smoothed": sm}
    return traj, prof, info


# ----------------------------------------------------------------------------- monitor


@dataclass(frozen=True)
class Observation:
    """What the robot knows of the moving obstacles at time ``t_s``: positions ``(K, 2)``,
    velocity estimates ``(K, 2)`` (constant-velocity predictor) and radii ``(K,)``."""

    t_s: float
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray

    def predict(self, t) -> np.ndarray:
        """``(K, M, 2)`` predicted centres at times ``t`` (M,)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float)) - self.t_s
        return self.positions[:, None, :] + tt[None, :, None] * self.velocities[:, None, :]


def observe(obstacles, t_s: float, dt_s: float | None) -> Observation:
    """Observe ``obstacles`` at ``t_s``: true positions, velocity by the backward difference
    over ``dt_s`` (the previous sample; ``None`` at the start: the initial velocity)."""
    pos = np.array([m.position(t_s) for m in obstacles], dtype=float).reshape(-1, 2)
    if dt_s is None or t_s - dt_s < -1e-12:
        vel = np.array([m.velocity(t_s) for m in obstacles], dtype=float).reshape(-1, 2)
    else:
        prev = np.array([m.position(t_s - dt_s) for m in obstacles], dtype=float).reshape(-1, 2)
        vel = (pos - prev) / dt_s
    radii = np.array([m.radius_m for m in obstacles], dtype=float)
    return Observation(float(t_s), pos, vel, radii)


def _segment_min(rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest approach to the origin of the piecewise-linear relative motion ``rel``
    ``(K, M, 2)``: min distance ``(K,)`` and fractional sample index of it ``(K,)``."""
    d = np.hypot(rel[..., 0], rel[..., 1])
    if rel.shape[1] < 2:
        return d[:, 0], np.zeros(len(d))
    a = rel[:, :-1]
    b = rel[:, 1:]
    ab = b - a
    den = np.einsum("kmi,kmi->km", ab, ab)
    s = np.clip(-np.einsum("kmi,kmi->km", a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    p = a + s[..., None] * ab
    dm = np.hypot(p[..., 0], p[..., 1])
    j = np.argmin(dm, axis=1)
    kk = np.arange(len(dm))
    return dm[kk, j], j + s[kk, j]


#: the robot stands at the goal for a while after its plan arrives (it settles, and the run
#: ends a sample or more later): the monitor and the verification look this far beyond it (s)
SETTLE_S = 2.0


def predict_clearance(plan: Trajectory, obs: Observation, t_start: float, horizon_s: float):
    """Predicted closest centre-to-centre distance (Eq 5) of each obstacle to the robot's
    planned trajectory over ``[t_start, t_start + horizon_s]`` (up to ``SETTLE_S`` after the
    plan's arrival, the robot at rest at the goal then).

    Returns ``(d_min (K,), t_min (K,))``: distance (m) and time of the closest approach,
    continuous between the fine grid samples (linear relative motion).
    """
    t_stop = max(min(t_start + horizon_s, plan.t_end + SETTLE_S), t_start)
    t, xy = plan.xy_on_grid(t_start, t_stop)
    if len(obs.positions) == 0:
        return np.zeros(0), np.zeros(0)
    rel = xy[None] - obs.predict(t)
    d, f = _segment_min(rel)
    return d, t_start + f * plan.h


def robot_radius(robot: Robot) -> float:
    """Robot footprint radius used for *contact*: ``D/2 + 0.025 m`` (half the wheel base plus
    half a 5 cm wheel width; 0.22 m for the paper's D = 0.39 m)."""
    return 0.5 * robot.wheel_base_m + 0.025


def contact_distance(scenario: Scenario, obstacle: MovingObstacle, robot_radius_m: float | None = None) -> float:
    """Centre distance below which robot and ``obstacle`` touch: robot radius + obstacle
    radius + the scenario's clearance."""
    r = robot_radius(scenario.robot) if robot_radius_m is None else float(robot_radius_m)
    return r + obstacle.radius_m + scenario.clearance_m


def random_encounter(scenario: Scenario, nominal: Trajectory, rng: np.random.Generator, *,
                     n_obstacles: int | None = None, speed_range=(0.1, 1.0), radius_range=(0.1, 0.3),
                     t_min_s: float = 3.0) -> tuple[MovingObstacle, ...]:
    """Random constant-velocity obstacles that each breach N on the nominal run.

    Each obstacle: a time ``t*`` uniform in ``[t_min_s, T_nominal - 2 s]`` and a point within
    ``N / 2`` of the robot's nominal position at ``t*``; speed and radius uniform in the
    ranges, heading uniform in ``[0, 2 pi)``; its start is back-propagated from the point
    (constant velocity), and it is redrawn if it would start within ``N + 0.5 m`` of the
    robot's start or inside a static obstacle. ``n_obstacles`` None: 1, 2 or 3 with
    probabilities 0.5, 0.3, 0.2.
    """
    N = scenario.safety_distance_m
    start = np.asarray(scenario.start_m)
    n = int(rng.choice([1, 2, 3], p=[0.5, 0.3, 0.2])) if n_obstacles is None else int(n_obstacles)
    radii = np.array([o.radius_m for o in scenario.obstacles])
    out = []
    while len(out) < n:
        speed = rng.uniform(*speed_range)
        heading = rng.uniform(0.0, 2 * math.pi)
        radius = rng.uniform(*radius_range)
        t_star = rng.uniform(t_min_s, max(nominal.t_end - 2.0, t_min_s + 0.1))
        r, a = 0.5 * N * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p_star = nominal.sample(t_star)[0, :2] + r * np.array([math.cos(a), math.sin(a)])
        p0 = p_star - speed * t_star * np.array([math.cos(heading), math.sin(heading)])
        if np.hypot(*(p0 - start)) < N + 0.5:
            continue
        if len(radii) and np.any(np.hypot(*(scenario.centers_m - p0).T) < radii + radius):
            continue
        out.append(MovingObstacle(radius_m=float(radius), center_m=(float(p0[0]), float(p0[1])),
                                  speed_mps=float(speed), heading_rad=float(heading)))
    return tuple(out)


# ----------------------------------------------------------------------------- decision


@dataclass
class Option:
    """One avoidance option evaluated at a trigger.

    ``feasible``: the plan keeps N on the prediction (and every other check); ``usable``: the
    plan passed every check but the clearance (a best effort, adopted only when no option is
    feasible and it is predicted to come closer to N than the current plan)."""

    action: str
    feasible: bool
    plan: Trajectory | None = None
    time_loss_s: float = math.inf
    predicted_min_distance_m: float = math.nan
    solve_time_s: float = 0.0
    reason: str = ""
    detail: dict = field(default_factory=dict)
    usable: bool = False

    def to_dict(self) -> dict:
        out = {"action": self.action, "feasible": bool(self.feasible),
               "time_loss_s": _num(self.time_loss_s), "predicted_min_distance_m": _num(self.predicted_min_distance_m),
               "solve_time_s": float(self.solve_time_s), "reason": self.reason}
        if "zones" in self.detail:
            out["zones"] = self.detail["zones"]
        if self.detail.get("mode") in ("evade", "resume"):
            out["mode"] = self.detail["mode"]
            if "refuge_m" in self.detail:
                out["refuge_m"] = self.detail["refuge_m"]
        if self.detail.get("starts"):
            out["nlp_starts"] = [{"start": s["start"], "status": s["status"], "iterations": s["iterations"],
                                  "time_s": round(float(s.get("time_s", 0.0)), 6)} for s in self.detail["starts"]]
        return out


def _num(v):
    v = float(v)
    return round(v, 6) if math.isfinite(v) else None


@dataclass
class _Context:
    """What the decision needs besides the plan and the observation (one per run)."""

    scenario: Scenario
    robot: Robot
    safety_m: float
    margin_m: float
    horizon_s: float
    window_s: float
    rescale_direction: str
    verify_s: float = 10.0
    evade: bool = True
    # evasive manoeuvres join the decision only if the window NLP used at most this many
    # IPOPT iterations (about 1.2 ms each); otherwise they are the next sample's decision
    evade_inline_iterations: int = 40
    pending_evade: bool = False
    jerk_limited: bool = False
    qp: Any = None
    nlp: Any = None


def verify_plan(plan: Trajectory, obs: Observation, t_start: float, horizon_s: float, need_m: float):
    """Predicted min distance of ``plan`` over the horizon against ``need_m``: ``(ok, d_min)``."""
    d, _ = predict_clearance(plan, obs, t_start, horizon_s)
    dmin = float(d.min()) if len(d) else math.inf
    return dmin >= need_m, dmin


def decide(strategy: str, plan: Trajectory, obs: Observation, t_start: float, state: dict,
           ctx: _Context, current_min_m: float = -math.inf) -> tuple[Option | None, list[Option]]:
    """Evaluate the options of ``strategy`` for a plan predicted to breach ``N``.

    ``t_start`` is the time from which a new plan applies (the next sample), ``state``
    the robot's state there (``pose`` (3,), ``wheels`` the last wheel command, ``history``
    the positions driven so far), ``current_min_m`` the current plan's predicted closest
    approach. With ``auto`` and ``replan``, when neither re-timing nor the window NLP keeps
    N, evasive manoeuvres are tried (:func:`toolkit.replan.evade_options`).
    Returns ``(chosen, options)``: the feasible option with the smallest time loss; if none
    is feasible, the usable option predicted closest to N if it beats the current plan by
    2 cm (a best effort: ``chosen.feasible`` is False); else None. ``options``: every
    option evaluated.
    """
    options: list[Option] = []
    retimed: list[Option] = []
    if strategy in ("auto", "rescale", "replan"):
        from .rescale import rescale_options

        retimed = rescale_options(plan, obs, t_start, ctx)
        if strategy != "replan":
            options.extend(retimed)
    if strategy in ("auto", "replan"):
        from .replan import evade_options, replan_option

        # a feasible re-timed plan is a feasible start for the NLP (with strategy replan it
        # is only that: the plan adopted is the NLP's)
        hints = [o.plan for o in retimed if o.feasible]
        if ctx.evade and ctx.pending_evade:
            # the window NLP failed at the last sample: evasive manoeuvres now
            ctx.pending_evade = False
            options.extend(evade_options(plan, obs, t_start, state, ctx))
        else:
            options.append(replan_option(plan, obs, t_start, {**state, "hints": hints}, ctx))
            if ctx.evade and not any(o.feasible for o in options):
                used = sum(st["iterations"] for st in options[-1].detail.get("starts") or ())
                if used <= ctx.evade_inline_iterations:
                    options.extend(evade_options(plan, obs, t_start, state, ctx))
                else:  # keep the decision within the sample time: evade at the next one
                    ctx.pending_evade = True
    feasible = [o for o in options if o.feasible]
    if feasible:
        return min(feasible, key=lambda o: (_loss_key(o), ACTIONS.index(o.action))), options
    usable = [o for o in options if o.usable and o.plan is not None]
    if usable:
        best = max(usable, key=lambda o: o.predicted_min_distance_m)
        if best.predicted_min_distance_m > current_min_m + 0.02:
            return best, options
    return None, options


def _loss_key(o: Option) -> float:
    # both plans hold at a refuge (infinite arrival): no time is lost between them
    return 0.0 if math.isnan(o.time_loss_s) else round(o.time_loss_s, 9)


# ----------------------------------------------------------------------------- simulator


@dataclass(frozen=True, eq=False)
class AvoidanceRun:
    """Result of :func:`run_avoidance`.

    ``profile``: the executed run (DESIGN.md CSV columns, start to goal); ``check``: its
    :class:`toolkit.profile.ProfileCheck` against the robot's limits (from rest);
    ``nominal_profile``: the profile without moving obstacles; ``summary``: JSON-ready dict
    (see :func:`run_avoidance`); ``obstacle_tracks``: ``(K, N, 2)`` true obstacle centres at
    the profile's sample times; ``distance_t_s`` / ``distance_m``: the centre-to-centre
    distance to each obstacle ``(K, M)`` on a fine grid (10 points per sample) along the
    executed arcs; ``executed_path_m``: dense polyline of the executed arcs;
    ``nominal_path_m``: the nominal (smoothed) path; ``plans``: the plans adopted at the
    events (kind, start time, polyline), for figures.
    """

    profile: Any
    check: Any
    nominal_profile: Any
    summary: dict
    obstacle_tracks: np.ndarray
    distance_t_s: np.ndarray
    distance_m: np.ndarray
    executed_path_m: np.ndarray
    nominal_path_m: np.ndarray
    plans: tuple = ()


def _deadbeat_command(pose: np.ndarray, ref: np.ndarray, robot: Robot) -> tuple[float, float]:
    """Constant wheel speeds ``(V_R, V_L)`` (m/s) that take ``pose`` to the reference pose in
    one sample on one arc (deadbeat), unclipped."""
    ref = np.array(ref, dtype=float)
    # heading reference continuous with the actual heading
    ref[2] = pose[2] + (ref[2] - pose[2] + math.pi) % (2 * math.pi) - math.pi
    v, w, _ = track_arcs(np.array([pose, ref]), robot.sample_time_s, beta=0.5)
    vr, vl = body_to_wheel_speeds(v[0], w[0], robot.wheel_base_m)
    return float(vr), float(vl)


def _step_command(pose: np.ndarray, ref: np.ndarray, prev: tuple[float, float], robot: Robot):
    """One-step arc command from ``pose`` to the reference pose, clipped to the wheel speed
    limit and to the acceleration limit relative to the previous command."""
    Ts = robot.sample_time_s
    vr, vl = _deadbeat_command(pose, ref, robot)
    vmax = robot.max_wheel_speed_mps * (1 - 1e-9)
    dmax = robot.max_wheel_accel_mps2 * Ts * (1 - 1e-9)
    out = []
    for val, p in ((float(vr), prev[0]), (float(vl), prev[1])):
        val = min(max(val, p - dmax), p + dmax)
        out.append(min(max(val, -vmax), vmax))
    return out[0], out[1], bool(abs(out[0] - float(vr)) > 1e-12 or abs(out[1] - float(vl)) > 1e-12)


def _rest_reachable(prev: tuple[float, float], prev2: tuple[float, float], robot: Robot, jerk: bool) -> bool:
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


def _jerk_target(pose: np.ndarray, ref_now: np.ndarray, ref: np.ndarray, robot: Robot,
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
    vr, vl = _deadbeat_command(pose, ref, robot)
    if gain != 1.0:
        fr, fl = _deadbeat_command(np.asarray(ref_now, dtype=float), ref, robot)
        vr, vl = fr + gain * (vr - fr), fl + gain * (vl - fl)
    big = max(abs(vr), abs(vl))
    lim = robot.max_wheel_speed_mps * (1 - 1e-9)
    if big > lim:
        vr, vl = vr * lim / big, vl * lim / big
    return vr, vl


def _parked(pose, ref, tol_m: float = 0.05, tol_rad: float = 0.3) -> bool:
    """The robot is within ``tol_m`` and ``tol_rad`` of a rest pose ``ref``."""
    dth = (ref[2] - pose[2] + math.pi) % (2 * math.pi) - math.pi
    return bool(math.hypot(ref[0] - pose[0], ref[1] - pose[1]) < tol_m and abs(dth) < tol_rad)


def _fine_executed(poses: np.ndarray, vr: np.ndarray, vl: np.ndarray, Ts: float, D: float, sub: int = 10):
    """Poses along the executed arcs at ``sub`` points per sample: ``(t (M,), xy (M, 2))``."""
    n = len(vr)
    if n == 0:
        return np.zeros(1), poses[:1, :2].copy()
    frac = np.arange(sub) / sub
    v = 0.5 * (vr + vl)
    w = (vr - vl) / D
    th0 = poses[:-1, 2][:, None]
    dt = frac[None, :] * Ts
    dth = w[:, None] * dt
    a = 0.5 * dth
    safe = np.where(np.abs(a) < 1e-6, 1.0, a)
    sinc = np.where(np.abs(a) < 1e-6, 1.0 - a * a / 6.0, np.sin(safe) / safe)
    chord = v[:, None] * dt * sinc
    x = poses[:-1, 0][:, None] + chord * np.cos(th0 + a)
    y = poses[:-1, 1][:, None] + chord * np.sin(th0 + a)
    t = (np.arange(n)[:, None] + frac[None, :]) * Ts
    t = np.concatenate([t.reshape(-1), [n * Ts]])
    xy = np.concatenate([np.column_stack([x.reshape(-1), y.reshape(-1)]), poses[-1:, :2]])
    return t, xy


def run_avoidance(scenario: Scenario, path_m=None, *, strategy: str = "auto", cruise_fraction: float = 0.7,
                  horizon_s: float = 6.0, margin_m: float = 0.05, window_s: float | None = None,
                  rescale_direction: str = "any", robot_radius_m: float | None = None,
                  max_duration_s: float | None = None, retry_s: float = 0.4, nominal=None,
                  qp_backend: str = "osqp", nlp_window_s: float | None = None, improve: bool = True,
                  improve_min_loss_s: float = 1.0, improve_every_s: float = 1.5,
                  improve_gain_s: float = 0.5, jerk_limited: bool = True, evade: bool = True,
                  jerk_feedback_gain: float = 0.5) -> AvoidanceRun:
    """Drive ``path_m`` through ``scenario``'s moving obstacles with ``strategy``.

    Parameters
    ----------
    scenario : the scenario (SI); its ``moving_obstacles``, ``safety_distance_m`` (N) and
        ``robot`` are used; static obstacles bound the re-optimisation.
    path_m : (N, 2) nominal path (e.g. ``plan(...).best_path_m`` or
        ``exact_shortest_path(scenario).path_m``); ignored when ``nominal`` is given.
    strategy : ``"auto"`` | ``"rescale"`` | ``"replan"`` | ``"none"`` (baseline: no avoidance).
    cruise_fraction : the nominal profile uses this fraction of the wheel speed and
        acceleration limits (headroom to speed up).
    horizon_s : monitor prediction horizon (s).
    margin_m : the avoidance plans for ``N + margin_m`` (accepts ``>= N + margin_m/2`` on the
        prediction), so sampling and tracking errors do not eat into ``N``.
    window_s : rescaling QP window in plan time (default ``horizon_s + 2``).
    rescale_direction : ``"any"``, ``"speed_up"`` or ``"slow_down"``: which rescaling
        options may be used (the paper's Figs 10 and 11 show one each).
    robot_radius_m : footprint radius for contact (default :func:`robot_radius`).
    max_duration_s : stop the run after this long (default 3 x nominal + 60 s).
    retry_s : after a trigger with no feasible option, the next decision is taken this
        much later (after two consecutive such triggers 2 x, then 3 x as much; the monitor
        still runs every step).
    nominal : a precomputed ``nominal_trajectory(...)`` result to reuse (bench).
    qp_backend : ``"osqp"`` (direct, the default in the loop) or ``"cvxpy"``.
    nlp_window_s : length of the re-optimisation window (s, default ``window_s``).
    improve, improve_min_loss_s, improve_every_s, improve_gain_s : with ``auto`` and
        ``replan``, while the adopted plan keeps N but arrives more than
        ``improve_min_loss_s`` after the nominal, the re-optimisation is tried again every
        ``improve_every_s`` from the current plan (up to 4 unsuccessful tries in a row), and
        adopted if it gains more than ``improve_gain_s`` (events with ``"trigger": "improve"``).
    evade : with ``auto`` and ``replan``, when no re-timing or window re-optimisation keeps N,
        try evasive manoeuvres: drive (reversing if need be) to a refuge off the path, hold,
        and return to the path once that keeps N (events with ``"mode": "evade"`` and
        ``"trigger": "resume"``; :func:`toolkit.replan.evade_options`). When no option at all
        keeps N, the usable option predicted closest to N is adopted if it beats the current
        plan (``"best_effort": true``, the predicted breach in the reason).
    jerk_limited : (default True) pass each command through the jerk-limited wheel filter
        (:class:`toolkit.timing.WheelJerkFilter`, ruckig: wheel speed, acceleration and jerk
        limits) instead of the speed and acceleration clip (False: the clipped deadbeat
        commands, whose jerk is not limited); the executed profile is then
        checked with ``jerk=True`` and the run ends only when the final at-rest row also
        keeps the jerk limit. ``summary["filtered_commands"]`` counts the commands the filter
        changed (``clipped_commands`` those the clip changed).
    jerk_feedback_gain : with ``jerk_limited``, the filter's target is the plan's own
        one-step command plus this fraction (0 < gain <= 1) of the deadbeat correction
        (1: the deadbeat command itself, which rings through the filter's lag; see
        ``_jerk_target``).

    Returns
    -------
    :class:`AvoidanceRun`. ``summary`` holds ``strategy``, ``events`` (each trigger:
    ``t_s``, ``obstacle``, ``predicted_min_distance_m``, ``action`` in ``speed_up |
    slow_down | replan | none``, ``solve_time_s``, ``reason``, ``time_loss_s``, ``options``),
    ``min_distance_m``, ``safety_kept``, ``duration_s``, ``nominal_duration_s``, and
    ``time_loss_s``, ``breach_m``, ``contact``, ``contact_margin_m``, ``reasons``,
    ``profile_check``, ``solve_time_s`` statistics, ``goal_reached`` and the settings.
    """
    from .profile import WheelProfile, check_profile
    from .timing import validate_robot

    t_wall = time.perf_counter()
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    if rescale_direction not in ("any", "speed_up", "slow_down"):
        raise ValueError(f"rescale_direction must be 'any', 'speed_up' or 'slow_down', got {rescale_direction!r}")
    robot = validate_robot(scenario.robot)
    Ts = robot.sample_time_s
    D = robot.wheel_base_m
    if not (horizon_s > 0 and math.isfinite(horizon_s)):
        raise ValueError(f"horizon_s must be > 0, got {horizon_s!r}")
    jerk_feedback_gain = float(jerk_feedback_gain)
    if not 0.0 < jerk_feedback_gain <= 1.0:
        raise ValueError(f"jerk_feedback_gain must be in (0, 1], got {jerk_feedback_gain!r}")
    if nominal is None:
        if path_m is None:
            raise ValueError("give path_m or nominal")
        nominal = nominal_trajectory(path_m, scenario, cruise_fraction)
    nom, nom_profile, nom_info = nominal
    N = float(scenario.safety_distance_m)
    obstacles = tuple(scenario.moving_obstacles)
    K = len(obstacles)
    r_robot = robot_radius(robot) if robot_radius_m is None else float(robot_radius_m)
    contact_d = np.array([r_robot + m.radius_m + scenario.clearance_m for m in obstacles])
    ctx = _Context(scenario=scenario, robot=robot, safety_m=N, margin_m=float(margin_m), horizon_s=float(horizon_s),
                   window_s=float(horizon_s + 2.0 if window_s is None else window_s),
                   rescale_direction=rescale_direction, evade=bool(evade), jerk_limited=bool(jerk_limited))
    # a new plan must keep N over the window and a little beyond, not just the horizon
    ctx.verify_s = max(ctx.window_s, ctx.horizon_s) + 2.0
    if strategy in ("auto", "rescale", "replan"):
        from .rescale import RescaleQP

        ctx.qp = RescaleQP(backend=qp_backend)
    if strategy in ("auto", "replan"):
        from .replan import ReplanNLP

        ctx.nlp = ReplanNLP(robot, n_obstacles=max(1, K), window_s=ctx.window_s if nlp_window_s is None else nlp_window_s).prepare()
    t_limit = 3.0 * nom.t_end + 60.0 if max_duration_s is None else float(max_duration_s)

    plan = nom
    pose = np.array([nom.x[0], nom.y[0], nom.theta[0]])
    poses = [pose.copy()]
    vr_cmd: list[float] = []
    vl_cmd: list[float] = []
    prev = (0.0, 0.0)
    prev2 = (0.0, 0.0)  # the command before prev (the final row's jerk check)
    acc = (0.0, 0.0)  # wheel accelerations of the jerk filter's state (m/s^2)
    jfilter = None
    if jerk_limited:
        from .timing import WheelJerkFilter

        jfilter = WheelJerkFilter.for_robot(robot)
    filtered = 0
    max_change = 0.0
    events: list[dict] = []
    reasons: list[str] = []
    plans = []
    retry_at = -math.inf
    fails = 0  # consecutive decisions without a feasible option (retries back off)
    next_improve = -math.inf
    improve_fails = 0
    stash = None  # (plan, time, pose index) held before an evasive manoeuvre, to return to
    next_resume = -math.inf
    in_episode = False  # strategy "none" / infeasible: log once per episode
    clipped = 0
    k = 0
    timed_out = False
    while True:
        t = k * Ts
        if t >= plan.t_end - 1e-9:
            # done once at the goal and slow enough to stop within one step (the last row is at
            # rest); otherwise keep tracking the goal pose a few more steps
            gap = float(np.hypot(*(pose[:2] - [plan.x[-1], plan.y[-1]])))
            slow = _rest_reachable(prev, prev2, robot, jfilter is not None)
            if (gap < 0.005 and slow) or (t > plan.t_end + 10.0 and slow):
                break
        if t > t_limit:
            timed_out = True
            reasons.append(f"run stopped at t = {t:.1f} s (max_duration_s) before reaching the goal")
            break
        obs = observe(obstacles, t, Ts if k > 0 else None) if K else None
        if k == 0 and K:
            d0 = np.hypot(*(obs.positions - pose[:2]).T)
            for i in np.nonzero(d0 < N)[0]:
                msg = (f"obstacle {int(i)} starts inside the safety distance: {d0[i]:.3f} m < N = {N:.3f} m "
                       f"(breach of {N - d0[i]:.3f} m at t = 0)")
                reasons.append(msg)
                events.append({"t_s": 0.0, "obstacle": int(i), "predicted_min_distance_m": round(float(d0[i]), 6),
                               "action": "none", "solve_time_s": 0.0, "reason": msg, "time_loss_s": 0.0})
        # the command for [t_k, t_k+1) follows the current plan
        ref = plan.sample(t + Ts)[0, :3]
        ref_now = plan.sample(t)[0, :3]
        if math.isinf(plan.t_end) and t + Ts > plan.t_last and _parked(pose, ref):
            # holding at a refuge: stay put (a deadbeat pose correction at rest would have to
            # turn on the spot to fix a lateral error of millimetres, and cycles)
            ref = ref_now = pose.copy()
        if jfilter is None:
            vr, vl, was_clipped = _step_command(pose, ref, prev, robot)
            clipped += was_clipped
        else:
            target = _jerk_target(pose, ref_now, ref, robot, jerk_feedback_gain)
            (vr, vl), acc = jfilter.step(prev, acc, target)
            change = max(abs(vr - target[0]), abs(vl - target[1]))
            filtered += change > 1e-9
            max_change = max(max_change, change)
        nxt = integrate_arcs(pose, [vr], [vl], Ts, D)[1]
        # monitor (Eqs 5-6) on the plan from t_k+1, with the observation at t_k
        if K:
            t1 = t + Ts
            d_pred, t_pred = predict_clearance(plan, obs, t1, horizon_s)
            i_min = int(np.argmin(d_pred))
            trig = bool(d_pred[i_min] < N)
            if not trig:
                in_episode = False
            if trig and (strategy == "none" or t < retry_at - 1e-9):
                if not in_episode:
                    events.append({"t_s": round(t, 6), "obstacle": i_min,
                                   "predicted_min_distance_m": round(float(d_pred[i_min]), 6), "action": "none",
                                   "solve_time_s": 0.0, "time_loss_s": 0.0,
                                   "reason": ("strategy none: no avoidance" if strategy == "none" else
                                              "no feasible option at the last decision: keeping the plan"),
                                   "predicted_at_s": round(float(t_pred[i_min]), 6)})
                    in_episode = True
            elif trig:
                t_dec = time.perf_counter()
                state = {"pose": nxt, "wheels": (vr, vl), "wheels_prev": prev, "history": np.array(poses[-150:])[:, :2]}
                chosen, options = decide(strategy, plan, obs, t1, state, ctx, current_min_m=float(d_pred[i_min]))
                solve = time.perf_counter() - t_dec
                ev = {"t_s": round(t, 6), "obstacle": i_min, "predicted_min_distance_m": round(float(d_pred[i_min]), 6),
                      "predicted_at_s": round(float(t_pred[i_min]), 6), "solve_time_s": solve,
                      "options": [o.to_dict() for o in options]}
                if chosen is not None:
                    mode = chosen.detail.get("mode")
                    if mode == "evade" and stash is None:
                        # the plan to return to once the obstacle has passed, and where it was left
                        stash = (plan, t1, len(poses))
                        next_resume = t + retry_s
                    plan = chosen.plan
                    ev.update(action=chosen.action, time_loss_s=_num(chosen.time_loss_s),
                              new_predicted_min_distance_m=_num(chosen.predicted_min_distance_m))
                    if mode in ("evade", "resume"):
                        ev["mode"] = mode
                    plans.append(_plan_record(t1, plan, chosen.action))
                    if chosen.feasible:
                        fails = 0
                        ev["reason"] = _choice_reason(strategy, chosen, options)
                        in_episode = False
                    else:  # best effort: keep deciding, as after a trigger with no option at all
                        why = "; ".join(_why_not(options))
                        ev["best_effort"] = True
                        ev["reason"] = (f"no option keeps N = {N:.3f} m ({why}); best effort: {chosen.action}"
                                        f"{' (' + mode + ')' if mode else ''} predicted at "
                                        f"{chosen.predicted_min_distance_m:.3f} m against {d_pred[i_min]:.3f} m for "
                                        f"the plan: the safety distance will be breached by "
                                        f"{N - chosen.predicted_min_distance_m:.3f} m")
                        in_episode = True
                    if not math.isinf(plan.t_end):
                        stash = None
                else:
                    why = "; ".join(_why_not(options)) or "no option evaluated"
                    ev.update(action="none", time_loss_s=0.0,
                              reason=(f"no option keeps N = {N:.3f} m ({why}); keeping the plan: the safety "
                                      f"distance will be breached (predicted {d_pred[i_min]:.3f} m, "
                                      f"{N - d_pred[i_min]:.3f} m short)"
                                      + ("; evasive manoeuvres are tried at the next sample" if ctx.pending_evade else "")))
                    in_episode = True
                if chosen is None or not chosen.feasible:
                    # decide again later, backing off (at the next sample if evasive manoeuvres wait)
                    fails += 1
                    retry_at = t + (Ts if ctx.pending_evade else min(retry_s * 2 ** max(fails - 2, 0), 3 * retry_s))
                events.append(ev)
            elif stash is not None and math.isinf(plan.t_end) and t >= next_resume - 1e-9:
                # holding at (or heading for) a refuge: return to the path once that keeps N
                from .replan import resume_option

                next_resume = t + Ts
                t_dec = time.perf_counter()
                opt = resume_option(stash[0], stash[1], obs, t1, {"pose": nxt, "wheels": (vr, vl), "wheels_prev": prev,
                                                                   "retrace": np.array(poses[stash[2]:] + [nxt])}, ctx)
                solve = time.perf_counter() - t_dec
                if opt.feasible:
                    plan = opt.plan
                    stash = None
                    events.append(_replan_event(
                        t, i_min, d_pred, t_pred, solve, opt, "resume",
                        f"return to the path: the obstacle has passed the refuge; {opt.time_loss_s:.2f} s behind the "
                        f"plan held before the evasive manoeuvre (predicted min distance "
                        f"{opt.predicted_min_distance_m:.3f} m)", mode="resume"))
                    plans.append(_plan_record(t1, plan))
            elif (improve and strategy in ("auto", "replan") and plan.kind != "nominal" and improve_fails < 4
                  and not math.isinf(plan.t_end)
                  and plan.t_end - nom.t_end > improve_min_loss_s and t >= next_improve - 1e-9):
                # the plan keeps N but is late: try to re-optimise the remaining delay away
                # (at most 4 unsuccessful tries in a row)
                next_improve = t + improve_every_s
                improve_fails += 1
                from .replan import replan_option

                t_dec = time.perf_counter()
                opt = replan_option(plan, obs, t1, {"pose": nxt, "wheels": (vr, vl), "wheels_prev": prev}, ctx)
                solve = time.perf_counter() - t_dec
                if opt.feasible and opt.time_loss_s < -improve_gain_s:
                    improve_fails = 0
                    late = plan.t_end - nom.t_end
                    plan = opt.plan
                    events.append(_replan_event(
                        t, i_min, d_pred, t_pred, solve, opt, "improve",
                        f"improvement: the plan kept N but arrived {late:.2f} s after the nominal; the re-optimised "
                        f"window gains {-opt.time_loss_s:.2f} s (predicted min distance "
                        f"{opt.predicted_min_distance_m:.3f} m)"))
                    plans.append(_plan_record(t1, plan))
        vr_cmd.append(vr)
        vl_cmd.append(vl)
        prev2, prev = prev, (vr, vl)
        pose = nxt
        poses.append(pose.copy())
        k += 1

    poses_a = np.array(poses)
    vr_a = np.array(vr_cmd + [0.0])
    vl_a = np.array(vl_cmd + [0.0])
    # the final row: at rest (its speeds are the speeds at the end, DESIGN.md row semantics)
    v_a = 0.5 * (vr_a + vl_a)
    w_a = (vr_a - vl_a) / D
    t_rows = Ts * np.arange(len(poses_a))
    profile = WheelProfile.from_commands(t_rows, poses_a, v_a, w_a, robot)
    check = check_profile(profile, robot, jerk=bool(jerk_limited), initial_wheel_speeds=(0.0, 0.0))

    # executed distances on a fine grid along the arcs
    tf, xyf = _fine_executed(poses_a, vr_a[:-1], vl_a[:-1], Ts, D)
    if K:
        obs_f = np.stack([m.position(tf) for m in obstacles])  # (K, M, 2)
        dist = np.hypot(*(xyf[None] - obs_f).transpose(2, 0, 1))
        tracks = np.stack([m.position(t_rows) for m in obstacles])
        kk, jj = np.unravel_index(int(np.argmin(dist)), dist.shape)
        dmin = float(dist[kk, jj])
        t_at = float(tf[jj])
        contact_gap = dist - contact_d[:, None]
        cmin = float(contact_gap.min())
    else:
        dist = np.zeros((0, len(tf)))
        tracks = np.zeros((0, len(t_rows), 2))
        dmin, t_at, kk, cmin = math.inf, math.nan, None, math.inf
    kept = bool(dmin >= N - 1e-9)
    if not kept:
        reasons.append(f"safety distance N = {N:.3f} m breached by {N - dmin:.3f} m "
                       f"(closest approach {dmin:.3f} m to obstacle {int(kk)} at t = {t_at:.2f} s)")
    contact = bool(cmin < 0)
    if contact:
        reasons.append(f"contact: centre distance below robot radius + obstacle radius + clearance by {-cmin:.3f} m")
    goal_err = float(np.hypot(*(poses_a[-1, :2] - np.asarray(scenario.goal_m))))
    if not check.ok:
        reasons.append("executed profile fails the check: " + "; ".join(check.reasons))
    solves = [e["solve_time_s"] for e in events if e.get("options") is not None]
    acts = {a: sum(1 for e in events if e["action"] == a) for a in ACTIONS}
    duration = float(profile.duration_s)
    nominal_duration = float(nom_profile.duration_s)
    summary = {
        "scenario": scenario.name,
        "strategy": strategy,
        "safety_distance_m": N,
        "min_distance_m": _num(dmin) if K else None,
        "min_distance_obstacle": None if kk is None else int(kk),
        "min_distance_t_s": _num(t_at) if K else None,
        "safety_kept": kept and not timed_out,
        "breach_m": round(max(0.0, N - dmin), 6) if K else 0.0,
        "contact": contact,
        "contact_margin_m": _num(cmin) if K else None,
        "robot_radius_m": r_robot,
        "duration_s": round(duration, 6),
        "nominal_duration_s": round(nominal_duration, 6),
        "time_loss_s": round(duration - nominal_duration, 6),
        "goal_reached": bool(goal_err < 0.05 and not timed_out),
        "final_position_error_m": goal_err,
        "events": events,
        "n_triggers": len(solves),
        "evasive_manoeuvres": sum(1 for e in events if e.get("mode") == "evade"),
        "best_effort_decisions": sum(1 for e in events if e.get("best_effort")),
        "actions": acts,
        "solve_time_s": {"median": float(np.median(solves)) if solves else 0.0,
                         "max": float(np.max(solves)) if solves else 0.0, "n": len(solves)},
        "profile_check": {"ok": bool(check.ok), "reasons": list(check.reasons),
                          "max_wheel_speed_mps": check.max_wheel_speed_mps,
                          "max_wheel_accel_mps2": check.max_wheel_accel_mps2,
                          "max_wheel_jerk_mps3": check.max_wheel_jerk_mps3,
                          "reintegration_error_m": check.reintegration_error_m},
        "clipped_commands": int(clipped),
        "filtered_commands": int(filtered),
        "max_filter_change_mps": max_change,
        "reasons": reasons,
        "settings": {"cruise_fraction": nom_info.get("cruise_fraction", cruise_fraction), "horizon_s": horizon_s,
                     "margin_m": margin_m, "window_s": ctx.window_s, "rescale_direction": rescale_direction,
                     "sample_time_s": Ts, "qp_backend": qp_backend, "jerk_limited": bool(jerk_limited),
                     "jerk_feedback_gain": jerk_feedback_gain,
                     "evade": bool(evade)},
        "wall_time_s": time.perf_counter() - t_wall,
    }
    return AvoidanceRun(profile=profile, check=check, nominal_profile=nom_profile, summary=summary,
                        obstacle_tracks=tracks, distance_t_s=tf, distance_m=dist, executed_path_m=xyf,
                        nominal_path_m=nom.polyline(), plans=tuple(plans))


def _replan_event(t, i_min, d_pred, t_pred, solve, opt: Option, trigger: str, reason: str, **extra) -> dict:
    """The event of a re-optimisation adopted outside a trigger (``improve``, ``resume``)."""
    return {"t_s": round(t, 6), "obstacle": i_min, "predicted_min_distance_m": round(float(d_pred[i_min]), 6),
            "predicted_at_s": round(float(t_pred[i_min]), 6), "solve_time_s": solve, "options": [opt.to_dict()],
            "action": "replan", "trigger": trigger, **extra, "time_loss_s": _num(opt.time_loss_s),
            "new_predicted_min_distance_m": _num(opt.predicted_min_distance_m), "reason": reason}


def _plan_record(t1: float, plan: Trajectory, action: str = "replan") -> dict:
    """An adopted plan from ``t1`` on, for figures."""
    return {"t_s": t1, "action": action, "kind": plan.kind,
            "polyline": plan.polyline()[int(round((t1 - plan.t0) / plan.h)):]}


def _why_not(options: list[Option]) -> list[str]:
    """One line per distinct reason an option is infeasible (repeats counted)."""
    seen: dict = {}
    for o in options:
        if not o.feasible:
            key = f"{o.action}: {o.reason}"
            seen[key] = seen.get(key, 0) + 1
    return [k + (f" (x{n})" if n > 1 else "") for k, n in seen.items()]


def _choice_reason(strategy: str, chosen: Option, options: list[Option]) -> str:
    feas = [o for o in options if o.feasible]
    parts = [f"{o.action} loses {o.time_loss_s:+.2f} s" if math.isfinite(o.time_loss_s) else
             f"{o.action} ({o.detail.get('mode', '')}) holds at a refuge until the path is clear" for o in feas]
    infeas = [f"infeasible {w}" for w in _why_not(options)]
    head = (f"{chosen.action}: smallest time loss among the feasible options" if len(feas) > 1 else
            f"{chosen.action}: the only feasible option" if strategy == "auto" else
            f"{chosen.action} (strategy {strategy})")
    extra = ", ".join(parts + infeas)
    return f"{head} ({extra}); predicted min distance {chosen.predicted_min_distance_m:.3f} m"
