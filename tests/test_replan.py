"""The re-optimisation NLP: its answer re-integrates, keeps the limits, certifies and rejoins."""

import numpy as np
import pytest

from toolkit.avoid.types import DecisionContext, Observation, RobotState
from toolkit.geometry import certify
from toolkit.kinematics import integrate_arcs
from toolkit.avoid.replan import ReplanNLP, bspline2_fit, replan_option
from toolkit.avoid.rescale import RescaleQP


@pytest.fixture(scope="module")
def case(lane_scene):
    sc, traj = lane_scene
    ctx = DecisionContext(scenario=sc, robot=sc.robot, safety_m=0.75, margin_m=0.05, horizon_s=6.0, window_s=8.0,
                   rescale_direction="any")
    ctx.verify_s = 10.0
    ctx.qp = RescaleQP()
    ctx.nlp = ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0).prepare()
    t0 = 6.0
    # a slow obstacle coming head-on along the lane
    obs = Observation(t0 - 0.2, np.array([[5.6, 2.05]]), np.array([[-0.2, 0.0]]), np.array([0.2]))
    return sc, traj, ctx, t0, obs


def test_bspline_fit_interpolates():
    import casadi as ca

    from toolkit.avoid.replan import bspline2

    vals = np.sin(np.linspace(0, 3, 20))[None]
    ctrl = bspline2_fit(vals)
    z = ca.SX.sym("z")
    f = ca.Function("f", [z], [ca.mtimes(ca.DM(ctrl), ca.vertcat(*[bspline2(z - i, ca) for i in range(20)]))])
    got = np.array([float(f(i)) for i in range(1, 19)])
    np.testing.assert_allclose(got, vals[0, 1:19], atol=1e-9)


def test_replan_option_is_checked_and_rejoins(case):
    sc, traj, ctx, t0, obs = case
    pose0 = traj.sample(t0)[0, :3]
    v = traj.sample(t0)[0, 3]
    opt = replan_option(traj, obs, t0, RobotState(pose=pose0, wheels=(v, v)), ctx)
    assert opt.feasible, opt.reason
    assert opt.predicted_min_distance_m >= 0.775
    new = opt.plan
    M = ctx.nlp.M
    Ts = sc.robot.sample_time_s
    # the window: exact arcs of the NLP's wheel commands on the fine grid
    j = np.rint((t0 + Ts * np.arange(M + 1) - new.t0) / new.h).astype(int)
    win = np.column_stack([new.x[j], new.y[j], new.theta[j]])
    v_c = 0.5 * (np.interp(t0 + Ts * (np.arange(M) + 0.5), new.t, new.v))
    assert np.all(np.abs(v_c) <= sc.robot.max_wheel_speed_mps)
    # it leaves the lane (there is room below it) and rejoins it, ending at the goal
    assert np.max(np.abs(new.y - 2.0)) > 0.5
    assert np.hypot(new.x[-1] - 7.5, new.y[-1] - 2.0) < 1e-6
    assert abs(win[-1, 1] - 2.0) < 0.01
    # statics: the window path is certified (continuous segments) against the static scene
    poly = new.polyline()
    local = sc.with_changes(start_m=tuple(poly[0]), goal_m=tuple(poly[-1]))
    assert certify(poly, local).valid
    assert opt.detail["window_clearance_m"] >= 0.0


def test_nlp_commands_reproduce_the_window(case):
    sc, traj, ctx, t0, obs = case
    pose0 = traj.sample(t0)[0, :3]
    v = traj.sample(t0)[0, 3]
    res = ctx.nlp.solve(traj, obs, t0, pose0, (v, v), 0.78, sc)
    assert res["ok"], res["reason"]
    U = res["U"]
    X = res["X"]
    again = integrate_arcs(pose0, U[:, 0], U[:, 1], sc.robot.sample_time_s, sc.robot.wheel_base_m)
    assert np.max(np.hypot(*(again[:, :2] - X[:, :2]).T)) < 1e-6  # the NLP's model is the exact arc
    r = sc.robot
    assert np.max(np.abs(U)) <= 0.98 * r.max_wheel_speed_mps + 1e-6
    dU = np.diff(np.vstack([[v, v], U]), axis=0)
    assert np.max(np.abs(dU)) <= 0.97 * r.max_wheel_accel_mps2 * r.sample_time_s + 1e-6
    pred = obs.predict(t0 + r.sample_time_s * np.arange(len(X)))[0]
    assert np.min(np.hypot(*(X[:, :2] - pred).T)[1:]) >= 0.78 - 1e-4


def test_window_through_a_static_obstacle_is_refused(case):
    sc, traj, ctx, t0, obs = case
    # a wall of static obstacles below the lane (x 3-8, y = 1): the head-on obstacle leaves
    # no way round that keeps N (above: the static obstacle at y = 3.1; below: the wall)
    wall = sc.with_changes(obstacles=sc.obstacles + tuple(
        type(sc.obstacles[0])((x, 1.0), 0.45) for x in np.arange(3.0, 8.0, 0.8)))
    ctx2 = DecisionContext(scenario=wall, robot=sc.robot, safety_m=0.75, margin_m=0.05, horizon_s=6.0, window_s=8.0,
                           rescale_direction="any")
    ctx2.verify_s = 10.0
    ctx2.nlp = ctx.nlp
    pose0 = traj.sample(t0)[0, :3]
    v = traj.sample(t0)[0, 3]
    opt = replan_option(traj, obs, t0, RobotState(pose=pose0, wheels=(v, v)), ctx2)
    assert not opt.feasible and opt.reason
    if opt.plan is not None:  # a best-effort plan must still keep clear of the wall (the test's own check)
        poly = opt.plan.polyline()
        seg = np.linspace(0, 1, 20)[:, None, None]
        pts = (poly[:-1][None] * (1 - seg) + poly[1:][None] * seg).reshape(-1, 2)
        for o in wall.obstacles:
            assert np.min(np.hypot(*(pts - o.center_m).T)) >= o.radius_m + wall.clearance_m - 1e-6


def test_jerk_rows_bound_the_commands_second_differences(case):
    sc, traj, ctx, t0, obs = case
    pose0 = traj.sample(t0)[0, :3]
    v = traj.sample(t0)[0, 3]
    r = sc.robot
    jmax = r.max_wheel_jerk_mps3 * r.sample_time_s**2
    ctx.nlp.last = None
    free = ctx.nlp.solve(traj, obs, t0, pose0, (v, v), 0.78, sc, u_prev2=(v, v), jerk_limited=False)
    ctx.nlp.last = None
    lim = ctx.nlp.solve(traj, obs, t0, pose0, (v, v), 0.78, sc, u_prev2=(v, v), jerk_limited=True)
    ctx.nlp.last = None

    def second(res):
        U = np.vstack([[v, v], [v, v], res["U"]])
        return float(np.max(np.abs(np.diff(U, 2, axis=0))))

    assert free["ok"] and lim["ok"]
    assert second(free) > jmax * 1.05  # the swerve needs more than the jerk limit allows...
    assert second(lim) <= 0.97 * jmax * (1 + 1e-6)  # ...unless the rows are on


def test_direct_solver_reads_and_writes_opti_variables_by_name():
    """DirectNLP packs parameters and initial values into Opti's stacked vectors itself: on a
    small problem with matrix variables, parametric bounds and a known optimum, it must reach
    the same answer as Opti's own solve, entry by entry."""
    import casadi as ca

    from toolkit.avoid.replan import DirectNLP

    opti = ca.Opti()
    A = opti.variable(2, 3)
    b = opti.variable()
    target = opti.parameter(2, 3)
    lo = opti.parameter()
    opti.minimize(ca.sumsqr(A - target) + (b - 3.0) ** 2)
    opti.subject_to(opti.bounded(lo, b, 10.0))  # parametric bound: active (optimum b = lo = 5)
    opti.subject_to(A[1, 2] <= 0.5)  # active: target there is 6
    goal = np.arange(1.0, 7.0).reshape(2, 3, order="F")  # [[1, 3, 5], [2, 4, 6]]
    nlp = DirectNLP(opti, {"A": A, "b": b}, {"target": target, "lo": lo},
                    {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}})
    nlp.set_value("target", goal)
    nlp.set_value("lo", 5.0)
    nlp.set_initial("A", np.zeros((2, 3)))
    stats = nlp.solve()
    assert stats["success"]
    want = goal.copy()
    want[1, 2] = 0.5
    np.testing.assert_allclose(nlp.value("A"), want, atol=1e-6)
    assert nlp.value("A").shape == (2, 3)
    assert abs(float(nlp.value("b")[0, 0]) - 5.0) < 1e-6
    # Opti's own solve of the same problem agrees
    opti.set_value(target, goal)
    opti.set_value(lo, 5.0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    np.testing.assert_allclose(nlp.value("A"), sol.value(A), atol=1e-7)


def test_a_refused_solve_is_a_failed_start_not_an_exception(case):
    """Arguments CasADi refuses (here a NaN safety distance) end the start with status
    Solver_Error and no iterate kept: the result does not keep N, and nothing is raised."""
    sc, traj, ctx, t0, obs = case
    nlp = ctx.nlp
    res = nlp.solve(traj, obs, t0, traj.sample(t0)[0, :3], (0.2, 0.2), float("nan"), sc)
    assert not res["ok"] and not res["converged"]
    assert {s["status"] for s in res["starts"]} == {"Solver_Error"}
    nlp.last = nlp.cont = None  # the shared NLP leaves no state behind for the other tests


def test_direct_solver_refuses_a_value_of_the_wrong_shape():
    """Opti refuses a (3, 2) value for a (2, 3) parameter; DirectNLP, which writes the entries
    column-major into one vector itself, must too (a transposed matrix of the same size would
    otherwise land scrambled), while vectors may come in any orientation."""
    import casadi as ca

    from toolkit.avoid.replan import DirectNLP
    from toolkit.errors import InputError

    opti = ca.Opti()
    A = opti.variable(2, 3)
    w = opti.variable(3)
    target = opti.parameter(2, 3)
    c = opti.parameter(3)
    opti.minimize(ca.sumsqr(A - target) + ca.sumsqr(w - c))
    nlp = DirectNLP(opti, {"A": A, "w": w}, {"target": target, "c": c}, {"print_time": False,
                                                                         "ipopt": {"print_level": 0, "sb": "yes"}})
    goal = np.arange(1.0, 7.0).reshape(2, 3)
    nlp.set_value("target", goal)
    before = nlp.p.copy()
    with pytest.raises(InputError, match="target"):
        nlp.set_value("target", goal.T)
    with pytest.raises(InputError, match="A"):
        nlp.set_initial("A", np.zeros((3, 2)))
    with pytest.raises(InputError, match="target"):
        nlp.set_value("target", goal.reshape(-1))  # a flat matrix: which order?
    np.testing.assert_array_equal(nlp.p, before)  # nothing written
    for c_value in ([1.0, 2.0, 3.0], np.array([[1.0], [2.0], [3.0]]), np.array([[1.0, 2.0, 3.0]])):
        nlp.set_value("c", c_value)
        nlp.solve()
        np.testing.assert_allclose(nlp.value("w").reshape(-1), [1.0, 2.0, 3.0], atol=1e-7)
    np.testing.assert_allclose(nlp.value("A"), goal, atol=1e-7)


def test_direct_solver_refuses_a_model_with_an_unnamed_parameter():
    """Opti would not solve with a parameter never set; DirectNLP, whose parameter vector starts
    at 0, must refuse a model whose parameters are not all named (e.g. one added to the model
    but not to the dict), instead of solving with 0 there."""
    import casadi as ca

    from toolkit.avoid.replan import DirectNLP
    from toolkit.errors import InputError

    opti = ca.Opti()
    x = opti.variable()
    a, b = opti.parameter(), opti.parameter(2)
    opti.minimize((x - a) ** 2 + ca.sumsqr(b) * x ** 2)
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes"}}
    with pytest.raises(InputError, match="parameters"):
        DirectNLP(opti, {"x": x}, {"a": a}, opts)
    with pytest.raises(InputError, match="parameters"):
        DirectNLP(opti, {"x": x}, {"a": a, "b": b, "again": a}, opts)
    nlp = DirectNLP(opti, {"x": x}, {"a": a, "b": b}, opts)
    nlp.set_value("a", 2.0)
    nlp.set_value("b", [1.0, 0.0])
    nlp.solve()
    assert abs(float(nlp.value("x")[0, 0]) - 1.0) < 1e-7  # argmin (x - 2)^2 + x^2
