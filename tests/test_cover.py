"""The window NLP's cover of polygons and map cells by chains of discs (toolkit.avoid.cover),
checked with shapely distances computed here."""
import math

import numpy as np
import shapely

from toolkit.avoid.cover import chain_band_m, chain_circles, entered_discs, static_cover
from toolkit.maps import grid_from_pixels
from toolkit.polygons import PolygonSet, polygon_from_vertices
from toolkit.scenario import Robot, scenario_from_dict

L_SHAPE = [[0.0, 0.0], [2.0, 0.0], [2.0, 0.4], [0.5, 0.4], [0.5, 1.5], [0.0, 1.5]]  # concave
SLIVER = [[3.0, 0.0], [4.2, 0.1], [3.0, 0.12]]  # a sharp, thin spike


def _band_points(geom, band_m, n, rng):
    """Random points closer than ``band_m`` to the boundary of ``geom`` (either side)."""
    x0, y0, x1, y1 = geom.bounds
    pts = rng.uniform([x0 - band_m, y0 - band_m], [x1 + band_m, y1 + band_m], (n, 2))
    d = shapely.distance(geom.boundary, shapely.points(pts))
    return pts[d < band_m]


def _covered(pts, centres, radius_m):
    d = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    return d.min(axis=1) <= radius_m


def test_chain_covers_the_band_of_polygon_edges():
    rng = np.random.default_rng(0)
    band, over = 0.12, 0.02
    for verts in (L_SHAPE, SLIVER):
        obst = PolygonSet.from_polygons([polygon_from_vertices(verts)])
        centres, radius, spacing = chain_circles(obst, band, over)
        assert radius == band + over
        assert spacing == 2 * math.sqrt(over * (2 * band + over))
        pts = _band_points(shapely.Polygon(verts), band, 40000, rng)
        assert len(pts) > 3000
        assert np.all(_covered(pts, centres, radius))
        # and not much more: every disc lies within band + over of the boundary
        d = shapely.distance(shapely.Polygon(verts).boundary, shapely.points(centres))
        assert np.all(d <= 1e-12)


def test_chain_covers_the_band_of_map_cells():
    # a 1-cell wall, an L of cells and a lone cell (5 cm cells); row 0 is the top of the image
    pix = np.full((30, 40), 254, dtype=np.uint8)
    pix[5:25, 10] = 0
    pix[20, 20:35] = 0
    pix[5:20, 34] = 0
    pix[10, 25] = 0
    grid = grid_from_pixels(pix, 0.05, (0.0, 0.0))
    rows, cols = np.nonzero(pix[::-1] == 0)  # row 0 at the bottom
    region = shapely.union_all(shapely.box(cols * 0.05, rows * 0.05, (cols + 1) * 0.05, (rows + 1) * 0.05))
    band, over = 0.12, 0.01
    centres, radius, _ = chain_circles(grid.edges, band, over)
    pts = _band_points(region, band, 40000, np.random.default_rng(1))
    assert len(pts) > 5000
    assert np.all(_covered(pts, centres, radius))


def test_nodes_outside_the_chain_keep_their_chords_clear():
    """Two nodes outside every disc (and outside the polygon), at most one step apart: the
    segment between them keeps the clearance plus one step's arc sagitta."""
    robot = Robot()
    c, m = 0.1, 0.02
    step = robot.max_wheel_speed_mps * robot.sample_time_s
    sag = step**2 / (16 * robot.wheel_base_m)
    band = chain_band_m(c, m, robot)
    assert band == c + m  # the default margin covers one step's chord: sqrt((c + sag)^2 + step^2/4) < c + m
    assert math.hypot(c + sag, step / 2) < band
    for verts in (L_SHAPE, SLIVER):
        poly = shapely.Polygon(verts)
        centres, radius, _ = chain_circles(PolygonSet.from_polygons([polygon_from_vertices(verts)]), band, 0.02)
        rng = np.random.default_rng(2)
        a = _band_points(poly.buffer(band + 0.05), 0.08, 60000, rng)  # near the chain's outer edge
        ang = rng.uniform(0, 2 * np.pi, len(a))
        b = a + step * rng.uniform(0.5, 1.0, (len(a), 1)) * np.column_stack([np.cos(ang), np.sin(ang)])
        ok = ~_covered(a, centres, radius) & ~_covered(b, centres, radius)
        ok &= ~shapely.contains_xy(poly, a[:, 0], a[:, 1]) & ~shapely.contains_xy(poly, b[:, 0], b[:, 1])
        segs = shapely.linestrings(np.stack([a[ok], b[ok]], axis=1))
        d = shapely.distance(poly, segs)
        assert ok.sum() > 2000 and float(d.min()) < band + 0.03  # pairs that came close were drawn
        assert float(d.min()) >= c + sag


def _room():
    return scenario_from_dict({"name": "room", "bounds": {"x": [0, 6], "y": [0, 4]}, "start": [0.5, 0.5],
                               "goal": [5.5, 3.5], "clearance": 0.1,
                               "obstacles": [{"center": [4.5, 1.0], "radius": 0.3}],
                               "polygons": [{"vertices": [[2.0, 1.0], [3.0, 1.0], [3.0, 3.0], [2.0, 3.0]]}]})


def test_cover_of_circles_alone_is_the_circles():
    sc = _room().with_changes(polygons=())
    cover = static_cover(sc, 0.02)
    assert cover.n_chain == 0 and cover.n_circles == 1
    np.testing.assert_array_equal(cover.centers_m, [[4.5, 1.0]])
    assert cover.radii_m[0] == 0.3 + 0.1 + 0.02


def test_entered_discs_names_what_the_path_came_near():
    sc = _room()
    cover = static_cover(sc, 0.02)
    assert cover.n_circles == 1 and cover.n_chain > 20
    clear = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 3.6]])
    assert entered_discs(cover, sc, clear) == []
    # through the square's left edge at y = 2, 5 cm deep
    cut = np.column_stack([np.linspace(1.5, 2.05, 56), np.full(56, 2.0)])
    rows = entered_discs(cover, sc, cut)
    assert rows and min(rows) >= cover.n_circles  # chain discs only, not the circle
    c = cover.centers_m[rows]
    assert np.all(np.abs(c[:, 0] - 2.0) < 1e-12) and np.all(np.abs(c[:, 1] - 2.0) < 0.2)
    # into the circle: its index comes first
    into = np.array([[4.5, 0.2], [4.5, 0.75]])
    assert entered_discs(cover, sc, into) == [0]
