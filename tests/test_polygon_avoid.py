"""Avoidance among polygons: the window NLP keeps clear of them (its chains of discs), so the
run reaches the goal; the executed motion is checked here (exact arcs of the CSV's wheel
speeds, shapely distances to the polygons read from the scenario file: executed_check)."""
import sys
from pathlib import Path

import numpy as np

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
    csv = tmp_path / "run.csv"
    write_profile_csv(run.profile, csv)
    cols = read_csv(csv)
    pts = executed_samples(cols, sc.robot.wheel_base_m)
    assert np.hypot(*(pts[-1] - goal)) <= 0.011  # the motion checked is the one that arrived
    # the continuous motion keeps the clearance from every polygon and circle (a sampled
    # minimum d bounds the continuous one from below by d - STEP_M / 2)
    assert independent_clearance(pts, f) - STEP_M / 2 >= 0.0
