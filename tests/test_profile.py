"""Wheel profiles: limits on the sampled CSV arrays, re-integration, CSV contract."""
import dataclasses
import os

import numpy as np
import pytest

from toolkit.errors import InputError
from profile_scenes import paper_like, wrap_scene

from toolkit.export import PROFILE_CSV_HEADER, ProfileCSVError, read_profile_csv, write_profile_csv
from toolkit.profile import PROFILE_COLUMNS, WheelProfile, check_profile, make_profile
from toolkit.scenario import Robot

HEADER = "t_s,x_m,y_m,theta_rad,v_mps,omega_radps,v_right_mps,v_left_mps,w_right_radps,w_left_radps"


@pytest.fixture(scope="module")
def paper():
    return paper_like()


@pytest.fixture(scope="module")
def profiles(paper):
    sc, path = paper
    return {m: make_profile(path, sc, m, **({"form": "parametric"} if m == "polyfit" else {}))
            for m in ("toppra", "ruckig", "polyfit")}


def _read_back(prof, tmp_path, name):
    f = tmp_path / f"{name}.csv"
    write_profile_csv(prof, f)
    return read_profile_csv(f)


@pytest.mark.parametrize("method", ["toppra", "ruckig", "polyfit"])
def test_limits_on_the_sampled_csv(profiles, paper, tmp_path, method):
    sc, _ = paper
    r = sc.robot
    prof, chk, info = profiles[method]
    back = _read_back(prof, tmp_path, method)
    vr, vl = back.v_right_mps, back.v_left_mps
    # checked directly on the CSV arrays, from rest
    assert np.max(np.abs(np.concatenate([vr, vl]))) <= r.max_wheel_speed_mps * (1 + 1e-9)
    acc = np.diff(np.concatenate([[0.0], vr])) / r.sample_time_s, np.diff(np.concatenate([[0.0], vl])) / r.sample_time_s
    assert np.max(np.abs(np.concatenate(acc))) <= r.max_wheel_accel_mps2 * (1 + 1e-9)
    if method == "ruckig":
        jr = np.diff(np.concatenate([[0.0, 0.0], vr]), 2) / r.sample_time_s**2
        jl = np.diff(np.concatenate([[0.0, 0.0], vl]), 2) / r.sample_time_s**2
        assert np.max(np.abs(np.concatenate([jr, jl]))) <= r.max_wheel_jerk_mps3 * (1 + 1e-9)
    c2 = check_profile(back, r, jerk=method == "ruckig", initial_wheel_speeds=(0.0, 0.0))
    assert c2.ok, c2.reasons
    assert c2.speed_violations == 0 and c2.accel_violations == 0
    assert chk.ok and info["timed_path_valid"] if method != "polyfit" else chk.ok


@pytest.mark.parametrize("method", ["toppra", "ruckig", "polyfit"])
def test_reintegration_of_the_csv(profiles, paper, tmp_path, method):
    sc, _ = paper
    prof, chk, info = profiles[method]
    back = _read_back(prof, tmp_path, method)
    c2 = check_profile(back, sc.robot)
    assert c2.reintegration_error_m < 0.01  # target; in fact rounding only
    assert c2.reintegration_error_m < 1e-6
    assert c2.reintegration_error_euler_m < 0.2  # first-order Euler at Ts = 0.2 s: reported, not zero
    assert info["tracking_deviation_m"] < 3e-3  # exported poses stay on the timed curve
    assert np.hypot(back.x_m[-1] - sc.goal_m[0], back.y_m[-1] - sc.goal_m[1]) < 3e-3
    assert np.allclose(np.diff(back.t_s), sc.robot.sample_time_s)


def test_csv_header_exact_and_round_trip(profiles, tmp_path):
    prof = profiles["toppra"][0]
    f = tmp_path / "p.csv"
    write_profile_csv(prof, f)
    lines = f.read_text().splitlines()
    assert lines[0] == HEADER == PROFILE_CSV_HEADER == ",".join(PROFILE_COLUMNS)
    assert len(lines) == len(prof) + 1
    back = read_profile_csv(f)
    np.testing.assert_allclose(back.as_array(), prof.as_array(), rtol=1e-11, atol=1e-12)


def test_atomic_write_leaves_no_file_on_failure(profiles, tmp_path, monkeypatch):
    prof = profiles["toppra"][0]
    f = tmp_path / "out.csv"

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(InputError, match="out.csv: cannot write"):  # an OutputError naming the path
        write_profile_csv(prof, f)
    assert not f.exists()
    assert list(tmp_path.iterdir()) == []  # no temporary file left either
    monkeypatch.undo()
    # an old file survives a failed rewrite
    write_profile_csv(prof, f)
    before = f.read_text()
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(InputError, match="out.csv: cannot write"):  # an OutputError naming the path
        write_profile_csv(prof, f)
    assert f.read_text() == before and len(list(tmp_path.iterdir())) == 1
    with pytest.raises(ValueError):
        write_profile_csv("not a profile", tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


def test_read_rejects_bad_files(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n")
    with pytest.raises(ProfileCSVError, match="line 1"):
        read_profile_csv(bad)
    bad.write_text(HEADER + "\n0,1,2\n")
    with pytest.raises(ProfileCSVError, match="line 2"):
        read_profile_csv(bad)
    bad.write_text(HEADER + "\n" + ",".join(["a"] * 10) + "\n")
    with pytest.raises(ValueError):
        read_profile_csv(bad)
    with pytest.raises(ProfileCSVError):
        read_profile_csv(tmp_path / "missing.csv")


def test_check_profile_detects_violations():
    r = Robot()
    n = 6
    t = np.arange(n) * r.sample_time_s
    v = np.array([0.0, 0.2, 0.6, 0.6, 0.1, 0.0])  # 0.6 > 0.5 m/s; 0.2 -> 0.6 in 0.2 s = 2 m/s^2
    z = np.zeros(n)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * r.sample_time_s)])
    prof = WheelProfile.from_commands(t, np.column_stack([x, z, z]), v, z, r)
    chk = check_profile(prof, r, jerk=True)
    assert not chk.ok
    assert chk.speed_violations == 4 and chk.speed_excess_mps == pytest.approx(0.1)
    assert chk.accel_violations >= 2 and chk.accel_excess_mps2 == pytest.approx(1.5)
    assert chk.jerk_violations >= 1
    assert chk.reintegration_error_m < 1e-12
    assert any("wheel speed" in s for s in chk.reasons)
    # a pose that the speeds do not reach
    bad = WheelProfile.from_commands(t, np.column_stack([x + np.linspace(0, 0.05, n), z, z]), v, z, r)
    assert check_profile(bad, r).reintegration_error_m == pytest.approx(0.05)
    d = chk.to_dict()
    assert d["speed_violations"] == 4 and isinstance(d["reasons"], list)


def test_wheel_profile_is_immutable(profiles):
    prof = profiles["toppra"][0]
    with pytest.raises(dataclasses.FrozenInstanceError):
        prof.t_s = np.zeros(3)
    with pytest.raises(ValueError):
        prof.x_m[0] = 1.0
    with pytest.raises(ValueError):
        WheelProfile(*([np.zeros(3)] * 9 + [np.zeros(4)]))
    with pytest.raises(ValueError):
        WheelProfile(*([np.array([0.0, np.nan])] * 10))


def test_nonzero_start_and_end_speed(paper):
    sc, path = paper
    for method in ("toppra", "ruckig", "polyfit"):
        kw = {"form": "parametric"} if method == "polyfit" else {}
        prof, chk, info = make_profile(path, sc, method, v_start=0.2, v_end=0.25, **kw)
        assert chk.ok, (method, chk.reasons)  # checked from the initial wheel speeds
        assert prof.v_mps[-1] == pytest.approx(0.25, rel=1e-9)
        assert 0.15 < prof.v_mps[0] < 0.35
        assert info["time_warp"] < 0.05  # boundary speeds kept, the middle stretched to the grid


def test_stop_waits_at_the_goal(paper):
    sc, path = paper
    prof, chk, info = make_profile(path, sc, "toppra")
    assert prof.v_right_mps[-1] == 0 and prof.v_left_mps[-1] == 0
    assert info["profile_duration_s"] >= info["duration_s"] > info["profile_duration_s"] - sc.robot.sample_time_s


def test_hugging_path_profile_is_certified_and_within_limits():
    sc, path = wrap_scene()
    for method in ("toppra", "ruckig"):
        prof, chk, info = make_profile(path, sc, method)
        assert info["timed_path_valid"] and info["timed_path_min_clearance_m"] >= 0
        assert chk.ok, chk.reasons


def test_nonsense_inputs_raise_value_error(paper):
    sc, path = paper
    with pytest.raises(ValueError, match="method"):
        make_profile(path, sc, "bezier")
    with pytest.raises(ValueError):
        make_profile(path, sc.with_changes(robot=Robot(max_wheel_speed_mps=0.0)), "toppra")
    with pytest.raises(ValueError):
        make_profile(path, sc.with_changes(robot=Robot(max_wheel_jerk_mps3=-1.0)), "ruckig")
    with pytest.raises(ValueError):
        make_profile(path, sc, "toppra", v_start=-0.1)
    with pytest.raises(ValueError):
        make_profile(path, sc, "ruckig", v_end=float("nan"))
    with pytest.raises(ValueError):
        make_profile(path[:1], sc, "toppra")
    with pytest.raises(ValueError):
        make_profile(path, "scenario.json", "toppra")
