import json
import os
import subprocess
import sys

import pytest

from toolkit.cli import main

ONE = {"name": "one", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5], "clearance": 0.1,
       "obstacles": [{"center": [5, 5], "radius": 1.0}]}


def run_cli(*args):
    """Run the installed console script as a user would."""
    exe = os.path.join(os.path.dirname(sys.executable), "path-toolkit")
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=120)


def test_plan_writes_contract_json(write_json, tmp_path):
    (tmp_path / "res").mkdir()
    out = tmp_path / "res" / "plan.json"
    png = tmp_path / "plan.png"
    code = main(["plan", str(write_json(ONE)), "--algorithm", "pso", "--seed", "1", "--pop", "20", "--iters", "30",
                 "--out", str(out), "--plot", str(png)])
    assert code == 0
    d = json.loads(out.read_text())
    assert d["scenario"] == "one" and d["algorithm"] == "pso" and d["seed"] == 1
    assert d["pop_size"] == 20 and d["max_iter"] == 30 and d["valid"] is True
    assert len(d["path_m"]) >= 200 and d["evaluations"] == 20 * 31
    assert png.stat().st_size > 1000


def test_plan_exit_1_when_no_valid_path(write_json, tmp_path, capsys):
    # a wall of circles across the room: no path exists, the result is still written
    wall = dict(ONE, obstacles=[{"center": [5, y], "radius": 0.8} for y in range(0, 11)])
    out = tmp_path / "plan.json"
    code = main(["plan", str(write_json(wall)), "--algorithm", "pso", "--pop", "10", "--iters", "5", "--out", str(out)])
    assert code == 1
    assert "no collision-free path" in capsys.readouterr().err
    assert json.loads(out.read_text())["valid"] is False


@pytest.mark.parametrize("mutate,needle", [
    (lambda d: d.update(start=[5, 5.5]), "start: lies inside obstacles[0]"),
    (lambda d: d.update(colour="red"), "colour: unknown key"),
    (lambda d: d["obstacles"][0].update(radius=0), "obstacles[0].radius: must be > 0"),
    (lambda d: d.update(robot={"max_wheel_speed": -1}), "robot.max_wheel_speed: must be > 0"),
])
def test_bad_scenario_exit_2_one_line_no_traceback(write_json, mutate, needle):
    d = json.loads(json.dumps(ONE))
    mutate(d)
    r = run_cli("plan", write_json(d))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_usage_errors_exit_2(write_json, tmp_path, capsys):
    p = write_json(ONE)
    assert main(["plan", str(p), "--algorithm", "sa"]) == 2
    assert main(["plan", str(p), "--pop", "0"]) == 2
    assert main(["plan", str(tmp_path / "missing.json")]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["plan", str(bad)]) == 2
    assert main(["frobnicate"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 5 and all("Traceback" not in e for e in err)


def test_help_is_cheap_and_lists_commands():
    r = run_cli("--help")
    assert r.returncode == 0
    for cmd in ("plan", "exact", "profile", "avoid", "study", "demo"):
        assert cmd in r.stdout
    # plan must not pay for the heavy packages
    code = ("import sys, toolkit.cli, toolkit.planning, toolkit.optimizers.hgamcpso; "
            "print(sorted(m for m in ('toppra','cvxpy','casadi','ruckig') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip()
    assert out == "[]"


def test_exact_command(write_json, tmp_path):
    out = tmp_path / "exact.json"
    assert main(["exact", str(write_json(ONE)), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    d_c, r = 4.0, 1.1
    closed = 2 * (d_c**2 - r**2) ** 0.5 + r * (3.141592653589793 - 2 * __import__("math").acos(r / d_c))
    assert d["length_m"] == pytest.approx(closed, rel=1e-9) and len(d["path_m"]) >= 200
    wall = dict(ONE, obstacles=[{"center": [5, y], "radius": 0.8} for y in range(0, 11)])
    out2 = tmp_path / "exact2.json"
    assert main(["exact", str(write_json(wall, "wall.json")), "--out", str(out2)]) == 1
    assert json.loads(out2.read_text())["valid"] is False


PROFILE_HEADER = "t_s,x_m,y_m,theta_rad,v_mps,omega_radps,v_right_mps,v_left_mps,w_right_radps,w_left_radps"


@pytest.mark.parametrize("method", ["toppra", "ruckig"])
def test_profile_from_plan_result(write_json, tmp_path, method):
    scen = write_json(ONE)
    res = tmp_path / "plan.json"
    assert main(["plan", str(scen), "--algorithm", "pso", "--pop", "20", "--iters", "30", "--refine",
                 "--out", str(res)]) == 0
    csv_path = tmp_path / f"{method}.csv"
    png = tmp_path / f"{method}.png"
    assert main(["profile", str(scen), "--from", str(res), "--method", method, "--csv", str(csv_path),
                 "--plot", str(png)]) == 0
    lines = csv_path.read_text().splitlines()
    assert lines[0] == PROFILE_HEADER and len(lines) > 20
    import numpy as np

    rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
    assert np.allclose(np.diff(rows[:, 0]), 0.2)
    assert np.abs(rows[:, 6:8]).max() <= 0.5 + 1e-9  # default wheel speed limit
    assert np.hypot(rows[-1, 1] - 9, rows[-1, 2] - 5) < 1e-3  # ends at the goal (arc-tracking drift < 1 mm)
    assert png.stat().st_size > 1000


def test_profile_bad_inputs_exit_2(write_json, tmp_path):
    scen = write_json(ONE)
    assert main(["profile", str(scen), "--from", str(tmp_path / "none.json"), "--csv", str(tmp_path / "a.csv")]) == 2
    through = tmp_path / "through.json"
    through.write_text(json.dumps({"path_m": [[1, 5], [9, 5]]}))  # straight through the obstacle
    assert main(["profile", str(scen), "--from", str(through), "--csv", str(tmp_path / "b.csv")]) == 2
    assert not (tmp_path / "b.csv").exists()
    for bad in ({"max_wheel_accel": 0}, {"sample_time": -0.2}):
        r = run_cli("profile", write_json(dict(ONE, robot=bad), "bad.json"), "--csv", tmp_path / "c.csv")
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "robot." in r.stderr


def test_demo_runs_the_pipeline(tmp_path):
    out = tmp_path / "demo"
    r = run_cli("demo", "--out", out)
    assert r.returncode == 0, r.stderr
    for name in ("paths.png", "convergence.png", "runs.csv", "exact.json", "profile_toppra.csv", "wheels_toppra.png",
                 "plan_hgamcpso.json", "avoid_auto.csv", "avoid_rescale.json", "avoid_replan.png",
                 "map_exact.json", "map_plan.json", "map_paths.png", "map_profile_toppra.csv"):
        assert (out / name).stat().st_size > 100, name
    assert "map scene office" in r.stdout and "certified" in r.stdout.split("map scene office")[1]
    map_plan = json.loads((out / "map_plan.json").read_text())
    assert map_plan["refined"]["valid"] is True
    assert "exact optimum" in r.stdout and "hgamcpso" in r.stdout
    assert (out / "profile_toppra.csv").read_text().splitlines()[0] == PROFILE_HEADER

    records = [json.loads((out / f).read_text()) for f in ("exact.json", "plan_hgamcpso.json", "avoid_auto.json")]
    assert len({d["scenario_sha256"] for d in records[:2]}) == 1 and all("toolkit_version" in d for d in records)
    assert records[2]["options"]["strategy"] == "auto"


def test_avoid_experiment2_and_head_on_breach(tmp_path, write_json):
    exp2 = "data/paper_experiment2.json"
    ex = tmp_path / "exact.json"
    assert main(["exact", exp2, "--out", str(ex)]) == 0
    out, csv_path = tmp_path / "avoid.json", tmp_path / "avoid.csv"
    assert main(["avoid", exp2, "--from", str(ex), "--strategy", "rescale", "--out", str(out),
                 "--csv", str(csv_path)]) == 0
    s = json.loads(out.read_text())
    for key in ("strategy", "events", "min_distance_m", "safety_kept", "duration_s", "nominal_duration_s"):
        assert key in s
    assert s["strategy"] == "rescale" and s["safety_kept"] is True and s["min_distance_m"] >= 0.75
    assert s["events"] and all(e["action"] in ("speed_up", "slow_down", "replan", "none") for e in s["events"])
    assert csv_path.read_text().splitlines()[0] == PROFILE_HEADER
    # a corridor 1 m wide and an obstacle twice the robot's top speed coming head-on: no
    # strategy keeps N = 0.75 m; the run says so and exits 1, results still written
    corridor = {"name": "corridor", "bounds": {"x": [0, 12], "y": [4.5, 5.5]}, "start": [1, 5], "goal": [11, 5],
                "obstacles": [], "moving_obstacles": [{"center": [11.5, 5], "radius": 0.2, "speed": 1.0,
                                                       "heading": 3.14159265}]}
    out2 = tmp_path / "breach.json"
    r = run_cli("avoid", write_json(corridor, "corridor.json"), "--out", out2)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "breached" in r.stderr and "Traceback" not in r.stderr
    s2 = json.loads(out2.read_text())
    assert s2["safety_kept"] is False and s2["min_distance_m"] < 0.75


def test_avoid_evades_unless_told_not_to(tmp_path):
    # a slow obstacle head-on where the shortest path hugs a static obstacle (tests/test_evade.py)
    from toolkit.scenario import MovingObstacle, load_scenario, save_scenario

    sc = load_scenario("data/paper_experiment1.json").with_changes(moving_obstacles=(
        MovingObstacle(radius_m=0.1249, center_m=(7.9647, 1.5856), speed_mps=0.2374, heading_rad=2.4835),))
    scen = tmp_path / "head_on.json"
    save_scenario(sc, scen)
    ex = tmp_path / "exact.json"
    assert main(["exact", str(scen), "--out", str(ex)]) == 0
    out = tmp_path / "evade.json"
    r = run_cli("avoid", scen, "--from", ex, "--out", out)
    assert r.returncode == 0, r.stdout + r.stderr
    s = json.loads(out.read_text())
    assert s["safety_kept"] and s["evasive_manoeuvres"] >= 1 and "(evade)" in r.stdout
    r = run_cli("avoid", scen, "--from", ex, "--no-evade", "--out", out)
    assert r.returncode == 1 and "breached" in r.stderr and "Traceback" not in r.stderr
    s = json.loads(out.read_text())
    assert not s["safety_kept"] and s["evasive_manoeuvres"] == 0 and s["settings"]["evade"] is False


def test_avoid_from_a_result_names_avoid_in_its_errors(write_json, tmp_path):
    sc = dict(ONE, moving_obstacles=[{"center": [5, 9], "radius": 0.2, "speed": 0.3, "heading": -1.5708}])
    forged = write_json({"path_m": [[1, 5], [9, 5]]}, "forged.json")  # straight through the obstacle
    r = run_cli("avoid", write_json(sc, "mov.json"), "--from", forged, "--out", tmp_path / "a.json")
    assert r.returncode == 2 and r.stderr.startswith("path-toolkit avoid: "), r.stderr
    assert "path_m is not a valid path" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_run_stopped_before_the_goal_is_not_called_a_breach():
    from types import SimpleNamespace

    from toolkit.cli import avoid_problems

    ok = SimpleNamespace(ok=True, reasons=[])
    base = {"safety_kept": False, "breach_m": 0.0, "contact": False, "goal_reached": False,
            "static_clearance_kept": True, "min_static_clearance_m": 0.1, "reasons": ["run stopped at t = 9.0 s"]}
    (msg,) = avoid_problems(base, ok)
    assert msg.startswith("the run stopped before reaching the goal") and "breached" not in msg
    (msg,) = avoid_problems(dict(base, breach_m=0.2), ok)
    assert "breached" in msg and "N short by 0.200 m" in msg
