"""Polygon obstacles: validation, exact signed distances (shapely as the independent reference), certify."""
import numpy as np
import pytest
import shapely

import toolkit.polygons as tp
from toolkit.errors import InputError
from toolkit.geometry import certify
from toolkit.polygons import (PolygonSet, certify_polygons, point_signed_distance, polygon_from_vertices,
                              polygon_penetration, segment_signed_distance)
from toolkit.scenario import scenario_from_dict


def star(rng, centre, n=8, r0=0.5, r1=1.5):
    th = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = rng.uniform(r0, r1, n)
    return np.column_stack([centre[0] + r * np.cos(th), centre[1] + r * np.sin(th)])


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(0)
    verts = [star(rng, (0, 0)), star(rng, (4, 1))[::-1]]  # one clockwise
    polys = [polygon_from_vertices(v.tolist()) for v in verts]
    return PolygonSet.from_polygons(polys), [shapely.Polygon(v) for v in verts]


def reference_signed(geom, pts):
    d = shapely.distance(geom.exterior, shapely.points(pts))
    return np.where(shapely.contains_xy(geom, pts[:, 0], pts[:, 1]), -d, d)


def test_point_signed_distance_matches_shapely(scene):
    obst, geoms = scene
    pts = np.random.default_rng(1).uniform(-3, 7, (2000, 2))
    sd = point_signed_distance(pts, obst)
    for k, g in enumerate(geoms):
        assert np.allclose(sd[:, k], reference_signed(g, pts), atol=1e-12)


def test_segment_signed_distance_matches_shapely(scene):
    obst, geoms = scene
    rng = np.random.default_rng(2)
    a, b = rng.uniform(-3, 7, (150, 2)), rng.uniform(-3, 7, (150, 2))
    sd = segment_signed_distance(a, b, obst)
    n_entering = 0
    for i in range(len(a)):
        for k, g in enumerate(geoms):
            d = g.distance(shapely.LineString([a[i], b[i]]))
            if d > 0:
                assert sd[i, k] == pytest.approx(d, abs=1e-12)
                continue
            n_entering += 1
            t = np.linspace(0, 1, 20001)[:, None]
            sampled = reference_signed(g, a[i] + t * (b[i] - a[i])).min()
            # the exact deepest point is at least as deep as the deepest sample, and close to it
            assert sampled - 2e-4 <= sd[i, k] <= sampled + 1e-12
    assert n_entering > 20


def test_polygon_validation_names_the_polygon():
    base = {"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.5, 0.5], "goal": [9.5, 9.5], "obstacles": []}
    bad = {
        "self-intersecting": [[2, 2], [5, 4], [5, 2], [2, 3]],  # bow tie
        "zero area": [[2, 2], [3, 3], [4, 4]],
        "at least 3": [[2, 2], [3, 3]],
        "repeated": [[2, 2], [2, 2], [4, 2], [4, 4]],
        "self-intersecting (edge folds": [[2, 2], [4, 2], [3, 2], [3, 4]],
    }
    for message, verts in bad.items():
        data = dict(base, polygons=[{"vertices": [[6, 6], [7, 6], [7, 7]]}, {"vertices": verts}])
        with pytest.raises(InputError, match=r"polygons\[1\].*" + message.split()[0]):
            scenario_from_dict(data)
    with pytest.raises(InputError, match=r"polygons\[0\]\.vertices\[0\]|polygons\[0\]"):
        scenario_from_dict(dict(base, polygons=[{"vertices": [["a", 1], [2, 2], [3, 1]]}]))
    with pytest.raises(InputError, match=r"polygons\[0\]\.corners: unknown key"):
        scenario_from_dict(dict(base, polygons=[{"vertices": [[2, 2], [3, 2], [3, 3]], "corners": 1}]))


def test_orientation_is_normalised_and_closing_vertex_accepted():
    ccw = polygon_from_vertices([[0, 0], [2, 0], [2, 1], [0, 1], [0, 0]])
    cw = polygon_from_vertices([[0, 0], [0, 1], [2, 1], [2, 0]])
    assert ccw.area_m2 == pytest.approx(2.0) and cw.area_m2 == pytest.approx(2.0)
    assert len(ccw.vertices_m) == 4


def test_units_scale_polygons_and_start_inside_is_refused():
    data = {"units": "cm", "bounds": {"x": [0, 1000], "y": [0, 1000]}, "start": [50, 50], "goal": [950, 950],
            "obstacles": [], "clearance": 10, "polygons": [{"vertices": [[400, 400], [600, 400], [500, 600]]}]}
    s = scenario_from_dict(data)
    assert s.polygons[0].vertices_m[0] == pytest.approx((4.0, 4.0))
    with pytest.raises(InputError, match=r"start: lies inside polygons\[0\]"):
        scenario_from_dict(dict(data, start=[500, 395]))  # 5 cm from the edge, clearance 10 cm


ROOM = {"bounds": {"x": [0, 10], "y": [0, 6]}, "start": [1, 3], "goal": [9, 3], "clearance": 0.2,
        "obstacles": [], "polygons": [{"vertices": [[4, 2], [6, 2], [6, 4], [4, 4]]}]}


def test_certify_rejects_paths_through_or_too_near_a_polygon_and_accepts_one_around():
    s = scenario_from_dict(ROOM)
    through = np.array([[1, 3], [9, 3]], float)
    cert = certify(through, s)
    assert not cert.valid and "enters polygon 0 by 1" in cert.reason
    assert cert.min_clearance_m == pytest.approx(-1.0 - 0.2)  # deepest point: the centre, 1 m inside
    # both vertices outside, the segment between them clips the corner
    clip = np.array([[1, 3], [5, 4.5], [6.5, 4.1], [9, 3]], float)
    assert not certify(clip, s).valid
    poly = shapely.Polygon(s.polygons[0].vertices_m)
    grazing = np.array([[1, 3], [4, 4.1], [6, 4.1], [9, 3]], float)  # < 0.1 m < clearance
    c = certify(grazing, s)
    assert not c.valid and "comes within" in c.reason
    assert c.min_clearance_m == pytest.approx(poly.distance(shapely.LineString(grazing)) - 0.2, abs=1e-12)
    around = np.array([[1, 3], [3.8, 4.2], [6.2, 4.2], [9, 3]], float)
    c = certify(around, s)
    assert c.valid
    assert c.min_clearance_m == pytest.approx(poly.distance(shapely.LineString(around)) - 0.2, abs=1e-12)


def test_certify_polygons_index_path_matches_dense(monkeypatch, scene):
    obst, geoms = scene
    rng = np.random.default_rng(4)
    paths = [np.cumsum(rng.normal(0, 0.3, (60, 2)), axis=0) + (-2.5, 0) for _ in range(10)]
    dense = [certify_polygons(p, obst, 0.1) for p in paths]
    monkeypatch.setattr(tp, "DENSE_PAIR_LIMIT", 1)  # force the bounding-box tree
    tree = [certify_polygons(p, PolygonSet.from_polygons([polygon_from_vertices(g.exterior.coords[:-1])
                                                          for g in geoms]), 0.1) for p in paths]
    for d, t, p in zip(dense, tree, paths):
        assert d.min_distance_m == pytest.approx(t.min_distance_m, abs=1e-12) and d.valid == t.valid
        line = shapely.LineString(p)
        ref = min(g.distance(line) for g in geoms)
        if ref > 0:
            assert d.min_distance_m == pytest.approx(ref, abs=1e-12)
        else:
            assert d.min_distance_m < 0 and not d.valid


def test_non_finite_path_never_passes(scene):
    obst, _ = scene
    assert not certify_polygons(np.array([[-3.0, 0.0], [np.nan, 1.0]]), obst, 0.0).valid


def test_population_penetration(scene):
    obst, geoms = scene
    rng = np.random.default_rng(5)
    paths = np.cumsum(rng.normal(0, 0.4, (6, 40, 2)), axis=1) + (-2.0, -2.0)
    pen = polygon_penetration(paths, obst, 0.1)
    for i, p in enumerate(paths):
        ref = sum(max(0.1 - reference_signed(g, p).min(), 0.0) for g in geoms)
        assert pen[i] == pytest.approx(ref, abs=1e-12)
    far = np.full((1, 5, 2), 20.0)
    assert polygon_penetration(far, obst, 0.1)[0] == 0.0


def test_polygon_scene_round_trips_through_save(tmp_path):
    from toolkit.scenario import load_scenario, save_scenario

    s = scenario_from_dict(dict(ROOM, units="cm", bounds={"x": [0, 1000], "y": [0, 600]}, start=[100, 300],
                                goal=[900, 300], clearance=20,
                                polygons=[{"vertices": [[400, 200], [600, 200], [600, 400], [400, 400]]}]))
    save_scenario(s, tmp_path / "room.json")
    back = load_scenario(tmp_path / "room.json")
    assert back.polygons == s.polygons and back.polygons[0].vertices_m[0] == pytest.approx((4.0, 2.0))


def test_boolean_vertex_coordinates_are_refused():
    # JSON true/false are not coordinates (numpy would read them as 1.0 and 0.0)
    with pytest.raises(InputError, match=r"polygons\[0\]: .*true/false"):
        polygon_from_vertices([[True, 1.0], [3.0, 1.0], [3.0, 3.0]], "polygons[0]")


@pytest.mark.parametrize("seed, n", [(13, 8), (14, 8), (29, 8), (2, 16), (4, 16)])
def test_random_polygon_scenes_are_simple_where_the_generator_used_to_fold_a_ring(seed, n):
    from toolkit.generate import random_polygon_scenario

    sc = random_polygon_scenario(seed, n)  # these seeds drew a self-intersecting ring before
    assert len(sc.polygons) == n
    for p in sc.polygons:  # shapely's own validity, not the toolkit's check
        ring = shapely.LinearRing(p.vertices_m)
        assert ring.is_simple and shapely.Polygon(ring).is_valid and shapely.Polygon(ring).area > 0
