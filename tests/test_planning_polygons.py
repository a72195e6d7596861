"""The planner in polygon and map scenes: population cost, refinement, grid route, signatures.

Validity is checked by the tests' own geometry (``independent_clearance``: shapely on the
scene's polygons, the map image read in the test) or analytic optima, not the toolkit's.
"""
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from independent_clearance import min_distance_to_obstacles
from toolkit.geometry import certify, path_length
from toolkit.grid_route import grid_route
from toolkit.homotopy import signature_points_m
from toolkit.planning import PathCost, free_space_init
from toolkit.polygons import crossing_depths, segment_violations
from toolkit.refinement import polish, refine
from toolkit.scenario import load_scenario, scenario_from_dict

DATA = Path(__file__).resolve().parent.parent / "data"
SCENES = ["polygon_room", "office"]

SQUARE = {"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5], "clearance": 0.2,
          "obstacles": [], "polygons": [{"vertices": [[4, 4], [6, 4], [6, 6], [4, 6]]}]}


def square_optimum(c=0.2):
    """Start (1, 5) over the corner circle at (4, 6), along y = 6 + c, down to (9, 5)."""
    sc = math.hypot(3.0, 1.0)
    phi = math.atan2(1.0, 3.0) + math.asin(c / sc)  # the upper tangent's direction
    return 2.0 * (math.sqrt(sc * sc - c * c) + c * phi) + 2.0


def population(scen, n, seed, n_points=24):
    """Splines through points of a grid route kept 0.1 m beyond the clearance, jittered from
    not at all to far off."""
    from toolkit.refinement import resample_polyline

    cost = PathCost(scen, n_points=n_points)
    rng = np.random.default_rng(seed)
    wide = grid_route(scen.with_changes(clearance_m=scen.clearance_m + 0.1))  # 0.1 m to spare
    base = resample_polyline(wide, n_points + 2)[1:-1].ravel()
    scale = np.geomspace(1e-3, 1.0, n)
    scale[: n // 10] = 0.0
    return cost, base + rng.normal(0.0, 1.0, (n, base.size)) * scale[:, None]


@pytest.mark.parametrize("name", SCENES)
def test_feasible_flag_and_penalty_agree_with_an_independent_check(name):
    scen = load_scenario(DATA / f"{name}.json")
    cost, X = population(scen, 60, seed=3)
    f, length, feasible = cost.evaluate(X)
    paths = cost.paths(X)
    clear = np.array([min_distance_to_obstacles(DATA / f"{name}.json", p) >= scen.clearance_m - 1e-9
                      and np.all((p >= scen.lower_m) & (p <= scen.upper_m)) for p in paths])
    assert clear.any() and (~clear).any()
    assert np.array_equal(feasible, clear)
    assert np.array_equal(feasible, [certify(p, scen).valid for p in paths])
    assert np.array_equal(f[feasible], length[feasible])  # no penalty on a clear path
    assert np.all(f[~feasible] > length[~feasible])  # and some on every other


def test_penalty_is_the_deepest_violation_per_crossing():
    scen = scenario_from_dict(SQUARE)
    cost = PathCost(scen, n_points=1, n_samples=201)
    # the spline through (5, 5.1): across the square, deepest 0.9 m + clearance inside
    X = np.array([[5.0, 5.1], [5.0, 6.1]])
    f, length, feasible = cost.evaluate(X)
    assert not feasible.any()
    paths = cost.paths(X)
    for k, p in enumerate(paths):
        sq = shapely.Polygon(SQUARE["polygons"][0]["vertices"])
        inside = shapely.contains_xy(sq, p[:, 0], p[:, 1])
        depth = shapely.distance(sq.exterior, shapely.points(p[inside])).max() if inside.any() else 0.0
        # one crossing: the deepest sample's depth + clearance, or clearance - distance when outside
        expect = 0.2 + depth if inside.any() else 0.2 - sq.distance(shapely.LineString(p))
        assert f[k] - length[k] == pytest.approx(10.0 * expect, abs=1e-9)


def test_crossing_depths_sum_the_peaks_of_each_run():
    v = np.zeros((2, 2, 6))
    v[0, 0] = [0.3, 0.1, 0.0, 0.2, 0.4, 0.0]  # runs: 0.3 and 0.4
    v[1, 0] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]  # a run at the end
    v[0, 1] = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0]  # a run at the start of the next path
    assert np.allclose(crossing_depths(v), [0.3 + 0.4 + 0.5, 0.2])


@pytest.mark.parametrize("name", SCENES)
def test_raster_index_gives_the_same_violations(name):
    scen = load_scenario(DATA / f"{name}.json")
    cost, X = population(scen, 40, seed=5)
    paths = cost.paths(X)
    plain = segment_violations(paths, scen.polygon_set, scen.clearance_m)
    assert np.array_equal(plain, segment_violations(paths, scen.polygon_set, scen.clearance_m,
                                                    grid=cost.polygon_index))
    grid = cost.polygon_index
    pts = np.random.default_rng(0).uniform(scen.lower_m - 0.5, scen.upper_m + 0.5, (20000, 2))
    inside = grid.inside_points(pts, grid.cell_index(pts)).any(axis=1)
    if scen.polygons:
        ref = shapely.union_all([shapely.Polygon(p.vertices_m) for p in scen.polygons])
    else:
        from independent_clearance import map_region

        ref = map_region(DATA / "office.yaml")
    assert np.array_equal(inside, shapely.contains_xy(ref, pts[:, 0], pts[:, 1]))


def test_free_space_init_avoids_the_inflated_polygons():
    scen = load_scenario(DATA / "polygon_room.json")
    pts = free_space_init(scen, 4)(np.random.default_rng(0), 200).reshape(-1, 2)
    polys = [shapely.Polygon(p.vertices_m) for p in scen.polygons]
    d = np.min([shapely.distance(g, shapely.points(pts)) for g in polys], axis=0)
    assert np.all(d >= scen.clearance_m)
    c, R = scen.centers_m, scen.inflated_radii_m
    assert np.all(np.hypot(pts[:, 0, None] - c[:, 0], pts[:, 1, None] - c[:, 1]) >= R)


def test_refine_and_polish_reach_the_analytic_optimum_round_a_square():
    scen = scenario_from_dict(SQUARE)
    guess = np.array([[1, 5], [3, 7.5], [7, 7.5], [9, 5]], dtype=float)  # above, not taut
    r = refine(guess, scen)
    assert r.refined and r.valid
    p = polish(r, scen)
    opt = square_optimum()
    for res in (r, p):
        assert res.length_m >= opt - 1e-9
        shapely_d = shapely.Polygon(SQUARE["polygons"][0]["vertices"]).distance(shapely.LineString(res.path_m))
        assert shapely_d >= 0.2 - 1e-9
    assert p.length_m <= r.length_m and p.length_m <= 1.0005 * opt


def test_refine_pairs_only_nearby_map_edges_and_certifies():
    scen = load_scenario(DATA / "office.json")
    route = grid_route(scen)
    assert route is not None
    assert min_distance_to_obstacles(DATA / "office.json", route) >= scen.clearance_m - 1e-9
    r = refine(route, scen)
    assert r.refined and r.valid
    assert min_distance_to_obstacles(DATA / "office.json", r.path_m) >= scen.clearance_m - 1e-9
    assert r.length_m < path_length(route)


def polygon_distance(data, path):
    return min(shapely.Polygon(p["vertices"]).distance(shapely.LineString(path)) for p in data["polygons"])


def test_grid_route_is_none_when_the_goal_is_walled_in():
    def corner(arm_end):  # an L wall round the top right corner, open where the arms end
        return dict(SQUARE, start=[1, 1], goal=[8.5, 8.5], polygons=[{"vertices": [
            [6, 6], [arm_end, 6], [arm_end, 6.5], [6.5, 6.5], [6.5, arm_end], [6, arm_end]]}])

    open_route = grid_route(scenario_from_dict(corner(9.0)))  # 1 m gaps at the arms' ends
    assert open_route is not None
    assert polygon_distance(corner(9.0), open_route) >= 0.2 - 1e-9
    assert grid_route(scenario_from_dict(corner(9.9))) is None  # 0.1 m gaps: closed for c = 0.2


def test_signature_points_lie_inside_their_obstacles():
    scen = load_scenario(DATA / "polygon_room.json")
    pts = signature_points_m(scen)
    assert np.array_equal(pts[:len(scen.obstacles)], scen.centers_m)
    for p, poly in zip(pts[len(scen.obstacles):], scen.polygons):
        assert shapely.Polygon(poly.vertices_m).contains(shapely.Point(p))
    office = load_scenario(DATA / "office.json")
    from independent_clearance import map_region

    cells = map_region(DATA / "office.yaml")
    assert all(cells.contains(shapely.Point(p)) for p in signature_points_m(office))
