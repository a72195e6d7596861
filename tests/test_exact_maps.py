"""Exact shortest path among polygons, map cells and circles: known optima, brute force, certificates."""
import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from brute_maps import brute_bounds, obstacle_geometry
from toolkit.errors import InputError
from toolkit.exact import UnreachableError, exact_shortest_path
from toolkit.exact_maps import exact_map_path
from toolkit.generate import random_polygon_scenario
from toolkit.scenario import load_scenario, scenario_from_dict

DATA = Path(__file__).resolve().parent.parent / "data"


def independent_clearance(scenario, path):
    """Smallest distance - clearance of the polyline, by shapely and the circle formula."""
    line = shapely.LineString(path)
    out = math.inf
    geom = obstacle_geometry(scenario)
    if geom is not None:
        out = geom.distance(line) - scenario.clearance_m
    for o in scenario.obstacles:
        out = min(out, shapely.Point(o.center_m).distance(line) - o.radius_m - scenario.clearance_m)
    return out


def test_known_optimum_around_a_square():
    c = 0.25
    s = scenario_from_dict({"bounds": {"x": [-4, 4], "y": [-4, 4]}, "start": [-3, 0], "goal": [3, 0],
                            "clearance": c, "obstacles": [],
                            "polygons": [{"vertices": [[-1, -1], [1, -1], [1, 1], [-1, 1]]}]})
    # tangent from the start to the clearance arc at corner (-1, 1), the arc up to the top
    # offset edge (normal +y), the offset edge, and the mirror image down to the goal
    d = math.hypot(2.0, 1.0)
    phi = math.atan2(-1.0, -2.0)  # direction corner -> start
    theta = phi - math.acos(c / d) + 2 * math.pi  # tangent point angle, in (pi/2, pi)
    assert math.pi / 2 < theta < math.pi
    expected = 2 * (math.sqrt(d * d - c * c) + c * (theta - math.pi / 2)) + 2.0
    r = exact_map_path(s)
    assert r.length_m == pytest.approx(expected, rel=1e-12)
    assert r.valid and independent_clearance(s, r.path_m) >= -1e-9


def test_matches_the_circle_solver_on_circle_scenes():
    for name in ("paper_experiment1", "cluttered_28", "sparse_3"):
        s = load_scenario(DATA / f"{name}.json")
        assert exact_map_path(s).length_m == pytest.approx(exact_shortest_path(s).length_m, rel=1e-12)


@pytest.mark.parametrize("seed", [3, 5])
def test_random_polygon_scene_within_brute_force_bounds(seed):
    s = random_polygon_scenario(seed)
    r = exact_map_path(s)
    b = brute_bounds(s, quad_segs=24)
    assert b["lower"] - 1e-9 <= r.length_m <= b["upper"] + 1e-9
    assert (b["upper"] - b["lower"]) / r.length_m < 5e-4
    assert r.valid and independent_clearance(s, r.path_m) >= -1e-9


def test_concave_polygon_scene_within_brute_force_bounds():
    # start inside the mouth of a U: the path must leave through the opening
    s = scenario_from_dict({"bounds": {"x": [0, 8], "y": [0, 6]}, "start": [3.0, 3.0], "goal": [6.5, 3.0],
                            "clearance": 0.15, "obstacles": [{"center": [6.5, 1.5], "radius": 0.4}],
                            "polygons": [{"vertices": [[2, 1], [5, 1], [5, 5], [2, 5], [2, 4.4], [4.4, 4.4],
                                                       [4.4, 1.6], [2, 1.6]]}]})
    r = exact_map_path(s)
    b = brute_bounds(s, quad_segs=32)
    assert b["lower"] - 1e-9 <= r.length_m <= b["upper"] + 1e-9
    assert r.length_m > 6.0  # out of the U to the left, around it, and back
    assert r.valid and independent_clearance(s, r.path_m) >= -1e-9


def test_bundled_polygon_room_and_office_optimum_certify():
    for name in ("polygon_room", "office"):
        s = load_scenario(DATA / f"{name}.json")
        r = exact_map_path(s)
        assert r.valid and len(r.path_m) >= 200
        assert independent_clearance(s, r.path_m) >= -1e-9
        assert np.all(r.path_m >= s.lower_m - 1e-12) and np.all(r.path_m <= s.upper_m + 1e-12)
        assert r.length_m <= r.polyline_length_m <= r.length_m * (1 + 1e-4)
    room = load_scenario(DATA / "polygon_room.json")
    b = brute_bounds(room, quad_segs=24)
    assert b["lower"] - 1e-9 <= exact_map_path(room).length_m <= b["upper"] + 1e-9


def test_zero_clearance_and_unreachable_goal_are_refused():
    base = {"bounds": {"x": [0, 10], "y": [0, 4]}, "start": [1, 2], "goal": [9, 2], "obstacles": []}
    wall = [[4, -1], [5, -1], [5, 5], [4, 5]]
    with pytest.raises(InputError, match="clearance"):
        exact_map_path(scenario_from_dict(dict(base, polygons=[{"vertices": [[4, 1], [5, 1], [5, 3]]}])))
    with pytest.raises(UnreachableError, match="unreachable"):
        exact_map_path(scenario_from_dict(dict(base, clearance=0.1, polygons=[{"vertices": wall}])))


def test_too_many_corners_is_refused_up_front(monkeypatch):
    import toolkit.exact_maps as em

    monkeypatch.setattr(em, "MAX_CANDIDATES", 1000)
    with pytest.raises(InputError, match="candidate tangents"):
        exact_map_path(load_scenario(DATA / "office.json"))  # 88 corners: 15664 candidates


def test_exact_shortest_path_dispatches_to_the_map_solver_and_the_cli_certifies_it(tmp_path):
    from toolkit import bundled_path, exact_shortest_path, load_scenario
    from toolkit.cli import main
    from toolkit.exact_maps import exact_map_path

    sc = load_scenario(bundled_path("polygon_room"))
    assert exact_shortest_path(sc).length_m == exact_map_path(sc).length_m
    out = tmp_path / "ex.json"
    assert main(["exact", "polygon_room", "--out", str(out)]) == 0  # it was exit 1 (circles-only solver)
    import json

    data = json.loads(out.read_text())
    assert data["valid"] and abs(data["length_m"] - exact_map_path(sc).length_m) < 1e-12
