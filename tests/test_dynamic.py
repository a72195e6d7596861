"""Moving obstacles: monitor, simulator, strategies (speed-up, slow-down, replan), breaches, Experiment 2."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from toolkit.avoid.monitor import observe, predict_clearance, robot_radius
from toolkit.avoid.nominal import nominal_trajectory
from toolkit.avoid.simulator import run_avoidance
from toolkit.avoid.types import Observation
from toolkit.export import read_profile_csv, write_profile_csv
from toolkit.kinematics import integrate_arcs
from toolkit.profile import check_profile
from toolkit.scenario import MovingObstacle, load_scenario, scenario_from_dict

DATA = Path(__file__).resolve().parent.parent / "data"
PATH = np.column_stack([np.linspace(0.5, 7.5, 200), np.full(200, 2.0)])


def scene(moving=(), y=(0.0, 4.0)):
    return scenario_from_dict({"name": "lane", "bounds": {"x": [0, 8], "y": list(y)}, "start": [0.5, 2.0],
                               "goal": [7.5, 2.0], "obstacles": [], "moving_obstacles": list(moving)})


@pytest.fixture(scope="module")
def nominal():
    return nominal_trajectory(PATH, scene(), 0.7)


@pytest.fixture(scope="module")
def t_cross(nominal):
    """Nominal time at which the robot passes x = 4 m."""
    traj = nominal[0]
    return float(traj.t[np.argmin(np.abs(traj.x - 4.0))])


def crossing(t_cross, dt, speed=0.5):
    """An obstacle crossing the lane at x = 4 m upwards, ``dt`` s after the robot passes there."""
    t_c = t_cross + dt
    return {"center": [4.0, 2.0 - speed * t_c], "radius": 0.2, "speed": speed, "heading": math.pi / 2}


def assert_valid_run(run, scenario, kept=True):
    s = run.summary
    N = scenario.safety_distance_m
    assert s["safety_kept"] is kept
    if kept:
        assert s["min_distance_m"] >= N
        assert s["breach_m"] == 0.0 and not s["contact"]
    # the executed profile: start to goal, within the wheel limits, re-integrating exactly
    p = run.profile
    assert np.allclose([p.x_m[0], p.y_m[0]], scenario.start_m)
    assert s["goal_reached"]
    chk = check_profile(p, scenario.robot, initial_wheel_speeds=(0.0, 0.0))
    assert chk.ok, chk.reasons
    assert chk.reintegration_error_m < 1e-9
    assert run.check.ok
    assert p.v_right_mps[-1] == 0.0 and p.v_left_mps[-1] == 0.0
    json.dumps(s)  # JSON-ready


def actions(run):
    return [e["action"] for e in run.summary["events"]]


def test_speed_up(nominal, t_cross):
    sc = scene([crossing(t_cross, +1.0)])
    base = run_avoidance(sc, nominal=nominal, strategy="none")
    assert not base.summary["safety_kept"] and base.summary["min_distance_m"] < 0.75  # a real threat
    run = run_avoidance(sc, nominal=nominal, strategy="rescale")
    assert actions(run) == ["speed_up"]
    assert_valid_run(run, sc)
    assert run.summary["time_loss_s"] < 0  # it arrives earlier
    # the path is kept: every executed point on the lane
    assert np.max(np.abs(run.executed_path_m[:, 1] - 2.0)) < 0.01
    assert run.check.max_wheel_speed_mps > 0.7 * sc.robot.max_wheel_speed_mps  # above the cruise speed


def test_slow_down(nominal, t_cross):
    sc = scene([crossing(t_cross, -1.0)])
    run = run_avoidance(sc, nominal=nominal, strategy="rescale")
    # the velocity estimate (alpha-beta) catches up with the start of the motion within a few
    # samples: the decision that stands is to let it pass first
    assert actions(run)[-1] == "slow_down"
    assert_valid_run(run, sc)
    assert run.summary["time_loss_s"] > 0
    assert np.max(np.abs(run.executed_path_m[:, 1] - 2.0)) < 0.01
    # back to the nominal speed once past: the last seconds match the nominal profile's
    tail = run.profile.v_mps[-30:-12]
    assert np.allclose(tail, 0.35, atol=0.01)


def test_rescale_direction_option(nominal, t_cross):
    sc = scene([crossing(t_cross, +1.0)])
    run = run_avoidance(sc, nominal=nominal, strategy="rescale", rescale_direction="slow_down")
    # the velocity estimate (alpha-beta) catches up with the start of the motion within a few
    # samples: the decision that stands is to let it pass first
    assert actions(run)[-1] == "slow_down"
    assert_valid_run(run, sc)


def test_replan_when_rescaling_cannot(nominal):
    # a slow obstacle coming head-on along the lane: no re-timing avoids it
    sc = scene([{"center": [7.8, 2.05], "radius": 0.2, "speed": 0.2, "heading": math.pi}])
    resc = run_avoidance(sc, nominal=nominal, strategy="rescale")
    assert not resc.summary["safety_kept"]
    run = run_avoidance(sc, nominal=nominal, strategy="auto")
    assert "replan" in actions(run)
    assert_valid_run(run, sc)
    # it left the lane to let the obstacle pass, then came back to it
    dev = np.abs(run.executed_path_m[:, 1] - 2.0)
    assert dev.max() > 0.5 and dev[-1] < 0.01
    ev = next(e for e in run.summary["events"] if e["action"] == "replan")
    assert "replan" in ev["reason"]


def test_unsolvable_head_on_in_corridor_is_reported():
    # corridor 1.2 m wide, an obstacle faster than the robot coming head-on
    sc = scene([{"center": [7.5, 2.0], "radius": 0.2, "speed": 1.0, "heading": math.pi}], y=(1.4, 2.6))
    nom = nominal_trajectory(PATH, scene(y=(1.4, 2.6)), 0.7)
    run = run_avoidance(sc, nominal=nom, strategy="auto")
    s = run.summary
    assert s["safety_kept"] is False
    assert s["breach_m"] == pytest.approx(sc.safety_distance_m - s["min_distance_m"], abs=1e-6)
    assert s["breach_m"] > 0.05
    assert any("breached" in r for r in s["reasons"])
    assert any("no option keeps N" in e["reason"] for e in s["events"])
    # the best effort taken is flagged, with the predicted shortfall, and is never called safe
    best = [e for e in s["events"] if e.get("best_effort")]
    assert best and all("will be breached by" in e["reason"] for e in best)
    assert all(e["new_predicted_min_distance_m"] < sc.safety_distance_m for e in best)
    assert_valid_run(run, sc, kept=False)  # the executed profile is still within the limits
    # the best effort does better than keeping the plan
    keep = run_avoidance(sc, nominal=nom, strategy="none")
    assert keep.summary["breach_m"] > s["breach_m"] + 0.2


def test_several_obstacles(nominal, t_cross):
    sc = scene([crossing(t_cross, +1.0),
                {"center": [6.0, 2.0 + 0.4 * (t_cross + 5.5)], "radius": 0.15, "speed": 0.4, "heading": -math.pi / 2}])
    base = run_avoidance(sc, nominal=nominal, strategy="none")
    assert base.distance_m.shape[0] == 2 and np.all(base.distance_m.min(axis=1) < 0.75)  # both threaten
    for strategy in ("rescale", "auto"):
        run = run_avoidance(sc, nominal=nominal, strategy=strategy)
        assert_valid_run(run, sc)
        assert np.all(run.distance_m.min(axis=1) >= 0.75)


def test_timed_track_is_not_foreseen(nominal):
    # parked below the lane until t = 7 s, then crossing it at 0.3 m/s
    track = [[0.0, 5.0, 0.3], [7.0, 5.0, 0.3], [19.0, 5.0, 3.9]]
    sc = scene([{"radius": 0.2, "track": track}])
    base = run_avoidance(sc, nominal=nominal, strategy="none")
    assert not base.summary["safety_kept"]
    run = run_avoidance(sc, nominal=nominal, strategy="rescale")
    ev = run.summary["events"]
    assert ev and ev[0]["t_s"] > 7.0  # the monitor cannot see the motion before it starts
    # the velocity estimate (alpha-beta) catches up with the start of the motion within a few
    # samples: the decision that stands is to let it pass first
    assert actions(run)[-1] == "slow_down"
    assert_valid_run(run, sc)


def test_obstacle_starting_inside_the_safety_distance(nominal):
    sc = scene([{"center": [1.0, 2.3], "radius": 0.2, "speed": 0.3, "heading": math.pi / 2}])
    run = run_avoidance(sc, nominal=nominal, strategy="auto")
    s = run.summary
    assert s["safety_kept"] is False
    assert s["events"][0]["t_s"] == 0.0 and "starts inside the safety distance" in s["events"][0]["reason"]
    assert any("starts inside the safety distance" in r for r in s["reasons"])
    assert s["min_distance_m"] < 0.75
    assert_valid_run(run, sc, kept=False)


def test_determinism(nominal, t_cross):
    sc = scene([crossing(t_cross, -1.0), crossing(t_cross, +3.0, 0.4)])
    a = run_avoidance(sc, nominal=nominal, strategy="auto")
    b = run_avoidance(sc, nominal=nominal, strategy="auto")
    np.testing.assert_array_equal(a.profile.as_array(), b.profile.as_array())
    strip = lambda s: [(e["t_s"], e["action"], e["obstacle"]) for e in s["events"]]  # noqa: E731
    assert strip(a.summary) == strip(b.summary)
    assert a.summary["min_distance_m"] == b.summary["min_distance_m"]


def test_auto_takes_the_smallest_time_loss(nominal, t_cross):
    for dt in (+1.0, -1.0):
        run = run_avoidance(scene([crossing(t_cross, dt)]), nominal=nominal, strategy="auto")
        for e in run.summary["events"]:
            feas = [o for o in e.get("options", []) if o["feasible"]]
            if e["action"] != "none" and e.get("trigger") != "improve":
                assert e["time_loss_s"] == pytest.approx(min(o["time_loss_s"] for o in feas))
                assert e["action"] == min(feas, key=lambda o: o["time_loss_s"])["action"]
                assert "time loss" in e["reason"] or "only feasible" in e["reason"]


def test_csv_round_trip(nominal, t_cross, tmp_path):
    sc = scene([crossing(t_cross, +1.0)])
    run = run_avoidance(sc, nominal=nominal, strategy="rescale")
    f = tmp_path / "run.csv"
    write_profile_csv(run.profile, f)
    back = read_profile_csv(f)
    chk = check_profile(back, sc.robot, initial_wheel_speeds=(0.0, 0.0))
    assert chk.ok and chk.reintegration_error_m < 1e-6
    poses = integrate_arcs((back.x_m[0], back.y_m[0], back.theta_rad[0]), back.v_right_mps[:-1],
                           back.v_left_mps[:-1], sc.robot.sample_time_s, sc.robot.wheel_base_m)
    assert np.max(np.hypot(poses[:, 0] - back.x_m, poses[:, 1] - back.y_m)) < 1e-6


def test_monitor_prediction_is_constant_velocity():
    m = MovingObstacle(radius_m=0.2, track=((0.0, 0.0, 0.0), (1.0, 1.0, 0.0), (2.0, 1.0, 1.0)))
    obs = observe([m], 0.8, 0.2)  # moving +x; it will turn at t = 1 s
    np.testing.assert_allclose(obs.velocities[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(obs.predict([1.8])[0, 0], [1.8, 0.0], atol=1e-12)  # straight on, no peeking
    assert robot_radius(scene().robot) == pytest.approx(0.22)


def test_predicted_clearance_is_continuous(nominal):
    traj = nominal[0]
    # an obstacle passing exactly through the robot between two prediction samples
    t_hit = 10.0 + 0.5 * traj.h
    p_hit = traj.sample(t_hit)[0, :2]
    v = np.array([0.0, 1.0])
    obs = Observation(10.0, (p_hit - v * (t_hit - 10.0))[None], v[None], np.array([0.2]))
    d, t = predict_clearance(traj, obs, 10.0, 2.0)
    assert d[0] < 0.02 and abs(t[0] - t_hit) < traj.h


@pytest.fixture(scope="module")
def exp2():
    sc = load_scenario(DATA / "paper_experiment2.json")
    from toolkit.exact import exact_shortest_path

    return sc, nominal_trajectory(exact_shortest_path(sc).path_m, sc, 0.7)


def test_experiment2_file():
    d1 = json.loads((DATA / "paper_experiment1.json").read_text())
    d2 = json.loads((DATA / "paper_experiment2.json").read_text())
    for key in ("units", "bounds", "start", "goal", "clearance", "obstacles", "safety_distance", "robot"):
        assert d2[key] == d1[key]
    (m,) = d2["moving_obstacles"]
    assert m["speed"] == 50 and m["heading"] == 1.5708 and m["center"][0] == 340
    assert "radius" in d2["description"] or "20 cm" in d2["description"]
    # it passes the paper's (340, 550) cm
    sc = load_scenario(DATA / "paper_experiment2.json")
    t = (5.5 - sc.moving_obstacles[0].center_m[1]) / 0.5
    np.testing.assert_allclose(sc.moving_obstacles[0].position(t), [3.4, 5.5], atol=1e-3)


def test_experiment2_threat_and_three_strategies(exp2):
    sc, nom = exp2
    base = run_avoidance(sc, nominal=nom, strategy="none")
    assert base.summary["min_distance_m"] < 0.2  # without avoidance: a near collision
    assert base.summary["contact"]
    for strategy, expect in (("rescale", "slow_down"), ("replan", "replan"), ("auto", None)):
        run = run_avoidance(sc, nominal=nom, strategy=strategy)
        assert_valid_run(run, sc)
        if expect:
            assert expect in actions(run)
        # the baseline drives the nominal profile; jerk-limited (the default), its stop from the
        # nominal's abrupt end of braking takes one sample more
        assert run.summary["nominal_duration_s"] == pytest.approx(base.summary["duration_s"],
                                                                  abs=sc.robot.sample_time_s + 1e-9)
