"""Wheel profiles on polygon and map scenes, checked by an independent executed-motion test.

The check written here does not call the toolkit's geometry: it integrates the CSV's wheel
speeds as exact arcs (closed form), samples the motion every 1 mm, and measures the
distance to the polygons and to the map's obstacle cells with shapely (cells read from the
PGM with Pillow and the map_server rule), to the circles with numpy. A sampled minimum
``d`` bounds the continuous one from below by ``d - h / 2`` (every point of the motion is
within ``h / 2`` of a sample, and distance is 1-Lipschitz).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from toolkit import exact_shortest_path, load_scenario, make_profile
from toolkit.cli import main
from toolkit.profile import write_profile_csv

shapely = pytest.importorskip("shapely")
yaml = pytest.importorskip("yaml")
Image = pytest.importorskip("PIL.Image")

DATA = Path(__file__).resolve().parent.parent / "data"
STEP_M = 1e-3  # sampling step of the executed motion


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def executed_samples(cols, wheel_base_m, step_m=STEP_M):
    """Points every <= step_m along the exact arcs driven by the CSV's wheel speeds (from its first pose)."""
    x, y, th = cols["x_m"][0], cols["y_m"][0], cols["theta_rad"][0]
    t = cols["t_s"]
    out = [np.array([[x, y]])]
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        v = 0.5 * (cols["v_right_mps"][k] + cols["v_left_mps"][k])
        w = (cols["v_right_mps"][k] - cols["v_left_mps"][k]) / wheel_base_m
        n = max(1, int(math.ceil(abs(v) * dt / step_m)))
        tau = dt * np.arange(1, n + 1) / n
        half = 0.5 * w * tau
        chord = v * tau * np.sinc(half / np.pi)  # 2 (v/w) sin(w tau / 2), stable at w -> 0
        out.append(np.column_stack([x + chord * np.cos(th + half), y + chord * np.sin(th + half)]))
        x, y, th = out[-1][-1, 0], out[-1][-1, 1], th + w * dt
    return np.vstack(out)


def map_cells_geometry(yaml_path):
    """Obstacle (occupied or unknown) cells of a map_server map as shapely boxes, read here."""
    meta = yaml.safe_load(Path(yaml_path).read_text())
    pix = np.asarray(Image.open(Path(yaml_path).parent / meta["image"]).convert("L"), dtype=float)
    p = pix / 255.0 if meta.get("negate", 0) else (255.0 - pix) / 255.0
    obstacle = ~(p < meta["free_thresh"])  # occupied and unknown
    obstacle = obstacle[::-1]  # row 0 at the bottom
    res, (ox, oy) = meta["resolution"], meta["origin"][:2]
    boxes = []
    for r in range(obstacle.shape[0]):
        m = np.r_[0, obstacle[r].astype(int), 0]
        starts, stops = np.flatnonzero(np.diff(m) == 1), np.flatnonzero(np.diff(m) == -1)
        boxes += [shapely.box(ox + a * res, oy + r * res, ox + b * res, oy + (r + 1) * res) for a, b in zip(starts, stops)]
    return boxes


def independent_clearance(pts, scenario_file):
    """min over the samples of (distance to any static obstacle - clearance), and the bounds margin."""
    d = json.loads(Path(scenario_file).read_text())
    assert d.get("units", "m") == "m"
    geoms = [shapely.Polygon(p["vertices"]) for p in d.get("polygons", [])]
    if "map" in d:
        geoms += map_cells_geometry(Path(scenario_file).parent / d["map"])
    best = np.inf
    if geoms:
        tree = shapely.STRtree(geoms)
        _, dist = tree.query_nearest(shapely.points(pts), return_distance=True, all_matches=False)
        best = float(dist.min())
    for o in d["obstacles"]:
        best = min(best, float((np.hypot(*(pts - o["center"]).T) - o["radius"]).min()))
    return best - d.get("clearance", 0.0)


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
