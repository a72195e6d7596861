"""The velocity-rescaling QP: bounds, the cvxpy reference, conflict intervals, the time warp."""
import math

import numpy as np
import pytest

from toolkit.avoid.monitor import verify_plan
from toolkit.avoid.nominal import nominal_trajectory
from toolkit.avoid.types import Observation
from toolkit.avoid.rescale import (
    RescaleQP,
    _accel_true,
    _plan_wheels,
    _speed_feasible,
    conflict_intervals,
    conflict_zones,
    warp_trajectory,
)
from toolkit.scenario import scenario_from_dict

PATH = np.column_stack([np.linspace(0.5, 7.5, 200), np.full(200, 2.0)])


@pytest.fixture(scope="module")
def setup():
    sc = scenario_from_dict({"name": "lane", "bounds": {"x": [0, 8], "y": [0, 4]}, "start": [0.5, 2.0],
                             "goal": [7.5, 2.0], "obstacles": []})
    traj = nominal_trajectory(PATH, sc, 0.7)[0]
    t0 = 4.0
    tau = t0 + np.linspace(0.0, 8.0, 101)
    S, V, alpha = _plan_wheels(traj, tau)
    # an obstacle crossing the lane at x = 4 m at t = 11 s (the robot passes there at ~10.3 s)
    v = np.array([0.0, 0.5])
    obs = Observation(t0, np.array([[4.0, 2.0 - 0.5 * 7.0]]), v[None], np.array([0.2]))
    return sc, traj, t0, tau, S, V, alpha, obs


def bounds_for(t_in, t_out, zones, choice, n1):
    T_lo = np.full(n1, -np.inf)
    T_hi = np.full(n1, np.inf)
    for (k, a, b), c in zip(zones, choice):
        if c == "before":
            T_hi[a:b + 1] = t_in[k, a:b + 1] - 0.05
        else:
            T_lo[a:b + 1] = t_out[k, a:b + 1] + 0.05
    return T_lo, T_hi


def test_conflict_intervals_match_brute_force():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 4, (40, 2))
    obs = Observation(1.0, rng.uniform(0, 4, (2, 2)), rng.uniform(-0.6, 0.6, (2, 2)), np.array([0.2, 0.3]))
    t_in, t_out = conflict_intervals(pts, obs, 0.8, 1.0, 9.0)
    tt = np.linspace(1.0, 9.0, 40001)
    pred = obs.predict(tt)
    for k in range(2):
        d = np.hypot(*(pts[:, None, :] - pred[k][None]).transpose(2, 0, 1))
        inside = d < 0.8
        for i in range(len(pts)):
            if inside[i].any():
                assert t_in[k, i] == pytest.approx(tt[inside[i]].min(), abs=2e-3)
                assert t_out[k, i] == pytest.approx(tt[inside[i]].max(), abs=2e-3)
            else:
                assert math.isnan(t_in[k, i])


def test_static_obstacle_conflict_is_forever():
    obs = Observation(0.0, np.array([[1.0, 0.0]]), np.zeros((1, 2)), np.array([0.2]))
    t_in, t_out = conflict_intervals(np.array([[1.2, 0.0], [3.0, 0.0]]), obs, 0.8, 0.0, 50.0)
    assert t_in[0, 0] == 0.0 and t_out[0, 0] == 50.0 and math.isnan(t_in[0, 1])


@pytest.mark.parametrize("choice", ["before", "after"])
def test_qp_solution_respects_its_bounds(setup, choice):
    sc, traj, t0, tau, S, V, alpha, obs = setup
    r = sc.robot
    t_in, t_out = conflict_intervals(S[:, :2], obs, 0.8, t0, t0 + 30)
    zones = conflict_zones(t_in)
    assert len(zones) == 1
    T_lo, T_hi = bounds_for(t_in, t_out, zones, [choice], len(tau))
    vlim, alim = 0.97 * r.max_wheel_speed_mps, 0.95 * r.max_wheel_accel_mps2
    qp = RescaleQP()
    sol = qp.solve(tau, V, alpha, t0, T_lo, T_hi, vlim, alim, key=choice)
    assert sol.ok, sol.reason
    tol = 1e-4
    # the QP's own arrival times and the executed warp's both meet the conflict bounds
    for T in (sol.T_qp, sol.T):
        assert np.all(T >= T_lo - 0.01) and np.all(T <= T_hi + 0.01)
    assert np.all(sol.T_qp >= T_lo - tol) and np.all(sol.T_qp <= T_hi + tol)
    assert sol.T[0] == pytest.approx(t0)
    # the warp: speed bound exactly, acceleration within the checked tolerance, continuity
    assert np.max(np.max(np.abs(V), axis=0) / sol.w) <= vlim * (1 + 1e-6)
    assert np.max(np.abs(_accel_true(sol.w, V, alpha, tau[1] - tau[0]))) <= alim * 1.02
    assert sol.w[0] == pytest.approx(1.0) and sol.w[-1] == pytest.approx(1.0, abs=1e-6)
    assert np.all(sol.w >= 1.0 / 3.0 - 1e-9) and np.all(sol.w <= qp.w_max + 1e-9)
    if choice == "before":
        assert sol.w.min() < 0.95 and sol.T[-1] < tau[-1]  # faster, earlier
    else:
        assert sol.w.max() > 1.05 and sol.T[-1] > tau[-1]  # slower, later
    # the re-timed plan keeps its path and clears the obstacle
    new = warp_trajectory(traj, tau, sol.T, sol.w, t0)
    ok, dmin = verify_plan(new, obs, t0, 12.0, 0.775)
    assert ok, dmin
    assert np.max(np.abs(new.y - 2.0)) < 1e-9
    assert new.t_end - traj.t_end == pytest.approx(sol.T[-1] - tau[-1], abs=1e-6)


def test_warm_resolve_is_fast_and_identical(setup):
    sc, traj, t0, tau, S, V, alpha, obs = setup
    t_in, t_out = conflict_intervals(S[:, :2], obs, 0.8, t0, t0 + 30)
    T_lo, T_hi = bounds_for(t_in, t_out, conflict_zones(t_in), ["after"], len(tau))
    qp = RescaleQP()
    a = qp.solve(tau, V, alpha, t0, T_lo, T_hi, 0.485, 0.95, key="after")
    b = qp.solve(tau, V, alpha, t0, T_lo, T_hi, 0.485, 0.95, key="after")
    np.testing.assert_allclose(a.T, b.T, atol=1e-3)
    assert b.admm_iterations <= a.admm_iterations


def test_cvxpy_backend_matches_osqp(setup):
    pytest.importorskip("cvxpy")
    sc, traj, t0, tau, S, V, alpha, obs = setup
    t_in, t_out = conflict_intervals(S[:, :2], obs, 0.8, t0, t0 + 30)
    T_lo, T_hi = bounds_for(t_in, t_out, conflict_zones(t_in), ["after"], len(tau))
    a = RescaleQP(backend="osqp").solve(tau, V, alpha, t0, T_lo, T_hi, 0.485, 0.95)
    b = RescaleQP(backend="cvxpy").solve(tau, V, alpha, t0, T_lo, T_hi, 0.485, 0.95)
    assert a.ok and b.ok
    np.testing.assert_allclose(a.T_qp, b.T_qp, atol=5e-3)
    np.testing.assert_allclose(a.w, b.w, atol=2e-2)


def test_infeasible_choice_is_reported(setup):
    sc, traj, t0, tau, S, V, alpha, obs = setup
    T_lo = np.full(len(tau), -np.inf)
    T_hi = np.full(len(tau), np.inf)
    T_hi[50] = t0 + 0.5  # reach 4 s of plan time in 0.5 s: impossible within the wheel limits
    sol = RescaleQP().solve(tau, V, alpha, t0, T_lo, T_hi, 0.485, 0.95)
    assert not sol.ok and sol.reason
    assert sol.status == "infeasible_speed" and sol.admm_iterations == 0  # decided before OSQP


def test_speed_feasibility_is_exact():
    # the interval propagation against an LP feasibility check, on random bounds near the edge
    from scipy.optimize import linprog

    rng = np.random.default_rng(11)
    n = 12
    D = np.diff(np.eye(n + 1), axis=0)  # (n, n + 1): T_j+1 - T_j
    seen = set()
    for _ in range(300):
        d_lo = rng.uniform(0.02, 0.1, n)
        d_hi = d_lo + rng.uniform(0.0, 0.4, n)
        T_lo = np.full(n + 1, -np.inf)
        T_hi = np.full(n + 1, np.inf)
        T_lo[0] = T_hi[0] = 0.0
        for i in rng.choice(np.arange(1, n + 1), 3, replace=False):
            if rng.random() < 0.5:
                T_lo[i] = rng.uniform(0.0, 0.25 * i)
            else:
                T_hi[i] = rng.uniform(0.0, 0.1 * i)
        bounds = [(None if np.isinf(a) else a, None if np.isinf(b) else b) for a, b in zip(T_lo, T_hi)]
        lp = linprog(np.zeros(n + 1), A_ub=np.vstack([D, -D]), b_ub=np.concatenate([d_hi, -d_lo]), bounds=bounds)
        ok = _speed_feasible(T_lo, T_hi, d_lo, d_hi, tol_s=0.0)
        assert ok == (lp.status == 0)
        seen.add(ok)
    assert seen == {True, False}


@pytest.mark.parametrize("choice", ["before", "after"])
def test_fast_path_gives_the_reference_solution(setup, choice):
    # the speed-only first solve in a workspace of its own, the workspaces set up in the
    # constructor: the same solution as a workspace set up at the solve, as the cvxpy
    # reference and as the code before these changes (its end times on this case)
    sc, traj, t0, tau, S, V, alpha, obs = setup
    r = sc.robot
    t_in, t_out = conflict_intervals(S[:, :2], obs, 0.8, t0, t0 + 30)
    T_lo, T_hi = bounds_for(t_in, t_out, conflict_zones(t_in), [choice], len(tau))
    args = (tau, V, alpha, t0, T_lo, T_hi, 0.97 * r.max_wheel_speed_mps, 0.95 * r.max_wheel_accel_mps2)
    a = RescaleQP().solve(*args, key=choice)
    b = RescaleQP().solve(*args, key="set up at the solve")
    assert a.ok and b.ok and a.iterations == 2  # speed-only, then one acceleration round
    np.testing.assert_allclose(a.T, b.T, atol=1e-9)
    c = RescaleQP(backend="cvxpy").solve(*args)
    np.testing.assert_allclose(a.T_qp, c.T_qp, atol=5e-3)
    np.testing.assert_allclose(a.w, c.w, atol=2e-2)
    assert a.T[-1] == pytest.approx({"before": 9.910946, "after": 15.665817}[choice], abs=1e-4)


def test_capped_iterate_is_checked(setup):
    # at OSQP's iteration cap the last iterate is used only if it passes the violation check,
    # and what comes out still meets every limit
    sc, traj, t0, tau, S, V, alpha, obs = setup
    r = sc.robot
    vlim, alim = 0.97 * r.max_wheel_speed_mps, 0.95 * r.max_wheel_accel_mps2
    t_in, t_out = conflict_intervals(S[:, :2], obs, 0.8, t0, t0 + 30)
    T_lo, T_hi = bounds_for(t_in, t_out, conflict_zones(t_in), ["after"], len(tau))
    statuses = set()
    for max_iter in (25, 50, 100, 200):
        qp = RescaleQP()
        qp.osqp_settings["max_iter"] = max_iter  # used by workspaces set up from now on
        sol = qp.solve(tau, V, alpha, t0, T_lo, T_hi, vlim, alim, key="capped")
        statuses.add(sol.status if sol.ok else "failed")
        if not sol.ok:
            assert "violation" in sol.reason
            continue
        assert np.all(sol.T_qp >= T_lo - 1e-3)
        assert np.max(np.max(np.abs(V), axis=0) / sol.w) <= vlim * (1 + 1e-6)
        assert np.max(np.abs(_accel_true(sol.w, V, alpha, tau[1] - tau[0]))) <= alim * 1.02
        assert sol.T[-1] == pytest.approx(15.665817, abs=0.02)  # near the converged answer
    assert "maximum iterations reached" in statuses and "failed" in statuses
