"""An executed-motion check independent of the toolkit's geometry (tests and bench).

It integrates a wheel-profile CSV's wheel speeds as exact arcs (closed form), samples the
motion every ``STEP_M``, and measures the distance to the polygons and to the map's
obstacle cells with shapely (cells read from the PGM with Pillow and the map_server
rule: occupied and unknown cells are obstacles), to the circles with numpy, all read
from the scenario file itself. A sampled minimum ``d`` bounds the continuous one from
below by ``d - STEP_M / 2`` (every point of the motion is within ``STEP_M / 2`` of a
sample, and distance is 1-Lipschitz).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import shapely
import yaml
from PIL import Image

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
