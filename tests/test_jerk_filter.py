"""Jerk-limited wheel commands: the ruckig filter (toolkit.avoid.filter.WheelJerkFilter) and its use
in the moving-obstacle simulator (run_avoidance(..., jerk_limited=True))."""
import math

import numpy as np
import pytest

from test_dynamic import actions, crossing, nominal, scene, t_cross  # noqa: F401 (fixtures)
from toolkit.avoid.filter import WheelJerkFilter, deadbeat_command, jerk_target, rest_reachable
from toolkit.avoid.nominal import nominal_trajectory
from toolkit.avoid.simulator import run_avoidance
from toolkit.profile import check_profile

#: (v_max m/s, a_max m/s^2, j_max m/s^3, dt s): the bundled robot, and one whose
#: acceleration ramp (a/j = 0.8 s) spans several samples
LIMITS = [(0.5, 1.0, 5.0, 0.2), (0.8, 2.0, 2.5, 0.1)]


def drive(f, targets, v0=(0.0, 0.0), a0=(0.0, 0.0)):
    """Step the filter through ``targets``: (outputs (N, 2), accelerations (N, 2))."""
    v, a = v0, a0
    vs, acs = [], []
    for tg in targets:
        v, a = f.step(v, a, tg)
        vs.append(v)
        acs.append(a)
    return np.array(vs), np.array(acs)


def discrete_stats(vs, dt):
    """Max |v|, |first difference| / dt, |second difference| / dt^2 of the outputs, from rest
    (the rows as toolkit.profile.check_profile sees them with initial speeds (0, 0))."""
    seq = np.vstack([np.zeros((1, vs.shape[1])), vs])
    return (np.abs(vs).max(), np.abs(np.diff(seq, axis=0)).max() / dt,
            np.abs(np.diff(seq, 2, axis=0)).max() / dt**2)


@pytest.mark.parametrize("sync", ["time", "none"])
@pytest.mark.parametrize("limits", LIMITS)
def test_filter_keeps_the_limits_on_random_targets(limits, sync):
    vmax, amax, jmax, dt = limits
    f = WheelJerkFilter(vmax, amax, jmax, dt, synchronization=sync)
    rng = np.random.default_rng(7)
    n = 1500
    # targets: fresh random values (some far beyond the speed limit), held for random spans
    targets = np.empty((n, 2))
    tg = np.zeros(2)
    for k in range(n):
        if rng.random() < 0.4:
            tg = rng.uniform(-2.0 * vmax, 2.0 * vmax, 2) * rng.choice([0.3, 1.0], 2)
        targets[k] = tg
    vs, acs = drive(f, targets)
    v, a, j = discrete_stats(vs, dt)
    # the discrete checks of check_profile hold, without its tolerance
    assert v <= vmax and a <= amax and j <= jmax
    # and the limits are really used (so the filter is not merely slow)
    assert v > 0.999 * vmax and a > 0.85 * amax and j > 0.95 * jmax
    assert np.abs(acs).max() <= amax
    assert all(f.admissible(vs[k], acs[k]) for k in range(n))


@pytest.mark.parametrize("limits", LIMITS)
@pytest.mark.parametrize("start", [((0.0, 0.0), (0.0, 0.0)), ((0.1, -0.2), (0.5, -0.3))])
def test_filter_reaches_a_constant_target_without_overshoot(limits, start):
    vmax, amax, jmax, dt = limits
    f = WheelJerkFilter(vmax, amax, jmax, dt)
    v0, a0 = start
    target = np.array([0.8 * vmax, -0.6 * vmax])
    vs, acs = drive(f, [target] * 60, v0, a0)
    # the committed speed is short of the target on both wheels: a monotone approach
    c0 = f.committed_speed(v0, a0)
    assert c0[0] < target[0] and c0[1] > target[1]
    assert np.all(vs[:, 0] <= target[0] + 1e-12) and np.all(vs[:, 1] >= target[1] - 1e-12)
    assert np.all(np.diff(vs[:, 0]) >= -1e-12) and np.all(np.diff(vs[:, 1]) <= 1e-12)
    # reached exactly, at rest in acceleration, within the time-optimal bound + one sample
    reached = np.nonzero(np.all(np.abs(vs - target) < 1e-9, axis=1))[0]
    assert len(reached) and np.all(np.abs(vs[reached[0]:] - target) < 1e-9)
    dv = float(np.max(np.abs(target - np.asarray(v0)))) + amax**2 / jmax  # generous: ramp up and down
    t_bound = amax / jmax + dv / amax
    assert (reached[0] + 1) * dt <= t_bound + dt
    assert np.all(np.abs(acs[reached[0]:]) < 1e-6)
    if start[0] == (0.0, 0.0):  # from rest: the discrete checks hold from the first row
        v, a, j = discrete_stats(vs, dt)
        assert v <= vmax and a <= amax and j <= jmax


def test_filter_speed_limit_and_inadmissible_states():
    f = WheelJerkFilter.for_robot(scene().robot)
    assert f.limits == pytest.approx((0.5, 1.0, 5.0), rel=1e-8) and max(f.limits[0], f.limits[1]) < 1.0
    # ruckig's velocity interface ignores max_velocity: from 0.4 m/s accelerating at 1 m/s^2
    # the committed speed is 0.4 + 1 / (2 * 5) = 0.5, at the limit; the filter stays below it
    vs, _ = drive(f, [(5.0, -5.0)] * 10, (0.4, -0.4), (1.0, -1.0))
    assert np.abs(vs).max() <= 0.5
    # a state that must overshoot the speed limit is refused, not silently passed on
    with pytest.raises(ValueError, match="cannot be held"):
        f.step((0.45, 0.0), (1.0, 0.0), (0.5, 0.0))
    with pytest.raises(ValueError):
        f.step((0.0, 0.0), (0.0,), (0.1, 0.1))
    with pytest.raises(ValueError):
        WheelJerkFilter(0.5, 1.0, 0.0, 0.2)
    with pytest.raises(ValueError, match="synchronization"):
        WheelJerkFilter(0.5, 1.0, 5.0, 0.2, synchronization="phase")
    # immutable
    with pytest.raises(AttributeError):
        f.j_max = 10.0


def test_target_above_the_speed_limit_keeps_the_curvature():
    robot = scene().robot
    pose = np.array([0.0, 0.0, 0.0])
    ref = np.array([0.5, 0.15, 0.6])  # far ahead and turning left: the deadbeat arc is too fast
    vr, vl = jerk_target(pose, pose, ref, robot, 1.0)
    assert max(abs(vr), abs(vl)) == pytest.approx(robot.max_wheel_speed_mps)

    dr, dl = deadbeat_command(pose, ref, robot)
    assert max(abs(dr), abs(dl)) > 1.0
    assert vr / vl == pytest.approx(dr / dl)  # same arc, slower


@pytest.mark.parametrize("dt, action", [(+1.0, "speed_up"), (-1.0, "slow_down")])
def test_jerk_limited_avoidance_run(nominal, t_cross, dt, action):
    sc = scene([crossing(t_cross, dt)])
    run = run_avoidance(sc, nominal=nominal, strategy="rescale", jerk_limited=True)
    s = run.summary
    assert actions(run) == [action]
    assert s["safety_kept"] and s["min_distance_m"] >= sc.safety_distance_m and not s["contact"]
    assert s["goal_reached"] and s["settings"]["jerk_limited"]
    p = run.profile
    assert p.v_right_mps[-1] == 0.0 and p.v_left_mps[-1] == 0.0
    chk = check_profile(p, sc.robot, jerk=True, initial_wheel_speeds=(0.0, 0.0))
    assert chk.ok, chk.reasons  # including the final at-rest row
    assert chk.max_wheel_jerk_mps3 <= sc.robot.max_wheel_jerk_mps3 * (1 + 1e-9)
    assert s["profile_check"]["ok"] and s["profile_check"]["max_wheel_jerk_mps3"] == pytest.approx(
        chk.max_wheel_jerk_mps3)
    assert s["filtered_commands"] > 0 and s["clipped_commands"] == 0
    assert np.max(np.abs(run.executed_path_m[:, 1] - 2.0)) < 0.01  # still on the lane
    # about the same timing as the clipped deadbeat commands (the filter lags by a sample or so)
    ref = run_avoidance(sc, nominal=nominal, strategy="rescale")
    assert abs(s["duration_s"] - ref.summary["duration_s"]) <= 0.6
    assert abs(s["min_distance_m"] - ref.summary["min_distance_m"]) < 0.05


def test_jerk_limited_stop_and_start(nominal):
    # no obstacles: the nominal drive; the end needs a small speed AND acceleration
    sc = scene()
    run = run_avoidance(sc, nominal=nominal, strategy="none", jerk_limited=True)
    p = run.profile
    robot = sc.robot
    Ts = robot.sample_time_s
    vr = np.concatenate([[0.0], p.v_right_mps])
    assert abs(vr[-2]) <= robot.max_wheel_accel_mps2 * Ts
    assert abs(vr[-3] - 2 * vr[-2]) <= robot.max_wheel_jerk_mps3 * Ts**2 * (1 + 1e-9)
    assert run.summary["profile_check"]["ok"]
    assert run.summary["final_position_error_m"] <= 0.01
    assert np.min(p.v_mps) >= 0.0  # no reversal at the goal
    # the unfiltered run's profile is the reference: about one sample longer at most
    base = run_avoidance(sc, nominal=nominal, strategy="none")
    assert 0.0 <= run.summary["duration_s"] - base.summary["duration_s"] <= 2 * Ts + 1e-9


def test_jerk_feedback_gain_is_validated(nominal):
    for g in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match="jerk_feedback_gain"):
            run_avoidance(scene(), nominal=nominal, strategy="none", jerk_limited=True, jerk_feedback_gain=g)


def test_rest_reachable_needs_small_speed_and_acceleration():

    robot = scene().robot  # a Ts = 0.2 m/s, j Ts^2 = 0.2 m/s
    assert rest_reachable((0.15, 0.15), (0.3, 0.3), robot, True)  # braking: 0.3 - 0.3 = 0
    assert rest_reachable((0.15, 0.15), (0.0, 0.0), robot, False)  # speed step 0.15 <= 0.2
    assert not rest_reachable((0.15, 0.15), (0.0, 0.0), robot, True)  # second difference 0.3 > 0.2
    assert not rest_reachable((0.25, 0.0), (0.3, 0.0), robot, False)


@pytest.fixture(scope="module")
def zigzag():
    """An open scene and a nominal drive along a Z (two sharp corners, 135 deg)."""
    from toolkit.scenario import scenario_from_dict

    corners = np.array([[0.5, 1.0], [3.0, 1.0], [1.0, 3.0], [4.0, 5.0]])
    sc = scenario_from_dict({"name": "zigzag", "bounds": {"x": [0, 8], "y": [0, 8]}, "start": [0.5, 1.0],
                             "goal": [4.0, 5.0], "obstacles": [], "moving_obstacles": []})
    path = np.vstack([np.linspace(corners[i], corners[i + 1], 100) for i in range(len(corners) - 1)])
    return sc, nominal_trajectory(path, sc, 0.7)


def _tracking_error(run, nominal):
    p = run.profile
    ref = nominal[0].sample(p.t_s)
    return float(np.max(np.hypot(p.x_m - ref[:, 0], p.y_m - ref[:, 1])))


def test_jerk_limited_tracking_through_sharp_turns(zigzag):
    sc, nom = zigzag
    run = run_avoidance(sc, nominal=nom, strategy="none", jerk_limited=True)
    s = run.summary
    assert s["profile_check"]["ok"] and s["goal_reached"] and s["filtered_commands"] > 10
    assert _tracking_error(run, nom) < 0.02  # within 2 cm of the plan at every sample
    assert s["duration_s"] - s["nominal_duration_s"] <= 0.2 + 1e-9
    # the deadbeat command itself (gain 1) rings through the filter's lag
    ring = run_avoidance(sc, nominal=nom, strategy="none", jerk_limited=True, jerk_feedback_gain=1.0)
    assert ring.summary["profile_check"]["ok"]
    assert _tracking_error(ring, nom) > 0.05
