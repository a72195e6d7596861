"""Maps and polygons: exact optimum vs brute force, timings on the bundled and a 2000 x 2000 map.

Run:  /work/venv/bin/python bench/maps.py [--quick]

Table 1, per scene: the exact optimum (``toolkit.exact_maps.exact_map_path``, median
wall time of 5 calls) against the brute-force bounds of ``tests/brute_maps.py`` (shapely
visibility graphs on sampled boundaries of the inflated obstacles: an upper bound from
nodes pushed out so every chord keeps the clearance, a lower bound from the same
sampling with obstacles shrunk by the sampling error). Scenes: the bundled office map
(``data/office.json``), the bundled polygon room (``data/polygon_room.json``) and 10 seeded
random polygon scenes (``toolkit.generate.random_polygon_scenario(seed)``, seeds 0-9).
``--quick`` samples more coarsely (bounds looser, a few seconds per scene).

Table 2: a 2020 x 1940-pixel office floor (5 x 8 copies of the floor plan of
``bench/make_office_map.py``, 0.05 m cells) written as PGM + YAML, then timed: loading it
(``load_map``), extracting the obstacle boundary (``grid_edges``), certifying a 1000-point
path along a corridor (valid) and a random walk across walls (invalid), merging the
cells into polygons (``grid_polygons``, not needed by certification), and the graded
penetration term of a population of 50 random-walk paths of 200 points
(``polygon_penetration``, for the population cost to come).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from _common import fmt_num, print_table  # noqa: E402
from brute_maps import brute_bounds  # noqa: E402
from make_office_map import YAML, office_pixels, write_pgm  # noqa: E402

from toolkit.exact_maps import exact_map_path  # noqa: E402
from toolkit.generate import random_polygon_scenario  # noqa: E402
from toolkit.geometry import certify  # noqa: E402
from toolkit.maps import grid_edges, grid_polygons, load_map  # noqa: E402
from toolkit.polygons import certify_polygons, polygon_penetration  # noqa: E402
from toolkit.scenario import load_scenario  # noqa: E402

AGREEMENT = 1e-4


def exact_table(quick: bool) -> None:
    scenes = [("office (map)", load_scenario(ROOT / "data" / "office.json"), 16 if quick else 48),
              ("polygon_room", load_scenario(ROOT / "data" / "polygon_room.json"), 32 if quick else 128)]
    scenes += [(f"random seed {k}", random_polygon_scenario(k), 32 if quick else 128) for k in range(10)]
    rows, ok_all = [], True
    for label, scen, quad in scenes:
        times = []
        for _ in range(5):
            res = exact_map_path(scen)
            times.append(res.wall_time_s)
        b = brute_bounds(scen, quad)
        below = (res.length_m - b["lower"]) / res.length_m
        above = (b["upper"] - res.length_m) / res.length_m
        agree = -1e-12 <= below <= AGREEMENT and -1e-12 <= above <= AGREEMENT
        ok_all &= agree and res.valid
        rows.append([label, fmt_num(res.length_m, 6), fmt_num(b["lower"], 6), fmt_num(b["upper"], 6),
                     f"{below:.1e}", f"{above:.1e}", "yes" if agree else "NO", str(res.valid),
                     fmt_num(statistics.median(times), 3), str(res.graph_nodes), str(quad)])
    print_table(["scene", "exact_m", "lower_m", "upper_m", "(exact-lo)/exact", "(up-exact)/exact",
                 f"within {AGREEMENT:g}", "certified", "exact_s", "nodes", "quad_segs"], rows,
                title="Exact shortest path among polygons / map cells / circles vs brute-force bounds",
                note=f"all agree and certified: {ok_all}")


def big_map_table() -> None:
    pixels = office_pixels(seed=13, tiles=(5, 8))
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        write_pgm(Path(tmp) / "office.pgm", pixels)
        (Path(tmp) / "office.yaml").write_text(YAML.format(seed=13, res=0.05, ox=-0.5, oy=-0.5))
        t0 = time.perf_counter()
        grid = load_map(Path(tmp) / "office.yaml")
        t1 = time.perf_counter()
        edges = grid_edges(grid)
        t2 = time.perf_counter()
    corridor = np.column_stack([np.linspace(1.0, 99.0, 1000), np.full(1000, 6.0)])
    cert_ok = certify_polygons(corridor, edges, 0.2)
    t3 = time.perf_counter()
    walk = np.clip(np.cumsum(rng.normal(0.0, 0.3, (1000, 2)), axis=0) + (50.0, 48.0), 0.0, 95.0)
    cert_bad = certify_polygons(walk, edges, 0.2)
    t4 = time.perf_counter()
    polys = grid_polygons(grid)
    t5 = time.perf_counter()
    population = np.cumsum(rng.normal(0.0, 0.05, (50, 200, 2)), axis=1) + rng.uniform(5.0, 90.0, (50, 1, 2))
    pen = polygon_penetration(population, edges, 0.2)
    t6 = time.perf_counter()
    rows = [
        ["load_map (PGM + YAML, thresholds)", fmt_num(t1 - t0, 3), f"{grid.shape[0]} x {grid.shape[1]} cells"],
        ["grid_edges (boundary, corners)", fmt_num(t2 - t1, 3), f"{edges.n_edges} edges, {len(edges.corner_m)} corners"],
        ["certify corridor path (1000 pts)", fmt_num(t3 - t2, 3),
         f"valid={cert_ok.valid}, min clearance {cert_ok.min_clearance_m:.4f} m"],
        ["certify random walk (1000 pts)", fmt_num(t4 - t3, 3),
         f"valid={cert_bad.valid}, min clearance {cert_bad.min_clearance_m:.4f} m"],
        ["load + edges + certify corridor", fmt_num(t3 - t0, 3), "target < 1 s"],
        ["grid_polygons (shapely union)", fmt_num(t5 - t4, 3), f"{len(polys)} polygons"],
        ["polygon_penetration, 50 paths x 200 pts", fmt_num(t6 - t5, 3), f"{int((pen > 0).sum())} paths penetrate"],
    ]
    print_table(["step", "wall_s", "result"], rows, title="2000 x 2000-cell map (one process, 1 worker)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarser brute force")
    args = ap.parse_args(argv)
    big_map_table()
    exact_table(args.quick)


if __name__ == "__main__":
    main()
