"""Wheel profiles on polygon and map scenes, checked by an independent executed-motion test
(:mod:`executed_check`: exact arcs of the CSV's wheel speeds, sampled every 1 mm, distances
by shapely to polygons and to map cells read from the PGM here, not the toolkit's geometry).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("shapely")
pytest.importorskip("yaml")
pytest.importorskip("PIL.Image")

from executed_check import STEP_M, executed_samples, independent_clearance, read_csv  # noqa: E402

from toolkit import exact_shortest_path, load_scenario, make_profile  # noqa: E402
from toolkit.cli import main  # noqa: E402
from toolkit.profile import write_profile_csv  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "data"


SCENES = {"office": DATA / "office.json", "polygon_room": DATA / "polygon_room.json"}


@pytest.fixture(scope="module")
def exact_paths():
    return {name: exact_shortest_path(load_scenario(f)).path_m for name, f in SCENES.items()}


@pytest.mark.parametrize("scene, method, ts", [("office", "toppra", 0.5), ("office", "ruckig", 0.2),
                                                ("polygon_room", "toppra", 0.2), ("polygon_room", "ruckig", 0.5)])
def test_profile_on_polygons_and_maps_keeps_clearance(scene, method, ts, exact_paths, tmp_path):
    sc = load_scenario(SCENES[scene])
    sc = sc.with_changes(robot=dataclasses.replace(sc.robot, sample_time_s=ts))
    prof, check, info = make_profile(exact_paths[scene], sc, method)
    assert check.ok, check.reasons
    assert info["executed"]["valid"] and info["timed_path_valid"]
    csv_path = tmp_path / "p.csv"
    write_profile_csv(prof, csv_path)
    cols = read_csv(csv_path)
    assert np.allclose(np.diff(cols["t_s"]), ts)
    pts = executed_samples(cols, sc.robot.wheel_base_m)
    margin = independent_clearance(pts, SCENES[scene]) - STEP_M / 2
    assert margin >= -1e-9, f"executed motion comes {-margin:.4g} m inside the clearance"
    xmin, xmax, ymin, ymax = sc.bounds_m
    assert pts[:, 0].min() >= xmin and pts[:, 0].max() <= xmax and pts[:, 1].min() >= ymin and pts[:, 1].max() <= ymax
    assert np.hypot(*(pts[-1] - sc.goal_m)) <= 0.01
    # the wheel limits hold on the rows themselves
    assert np.abs(np.r_[cols["v_right_mps"], cols["v_left_mps"]]).max() <= sc.robot.max_wheel_speed_mps * (1 + 1e-9)


def test_independent_check_catches_a_corner_cut(exact_paths, tmp_path):
    """The same check fails on a profile timed along the exact path without the polygon
    pushes: smoothing it as if there were no obstacles cuts the corners it wraps."""
    sc = load_scenario(SCENES["polygon_room"])
    bare = sc.with_changes(polygons=(), obstacles=())
    prof, _, _ = make_profile(exact_paths["polygon_room"], bare, "toppra")
    write_profile_csv(prof, tmp_path / "p.csv")
    pts = executed_samples(read_csv(tmp_path / "p.csv"), sc.robot.wheel_base_m)
    assert independent_clearance(pts, SCENES["polygon_room"]) < 0


def test_cli_profile_office_from_exact(tmp_path, capsys):
    ex = tmp_path / "exact.json"
    assert main(["exact", "office", "--out", str(ex)]) == 0
    assert main(["profile", "office", "--from", str(ex), "--method", "ruckig", "--csv", str(tmp_path / "r.csv")]) == 0
    assert "safe" in capsys.readouterr().out
    # the paper's single polynomial cannot follow the exact path through the doors: exit 1, with why
    code = main(["profile", "office", "--from", str(ex), "--method", "polyfit", "--csv", str(tmp_path / "f.csv")])
    err = capsys.readouterr().err
    assert code == 1 and "not collision-free" in err and "map cell" in err
    pts = executed_samples(read_csv(tmp_path / "f.csv"), load_scenario(SCENES["office"]).robot.wheel_base_m)
    assert independent_clearance(pts, SCENES["office"]) < 0  # and it really is not


def test_boundary_directions_match_shapely():
    """Signed distance and nearest boundary point against shapely, on the polygon room's shapes."""
    import shapely

    from toolkit.polygons import PolygonSet, boundary_directions

    sc = load_scenario(SCENES["polygon_room"])
    obst = PolygonSet.from_polygons(sc.polygons)
    pts = np.random.default_rng(3).uniform((0, 0), (10, 8), size=(3000, 2))
    reach = 0.7
    pt, owner, signed, unit = boundary_directions(pts, obst, reach)
    shapes = [shapely.Polygon(p.vertices_m) for p in sc.polygons]
    for k, g in enumerate(shapes):
        d = shapely.distance(g.exterior, shapely.points(pts))  # distance to the boundary
        inside = shapely.contains(g, shapely.points(pts))
        want = np.flatnonzero(d <= reach)
        got = pt[owner == k]
        assert set(got.tolist()) == set(want.tolist())
        sel = owner == k
        order = np.argsort(pt[sel])
        s_k, u_k, i_k = signed[sel][order], unit[sel][order], pt[sel][order]
        assert np.allclose(np.abs(s_k), d[i_k], atol=1e-12)
        assert np.array_equal(s_k < 0, inside[i_k] & (d[i_k] > 0))
        # stepping along the direction by |d| from the nearest point gives the point back
        foot = pts[i_k] - u_k * s_k[:, None]
        assert np.allclose(shapely.distance(g.exterior, shapely.points(foot)), 0.0, atol=1e-9)
