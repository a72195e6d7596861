"""Avoidance among polygons: the window NLP keeps clear of them (its chains of discs), so the
run reaches the goal; the executed motion is checked here (exact arcs of the CSV's wheel
speeds, shapely distances to the polygons read from the scenario file: executed_check)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from executed_check import STEP_M, executed_samples, independent_clearance, read_csv  # noqa: E402
from polygon_encounter import MOVING_OBSTACLES, PATH_M  # noqa: E402

from toolkit.avoid.simulator import run_avoidance  # noqa: E402
from toolkit import write_profile_csv  # noqa: E402
from toolkit.generate import random_polygon_scenario  # noqa: E402
from toolkit.scenario import load_scenario, save_scenario, scenario_from_dict, scenario_to_dict  # noqa: E402


def test_polygon_encounter_reaches_the_goal_clear_of_the_polygons(tmp_path):
    d = scenario_to_dict(random_polygon_scenario(3, 16))
    d["moving_obstacles"] = MOVING_OBSTACLES
    f = tmp_path / "rp_3_16.json"
    save_scenario(scenario_from_dict(d), f)
    sc = load_scenario(f)
    assert len(sc.polygons) == 16 and len(sc.moving_obstacles) == 3
    # before the chains the robot evaded to a refuge here and never came back (every return
    # cut a polygon): the run stopped at max_duration_s
    run = run_avoidance(sc, np.array(PATH_M), strategy="auto", max_duration_s=90.0)
    s = run.summary
    assert s["goal_reached"], s["reasons"]
    goal = np.array(sc.goal_m)
    pts = executed_samples(read_csv(_csv(run, tmp_path)), sc.robot.wheel_base_m)
    assert np.hypot(*(pts[-1] - goal)) <= 0.011  # the motion checked is the one that arrived
    # the continuous motion keeps the clearance from every polygon and circle (a sampled
    # minimum d bounds the continuous one from below by d - STEP_M / 2)
    assert independent_clearance(pts, f) - STEP_M / 2 >= 0.0


def _polygon_paper_scene(tmp_path, sides=12):
    """paper_experiment1 with each circle replaced by the regular polygon around it (m)."""
    sc0 = load_scenario(Path(__file__).resolve().parent.parent / "data" / "paper_experiment1.json")
    d = scenario_to_dict(sc0)
    polys = []
    for o in sc0.obstacles:
        r = o.radius_m / np.cos(np.pi / sides)
        a = 2 * np.pi * (np.arange(sides) + 0.5) / sides
        polys.append({"vertices": np.column_stack([o.center_m[0] + r * np.cos(a), o.center_m[1] + r * np.sin(a)]).tolist()})
    d.update(obstacles=[], polygons=polys, units="m")
    f = tmp_path / "paper_polygons.json"
    save_scenario(scenario_from_dict(d), f)
    return f


def _timed_samples(profile, wheel_base_m, sub=20):
    """Times and positions at ``sub`` points per sample along the exact arcs of the profile's
    wheel speeds (closed form, from its first pose)."""
    x, y, th = profile.x_m[0], profile.y_m[0], profile.theta_rad[0]
    Ts = float(profile.t_s[1] - profile.t_s[0])
    out_t, out_p = [0.0], [(x, y)]
    for k in range(len(profile.t_s) - 1):
        v = 0.5 * (profile.v_right_mps[k] + profile.v_left_mps[k])
        w = (profile.v_right_mps[k] - profile.v_left_mps[k]) / wheel_base_m
        tau = Ts * np.arange(1, sub + 1) / sub
        chord = v * tau * np.sinc(0.5 * w * tau / np.pi)
        out_t += list(profile.t_s[k] + tau)
        out_p += list(zip(x + chord * np.cos(th + 0.5 * w * tau), y + chord * np.sin(th + 0.5 * w * tau)))
        x, y, th = out_p[-1][0], out_p[-1][1], th + w * Ts
    return np.array(out_t), np.array(out_p)


def test_head_on_among_polygons_evades_and_returns(tmp_path):
    """The head-on encounter of test_evade with the circles as polygons: the robot backs off to
    a refuge and returns (before the chains every return cut a polygon and it never did)."""
    from toolkit.avoid.nominal import nominal_trajectory
    from toolkit.exact import exact_shortest_path
    from toolkit.scenario import MovingObstacle

    head_on = MovingObstacle(radius_m=0.1249, center_m=(7.9647, 1.5856), speed_mps=0.2374, heading_rad=2.4835)
    f = _polygon_paper_scene(tmp_path)
    sc = load_scenario(f).with_changes(moving_obstacles=(head_on,))
    nom = nominal_trajectory(exact_shortest_path(sc).path_m, sc, 0.7)
    run = run_avoidance(sc, nominal=nom, strategy="auto", max_duration_s=90.0)
    s = run.summary
    modes = [e.get("mode") for e in s["events"]]
    assert "evade" in modes and "resume" in modes
    assert s["goal_reached"], s["reasons"]
    t, pts = _timed_samples(run.profile, sc.robot.wheel_base_m)
    assert np.hypot(*(pts[-1] - np.array(sc.goal_m))) <= 0.011
    # N kept on the true obstacle motion; the polygons' clearance kept (sampled every 20th of a
    # sample: <= 5 mm apart at 0.5 m/s, so the continuous minimum is above d - 2.5 mm)
    assert float(np.min(np.hypot(*(pts - head_on.position(t)).T))) >= sc.safety_distance_m
    assert independent_clearance(pts, f) - 0.0025 >= 0.0
    dense = executed_samples(read_csv(_csv(run, tmp_path)), sc.robot.wheel_base_m)
    assert independent_clearance(dense, f) - STEP_M / 2 >= 0.0


def _csv(run, tmp_path):
    path = tmp_path / "run.csv"
    write_profile_csv(run.profile, path)
    return path


def test_window_nlp_keeps_every_node_out_of_the_band_with_few_slots(polygon_corner):
    """Three static slots for a polygon whose chain has dozens of discs: the NLP's window cuts
    the corner (it gains time), enters discs it was not given, and is solved again with them;
    every node of the answer keeps the band (clearance + margin) from the polygon (shapely)."""
    import shapely

    from toolkit.avoid.cover import static_cover
    from toolkit.avoid.replan import DISC_RETRY, ReplanNLP

    sc, nom, square, t, pose, wheels, obs = polygon_corner
    nlp = ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0, n_static=3).prepare()
    res = nlp.solve(nom, obs, t, pose, wheels, 0.78, sc, static_margin_m=0.02, use_previous=False)
    assert res["ok"]
    assert any(s["start"].endswith(DISC_RETRY) for s in res["starts"])  # the first answer entered discs
    band = static_cover(sc, 0.02).band_m
    assert band == pytest.approx(0.1 + 0.02)
    d = shapely.distance(shapely.Polygon(square), shapely.points(res["X"][:, :2]))
    assert float(d.min()) >= band - 1e-6


def test_refused_window_forces_the_chain_discs_it_came_near():
    """A window that drives into a polygon is refused by the certificate, and the chain discs
    where it came within the band are constrained from then on (not a circle index)."""
    from toolkit.avoid.cover import static_cover
    from toolkit.avoid.monitor import observe
    from toolkit.avoid.nominal import nominal_trajectory
    from toolkit.avoid.replan import ReplanNLP, checked_option
    from toolkit.avoid.types import DecisionContext, RobotState
    from toolkit.scenario import MovingObstacle

    square = [[2.0, 1.0], [3.0, 1.0], [3.0, 3.0], [2.0, 3.0]]
    sc = scenario_from_dict({"name": "square", "bounds": {"x": [0, 6], "y": [0, 4]}, "start": [0.5, 0.5],
                             "goal": [5.5, 0.5], "clearance": 0.1,
                             "obstacles": [{"center": [4.5, 3.0], "radius": 0.3}],
                             "polygons": [{"vertices": square}]})
    nom = nominal_trajectory(np.array([[0.5, 0.5], [5.5, 0.5]]), sc, 0.7)[0]
    nlp = ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0).prepare()
    ctx = DecisionContext(scenario=sc, robot=sc.robot, safety_m=0.75, margin_m=0.05, horizon_s=6.0, window_s=8.0,
                          rescale_direction="any", nlp=nlp)
    t = 2.0
    pose = np.array([1.0, 2.0, 0.0])  # heading +x, 1 m left of the square's left edge
    v = 0.3
    U = np.full((nlp.M, 2), v)  # straight on: into the square after about 3.3 s
    res = {"ok": True, "converged": True, "status": "Solve_Succeeded", "U": U, "base": nom,
           "tau_e": t + nlp.M * nlp.Ts, "iterations": 1, "solve_time_s": 0.0}
    far = MovingObstacle(radius_m=0.1, center_m=(5.5, 3.8), speed_mps=0.0, heading_rad=0.0)
    opt = checked_option(res, nom, observe((far,), t, None), t, RobotState(pose=pose, wheels=(v, v)), ctx, 0.0)
    assert not opt.feasible and opt.reason.startswith("window path not certified")
    cover = static_cover(sc, ctx.nlp_static_margin_m)
    rows = sorted(nlp.force_static)
    assert rows and min(rows) >= cover.n_circles  # chain discs, not the circle (index 0)
    # on the square's left and right edges, where the straight line at y = 2 crosses them
    c = cover.centers_m[rows]
    assert np.all((np.abs(c[:, 0] - 2.0) < 1e-12) | (np.abs(c[:, 0] - 3.0) < 1e-12))
    assert np.any(np.abs(c[:, 0] - 2.0) < 1e-12)
    assert np.all(np.abs(c[:, 1] - 2.0) <= cover.band_m + cover.spacing_m)
