"""The paper's polynomial reference method (Eqs 24-31) with errata 4, 5 and 9."""
import math

import numpy as np
import pytest
from profile_scenes import free_scene, paper_like, wrap_scene

from toolkit.profile import check_profile, make_profile
from toolkit.reference import (
    NotMonotoneError,
    eq26_speed,
    eq27_yaw_rate,
    fit_reference,
    reference_time_law,
    reference_velocities,
)


def arc_path(radius, a0, a1, n=400, centre=(2.0, 2.0)):
    a = np.linspace(a0, a1, n)
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])


def test_eq27_corrected_on_exact_circle():
    R, w = 1.7, 0.3
    t = np.linspace(0, 5, 50)
    x, y = R * np.cos(w * t), R * np.sin(w * t)
    xd, yd = -R * w * np.sin(w * t), R * w * np.cos(w * t)
    xdd, ydd = -R * w * w * np.cos(w * t), -R * w * w * np.sin(w * t)
    v = eq26_speed(xd, yd)
    om = eq27_yaw_rate(xd, yd, xdd, ydd)
    np.testing.assert_allclose(v, R * w)
    np.testing.assert_allclose(om, w)  # positive: counter-clockwise
    np.testing.assert_allclose(om / v, 1 / R)
    # clockwise: negative
    assert np.all(eq27_yaw_rate(xd, -yd, xdd, -ydd) < 0)
    assert eq27_yaw_rate(0.0, 0.0, 1.0, 1.0) == 0.0


@pytest.mark.parametrize("form", ["y(x)", "parametric"])
def test_polyfit_on_a_ccw_circle_gives_omega_over_v_one_over_r(form):
    R = 1.5
    path = arc_path(R, -2 * math.pi / 3, -math.pi / 3)  # below the centre, x increasing: CCW
    sc = free_scene(start=path[0], goal=path[-1])
    fit = fit_reference(path, sc, form=form)
    assert fit.max_deviation_m < 1e-4
    law = reference_time_law(fit.curve, sc.robot)
    t = np.linspace(0.5, law.duration_s - 0.5, 30)
    ref = reference_velocities(fit.curve, law, t, sc.robot)
    assert np.all(ref["v_mps"] > 0)
    np.testing.assert_allclose(ref["omega_radps"] / ref["v_mps"], 1 / R, rtol=2e-3)
    # Eqs 28-29 with D, Eqs 30-31 with r
    D, r = sc.robot.wheel_base_m, sc.robot.wheel_radius_m
    np.testing.assert_allclose(ref["v_right_mps"], ref["v_mps"] + 0.5 * D * ref["omega_radps"])
    np.testing.assert_allclose(ref["w_left_radps"], ref["v_left_mps"] / r)
    # Eq 26 is the law's own speed
    np.testing.assert_allclose(ref["v_mps"], law.state(t)[1], rtol=1e-6)


def test_non_monotone_path_raises_clear_error_and_parametric_works():
    path = arc_path(1.0, -math.pi / 2, math.pi / 2)  # a half circle: x goes out and back
    path = path - [0.0, 0.1]  # the goal off the wall: the executed motion may overshoot it by ~20 um
    sc = free_scene(start=path[0], goal=path[-1])
    with pytest.raises(NotMonotoneError, match="not monotone in x.*parametric") as info:
        fit_reference(path, sc, form="y(x)")
    assert isinstance(info.value, ValueError)
    fit = fit_reference(path, sc, form="parametric")
    assert fit.collision_free and fit.max_deviation_m < 5e-3
    prof, chk, infod = make_profile(path, sc, "polyfit", form="parametric")
    assert chk.ok and infod["fit_form"] == "parametric"
    with pytest.raises(NotMonotoneError):
        make_profile(path, sc, "polyfit")


def test_erratum_9_fit_cutting_an_obstacle_is_reported():
    sc, path = wrap_scene()  # hugs the obstacle: a degree-6 fit cuts through it
    fit = fit_reference(path, sc, form="y(x)")
    assert not fit.collision_free
    assert fit.certificate.min_clearance_m < -1e-3
    assert "NOT collision-free" in fit.message() and "erratum 9" in fit.message()
    assert fit.fit_length_m < fit.path_length_m  # it cuts the corner
    assert fit.max_deviation_m > 1e-3
    prof, chk, info = make_profile(path, sc, "polyfit")
    assert info["fit_collision_free"] is False and "erratum 9" in info["fit_message"]


def test_pinned_and_free_endpoints():
    sc, path = paper_like()
    pinned = fit_reference(path, sc, form="parametric")
    assert pinned.start_error_m < 1e-12 and pinned.goal_error_m < 1e-12
    np.testing.assert_allclose(pinned.curve(0.0), path[0], atol=1e-9)
    free = fit_reference(path, sc, form="parametric", endpoints="free")
    assert free.start_error_m > 1e-4
    rep = pinned.report()
    for key in ("fit_max_deviation_m", "fit_length_m", "path_length_m", "fit_collision_free", "fit_message"):
        assert key in rep
    assert rep["path_length_m"] == pytest.approx(6.63, abs=0.05)
    coefs = pinned.power_coefficients()
    assert len(coefs) == 2 and len(coefs[0]) == 7


def test_polyfit_profile_within_limits_and_reintegrates():
    sc, path = paper_like()
    prof, chk, info = make_profile(path, sc, "polyfit", form="parametric")
    assert chk.speed_violations == 0 and chk.accel_violations == 0
    assert chk.reintegration_error_m < 0.01
    assert info["time_law"] == "trapezoid"
    ref = info["reference"]
    assert set(ref) >= {"v_mps", "omega_radps", "v_right_mps", "v_left_mps", "w_right_radps", "w_left_radps"}
    assert len(ref["t_s"]) == len(prof)
    # the exported commands are interval averages of the continuous Eqs 26-31 values
    fit = fit_reference(path, sc, form="parametric")
    law = reference_time_law(fit.curve, sc.robot)
    mid = np.minimum(prof.t_s[:-1] + 0.5 * sc.robot.sample_time_s, law.duration_s)
    ref_mid = reference_velocities(fit.curve, law, mid, sc.robot)
    assert np.max(np.abs(ref_mid["v_right_mps"][:-1] - prof.v_right_mps[:-2])) < 0.01


def test_constant_time_law_starts_instantly():
    sc, path = paper_like()
    prof, chk, info = make_profile(path, sc, "polyfit", form="parametric", time_law="constant",
                                   cruise_speed=0.3)
    assert prof.v_mps[0] == pytest.approx(0.3, rel=1e-3)
    assert chk.accel_violations >= 1  # 0 -> 0.3 m/s in one sample: the paper's implied law


def test_bad_arguments():
    sc, path = paper_like()
    with pytest.raises(ValueError):
        fit_reference(path, sc, degree=0)
    with pytest.raises(ValueError):
        fit_reference(path, sc, form="x(y)")
    with pytest.raises(ValueError):
        fit_reference(path, sc, endpoints="loose")
    with pytest.raises(ValueError):
        fit_reference(np.zeros((5, 2)), sc)
    fit = fit_reference(path, sc, form="parametric")
    with pytest.raises(ValueError):
        reference_time_law(fit.curve, sc.robot, time_law="sinusoidal")
    with pytest.raises(ValueError):
        reference_time_law(fit.curve, sc.robot, cruise_speed=-1.0)
