"""The online avoidance controller: one call per sample time, measured pose and observed
obstacles in, wheel speeds out.

:class:`AvoidanceController` holds the plan (the nominal plan at first) and, at each
:meth:`~AvoidanceController.step`:

1. estimates each observed obstacle's position and velocity
   (:class:`toolkit.avoid.estimate.ObstacleTracker`, an alpha-beta filter per id that
   tolerates noise and missed samples; the scenario's own moving obstacles are never used);
2. computes the wheel command for ``[t_k, t_k+1)`` that follows the current plan (the
   one-sample deadbeat arc, through the jerk-limited wheel filter or the speed and
   acceleration clip, :mod:`toolkit.avoid.filter`);
3. runs the monitor (Eqs 5-6, :mod:`toolkit.avoid.monitor`) on the plan from ``t_k+1`` and,
   on a trigger, takes a decision (:func:`toolkit.avoid.decision.decide`) that applies from
   ``t_k+1``: the command over ``[t_k, t_k+1)`` is already fixed, so a decision only has to
   finish within the sample time.

Decisions are bounded by iteration caps (IPOPT at most 45 iterations per start, no new start
after 70; the rescaling QP's ADMM caps), deterministic so that runs repeat exactly; a solve
that ends without an answer leaves the current plan in force and the next sample continues
(the window NLP warm-starts from its last iterate, the evasive manoeuvres are deferred to the
next sample when the window NLP used many iterations, the return from a refuge is spread
over samples). With ``decision_budget_s`` (a wall-clock budget per step, or CPU time with
``decision_clock="cpu"``) a step's decisions also end at the budget: the options are tried
cheap first until it is spent, IPOPT and OSQP stop at it, the plan in force stays, and a
window NLP cut short continues from its own iterate at the next sample (anytime); runs then
depend on the machine's speed and load. The default (None) keeps them deterministic.
``step_times_s`` and ``step_cpu_s`` hold each step's wall-clock and CPU time;
``bench/encounters.py`` reports them.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, ToolkitError
from ..geometry import CERT_TOL_M
from ..kinematics import integrate_arcs
from ..motion import arcs_from_commands, certify_motion
from ..scenario import Scenario
from ..timing import validate_robot
from .decision import choice_reason, choose, decide, why_not
from .estimate import ObstacleTracker
from .filter import WheelJerkFilter, arc_step, deadbeat_command, jerk_target, parked, rest_reachable, step_command
from .clearance import positions_on_arcs
from .monitor import predict_clearance, robot_radius, segment_min
from .nominal import nominal_trajectory
from .evade import resume_option
from .replan import ReplanNLP, replan_option
from .rescale import RescaleQP
from .types import (
    SETTLE_S,
    STRATEGIES,
    SUBSTEPS,
    AvoidanceSettings,
    DecisionContext,
    Observation,
    Option,
    RobotState,
    Trajectory,
    finite_or_none,
)

__all__ = ["Command", "AvoidanceController"]


@dataclass(frozen=True)
class Command:
    """Wheel speeds to hold over ``[t_s, t_s + Ts)`` (m/s); ``done``: at the goal, at rest
    (the speeds are zero); ``event``: the decision taken at this step (a dict as in the
    run's ``events``), or None."""

    v_right_mps: float
    v_left_mps: float
    done: bool = False
    event: dict | None = None


class AvoidanceController:
    """Online moving-obstacle avoidance for one run (see the module docstring).

    ``AvoidanceController(scenario, path_m=None, *, strategy="auto", **settings)``: the
    scenario gives the robot, the safety distance N, the static obstacles and the bounds
    (its ``moving_obstacles`` are not used); ``path_m`` the path to drive (or ``nominal=``
    a precomputed :func:`toolkit.avoid.nominal.nominal_trajectory` result); ``settings`` the
    fields of :class:`~toolkit.avoid.types.AvoidanceSettings` (or ``settings=`` one).
    The robot starts from rest at the path's start, facing along it.
    """

    def __init__(self, scenario: Scenario, path_m=None, *, strategy: str = "auto", nominal=None,
                 settings: AvoidanceSettings | None = None, **overrides):
        if strategy not in STRATEGIES:
            raise InputError(f"strategy must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
        self.settings = st = AvoidanceSettings.from_keywords(settings, **overrides)
        self.scenario = scenario
        self.strategy = strategy
        self.robot = robot = validate_robot(scenario.robot)
        if nominal is None:
            if path_m is None:
                raise InputError("path_m: give a path (or nominal=)")
            nominal = nominal_trajectory(path_m, scenario, st.cruise_fraction, static_margin_m=st.static_margin_m)
        self.nominal = nominal
        self.safety_m = float(scenario.safety_distance_m)
        self.robot_radius_m = robot_radius(robot) if st.robot_radius_m is None else float(st.robot_radius_m)
        self.ctx = DecisionContext(scenario=scenario, robot=robot, safety_m=self.safety_m, margin_m=float(st.margin_m),
                                   horizon_s=float(st.horizon_s), window_s=st.rescale_window_s,
                                   rescale_direction=st.rescale_direction, evade=bool(st.evade),
                                   evade_inline_iterations=int(st.evade_inline_iterations),
                                   evade_early=bool(st.evade_early),
                                   jerk_limited=bool(st.jerk_limited), best_effort_gain_m=float(st.best_effort_gain_m),
                                   nlp_static_margin_m=float(st.nlp_static_margin_m),
                                   nlp_chain_overreach_m=float(st.nlp_chain_overreach_m),
                                   retime_first=bool(st.retime_first))
        # a new plan must keep N over the window and a little beyond, not just the horizon
        self.ctx.verify_s = max(self.ctx.window_s, self.ctx.horizon_s) + st.verify_extra_s
        if strategy in ("auto", "rescale", "replan"):
            self.ctx.qp = RescaleQP(backend=st.qp_backend)
        self._nlp_obstacles = 0
        if strategy in ("auto", "replan"):
            self._size_nlp(max(1, int(st.max_obstacles or 1)))
        self.tracker = ObstacleTracker(st.tracker_alpha, st.tracker_beta, st.tracker_forget_s)
        self.jfilter = WheelJerkFilter.for_robot(robot) if st.jerk_limited else None
        # the prediction of the executed motion steps its own filter (the live one untouched)
        self._shadow_filter = WheelJerkFilter.for_robot(robot) if st.jerk_limited else None
        nom = nominal[0]
        self.plan: Trajectory = nom
        # the stop aims at the path's end, not at a re-optimised plan's (which may end up to
        # a centimetre off it, and the offsets of successive plans add up)
        self.goal_xy = np.array([nom.x[-1], nom.y[-1]])
        self.k = 0
        self.poses: list[np.ndarray] = []
        self.prev = (0.0, 0.0)
        self.prev2 = (0.0, 0.0)  # the command before prev (the final row's jerk check)
        self.acc = (0.0, 0.0)  # wheel accelerations of the jerk filter's state (m/s^2)
        self.filtered = 0
        self.max_change = 0.0
        self.clipped = 0
        self.guarded = 0  # commands the static guard replaced
        self.rejected_static = 0  # plans not adopted: their executed motion fails the static certificate
        self.rejected_moving = 0  # plans not taken as feasible: their executed motion comes within N
        self.events: list[dict] = []
        self.reasons: list[str] = []
        self.plans: list[dict] = []
        self.decision_times_s: list[float] = []
        # wall-clock and CPU time of every step() (s; index = sample), for the real-time figures
        self.step_times_s: list[float] = []
        self.step_cpu_s: list[float] = []
        self._retry_at = -math.inf
        self._fails = 0  # consecutive decisions without a feasible option (retries back off)
        self._next_improve = -math.inf
        self._improve_fails = 0
        self._stash = None  # (plan, time, pose index) held before an evasive manoeuvre, to return to
        self._next_resume = -math.inf
        self._in_episode = False  # strategy "none" / infeasible: log once per episode

    @property
    def start_pose(self) -> np.ndarray:
        """The pose the run starts from: the path's start, facing along it."""
        nom = self.nominal[0]
        return np.array([nom.x[0], nom.y[0], nom.theta[0]])

    def _size_nlp(self, n_obstacles: int) -> None:
        """The window NLP for ``n_obstacles`` (rebuilt, from the per-process cache, when more appear)."""
        if n_obstacles <= self._nlp_obstacles:
            return
        st = self.settings
        window = self.ctx.window_s if st.nlp_window_s is None else st.nlp_window_s
        # polygons and map cells take more static slots (chains of discs on their edges)
        n_static = 6 if self.scenario.polygon_set is None else int(st.nlp_polygon_slots)
        self.ctx.nlp = ReplanNLP(self.robot, n_obstacles=n_obstacles, window_s=window, n_static=n_static).prepare()
        self._nlp_obstacles = n_obstacles

    def is_done(self, t_s: float, pose) -> bool:
        """At the goal and slow enough to stop within one step (or long after the plan's
        arrival and able to stop): the run ends at ``t_s`` at rest."""
        plan = self.plan
        if t_s < plan.t_end - 1e-9:
            return False
        pose = np.asarray(pose, dtype=float)
        to_goal = self.goal_xy - pose[:2]
        gap = float(np.hypot(*to_goal))
        # overshot (the goal behind the robot), but close: the robot does not back up
        behind = float(to_goal @ [math.cos(pose[2]), math.sin(pose[2])]) <= 0.0 and gap < self.settings.stop_tol_m
        slow = rest_reachable(self.prev, self.prev2, self.robot, self.jfilter is not None)
        return bool(slow and (gap < self.settings.goal_tol_m or behind
                              or t_s > plan.t_end + self.settings.settle_timeout_s))

    def step(self, t_s: float, pose, observations=()) -> Command:
        """The command for ``[t_s, t_s + Ts)`` from the measured ``pose`` ``(x_m, y_m,
        theta_rad)`` and the obstacles observed at ``t_s`` (dicts ``{"id", "t_s", "x_m",
        "y_m", "radius_m"}``; no velocities, no future). With ``decision_budget_s`` its
        decisions end that long after the call (wall clock)."""
        started = time.perf_counter(), time.process_time()
        est = self.tracker.update(float(t_s), observations)
        # radius-aware: how far each obstacle's contact distance exceeds N
        contact = self.robot_radius_m + est.radii + self.scenario.clearance_m
        # noisy observations: the distances are judged this much shorter (0 when exact)
        unsure = self.settings.noise_inflation_sigmas * self.tracker.noise_m
        est = Observation(est.t_s, est.positions, est.velocities, est.radii, est.ids,
                          np.maximum(contact - self.safety_m, 0.0) + unsure)
        return self.step_estimated(t_s, pose, est if len(est.positions) else None, started=started)

    def step_estimated(self, t_s: float, pose, obs: Observation | None, *, started=None) -> Command:
        """:meth:`step` with the obstacle estimate given (positions, velocities, radii at
        ``t_s``; None or empty: no moving obstacle known). ``started``: the step's
        ``(perf_counter, process_time)`` at its start (default: now)."""
        started = (time.perf_counter(), time.process_time()) if started is None else started
        budget = self.settings.decision_budget_s
        cpu = self.settings.decision_clock == "cpu"
        self.ctx.clock = time.process_time if cpu else time.perf_counter
        self.ctx.deadline_s = math.inf if budget is None else started[1 if cpu else 0] + budget
        cmd = self._step(t_s, pose, obs)
        self.step_times_s.append(time.perf_counter() - started[0])
        self.step_cpu_s.append(time.process_time() - started[1])
        return cmd

    def _step(self, t_s: float, pose, obs: Observation | None) -> Command:
        t = float(t_s)
        pose = np.asarray(pose, dtype=float).copy()
        if self.is_done(t, pose):
            return Command(0.0, 0.0, True, None)
        self.poses.append(pose.copy())
        n_ev = len(self.events)
        K = 0 if obs is None else len(obs.positions)
        robot = self.robot
        Ts = robot.sample_time_s
        if self.k == 0 and K:
            self._log_start_inside(pose, obs)
        vr, vl = self._command(t, pose)
        nxt = integrate_arcs(pose, [vr], [vl], Ts, robot.wheel_base_m)[1]
        # monitor (Eqs 5-6) on the plan from t_k+1, with the observation at t_k
        if K:
            if self.strategy in ("auto", "replan"):
                self._size_nlp(K)
            self._monitor(t, obs, nxt, (vr, vl))
        self.prev2, self.prev = self.prev, (vr, vl)
        self.k += 1
        for ev in self.events[n_ev:]:
            ev["obstacle_id"] = obs.id_of(ev["obstacle"])
        event = self.events[-1] if len(self.events) > n_ev else None
        return Command(float(vr), float(vl), False, event)

    # ------------------------------------------------------------------ the command

    def _command(self, t: float, pose: np.ndarray) -> tuple[float, float]:
        """The wheel command for ``[t, t + Ts)`` that follows the current plan."""
        vr, vl, acc, change, was_clipped = self._track(self.plan, t, pose, self.prev, self.acc, self.jfilter)
        if self.jfilter is None:
            self.clipped += was_clipped
        else:
            self.filtered += change > 1e-9
            self.max_change = max(self.max_change, change)
        if self.settings.static_guard:
            (vr, vl), acc = self._guard(pose, (vr, vl), acc, self._guard_candidates(self.plan, t, pose))
        if self.jfilter is not None:
            self.acc = acc
        return vr, vl

    def _track(self, plan: Trajectory, t: float, pose: np.ndarray, prev, acc, jfilter, refs=None):
        """The tracking command for ``[t, t + Ts)`` on ``plan`` from ``pose`` with the wheel
        state ``prev`` (m/s) and ``acc`` (m/s^2; jerk filter), without side effects:
        ``(vr, vl, acc_next, filter_change, clipped)``. The live loop and the prediction of
        the executed motion (:meth:`predict_executed`) both use it. ``refs``: the plan's
        poses at ``t`` and ``t + Ts`` (``plan.sample([t, t + Ts])[:, :3]``) if known."""
        robot = self.robot
        Ts = robot.sample_time_s
        if refs is None:
            refs = plan.sample([t, t + Ts])[:, :3]
        if not math.isinf(plan.t_end) and (plan.x[-1] != self.goal_xy[0] or plan.y[-1] != self.goal_xy[1]):
            # a re-optimised plan may end beside the path's end: over its last dock_s the
            # reference is shifted onto the path's end, linearly in time
            w = np.clip((np.array([t, t + Ts]) - (plan.t_end - self.settings.dock_s)) / self.settings.dock_s, 0.0, 1.0)
            refs = np.array(refs, dtype=float)
            refs[:, :2] += w[:, None] * (self.goal_xy - (plan.x[-1], plan.y[-1]))[None, :]
        ref_now, ref = refs[0], refs[1]
        if (math.isinf(plan.t_end) and t + Ts > plan.t_last
                and parked(pose, ref, self.settings.park_tol_m, self.settings.park_tol_rad)):
            # holding at a refuge: stay put (a deadbeat pose correction at rest would have to
            # turn on the spot to fix a lateral error of millimetres, and cycles)
            ref = ref_now = pose.copy()
        docking = not math.isinf(plan.t_end) and t + Ts >= plan.t_end - self.settings.dock_s
        arrived = not math.isinf(plan.t_end) and t + Ts >= plan.t_end - 1e-9
        if jfilter is None:
            vr, vl, was_clipped = step_command(pose, ref, prev, robot)
            if arrived and math.hypot(self.goal_xy[0] - pose[0], self.goal_xy[1] - pose[1]) >= self.settings.stop_tol_m:
                # arrived but not at the goal: onto it forward (not the deadbeat to the plan's heading)
                vr, vl, was_clipped = self._reapproach_clipped(pose, prev)
            elif docking and vr + vl < 0:
                vr, vl, was_clipped = step_command(pose, pose, prev, robot)
            return vr, vl, None, 0.0, was_clipped
        target = jerk_target(pose, ref_now, ref, robot, self.settings.jerk_feedback_gain)
        if docking and target[0] + target[1] < 0:
            # near the end no backward target: ahead of the plan the robot brakes and waits
            target = (0.0, 0.0)
        docked = self._dock(plan, pose, prev, acc, jfilter, arrived) if docking else None
        (vr, vl), acc = docked if docked is not None else jfilter.step(prev, acc, target)
        change = max(abs(vr - target[0]), abs(vl - target[1]))
        return vr, vl, acc, change, False

    def _guard_candidates(self, plan: Trajectory, t: float, pose: np.ndarray):
        """Alternative targets for the static guard: the full correction, the plan's own step, rest."""
        robot = self.robot
        ref = plan.sample(t + robot.sample_time_s)[0, :3]
        if self.jfilter is None:
            return [step_command(pose, p, self.prev, robot)[:2] for p in (ref, pose)]
        ref_now = plan.sample(t)[0, :3]
        return [deadbeat_command(pose, ref, robot), deadbeat_command(ref_now, ref, robot), (0.0, 0.0)]

    def _dock(self, plan: Trajectory, pose, prev, acc, jfilter, arrived: bool = False):
        """The jerk-limited stop at the goal itself (ruckig's position interface per wheel),
        once the goal is ahead and about a braking distance away (so that it stops there,
        neither short nor past it); straight braking within ``stop_tol_m`` of a goal that is
        no longer ahead; None otherwise (farther off, the deadbeat correction). Once the plan
        has ``arrived`` the robot docks from any distance, and where it cannot (the goal
        behind or beside it, or too fast to stop on the arc through it) it re-approaches
        (:meth:`_reapproach`)."""
        st = self.settings
        goal = self.goal_xy
        gap = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        dist = np.array(wheel_distances_to(pose, goal, self.robot.wheel_base_m))
        if arrived and turning_in_place(prev):
            return self._reapproach(pose, prev, acc, jfilter)
        if np.any(dist <= 0.0):
            if gap < st.stop_tol_m:
                # at (or just past, or beside) the goal: brake straight, never turn or back up
                return jfilter.step(prev, acc, (0.0, 0.0))
            return self._reapproach(pose, prev, acc, jfilter) if arrived else None
        brake = jfilter.braking_distances(prev, acc)
        step_m = max(abs(prev[0]), abs(prev[1])) * self.robot.sample_time_s
        if not arrived and float(np.max(dist)) > st.dock_reach * float(np.max(np.abs(brake))) + step_m:
            return None
        docked = jfilter.dock(prev, acc, dist)
        if docked is None and np.all(dist <= np.abs(brake)) and (gap < st.stop_tol_m or not arrived):
            # too fast to stop at the goal without reversing (the time-optimal stop rides the
            # braking limit): brake along the current arc, overshooting by millimetres
            return jfilter.step(prev, acc, (0.0, 0.0))
        if docked is None and arrived:
            return self._reapproach(pose, prev, acc, jfilter)
        return docked

    def _reapproach(self, pose, prev, acc, jfilter):
        """After the plan's arrival, a goal the robot cannot dock on from where it is (behind
        it, beside it, or too close for its speed): brake to rest, turn on the spot to face
        the goal (the wheels in opposite directions, body speed zero), then :meth:`_dock`
        drives forward onto it. The brake is each wheel's time-optimal stop: a wheel still
        decelerating hard overshoots below zero for a moment (the jerk limit), so after a
        jump of the measured pose the body speed can dip below zero while braking."""
        if not (at_rest(prev, acc) or turning_in_place(prev)):
            return jfilter.step(prev, acc, (0.0, 0.0))
        half_m = 0.5 * bearing_error(pose, self.goal_xy) * self.robot.wheel_base_m
        turned = jfilter.dock(prev, acc, (half_m, -half_m))
        return turned if turned is not None else jfilter.step(prev, acc, (0.0, 0.0))

    def _reapproach_clipped(self, pose, prev):
        """After the plan's arrival, for the speed and acceleration clip (no jerk filter): the
        arc through the goal while the goal is ahead on one (both wheels forward), else brake
        to rest and turn on the spot to face it; each wheel no faster than it can still stop
        on its remaining distance."""
        robot = self.robot
        dist = np.array(wheel_distances_to(pose, self.goal_xy, robot.wheel_base_m))
        if not np.all(dist > 0.0):
            if not (at_rest(prev, None) or turning_in_place(prev)):
                return step_command(pose, pose, prev, robot)  # brake: each wheel towards 0, no sign change
            half_m = 0.5 * bearing_error(pose, self.goal_xy) * robot.wheel_base_m
            dist = np.array([half_m, -half_m])  # turn on the spot
        Ts = robot.sample_time_s
        dmax = robot.max_wheel_accel_mps2 * Ts * (1 - 1e-9)
        far_m = float(np.max(np.abs(dist)))
        if far_m < 1e-12:
            return 0.0, 0.0, False
        # the deadbeat speeds, scaled together (the same arc) to what can stop in time
        scale = min(1.0, stoppable_speed(far_m, dmax, Ts) * Ts / far_m)
        out = [min(max(scale * d / Ts, p - dmax), p + dmax) for d, p in zip(dist, prev)]
        vmax = robot.max_wheel_speed_mps * (1 - 1e-9)
        return min(max(out[0], -vmax), vmax), min(max(out[1], -vmax), vmax), scale < 1.0

    def predict_executed(self, plan: Trajectory, t1: float, pose1, prev, acc):
        """The motion the controller will execute on ``plan`` from ``t1`` (pose ``pose1``,
        last wheel command ``prev`` m/s, filter acceleration ``acc`` m/s^2) if no new
        decision comes: the tracker (and jerk filter, a separate generator so the live one is
        untouched) stepped on the plan and its commands integrated as exact arcs, for
        ``predict_s`` or until the plan has arrived and the robot is at rest.
        Returns :class:`toolkit.motion.Arcs`."""
        robot, st = self.robot, self.settings
        Ts, D = robot.sample_time_s, robot.wheel_base_m
        jf = self._shadow_filter
        pose = np.asarray(pose1, dtype=float).copy()
        prev = tuple(prev)
        acc = None if acc is None else tuple(acc)
        n_max = max(1, int(math.ceil(st.predict_s / Ts)))
        t_rest = plan.t_end if not math.isinf(plan.t_end) else plan.t_last
        refs = plan.sample(t1 + Ts * np.arange(n_max + 1))[:, :3]
        vrs, vls = [], []
        for k in range(n_max):
            t = t1 + k * Ts
            vr, vl, acc, _, _ = self._track(plan, t, pose, prev, acc, jf, refs[k:k + 2])
            vrs.append(vr)
            vls.append(vl)
            pose = arc_step(pose, vr, vl, Ts, D)
            prev = (vr, vl)
            if t + Ts > t_rest + 1e-9 and abs(vr) + abs(vl) < 1e-9:
                break
        return arcs_from_commands(np.asarray(pose1, dtype=float), vrs, vls, Ts, D)

    def executed_gap(self, arcs) -> float:
        """Least static clearance and bounds margin (m) of an executed motion ``arcs`` (as
        :meth:`predict_executed` returns; negative: it would enter a static obstacle's
        clearance or leave the bounds; NaN counts as -inf)."""
        cert = certify_motion(arcs, self.scenario, check_goal=False)
        gap = min(cert.min_clearance_m, cert.bounds_margin_m)
        return gap if math.isfinite(gap) or gap == math.inf else -math.inf

    def executed_clearance(self, arcs, obs: Observation, t1: float, span_s: float) -> float:
        """Least predicted centre distance (m, less each obstacle's contact excess) from the
        executed motion ``arcs`` (starting at ``t1``) to the observed obstacles over ``span_s``
        (held at its last pose after its end), on the fine grid, linear in between; NaN counts
        as -inf."""
        if not len(obs.positions):
            return math.inf
        Ts, D = self.robot.sample_time_s, self.robot.wheel_base_m
        t = np.linspace(0.0, span_s, int(round(span_s / Ts)) * SUBSTEPS + 1)
        vr = arcs.v_mps + 0.5 * D * arcs.omega_radps
        vl = arcs.v_mps - 0.5 * D * arcs.omega_radps
        xy = positions_on_arcs(arcs.poses, vr, vl, Ts, D, t)
        d, _ = segment_min(xy[None] - obs.predict(t1 + t))
        if obs.excess_m is not None:
            d = d - obs.excess_m
        least = float(np.min(d))
        return least if not math.isnan(least) else -math.inf

    def _static_gap(self, pose, vr: float, vl: float) -> float:
        """Least static clearance and bounds margin (m) of the arc the command drives."""
        cert = certify_motion(arcs_from_commands(pose, [vr], [vl], self.robot.sample_time_s, self.robot.wheel_base_m),
                              self.scenario, check_goal=False)
        return min(cert.min_clearance_m, cert.bounds_margin_m)

    def _guard(self, pose, command, acc, candidates):
        """``(command, filter acceleration)``: the command, or if its arc would enter a static
        obstacle's clearance or leave the bounds, the best alternative (through the jerk
        filter when there is one, so the limits still hold)."""
        gap = self._static_gap(pose, *command)
        if gap >= 0.0:
            return command, acc
        best = (command, acc, gap)
        for target in candidates:
            cand, cand_acc = ((tuple(target), None) if self.jfilter is None
                              else self.jfilter.step(self.prev, self.acc, target))
            g = self._static_gap(pose, *cand)
            if g > best[2]:
                best = (cand, cand_acc, g)
            if g >= 0.0:
                break
        if best[0] is not command:
            self.guarded += 1
        return best[0], best[1]

    # ------------------------------------------------------------------ monitor and decisions

    def _log_start_inside(self, pose: np.ndarray, obs: Observation) -> None:
        N = self.safety_m
        d0 = np.hypot(*(obs.positions - pose[:2]).T)
        for i in np.nonzero(d0 < N)[0]:
            msg = (f"obstacle {int(i)} starts inside the safety distance: {d0[i]:.3f} m < N = {N:.3f} m "
                   f"(breach of {N - d0[i]:.3f} m at t = 0)")
            self.reasons.append(msg)
            self.events.append({"t_s": 0.0, "obstacle": int(i), "predicted_min_distance_m": round(float(d0[i]), 6),
                                "action": "none", "solve_time_s": 0.0, "reason": msg, "time_loss_s": 0.0})

    def _state(self, nxt, wheels, **extra) -> RobotState:
        return RobotState(pose=nxt, wheels=wheels, wheels_prev=self.prev, **extra)

    def _monitor(self, t: float, obs: Observation, nxt: np.ndarray, wheels: tuple[float, float]) -> None:
        st, Ts, N = self.settings, self.robot.sample_time_s, self.safety_m
        t1 = t + Ts
        d_pred, t_pred = predict_clearance(self.plan, obs, t1, st.horizon_s)
        i_min = int(np.argmin(d_pred))
        trig = bool(d_pred[i_min] < N)
        if not trig:
            self._in_episode = False
        if trig and (self.strategy == "none" or t < self._retry_at - 1e-9):
            if not self._in_episode:
                self.events.append({"t_s": round(t, 6), "obstacle": i_min,
                                    "predicted_min_distance_m": round(float(d_pred[i_min]), 6), "action": "none",
                                    "solve_time_s": 0.0, "time_loss_s": 0.0,
                                    "reason": ("strategy none: no avoidance" if self.strategy == "none" else
                                               "no feasible option at the last decision: keeping the plan"),
                                    "predicted_at_s": round(float(t_pred[i_min]), 6)})
                self._in_episode = True
        elif trig:
            self._trigger(t, obs, nxt, wheels, d_pred, t_pred, i_min)
        elif self._stash is not None and math.isinf(self.plan.t_end) and t >= self._next_resume - 1e-9:
            self._resume(t, obs, nxt, wheels, d_pred, t_pred, i_min)
        elif (st.improve and self.strategy in ("auto", "replan") and self.plan.kind != "nominal"
              and self._improve_fails < st.improve_max_fails and not math.isinf(self.plan.t_end)
              and self.plan.t_end - self.nominal[0].t_end > st.improve_min_loss_s and t >= self._next_improve - 1e-9):
            self._improve(t, obs, nxt, wheels, d_pred, t_pred, i_min)

    def _trigger(self, t, obs, nxt, wheels, d_pred, t_pred, i_min) -> None:
        """A predicted breach of N: decide (see :func:`toolkit.avoid.decision.decide`)."""
        st, Ts, N, ctx = self.settings, self.robot.sample_time_s, self.safety_m, self.ctx
        t1 = t + Ts
        t_dec = time.perf_counter()
        history = np.array(self.poses[-st.history_samples:])[:, :2]
        chosen, options = decide(self.strategy, self.plan, obs, t1, self._state(nxt, wheels, history=history), ctx,
                                 current_min_m=float(d_pred[i_min]))
        while chosen is not None and not self._executed_ok(chosen, t1, nxt, wheels, obs):
            chosen = choose(options, float(d_pred[i_min]), ctx)
            if chosen is not None and "executed_min_distance_m" in chosen.detail:
                continue  # predicted already (a best effort at its executed distance): no new work
            if chosen is not None and ctx.clock() >= ctx.deadline_s:
                # the budget is spent: the plan stays, decide again next sample
                chosen, ctx.continue_next = None, True
        solve = time.perf_counter() - t_dec
        self.decision_times_s.append(solve)
        ev = {"t_s": round(t, 6), "obstacle": i_min, "predicted_min_distance_m": round(float(d_pred[i_min]), 6),
              "predicted_at_s": round(float(t_pred[i_min]), 6), "solve_time_s": solve,
              "options": [o.to_dict() for o in options]}
        if chosen is not None:
            mode = chosen.detail.get("mode")
            if mode == "evade" and self._stash is None:
                # the plan to return to once the obstacle has passed, and where it was left
                self._stash = (self.plan, t1, len(self.poses))
                self._next_resume = t + st.retry_s
            self.plan = chosen.plan
            ev.update(action=chosen.action, time_loss_s=finite_or_none(chosen.time_loss_s),
                      new_predicted_min_distance_m=finite_or_none(chosen.predicted_min_distance_m))
            if mode in ("evade", "resume"):
                ev["mode"] = mode
            self.plans.append(plan_record(t1, self.plan, chosen.action))
            if chosen.feasible:
                self._fails = 0
                if ctx.improve_next:  # a re-timing adopted first: the window NLP tries from the next sample
                    self._next_improve, self._improve_fails = t + Ts, 0
                ev["reason"] = choice_reason(self.strategy, chosen, options)
                self._in_episode = False
            else:  # best effort: keep deciding, as after a trigger with no option at all
                why = "; ".join(why_not(options))
                ev["best_effort"] = True
                short = N - chosen.predicted_min_distance_m
                # a best effort above N misses only the margin a feasible option must keep
                outcome = (f"the safety distance will be breached by {short:.3f} m" if not short <= 0.0 else
                           f"N is kept on the prediction, but not N + margin/2 = {N + 0.5 * ctx.margin_m:.3f} m")
                ev["reason"] = (f"no option keeps N = {N:.3f} m ({why}); best effort: {chosen.action}"
                                f"{' (' + mode + ')' if mode else ''} predicted at "
                                f"{chosen.predicted_min_distance_m:.3f} m against {d_pred[i_min]:.3f} m for "
                                f"the plan: {outcome}")
                self._in_episode = True
            if not math.isinf(self.plan.t_end):
                self._stash = None
        else:
            why = "; ".join(why_not(options)) or "no option evaluated"
            ev.update(action="none", time_loss_s=0.0,
                      reason=(f"no option keeps N = {N:.3f} m ({why}); keeping the plan: the safety "
                              f"distance will be breached (predicted {d_pred[i_min]:.3f} m, "
                              f"{N - d_pred[i_min]:.3f} m short)"
                              + ("; evasive manoeuvres are tried at the next sample" if ctx.pending_evade else "")))
            self._in_episode = True
        if chosen is None or not chosen.feasible:
            # decide again later, backing off (at the next sample if evasive manoeuvres wait)
            self._fails += 1
            self._retry_at = t + (Ts if ctx.pending_evade or ctx.continue_next else
                                  min(st.retry_s * 2 ** max(self._fails - 2, 0), st.retry_backoff_max * st.retry_s))
        self.events.append(ev)

    def _executed_ok(self, opt: Option, t1: float, nxt, wheels, obs: Observation | None = None) -> bool:
        """The option's plan, as the controller would execute it from ``t1``, keeps the
        static clearance and the bounds (:meth:`executed_gap`; if not, the option is marked
        infeasible and unusable) and, for a feasible option, N from the obstacles ``obs``
        (:meth:`executed_clearance`; if not, it is marked infeasible, still usable as a best
        effort at that distance). A best effort's distance becomes its executed one when that
        is lower (False then, so that the choice is made again on it; once per option).
        True when the check is off."""
        if not self.settings.certify_executed or opt.plan is None:
            return True
        if "executed_min_distance_m" in opt.detail:  # checked already at this decision
            return opt.feasible or opt.usable
        try:
            arcs = self.predict_executed(opt.plan, t1, nxt, wheels, self.acc)
        except ToolkitError:  # a prediction that fails cannot certify the plan
            arcs = None
        gap = -math.inf if arcs is None else self.executed_gap(arcs)
        if gap < -CERT_TOL_M:
            opt.feasible = opt.usable = False
            opt.detail["executed_min_distance_m"] = -math.inf
            opt.reason = (f"{opt.reason}; " if opt.reason else "") + (
                f"its executed motion (tracking and jerk filter) would enter a static clearance or leave the "
                f"bounds by {-gap:.4f} m")
            self.rejected_static += 1
            return False
        if obs is None:
            return True
        d_exec = self.executed_clearance(arcs, obs, t1, self._executed_span_s(opt.plan, arcs))
        opt.detail["executed_min_distance_m"] = d_exec
        if not opt.feasible:  # a best effort: at most what it would execute
            lowered = not d_exec >= opt.predicted_min_distance_m  # NaN: lowered
            if lowered:
                opt.predicted_min_distance_m = d_exec
                opt.reason = (f"{opt.reason}; " if opt.reason else "") + (
                    f"its executed motion (tracking and jerk filter) would come within {d_exec:.3f} m of an obstacle")
            return not lowered
        if d_exec >= self.safety_m:
            return True
        opt.feasible = False
        opt.predicted_min_distance_m = min(opt.predicted_min_distance_m, d_exec)
        opt.reason = (f"{opt.reason}; " if opt.reason else "") + (
            f"its executed motion (tracking and jerk filter) would come within {d_exec:.3f} m of an obstacle (< N)")
        self.rejected_moving += 1
        return False

    def _executed_span_s(self, plan: Trajectory, arcs) -> float:
        """How long (s) the executed motion is checked against the obstacles: ``verify``'s span,
        or, when it arrives at the goal and rests there before ``predict_s``, ``SETTLE_S``
        past its arrival (the run ends there; the plan's own check stops there too)."""
        Ts = self.robot.sample_time_s
        n = len(arcs.v_mps)
        if math.isfinite(plan.t_end) and n < max(1, int(math.ceil(self.settings.predict_s / Ts))):
            return min(self.ctx.verify_s, n * Ts + SETTLE_S)
        return self.ctx.verify_s

    def _resume(self, t, obs, nxt, wheels, d_pred, t_pred, i_min) -> None:
        """Holding at (or heading for) a refuge: return to the path once that keeps N."""
        Ts = self.robot.sample_time_s
        t1 = t + Ts
        self._next_resume = t + Ts
        stash = self._stash
        t_dec = time.perf_counter()
        retrace = np.array(self.poses[stash[2]:] + [nxt])
        opt = resume_option(stash[0], stash[1], obs, t1, self._state(nxt, wheels, retrace=retrace), self.ctx)
        ok = opt.feasible and self._executed_ok(opt, t1, nxt, wheels, obs)
        solve = time.perf_counter() - t_dec
        self.decision_times_s.append(solve)
        if ok:
            self.plan = opt.plan
            self._stash = None
            self.events.append(replan_event(
                t, i_min, d_pred, t_pred, solve, opt, "resume",
                f"return to the path: the obstacle has passed the refuge; {opt.time_loss_s:.2f} s behind the "
                f"plan held before the evasive manoeuvre (predicted min distance "
                f"{opt.predicted_min_distance_m:.3f} m)", mode="resume"))
            self.plans.append(plan_record(t1, self.plan))

    def _improve(self, t, obs, nxt, wheels, d_pred, t_pred, i_min) -> None:
        """The plan keeps N but is late: try to re-optimise the remaining delay away."""
        st, Ts = self.settings, self.robot.sample_time_s
        t1 = t + Ts
        self._next_improve = t + st.improve_every_s
        self._improve_fails += 1
        t_dec = time.perf_counter()
        deadline = self.ctx.deadline_s
        if st.improve_slice_s is not None and math.isfinite(deadline):
            # background work: a slice of the step; a cut solve continues at the next sample
            self.ctx.deadline_s = min(deadline, self.ctx.clock() + st.improve_slice_s)
        try:
            opt = replan_option(self.plan, obs, t1, self._state(nxt, wheels), self.ctx)
        finally:
            self.ctx.deadline_s = deadline
        ok = opt.feasible and opt.time_loss_s < -st.improve_gain_s and self._executed_ok(opt, t1, nxt, wheels, obs)
        solve = time.perf_counter() - t_dec
        self.decision_times_s.append(solve)
        if opt.detail.get("cut") and not opt.feasible:  # the budget cut it: continued at the next sample
            self._next_improve = t + Ts
            self._improve_fails -= 1
        if ok:
            self._improve_fails = 0
            late = self.plan.t_end - self.nominal[0].t_end
            self.plan = opt.plan
            self.events.append(replan_event(
                t, i_min, d_pred, t_pred, solve, opt, "improve",
                f"improvement: the plan kept N but arrived {late:.2f} s after the nominal; the re-optimised "
                f"window gains {-opt.time_loss_s:.2f} s (predicted min distance "
                f"{opt.predicted_min_distance_m:.3f} m)"))
            self.plans.append(plan_record(t1, self.plan))


def at_rest(prev, acc, tol: float = 1e-9) -> bool:
    """The wheels stand still: speeds ``prev`` (m/s) and accelerations ``acc`` (m/s^2; None:
    not tracked) within ``tol``."""
    return max(abs(prev[0]), abs(prev[1])) <= tol and (acc is None or max(abs(acc[0]), abs(acc[1])) <= tol)


def turning_in_place(prev, tol: float = 1e-9) -> bool:
    """The wheels turn in opposite directions at the same speed (body speed zero, m/s)."""
    return prev[0] * prev[1] < 0.0 and min(abs(prev[0]), abs(prev[1])) > tol and abs(prev[0] + prev[1]) <= tol


def stoppable_speed(distance_m: float, step_mps: float, dt_s: float) -> float:
    """The highest speed (m/s) held for ``dt_s`` from which steps down of ``step_mps`` per
    sample stop within ``distance_m``: ``v = n step`` covers ``dt step n (n + 1) / 2``."""
    n = 0.5 * (math.sqrt(1.0 + 8.0 * distance_m / (dt_s * step_mps)) - 1.0)
    return step_mps * n


def bearing_error(pose, goal) -> float:
    """The angle (rad, in [-pi, pi)) from the heading of ``pose`` to the direction of ``goal``."""
    return (math.atan2(goal[1] - pose[1], goal[0] - pose[0]) - pose[2] + math.pi) % (2 * math.pi) - math.pi


def wheel_distances_to(pose, goal, wheel_base_m: float) -> tuple[float, float]:
    """Distances (m) the right and left wheels travel on the arc from ``pose`` (tangent to
    its heading) through the point ``goal``; negative when the point is behind."""
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    dist = math.hypot(dx, dy)
    if dist < 1e-12:
        return 0.0, 0.0
    alpha = bearing_error(pose, goal)
    if math.cos(alpha) <= 0.0:
        return -dist, -dist
    s = dist * (alpha / math.sin(alpha) if abs(alpha) > 1e-9 else 1.0)
    turn = 2.0 * alpha * 0.5 * wheel_base_m
    return s + turn, s - turn


def replan_event(t, i_min, d_pred, t_pred, solve, opt: Option, trigger: str, reason: str, **extra) -> dict:
    """The event of a re-optimisation adopted outside a trigger (``improve``, ``resume``)."""
    return {"t_s": round(t, 6), "obstacle": i_min, "predicted_min_distance_m": round(float(d_pred[i_min]), 6),
            "predicted_at_s": round(float(t_pred[i_min]), 6), "solve_time_s": solve, "options": [opt.to_dict()],
            "action": "replan", "trigger": trigger, **extra, "time_loss_s": finite_or_none(opt.time_loss_s),
            "new_predicted_min_distance_m": finite_or_none(opt.predicted_min_distance_m), "reason": reason}


def plan_record(t1: float, plan: Trajectory, action: str = "replan") -> dict:
    """An adopted plan from ``t1`` on, for figures."""
    return {"t_s": t1, "action": action, "kind": plan.kind,
            "polyline": plan.polyline()[int(round((t1 - plan.t0) / plan.h)):]}
