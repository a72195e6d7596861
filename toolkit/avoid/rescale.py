"""Velocity rescaling (the paper's first avoidance method, Fig. 3, Figs 10-11) as a convex QP.

Keep the path, change the timing. The new timing is a *time warp* of the current plan:
plan time ``tau`` is reached at absolute time ``t(tau)``, with slowness ``w = dt/dtau``
(``w < 1``: faster than planned, ``w > 1``: slower). On the plan's own path this is the
slowness of the brief, ``u = 1/sdot = w / sdot_plan``, and ``t(s_i) = t0 + sum u_j ds_j`` becomes
``T_i = t0 + sum (w_j + w_j+1)/2 dtau`` on a uniform grid of plan time (an ``s``-grid with
``ds_j = sdot_plan dtau``, which also covers the robot at rest, where ``u`` is infinite, and any
plan geometry, e.g. a re-optimised window).

Variables: ``w_0..w_n`` (piecewise linear in ``tau``) and the arrival times ``T_0..T_n``.

* arrival times (exact, linear): ``T_0 = t0``, ``T_i+1 - T_i = (w_i + w_i+1) dtau / 2``;
* wheel speed (exact, linear): each wheel's rim speed is ``V(tau) / w``, so
  ``w_i >= max(|V_R|, |V_L|)(tau_i) / (speed_share v_wheel)``; ``w <= w_max`` (a crawl, not a stop);
  ``w_0 = 1`` (continuity) and ``w_n = 1`` (back to the planned speed once past);
* conflict zones: for each node and each obstacle, the interval ``(t_in, t_out)`` during
  which the predicted obstacle is within ``N + margin`` of the node's point; a zone (a run
  of such nodes) is passed *before* (``T_i <= t_in - eps``: speed up) or *after*
  (``T_i >= t_out + eps``: slow down): bounds on ``T``, so switching options only changes
  the bound vectors;
* wheel acceleration (not linear in ``w``): ``a = alpha_p / w^2 - V w' / w^3`` (``alpha_p`` the
  plan's wheel acceleration, ``w' = dw/dtau``), linearised around the current iterate and
  re-solved (sequential convex programming, each solve warm: a first solve without the
  acceleration rows gives the first linearisation point, then at most ``scp_iterations``
  linearise-and-solve rounds) until the true value, checked after each solve at both ends
  of every interval, is within the limit;
* objective: closest to the planned timing, ``sum (w_i - 1)^2 dtau``, plus smoothness
  ``lambda_1 sum (w')^2 dtau + lambda_2 sum (w'')^2 dtau`` (the penalty on ``w''`` keeps the
  speed changes jerk-limited in effect; the jerk is reported, not constrained).

Before any solve, a choice of zones that the speed bounds alone cannot meet (the first,
speed-only QP infeasible) is rejected exactly by interval propagation (:func:`_speed_feasible`,
about 0.05 ms): on the encounter bench that is about 70 % of the choices that pass the zone
checks, and OSQP took hundreds of iterations (0.5-8 ms) to call each one infeasible.

Backends: ``"osqp"`` (default) calls OSQP directly: the problem is set up once per QP object
(fixed sparsity; the workspaces of :func:`rescale_options`' keys in the constructor, under
1 ms each), a re-solve only updates ``Px``, ``Ax``, ``l``, ``u`` and is warm-started. The
speed-only first solve runs in a workspace of its own on the ``T`` and interval rows (a third
of the rows, about 3 us per ADMM iteration against 6-9 us; median 300 iterations, about 1 ms
for 101 nodes), the acceleration rounds warm from it (median 25 iterations, about 0.5 ms;
long crawls reach the 1000-iteration cap, 5-7 ms). A whole rescaling decision
(``python bench/encounters.py --n 500 --workers 2``, strategy rescale): median 0.4 ms (most
triggers have no choice the speed bounds can meet), p99 25 ms; one option median 0.02 ms,
p99 9 ms. ``"cvxpy"`` builds the same QP once with
:class:`cvxpy.Parameter` data (DPP, so a re-solve does not rebuild it) and solves it with
OSQP through cvxpy (about 4-6 ms per solve, over the 5 ms budget of a trigger with its few
SCP solves): it is the readable reference and is tested to give the same solution.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from ..kinematics import body_to_wheel_speeds
from .monitor import verify_plan
from .types import DecisionContext, Observation, Option, Trajectory

__all__ = ["RescaleQP", "QPSolution", "conflict_intervals", "conflict_zones", "warp_trajectory",
           "rescale_options"]


# ----------------------------------------------------------------------------- conflicts


def conflict_intervals(points: np.ndarray, obs, need_m: float, t_lo: float, t_hi: float):
    """Time intervals during which each predicted obstacle is within ``need_m`` of each point.

    ``points`` (n, 2); ``obs`` an :class:`toolkit.avoid.types.Observation` (constant-velocity
    prediction). Returns ``(t_in, t_out)``, each ``(K, n)``, clipped to ``[t_lo, t_hi]``;
    NaN where there is no conflict in that span.
    """
    p = np.asarray(points, dtype=float)
    r0 = p[None, :, :] - obs.positions[:, None, :]  # (K, n, 2)
    v = obs.velocities[:, None, :]
    a = np.sum(v * v, axis=-1)  # (K, 1)
    b = -2.0 * np.sum(r0 * v, axis=-1)
    need = need_m + (0.0 if obs.excess_m is None else np.asarray(obs.excess_m)[:, None])
    c = np.sum(r0 * r0, axis=-1) - need**2
    a_b = np.broadcast_to(a, b.shape)
    static = a_b < 1e-12
    disc = b * b - 4.0 * a_b * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    den = np.where(static, 1.0, 2.0 * a_b)
    t1 = (-b - sq) / den + obs.t_s
    t2 = (-b + sq) / den + obs.t_s
    t1 = np.where(static, -np.inf, t1)
    t2 = np.where(static, np.inf, t2)
    has = np.where(static, c < 0, disc > 0)
    t1c = np.maximum(t1, t_lo)
    t2c = np.minimum(t2, t_hi)
    has &= t2c > t1c
    return np.where(has, t1c, np.nan), np.where(has, t2c, np.nan)


def conflict_zones(t_in: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of conflicting nodes: ``(obstacle, first node, last node)`` per zone."""
    zones = []
    for k, row in enumerate(~np.isnan(t_in)):
        idx = np.nonzero(row)[0]
        if not len(idx):
            continue
        breaks = np.nonzero(np.diff(idx) > 1)[0]
        starts = np.concatenate([[idx[0]], idx[breaks + 1]])
        ends = np.concatenate([idx[breaks], [idx[-1]]])
        zones.extend((k, int(a), int(b)) for a, b in zip(starts, ends))
    return zones


# ----------------------------------------------------------------------------- QP


@dataclass
class QPSolution:
    """Result of :meth:`RescaleQP.solve`. ``ok``: a solution within all limits was found.

    ``w``: node slowness (n + 1) of the executed warp (piecewise linear in ``tau``), ``T``:
    the node arrival times it gives (trapezoid rule: what the robot will do), ``T_qp``: the
    QP's own arrival times (they differ by a few ms at most, covered by the time margin).
    """

    ok: bool
    w: np.ndarray | None
    T: np.ndarray | None
    status: str
    iterations: int
    solve_time_s: float
    max_wheel_speed_mps: float = math.nan
    max_wheel_accel_mps2: float = math.nan
    reason: str = ""
    T_qp: np.ndarray | None = None
    admm_iterations: int = 0


def _node_slowness(T: np.ndarray, dtau: float) -> np.ndarray:
    """Node slowness of the warp from arrival times: interval slowness ``dT/dtau`` averaged
    at the interior nodes, the end intervals' values at the ends."""
    wh = np.diff(T) / dtau
    w = np.empty(len(T))
    w[0], w[-1] = wh[0], wh[-1]
    w[1:-1] = 0.5 * (wh[:-1] + wh[1:])
    return w


def _speed_feasible(T_lo, T_hi, d_lo, d_hi, tol_s: float = 1e-4) -> bool:
    """Whether arrival times ``T`` exist with ``T_lo <= T <= T_hi`` and increments
    ``d_lo <= diff(T) <= d_hi`` (the QP without its acceleration rows). Exact: the times
    reachable at node ``i`` form the interval ``[a_i, b_i]``, ``a_i = max(a_i-1 + d_lo, T_lo_i)``
    (in closed form ``C_i + max_k<=i (T_lo_k - C_k)``, ``C`` the cumulative ``d_lo``), likewise
    ``b_i``; feasible iff every interval is non-empty (``tol_s``: rounding slack, inside the
    violation of the arrival times the QP accepts)."""
    C = np.concatenate([[0.0], np.cumsum(d_lo)])
    D = np.concatenate([[0.0], np.cumsum(d_hi)])
    a = C + np.maximum.accumulate(T_lo - C)
    b = D + np.minimum.accumulate(T_hi - D)
    return bool(np.all(a <= b + tol_s))


def _accel_true(w, V, alpha, dtau):
    """True wheel acceleration of the warp (``w`` linear between nodes) at both ends of every
    interval: ``(2 wheels, 2 ends, n)``."""
    s = np.diff(w) / dtau
    out = np.empty((V.shape[0], 2, len(s)))
    for e, sl in ((0, slice(0, -1)), (1, slice(1, None))):
        we = w[sl]
        out[:, e] = alpha[:, sl] / we**2 - V[:, sl] * s / we**3
    return out


class RescaleQP:
    """The rescaling QP on ``n`` intervals (``n + 1`` nodes), set up once, re-solved warm.

    Formulation: the variables are the arrival times ``T_0..T_n`` (cumulative slowness:
    ``T_j+1 - T_j = w_j dtau``, ``w_j`` the slowness of interval ``j``), so that every
    constraint is banded: conflict bounds on ``T``, wheel speed bounds on ``dT``, linearised
    wheel accelerations on second differences (at interior node ``i``: slowness
    ``(T_i+1 - T_i-1) / 2 dtau``, its rate ``(T_i+1 - 2 T_i + T_i-1) / dtau^2``). This is the same
    QP as one in the slowness with ``T`` eliminated (an invertible linear map), but OSQP's
    ADMM converges 10-50 times faster on it than on slowness variables with an equality
    chain or dense cumulative rows (measured: thousands of iterations against a few
    hundred cold, tens warm). OSQP runs unscaled (``scaling=0``, ``rho=1``), which on this
    problem is several times faster than its default Ruiz scaling (rows: ``T`` in s, the
    interval slowness ``dT/dtau``, accelerations in m/s^2).

    Parameters
    ----------
    n : intervals of the plan-time grid (100 by default: 80 ms steps on an 8 s window).
    backend : ``"osqp"`` (direct) or ``"cvxpy"`` (cvxpy Parameters + OSQP).
    lambda1, lambda2 : smoothness weights on ``w'`` and ``w''``.
    w_max : largest slowness (slowest crawl = plan speed / w_max).
    scp_iterations : most linearise-and-solve rounds for the acceleration limits.
    damping : fraction of the way the linearisation point moves to each new solution.
    """

    def __init__(self, n: int = 100, backend: str = "osqp", lambda1: float = 0.05, lambda2: float = 0.005,
                 w_max: float = 25.0, scp_iterations: int = 8, damping: float = 0.7):
        if backend not in ("osqp", "cvxpy"):
            raise ValueError(f"backend must be 'osqp' or 'cvxpy', got {backend!r}")
        self.n = int(n)
        if self.n < 8:
            raise ValueError("n must be >= 8")
        self.backend = backend
        self.lambda1, self.lambda2 = float(lambda1), float(lambda2)
        self.w_max = float(w_max)
        self.scp_iterations = int(scp_iterations)
        self.damping = float(damping)
        self.admm_budget = 3000  # OSQP iterations per solve() (about 20 ms): a real-time cap
        # read when a workspace is set up (those of rescale_options' keys: below, at construction)
        self.osqp_settings = dict(verbose=False, eps_abs=1e-5, eps_rel=1e-5, max_iter=1000, polishing=True,
                                  warm_starting=True, scaling=0, rho=1.0, eps_prim_inf=1e-5, eps_dual_inf=1e-5)
        self.viol_tol = 2e-4
        self.viol_tol_T_s = 1e-3
        n, n1 = self.n, self.n + 1
        D1 = sp.diags([-np.ones(n), np.ones(n)], [0, 1], shape=(n, n1))
        Dd = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
        Ddd = sp.diags([np.ones(n - 2), -2 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n))
        self._Q0 = (D1.T @ D1).toarray()
        self._Q1 = ((Dd @ D1).T @ (Dd @ D1)).toarray()
        self._Q2 = ((Ddd @ D1).T @ (Ddd @ D1)).toarray()
        self._q0 = -2.0 * (D1.T @ np.ones(n))
        pat = sp.triu(sp.csc_matrix(np.abs(self._Q0) + np.abs(self._Q1) + np.abs(self._Q2))).tocsc()
        pat.sort_indices()
        self._P = pat
        self._P_cache = (math.nan, None)
        self._P_rows = pat.indices.copy()
        self._P_cols = np.repeat(np.arange(n1), np.diff(pat.indptr))
        rows, cols = [], []
        r = 0
        for i in range(n1):  # T bounds
            rows.append(r); cols.append(i); r += 1
        for j in range(n):  # interval slowness (speed bounds)
            rows += [r, r]; cols += [j, j + 1]; r += 1
        self._acc0 = r
        # node slowness as a linear map of T (times 1/dtau): the ends take the end intervals',
        # interior nodes the mean of their two intervals (the warp the robot executes)
        Mw = np.zeros((n1, n1))
        Mw[0, :2] = [-1.0, 1.0]
        Mw[n, n - 1:] = [-1.0, 1.0]
        for i in range(1, n):
            Mw[i, i - 1], Mw[i, i + 1] = -0.5, 0.5
        self._Mw = Mw
        # accel rows: per wheel, per end e of interval j (node j + e), the true acceleration of
        # the executed warp there: alpha/w^2 - V s/w^3 with w the node slowness and s the
        # interval's slope (w_j+1 - w_j)/dtau, linearised; they involve T_j-1 .. T_j+2
        ent_row, ent_m, ent_j, ent_c = [], [], [], []
        for wheel in range(2):
            for e in range(2):
                for j in range(n):
                    cs = sorted(set(np.nonzero(Mw[j])[0]) | set(np.nonzero(Mw[j + 1])[0]))
                    for c in cs:
                        rows.append(r); cols.append(c)
                        ent_row.append(r - self._acc0); ent_m.append(j + e); ent_j.append(j); ent_c.append(c)
                    r += 1
        self._ent_row = np.array(ent_row)
        self._row_wheel = np.repeat([0, 0, 1, 1], n)
        self._row_node = np.tile(np.concatenate([np.arange(n), np.arange(1, n1)]), 2)
        self._ent_slot = np.array(ent_c) - (np.array(ent_j) - 1)  # 0..3: T_j-1 .. T_j+2
        self._ent_am = Mw[np.array(ent_m), np.array(ent_c)]
        self._ent_ad = Mw[np.array(ent_j) + 1, np.array(ent_c)] - Mw[np.array(ent_j), np.array(ent_c)]
        self.m = r
        order = np.arange(len(rows)) + 1.0
        A = sp.coo_matrix((order, (rows, cols)), shape=(self.m, n1)).tocsc()
        A.sort_indices()
        self._A_perm = (A.data - 1).astype(int)
        self._A = A
        k = n1 + 2 * n  # entries of the T and interval rows (the first ones in ``rows``)
        A_s = sp.coo_matrix((order[:k], (rows[:k], cols[:k])), shape=(self._acc0, n1)).tocsc()
        A_s.sort_indices()
        self._A_speed_perm = (A_s.data - 1).astype(int)
        self._A_speed = A_s
        self._A_eval = {"full": A.copy(), "speed": A_s.copy()}  # for the violation check
        self._pending: dict = {}
        self._solvers: dict = {}
        self.time_limit_s = 0.0  # OSQP's time_limit for the next solve (s; 0: none)
        self._limited: set = set()  # workspaces whose time_limit is set
        self._last: dict = {}
        self._cvx = None
        if backend == "osqp":  # the workspaces of :func:`rescale_options`' keys, set up here (about
            # 1 ms each) rather than in a trigger; a solve updates all their data
            dtau = 0.08
            Px, coef = self._P_values(dtau), np.ones(len(self._ent_row))
            for key in ("before", "after", "mixed"):
                for slot, A0, perm, m in (((key, "speed"), A_s, self._A_speed_perm, self._acc0),
                                          (key, A, self._A_perm, self.m)):
                    self._setup_osqp(slot, Px, self._q0, A0, self._A_values(coef, dtau, perm),
                                     np.full(m, -np.inf), np.full(m, np.inf))

    # -- data
    def _P_values(self, dtau):
        if self._P_cache[0] == dtau:  # the window is the same at most triggers
            return self._P_cache[1]
        Q = (2.0 / dtau) * self._Q0 + (2.0 * self.lambda1 / dtau**3) * self._Q1 + (2.0 * self.lambda2 / dtau**5) * self._Q2
        self._P_cache = (dtau, Q[self._P_rows, self._P_cols])
        return self._P_cache[1]

    def _accel_rows(self, wbar, sbar, V, alpha, dtau, a_limit):
        """Linearised wheel acceleration rows (m/s^2 units, not normalised: on this problem
        the raw rows converge fastest) around node slowness ``wbar`` (n + 1) and interval
        slopes ``sbar`` (n): the values of the accel entries (pattern order) and the bounds."""
        # rows in the order (wheel, end, interval j): node m = j + end
        wh, m = self._row_wheel, self._row_node
        a_p, Vw, we, sb = alpha[wh, m], V[wh, m], wbar[m], np.tile(sbar, 4)
        g0 = a_p / we**2 - Vw * sb / we**3
        g_w = -2.0 * a_p / we**3 + 3.0 * Vw * sb / we**4
        g_s = -Vw / we**3
        const = g0 - g_w * we - g_s * sb
        er = self._ent_row
        vals = g_w[er] * self._ent_am / dtau + g_s[er] * self._ent_ad / dtau**2
        return vals, -a_limit - const, a_limit - const

    def _A_values(self, coef, dtau, perm=None):
        n, n1 = self.n, self.n + 1
        v = np.concatenate([np.ones(n1), np.tile([-1.0, 1.0], n) / dtau, coef])
        return v[self._A_perm if perm is None else perm]

    def _linearisation_point(self, x, dtau):
        W = self._Mw @ x / dtau
        return W, np.diff(W) / dtau

    # -- solve
    def solve(self, tau: np.ndarray, V: np.ndarray, alpha: np.ndarray, t0: float, T_lo: np.ndarray,
              T_hi: np.ndarray, v_limit: float, a_limit: float, end_free: bool = False,
              key: str = "default", deadline_s: float = math.inf, clock=time.perf_counter) -> QPSolution:
        """Solve the rescaling QP.

        Parameters
        ----------
        tau : (n + 1,) uniform plan-time nodes (``tau[0]`` = now).
        V, alpha : (2, n + 1) planned wheel speeds and accelerations (right, left) at the nodes.
        t0 : absolute time of node 0 (= ``tau[0]``).
        T_lo, T_hi : (n + 1,) bounds on the arrival times (conflict zones), +-inf for none.
        v_limit, a_limit : wheel speed and acceleration limits the QP enforces.
        end_free : the window ends at the goal (no return to the planned speed required).
        key : warm-start slot (one OSQP workspace per key, e.g. per pass direction).
        deadline_s, clock : the time on ``clock`` to give up by (the decision budget: no solve
            starts after it and, on the wall clock, OSQP's ``time_limit`` stops one running into
            it; inf: none).
        """
        t_start = time.perf_counter()
        n, n1 = self.n, self.n + 1
        self._pending.pop(key, None)
        if len(tau) != n1:
            raise ValueError(f"expected {n1} nodes, got {len(tau)}")
        dtau = float(tau[1] - tau[0])
        vmax = np.max(np.abs(V), axis=0)
        w_lo = np.maximum(np.maximum(vmax[:-1], vmax[1:]) / v_limit, 1.0 / 3.0)
        w_hi = np.full(n, self.w_max)
        w_lo[0] = w_hi[0] = 1.0
        if not end_free:
            w_lo[-1] = w_hi[-1] = 1.0
        if np.any(w_lo > w_hi + 1e-12):
            return QPSolution(False, None, None, "infeasible_bounds", 0, time.perf_counter() - t_start,
                              reason="planned wheel speed above the limit at the window's ends")
        T_lo = np.asarray(T_lo, dtype=float).copy()
        T_hi = np.asarray(T_hi, dtype=float).copy()
        T_lo[0] = T_hi[0] = t0
        if not _speed_feasible(T_lo, T_hi, w_lo * dtau, w_hi * dtau):
            # the first (speed-only) QP would be infeasible: decided exactly without OSQP,
            # whose infeasibility detection takes hundreds of iterations
            return QPSolution(False, None, None, "infeasible_speed", 0, time.perf_counter() - t_start,
                              reason="the conflict bounds cannot be met within the wheel speed and crawl limits")
        Px = self._P_values(dtau)
        q = self._q0.copy()
        wbar = np.ones(n1)
        sbar = np.zeros(n)
        guess = self._guess(key, tau, t0)
        status, it, admm, amax = "", 0, 0, math.nan
        # linearisation points: the last one that gave a solution (a safe point to back off to)
        good = (wbar.copy(), sbar.copy())
        backtracks = 0
        it = 0
        while it <= self.scp_iterations:
            left_s = deadline_s - clock()
            if left_s <= 0.0:
                return QPSolution(False, None, None, "budget", it, time.perf_counter() - t_start,
                                  reason="decision budget spent", admm_iterations=admm)
            self.time_limit_s = left_s if math.isfinite(left_s) and clock is time.perf_counter else 0.0
            coef, lo_a, hi_a = self._accel_rows(wbar, sbar, V, alpha, dtau, a_limit)
            if it == 0:  # first solve without the acceleration rows: a linearisation point
                lo_a = np.full_like(lo_a, -np.inf)  # near the answer even for large changes
                hi_a = np.full_like(hi_a, np.inf)
            l = np.concatenate([T_lo, w_lo, lo_a])
            u = np.concatenate([T_hi, w_hi, hi_a])
            x, status, k = self._solve_backend(Px, q, coef, l, u, key, guess if it == 0 else None, dtau)
            admm += k
            it += 1
            if x is not None and admm > self.admm_budget and it > 1:
                x, status = None, f"ADMM budget ({self.admm_budget} iterations) used"
            if x is None:
                if it == 1 or backtracks >= 3:
                    return QPSolution(False, None, None, status, it, time.perf_counter() - t_start,
                                      reason=f"QP {status}", admm_iterations=admm)
                # the linearisation point was too far from the answer: back off towards the last good one
                backtracks += 1
                wbar = 0.5 * (wbar + good[0])
                sbar = 0.5 * (sbar + good[1])
                continue
            wh = np.clip(np.diff(x) / dtau, w_lo, w_hi)
            Tq = t0 + np.concatenate([[0.0], np.cumsum(wh * dtau)])
            w = _node_slowness(Tq, dtau)
            acc = _accel_true(w, V, alpha, dtau)
            amax = float(np.max(np.abs(acc)))
            if it > 1 and amax <= a_limit * 1.02:
                T = t0 + np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * dtau)])
                speed = float(np.max(vmax / w))
                self._last[key] = (tau.copy(), x.copy())
                return QPSolution(True, w, T, status, it, time.perf_counter() - t_start, speed, amax,
                                  T_qp=x, admm_iterations=admm)
            if it > 1:
                good = (wbar.copy(), sbar.copy())
            wb, sb = self._linearisation_point(x, dtau)
            if it == 1:  # from the speed-only solution: half way from the plan's timing
                wbar, sbar = 0.5 * (wbar + wb), 0.5 * (sbar + sb)
            else:  # damped: the linearisation point moves part of the way (robust for large changes)
                wbar = wbar + self.damping * (wb - wbar)
                sbar = sbar + self.damping * (sb - sbar)
        return QPSolution(False, None, None, "accel_not_converged", it, time.perf_counter() - t_start,
                          max_wheel_accel_mps2=amax, admm_iterations=admm,
                          reason=f"linearised acceleration limit not met after {it} solves ({amax:.3g} m/s^2)")

    def _guess(self, key, tau, t0):
        """Warm start: the last solution of this slot moved to the new grid (its delay
        profile), else the planned timing."""
        if key in self._last:
            tau_p, T_p = self._last[key]
            delay = np.interp(tau, tau_p, T_p - tau_p, left=0.0, right=float(T_p[-1] - tau_p[-1]))
            delay = delay - delay[0]
            return tau + delay + (t0 - tau[0])
        return tau + (t0 - tau[0])

    def _solve_backend(self, Px, q, coef, l, u, key, guess, dtau):
        if self.backend == "osqp":
            return self._solve_osqp(Px, q, coef, l, u, key, guess, dtau)
        x, status = self._solve_cvxpy(dtau, coef, l, u)
        return x, status, 0

    def _setup_osqp(self, slot, Px, q, A0, Ax, l, u):
        P = self._P.copy()
        P.data = Px
        A = A0.copy()
        A.data = Ax
        s = osqp.OSQP()
        s.setup(P, q, A, l, u, **self.osqp_settings)
        self._solvers[slot] = s

    def _solve_osqp(self, Px, q, coef, l, u, key, guess, dtau):
        # the first solve (no acceleration rows, all their bounds infinite) runs in a workspace
        # of its own on the T and interval rows only: a third of the rows, about 3 times faster
        # per ADMM iteration; its solution and duals warm-start the full workspace's next solve
        first = guess is not None
        n1 = self.n + 1
        if first:
            A0, perm, m, slot = self._A_speed, self._A_speed_perm, self._acc0, (key, "speed")
        else:
            A0, perm, m, slot = self._A, self._A_perm, self.m, key
        Ax = self._A_values(coef, dtau, perm)
        l, u = l[:m], u[:m]
        s = self._solvers.get(slot)
        if s is None:
            self._setup_osqp(slot, Px, q, A0, Ax, l, u)
        else:
            s.update(Px=Px, Ax=Ax, q=q, l=l, u=u)
        s = self._solvers[slot]
        if self.time_limit_s > 0.0 or slot in self._limited:
            s.update_settings(time_limit=self.time_limit_s)
            (self._limited.add if self.time_limit_s > 0.0 else self._limited.discard)(slot)
        if first:
            s.warm_start(x=guess)
        elif key in self._pending:
            x0, y0 = self._pending.pop(key)
            s.warm_start(x=x0, y=np.concatenate([y0, np.zeros(self.m - len(y0))]))
        res = s.solve(raise_error=False)
        status = str(res.info.status)
        iters = int(res.info.iter)
        # at the iteration cap the last iterate is kept if it passes the violation check below:
        # what is used of it is checked again (speed clip, true acceleration, verify_plan)
        if (status not in ("solved", "solved inaccurate", "maximum iterations reached") or res.x is None
                or not np.all(np.isfinite(res.x))):
            return None, status, iters
        A = self._A_eval["speed" if first else "full"]
        A.data = Ax
        Ax_full = A @ res.x
        # accepted violation: arrival times (s) to 1 ms, 2 % of the arrival margin and within the
        # few ms by which the executed warp differs anyway; the other rows (slowness, m/s^2) 2e-4
        v = np.maximum(l - Ax_full, Ax_full - u)
        viol_T, viol = float(np.max(v[:n1])), float(np.max(v[n1:]))
        if viol_T > self.viol_tol_T_s or viol > self.viol_tol:
            return None, f"{status} with constraint violation {max(viol_T, viol):.2g}", iters
        if first:
            self._pending[key] = (res.x.copy(), res.y.copy())
        return res.x, status, iters

    def _solve_cvxpy(self, dtau, coef, l, u):
        import cvxpy as cp

        n, n1 = self.n, self.n + 1
        if self._cvx is None:
            T = cp.Variable(n1, name="T")
            p = {name: cp.Parameter(size, name=name) for name, size in
                 (("T_lo", n1), ("T_hi", n1), ("d_lo", n), ("d_hi", n), ("a_lo", 4 * n),
                  ("a_hi", 4 * n), ("c0", 4 * n), ("c1", 4 * n), ("c2", 4 * n), ("c3", 4 * n))}
            for name in ("k0", "k1", "k2", "k3", "k4"):
                p[name] = cp.Parameter(nonneg=True, name=name)
            d = cp.diff(T)
            # rows per (wheel, end, interval j) on T_j-1 .. T_j+2 (T padded at both ends;
            # the padding has zero coefficients)
            Tp = cp.hstack([T[:1], T, T[-1:]])
            acc = sum(cp.multiply(p[f"c{k}"], cp.hstack([Tp[k:k + n]] * 4)) for k in range(4))
            cons = [T >= p["T_lo"], T <= p["T_hi"], p["k4"] * d >= p["d_lo"], p["k4"] * d <= p["d_hi"],
                    acc >= p["a_lo"], acc <= p["a_hi"]]
            # dtau sum (w - 1)^2 + lambda1/dtau^3 |D2 T|^2 + lambda2/dtau^5 |D3 T|^2, w = dT/dtau
            obj = (cp.sum_squares(p["k0"] * d - p["k1"]) + cp.sum_squares(p["k2"] * cp.diff(T, 2))
                   + cp.sum_squares(p["k3"] * cp.diff(T, 3)))
            prob = cp.Problem(cp.Minimize(obj), cons)
            assert prob.is_dpp()
            self._cvx = (prob, T, p)
        prob, T, p = self._cvx
        big = 1e6
        l = np.maximum(l, -big)
        u = np.minimum(u, big)
        p["T_lo"].value, p["T_hi"].value = l[:n1], u[:n1]
        p["d_lo"].value, p["d_hi"].value = l[n1:n1 + n], u[n1:n1 + n]
        p["a_lo"].value, p["a_hi"].value = l[n1 + n:], u[n1 + n:]
        slots = np.zeros((4, 4 * n))
        slots[self._ent_slot, self._ent_row] = coef
        for k in range(4):
            p[f"c{k}"].value = slots[k]
        p["k0"].value = 1.0 / math.sqrt(dtau)
        p["k1"].value = math.sqrt(dtau)
        p["k2"].value = math.sqrt(self.lambda1 / dtau**3)
        p["k3"].value = math.sqrt(self.lambda2 / dtau**5)
        p["k4"].value = 1.0 / dtau
        try:
            prob.solve(solver="OSQP", warm_start=True, eps_abs=1e-6, eps_rel=1e-6, max_iter=20000, polishing=True)
        except Exception as exc:  # cvxpy.SolverError
            return None, f"cvxpy error: {exc}"
        if prob.status not in ("optimal", "optimal_inaccurate") or T.value is None:
            return None, str(prob.status)
        return np.asarray(T.value, dtype=float), str(prob.status)


# ----------------------------------------------------------------------------- warp


def warp_trajectory(plan: Trajectory, tau: np.ndarray, T: np.ndarray, w: np.ndarray, t_start: float,
                    kind: str = "rescale") -> Trajectory:
    """The plan re-timed by the warp (nodes ``tau`` reached at ``T`` with slowness ``w``,
    linear in ``tau`` between nodes; ``w = 1`` after the last node)."""
    h = plan.h
    dtau = float(tau[1] - tau[0])
    T_n, tau_n = float(T[-1]), float(tau[-1])
    if plan.t_end <= tau_n + 1e-12:  # the window reaches the goal
        t_end_new = _t_of_tau(plan.t_end, tau, T, w)
        t_last = t_end_new
    else:
        t_end_new = T_n + (plan.t_end - tau_n)
        t_last = T_n + (plan.t_last - tau_n)
    m = int(math.ceil((t_last - t_start) / h - 1e-9)) + 1
    t = t_start + h * np.arange(max(m, 2))
    i = np.clip(np.searchsorted(T, t, side="right") - 1, 0, len(w) - 2)
    dt = t - T[i]
    a = (w[i + 1] - w[i]) / (2.0 * dtau)
    b = w[i]
    disc = np.maximum(b * b + 4.0 * a * dt, 0.0)
    sigma = 2.0 * dt / (b + np.sqrt(disc))
    tau_t = tau[i] + sigma
    w_t = w[i] + (w[i + 1] - w[i]) * sigma / dtau
    beyond = t > T_n
    tau_t = np.where(beyond, tau_n + (t - T_n) / w[-1], tau_t)
    w_t = np.where(beyond, w[-1], w_t)
    S = plan.sample(tau_t)
    v = S[:, 3] / w_t
    om = S[:, 4] / w_t
    return Trajectory(t_start, h, S[:, 0], S[:, 1], S[:, 2], v, om, t_end_new, plan.wheel_base_m, kind)


def _t_of_tau(tq, tau, T, w):
    dtau = tau[1] - tau[0]
    i = int(np.clip(np.searchsorted(tau, tq, side="right") - 1, 0, len(w) - 2))
    s = tq - tau[i]
    return float(T[i] + w[i] * s + (w[i + 1] - w[i]) * s * s / (2 * dtau))


def _plan_wheels(plan: Trajectory, tau: np.ndarray):
    """Planned wheel speeds and accelerations (2, n) at ``tau`` (accelerations by central
    differences over half a fine step)."""
    D = plan.wheel_base_m
    d = 0.5 * plan.h
    m = len(tau)
    t_m = np.maximum(tau - d, plan.t0)
    S3 = plan.sample(np.concatenate([tau, tau + d, t_m]))  # one call (its overhead dominates)
    S, Sp, Sm = S3[:m], S3[m:2 * m], S3[2 * m:]
    vr, vl = body_to_wheel_speeds(S[:, 3], S[:, 4], D)
    span = (tau + d) - t_m
    vrp, vlp = body_to_wheel_speeds(Sp[:, 3], Sp[:, 4], D)
    vrm, vlm = body_to_wheel_speeds(Sm[:, 3], Sm[:, 4], D)
    alpha = np.stack([(vrp - vrm) / span, (vlp - vlm) / span])
    return S, np.stack([vr, vl]), alpha


# ----------------------------------------------------------------------------- options


def rescale_options(plan: Trajectory, obs: Observation, t_start: float, ctx: DecisionContext) -> list[Option]:
    """The rescaling options at a trigger: one per admissible before/after choice of the
    conflict zones (``speed_up`` = pass every zone before the obstacle, ``slow_down`` =
    after it; mixed choices with several zones are labelled by the first zone), solved
    with ``ctx.qp``; each verified against the prediction (``>= N + margin/2``)."""
    t_wall = time.perf_counter()
    qp: RescaleQP = ctx.qp
    robot = ctx.robot
    N = ctx.safety_m
    need = N + ctx.margin_m
    Tq = min(plan.t_end - t_start, ctx.window_s)
    if Tq < 4 * plan.h:
        return [Option("speed_up", False, reason="too close to the goal to re-time", solve_time_s=0.0)]
    tau = t_start + np.linspace(0.0, Tq, qp.n + 1)
    end_free = bool(tau[-1] >= plan.t_end - 1e-9)
    S, V, alpha = _plan_wheels(plan, tau)
    t_cap = t_start + 2.0 * ctx.window_s + 10.0
    t_in, t_out = conflict_intervals(S[:, :2], obs, need, t_start, t_cap)
    zones = conflict_zones(t_in)
    if not zones:
        return [Option("speed_up", False, reason="no conflict zone in the rescaling window",
                       solve_time_s=time.perf_counter() - t_wall)]
    eps = 0.05  # s: arrival margin
    vlim = robot.max_wheel_speed_mps * 0.97
    alim = robot.max_wheel_accel_mps2 * 0.95
    # fastest arrival with the speed bound alone (prunes impossible "before" choices)
    w_fast = np.maximum(np.max(np.abs(V), axis=0) / vlim, 1.0 / 3.0)
    w_fast[0] = 1.0
    T_fast = t_start + np.concatenate([[0.0], np.cumsum(0.5 * (w_fast[1:] + w_fast[:-1]) * (tau[1] - tau[0]))])
    zones = zones[:6]
    # all before, all after, and (with two or three zones) each zone's choice flipped: at most
    # 5 QPs per trigger (real-time budget)
    z = len(zones)
    combos = [tuple([0] * z), tuple([1] * z)]
    if 2 <= z <= 3:
        for i in range(z):
            combos.append(tuple(1 if j == i else 0 for j in range(z)))
    if ctx.rescale_direction == "speed_up":
        combos = [c for c in combos if all(x == 0 for x in c)]
    elif ctx.rescale_direction == "slow_down":
        combos = [c for c in combos if all(x == 1 for x in c)]
    out: list[Option] = []
    tried = 0
    for combo in combos:
        t0c = time.perf_counter()
        action = "speed_up" if combo[0] == 0 else "slow_down"
        label = ", ".join(f"obstacle {z[0]} {'before' if c == 0 else 'after'}" for z, c in zip(zones, combo))
        if ctx.clock() >= ctx.deadline_s:
            out.append(Option(action, False, reason="decision budget spent", detail={"zones": label, "cut": True}))
            continue
        T_lo = np.full(qp.n + 1, -np.inf)
        T_hi = np.full(qp.n + 1, np.inf)
        bad = ""
        for (k, i0, i1), c in zip(zones, combo):
            sl = slice(i0, i1 + 1)
            if c == 0:
                lim = t_in[k, sl] - eps
                if np.any(T_fast[sl] > lim) or t_in[k, i0] <= t_start + 1e-9:
                    bad = f"cannot reach the zone of obstacle {k} before it, even at full wheel speed"
                    break
                T_hi[sl] = np.minimum(T_hi[sl], lim)
            else:
                if t_out[k, i1] >= t_cap - 1e-9:
                    bad = f"obstacle {k} stays in the zone beyond the prediction span"
                    break
                T_lo[sl] = np.maximum(T_lo[sl], t_out[k, sl] + eps)
        if bad:
            out.append(Option(action, False, reason=bad, solve_time_s=time.perf_counter() - t0c,
                              detail={"zones": label}))
            continue
        if np.any(T_lo > T_hi):
            out.append(Option(action, False, reason="contradictory zone choices", detail={"zones": label},
                              solve_time_s=time.perf_counter() - t0c))
            continue
        tried += 1
        key = "before" if all(c == 0 for c in combo) else "after" if all(c == 1 for c in combo) else "mixed"
        sol = qp.solve(tau, V, alpha, t_start, T_lo, T_hi, vlim, alim, end_free=end_free, key=key,
                       deadline_s=ctx.deadline_s, clock=ctx.clock)
        if not sol.ok:
            cut = sol.status == "budget" or "time limit" in sol.status
            out.append(Option(action, False, reason=sol.reason or sol.status, detail={"zones": label, "cut": cut},
                              solve_time_s=time.perf_counter() - t0c))
            continue
        new = warp_trajectory(plan, tau, sol.T, sol.w, t_start)
        ok, dmin = verify_plan(new, obs, t_start, ctx.verify_s, N + 0.5 * ctx.margin_m)
        loss = new.t_end - plan.t_end
        out.append(Option(action, ok, plan=new, usable=True, time_loss_s=loss, predicted_min_distance_m=dmin,
                          solve_time_s=time.perf_counter() - t0c,
                          reason="" if ok else f"re-timed plan predicted at {dmin:.3f} m < N + margin/2",
                          detail={"zones": label, "qp_iterations": sol.iterations, "qp_status": sol.status,
                                  "admm_iterations": sol.admm_iterations, "qp_time_s": sol.solve_time_s,
                                  "max_wheel_speed_mps": sol.max_wheel_speed_mps,
                                  "max_wheel_accel_mps2": sol.max_wheel_accel_mps2}))
    return out
