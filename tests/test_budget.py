"""The decision budget (anytime decisions): a step whose budget is spent keeps the plan in force
and the window NLP continues from its own iterate at the next sample. No wall-time asserts:
budgets here are either already spent (a deadline in the past) or absent, or the iteration cap
stands in for the clock."""
import math
import time
from pathlib import Path

import numpy as np
import pytest

from toolkit import AvoidanceController
from toolkit.avoid.decision import decide
from toolkit.avoid.replan import BUDGET_SPENT, BUDGET_STOP, ReplanNLP, deadline_callback, replan_option
from toolkit.avoid.rescale import RescaleQP
from toolkit.avoid.types import AvoidanceSettings, DecisionContext, Observation, RobotState
from toolkit.errors import InputError
from toolkit.exact import exact_shortest_path
from toolkit.scenario import load_scenario

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def lane(lane_scene):
    sc, traj = lane_scene
    # a slow obstacle coming head-on along the lane (re-timing cannot pass it; the NLP swerves)
    obs = Observation(5.8, np.array([[5.6, 2.05]]), np.array([[-0.2, 0.0]]), np.array([0.2]))
    return sc, traj, obs


def lane_ctx(sc, nlp):
    ctx = DecisionContext(scenario=sc, robot=sc.robot, safety_m=0.75, margin_m=0.05, horizon_s=6.0, window_s=8.0,
                          rescale_direction="any")
    ctx.verify_s = 10.0
    ctx.qp = RescaleQP()
    ctx.nlp = nlp
    return ctx


def lane_state(traj, t0):
    s = traj.sample(t0)[0]
    return RobotState(pose=s[:3], wheels=(s[3], s[3]))


def test_deadline_callback_stops_ipopt():
    import casadi as ca

    opti = ca.Opti()
    x = opti.variable(20)
    opti.minimize(ca.sumsqr(x[1:] - x[:-1] ** 2) + ca.sumsqr(1 - x))
    stop = deadline_callback(opti.nx, opti.ng, opti.np)
    opti.solver("ipopt", {"print_time": False, "iteration_callback": stop}, {"print_level": 0, "sb": "yes"})
    opti.set_initial(x, 3.0)
    opti.solve_limited()
    assert opti.stats()["return_status"] == "Solve_Succeeded"
    stop.deadline_s = 0.0  # long past: IPOPT stops after its first iteration report
    opti.set_initial(x, 3.0)
    with pytest.raises(RuntimeError):
        opti.solve()
    assert opti.stats()["return_status"] == BUDGET_STOP
    assert opti.stats()["iter_count"] == 0


def test_spent_budget_starts_no_solve_and_is_continued(lane):
    sc, traj, obs = lane
    ctx = lane_ctx(sc, ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0).prepare())
    t0 = 6.0
    ctx.deadline_s = time.perf_counter() - 1.0  # spent before the decision
    chosen, options = decide("auto", traj, obs, t0, lane_state(traj, t0), ctx)
    assert chosen is None and not any(o.feasible for o in options)
    assert all("decision budget spent" in o.reason for o in options)
    nlp_opt = next(o for o in options if o.action == "replan")
    assert [s["iterations"] for s in nlp_opt.detail["starts"]] == [0]
    assert nlp_opt.detail["starts"][0]["status"] == BUDGET_SPENT
    assert ctx.continue_next and not ctx.pending_evade  # decide again at the next sample
    assert ctx.nlp.cont is not None and ctx.nlp.cont["plan"] is traj
    # the next sample, with time: the NLP continues from the stored iterate and keeps N
    ctx.deadline_s = math.inf
    t1 = t0 + sc.robot.sample_time_s
    chosen, options = decide("auto", traj, obs, t1, lane_state(traj, t1), ctx)
    nlp_opt = next(o for o in options if o.action == "replan")
    assert nlp_opt.detail["starts"][0]["start"] == "continued"
    assert chosen is not None and chosen.feasible and not ctx.continue_next
    # the test's own check of the adopted plan: it keeps N + margin/2 from the predicted obstacle
    p = chosen.plan
    t = p.t
    keep = (t >= t1) & (t <= t1 + 10.0)
    d = np.hypot(p.x[keep] - obs.predict(t[keep])[0, :, 0], p.y[keep] - obs.predict(t[keep])[0, :, 1])
    assert d.min() >= 0.75 + 0.025 - 1e-6


def test_capped_solve_continues_from_its_iterate_primal_and_dual(lane):
    """The iteration cap stands in for the clock: a solve stopped before convergence is
    resumed at the next sample from its own iterate and converges there."""
    sc, traj, obs = lane
    nlp = ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0, max_iter=12, budget_iterations=12).prepare()
    ctx = lane_ctx(sc, nlp)
    ctx.deadline_s = time.perf_counter() + 1e6  # a budget that never runs out: anytime mode
    Ts = sc.robot.sample_time_s
    t0 = 6.0
    first = replan_option(traj, obs, t0, lane_state(traj, t0), ctx)
    assert not first.feasible and first.detail["status"] == "Maximum_Iterations_Exceeded"
    assert nlp.cont is not None and nlp.cont["lam_g"] is not None
    starts = []
    for k in range(1, 4):
        t = t0 + k * Ts
        opt = replan_option(traj, obs, t, lane_state(traj, t), ctx)
        starts.append(opt.detail["starts"][0]["start"])
        if opt.feasible:
            break
    assert opt.feasible, opt.reason
    assert set(starts) == {"continued"}  # every later solve resumed the capped one (17 iterations from scratch)
    # a solve of another plan does not continue it
    other = traj.__class__(traj.t0, traj.h, traj.x, traj.y, traj.theta, traj.v, traj.omega, traj.t_end,
                           traj.wheel_base_m)
    first = replan_option(traj, obs, t0, lane_state(traj, t0), ctx)
    assert nlp.cont is not None
    opt = replan_option(other, obs, t0 + Ts, lane_state(other, t0 + Ts), ctx)
    assert opt.detail["starts"][0]["start"] != "continued"


def test_rescale_qp_stops_at_the_deadline(lane):
    sc, traj, obs = lane
    qp = RescaleQP()
    n1 = qp.n + 1
    tau = 6.0 + np.linspace(0.0, 8.0, n1)
    V = np.full((2, n1), 0.3)
    alpha = np.zeros((2, n1))
    T_lo = np.full(n1, -np.inf)
    T_hi = np.full(n1, np.inf)
    T_lo[60:] = tau[60:] + 1.0  # arrive a second later from node 60 on
    ok = qp.solve(tau, V, alpha, 6.0, T_lo, T_hi, 0.48, 0.47)
    assert ok.ok
    late = qp.solve(tau, V, alpha, 6.0, T_lo, T_hi, 0.48, 0.47, deadline_s=time.perf_counter() - 1.0)
    assert not late.ok and late.status == "budget" and late.iterations == 0


def test_controller_with_a_spent_budget_keeps_the_plan_and_decides_next_sample():
    """Experiment 2 driven from outside: the first trigger's budget is spent (plan kept,
    decided again at the next sample, the NLP continued), then the run goes on without a
    budget and keeps N (the test's own distance check on the executed arcs)."""
    sc = load_scenario(DATA / "paper_experiment2.json")
    path = exact_shortest_path(sc).path_m
    ctrl = AvoidanceController(sc, path, strategy="auto", max_obstacles=1, decision_budget_s=1e-9)
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    m = sc.moving_obstacles[0]
    direction = np.array([math.cos(m.heading_rad), math.sin(m.heading_rad)])
    pose = ctrl.start_pose
    cut_at = None
    continued = None
    dmin = math.inf
    for k in range(2000):
        t = k * Ts
        c = np.asarray(m.center_m) + t * m.speed_mps * direction
        plan_before = ctrl.plan
        cmd = ctrl.step(t, pose, [{"id": 0, "t_s": t, "x_m": c[0], "y_m": c[1], "radius_m": m.radius_m}])
        if cmd.done:
            break
        if cmd.event is not None and cut_at is None:
            cut_at = k
            assert cmd.event["action"] == "none" and "decision budget spent" in cmd.event["reason"]
            assert ctrl.plan is plan_before and ctrl.ctx.continue_next
            ctrl.settings = AvoidanceSettings.from_keywords(ctrl.settings, decision_budget_s=None)
        elif cut_at is not None and continued is None and cmd.event is not None:
            continued = k
            starts = [s["start"] for o in cmd.event["options"] for s in o.get("nlp_starts", [])]
            assert starts[0] == "continued"
        # the executed arc, sampled here, against the obstacle's true motion
        for s in np.linspace(0.0, Ts, 11)[1:]:
            v, w = 0.5 * (cmd.v_right_mps + cmd.v_left_mps), (cmd.v_right_mps - cmd.v_left_mps) / D
            th = pose[2] + w * s
            xy = (pose[:2] + v * s * np.array([math.cos(pose[2]), math.sin(pose[2])]) if abs(w) < 1e-12 else
                  pose[:2] + v / w * np.array([math.sin(th) - math.sin(pose[2]), math.cos(pose[2]) - math.cos(th)]))
            dmin = min(dmin, float(np.hypot(*(xy - (np.asarray(m.center_m) + (t + s) * m.speed_mps * direction)))))
        th = pose[2] + (cmd.v_right_mps - cmd.v_left_mps) / D * Ts
        pose = np.array([*xy, th])
    else:
        pytest.fail("the controller never reached the goal")
    assert cut_at is not None and continued == cut_at + 1
    assert dmin >= sc.safety_distance_m
    assert len(ctrl.step_times_s) == len(ctrl.step_cpu_s) == k + 1


def test_budget_settings_are_validated():
    assert AvoidanceSettings().decision_budget_s is None  # deterministic by default
    for bad in (0.0, -0.1, math.inf):
        with pytest.raises(InputError, match="decision_budget_s"):
            AvoidanceSettings(decision_budget_s=bad)
    with pytest.raises(InputError, match="decision_clock"):
        AvoidanceSettings(decision_clock="gpu")


def test_retime_first_adopts_a_feasible_retiming_without_the_nlp(lane):
    sc, traj, _ = lane
    t0 = 6.0
    # an obstacle crossing the lane ahead of the robot, which re-timing can let pass
    p = traj.sample(t0 + 4.0)[0, :2]
    obs = Observation(t0 - 0.2, np.array([[p[0], p[1] - 1.5]]), np.array([[0.0, 0.35]]), np.array([0.15]))
    ctx = lane_ctx(sc, ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0).prepare())
    chosen, options = decide("auto", traj, obs, t0, lane_state(traj, t0), ctx)
    assert any(o.action == "replan" for o in options) and not ctx.improve_next
    assert any(o.feasible and o.action in ("speed_up", "slow_down") for o in options)
    ctx.retime_first = True
    chosen, options = decide("auto", traj, obs, t0, lane_state(traj, t0), ctx)
    assert chosen.feasible and chosen.action in ("speed_up", "slow_down")
    assert not any(o.action == "replan" for o in options) and ctx.improve_next
    # the test's own check: the re-timed plan keeps N + margin/2 from the predicted obstacle
    plan = chosen.plan
    t = plan.t[(plan.t >= t0) & (plan.t <= t0 + 10.0)]
    xy = plan.sample(t)[:, :2]
    assert np.min(np.hypot(*(xy - obs.predict(t)[0]).T)) >= 0.75 + 0.025 - 1e-6


@pytest.mark.parametrize("budget_s", [None, 10.0])
def test_improvements_get_a_slice_of_the_step(monkeypatch, budget_s):
    """With a decision budget an improvement (the plan in force keeps N) is solved within
    ``improve_slice_s`` of the step, the rest of the budget left to the step; without a
    budget nothing is cut (deterministic runs)."""
    import toolkit.avoid.controller as controller_mod

    sc = load_scenario(DATA / "paper_experiment2.json")
    path = exact_shortest_path(sc).path_m
    seen = []
    real_option, real_improve = controller_mod.replan_option, AvoidanceController._improve
    inside = []

    def improve(self, *args):
        inside.append(True)
        try:
            return real_improve(self, *args)
        finally:
            inside.pop()
            seen[-1] += (self.ctx.deadline_s,)  # restored after the improvement

    def option(plan, obs, t1, state, ctx, *args, **kwargs):
        if inside:
            seen.append((ctx.deadline_s - ctx.clock(),))
        return real_option(plan, obs, t1, state, ctx, *args, **kwargs)

    monkeypatch.setattr(controller_mod, "replan_option", option)
    monkeypatch.setattr(AvoidanceController, "_improve", improve)
    run_kwargs = {"decision_budget_s": budget_s, "improve_slice_s": 0.02, "decision_clock": "cpu"}
    from toolkit.avoid.simulator import run_avoidance
    run_avoidance(sc, path, strategy="auto", **run_kwargs)
    assert seen, "Experiment 2 should try an improvement"
    for left_s, after_s in seen:
        if budget_s is None:
            assert math.isinf(left_s) and math.isinf(after_s)
        else:
            assert 0.0 < left_s <= 0.02 and after_s > time.process_time() + 1.0
