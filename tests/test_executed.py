"""Profiles are certified on what the robot executes: the exact arcs of the CSV's wheel speeds.

The check here is independent of the toolkit's geometry: the CSV's wheel columns are
integrated in closed form in the test, the motion is sampled densely, and distances to the
obstacle centres are plain numpy.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from profile_scenes import wrap_scene

from toolkit.exact import exact_shortest_path
from toolkit.export import read_profile_csv, write_profile_csv
from toolkit.profile import make_profile
from toolkit.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
CLUTTERED = ROOT / "data" / "cluttered_28.json"


def executed_samples(csv_path, wheel_base_m, per_interval=200):
    """Dense samples of the motion the CSV's constant wheel speeds drive (closed form)."""
    a = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
    t, x, y, th, vr, vl = a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 6], a[:, 7]
    px, py, ph = x[0], y[0], th[0]
    out = [(px, py)]
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        v, w = 0.5 * (vr[k] + vl[k]), (vr[k] - vl[k]) / wheel_base_m
        tau = np.linspace(0.0, dt, per_interval + 1)[1:]
        if abs(w) < 1e-12:
            xs, ys = px + v * tau * np.cos(ph), py + v * tau * np.sin(ph)
        else:
            xs = px + v / w * (np.sin(ph + w * tau) - np.sin(ph))
            ys = py - v / w * (np.cos(ph + w * tau) - np.cos(ph))
        out.extend(zip(xs, ys))
        px, py, ph = xs[-1], ys[-1], ph + w * dt
    return np.array(out), (vr[-1], vl[-1])


def independent_check(csv_path, scene_json):
    """(min clearance to any inflated obstacle, final distance to the goal, final wheel speeds)."""
    pts, last = executed_samples(csv_path, scene_json["robot"]["wheel_base"])
    c = np.array([o["center"] for o in scene_json["obstacles"]], float).reshape(-1, 2)
    r = np.array([o["radius"] for o in scene_json["obstacles"]], float) + scene_json.get("clearance", 0.0)
    d = np.sqrt(((pts[:, None, :] - c[None]) ** 2).sum(-1)) - r[None] if len(c) else np.full(1, np.inf)
    (x0, x1), (y0, y1) = scene_json["bounds"]["x"], scene_json["bounds"]["y"]
    inside = np.all((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))
    return float(d.min()), float(np.hypot(*(pts[-1] - np.array(scene_json["goal"])))), last, bool(inside)


def _scene_json(ts):
    d = json.loads(CLUTTERED.read_text())
    d["robot"] = dict(d["robot"], sample_time=ts)
    return d


@pytest.fixture(scope="module")
def cluttered_path():
    return exact_shortest_path(load_scenario(CLUTTERED)).path_m


def _wrap_json(ts):
    sc, _ = wrap_scene()
    return {"bounds": {"x": [0, 4], "y": [0, 3]}, "start": [0.2, 1.0], "goal": [3.8, 1.0], "clearance": 0.05,
            "obstacles": [{"center": [2.0, 1.2], "radius": 0.5}],
            "robot": {"wheel_base": sc.robot.wheel_base_m, "sample_time": ts}}


@pytest.mark.parametrize("ts", [0.2, 0.5, 1.0])
@pytest.mark.parametrize("method", ["toppra", "ruckig", "polyfit"])
def test_every_profile_labelled_ok_keeps_clearance_and_reaches_goal(tmp_path, cluttered_path, ts, method):
    scene = _scene_json(ts)
    f = tmp_path / "s.json"
    f.write_text(json.dumps(scene))
    sc = load_scenario(f)
    opts = {"form": "parametric"} if method == "polyfit" else {}
    prof, chk, info = make_profile(cluttered_path, sc, method, **opts)
    csv = tmp_path / "p.csv"
    write_profile_csv(prof, csv)
    clear, goal_err, last, inside = independent_check(csv, scene)
    if chk.ok:
        assert clear >= -1e-7 and inside, (clear, info["retiming"] if "retiming" in info else None)
        assert goal_err <= 0.01 and last == (0.0, 0.0)
        assert chk.executed_min_clearance_m <= clear + 1e-7  # the certificate is exact, sampling can only miss
    else:
        assert chk.reasons
    if method in ("toppra", "ruckig"):
        assert chk.ok, chk.reasons  # the common sample times are fixed by re-timing, not only refused


@pytest.mark.parametrize("ts", [0.5, 1.0, 5.0])
def test_wrap_scene_profiles(tmp_path, ts):
    scene = _wrap_json(ts)
    f = tmp_path / "s.json"
    f.write_text(json.dumps(scene))
    sc = load_scenario(f)
    _, path = wrap_scene()
    for method in ("toppra", "ruckig"):
        prof, chk, info = make_profile(path, sc, method)
        csv = tmp_path / f"{method}.csv"
        write_profile_csv(prof, csv)
        clear, goal_err, last, inside = independent_check(csv, scene)
        if chk.ok:
            assert clear >= -1e-7 and goal_err <= 0.01 and inside and last == (0.0, 0.0)
        else:
            limits = any("exceeds" in r for r in chk.reasons)  # refused for the wheel limits instead
            assert limits or clear < 0 or goal_err > 0.01 or not inside, "refused a safe profile"
            assert limits or any("executed motion" in r for r in chk.reasons)


def test_executed_certificate_reported(tmp_path, cluttered_path):
    sc = load_scenario(CLUTTERED)
    prof, chk, info = make_profile(cluttered_path, sc, "toppra")
    ex = info["executed"]
    assert ex["valid"] and chk.executed_valid
    assert ex["min_clearance_m"] == pytest.approx(chk.executed_min_clearance_m)
    assert 0 <= ex["goal_error_m"] <= 0.01
    json.dumps(chk.to_dict(), allow_nan=False)


def _cli(*args, cwd):
    import os

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "toolkit.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_cli_audit_reproduction(tmp_path):
    """The audit's case: Ts = 1 s is re-timed and safe (exit 0), Ts = 5 s is refused (exit 1)."""
    for ts in (1.0, 5.0):
        scene = _scene_json(ts)
        f = tmp_path / f"s{ts}.json"
        f.write_text(json.dumps(scene))
        r = _cli("exact", str(f), "--out", "ex.json", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        r = _cli("profile", str(f), "--from", "ex.json", "--csv", f"p{ts}.csv", cwd=tmp_path)
        assert "executed motion" in r.stdout
        clear, goal_err, last, inside = independent_check(tmp_path / f"p{ts}.csv", scene)
        safe = clear >= -1e-7 and goal_err <= 0.01 and inside
        if ts == 1.0:
            assert r.returncode == 0 and safe, r.stderr
        else:
            assert r.returncode == 1 and not safe
            assert "executed motion" in r.stderr and "Traceback" not in r.stderr


def test_absurd_sample_time_is_refused_up_front(tmp_path, cluttered_path):
    from toolkit.errors import InputError

    # Far too small to load at all: the scenario refuses it (its lower bound on the rows).
    scene = _scene_json(1e-9)
    f = tmp_path / "s.json"
    f.write_text(json.dumps(scene))
    with pytest.raises(InputError, match=r"robot\.sample_time.*rows"):
        load_scenario(f)
    # Small enough to load, too small to profile the actual path: make_profile refuses it.
    g = tmp_path / "g.json"
    g.write_text(json.dumps(_scene_json(1e-6)))
    sc = load_scenario(g)
    for method in ("toppra", "ruckig", "polyfit"):
        with pytest.raises(InputError, match=r"robot\.sample_time.*rows"):
            make_profile(cluttered_path, sc, method)
    r = _cli("exact", str(f), "--out", "ex.json", cwd=tmp_path)
    r = _cli("profile", str(f), "--from", "ex.json", "--csv", "p.csv", cwd=tmp_path)
    assert r.returncode == 2 and "sample_time" in r.stderr and "rows" in r.stderr
    assert not (tmp_path / "p.csv").exists()


# ----------------------------------------------------------------------------- 1 cm scenes (audit, misc)


def _tiny_scenes(n, seed):
    from toolkit.scenario import scenario_from_dict

    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        size = float(rng.choice([0.01, 0.02]))
        obs = [{"center": [float(x) for x in rng.uniform(0.3 * size, 0.7 * size, 2)],
                "radius": float(rng.uniform(0.05, 0.2) * size)} for _ in range(int(rng.integers(0, 4)))]
        d = {"bounds": {"x": [0, size], "y": [0, size]}, "start": [0.05 * size, 0.05 * size],
             "goal": [0.95 * size, float(rng.uniform(0.05, 0.95)) * size], "obstacles": obs,
             "clearance": float(rng.choice([0.0, 0.02 * size])), "robot": {"sample_time": float(rng.choice([0.2, 0.05]))}}
        try:
            sc = scenario_from_dict(d)
            out.append((d, sc, exact_shortest_path(sc).path_m))
        except ValueError:  # start or goal inside an obstacle, or no way through
            continue
    return out


def _limits_hold_on_csv(csv, robot):
    a = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
    vr, vl = a[:, 6], a[:, 7]
    ts = robot.sample_time_s
    acc = np.concatenate([np.diff(np.r_[0.0, vr]), np.diff(np.r_[0.0, vl])]) / ts
    return (np.abs(np.r_[vr, vl]).max() <= robot.max_wheel_speed_mps * (1 + 1e-9)
            and np.abs(acc).max() <= robot.max_wheel_accel_mps2 * (1 + 1e-9))


def test_one_cm_scenes_never_labelled_ok_beyond_the_limits(tmp_path):
    """1-2 cm scenes: before the smoothing was scaled to the path, toppra broke the wheel
    limits by up to 25x on them; every profile labelled ok must keep them (checked here on
    the CSV), and most must now be ok."""
    from toolkit.errors import ToolkitError

    ok = 0
    for i, (d, sc, path) in enumerate(_tiny_scenes(12, seed=1)):
        try:
            prof, chk, info = make_profile(path, sc, "toppra")
        except ToolkitError:
            continue  # a clear refusal (toppra found no parameterisation)
        csv = tmp_path / f"t{i}.csv"
        write_profile_csv(prof, csv)
        if chk.ok:
            ok += 1
            assert _limits_hold_on_csv(csv, sc.robot), (i, d)
            clear, goal_err, _, inside = independent_check(csv, d | {"robot": {"wheel_base": sc.robot.wheel_base_m}})
            assert clear >= -1e-9 and goal_err <= 0.01 and inside
    assert ok >= 8


def test_path_threading_a_pinch_is_smoothed_and_certified():
    """Two discs 0.1-2 mm apart with the exact path threading the gap: asking the smoothed
    curve for the 2 mm target from both sides made the pushes fight (TimingError); the
    target is now capped by the gap. Checked independently on dense curve samples."""
    from toolkit.scenario import scenario_from_dict
    from toolkit.timing import smooth_path

    d = {"bounds": {"x": [0, 4], "y": [0, 3]}, "start": [0.33531726234231674, 0.5869517782872222],
         "goal": [3.8071321048661715, 2.725366897235354],
         "obstacles": [{"center": [2.0, 1.5], "radius": 0.48108015370030976},
                       {"center": [2.1898627211788795, 2.195434034936013], "radius": 0.2378056554545332},
                       {"center": [2.9233159579649817, 2.4996060565703964], "radius": 0.1287273892695371},
                       {"center": [2.0895145386255587, 2.2624010574509836], "radius": 0.11060593497168436}]}
    sc = scenario_from_dict(d)
    path = exact_shortest_path(sc).path_m
    sm = smooth_path(path, sc)
    pts = sm.curve(np.linspace(0.0, sm.curve.u_end, 200_001))
    c = np.array([o["center"] for o in d["obstacles"]])
    r = np.array([o["radius"] for o in d["obstacles"]])
    gap = np.sqrt(((pts[:, None, :] - c[None]) ** 2).sum(-1)) - r
    assert gap.min() >= -1e-7
    assert np.all(pts >= [0, 0]) and np.all(pts <= [4, 3])
