"""Maps and polygons: exact optimum vs brute force, timings on the bundled and a 2000 x 2000 map.

Run:  /work/venv/bin/python bench/maps.py [--quick] [--plan | --plan-only] [--seeds N]

Table 1, per scene: the exact optimum (``toolkit.exact_maps.exact_map_path``, median
wall time of 5 calls) against the brute-force bounds of ``tests/brute_maps.py`` (shapely
visibility graphs on sampled boundaries of the inflated obstacles: an upper bound from
nodes pushed out so every chord keeps the clearance, a lower bound from the same
sampling with obstacles shrunk by the sampling error). Scenes: the bundled office map
(``data/office.json``), the bundled polygon room (``data/polygon_room.json``) and 10 seeded
random polygon scenes (``toolkit.generate.random_polygon_scenario(seed)``, seeds 0-9).
``--quick`` samples more coarsely (bounds looser, a few seconds per scene).

Table 3 (``--plan``): ``toolkit.plan(scenario, seed=k, refine=True)`` (HGAMCPSO, the
command line's ``plan --refine`` defaults) on the bundled office map and the 10 seeded random
polygon scenes, seeds 0-2 (``--seeds``), plus the polygon room as an extra row. Per scene: how
many runs' answers (``best_path_m``) pass ``toolkit.certify``, their length over the exact
optimum (the exact solver is called only for this ratio, never by the planner), the wall
time of the whole call, and where the answer came from (``PipelineReport.source``: the
metaheuristic's answer, another class, a side flip, or the grid route). ``--plan-only``
skips tables 1-2.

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


def plan_table(seeds: int) -> None:
    from collections import Counter

    from toolkit.planning import plan

    scenes = [("office (map)", load_scenario(ROOT / "data" / "office.json"))]
    scenes += [(f"random seed {k}", random_polygon_scenario(k)) for k in range(10)]
    extra = [("polygon_room (extra)", load_scenario(ROOT / "data" / "polygon_room.json"))]
    rows, ratios, valid, walls, sources = [], [], [], [], Counter()
    for label, scen in scenes + extra:
        exact = exact_map_path(scen).length_m
        r_s, v_s, w_s, src = [], [], [], Counter()
        for seed in range(seeds):
            t0 = time.perf_counter()
            res = plan(scen, seed=seed, refine=True)
            w_s.append(time.perf_counter() - t0)
            path = res.best_path_m
            v_s.append(bool(res.best_valid and certify(path, scen).valid))
            r_s.append(float(np.sum(np.hypot(*np.diff(path, axis=0).T))) / exact)
            src[res.pipeline.source] += 1
        if not label.endswith("(extra)"):
            ratios += r_s
            valid += v_s
            walls += w_s
            sources += src
        rows.append([label, fmt_num(exact, 4), f"{sum(v_s)}/{seeds}", fmt_num(statistics.median(r_s), 6),
                     fmt_num(max(r_s), 6), fmt_num(statistics.median(w_s), 2),
                     ", ".join(f"{k} {n}" for k, n in sorted(src.items()))])
        print(f"  {label}: done", file=sys.stderr, flush=True)
    rows.append(["ALL (office + 10 random)", "", f"{sum(valid)}/{len(valid)} = {100 * sum(valid) / len(valid):.0f} %",
                 fmt_num(statistics.median(ratios), 6), fmt_num(max(ratios), 6), fmt_num(statistics.median(walls), 2),
                 ", ".join(f"{k} {n}" for k, n in sorted(sources.items()))])
    print_table(["scene", "exact_m", "certified", "median length/exact", "worst length/exact", "median wall_s",
                 "answer from"], rows,
                title=f"plan(..., refine=True), HGAMCPSO defaults, seeds 0-{seeds - 1} (one process, 1 worker)",
                note="targets: 100 % certified, median length/exact <= 1.001")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarser brute force")
    ap.add_argument("--plan", action="store_true", help="also table 3, the planner on the map and polygon scenes")
    ap.add_argument("--plan-only", action="store_true", help="only table 3")
    ap.add_argument("--seeds", type=int, default=3, help="planner seeds per scene in table 3 (default 3)")
    args = ap.parse_args(argv)
    if not args.plan_only:
        big_map_table()
        exact_table(args.quick)
    if args.plan or args.plan_only:
        plan_table(args.seeds)


if __name__ == "__main__":
    main()
