"""The closed-loop simulator: the moving obstacles' true motion, observation, the
controller and the exact-arc integration of its commands, then the executed run measured.

:func:`run_avoidance` steps at the robot's sample time ``Ts``: the obstacles move by the
corrected Eqs 7-8 (erratum 2: exact constant-velocity motion sampled at ``Ts``) or along a
timed track (:meth:`toolkit.scenario.MovingObstacle.position`); the controller
(:class:`toolkit.avoid.controller.AvoidanceController`) gets the measured pose and the
observations and returns the wheel speeds for ``[t_k, t_k+1)``; the pose is integrated with
the exact-arc model (:func:`toolkit.kinematics.integrate_arcs`, Eqs 2-4 with erratum 1).
"""
from __future__ import annotations

import math
import time

import numpy as np

from dataclasses import dataclass

from ..errors import InputError
from ..kinematics import integrate_arcs
from ..motion import GOAL_TOL_M, arcs_from_commands, certify_motion
from ..profile import WheelProfile, check_profile
from ..scenario import MovingObstacle, Scenario
from .clearance import min_distance_continuous
from .controller import AvoidanceController
from .estimate import parse_observation
from .types import ACTIONS, AvoidanceRun, AvoidanceSettings, finite_or_none

__all__ = ["run_avoidance", "fine_executed", "Sensing", "Sensor", "replay_obstacles"]


@dataclass(frozen=True)
class Sensing:
    """How the simulated robot observes the moving obstacles: Gaussian noise of ``noise_m``
    (m, per coordinate) on each centre, ``latency_samples`` samples of delay (the observation
    given at ``t_k`` was taken at ``t_k-latency``, and says so), and each observation lost
    with probability ``dropout``; ``seed`` seeds the noise and the losses."""

    noise_m: float = 0.0
    latency_samples: int = 0
    dropout: float = 0.0
    seed: int = 0

    def __post_init__(self):
        if not (math.isfinite(self.noise_m) and self.noise_m >= 0):
            raise InputError(f"noise_m must be >= 0, got {self.noise_m!r}")
        if int(self.latency_samples) != self.latency_samples or self.latency_samples < 0:
            raise InputError(f"latency_samples must be an integer >= 0, got {self.latency_samples!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError(f"dropout must be in [0, 1), got {self.dropout!r}")

    def to_dict(self) -> dict:
        return {"noise_m": self.noise_m, "latency_samples": int(self.latency_samples), "dropout": self.dropout,
                "seed": self.seed}


class Sensor:
    """Observations of ``obstacles`` (ids 0..K-1) at sample ``k`` with :class:`Sensing`'s
    imperfections, reproducible for a seed (one noise draw per sample and obstacle)."""

    def __init__(self, obstacles, sensing: Sensing, Ts: float):
        self.obstacles, self.sensing, self.Ts = tuple(obstacles), sensing, float(Ts)
        self.rng = np.random.default_rng(sensing.seed)
        self.taken: list[list[dict]] = []

    def observe(self, k: int) -> list[dict]:
        s = self.sensing
        t = k * self.Ts
        noise = self.rng.normal(0.0, 1.0, (len(self.obstacles), 2)) * s.noise_m
        lost = self.rng.uniform(size=len(self.obstacles)) < s.dropout
        self.taken.append([{"id": i, "t_s": t, "x_m": float(xy[0] + e[0]), "y_m": float(xy[1] + e[1]),
                            "radius_m": float(m.radius_m)}
                           for i, (m, e, gone) in enumerate(zip(self.obstacles, noise, lost))
                           if not gone for xy in [np.asarray(m.position(t), dtype=float)]])
        j = k - int(s.latency_samples)
        return self.taken[j] if j >= 0 else []


def replay_obstacles(recorded) -> tuple[tuple[MovingObstacle, ...], np.ndarray]:
    """The obstacles of recorded observations, as timed tracks through their observed centres,
    and the span ``(K, 2)`` (s) each was observed over (it exists only then)."""
    by_id: dict = {}
    for o in recorded:
        oid, t, xy, r = parse_observation(o)
        by_id.setdefault(oid, []).append((t, float(xy[0]), float(xy[1]), r))
    obstacles, spans = [], []
    for rows in by_id.values():
        rows.sort()
        track = tuple((t, x, y) for t, x, y, _ in rows)
        if len(track) == 1:
            track = track + ((track[0][0] + 1e-6, track[0][1], track[0][2]),)
        obstacles.append(MovingObstacle(radius_m=max(r for *_, r in rows), track=track))
        spans.append((rows[0][0], rows[-1][0]))
    return tuple(obstacles), np.array(spans, dtype=float).reshape(-1, 2)


def run_avoidance(scenario: Scenario, path_m=None, *, strategy: str = "auto", nominal=None,
                  settings: AvoidanceSettings | None = None, sensing: Sensing | None = None,
                  observations=None, **overrides) -> AvoidanceRun:
    """Drive ``path_m`` through ``scenario``'s moving obstacles with ``strategy``.

    Parameters
    ----------
    scenario : the scenario (SI); its ``moving_obstacles``, ``safety_distance_m`` (N) and
        ``robot`` are used; static obstacles bound the re-optimisation.
    path_m : (N, 2) nominal path (e.g. ``plan(...).best_path_m`` or
        ``exact_shortest_path(scenario).path_m``); ignored when ``nominal`` is given.
    strategy : ``"auto"`` | ``"rescale"`` | ``"replan"`` | ``"none"`` (baseline: no avoidance).
    settings : an :class:`AvoidanceSettings`, and/or its fields as keywords (below).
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
        ``"trigger": "resume"``; :func:`toolkit.avoid.evade.evade_options`). When no option at all
        keeps N, the usable option predicted closest to N is adopted if it beats the current
        plan (``"best_effort": true``, the predicted breach in the reason).
    jerk_limited : (default True) pass each command through the jerk-limited wheel filter
        (:class:`toolkit.avoid.filter.WheelJerkFilter`, ruckig: wheel speed, acceleration and jerk
        limits) instead of the speed and acceleration clip (False: the clipped deadbeat
        commands, whose jerk is not limited); the executed profile is then
        checked with ``jerk=True`` and the run ends only when the final at-rest row also
        keeps the jerk limit. ``summary["filtered_commands"]`` counts the commands the filter
        changed (``clipped_commands`` those the clip changed).
    jerk_feedback_gain : with ``jerk_limited``, the filter's target is the plan's own
        one-step command plus this fraction (0 < gain <= 1) of the deadbeat correction
        (1: the deadbeat command itself, which rings through the filter's lag; see
        :func:`toolkit.avoid.filter.jerk_target`).

    Returns
    -------
    :class:`AvoidanceRun`. ``summary`` holds ``strategy``, ``events`` (each trigger:
    ``t_s``, ``obstacle``, ``predicted_min_distance_m``, ``action`` in ``speed_up |
    slow_down | replan | none``, ``solve_time_s``, ``reason``, ``time_loss_s``, ``options``),
    ``min_distance_m``, ``safety_kept``, ``duration_s``, ``nominal_duration_s``, and
    ``time_loss_s``, ``breach_m``, ``contact``, ``contact_margin_m``, ``reasons``,
    ``profile_check``, ``solve_time_s`` statistics, ``goal_reached`` and the settings.
    """
    t_wall = time.perf_counter()
    sensing = Sensing() if sensing is None else sensing
    if observations is not None:
        recorded = sorted(observations, key=lambda o: float(o["t_s"]))
        obstacles, spans = replay_obstacles(recorded)
    else:
        recorded = None
        obstacles, spans = tuple(scenario.moving_obstacles), None
    K = len(obstacles)
    st = AvoidanceSettings.from_keywords(settings, **overrides)
    if st.max_obstacles is None:
        st = AvoidanceSettings.from_keywords(st, max_obstacles=max(1, K))
    ctrl = AvoidanceController(scenario, path_m, strategy=strategy, nominal=nominal, settings=st)
    robot = ctrl.robot
    Ts = robot.sample_time_s
    D = robot.wheel_base_m
    nom, nom_profile, nom_info = ctrl.nominal
    N = ctrl.safety_m
    r_robot = ctrl.robot_radius_m
    contact_d = np.array([r_robot + m.radius_m + scenario.clearance_m for m in obstacles])
    t_limit = 3.0 * nom.t_end + 60.0 if st.max_duration_s is None else float(st.max_duration_s)
    sensor = None if recorded is not None else Sensor(obstacles, sensing, Ts)
    pose = ctrl.start_pose
    poses = [pose.copy()]
    vr_cmd: list[float] = []
    vl_cmd: list[float] = []
    reasons = ctrl.reasons
    k = 0
    fed = 0
    timed_out = False
    while True:
        t = k * Ts
        if t > t_limit and not ctrl.is_done(t, pose):
            timed_out = True
            reasons.append(f"run stopped at t = {t:.1f} s (max_duration_s) before reaching the goal")
            break
        if recorded is not None:  # every recorded observation taken up to now, not yet given
            start = fed
            while fed < len(recorded) and float(recorded[fed]["t_s"]) <= t + 1e-9:
                fed += 1
            seen = recorded[start:fed]
        else:
            seen = sensor.observe(k)
        cmd = ctrl.step(t, pose, seen)
        if cmd.done:
            break
        vr, vl = cmd.v_right_mps, cmd.v_left_mps
        pose = integrate_arcs(pose, [vr], [vl], Ts, D)[1]
        vr_cmd.append(vr)
        vl_cmd.append(vl)
        poses.append(pose.copy())
        k += 1
    events = ctrl.events


    poses_a = np.array(poses)
    vr_a = np.array(vr_cmd + [0.0])
    vl_a = np.array(vl_cmd + [0.0])
    # the final row: at rest (its speeds are the speeds at the end, DESIGN.md row semantics)
    v_a = 0.5 * (vr_a + vl_a)
    w_a = (vr_a - vl_a) / D
    t_rows = Ts * np.arange(len(poses_a))
    profile = WheelProfile.from_commands(t_rows, poses_a, v_a, w_a, robot)
    check = check_profile(profile, robot, jerk=bool(st.jerk_limited), initial_wheel_speeds=(0.0, 0.0))

    # executed distances: on a fine grid along the arcs (figures), and their minimum
    # continuous in time at any obstacle speed
    tf, xyf = fine_executed(poses_a, vr_a[:-1], vl_a[:-1], Ts, D)
    if K:
        dist = np.stack([np.hypot(*(xyf - m.position(tf)).T) for m in obstacles])  # (K, M)
        if spans is not None:
            dist = np.where((tf[None] >= spans[:, :1]) & (tf[None] <= spans[:, 1:]), dist, np.nan)
        tracks = np.stack([m.position(t_rows) for m in obstacles])
        d_k, t_k = min_distance_continuous(poses_a, vr_a[:-1], vl_a[:-1], Ts, D, obstacles, spans)
        kk = int(np.argmin(d_k))
        dmin, t_at = float(d_k[kk]), float(t_k[kk])
        cmin = float(np.min(d_k - contact_d))
    else:
        dist = np.zeros((0, len(tf)))
        tracks = np.zeros((0, len(t_rows), 2))
        dmin, t_at, kk, cmin = math.inf, math.nan, None, math.inf
    # the executed motion against the static obstacles and the bounds, continuous between samples
    motion = certify_motion(arcs_from_commands(poses_a[0], vr_a[:-1], vl_a[:-1], Ts, D), scenario, check_goal=False)
    static_kept = bool(motion.valid)
    if not static_kept:
        reasons.append("static clearance: " + motion.reason)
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
        "min_distance_m": finite_or_none(dmin) if K else None,
        "min_distance_obstacle": None if kk is None else int(kk),
        "min_distance_t_s": finite_or_none(t_at) if K else None,
        "safety_kept": kept and not contact and not timed_out,
        "breach_m": round(max(0.0, N - dmin), 6) if K else 0.0,
        "contact": contact,
        "contact_margin_m": finite_or_none(cmin) if K else None,
        "robot_radius_m": r_robot,
        "obstacle_radii_m": [float(m.radius_m) for m in obstacles],
        "min_static_clearance_m": finite_or_none(motion.min_clearance_m),
        "static_clearance_kept": static_kept,
        "bounds_margin_m": finite_or_none(motion.bounds_margin_m),
        "decision_time_s": {"median": float(np.median(ctrl.decision_times_s)) if ctrl.decision_times_s else 0.0,
                            "max": float(np.max(ctrl.decision_times_s)) if ctrl.decision_times_s else 0.0,
                            "n": len(ctrl.decision_times_s)},
        "step_time_s": step_time_stats(ctrl.step_times_s, Ts),
        "static_guard_commands": int(ctrl.guarded),
        "executed_plans_rejected": int(ctrl.rejected_static),
        "executed_plans_within_n": int(ctrl.rejected_moving),
        "goal_reversal_mps": goal_reversal(poses_a, v_a, t_rows, scenario.goal_m),
        "duration_s": round(duration, 6),
        "nominal_duration_s": round(nominal_duration, 6),
        "time_loss_s": round(duration - nominal_duration, 6),
        "goal_reached": bool(goal_err <= GOAL_TOL_M and not timed_out),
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
        "clipped_commands": int(ctrl.clipped),
        "filtered_commands": int(ctrl.filtered),
        "max_filter_change_mps": ctrl.max_change,
        "reasons": reasons,
        "sensing": sensing.to_dict() if recorded is None else {"replayed_observations": len(recorded)},
        "settings": {"cruise_fraction": nom_info.get("cruise_fraction", st.cruise_fraction), "horizon_s": st.horizon_s,
                     "margin_m": st.margin_m, "window_s": ctrl.ctx.window_s, "rescale_direction": st.rescale_direction,
                     "sample_time_s": Ts, "qp_backend": st.qp_backend, "jerk_limited": bool(st.jerk_limited),
                     "jerk_feedback_gain": st.jerk_feedback_gain,
                     "evade": bool(st.evade), "decision_budget_s": st.decision_budget_s,
                     "decision_clock": st.decision_clock, "retime_first": bool(st.retime_first),
                     "evade_early": bool(st.evade_early)},
        "wall_time_s": time.perf_counter() - t_wall,
    }
    return AvoidanceRun(profile=profile, check=check, nominal_profile=nom_profile, summary=summary,
                        obstacle_tracks=tracks, distance_t_s=tf, distance_m=dist, executed_path_m=xyf,
                        nominal_path_m=nom.polyline(), plans=tuple(ctrl.plans),
                        step_time_s=tuple(ctrl.step_times_s), step_cpu_s=tuple(ctrl.step_cpu_s))


#: the final approach: the rows since the executed run last came within this of the goal (m)
GOAL_APPROACH_M = 0.5


def goal_reversal(poses: np.ndarray, v_mps: np.ndarray, t_s: np.ndarray, goal_m) -> float:
    """The fastest backing up (m/s, >= 0) over the final approach: the rows since the robot
    last came within ``GOAL_APPROACH_M`` of the goal, and at least the last 2 s (a stop that
    turns and docks again takes longer than 2 s)."""
    d = np.hypot(poses[:, 0] - goal_m[0], poses[:, 1] - goal_m[1])
    outside = np.nonzero(d > GOAL_APPROACH_M)[0]
    k0 = int(outside[-1]) if len(outside) else 0
    window = (np.arange(len(t_s)) >= k0) | (t_s >= t_s[-1] - 2.0 - 1e-9)
    return round(max(0.0, -float(np.min(v_mps[window]))), 9)


def step_time_stats(times_s, Ts: float) -> dict:
    """Wall-clock time of the controller's steps (s): median, p99, max, count and the share
    over the sample time ``Ts``."""
    t = np.asarray(times_s, dtype=float)
    if not len(t):
        return {"median": 0.0, "p99": 0.0, "max": 0.0, "n": 0, "over_sample_time": 0.0}
    return {"median": float(np.median(t)), "p99": float(np.quantile(t, 0.99)), "max": float(t.max()),
            "n": int(len(t)), "over_sample_time": float(np.mean(t > Ts))}


def fine_executed(poses: np.ndarray, vr: np.ndarray, vl: np.ndarray, Ts: float, D: float, sub: int = 10):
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
