"""Local re-optimisation (the paper's second avoidance method, Fig. 4, Fig. 12): a CasADi NLP.

Over a window of ``M`` sample times (default 8 s) from the next sample, the decision
variables are the robot's wheel commands ``U_j = (V_R, V_L)`` held over each sample (the
CSV's own commands) and the poses ``X_j = (x, y, theta)`` they reach, linked by the exact
arc model of Eqs 2-4 (erratum 1; ``sin(a)/a`` by its Taylor series to ``a^6``, exact to 1e-9 m
per step), plus the *rejoin point*: a fractional index ``z`` into samples of the trajectory
being rejoined, interpolated by cubic B-splines (C2, so IPOPT's Hessian is continuous).
Constraints:

* start at the current pose; the first command within ``a_wheel Ts`` of the last one;
* wheel speeds ``|V| <= 0.98 v_wheel``, changes ``|dV| <= 0.97 a_wheel Ts`` between samples,
  forward body speed (``V_R + V_L >= 0``); in a jerk-limited run the second differences
  of the commands, from the two last ones sent, ``|dV_j+1 - dV_j| <= 0.97 j_wheel Ts^2``, so
  that the jerk-limited wheel filter follows the plan without lag;
* moving obstacles: at every node, distance to the predicted centre (constant velocity
  from the present observation) ``>= N + 0.6 margin``, soft with an L1 penalty (1e4 per m^2)
  so the problem is always feasible and IPOPT converges; any slack left means the option
  does not keep N (the verification below accepts ``>= N + margin/2`` on the fine grid);
* the *tail*: the first 2 s of the rejoined trajectory after the window keep the same
  distance (so a rejoin straight into the obstacle is not chosen);
* static obstacles (the 6 nearest to the window, within 1.5 m of it): node distance
  ``>= radius + clearance + nlp_static_margin_m`` (2 cm by default: room for the tracking
  of the executed commands; steps are <= 10 cm), and the bounds; polygons and map cells
  as chains of discs on their edges (below);
* rejoin: ``X_M`` = the rejoined trajectory's pose at ``tau_e``, and the last command within
  ``a_wheel Ts`` of its wheel speeds just after ``tau_e``; ``tau_e`` between a delay of
  0.9 and an advance of 0.45 window lengths.

Objective: the time loss ``t_start + M Ts - tau_e`` (weight 10 per s) plus the smoothness
``sum |dU|^2 / (a_wheel Ts)^2`` (weight 0.05), a small pull towards the planned poses and
the slack penalty.

The NLP is built once per robot, window and obstacle count with :class:`casadi.Opti`
(parameters for everything that changes between triggers; cached per process;
:meth:`ReplanNLP.prepare` builds it and runs one throw-away solve outside the loop) and
solved with IPOPT (quiet, ``expand=True``, ``detect_simple_bounds``, warm-start init point,
``mu_init = 1e-3``, MUMPS without its own scaling, the slack bounds' multipliers started
at -100 rather than 0, which IPOPT's warm start would turn into 1e-6 against the 1e4
penalty and huge first steps; at most 45 iterations per start and no new start once 70
iterations are used: iteration caps rather than CPU time, so runs are deterministic, and a
trigger stays within the sample time). Opti only models the problem: each solve calls its
``nlpsol`` Function directly (:class:`DirectNLP`), without Opti's per-solve bookkeeping. Starts, first that keeps N wins: a feasible re-timed
plan from the rescaling QP if any (the NLP re-optimises *its* window and rejoins it), the
previous solution shifted to the new start (if recent) or else the plan's own window, and a
guess pushed around the predicted obstacles. The answer is never trusted as is: the
commands are re-integrated with :func:`toolkit.kinematics.integrate_arcs`, the window path
(exact arcs, 8 points per sample) is certified with :func:`toolkit.geometry.certify`
against the static scenario (continuous segments), the wheel limits are re-checked, the
new plan must end at the goal and its predicted clearance is verified
(:func:`toolkit.avoid.monitor.verify_plan`).

Polygons and map cells: the NLP's static constraints are discs (smooth, one row per node
and slot), so a polygon, or the boundary of a map's occupied cells, enters as a *chain* of
discs centred on its edges (:mod:`toolkit.avoid.cover`: spaced so that their union covers
every point within ``b = clearance + nlp_static_margin_m`` of the boundary, and reaching at
most ``nlp_chain_overreach_m`` (2 cm) beyond that band; ``b`` grows if one step's chord and
arc need more, so that two nodes outside the chain cannot cut the clearance between them).
The discs are computed once per scenario; circles and chain discs are candidates for the
same slots, nearest to the window first, and a scene with polygons or a map gets
``nlp_polygon_slots`` of them (24) instead of 6 (circle-only scenes are solved exactly as
before). An answer whose nodes enter chain discs that were not in the slots is solved again
from itself with those discs constrained first (at most twice; exempt from the iteration
budget, not from the deadline), so the slots follow the window where it goes. The
certificate stays the judge: when it refuses a window, the chain discs that window came
near (and a circle it entered) are constrained in every later solve of the run
(``force_static``).

Evasive manoeuvres and the return use the same NLP: :mod:`toolkit.avoid.evade`.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InputError
from ..interrupt import solve_boundary
from ..geometry import certify
from ..kinematics import arc_commands, body_to_wheel_speeds, integrate_arcs
from .cover import StaticCover, disc_gaps, entered_discs, points_in_discs, static_cover
from .monitor import verify_plan
from .types import SUBSTEPS, DecisionContext, Observation, Option, RobotState, Trajectory

__all__ = ["ReplanNLP", "replan_option", "checked_option", "jerk_args", "window_trajectory", "deflected_start",
           "bspline2_fit", "bspline2", "deadline_callback", "DirectNLP", "shifted_iterate", "shifted_rows", "BUDGET_STOP",
           "BUDGET_SPENT"]

_CACHE: dict = {}


def bspline2(x, ca):
    """Cubic B-spline basis (C2, support [-2, 2]) as a CasADi expression (C2, so that IPOPT's
    Hessian is continuous in the rejoin index)."""
    ax = ca.fabs(x)
    return ca.if_else(ax <= 1.0, 2.0 / 3.0 - x * x + 0.5 * ax**3, ca.if_else(ax <= 2.0, (2.0 - ax) ** 3 / 6.0, 0.0))


class ReplanNLP:
    """The re-optimisation NLP for one robot (built lazily, cached per configuration).

    Parameters
    ----------
    robot : the robot (limits, wheel base, sample time).
    n_obstacles : moving obstacles handled at once (padded with far-away dummies).
    window_s : window length (s), rounded to whole samples.
    n_static : static obstacles handled (the nearest ones).
    n_plan : plan samples available for the rejoin point.
    """

    def __init__(self, robot, n_obstacles: int = 1, window_s: float = 6.0, n_static: int = 6, n_plan: int = 24,
                 static_reach_m: float = 1.5, tail_s: float = 2.0, max_iter: int = 45,
                 budget_iterations: int = 70):
        self.robot = robot
        self.Ts = robot.sample_time_s
        self.M = int(max(5, round(window_s / self.Ts)))
        self.K = int(max(1, n_obstacles))
        self.S = int(n_static)
        self.P = int(n_plan)
        self.static_reach_m = float(static_reach_m)
        self.max_iter = int(max_iter)
        self.budget_iterations = int(budget_iterations)
        self.n_tail = int(max(1, round(tail_s / self.Ts)))
        self._opti = None
        self.last = None  # previous solution: (t_start, X, U)
        self.cont = None  # a capped solve to continue at the next sample (see :meth:`solve`)
        #: warm-start a continued solve's constraint multipliers too (shifted with its nodes)
        self.warm_duals = True
        self.force_static: set = set()
        self.slots: set = set()  # rows of the static cover in the slots of the last start
        # largest second difference of a wheel command (m/s) with the jerk limit kept
        self.jerk_step = 0.97 * robot.max_wheel_jerk_mps3 * self.Ts**2

    def prepare(self) -> "ReplanNLP":
        """Build the NLP and run one throw-away solve (CasADi's first call sets up the
        solver), so that the first trigger of a run pays only its own solve."""
        if self._opti is None:
            self._build()
        o = self._opti
        if not o.get("warm"):
            nlp = o["nlp"]
            M, K, S, P = self.M, self.K, self.S, self.P
            Ts = self.Ts
            v = 0.5 * self.robot.max_wheel_speed_mps
            xs = v * Ts * np.arange(M + 1)
            nlp.set_value("p0", [0.0, 0.0, 0.0])
            nlp.set_value("u_prev", [v, v])
            nlp.set_value("u_prev2", [v, v])
            nlp.set_value("jlim", 1e3)
            nlp.set_value("obs", np.full((2 * K, M + 1 + self.n_tail), 50.0))
            nlp.set_value("z_step", 1.0)
            nlp.set_value("need2", np.full(K, 0.25))
            st = np.zeros((3, S))
            st[0], st[1] = -50.0, -50.0
            nlp.set_value("st", st)
            nlp.set_value("box", [-100.0, 100.0, -100.0, 100.0])
            xp = v * Ts * (0.4 * M + np.arange(P))
            nlp.set_value("z_hi", float(P - 2 - self.n_tail))
            nlp.set_value("plan", bspline2_fit(np.vstack([xp, 0 * xp, 0 * xp, v + 0 * xp, v + 0 * xp])))
            nlp.set_value("z_lo", 0.0)
            nlp.set_value("z_half", 0.5)
            nlp.set_value("ref", np.vstack([xs, 0 * xs]))
            nlp.set_value("w_ref", 1e-3)
            nlp.set_value("loss_per_z", Ts)
            nlp.set_value("fwd_lo", 0.0)
            nlp.set_initial("X", np.vstack([xs, 0 * xs, 0 * xs]))
            nlp.set_initial("U", np.full((2, M), v))
            nlp.set_initial("z", 0.6 * M)
            with solve_boundary():  # Ctrl-C inside IPOPT stops the run here, not swallowed
                nlp.solve()
            o["warm"] = True
        return self

    @property
    def problem(self) -> "DirectNLP":
        """The built NLP: its Opti model, parameters, variables and IPOPT solver."""
        if self._opti is None:
            self._build()
        return self._opti["nlp"]

    # -- build
    def _build(self):
        key = (self.robot, self.M, self.K, self.S, self.P, self.n_tail, self.max_iter)
        if key in _CACHE:
            self._opti = _CACHE[key]
            return
        import casadi as ca

        r = self.robot
        Ts, M, K, S, P = self.Ts, self.M, self.K, self.S, self.P
        D = r.wheel_base_m
        vlim = 0.98 * r.max_wheel_speed_mps  # the rescaling QP keeps 0.97 and 0.95: its plans are
        dlim = 0.97 * r.max_wheel_accel_mps2 * Ts  # feasible starts here
        opti = ca.Opti()
        X = opti.variable(3, M + 1)
        U = opti.variable(2, M)
        z = opti.variable()
        p0 = opti.parameter(3)
        u_prev = opti.parameter(2)
        NT = self.n_tail
        obs = opti.parameter(2 * K, M + 1 + NT)  # x row 2k, y row 2k+1, at the node times, then the tail
        need2 = opti.parameter(K)  # per obstacle: N (+ margin), or the contact distance if larger
        st = opti.parameter(3, S)  # cx, cy, radius (inflated + margin)
        box = opti.parameter(4)
        plan = opti.parameter(5, P)  # x, y, theta, V_R, V_L samples
        z_lo = opti.parameter()
        z_hi = opti.parameter()
        z_half = opti.parameter()  # half a sample time in plan-sample units
        ref = opti.parameter(2, M + 1)  # planned positions (soft pull)
        w_ref = opti.parameter()
        loss_per_z = opti.parameter()  # plan time per unit of z
        v = 0.5 * (U[0, :] + U[1, :])
        om = (U[0, :] - U[1, :]) / D
        opti.subject_to(X[:, 0] == p0)
        blocks = []  # (first row, rows, rows per node) of the constraints indexed by node

        def node_rows(g0: int, per: int) -> None:
            blocks.append((g0, opti.ng - g0, per))

        g0 = opti.ng
        for j in range(M):
            a = 0.5 * om[j] * Ts
            a2 = a * a
            sinc = 1 - a2 / 6 + a2 * a2 / 120 - a2 * a2 * a2 / 5040
            mid = X[2, j] + a
            chord = v[j] * Ts * sinc
            opti.subject_to(X[0, j + 1] == X[0, j] + chord * ca.cos(mid))
            opti.subject_to(X[1, j + 1] == X[1, j] + chord * ca.sin(mid))
            opti.subject_to(X[2, j + 1] == X[2, j] + 2 * a)
        node_rows(g0, 3)
        g0 = opti.ng
        opti.subject_to(opti.bounded(-vlim, ca.vec(U), vlim))
        node_rows(g0, 2)
        fwd_lo = opti.parameter()  # lower bound on V_R + V_L: 0 drives forward only, -2 vlim may reverse
        g0 = opti.ng
        opti.subject_to(U[0, :] + U[1, :] >= fwd_lo)
        node_rows(g0, 1)
        opti.subject_to(opti.bounded(-dlim, U[:, 0] - u_prev, dlim))
        # wheel jerk: second differences of the commands (from the two last ones sent), so that
        # the jerk-limited wheel filter can follow the plan without lag (a huge bound: no limit)
        u_prev2 = opti.parameter(2)
        jlim = opti.parameter()
        Uh = ca.horzcat(u_prev2, u_prev, U)
        g0 = opti.ng
        opti.subject_to(opti.bounded(-jlim, ca.vec(Uh[:, 2:] - 2 * Uh[:, 1:-1] + Uh[:, :-2]), jlim))
        node_rows(g0, 2)
        g0 = opti.ng
        opti.subject_to(opti.bounded(-dlim, ca.vec(U[:, 1:] - U[:, :-1]), dlim))
        node_rows(g0, 2)
        # moving obstacles at the nodes, soft with an L1 penalty (always feasible, so IPOPT
        # converges; any slack left means "not kept"). Between nodes the relative motion is
        # at most ~0.3 m per step: the dip below the node distances (< 1.5 cm) is inside the
        # margin, and the new plan is verified on the fine grid.
        slack = opti.variable(K, M)
        g0 = opti.ng
        opti.subject_to(ca.vec(slack) >= 0)
        slack_rows = list(range(g0, opti.ng))  # rows of the slack bounds (initial multipliers below)
        node_rows(g0, K)
        for k in range(K):
            dx = X[0, 1:] - obs[2 * k, 1:M + 1]
            dy = X[1, 1:] - obs[2 * k + 1, 1:M + 1]
            g0 = opti.ng
            opti.subject_to(dx * dx + dy * dy + slack[k, :] >= need2[k])
            node_rows(g0, 1)
        # static obstacles: hard, at the nodes (steps of <= 10 cm: a chord between two nodes
        # outside radius + 1 cm cannot cut radius + clearance; the window is certified after)
        for s_ in range(S):
            dx = X[0, 1:] - st[0, s_]
            dy = X[1, 1:] - st[1, s_]
            g0 = opti.ng
            opti.subject_to(dx * dx + dy * dy >= st[2, s_] ** 2)
            node_rows(g0, 1)
        for lo, row, hi in ((box[0], X[0, 1:], box[1]), (box[2], X[1, 1:], box[3])):
            g0 = opti.ng
            opti.subject_to(opti.bounded(lo, ca.vec(row), hi))
            node_rows(g0, 1)
        opti.subject_to(opti.bounded(z_lo, z, z_hi))
        # rejoin
        basis = ca.vertcat(*[bspline2(z - i, ca) for i in range(P)])
        end = ca.mtimes(plan[:3, :], basis)
        opti.subject_to(X[:, M] == end)
        zb = z + z_half
        basis_b = ca.vertcat(*[bspline2(zb - i, ca) for i in range(P)])
        v_after = ca.mtimes(plan[3:5, :], basis_b)
        opti.subject_to(opti.bounded(-dlim, U[:, M - 1] - v_after, dlim))
        # the rejoined plan's first seconds (the tail) must keep the obstacles away too
        slack_t = opti.variable(K, NT)
        g0 = opti.ng
        opti.subject_to(ca.vec(slack_t) >= 0)
        slack_rows += list(range(g0, opti.ng))
        z_step = opti.parameter()  # one sample time in plan-sample units
        for j in range(1, NT + 1):
            bj = ca.vertcat(*[bspline2(z + j * z_step - i, ca) for i in range(P)])
            pj = ca.mtimes(plan[:2, :], bj)
            for k in range(K):
                dx = pj[0] - obs[2 * k, M + j]
                dy = pj[1] - obs[2 * k + 1, M + j]
                opti.subject_to(dx * dx + dy * dy + slack_t[k, j - 1] >= need2[k])
        dU = U[:, 1:] - U[:, :-1]
        smooth = ca.sumsqr(dU) / (r.max_wheel_accel_mps2 * Ts) ** 2
        pull = ca.sumsqr(X[:2, :] - ref)
        opti.minimize(-10.0 * loss_per_z * z + 0.05 * smooth + w_ref * pull
                      + 1e4 * (ca.sum1(ca.vec(slack)) + ca.sum1(ca.vec(slack_t))))
        # the decision budget: IPOPT asks this callback after every iteration whether to stop
        stop = deadline_callback(opti.nx, opti.ng, opti.np)
        casadi_opts = {"expand": True, "print_time": False, "detect_simple_bounds": True, "iteration_callback": stop}
        ipopt_opts = {"print_level": 0, "sb": "yes", "max_iter": self.max_iter, "tol": 1e-6, "acceptable_tol": 1e-4,
                      "acceptable_iter": 5, "mu_strategy": "adaptive", "mu_init": 1e-3,
                      # the starts are good guesses: do not push them far into the interior
                      "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                      "warm_start_mult_bound_push": 1e-6,
                      "constr_viol_tol": 1e-7,
                      # MUMPS without its own row/column scaling: same iterates, ~5 % less time
                      "mumps_scaling": 0, "mumps_permuting_scaling": 0}
        # initial multipliers of the slack bounds (the rest 0): with all duals 0, IPOPT's warm
        # start gives the slack bounds z = 1e-6, so the first steps in the L1 slacks are huge
        lam0 = np.zeros(opti.ng)
        lam0[slack_rows] = -100.0
        variables = {"X": X, "U": U, "z": z, "slack": slack, "slack_t": slack_t}
        parameters = {"p0": p0, "u_prev": u_prev, "obs": obs, "need2": need2, "st": st, "box": box, "plan": plan,
                      "z_lo": z_lo, "z_hi": z_hi, "z_half": z_half, "ref": ref, "w_ref": w_ref,
                      "loss_per_z": loss_per_z, "fwd_lo": fwd_lo, "u_prev2": u_prev2, "jlim": jlim, "z_step": z_step}
        self._opti = {"nlp": DirectNLP(opti, variables, parameters, {**casadi_opts, "ipopt": ipopt_opts}),
                      "lam0": lam0, "stop": stop, "blocks": tuple(blocks)}
        _CACHE[key] = self._opti

    # -- solve
    def solve(self, plan: Trajectory, obs, t_start: float, pose0, u_prev, need_m: float, scenario,
              hints=(), pre=(), static_margin_m: float = 0.01, budget_iterations: int | None = None,
              reverse: bool = False, use_previous: bool = True, starts=(), u_prev2=None,
              jerk_limited: bool = False, deadline_s: float = math.inf, clock=time.perf_counter,
              chain_overreach_m: float = 0.02, max_starts: int | None = None):
        """Solve the window NLP from one or more starts.

        Starts, in order: each of ``pre`` (other plans from the same state, e.g. a re-timed
        one from the rescaling QP), the previous solution shifted to ``t_start`` (if the last
        solve was less than half a window ago) or else the plan's own window, then each of
        ``hints``; the first start whose result keeps N is taken, and no new start
        begins once ``budget_iterations`` IPOPT iterations are used (iteration counts, not
        clock time, so that a run is deterministic whatever the machine's load) or once the
        ``clock`` (:func:`time.perf_counter` or :func:`time.process_time`) reaches ``deadline_s``,
        at which IPOPT also stops (status ``User_Requested_Stop``; inf: no deadline, and the
        solve is exactly as without a budget). With a deadline, anytime: an iterate stopped
        before convergence (by the deadline or the iteration cap) that is feasible to 1e-4
        with no obstacle slack left is an answer (checked independently like any other); and
        a solve for ``plan`` whose best start stopped without one is continued at the next
        call for the same plan (``use_previous``, within half a window): that start first,
        from its own iterate shifted to the new ``t_start``, primal and (``warm_duals``) dual. A start from another plan re-optimises the window
        of *that* plan and rejoins it (a feasible re-timed plan is then a feasible start, and
        the NLP can only improve on it). ``starts``: explicit ``(name, base, (X, U, tau_e))``
        starts tried first (the evasive manoeuvres); ``reverse``: the body speed may be
        negative (the robot may back up); ``use_previous``: try the previous solution;
        ``u_prev2``: the command before ``u_prev`` (default ``u_prev``), for the jerk rows,
        which bind only with ``jerk_limited``; ``chain_overreach_m``: the chains of discs of
        the polygons and map cells (:func:`toolkit.avoid.cover.static_cover`), and a start
        whose answer enters chain discs outside the slots is solved again with them (the
        module docstring); ``max_starts``: at most this many starts (their disc retries not
        counted; None: no limit). The best result (no slack left, then the earliest
        arrival) is returned as a dict with ``ok``, ``status``, ``U`` (M, 2), ``X``, ``tau_e``
        (rejoin time on ``base``), ``base`` (the trajectory rejoined), ``arrival_s``,
        ``slack_m2`` (largest obstacle-constraint slack), ``iterations``, ``solve_time_s``,
        ``starts``, ``reason``.
        """
        t0 = time.perf_counter()
        if self._opti is None:
            self._build()
        o = self._opti
        nlp = o["nlp"]
        Ts, M, K = self.Ts, self.M, self.K
        NT = self.n_tail
        pose0 = np.asarray(pose0, dtype=float)
        # moving obstacles at the node times, then the tail (dummies 50 m away)
        th = t_start + Ts * np.arange(M + 1 + NT)
        pred = np.asarray(_pad_pred(obs.predict(th), K, pose0))  # (K, M+1+NT, 2)
        obs_par = np.empty((2 * K, M + 1 + NT))
        obs_par[0::2], obs_par[1::2] = pred[:, :, 0], pred[:, :, 1]
        b = scenario.bounds_m
        cover = static_cover(scenario, static_margin_m, chain_overreach_m)
        nlp.set_value("p0", pose0)
        nlp.set_value("u_prev", np.asarray(u_prev, dtype=float))
        nlp.set_value("u_prev2", np.asarray(u_prev if u_prev2 is None else u_prev2, dtype=float))
        nlp.set_value("jlim", self.jerk_step if jerk_limited else 1e3)
        nlp.set_value("obs", obs_par)
        need_k = np.full(K, float(need_m))
        if obs.excess_m is not None:
            need_k[:len(obs.excess_m)] += np.asarray(obs.excess_m, dtype=float)
        nlp.set_value("need2", need_k**2)
        nlp.set_value("box", np.array([b[0] + 1e-3, b[1] - 1e-3, b[2] + 1e-3, b[3] - 1e-3]))
        nlp.set_value("w_ref", 1e-3)
        nlp.set_value("fwd_lo", -2.0 * self.robot.max_wheel_speed_mps if reverse else 0.0)

        starts_in = []
        continued = []
        cont = None
        if use_previous:  # a solve of another kind (an evasive manoeuvre) leaves it for later
            cont, self.cont = self.cont, None
        duals = {}  # start name -> initial constraint multipliers (default lam0)
        if cont is not None and use_previous and cont["plan"] is plan:
            n_sh = int(round((t_start - cont["t"]) / Ts))
            if 0 <= n_sh < M // 2:
                X_g, U_g = shifted_iterate(cont["X"], cont["U"], n_sh, pose0)
                continued.append(("continued", cont["base"], (X_g, U_g, cont["tau_e"] + n_sh * Ts)))
                if self.warm_duals and cont["lam_g"] is not None:
                    duals["continued"] = shifted_rows(cont["lam_g"], o["blocks"], n_sh)
        if self.last is not None and use_previous:
            t_last, X_last, U_last, tau_e_last = self.last
            n_sh = int(round((t_start - t_last) / Ts))
            if 0 <= n_sh < M // 2:
                X_g, U_g = shifted_iterate(X_last, U_last, n_sh, pose0)
                starts_in.append(("previous", plan, (X_g, U_g, tau_e_last + n_sh * Ts)))
        if not starts_in and plan is not None:
            starts_in.append(("plan", plan, None))
        budget = self.budget_iterations if budget_iterations is None else int(budget_iterations)
        starts_in = (continued + list(starts) + [(f"retimed{i}", h, None) for i, h in enumerate(pre)] + starts_in
                     + [(f"hint{i}", h, None) for i, h in enumerate(hints)])
        best = None
        starts = []
        stop = o["stop"]
        anytime = math.isfinite(deadline_s)
        i_start = 0
        while i_start < len(starts_in):
            name, base, guess = starts_in[i_start]
            i_start += 1
            retry = name.endswith(DISC_RETRY)  # part of its start: exempt from the iteration budget
            if starts and ((not retry and sum(x["iterations"] for x in starts) >= budget) or clock() >= deadline_s):
                break
            if not retry and max_starts is not None and sum(not x["start"].endswith(DISC_RETRY) for x in starts) >= max_starts:
                break
            t_s = time.perf_counter()
            near = None if guess is None else np.asarray(guess[0])[:2].T
            tau_a, dz, z_hi, shift = self._set_base(base, t_start, pose0, cover, near)
            if guess is None:
                X_g, U_g = self._guess_from(base, t_start, pose0, shift)
                z_g = (t_start + M * Ts - tau_a) / dz
            else:
                X_g, U_g, tau_e_g = guess
                z_g = (tau_e_g - tau_a) / dz
            z_g = float(np.clip(z_g, 1.0, z_hi))
            d2 = self._obstacle_d2(X_g, obs_par[:, :M + 1])
            nlp.set_initial("X", X_g)
            nlp.set_initial("U", U_g)
            nlp.set_initial("z", z_g)
            nlp.set_initial("slack", np.maximum(need_k[:, None]**2 - d2, 0.0) + 1e-4)
            tail = base.sample(tau_a + dz * (z_g + (Ts / dz) * np.arange(1, NT + 1)))[:, :2]
            d2t = np.sum((tail[None] - pred[:, M + 1:]) ** 2, axis=2)
            nlp.set_initial("slack_t", np.maximum(need_k[:, None]**2 - d2t, 0.0) + 1e-4)
            lam_init = duals.get(name, o["lam0"])
            nlp.lam_g0 = np.asarray(lam_init, dtype=float)
            if clock() >= deadline_s:
                # no time left for even one iteration: the start itself is the iterate, continued next time
                status, conv, its, n_it = BUDGET_SPENT, False, {}, 0
                Xs, Us, zs, slack, lam = np.asarray(X_g), np.asarray(U_g), z_g, math.inf, lam_init
            else:
                stop.deadline_s, stop.clock = deadline_s, clock
                with solve_boundary():  # Ctrl-C inside IPOPT stops the run here, not swallowed
                    try:
                        stats = nlp.solve()
                    finally:
                        stop.deadline_s = math.inf
                status = stats.get("return_status", "")
                conv = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
                its, n_it = stats.get("iterations", {}), int(stats.get("iter_count", -1))
                Xs, Us = nlp.value("X"), nlp.value("U")
                zs = float(nlp.value("z")[0, 0])
                slack = max(float(np.max(nlp.value("slack"))), float(np.max(nlp.value("slack_t"))))
                lam = nlp.lam_g() if self.warm_duals else None
            tau_e = tau_a + zs * dz
            # an iterate stopped early (CPU time) that is feasible is usable too: the answer is
            # checked independently afterwards (integration, limits, certificate, clearance)
            inf_pr = float(its["inf_pr"][-1]) if its and its.get("inf_pr") else math.inf
            # with a budget, an anytime answer: a stopped iterate feasible to 1e-4 (the dynamics
            # rows in m: far inside the rejoin and clearance checks that follow)
            feasible = slack < 1e-6 and (conv or inf_pr < (1e-4 if anytime else 1e-7))
            cand = {"ok": feasible, "converged": conv, "inf_pr": inf_pr, "status": status, "U": Us.T, "X": Xs.T,
                    "tau_e": tau_e, "base": base, "arrival_s": base.t_end + (t_start + M * Ts - tau_e),
                    "slack_m2": slack, "iterations": n_it, "start": name, "lam_g": lam}
            starts.append({"start": name, "status": status, "slack_m2": slack, "arrival_s": cand["arrival_s"],
                           "iterations": cand["iterations"], "time_s": time.perf_counter() - t_s})
            # nodes inside chain discs that were not in the slots (the nearest to the start
            # were): solve again from this answer with them constrained (at most twice)
            missed = [] if not cover.n_chain else [k for k in points_in_discs(cover, Xs[:2, 1:].T)
                                                   if k not in self.slots]
            if missed and name.count(DISC_RETRY) < 2:
                self.force_static.update(missed)
                starts_in.insert(i_start, (name + DISC_RETRY, base, (Xs, Us, tau_e)))
                starts[-1]["missed_discs"] = len(missed)
                if best is None:
                    best = cand
                continue
            if best is None or _rank(cand) > _rank(best) or (retry and feasible):
                best = cand
            if feasible:  # the first start that keeps N is taken (real-time budget)
                break
        best["solve_time_s"] = time.perf_counter() - t0
        best["starts"] = starts
        best["cut"] = any(x["status"] in (BUDGET_STOP, BUDGET_SPENT) for x in starts)
        if best["ok"]:
            best["reason"] = ""
            self.last = (t_start, best["X"].T, best["U"].T, best["tau_e"]) if best["base"] is plan else None
        else:
            self.last = None
            if not best["converged"]:
                best["reason"] = (f"decision budget spent (IPOPT: {best['status']}, {best['iterations']} iterations): "
                                  "continued at the next sample" if best["status"] in (BUDGET_STOP, BUDGET_SPENT)
                                  else f"IPOPT: {best['status']}")
                if plan is not None and use_previous and anytime:
                    self.cont = {"t": t_start, "plan": plan, "base": best["base"], "X": best["X"].T,
                                 "U": best["U"].T, "tau_e": best["tau_e"], "lam_g": best["lam_g"]}
            else:
                gap = need_m - math.sqrt(max(need_m**2 - best["slack_m2"], 0.0))
                best["reason"] = (f"no re-optimised window keeps N + margin (best local solution {gap:.3f} m short)")
        return best

    def _set_base(self, base: Trajectory, t_start, pose0, cover: StaticCover, near_xy=None):
        """Parameters that depend on the trajectory rejoined: its samples for the rejoin
        (between delaying by 0.9 T_w and advancing by 0.45 T_w, padded by one sample at the
        start and covering the tail after the latest rejoin), the static discs of ``cover``
        (circles and polygon chains) nearest its window, and the planned positions. Returns
        ``(tau_a, dz, z_hi, heading shift)``."""
        o = self._opti
        nlp = o["nlp"]
        Ts, M, S, P, NT = self.Ts, self.M, self.S, self.P, self.n_tail
        T_w = M * Ts
        lo = t_start + 0.1 * T_w
        hi = max(min(t_start + 1.45 * T_w, base.t_last), lo + Ts)
        dz = (hi + NT * Ts - lo) / (P - 3)
        tau_a = lo - dz
        tau_p = tau_a + dz * np.arange(P)
        z_hi = (hi - tau_a) / dz
        Sp = base.sample(tau_p)
        th_now = base.sample(t_start)[0, 2]
        shift = 2 * math.pi * round((th_now - pose0[2]) / (2 * math.pi))
        vr_p, vl_p = body_to_wheel_speeds(Sp[:, 3], Sp[:, 4], base.wheel_base_m)
        nlp.set_value("plan", bspline2_fit(np.vstack([Sp[:, 0], Sp[:, 1], Sp[:, 2] - shift, vr_p, vl_p])))
        nlp.set_value("z_lo", 1.0)
        nlp.set_value("z_hi", float(z_hi))
        nlp.set_value("z_step", Ts / dz)
        nlp.set_value("z_half", 0.5 * Ts / dz)
        nlp.set_value("loss_per_z", dz)
        self.slots = set()  # rows of the cover in the static slots
        st = np.zeros((3, S))
        st[0] = pose0[0] - 50.0 - 5.0 * np.arange(S)
        st[1] = pose0[1] - 50.0
        if len(cover.radii_m):
            c, rad = cover.centers_m, cover.radii_m
            # near the base's window, the robot and the start's guess (a manoeuvre off the path)
            win = base.sample(np.linspace(t_start, hi, 60))[:, :2]
            reach = 2 * self.static_reach_m  # forced discs count up to there
            gap = disc_gaps(cover, np.vstack([pose0[None, :2], win]), reach)
            if near_xy is not None:
                gap = np.minimum(gap, disc_gaps(cover, np.vstack([pose0[None, :2], near_xy]), reach))
            order = np.argsort(gap)
            order = order[gap[order] < self.static_reach_m]
            # obstacles a certificate found entered come first (the nearest six can miss one)
            forced = [k for k in sorted(self.force_static) if gap[k] < 2 * self.static_reach_m]
            if cover.n_chain:  # chain discs can be many: the nearest of them first
                forced.sort(key=lambda k: gap[k])
            order = np.array(forced + [k for k in order if k not in forced], dtype=int)[:S]
            self.slots = set(order.tolist())
            st[0, :len(order)] = c[order, 0]
            st[1, :len(order)] = c[order, 1]
            st[2, :len(order)] = rad[order]
        nlp.set_value("st", st)
        Sn = base.sample(t_start + Ts * np.arange(M + 1))
        nlp.set_value("ref", np.vstack([Sn[:, 0], Sn[:, 1]]))
        return tau_a, dz, z_hi, shift

    def _guess_from(self, traj: Trajectory, t_start, pose0, shift):
        """Initial guess: a trajectory's poses at the node times and the arc commands between them."""
        Sn = traj.sample(t_start + self.Ts * np.arange(self.M + 1))
        X_g = np.vstack([Sn[:, 0], Sn[:, 1], Sn[:, 2] - shift])
        X_g[:, 0] = pose0
        return X_g, self.commands_guess(X_g)

    def commands_guess(self, X_g: np.ndarray) -> np.ndarray:
        """Wheel commands ``(2, M)`` of the arcs through guessed nodes ``(3, M + 1)``, clipped to
        the wheel speed limit."""
        v_g, w_g, _ = arc_commands(X_g.T, self.Ts)
        vr_g, vl_g = body_to_wheel_speeds(v_g, w_g, self.robot.wheel_base_m)
        vmax = self.robot.max_wheel_speed_mps
        return np.clip(np.vstack([vr_g, vl_g]), -vmax, vmax)

    @staticmethod
    def _obstacle_d2(X_g, obs_par):
        """Squared distances of the guess's nodes 1..M to each obstacle (K, M)."""
        K = obs_par.shape[0] // 2
        return np.stack([(X_g[0, 1:] - obs_par[2 * k, 1:]) ** 2 + (X_g[1, 1:] - obs_par[2 * k + 1, 1:]) ** 2
                         for k in range(K)])


class DirectNLP:
    """The window NLP's IPOPT solver, called directly: the problem is modelled with
    :class:`casadi.Opti` (readable constraints), but each solve calls the ``nlpsol``
    Function on argument vectors kept here, skipping Opti's per-solve bookkeeping (a
    noticeable share of a warm solve); the iterates are the same. Parameters and initial values
    are written by name (:meth:`set_value`, :meth:`set_initial`, :attr:`lam_g0`), results
    read by name (:meth:`value`, :meth:`lam_g`) after :meth:`solve`."""

    def __init__(self, opti, variables: dict, parameters: dict, options: dict):
        import casadi as ca

        self.opti, self.variables, self.parameters, self.options = opti, variables, parameters, options
        self.solver = ca.nlpsol("window_nlp", "ipopt", {"x": opti.x, "p": opti.p, "f": opti.f, "g": opti.g}, options)
        self.bounds = ca.Function("window_bounds", [opti.p], [opti.lbg, opti.ubg])
        self.x_index = {n: (_positions(v, opti.x), v.shape) for n, v in variables.items()}
        self.p_index = {n: _positions(v, opti.p) for n, v in parameters.items()}
        # Opti refused to solve with a parameter never set; here it would silently stay 0
        named = np.sort(np.concatenate([np.zeros(0, dtype=int), *self.p_index.values()]))
        if not np.array_equal(named, np.arange(opti.p.numel())):
            raise InputError(f"parameters: {opti.p.numel()} entries in the Opti model, {len(named)} named "
                             f"({len(np.unique(named))} distinct): name every parameter exactly once")
        self.p = np.zeros(opti.p.numel())
        self.x0 = np.zeros(opti.x.numel())
        self.lam_g0 = np.zeros(opti.ng)
        self.result: dict | None = None

    def set_value(self, name: str, value) -> None:
        """A parameter's value (an array of its shape, a vector's as a flat array, or a scalar
        for all its entries; any other shape is refused, as Opti's ``set_value`` does)."""
        self.p[self.p_index[name]] = _column_major(name, value, self.parameters[name].shape)

    def set_initial(self, name: str, value) -> None:
        """A variable's initial value (as :meth:`set_value`)."""
        idx, shape = self.x_index[name]
        self.x0[idx] = _column_major(name, value, shape)

    def solve(self) -> dict:
        """One IPOPT run from the current arguments; returns the solver's statistics. Arguments
        CasADi refuses (a NaN, say) give status ``Solver_Error``, no iterations, and the start as
        the result."""
        lbg, ubg = self.bounds(self.p)
        try:
            self.result = self.solver(x0=self.x0, p=self.p, lbg=lbg, ubg=ubg, lam_g0=self.lam_g0)
        except RuntimeError:
            self.result = {"x": self.x0.copy(), "lam_g": self.lam_g0.copy(), "f": math.nan}
            return {"return_status": SOLVER_ERROR, "iter_count": 0, "iterations": {}, "success": False}
        return self.solver.stats()

    def value(self, name: str) -> np.ndarray:
        """A variable's value in the last result, in its own shape (2-D)."""
        idx, shape = self.x_index[name]
        return np.asarray(self.result["x"]).reshape(-1)[idx].reshape(shape, order="F")

    def lam_g(self) -> np.ndarray:
        """The constraint multipliers of the last result."""
        return np.asarray(self.result["lam_g"]).reshape(-1)


def _column_major(name: str, value, shape: tuple) -> np.ndarray:
    """``value`` flattened column-major for a symbol of ``shape``; a transposed matrix of the
    same size would silently scramble the entries, so only the symbol's own shape, a scalar,
    or a vector in any orientation is accepted."""
    a = np.asarray(value, dtype=float)
    vector = 1 in shape and a.size == shape[0] * shape[1] and a.ndim <= 2 and (a.ndim < 2 or 1 in a.shape)
    if not (a.size == 1 or tuple(a.shape) == tuple(shape) or vector):
        raise InputError(f"{name}: a value of shape {a.shape} for a {shape[0]}x{shape[1]} symbol")
    return np.ravel(a, order="F")


def _positions(symbol, stacked) -> np.ndarray:
    """Where the entries of ``symbol`` (column-major) sit in Opti's stacked vector ``stacked``."""
    import casadi as ca

    rows, cols = ca.jacobian(ca.vec(symbol), stacked).sparsity().get_triplet()
    out = np.empty(len(rows), dtype=int)
    out[np.asarray(rows)] = cols
    return out


#: the status of a solve whose arguments CasADi refused (no iterate)
SOLVER_ERROR = "Solver_Error"
#: suffix of a start solved again because its answer entered chain discs outside the slots
DISC_RETRY = "+discs"
#: IPOPT's status when the decision budget's callback stopped it, and ours when no time was left to start
BUDGET_STOP = "User_Requested_Stop"
BUDGET_SPENT = "Decision_Budget_Spent"


def deadline_callback(nx: int, ng: int, n_par: int):
    """A :class:`casadi.Callback` for IPOPT's ``iteration_callback``: after every iteration it
    asks IPOPT to stop once its ``clock`` (default :func:`time.perf_counter`) reaches its
    ``deadline_s`` attribute (inf: never), so that a solve ends within the decision budget (status
    ``User_Requested_Stop``, the last iterate readable)."""
    import casadi as ca

    class DeadlineStop(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.deadline_s = math.inf
            self.clock = time.perf_counter
            self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "f": 1, "p": n_par, "lam_p": n_par}
            self.construct("deadline_stop", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "stop"

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(self.sizes[ca.nlpsol_out(i)], 1)

        def eval(self, arg):
            return [1.0 if self.clock() >= self.deadline_s else 0.0]

    return DeadlineStop()


def shifted_iterate(X: np.ndarray, U: np.ndarray, n_sh: int, pose0) -> tuple[np.ndarray, np.ndarray]:
    """An iterate ``X (3, M + 1)``, ``U (2, M)`` moved ``n_sh`` samples on (the last node and
    command held at the end), its first node the robot's pose ``pose0``: a warm start at a
    later sample."""
    X_g = np.concatenate([X[:, n_sh:], np.repeat(X[:, -1:], n_sh, axis=1)], axis=1)
    U_g = np.concatenate([U[:, n_sh:], np.repeat(U[:, -1:], n_sh, axis=1)], axis=1)
    X_g[:, 0] = pose0
    return X_g, U_g


def shifted_rows(lam: np.ndarray, blocks, n_sh: int) -> np.ndarray:
    """Constraint multipliers moved ``n_sh`` nodes on: within each node-indexed block
    ``(first row, rows, rows per node)`` the rows of node ``j + n_sh`` become node ``j``'s (the
    last node's repeated at the end); the other rows (start, rejoin, tail) are kept."""
    out = np.array(lam, dtype=float)
    for g0, n, per in blocks:
        seg = out[g0:g0 + n].copy()
        k = min(n_sh * per, n - per)
        out[g0:g0 + n] = np.concatenate([seg[k:], np.tile(seg[n - per:], k // per)])
    return out


def _pad_pred(pred, K, pose0):
    """Predictions padded to ``K`` obstacles with far-away dummies (as in the parameters)."""
    out = list(pred)
    for k in range(len(pred), K):
        out.append(np.tile([pose0[0] + 50.0 + 5.0 * k, pose0[1] + 50.0], (pred.shape[1], 1)))
    return out


def _rank(c):
    """Order of NLP results: keeping N first, then the earliest arrival (least time lost),
    or the least slack for results that do not keep N."""
    return (c["ok"], -c["arrival_s"] if c["ok"] else -c["slack_m2"])


def bspline2_fit(vals: np.ndarray) -> np.ndarray:
    """Control values of the cubic B-spline (integer knots) that interpolates ``vals``
    (rows) at the integer points (a tridiagonal solve)."""
    n = vals.shape[1]
    A = np.zeros((n, n))
    idx = np.arange(n)
    A[idx, idx] = 2.0 / 3.0
    A[idx[:-1], idx[:-1] + 1] = 1.0 / 6.0
    A[idx[1:], idx[1:] - 1] = 1.0 / 6.0
    return np.linalg.solve(A, vals.T).T


def window_trajectory(plan: Trajectory, t_start: float, pose0, U: np.ndarray, tau_e: float,
                       kind: str = "replan") -> tuple[Trajectory, np.ndarray]:
    """The new plan: the window's exact arcs on the fine grid, then the old plan from ``tau_e``
    shifted in time. Returns ``(trajectory, dense window polyline)``."""
    Ts = plan.h * SUBSTEPS
    D = plan.wheel_base_m
    sub = SUBSTEPS
    M = len(U)
    fine = integrate_arcs(pose0, np.repeat(U[:, 0], sub), np.repeat(U[:, 1], sub), plan.h, D)  # (M sub + 1, 3)
    t_end_w = t_start + M * Ts
    delta = t_end_w - tau_e
    tail_t = t_end_w + plan.h * np.arange(1, int(math.ceil((plan.t_last - tau_e) / plan.h - 1e-9)) + 1)
    St = plan.sample(tail_t - delta)
    th_shift = 2 * math.pi * round((St[0, 2] - fine[-1, 2]) / (2 * math.pi)) if len(St) else 0.0
    x = np.concatenate([fine[:, 0], St[:, 0]])
    y = np.concatenate([fine[:, 1], St[:, 1]])
    th = np.concatenate([fine[:, 2], St[:, 2] - th_shift])
    # speeds on the fine grid: linear through the held commands at the step midpoints (so
    # their rate of change is the commands' difference over Ts), then the plan's
    t_w = t_start + plan.h * np.arange(M * sub + 1)
    t_mid = t_start + Ts * (np.arange(M) + 0.5)
    S_e = plan.sample(tau_e)[0]
    v_c = 0.5 * (U[:, 0] + U[:, 1])
    w_c = (U[:, 0] - U[:, 1]) / D
    vv = np.concatenate([np.interp(t_w, np.append(t_mid, t_end_w), np.append(v_c, S_e[3])), St[:, 3]])
    ww = np.concatenate([np.interp(t_w, np.append(t_mid, t_end_w), np.append(w_c, S_e[4])), St[:, 4]])
    traj = Trajectory(t_start, plan.h, x, y, th, vv, ww, plan.t_end + delta, D, kind)
    dense = integrate_arcs(pose0, np.repeat(U[:, 0], 8), np.repeat(U[:, 1], 8), Ts / 8, D)[:, :2]
    return traj, dense


def deflected_start(plan: Trajectory, obs, t_start: float, window_s: float, need_m: float) -> Trajectory:
    """An initial guess that goes around the predicted obstacles: the plan with the points
    of its window pushed away from each obstacle's predicted position at the same time to
    ``need_m + 0.15`` m (the push smoothed along the window, Gaussian 0.6 s, and faded in and
    out over 1 s), the rest of the plan unchanged."""
    from scipy.ndimage import gaussian_filter1d

    h = plan.h
    j0 = int(round((t_start - plan.t0) / h))
    j1 = min(len(plan.x) - 1, j0 + int(round(window_s / h)))
    if j1 - j0 < 4:
        return plan
    t = plan.t0 + h * np.arange(j0, j1 + 1)
    th_w = plan.theta[j0:j1 + 1]
    xy = np.column_stack([plan.x[j0:j1 + 1], plan.y[j0:j1 + 1]])
    push = np.zeros_like(xy)
    for o in obs.predict(t):
        d = xy - o
        dist = np.hypot(d[:, 0], d[:, 1])
        u = d / np.maximum(dist, 1e-9)[:, None]
        left = np.column_stack([-np.sin(th_w), np.cos(th_w)])  # right on the track: go left
        u = np.where((dist < 1e-3)[:, None], left, u)
        push += u * np.maximum(need_m + 0.15 - dist, 0.0)[:, None]
    if not np.any(push):
        return plan
    push = gaussian_filter1d(push, 0.6 / h, axis=0, mode="nearest")
    n = len(t)
    fade = np.clip(np.minimum(np.arange(n), n - 1 - np.arange(n)) / (1.0 / h), 0.0, 1.0)
    xy = xy + push * fade[:, None]
    x = plan.x.copy()
    y = plan.y.copy()
    th = plan.theta.copy()
    v = plan.v.copy()
    x[j0:j1 + 1], y[j0:j1 + 1] = xy[:, 0], xy[:, 1]
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    th[j0 + 1:j1 + 1] = th_w[1:] + (heading - th_w[1:] + np.pi) % (2 * np.pi) - np.pi
    v[j0 + 1:j1 + 1] = np.hypot(d[:, 0], d[:, 1]) / h
    om = np.gradient(th, h)
    return Trajectory(plan.t0, h, x, y, th, v, om, plan.t_end, plan.wheel_base_m, "deflected")


def replan_option(plan: Trajectory, obs: Observation, t_start: float, state: RobotState,
                  ctx: DecisionContext) -> Option:
    """The re-optimisation option at a trigger (see the module docstring)."""
    t0 = time.perf_counter()
    nlp: ReplanNLP = ctx.nlp
    robot = ctx.robot
    need = ctx.safety_m + 0.6 * ctx.margin_m  # re-timed starts plan for N + margin; accepted at N + margin/2
    if len(obs.positions) > nlp.K:
        return Option("replan", False, reason=f"more moving obstacles ({len(obs.positions)}) than the NLP handles",
                      solve_time_s=time.perf_counter() - t0)
    if plan.t_end - t_start < 2 * robot.sample_time_s:
        return Option("replan", False, reason="too close to the goal to re-plan", solve_time_s=time.perf_counter() - t0)
    # starts: any feasible re-timed plans first (their windows are feasible starts), the plan
    # (or the previous solution), then a guess that goes around the obstacles
    pre = tuple(state.hints)[:1]
    # with a budget and evade_early one start only: the budget left goes to the evasive manoeuvres
    early = ctx.evades_early
    post = () if early else (deflected_start(plan, obs, t_start, nlp.M * nlp.Ts, need),)
    res = nlp.solve(plan, obs, t_start, state.pose, state.wheels, need, ctx.scenario, hints=post, pre=pre,
                    max_starts=1 if early else None, **jerk_args(state, ctx))
    return checked_option(res, plan, obs, t_start, state, ctx, t0)


def checked_option(res: dict, plan: Trajectory, obs: Observation, t_start: float, state: RobotState,
                   ctx: DecisionContext, t0: float, *,
                    mode: str = "replan", verify_s: float | None = None,
                    loss_ref_s: float | None = None) -> Option:
    """An NLP answer checked independently of the NLP: the commands re-integrated with the
    exact-arc model, the wheel limits, the window path certified against the static
    scenario, the rejoin, the end at the goal (the end of ``plan``; not with
    ``mode="evade"``: that plan ends in a hold) and the predicted clearance over
    ``verify_s`` (default ``ctx.verify_s``).

    The option is *feasible* if it keeps ``N + margin/2`` on the prediction; an answer that
    passes every other check but not the clearance is kept as a *usable* plan (a best effort
    when no option keeps N, with the predicted shortfall)."""
    robot = ctx.robot
    N = ctx.safety_m
    detail = {"mode": mode, "status": res["status"], "starts": res.get("starts"), "cut": bool(res.get("cut"))}
    if not (res["ok"] or res.get("converged") or res.get("inf_pr", math.inf) < 1e-7):
        return Option("replan", False, reason=res["reason"], solve_time_s=time.perf_counter() - t0, detail=detail)
    U = res["U"]
    vmax = float(np.max(np.abs(U)))
    Ts = robot.sample_time_s
    Uh = np.vstack([np.asarray(state.wheels if state.wheels_prev is None else state.wheels_prev)[None], np.asarray(state.wheels)[None], U])
    dU = np.abs(np.diff(Uh[1:], axis=0)) / Ts
    jerk = np.abs(np.diff(Uh, 2, axis=0)) / Ts**2
    over_jerk = ctx.jerk_limited and float(jerk.max()) > robot.max_wheel_jerk_mps3 * (1 + 1e-6)
    if (vmax > robot.max_wheel_speed_mps * (1 + 1e-6) or float(dU.max()) > robot.max_wheel_accel_mps2 * (1 + 1e-6)
            or over_jerk):
        return Option("replan", False, reason="NLP commands exceed the wheel limits",
                      solve_time_s=time.perf_counter() - t0, detail=detail)
    base = res["base"]
    new, dense = window_trajectory(base, t_start, state.pose, U, res["tau_e"], kind=mode)
    sc = ctx.scenario
    local = sc.with_changes(start_m=(float(dense[0, 0]), float(dense[0, 1])),
                            goal_m=(float(dense[-1, 0]), float(dense[-1, 1])))
    cert = certify(dense, local)
    if not cert.valid:
        # what it entered is constrained from the next solve on: the circle, or the chain discs
        # where the window comes closer to a polygon or map cell than the chains' band
        if sc.polygon_set is not None:
            cover = static_cover(sc, ctx.nlp_static_margin_m, ctx.nlp_chain_overreach_m)
            ctx.nlp.force_static.update(entered_discs(cover, sc, dense))
        elif cert.closest_obstacle is not None and cert.min_clearance_m < 0:
            ctx.nlp.force_static.add(int(cert.closest_obstacle))
        return Option("replan", False, reason=f"window path not certified: {cert.reason}",
                      solve_time_s=time.perf_counter() - t0, detail=detail)
    # the rejoin: the end pose must match the plan there
    end_gap = float(np.hypot(*(dense[-1] - base.sample(res["tau_e"])[0, :2])))
    if end_gap > 0.01:
        return Option("replan", False, reason=f"window misses the rejoin point by {end_gap:.3f} m",
                      solve_time_s=time.perf_counter() - t0, detail=detail)
    if mode != "evade":
        goal_gap = float(np.hypot(new.x[-1] - plan.x[-1], new.y[-1] - plan.y[-1]))
        if goal_gap > 0.01:
            return Option("replan", False, reason=f"re-optimised plan ends {goal_gap:.3f} m from the goal",
                          solve_time_s=time.perf_counter() - t0, detail=detail)
    ok, dmin = verify_plan(new, obs, t_start, ctx.verify_s if verify_s is None else verify_s, N + 0.5 * ctx.margin_m)
    ok = ok and res["ok"]
    loss = new.t_end - (plan.t_end if loss_ref_s is None else loss_ref_s)
    detail.update(ipopt_status=res["status"], iterations=res["iterations"], nlp_time_s=res["solve_time_s"],
                  window_clearance_m=cert.min_clearance_m)
    what = {"evade": "evasive manoeuvre", "resume": "return to the path"}.get(mode, "re-optimised plan")
    return Option("replan", ok, plan=new, usable=True, time_loss_s=loss, predicted_min_distance_m=dmin,
                  solve_time_s=time.perf_counter() - t0,
                  reason="" if ok else f"{what} predicted at {dmin:.3f} m < N + margin/2", detail=detail)


def jerk_args(state: RobotState, ctx: DecisionContext) -> dict:
    """The NLP's per-decision keywords: the jerk rows (from the two last commands, when the
    run is jerk-limited), the static margin at the nodes and the step's deadline."""
    return {"u_prev2": state.wheels_prev, "jerk_limited": ctx.jerk_limited, "static_margin_m": ctx.nlp_static_margin_m,
            "chain_overreach_m": ctx.nlp_chain_overreach_m,
            "deadline_s": ctx.deadline_s, "clock": ctx.clock}
