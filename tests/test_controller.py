"""The online controller (AvoidanceController) driven from outside, the obstacle tracker, and
the executed-run checks: continuous distances at any speed, radius-aware safety, static
clearance of the executed arcs, the clean stop, runs without moving obstacles."""
import math
from pathlib import Path

import numpy as np
import pytest

from toolkit import AvoidanceController
from toolkit.avoid.estimate import ObstacleTracker
from toolkit.avoid.simulator import run_avoidance
from toolkit.exact import exact_shortest_path
from toolkit.scenario import MovingObstacle, load_scenario

DATA = Path(__file__).resolve().parent.parent / "data"


def arc_step(pose, vr, vl, dt, D):
    """The test's own exact arc (Eqs 2-4 with theta' = (V_R - V_L)/D): the chord
    ``v dt sin(a)/a`` at the mid heading, ``a = omega dt / 2`` (the arithmetic in the order a
    simulator would use, so that a 1e-9 comparison is about the loop, not rounding)."""
    x, y, th = pose
    v, w = 0.5 * (vr + vl), (vr - vl) / D
    dth = w * dt
    a = 0.5 * dth
    sinc = 1.0 - a * a / 6.0 if abs(a) < 1e-4 else math.sin(a) / a
    chord = v * dt * sinc
    mid = th + 0.5 * dth
    return np.array([x + chord * math.cos(mid), y + chord * math.sin(mid), th + dth])


def arc_points(pose, vr, vl, dt, D, n=200):
    return np.array([arc_step(pose, vr, vl, s, D) for s in np.linspace(0.0, dt, n)])


@pytest.fixture(scope="module")
def exp2():
    sc = load_scenario(DATA / "paper_experiment2.json")
    return sc, exact_shortest_path(sc).path_m


@pytest.fixture(scope="module")
def exp2_run(exp2):
    sc, path = exp2
    return run_avoidance(sc, path, strategy="auto")


def test_outside_loop_gives_the_same_run(exp2, exp2_run):
    sc, path = exp2
    ctrl = AvoidanceController(sc, path, strategy="auto", max_obstacles=1)
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    m = sc.moving_obstacles[0]
    pose = ctrl.start_pose
    poses = [pose]
    for k in range(2000):
        t = k * Ts
        c = np.asarray(m.center_m) + t * (m.speed_mps * np.array([math.cos(m.heading_rad), math.sin(m.heading_rad)]))
        cmd = ctrl.step(t, pose, [{"id": "walker", "t_s": t, "x_m": c[0], "y_m": c[1], "radius_m": m.radius_m}])
        if cmd.done:
            assert cmd.v_right_mps == 0.0 and cmd.v_left_mps == 0.0
            break
        assert abs(cmd.v_right_mps) <= sc.robot.max_wheel_speed_mps and abs(cmd.v_left_mps) <= sc.robot.max_wheel_speed_mps
        pose = arc_step(pose, cmd.v_right_mps, cmd.v_left_mps, Ts, D)
        poses.append(pose)
    else:
        pytest.fail("the controller never reached the goal")
    poses = np.array(poses)
    p = exp2_run.profile
    assert len(poses) == len(p.x_m)
    assert np.max(np.abs(poses[:, 0] - p.x_m)) < 1e-9
    assert np.max(np.abs(poses[:, 1] - p.y_m)) < 1e-9
    assert np.max(np.abs(poses[:, 2] - p.theta_rad)) < 1e-9
    assert any(e["action"] != "none" for e in exp2_run.summary["events"])  # it did avoid


def test_controller_sees_only_its_observations(exp2):
    """The scenario's own moving obstacle is not used: with no observations the robot drives
    the nominal run, never triggering."""
    sc, path = exp2
    ctrl = AvoidanceController(sc, path)
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    pose = ctrl.start_pose
    for k in range(400):
        cmd = ctrl.step(k * Ts, pose, [])
        assert cmd.event is None
        if cmd.done:
            break
        pose = arc_step(pose, cmd.v_right_mps, cmd.v_left_mps, Ts, D)
    assert cmd.done and np.hypot(*(pose[:2] - sc.goal_m)) <= 0.01


def test_tracker_with_noise_and_missed_samples():
    rng = np.random.default_rng(1)
    tr = ObstacleTracker(0.6, 0.25, forget_s=1.0)
    v_true = np.array([0.4, -0.3])
    est = None
    for k in range(60):
        t = 0.2 * k
        seen = [] if k % 7 == 3 else [{"id": "a", "t_s": t, "x_m": 1 + v_true[0] * t + rng.normal(0, 0.02),
                                       "y_m": 2 + v_true[1] * t + rng.normal(0, 0.02), "radius_m": 0.2}]
        est = tr.update(t, seen)
    assert np.hypot(*(est.velocities[0] - v_true)) < 0.1
    assert np.hypot(*(est.positions[0] - (np.array([1, 2]) + v_true * 0.2 * 59))) < 0.05
    # not seen for longer than forget_s: dropped
    assert len(tr.update(0.2 * 59 + 1.5, []).positions) == 0


def test_tracker_exact_constant_velocity_from_the_second_sample():
    tr = ObstacleTracker()
    for k in range(4):
        est = tr.update(0.2 * k, [{"id": 7, "t_s": 0.2 * k, "x_m": 3 - 0.5 * 0.2 * k, "y_m": 1.0, "radius_m": 0.1}])
        if k >= 1:
            assert np.allclose(est.velocities[0], [-0.5, 0.0], atol=1e-12)


def test_tracker_noise_estimate_and_fading_gains():
    """The residual RMS estimates the measurement noise (0 when exact), and the fading gains
    average the noise out: the velocity error after 8 s of track at sigma = 0.02 m is far below
    what fixed gains 0.8 / 0.5 leave."""
    rng = np.random.default_rng(3)
    v_true = np.array([0.3, 0.2])
    noisy = {"fading": ObstacleTracker(0.3, 0.05), "fixed": ObstacleTracker(0.8, 0.5)}
    exact = ObstacleTracker()
    errs = {k: [] for k in noisy}
    for k in range(40):
        t = 0.2 * k
        xy = np.array([1.0, 2.0]) + v_true * t
        e = rng.normal(0, 0.02, 2)
        for name, tr in noisy.items():
            est = tr.update(t, [{"id": 0, "t_s": t, "x_m": xy[0] + e[0], "y_m": xy[1] + e[1], "radius_m": 0.2}])
            if k >= 20:
                errs[name].append(np.hypot(*(est.velocities[0] - v_true)))
        exact.update(t, [{"id": 0, "t_s": t, "x_m": xy[0], "y_m": xy[1], "radius_m": 0.2}])
    assert np.mean(errs["fading"]) < 0.5 * np.mean(errs["fixed"])
    assert 0.01 < noisy["fixed"].noise_m[0] < 0.06
    assert exact.noise_m[0] < 1e-12


def test_latency_is_predicted_forward():
    tr = ObstacleTracker()
    tr.update(0.2, [{"id": 1, "t_s": 0.0, "x_m": 0.0, "y_m": 0.0, "radius_m": 0.1}])
    est = tr.update(0.4, [{"id": 1, "t_s": 0.2, "x_m": 0.2, "y_m": 0.0, "radius_m": 0.1}])
    assert np.allclose(est.positions[0], [0.4, 0.0]) and np.allclose(est.velocities[0], [1.0, 0.0])


def test_executed_run_keeps_static_clearance_and_stops_cleanly(exp2, exp2_run):
    sc, _ = exp2
    s = exp2_run.summary
    p = exp2_run.profile
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    # independent check: dense points on every executed arc against the inflated circles
    worst = math.inf
    for i in range(len(p.x_m) - 1):
        pts = arc_points((p.x_m[i], p.y_m[i], p.theta_rad[i]), p.v_right_mps[i], p.v_left_mps[i], Ts, D, 40)
        for o in sc.obstacles:
            worst = min(worst, float(np.min(np.hypot(pts[:, 0] - o.center_m[0], pts[:, 1] - o.center_m[1])))
                        - o.radius_m - sc.clearance_m)
    assert s["static_clearance_kept"] is True
    assert worst >= -1e-9
    assert s["min_static_clearance_m"] <= worst + 1e-6  # the certificate is not optimistic
    # clean stop: at rest at the end, no reversal, within 1 cm of the goal
    assert p.v_right_mps[-1] == 0.0 and p.v_left_mps[-1] == 0.0
    assert np.min(p.v_mps[p.t_s >= p.t_s[-1] - 2.0]) >= 0.0  # no reversal at the goal
    assert math.hypot(p.x_m[-1] - sc.goal_m[0], p.y_m[-1] - sc.goal_m[1]) <= 0.01
    assert exp2_run.check.ok


def test_fast_obstacle_is_seen_between_samples(exp2):
    """W5: an obstacle at 300 m/s crossing the robot's way 1.6 cm from its centre."""
    sc, path = exp2
    base = run_avoidance(sc.with_changes(moving_obstacles=()), path, strategy="none")
    p = base.profile
    i = 25
    th = p.theta_rad[i]
    side = np.array([-math.sin(th), math.cos(th)])
    fwd = np.array([math.cos(th), math.sin(th)])
    # it crosses along the robot's heading direction 1.6 cm to its side at t = 5 s
    c = np.array([p.x_m[i], p.y_m[i]]) + 0.016 * side
    start = c - 300.0 * 5.0 * fwd
    ob = MovingObstacle(radius_m=0.05, center_m=(float(start[0]), float(start[1])), speed_mps=300.0,
                        heading_rad=float(th))
    run = run_avoidance(sc.with_changes(moving_obstacles=(ob,)), path, strategy="none")
    s = run.summary
    # the test's own check: the robot is at (x_i, y_i) at t = 5 s and the obstacle passes there
    assert s["min_distance_m"] <= 0.016 + 1e-6
    assert s["safety_kept"] is False and s["contact"] is True


def test_contact_is_a_breach_even_when_N_is_kept():
    """W2: a parked 0.8 m obstacle whose centre stays 0.92 m (> N) from the path touches the robot."""
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "lane", "bounds": {"x": [0, 8], "y": [0, 4]}, "start": [0.5, 2.0],
                             "goal": [7.5, 2.0], "obstacles": [],
                             "moving_obstacles": [{"center": [4.0, 2.92], "radius": 0.8, "speed": 0.0, "heading": 0.0}]})
    path = np.column_stack([np.linspace(0.5, 7.5, 200), np.full(200, 2.0)])
    run = run_avoidance(sc, path, strategy="none")
    s = run.summary
    p = run.profile
    # the test's own contact check on the executed samples
    centre_min = float(np.min(np.hypot(p.x_m - 4.0, p.y_m - 2.92)))
    assert sc.safety_distance_m < centre_min < s["robot_radius_m"] + 0.8 + sc.clearance_m
    assert s["contact"] is True and s["safety_kept"] is False
    # the monitor flags the predicted contact although N is never breached
    assert s["events"] and s["events"][0]["predicted_min_distance_m"] < sc.safety_distance_m
    # and with avoidance the robot keeps off it
    run = run_avoidance(sc, path, strategy="auto")
    p = run.profile
    assert float(np.min(np.hypot(p.x_m - 4.0, p.y_m - 2.92))) >= run.summary["robot_radius_m"] + 0.8 + sc.clearance_m
    assert run.summary["safety_kept"] is True


def test_no_moving_obstacles_runs_and_reports():
    sc = load_scenario(DATA / "paper_experiment1.json")
    path = exact_shortest_path(sc).path_m
    run = run_avoidance(sc, path)
    s = run.summary
    assert s["min_distance_m"] is None and s["safety_kept"] is True and s["static_clearance_kept"] is True
    assert s["goal_reached"] and run.check.ok


# ----------------------------------------------------------------------------- CLI, replay, study


def test_cli_avoid_without_moving_obstacles(tmp_path, capsys):
    """C1: no moving obstacle used to crash at the print."""
    import json

    from toolkit.cli import main

    exp1 = str(DATA / "paper_experiment1.json")
    ex = tmp_path / "exact.json"
    assert main(["exact", exp1, "--out", str(ex)]) == 0
    out = tmp_path / "avoid.json"
    assert main(["avoid", exp1, "--from", str(ex), "--out", str(out)]) == 0
    assert "no moving obstacle" in capsys.readouterr().out
    s = json.loads(out.read_text())
    assert s["min_distance_m"] is None and s["static_clearance_kept"] is True and s["min_static_clearance_m"] > 0


def test_cli_replay_ignores_the_scenarios_obstacles(tmp_path):
    """--observations drives the controller; Experiment 2's own obstacle is not used. The
    recorded obstacle crosses the path, disappears for a second and reappears."""
    import json

    from toolkit.avoid.replay import write_observations_csv
    from toolkit.cli import main

    exp2 = str(DATA / "paper_experiment2.json")
    ex = tmp_path / "exact.json"
    assert main(["exact", exp2, "--out", str(ex)]) == 0
    rec = []
    for k in range(80):
        t = 0.2 * k
        if 30 <= k < 35:
            continue  # not seen for a second
        rec.append({"t_s": t, "id": "cart", "x_m": 5.5 - 0.25 * t, "y_m": 5.2, "radius_m": 0.15})
    obs_csv = tmp_path / "obs.csv"
    write_observations_csv(rec, obs_csv)
    out = tmp_path / "replay.json"
    code = main(["avoid", exp2, "--from", str(ex), "--observations", str(obs_csv), "--out", str(out)])
    s = json.loads(out.read_text())
    assert code in (0, 1)
    assert s["sensing"] == {"replayed_observations": len(rec)}
    # the distance reported is to the recorded cart, over the time it was recorded
    assert s["min_distance_m"] is not None and s["min_distance_m"] < 3.0
    assert all(e.get("obstacle_id") in ("cart", None) for e in s["events"])


def test_cli_observations_file_errors(tmp_path):
    from toolkit.avoid.replay import read_observations_csv
    from toolkit.errors import InputError

    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,id,x_m,y_m\n0,a,1,2\n")
    with pytest.raises(InputError, match="radius_m"):
        read_observations_csv(bad)
    bad.write_text("t_s,id,x_m,y_m,radius_m\n0,a,nan,2,0.1\n")
    with pytest.raises(InputError, match="row 2"):
        read_observations_csv(bad)


def test_exit_reasons_include_static_clearance():
    from types import SimpleNamespace

    from toolkit.cli import avoid_problems

    s = {"safety_kept": True, "static_clearance_kept": False, "min_static_clearance_m": -0.003}
    assert any("static obstacle" in p for p in avoid_problems(s, SimpleNamespace(ok=True, reasons=[])))
    assert avoid_problems({**s, "static_clearance_kept": True}, SimpleNamespace(ok=True, reasons=[])) == []


def test_html_animation(exp2, exp2_run, tmp_path):
    from toolkit.avoid.animate import decision_at, write_animation

    sc, _ = exp2
    path = write_animation(exp2_run, sc, tmp_path / "run.html", step=10)
    html = path.read_text()
    assert "<script" in html and len(html) > 10_000
    first = exp2_run.summary["events"][0]
    assert decision_at(exp2_run, 0.0) == "nominal" or first["t_s"] == 0.0
    assert decision_at(exp2_run, first["t_s"]).startswith(first["action"])


def test_study_rows_identical_whatever_the_executor(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    from toolkit.avoid.study import rows_from_csv, run_encounters

    scenes = [str(DATA / "sparse_3.json")]
    timing = {"wall_s", "solve_times_s", "rescale_times_s", "replan_times_s", "nlp_times_s", "decision_times_s",
              "step_times_s", "step_cpu_s", "trigger_times_s", "trigger_cpu_times_s", "load_1min",
              "episode_cpu_s"}
    a = run_encounters(2, scenes, strategies=("none", "rescale"), csv_path=tmp_path / "a.csv")
    with ThreadPoolExecutor(2) as ex:
        b = run_encounters(2, scenes, strategies=("none", "rescale"), executor=ex)
    assert [r["encounter"] for r in a] == [0, 0, 1, 1]
    assert [{k: v for k, v in r.items() if k not in timing} for r in a] == \
        [{k: v for k, v in r.items() if k not in timing} for r in b]
    back = rows_from_csv(tmp_path / "a.csv")
    assert [r["min_distance_m"] for r in back] == [r["min_distance_m"] for r in a]
    # one encounter alone (bench --only): the same rows as in the full study
    with ThreadPoolExecutor(2) as ex:
        c = run_encounters(2, scenes, strategies=("none", "rescale"), executor=ex, indices=[1])
    assert [{k: v for k, v in r.items() if k not in timing} for r in c] == \
        [{k: v for k, v in r.items() if k not in timing} for r in a[2:]]


def test_avoiding_in_a_polygon_room_keeps_every_polygons_clearance():
    """Issue 13 item 3 (avoidance): a moving obstacle crosses the exact shortest path through
    polygonal furniture; the executed ``auto`` run (dense points on the test's own arcs) stays
    outside every polygon's and circle's clearance, by shapely, and the JSON says so."""
    pytest.importorskip("shapely")
    from shapely.geometry import Point, Polygon

    sc = load_scenario(DATA / "polygon_room.json")
    # the exact optimum with 5 cm more clearance: room for the nominal profile's smoothing
    path = exact_shortest_path(sc.with_changes(clearance_m=sc.clearance_m + 0.05)).path_m
    base = run_avoidance(sc, path, strategy="none").profile
    i = len(base.t_s) // 2  # the robot's pose halfway: the obstacle crosses there at that time
    th = base.theta_rad[i]
    side = np.array([-math.sin(th), math.cos(th)])
    meet = np.array([base.x_m[i], base.y_m[i]])
    t_meet, speed = float(base.t_s[i]), 0.3
    start = meet + side * speed * t_meet
    ob = MovingObstacle(radius_m=0.15, center_m=(float(start[0]), float(start[1])), speed_mps=speed,
                        heading_rad=float(math.atan2(-side[1], -side[0])))
    run = run_avoidance(sc.with_changes(moving_obstacles=(ob,)), path, strategy="auto")
    s, p = run.summary, run.profile
    assert any(e["action"] != "none" for e in s["events"])  # it did avoid
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    polys = [Polygon(pg) for pg in (np.asarray(q["vertices"]) for q in
                                    __import__("json").loads((DATA / "polygon_room.json").read_text())["polygons"])]
    worst = math.inf
    for k in range(len(p.x_m) - 1):
        for q in arc_points((p.x_m[k], p.y_m[k], p.theta_rad[k]), p.v_right_mps[k], p.v_left_mps[k], Ts, D, 12):
            pt = Point(q[0], q[1])
            worst = min(worst, min(pg.exterior.distance(pt) * (-1.0 if pg.contains(pt) else 1.0) for pg in polys)
                        - sc.clearance_m)
            for o in sc.obstacles:
                worst = min(worst, math.hypot(q[0] - o.center_m[0], q[1] - o.center_m[1]) - o.radius_m - sc.clearance_m)
    assert worst >= -1e-6
    assert s["static_clearance_kept"] is True and s["min_static_clearance_m"] <= worst + 1e-4
    assert s["safety_kept"] is True
    assert math.hypot(p.x_m[-1] - sc.goal_m[0], p.y_m[-1] - sc.goal_m[1]) <= 0.01


def test_predicted_executed_motion_is_the_executed_motion(exp2):
    """The prediction a plan is certified on (tracker + jerk filter stepped on the plan) is
    what the controller then drives, by the test's own exact-arc loop (no obstacles: no decision
    changes the plan)."""
    sc, path = exp2
    sc = sc.with_changes(moving_obstacles=())
    ctrl = AvoidanceController(sc, path, strategy="auto")
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    pose = ctrl.start_pose
    poses = []
    pred = None
    for k in range(70):
        cmd = ctrl.step(k * Ts, pose, [])
        pose = arc_step(pose, cmd.v_right_mps, cmd.v_left_mps, Ts, D)
        if k == 20:  # after the command for [t_20, t_21): predict from t_21 on
            pred = ctrl.predict_executed(ctrl.plan, (k + 1) * Ts, pose, (cmd.v_right_mps, cmd.v_left_mps), ctrl.acc)
        if k > 20:
            poses.append(pose)
    got = np.array(poses)
    assert np.max(np.abs(pred.poses[1:len(got) + 1, :2] - got[:, :2])) < 1e-9


def executed_circle_clearance(sc, p, n=40):
    """The test's own check: least clearance of dense points on the executed arcs to the
    inflated circles (m)."""
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    c = np.array([o.center_m for o in sc.obstacles])
    r = np.array([o.radius_m for o in sc.obstacles]) + sc.clearance_m
    worst = math.inf
    for i in range(len(p.x_m) - 1):
        pts = arc_points((p.x_m[i], p.y_m[i], p.theta_rad[i]), p.v_right_mps[i], p.v_left_mps[i], Ts, D, n)
        worst = min(worst, float(np.min(np.hypot(pts[:, None, 0] - c[None, :, 0], pts[:, None, 1] - c[None, :, 1]) - r)))
    return worst


def test_plan_whose_executed_motion_cuts_a_static_clearance_is_not_adopted():
    """Encounter 6 of the seed-0 study: without the executed-motion certificate the tracking of
    the adopted re-optimised plan cuts into a static obstacle's clearance; with it (the
    default) that plan is not adopted and the executed run keeps every clearance."""
    from toolkit.avoid.study import make_encounter, scene

    scenes = tuple(str(DATA / n) for n in ("paper_experiment1.json", "sparse_3.json", "cluttered_28.json"))
    name, obstacles = make_encounter(scenes, 6, 0)
    sc, nominal = scene(name)
    sc = sc.with_changes(moving_obstacles=obstacles)
    off = run_avoidance(sc, nominal=nominal, strategy="auto", certify_executed=False)
    assert executed_circle_clearance(sc, off.profile) < 0.0
    assert off.summary["static_clearance_kept"] is False
    on = run_avoidance(sc, nominal=nominal, strategy="auto")
    assert on.summary["executed_plans_rejected"] >= 1
    assert executed_circle_clearance(sc, on.profile) >= -1e-9
    assert on.summary["static_clearance_kept"] is True and on.summary["safety_kept"] is True


@pytest.mark.parametrize("jerk_limited", [True, False])
@pytest.mark.parametrize("before_arrival_s, past_m, aside_m",
                         [(0.0, 0.05, 0.02), (1.0, 0.08, 0.0), (0.0, 0.0, -0.04), (0.0, 0.3, -0.3)])
def test_goal_overshot_is_reapproached_forward(before_arrival_s, past_m, aside_m, jerk_limited):
    """A measured pose that jumps past (or beside) the goal near the end, as a localisation
    correction would: the robot brakes, turns on the spot and drives forward onto the goal,
    never backing up, within the wheel limits (second differences of the commands, checked
    here), at rest within 1 cm of the goal."""
    sc = load_scenario(DATA / "paper_experiment1.json")
    path = exact_shortest_path(sc).path_m
    ctrl = AvoidanceController(sc, path, jerk_limited=jerk_limited)
    r = sc.robot
    Ts, D = r.sample_time_s, r.wheel_base_m
    goal = np.asarray(sc.goal_m, dtype=float)
    heading = math.atan2(*(goal - path[-2])[::-1])
    jump = goal + past_m * np.array([math.cos(heading), math.sin(heading)]) \
        + aside_m * np.array([-math.sin(heading), math.cos(heading)])
    pose, jumped, cmds = ctrl.start_pose, False, [(0.0, 0.0)]
    for k in range(3000):
        t = k * Ts
        if not jumped and t >= ctrl.plan.t_end - before_arrival_s:
            pose, jumped, k_jump = np.array([jump[0], jump[1], pose[2]]), True, len(cmds)
        cmd = ctrl.step(t, pose)
        if cmd.done:
            break
        cmds.append((cmd.v_right_mps, cmd.v_left_mps))
        pose = arc_step(pose, cmd.v_right_mps, cmd.v_left_mps, Ts, D)
    else:
        pytest.fail("the controller never stopped")
    assert jumped
    w = np.array(cmds + [(0.0, 0.0)])  # the run ends at rest
    assert np.all(w[k_jump:].sum(axis=1) >= -1e-12)  # body speed never negative: no backing up
    assert math.hypot(*(pose[:2] - goal)) <= 0.01
    tol = 1 + 1e-9
    assert np.max(np.abs(w)) <= r.max_wheel_speed_mps * tol
    assert np.max(np.abs(np.diff(w, axis=0))) <= r.max_wheel_accel_mps2 * Ts * tol
    if jerk_limited:
        assert np.max(np.abs(np.diff(w, 2, axis=0))) <= r.max_wheel_jerk_mps3 * Ts * Ts * tol


def _open_room_controller():
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "open", "bounds": {"x": [-1, 11], "y": [-3, 3]}, "start": [0.0, 0.0],
                             "goal": [10.0, 0.0], "obstacles": []})
    path = np.column_stack([np.linspace(0.0, 10.0, 50), np.zeros(50)])
    return sc, AvoidanceController(sc, path, strategy="auto")


def test_executed_clearance_of_a_straight_run_is_the_closed_form():
    """A straight run at 0.3 m/s along y = 0 from the origin: its closest approach to a fixed
    and to a crossing obstacle, by the test's own closed form, less the contact excess."""
    from toolkit.avoid.types import Observation
    from toolkit.motion import arcs_from_commands

    sc, ctrl = _open_room_controller()
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    n = int(round(10.0 / Ts))
    arcs = arcs_from_commands(np.zeros(3), [0.3] * n, [0.3] * n, Ts, D)
    fixed = Observation(0.0, np.array([[1.5, 0.4]]), np.zeros((1, 2)), np.array([0.2]), (), np.array([0.05]))
    assert abs(ctrl.executed_clearance(arcs, fixed, 0.0, 10.0) - (0.4 - 0.05)) < 1e-9
    # crossing: obstacle (3, -1) + (0, 0.2) t; relative position r(t) = (0.3 t - 3, 1 - 0.2 t)
    crossing = Observation(0.0, np.array([[3.0, -1.0]]), np.array([[0.0, 0.2]]), np.array([0.2]))
    t_star = (0.9 + 0.2) / (0.09 + 0.04)
    want = math.hypot(0.3 * t_star - 3.0, 1.0 - 0.2 * t_star)
    assert abs(ctrl.executed_clearance(arcs, crossing, 0.0, 10.0) - want) < 1e-9
    # the motion starting at t1 = 2 s, the obstacle observed then at (3, -0.6) with the same
    # velocity: r(t) = (0.3 t - 3, 0.6 - 0.2 t) in the motion's own time t
    later = Observation(2.0, np.array([[3.0, -0.6]]), np.array([[0.0, 0.2]]), np.array([0.2]))
    t_late = (0.9 + 0.12) / (0.09 + 0.04)
    want_late = math.hypot(0.3 * t_late - 3.0, 0.6 - 0.2 * t_late)
    assert abs(ctrl.executed_clearance(arcs, later, 2.0, 10.0) - want_late) < 1e-9


def test_an_option_whose_executed_motion_comes_within_n_is_only_a_best_effort(monkeypatch):
    """The plan keeps N, but the motion the controller would execute on it (here replaced by a
    straight run passing 0.4 m from a fixed obstacle, N = 0.75 m) does not: the option stops
    being feasible, stays usable, and reports the executed distance."""
    from toolkit.avoid.types import Observation, Option
    from toolkit.motion import arcs_from_commands

    sc, ctrl = _open_room_controller()
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    n = int(round(10.0 / Ts))
    arcs = arcs_from_commands(np.zeros(3), [0.3] * n, [0.3] * n, Ts, D)
    monkeypatch.setattr(ctrl, "predict_executed", lambda *a, **k: arcs)
    obs = Observation(0.0, np.array([[1.5, 0.4]]), np.zeros((1, 2)), np.array([0.2]))
    opt = Option("replan", True, plan=ctrl.plan, usable=True, time_loss_s=0.0, predicted_min_distance_m=1.2)
    assert ctrl.safety_m == 0.75
    assert not ctrl._executed_ok(opt, 0.0, np.zeros(3), (0.0, 0.0), obs)
    assert not opt.feasible and opt.usable
    assert abs(opt.predicted_min_distance_m - 0.4) < 1e-9
    assert "executed motion" in opt.reason and ctrl.rejected_moving == 1
    # far enough: kept
    far = Observation(0.0, np.array([[1.5, 0.9]]), np.zeros((1, 2)), np.array([0.2]))
    ok = Option("replan", True, plan=ctrl.plan, usable=True, time_loss_s=0.0, predicted_min_distance_m=1.2)
    assert ctrl._executed_ok(ok, 0.0, np.zeros(3), (0.0, 0.0), far) and ok.feasible


def test_a_best_effort_is_judged_and_reported_at_its_executed_distance(monkeypatch):
    """A feasible option demoted by its executed motion, and a best effort whose plan passes
    0.7 m: the best effort's executed motion (a straight run along y = 0) passes 0.1 m from a
    fixed obstacle at (1.5, 0.1), no better than the current plan's 0.3 m, so it is not adopted
    as a best effort predicted at 0.7 m; with its executed motion at y = -0.5 (0.6 m) it is,
    at 0.6 m."""
    import dataclasses

    from toolkit.avoid import controller as controller_mod
    from toolkit.avoid.types import Observation, Option
    from toolkit.motion import arcs_from_commands

    sc, ctrl = _open_room_controller()
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    n = int(round(10.0 / Ts))
    on_axis = arcs_from_commands(np.zeros(3), [0.3] * n, [0.3] * n, Ts, D)
    aside = arcs_from_commands(np.array([0.0, -0.5, 0.0]), [0.3] * n, [0.3] * n, Ts, D)
    obs = Observation(0.0, np.array([[1.5, 0.1]]), np.zeros((1, 2)), np.array([0.2]))
    ctrl.poses = [np.zeros(3)]
    for b_arcs, want in ((on_axis, None), (aside, 0.6)):
        plan_b = dataclasses.replace(ctrl.plan)
        monkeypatch.setattr(ctrl, "predict_executed",
                            lambda plan, *a, _b=plan_b, _arcs=b_arcs: _arcs if plan is _b else on_axis)
        a = Option("replan", True, plan=ctrl.plan, usable=True, time_loss_s=0.0, predicted_min_distance_m=1.2)
        b = Option("speed_up", False, plan=plan_b, usable=True, time_loss_s=1.0, predicted_min_distance_m=0.7,
                   reason="plan at 0.7 m")
        monkeypatch.setattr(controller_mod, "decide", lambda *args, _o=(a, [a, b]), **kw: _o)
        ctrl._trigger(0.0, obs, np.zeros(3), (0.0, 0.0), np.array([0.3]), np.array([1.0]), 0)
        ev = ctrl.events[-1]
        if want is None:
            assert ev["action"] == "none"
        else:
            assert ev["action"] == "speed_up" and ev["best_effort"]
            assert abs(ev["new_predicted_min_distance_m"] - want) < 1e-9


def test_the_executed_check_stops_shortly_after_the_arrival():
    """A 2 m run that arrives and rests at the goal: an obstacle walking onto the goal 4 s after
    the arrival is 1 m away (> N) 2 s after it, and the run ends at the arrival: the plan stays
    feasible (held at the goal for the whole verification span it would come within N)."""
    from toolkit.avoid.types import Observation, Option
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "open", "bounds": {"x": [-1, 5], "y": [-3, 3]}, "start": [0.0, 0.0],
                             "goal": [2.0, 0.0], "obstacles": []})
    ctrl = AvoidanceController(sc, np.column_stack([np.linspace(0.0, 2.0, 20), np.zeros(20)]), strategy="auto")
    arcs = ctrl.predict_executed(ctrl.plan, 0.0, ctrl.start_pose, (0.0, 0.0), ctrl.acc)
    t_arrive = len(arcs.v_mps) * sc.robot.sample_time_s
    assert t_arrive + 2.0 < ctrl.ctx.verify_s  # the case: the span would reach past the settling
    t_reach = t_arrive + 4.0
    obs = Observation(0.0, np.array([[2.0 + 0.5 * t_reach, 0.0]]), np.array([[-0.5, 0.0]]), np.array([0.2]))
    opt = Option("replan", True, plan=ctrl.plan, usable=True, time_loss_s=0.0, predicted_min_distance_m=1.0)
    assert ctrl._executed_ok(opt, 0.0, ctrl.start_pose, (0.0, 0.0), obs) and opt.feasible
    # the check does look up to then: the same obstacle reaching the goal 1 s after the arrival demotes it
    early = Observation(0.0, np.array([[2.0 + 0.5 * (t_reach - 3.0), 0.0]]), np.array([[-0.5, 0.0]]), np.array([0.2]))
    opt2 = Option("replan", True, plan=ctrl.plan, usable=True, time_loss_s=0.0, predicted_min_distance_m=1.0)
    assert not ctrl._executed_ok(opt2, 0.0, ctrl.start_pose, (0.0, 0.0), early) and not opt2.feasible


def test_a_best_effort_lowered_to_its_executed_distance_survives_a_spent_budget(monkeypatch):
    """The only option, a best effort whose plan passes 0.7 m but whose executed motion (a
    straight run along y = -0.5) passes 0.6 m from a fixed obstacle at (1.5, 0.1): with the
    decision budget spent it is still adopted, at 0.6 m (choosing again needs no new prediction)."""
    import dataclasses

    from toolkit.avoid import controller as controller_mod
    from toolkit.avoid.types import Observation, Option
    from toolkit.motion import arcs_from_commands

    sc, ctrl = _open_room_controller()
    Ts, D = sc.robot.sample_time_s, sc.robot.wheel_base_m
    n = int(round(10.0 / Ts))
    aside = arcs_from_commands(np.array([0.0, -0.5, 0.0]), [0.3] * n, [0.3] * n, Ts, D)
    monkeypatch.setattr(ctrl, "predict_executed", lambda *a, **k: aside)
    obs = Observation(0.0, np.array([[1.5, 0.1]]), np.zeros((1, 2)), np.array([0.2]))
    b = Option("speed_up", False, plan=dataclasses.replace(ctrl.plan), usable=True, time_loss_s=1.0,
               predicted_min_distance_m=0.7, reason="plan at 0.7 m")
    monkeypatch.setattr(controller_mod, "decide", lambda *args, **kw: (b, [b]))
    ctrl.poses = [np.zeros(3)]
    ctrl.ctx.deadline_s = -math.inf  # spent
    ctrl._trigger(0.0, obs, np.zeros(3), (0.0, 0.0), np.array([0.3]), np.array([1.0]), 0)
    ev = ctrl.events[-1]
    assert ev["action"] == "speed_up" and ev["best_effort"]
    assert abs(ev["new_predicted_min_distance_m"] - 0.6) < 1e-9


def test_trigger_episodes_run_from_a_trigger_to_the_plan_that_keeps_n():
    """Episodes on a hand-made event list: returns and improvements do not count, a best effort
    or no action continues an episode, a long gap or the run's end leaves it unresolved."""
    from types import SimpleNamespace

    from toolkit.avoid.study import step_timing, trigger_episodes

    opts = [{"action": "replan"}]
    events = [
        {"t_s": 1.0, "options": opts, "action": "none"},
        {"t_s": 1.2, "options": opts, "action": "replan"},  # resolves samples 5-6
        {"t_s": 2.0, "options": opts, "action": "replan", "trigger": "improve"},  # not a trigger decision
        {"t_s": 3.0, "options": opts, "action": "replan", "best_effort": True},
        {"t_s": 5.0, "options": opts, "action": "none"},  # 2 s later: sample 15 left unresolved
        {"t_s": 5.4, "options": opts, "action": "slow_down"},  # resolves samples 25-27
        {"t_s": 8.0, "action": "none"},  # the monitor waiting: no decision
        {"t_s": 9.0, "options": opts, "action": "none"},  # unresolved at the run's end
    ]
    assert trigger_episodes(events, 0.2) == [([5, 6], True), ([15], False), ([25, 27], True), ([45], False)]
    cpu = [0.001 * k for k in range(50)]
    run = SimpleNamespace(step_time_s=tuple(cpu), step_cpu_s=tuple(cpu))
    t = step_timing(run, events, 0.2)
    assert t["episode_samples"] == [2, 3]
    assert t["episode_cpu_s"] == pytest.approx([0.005 + 0.006, 0.025 + 0.027])
    assert t["episodes_unresolved"] == 2


def test_an_episode_of_longer_retries_is_one_episode_with_its_settings_gap():
    """With retry_s = 0.6 the back-off reaches 3 x 0.6 = 1.8 s: three decisions 1.8 s apart
    are one episode (19 samples), not two unresolved ones and a one-sample episode."""
    from toolkit.avoid.study import episode_gap_s, trigger_episodes
    from toolkit.avoid.types import AvoidanceSettings

    opts = [{"action": "replan"}]
    events = [{"t_s": 1.0, "options": opts, "action": "none"},
              {"t_s": 2.8, "options": opts, "action": "none"},
              {"t_s": 4.6, "options": opts, "action": "replan"}]
    gap = episode_gap_s(AvoidanceSettings(retry_s=0.6), 0.2)
    assert gap == pytest.approx(2.0)
    assert trigger_episodes(events, 0.2, gap) == [([5, 14, 23], True)]
    assert episode_gap_s(AvoidanceSettings(), 0.2) == pytest.approx(1.4)  # the default gap


def test_the_run_json_records_evade_early(lane_scene):
    """docs/formats.md names ``settings.evade_early``: the run's JSON must carry it."""
    import numpy as np

    from toolkit.avoid.simulator import run_avoidance

    sc, _ = lane_scene
    path = np.column_stack([np.linspace(0.5, 7.5, 50), np.full(50, 2.0)])
    for early in (True, False):
        run = run_avoidance(sc, path, strategy="none", decision_budget_s=0.1, evade_early=early)
        assert run.summary["settings"]["evade_early"] is early
