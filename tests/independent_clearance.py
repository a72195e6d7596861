"""The tests' own clearance check of a path against a scenario file: it uses none of the
toolkit's geometry or map loading. Circles by numpy point-segment distances; polygons by
shapely; a map by reading its YAML and image here (map_server trinary rule, unknown =
obstacle) and shapely boxes of the obstacle cells."""
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
import shapely
import yaml
from PIL import Image


def _segment_point_distance(a, b, c):
    d = b - a
    t = np.clip(np.sum((c - a) * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * d - c).T)


@lru_cache(maxsize=4)
def map_region(yaml_path: Path):
    """The union of :func:`map_cells`, prepared for repeated distance queries."""
    region = shapely.union_all(map_cells(yaml_path))
    shapely.prepare(region)
    return region


def map_cells(yaml_path: Path) -> np.ndarray:
    """Shapely boxes of the obstacle (occupied or unknown) cells of a map_server map."""
    meta = yaml.safe_load(yaml_path.read_text())
    assert meta.get("negate", 0) == 0 and meta["origin"][2] == 0
    pixels = np.asarray(Image.open(yaml_path.parent / meta["image"]).convert("L"), dtype=float)
    p = (255.0 - pixels) / 255.0
    obstacle = ~(p < meta.get("free_thresh", 0.196))  # occupied or unknown
    rows, cols = np.nonzero(obstacle)
    res, (ox, oy) = meta["resolution"], meta["origin"][:2]
    y = oy + (pixels.shape[0] - 1 - rows) * res  # the image's top row is the largest y
    return shapely.box(ox + cols * res, y, ox + (cols + 1) * res, y + res)


def min_distance_to_obstacles(scenario_file: Path, path: np.ndarray) -> float:
    """Smallest distance (m) from the polyline ``path`` to any obstacle of the scenario file
    (0 when it touches or enters one)."""
    data = json.loads(Path(scenario_file).read_text())
    assert data.get("units", "m") == "m"
    path = np.asarray(path, dtype=float)
    line = shapely.LineString(path)
    out = np.inf
    for c in data.get("obstacles", []):
        centre = np.asarray(c["center"], dtype=float)
        d = _segment_point_distance(path[:-1], path[1:], np.broadcast_to(centre, path[:-1].shape))
        out = min(out, float(d.min()) - c["radius"])
    for poly in data.get("polygons", []):
        out = min(out, shapely.Polygon(poly["vertices"]).distance(line))
    if "map" in data:
        out = min(out, map_region(Path(scenario_file).parent / data["map"]).distance(line))
    return out
