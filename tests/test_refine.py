"""Tests of toolkit.refinement: CasADi/IPOPT local refinement of a planned path."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toolkit.exact import exact_shortest_path
from toolkit.geometry import certify, path_length, segment_point_distance
from toolkit.refinement import (
    RefineResult,
    densify_polyline,
    refine,
    resample_polyline,
    turning_angles,
)
from toolkit.scenario import scenario_from_dict


def _scene(obstacles, start=(-2.0, 0.0), goal=(2.0, 0.0), bounds=((-3, 3), (-3, 3)), clearance=0.0):
    return scenario_from_dict({
        "bounds": {"x": list(bounds[0]), "y": list(bounds[1])},
        "start": list(start), "goal": list(goal), "clearance": clearance,
        "obstacles": [{"center": list(c), "radius": r} for c, r in obstacles],
    })


def _dense(*corners, n=200):
    """A polyline through ``corners``, resampled to n points (same set of points)."""
    return resample_polyline(densify_polyline(np.array(corners, float), 4000), n)


def _closed_form_around_circle(d, r):
    """Shortest path between two points at distance d from a circle's centre, symmetric."""
    return 2.0 * math.sqrt(d * d - r * r) + r * (math.pi - 2.0 * math.acos(r / d))


# A single circle (radius 0.8 + clearance 0.2 = 1.0) between start and goal.
CIRCLE = _scene([((0.0, 0.0), 0.8)], clearance=0.2)
# A wide detour round the top: valid, 1.9 m above the centre.
DETOUR = _dense((-2.0, 0.0), (-1.5, 1.9), (1.5, 1.9), (2.0, 0.0))


def _paper_like():
    obs = [((1.4, 6.5), 0.5), ((2.6, 7.0), 0.35), ((1.2, 4.8), 0.4), ((2.5, 5.4), 0.6), ((3.6, 6.4), 0.3),
           ((4.4, 5.0), 0.45), ((3.3, 4.0), 0.25), ((2.0, 3.0), 0.5), ((4.9, 7.0), 0.2), ((5.0, 2.0), 0.3)]
    return _scene(obs, start=(0.75, 7.5), goal=(4.7, 3.0), bounds=((0, 6), (0, 8)), clearance=0.05)


def _random_valid_paths(scen, count, seed=1):
    """Valid smooth paths through 3 random control points (like a metaheuristic's output)."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(seed)
    lo, hi = scen.lower_m, scen.upper_m
    s, g = np.array(scen.start_m), np.array(scen.goal_m)
    out = []
    while len(out) < count:
        cp = rng.uniform(lo, hi, size=(3, 2))
        cp = cp[np.argsort((cp - s) @ (g - s))]
        pts = np.vstack([s, cp, g])
        p = CubicSpline(np.linspace(0, 1, len(pts)), pts)(np.linspace(0, 1, 200))
        if certify(p, scen).valid:
            out.append(p)
    return out


# ----------------------------------------------------------------------------- optimality


@pytest.mark.parametrize("formulation", ["separating", "distance"])
def test_single_circle_matches_closed_form(formulation):
    assert certify(DETOUR, CIRCLE).valid
    exact = _closed_form_around_circle(2.0, 1.0)
    res = refine(DETOUR, CIRCLE, formulation=formulation)
    assert res.refined and res.valid, res.reason
    assert res.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert res.reason == ""
    assert certify(res.path_m, CIRCLE).valid
    assert exact <= res.length_m <= exact * 1.005
    assert res.length_m < res.initial_length_m
    assert res.initial_length_m == pytest.approx(path_length(DETOUR))
    # stays on the side it started on (its homotopy class): above the circle
    assert np.all(res.path_m[:, 1] >= -1e-12)


def test_finer_refinement_approaches_closed_form():
    exact = _closed_form_around_circle(2.0, 1.0)
    coarse = refine(DETOUR, CIRCLE, n_waypoints=30)
    fine = refine(DETOUR, CIRCLE, n_waypoints=120)
    assert coarse.refined and fine.refined
    assert exact <= fine.length_m < coarse.length_m
    assert fine.length_m <= exact * 1.0005


def test_result_shape_and_contract():
    res = refine(DETOUR, CIRCLE, n_waypoints=50, min_points=200)
    assert isinstance(res, RefineResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.refined = False  # type: ignore[misc]
    assert res.path_m.shape[1] == 2 and len(res.path_m) >= 200
    assert np.array_equal(res.path_m[0], CIRCLE.start_m) and np.array_equal(res.path_m[-1], CIRCLE.goal_m)
    assert res.waypoints_m.shape == (50, 2)
    # the dense path is the waypoint polyline, subdivided
    assert res.length_m == pytest.approx(path_length(res.waypoints_m), rel=1e-12)
    assert path_length(res.path_m) == pytest.approx(res.length_m, rel=1e-12)
    cert = certify(res.path_m, CIRCLE)
    assert res.min_clearance_m == cert.min_clearance_m >= 0
    # locally optimal: the path touches the inflated circle (up to the margin)
    assert res.min_clearance_m < 1e-4
    # the sum of squared lengths equalises the segments
    seg = np.hypot(*np.diff(res.waypoints_m, axis=0).T)
    assert seg.max() / seg.min() < 1.01
    assert res.iterations > 0 and res.wall_time_s > 0


def test_no_obstacles_gives_the_straight_line():
    scen = _scene([])
    res = refine(DETOUR, scen)
    assert res.refined and res.valid
    assert res.length_m == pytest.approx(4.0, abs=1e-6)


def test_paper_like_paths_never_longer_and_valid():
    scen = _paper_like()
    exact = exact_shortest_path(scen).length_m
    for p in _random_valid_paths(scen, 6):
        res = refine(p, scen)
        assert res.refined, res.reason
        assert res.valid and certify(res.path_m, scen).valid
        assert res.length_m <= path_length(p)
        # never below the global optimum (a shorter "valid" path would cut an obstacle)
        assert res.length_m >= exact - 1e-6
        # locally shortest: pulled taut against some obstacle, and refining it again
        # finds nothing shorter (a non-optimising refine fails both)
        assert res.min_clearance_m < 1e-4
        again = refine(res.path_m, scen)
        assert again.length_m >= res.length_m - 1e-6 * res.length_m


# ----------------------------------------------------------------------------- continuous clearance


def test_segments_do_not_clip_a_small_circle():
    """Vertices on either side of a small circle: a vertex-only constraint would clip it."""
    scen = _scene([((0.0, 0.0), 0.05)], start=(-1.0, 0.0), goal=(1.0, 0.0), bounds=((-2, 2), (-2, 2)))
    init = _dense((-1.0, 0.0), (0.0, 0.3), (1.0, 0.0))
    assert certify(init, scen).valid
    m = 4
    # The trap: the straight line with 4 equally spaced vertices keeps every vertex
    # 1/3 m from the centre (so satisfies vertex-only constraints, and is the global
    # minimum of the objective) but its middle segment passes through the circle.
    straight = np.column_stack([np.linspace(-1, 1, m), np.zeros(m)])
    assert np.all(np.hypot(*straight.T) > 0.05)
    assert not certify(straight, scen).valid
    for formulation in ("separating", "distance"):
        res = refine(init, scen, n_waypoints=m, formulation=formulation)
        assert res.refined and res.valid, res.reason
        gaps = segment_point_distance(res.waypoints_m[:-1], res.waypoints_m[1:], scen.centers_m)[:, 0] - 0.05
        assert gaps.min() >= 0.5e-6  # the margin, on every segment
        assert res.length_m > 2.0  # it cannot be the straight line


def test_far_pairs_violated_by_the_solution_are_added():
    # near_m so small that the first solve constrains no pair at all: its solution is
    # the straight line through the circle; the re-solve adds the violated pairs.
    res = refine(DETOUR, CIRCLE, near_m=1e-3)
    assert res.refined and res.valid, res.reason
    exact = _closed_form_around_circle(2.0, 1.0)
    assert exact <= res.length_m <= exact * 1.005
    # with a single solve allowed, the unconstrained line does not certify: fallback
    res1 = refine(DETOUR, CIRCLE, near_m=1e-3, max_rounds=1)
    assert not res1.refined
    assert "does not certify" in res1.reason
    assert np.array_equal(res1.path_m, DETOUR) and res1.valid


# ----------------------------------------------------------------------------- fallbacks


@pytest.mark.parametrize("kwargs", [{"max_iter": 1}, {"ipopt_options": {"max_iter": 1}},
                                    {"ipopt_options": {"ipopt.max_iter": 1}}])
def test_forced_ipopt_failure_returns_input_unchanged(kwargs):
    res = refine(DETOUR, CIRCLE, **kwargs)
    assert not res.refined
    assert res.status == "Maximum_Iterations_Exceeded"
    assert res.reason
    assert np.array_equal(res.path_m, DETOUR) and res.path_m is not DETOUR
    assert res.length_m == res.initial_length_m == pytest.approx(path_length(DETOUR))
    cert = certify(DETOUR, CIRCLE)
    assert res.valid == cert.valid and res.min_clearance_m == cert.min_clearance_m


def test_invalid_input_through_an_obstacle_is_repaired_when_possible():
    # Straight line start-goal crosses the circle, slightly off its centre.
    scen = _scene([((0.0, 0.1), 0.8)], clearance=0.2)
    line = _dense((-2.0, 0.0), (2.0, 0.0))
    assert not certify(line, scen).valid
    res = refine(line, scen)
    assert res.refined and res.valid, res.reason
    assert certify(res.path_m, scen).valid
    # round the nearer side (below): 2 sqrt(d^2 - r^2) + arc, as in the closed form
    assert np.all(res.path_m[:, 1] <= 1e-9)
    # longer than the invalid input is fine: it was not a valid path
    assert res.length_m > res.initial_length_m


def test_invalid_input_that_cannot_be_repaired_falls_back_invalid():
    # The goal is walled in by overlapping circles: no valid path exists.
    angles = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    ring = [((2.0 + 0.6 * math.cos(a), 0.6 * math.sin(a)), 0.25) for a in angles]
    scen = _scene(ring, bounds=((-3, 3), (-3, 3)))
    line = _dense((-2.0, 0.0), (2.0, 0.0))
    assert not certify(line, scen).valid
    res = refine(line, scen, max_iter=200)
    assert not res.refined and not res.valid
    assert res.reason
    assert np.array_equal(res.path_m, line)
    # and an invalid input with IPOPT forced to fail is returned unchanged, invalid
    scen2 = _scene([((0.0, 0.1), 0.8)], clearance=0.2)
    res2 = refine(line, scen2, max_iter=1)
    assert not res2.refined and not res2.valid and res2.reason
    assert np.array_equal(res2.path_m, line)


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        refine(np.zeros((5, 3)), CIRCLE)
    with pytest.raises(ValueError):
        refine(np.array([[0.0, 0.0]]), CIRCLE)
    with pytest.raises(ValueError):
        refine(np.array([[0.0, np.nan], [1.0, 1.0]]), CIRCLE)
    with pytest.raises(ValueError):
        refine(DETOUR, CIRCLE, n_waypoints=2)
    with pytest.raises(ValueError):
        refine(DETOUR, CIRCLE, formulation="vertices")
    with pytest.raises(ValueError):
        refine(DETOUR, CIRCLE, max_turn_rad=0.0)


# ----------------------------------------------------------------------------- turning bound


@pytest.mark.parametrize("bound", [0.06, 0.03])
def test_max_turn_bound_holds(bound):
    free = refine(DETOUR, CIRCLE)
    assert turning_angles(free.waypoints_m).max() > bound  # the bound is active
    res = refine(DETOUR, CIRCLE, max_turn_rad=bound)
    assert res.refined and res.valid, res.reason
    assert turning_angles(res.waypoints_m).max() <= bound + 1e-6
    assert turning_angles(res.path_m).max() <= bound + 1e-6  # subdivision adds no turns
    assert certify(res.path_m, CIRCLE).valid
    # smoother costs length
    assert res.length_m >= free.length_m - 1e-9
    seg = np.hypot(*np.diff(res.waypoints_m, axis=0).T)
    assert seg.min() > 0.5 * 4.0 / 49  # no turn hidden in a collapsed segment


def test_max_turn_bound_on_paper_like_scene():
    scen = _paper_like()
    p = _random_valid_paths(scen, 1, seed=3)[0]
    res = refine(p, scen, max_turn_rad=0.1)
    assert res.refined and res.valid, res.reason
    assert turning_angles(res.waypoints_m).max() <= 0.1 + 1e-6


# ----------------------------------------------------------------------------- helpers


def test_resample_and_densify_helpers():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 2.0]])  # with a zero-length segment
    r = resample_polyline(p, 4)
    assert np.allclose(r, [[0, 0], [1, 0], [1, 1], [1, 2]])
    d = densify_polyline(r, 10)
    assert len(d) >= 10 and path_length(d) == pytest.approx(path_length(r))
    assert np.allclose(turning_angles(np.array([[0, 0], [1, 0], [1, 1.0]])), [math.pi / 2])
