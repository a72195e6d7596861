"""ROS map_server maps: loading, trinary semantics, errors, the exact cell union, scenario keys."""
import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from PIL import Image

from toolkit.errors import InputError
from toolkit.geometry import certify
from toolkit.maps import grid_from_pixels, grid_polygons, load_map
from toolkit.polygons import point_signed_distance, segment_signed_distance
from toolkit.scenario import load_scenario

DATA = Path(__file__).resolve().parent.parent / "data"
YAML = "image: {image}\nresolution: {res}\norigin: [{ox}, {oy}, {yaw}]\nnegate: {negate}\n" \
       "occupied_thresh: 0.65\nfree_thresh: 0.196\n"


def write_map(tmp_path, pixels, *, res=0.1, ox=1.0, oy=2.0, yaw=0.0, negate=0, image="m.pgm", extra=""):
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(tmp_path / image)
    y = tmp_path / "m.yaml"
    y.write_text(YAML.format(image=image, res=res, ox=ox, oy=oy, yaw=yaw, negate=negate) + extra)
    return y


def cell_union(grid):
    rows, cols = np.nonzero(grid.cells)
    res, (ox, oy) = grid.resolution_m, grid.origin_m
    return shapely.union_all(shapely.box(ox + cols * res, oy + rows * res, ox + (cols + 1) * res, oy + (rows + 1) * res))


def test_trinary_thresholds_negate_and_orientation(tmp_path):
    # p = (255 - v) / 255: occupied if p > 0.65 (v < 89.25), free if p < 0.196 (v > 205.02)
    row = [0, 89, 90, 205, 206, 255]
    pix = np.array([row, [255] * 6])  # top row is the largest y
    g = load_map(write_map(tmp_path, pix))
    assert g.cells.shape == (2, 6) and g.bounds_m == pytest.approx((1.0, 1.6, 2.0, 2.2))
    assert g.cells[1].tolist() == [True, True, True, True, False, False]  # occupied, occupied, unknown, unknown
    assert g.unknown[1].tolist() == [False, False, True, True, False, False]
    assert not g.cells[0].any()
    neg = load_map(write_map(tmp_path, pix, negate=1))  # p = v / 255
    assert neg.cells[1].tolist() == [False, True, True, True, True, True]  # free, unknown x2, occupied x3
    assert neg.cells[0].all()


def test_png_colour_is_the_mean_of_the_channels(tmp_path):
    rgb = np.zeros((1, 2, 3), dtype=np.uint8)
    rgb[0, 0] = (255, 255, 0)  # mean 170: unknown
    rgb[0, 1] = (255, 255, 240)  # mean 250: free
    Image.fromarray(rgb).save(tmp_path / "c.png")
    (tmp_path / "c.yaml").write_text("image: c.png\nresolution: 1\norigin: [0, 0, 0]\nnegate: 0\n"
                                     "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = load_map(tmp_path / "c.yaml")
    assert g.cells.tolist() == [[True, False]] and g.unknown.tolist() == [[True, False]]


@pytest.mark.parametrize("change, message", [
    (dict(yaw=0.3), r"origin\[2\]: a rotated map"),
    (dict(image="missing.pgm"), "image: no such file"),
    (dict(extra="treshold: 1\n"), "treshold: unknown key"),
    (dict(res=0), "resolution: must be > 0"),
    (dict(extra="mode: raw\n"), "mode: expected one of"),
    (dict(negate=2), "negate: expected 0 or 1"),
])
def test_map_errors_name_the_field(tmp_path, change, message):
    image = change.pop("image", "m.pgm")
    y = write_map(tmp_path, np.full((3, 3), 255), **change)
    if image != "m.pgm":
        y.write_text(y.read_text().replace("m.pgm", image))
    with pytest.raises(InputError, match=message):
        load_map(y)


def test_bad_thresholds_and_missing_keys(tmp_path):
    y = write_map(tmp_path, np.full((3, 3), 255))
    y.write_text(y.read_text().replace("free_thresh: 0.196", "free_thresh: 0.9"))
    with pytest.raises(InputError, match="free_thresh, occupied_thresh"):
        load_map(y)
    y.write_text("image: m.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(InputError, match="resolution: missing required key"):
        load_map(y)
    with pytest.raises(InputError, match="no such map file"):
        load_map(tmp_path / "nope.yaml")


@pytest.fixture(scope="module")
def random_grid():
    rng = np.random.default_rng(7)
    pix = np.where(rng.random((30, 40)) < 0.25, 0, 254)
    pix[0, :] = 0  # obstacle cells on the image border
    return grid_from_pixels(pix, 0.1, (-1.0, 0.5))


def test_grid_polygons_are_the_exact_union_of_cells(random_grid):
    merged = shapely.union_all([shapely.Polygon(p.vertices_m, p.holes_m) for p in grid_polygons(random_grid)])
    assert merged.symmetric_difference(cell_union(random_grid)).area == pytest.approx(0.0, abs=1e-12)


def test_grid_distances_match_the_cell_union(random_grid):
    ref = cell_union(random_grid)
    rng = np.random.default_rng(8)
    pts = rng.uniform([-1.0, 0.5], [3.0, 3.5], (3000, 2))
    d = shapely.distance(ref.boundary, shapely.points(pts))
    ref_sd = np.where(shapely.contains_xy(ref, pts[:, 0], pts[:, 1]), -d, d)
    assert np.allclose(point_signed_distance(pts, random_grid.edges)[:, 0], ref_sd, atol=1e-12)
    a = rng.uniform([-1.0, 0.5], [3.0, 3.5], (200, 2))
    b = a + rng.normal(0, 0.15, (200, 2))
    sd = segment_signed_distance(a, b, random_grid.edges)[:, 0]
    for i in range(len(a)):
        dist = ref.distance(shapely.LineString([a[i], b[i]]))
        assert (sd[i] == pytest.approx(dist, abs=1e-12)) if dist > 0 else sd[i] <= 0


def test_scenario_map_key(tmp_path, write_json):
    pix = np.full((40, 60), 254)
    pix[10:30, 28:32] = 0  # a wall across the middle, open above and below
    pix[0:5, 0:5] = 205  # unknown corner
    write_map(tmp_path, pix)
    base = {"map": "m.yaml", "start": [1.5, 4.0], "goal": [6.5, 4.0], "clearance": 0.1, "obstacles": []}
    s = load_scenario(write_json(base))
    assert s.bounds_m == pytest.approx((1.0, 7.0, 2.0, 6.0))  # from the map
    # through the wall: invalid; around it (above, in the free rows): valid
    assert not certify(np.array([[1.5, 4.0], [6.5, 4.0]]), s).valid
    around = np.array([[1.5, 4.0], [3.8, 5.5], [4.2, 5.5], [6.5, 4.0]])
    cert = certify(around, s)
    ref = cell_union(s.occupancy_grid).distance(shapely.LineString(around))
    assert cert.valid and cert.min_clearance_m == pytest.approx(ref - 0.1, abs=1e-12)
    with pytest.raises(InputError, match="start: lies inside an occupied or unknown map cell"):
        load_scenario(write_json(dict(base, start=[1.2, 5.8])))  # the unknown corner
    with pytest.raises(InputError, match="bounds: extend beyond the map"):
        load_scenario(write_json(dict(base, bounds={"x": [0, 7], "y": [2, 6]})))
    with pytest.raises(InputError, match="no such map file"):
        load_scenario(write_json(dict(base, map="other.yaml")))


def test_bundled_office_map_and_scene_load():
    s = load_scenario(DATA / "office.json")
    g = s.occupancy_grid
    assert g.resolution_m == 0.05 and g.bounds_m == pytest.approx((-0.5, 20.5, -0.5, 12.5))
    assert g.unknown.any() and (g.cells & ~g.unknown).any()
    room = load_scenario(DATA / "polygon_room.json")
    assert len(room.polygons) == 5 and len(room.obstacles) == 1
    assert json.loads((DATA / "polygon_room.json").read_text())["polygons"][0]["vertices"]


def test_indexed_point_distances_and_penetration_match_the_cell_union(monkeypatch, random_grid):
    import toolkit.polygons as tp

    monkeypatch.setattr(tp, "DENSE_PAIR_LIMIT", 1)  # force the bounding-box tree
    edges = grid_from_pixels(np.where(random_grid.cells[::-1], 0, 254), 0.1, (-1.0, 0.5)).edges
    ref = cell_union(random_grid)
    pts = np.random.default_rng(9).uniform([-1.0, 0.5], [3.0, 3.5], (2000, 2))
    d = shapely.distance(ref.boundary, shapely.points(pts))
    ref_sd = np.where(shapely.contains_xy(ref, pts[:, 0], pts[:, 1]), -d, d)
    assert np.allclose(point_signed_distance(pts, edges)[:, 0], ref_sd, atol=1e-12)
    pen = tp.polygon_penetration(pts.reshape(20, 100, 2), edges, 0.05)
    ref_pen = np.maximum(0.05 - ref_sd.reshape(20, 100).min(axis=1), 0.0)
    assert np.allclose(pen, ref_pen, atol=1e-12)
