"""Shared types of the avoidance stage: plans, observations, options, settings, the robot's
state at a decision and the decision context.

Every tunable of the stage is a field of :class:`AvoidanceSettings` with its unit; the other
modules of :mod:`toolkit.avoid` read them from there.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..errors import InputError
from ..kinematics import body_to_wheel_speeds
from ..scenario import Robot, Scenario

STRATEGIES = ("auto", "rescale", "replan", "none")
ACTIONS = ("speed_up", "slow_down", "replan", "none")
#: the avoidance strategies and the actions a decision takes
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





@dataclass(frozen=True)
class Observation:
    """What the robot knows of the moving obstacles at time ``t_s``: positions ``(K, 2)``,
    velocity estimates ``(K, 2)`` (constant-velocity predictor), radii ``(K,)``, their ids and
    ``excess_m`` ``(K,)``: how far the contact distance (robot radius + obstacle radius +
    clearance) exceeds N (m, >= 0; None: 0). Predicted distances are reported less the
    excess, so that comparing them with N means "N kept and no contact"."""

    t_s: float
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    ids: tuple = ()
    excess_m: np.ndarray | None = None

    def id_of(self, i: int):
        """The observation id of obstacle ``i`` (its index when no ids were given)."""
        return self.ids[i] if len(self.ids) > i else int(i)

    def predict(self, t) -> np.ndarray:
        """``(K, M, 2)`` predicted centres at times ``t`` (M,)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float)) - self.t_s
        return self.positions[:, None, :] + tt[None, :, None] * self.velocities[:, None, :]




#: the robot stands at the goal for a while after its plan arrives (it settles, and the run
#: ends a sample or more later): the monitor and the verification look this far beyond it (s)
SETTLE_S = 2.0

# ----------------------------------------------------------------------------- decisions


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
               "time_loss_s": finite_or_none(self.time_loss_s), "predicted_min_distance_m": finite_or_none(self.predicted_min_distance_m),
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


def finite_or_none(v):
    """``v`` rounded to 1e-6 if finite, else None (strict JSON)."""
    v = float(v)
    return round(v, 6) if math.isfinite(v) else None




@dataclass(frozen=True)
class AvoidanceSettings:
    """Every tunable of the avoidance stage, with its unit.

    Run level (the former keywords of ``run_avoidance``):

    cruise_fraction : the nominal profile uses this fraction of the wheel speed and
        acceleration limits (headroom to speed up; 1).
    horizon_s : monitor prediction horizon (s).
    margin_m : the avoidance plans for ``N + margin_m`` (accepts ``>= N + margin_m/2`` on the
        prediction), so sampling and tracking errors do not eat into ``N`` (m).
    window_s : rescaling QP window in plan time (s; None: ``horizon_s + 2``).
    rescale_direction : ``"any"``, ``"speed_up"`` or ``"slow_down"``.
    robot_radius_m : footprint radius for contact (m; None: half the wheel base + 0.025 m).
    max_duration_s : stop the run after this long (s; None: 3 x nominal + 60 s).
    retry_s : after a trigger with no feasible option the next decision is this much later (s).
    qp_backend : ``"osqp"`` or ``"cvxpy"``.
    nlp_window_s : re-optimisation window (s; None: ``window_s``).
    improve, improve_min_loss_s, improve_every_s, improve_gain_s : re-optimise a late plan
        that keeps N (s).
    jerk_limited : jerk-limited wheel filter (ruckig) instead of the speed/acceleration clip.
    evade : evasive manoeuvres when no re-timing or re-optimisation keeps N.
    jerk_feedback_gain : fraction of the deadbeat correction in the jerk filter's target (1).

    Decision internals (formerly magic numbers):

    verify_extra_s : a new plan is verified this long past the window or horizon (s).
    evade_inline_iterations : evasive manoeuvres join a decision only if the window NLP used
        at most this many IPOPT iterations (about 1.2 ms each), else the next sample's (1).
    evade_early : with a decision budget, the window NLP gets one start at a trigger (and at
        an improvement); if it ends without an answer (converged short of N, or at its
        iteration cap) no other start is tried: the evasive manoeuvres are tried in the same
        step with the budget left (if the budget cuts them, first at the next sample). A
        start the budget cut continues at the next sample, as without it. An unanswered
        start's iterate is kept as in any anytime solve: a later trigger on the same plan
        within half a window continues it as its one start. Without a budget it has no effect.
    best_effort_gain_m : a best-effort plan must beat the current plan's predicted closest
        approach by this much (m).
    retry_backoff_max : the retry delay grows to at most this many ``retry_s`` (1).
    improve_max_fails : at most this many unsuccessful improvement tries in a row (1).
    history_samples : the driven positions kept for the refuge search (samples).
    goal_tol_m : the run ends when the robot is this close to the goal and can stop (m).
    stop_tol_m : or this close, past the goal (it does not back up) (m).
    dock_s, dock_reach : within ``dock_s`` of the plan's arrival, once the goal is at most
        ``dock_reach`` braking distances (plus one step) ahead, the jerk-limited stop aims at
        the goal itself (ruckig's position interface per wheel, no reversal), not at the
        plan's poses (s, 1); within ``stop_tol_m`` of a goal no longer ahead it brakes
        straight. Near the end no backward target is commanded: ahead of the plan it brakes
        and waits, and after the plan's arrival a goal it cannot dock on (behind it, beside it,
        or too close for its speed) is re-approached: brake to rest, turn on the spot to
        face it, dock forward.
    settle_timeout_s : or this long after the plan's arrival, if it can stop (s).
    park_tol_m, park_tol_rad : holding at a refuge: within these of the rest pose the robot
        stays put (m, rad).

    static_margin_m : the nominal path is smoothed to keep this much more than the static
        clearance where it can (the room the command tracking needs) (m).
    nlp_static_margin_m : the re-optimised windows keep their nodes this far outside the
        static clearance (m).
    nlp_chain_overreach_m : polygons and map cells enter the window NLP as chains of discs
        on their edges (:mod:`toolkit.avoid.cover`) that reach at most this much beyond the
        clearance + margin band they cover; less: more discs, closer together (m).
    nlp_polygon_slots : static slots of the window NLP (circles and chain discs, nearest
        first) on a scene with polygons or a map; circle-only scenes keep 6 (1).
    static_guard : (off by default) before a command is sent its arc is checked against the
        static obstacles and the bounds; one that would enter them is replaced by the best of
        a few alternatives (the full deadbeat correction, the plan's own step, braking). In
        the bench it traded millimetre intrusions for robots braking beside an obstacle
        while the plan ran on (the plan's clock does not wait for the robot, so the error
        it caused came back as a larger correction). It stays off: with
        ``certify_executed`` every adopted plan's executed motion (over ``predict_s``) is
        certified before adoption, which is what keeps the clearance in the bench; the
        guard would be a last line for a measured pose that departs from the prediction
        (not measured in the bench).

    Sensing:

    max_obstacles : the window NLP is built for this many moving obstacles up front (None:
        one, rebuilt from the per-process cache when more are observed) (1).
    tracker_alpha, tracker_beta : the floors of the gains of the alpha-beta filter that
        estimates each observed obstacle's position and velocity (1; the gains start as a
        least-squares line fit's and fade to these, :mod:`toolkit.avoid.estimate`; 1 and 1:
        the last position and the backward difference). Lower: less noise in the
        prediction (at sigma = 0.02 m, 0.3 and 0.05 give a 3-s prediction error of about
        4 cm after 3 s of track, 0.8 and 0.5 about 24 cm), slower to follow a turn.
    tracker_forget_s : an obstacle not observed for this long is dropped (s).

    Real time:

    decision_budget_s : wall-clock budget of one :meth:`~toolkit.avoid.controller.AvoidanceController.step`'s
        decisions, from the step's start (s; None, the default: iteration caps only). The
        options are tried in order, cheap first, until it is spent; IPOPT and OSQP stop at it
        (an IPOPT iteration callback, OSQP's ``time_limit``), the plan in force stays, and a
        window NLP cut short is continued from its own iterate at the next sample. With a
        budget a run depends on the machine's speed and load, so it is no longer bit-
        reproducible; None keeps runs deterministic (tests, figures, the outside-loop
        identity). On a robot use about half the sample time (0.1 s for Ts = 0.2 s): the rest
        of the step (finishing the IPOPT iteration under way, checking its answer, the
        command) needs the margin.
    decision_clock : the clock the budget is measured on: ``"wall"`` (:func:`time.perf_counter`,
        what a robot needs) or ``"cpu"`` (the process's CPU time, :func:`time.process_time`:
        on a shared, loaded machine the decisions then get the CPU time they would have with a
        core to themselves, for bench figures of the algorithm; no real-time guarantee).
    improve_slice_s : with a decision budget, a step spends at most this long (on the decision
        clock) on an improvement (not urgent: the plan in force keeps N); a solve it cuts is
        continued from its iterate at the next sample, so an improvement is spread over a few
        steps and the steps stay short (s; None: the whole budget).
    retime_first : with ``auto``, a feasible re-timing is adopted at once, without the window
        NLP in that step; the NLP then tries from the next sample on (as an improvement,
        adopted only if it gains ``improve_gain_s`` and passes every check). Cheaper
        decisions, later arrivals.

    Executed-motion certificate:

    certify_executed : before a plan is adopted (a decision's option, an improvement, the
        return from a refuge) the motion the controller will execute on it (its tracker and
        jerk filter stepped on the plan, integrated as exact arcs) is certified against the
        static obstacles and the bounds; a plan whose executed motion would enter them is
        not adopted (the next option is taken). The same prediction must keep N from the
        observed obstacles (over ``verify``'s span, or up to ``SETTLE_S`` past an arrival at the
        goal; less each obstacle's contact excess), or the plan counts as infeasible (it can
        still be a best effort); a best effort counts at its executed distance when that is lower.
    predict_s : that prediction covers at most this long, or until the plan has arrived and
        the robot is at rest (s).
    noise_inflation_sigmas : the monitor, the re-timing QP and the re-optimisation take each
        obstacle's predicted distance shorter by this many times its tracker's estimated
        measurement noise (the RMS residual per coordinate, m; 0 with exact
        constant-velocity observations, so exact sensing is unaffected) (1).
    """

    cruise_fraction: float = 0.7
    horizon_s: float = 6.0
    margin_m: float = 0.05
    window_s: float | None = None
    rescale_direction: str = "any"
    robot_radius_m: float | None = None
    max_duration_s: float | None = None
    retry_s: float = 0.4
    qp_backend: str = "osqp"
    nlp_window_s: float | None = None
    improve: bool = True
    improve_min_loss_s: float = 1.0
    improve_every_s: float = 1.5
    improve_gain_s: float = 0.5
    jerk_limited: bool = True
    evade: bool = True
    jerk_feedback_gain: float = 0.5
    verify_extra_s: float = 2.0
    evade_inline_iterations: int = 40
    evade_early: bool = True
    best_effort_gain_m: float = 0.02
    retry_backoff_max: float = 3.0
    improve_max_fails: int = 4
    history_samples: int = 150
    goal_tol_m: float = 0.01
    stop_tol_m: float = 0.01
    dock_s: float = 3.0
    dock_reach: float = 1.3
    settle_timeout_s: float = 10.0
    park_tol_m: float = 0.05
    park_tol_rad: float = 0.3
    static_margin_m: float = 0.02
    nlp_static_margin_m: float = 0.02
    nlp_chain_overreach_m: float = 0.02
    nlp_polygon_slots: int = 24
    static_guard: bool = False
    max_obstacles: int | None = None
    tracker_alpha: float = 0.3
    tracker_beta: float = 0.05
    tracker_forget_s: float = 1.0
    decision_budget_s: float | None = None
    decision_clock: str = "wall"
    retime_first: bool = False
    improve_slice_s: float | None = 0.01
    certify_executed: bool = True
    predict_s: float = 12.0
    noise_inflation_sigmas: float = 2.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(f"{f.name} must be finite, got {v!r}")
        if not 0.05 <= self.cruise_fraction <= 1.0:
            raise InputError(f"cruise_fraction must be in [0.05, 1], got {self.cruise_fraction!r}")
        if not self.horizon_s > 0:
            raise InputError(f"horizon_s must be > 0, got {self.horizon_s!r}")
        if not self.margin_m >= 0:
            raise InputError(f"margin_m must be >= 0, got {self.margin_m!r}")
        if self.rescale_direction not in ("any", "speed_up", "slow_down"):
            raise InputError(f"rescale_direction must be 'any', 'speed_up' or 'slow_down', "
                             f"got {self.rescale_direction!r}")
        if self.qp_backend not in ("osqp", "cvxpy"):
            raise InputError(f"qp_backend must be 'osqp' or 'cvxpy', got {self.qp_backend!r}")
        if not 0.0 < self.jerk_feedback_gain <= 1.0:
            raise InputError(f"jerk_feedback_gain must be in (0, 1], got {self.jerk_feedback_gain!r}")
        for name in ("window_s", "nlp_window_s", "max_duration_s", "robot_radius_m", "improve_slice_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be > 0, got {v!r}")
        if not (0.0 < self.tracker_alpha <= 1.0 and 0.0 < self.tracker_beta <= 1.0):
            raise InputError(f"tracker_alpha and tracker_beta must be in (0, 1], got {self.tracker_alpha!r}, "
                             f"{self.tracker_beta!r}")
        if not self.tracker_forget_s > 0:
            raise InputError(f"tracker_forget_s must be > 0, got {self.tracker_forget_s!r}")
        if self.max_obstacles is not None and int(self.max_obstacles) < 1:
            raise InputError(f"max_obstacles must be >= 1, got {self.max_obstacles!r}")
        if not self.nlp_chain_overreach_m > 0:
            raise InputError(f"nlp_chain_overreach_m must be > 0, got {self.nlp_chain_overreach_m!r}")
        if int(self.nlp_polygon_slots) != self.nlp_polygon_slots or self.nlp_polygon_slots < 1:
            raise InputError(f"nlp_polygon_slots must be an integer >= 1, got {self.nlp_polygon_slots!r}")
        if not self.noise_inflation_sigmas >= 0:
            raise InputError(f"noise_inflation_sigmas must be >= 0, got {self.noise_inflation_sigmas!r}")
        if not self.predict_s > 0:
            raise InputError(f"predict_s must be > 0, got {self.predict_s!r}")
        if not self.retry_s > 0:
            raise InputError(f"retry_s must be > 0, got {self.retry_s!r}")
        if self.decision_clock not in ("wall", "cpu"):
            raise InputError(f"decision_clock must be 'wall' or 'cpu', got {self.decision_clock!r}")
        if self.decision_budget_s is not None and not (math.isfinite(self.decision_budget_s)
                                                       and self.decision_budget_s > 0):
            raise InputError(f"decision_budget_s must be > 0 (or None), got {self.decision_budget_s!r}")

    @classmethod
    def from_keywords(cls, base: "AvoidanceSettings | None" = None, **overrides) -> "AvoidanceSettings":
        """``base`` (default settings) with ``overrides``; an unknown name is an InputError."""
        names = {f.name for f in fields(cls)}
        bad = sorted(set(overrides) - names)
        if bad:
            raise InputError(f"unknown avoidance setting(s): {', '.join(bad)}")
        base = cls() if base is None else base
        return cls(**{**{n: getattr(base, n) for n in names}, **overrides})

    @property
    def rescale_window_s(self) -> float:
        """The rescaling QP window (s)."""
        return self.horizon_s + 2.0 if self.window_s is None else float(self.window_s)


@dataclass(frozen=True, eq=False)
class RobotState:
    """The robot at the time a new plan would apply (the next sample).

    ``pose`` (3,) m, m, rad; ``wheels`` the last wheel command ``(V_R, V_L)`` (m/s) and
    ``wheels_prev`` the one before it (None: same as ``wheels``); ``history`` the positions
    driven so far ``(n, 2)`` (m, oldest first); ``retrace`` the poses driven since an evasive
    manoeuvre left the path ``(n, 3)``; ``hints`` feasible re-timed plans, starts for the NLP.
    """

    pose: np.ndarray
    wheels: tuple[float, float]
    wheels_prev: tuple[float, float] | None = None
    history: np.ndarray | None = None
    retrace: np.ndarray | None = None
    hints: tuple = ()


@dataclass
class DecisionContext:
    """What a decision needs besides the plan and the observation (one per run; mutable:
    ``pending_evade`` carries an evasive manoeuvre deferred to the next sample).

    ``qp`` is the run's :class:`toolkit.avoid.rescale.RescaleQP` and ``nlp`` its
    :class:`toolkit.avoid.replan.ReplanNLP` (None when the strategy does not use them).
    ``deadline_s``: the time on ``clock`` (:func:`time.perf_counter` or
    :func:`time.process_time`) the current step's decisions must end by (inf: no budget);
    ``continue_next``: a decision was cut by it (decide again at the
    next sample, the window NLP continuing from its iterate). ``retime_first``: with
    ``auto``, adopt a feasible re-timing without the window NLP, setting ``improve_next`` (the
    NLP tries to improve on it from the next sample). ``evade_early``: see
    :class:`AvoidanceSettings` (the controller copies it from there; False here, so that a
    context built by hand decides as before the setting existed) and :attr:`evades_early`.
    """

    scenario: Scenario
    robot: Robot
    safety_m: float
    margin_m: float
    horizon_s: float
    window_s: float
    rescale_direction: str
    verify_s: float = 10.0
    evade: bool = True
    evade_inline_iterations: int = 40
    evade_early: bool = False
    pending_evade: bool = False
    jerk_limited: bool = False
    best_effort_gain_m: float = 0.02
    nlp_static_margin_m: float = 0.02
    nlp_chain_overreach_m: float = 0.02
    qp: Any = None
    nlp: Any = None
    deadline_s: float = math.inf
    continue_next: bool = False
    clock: Any = time.perf_counter
    retime_first: bool = False
    improve_slice_s: float | None = 0.01
    improve_next: bool = False

    @property
    def evades_early(self) -> bool:
        """Whether the window NLP gets one start and evasive manoeuvres follow at once when it
        fails: ``evade_early`` with evasion on and a decision budget."""
        return bool(self.evade and self.evade_early and math.isfinite(self.deadline_s))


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
    events (kind, start time, polyline), for figures; ``step_time_s`` / ``step_cpu_s``: the
    wall-clock and CPU time of each controller step (s, one per sample).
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
    step_time_s: tuple = ()
    step_cpu_s: tuple = ()

