"""Bench: the toolkit's default pipeline against OMPL's optimal planners at equal wall time.

Run:  /work/venv/bin/python bench/peers.py [--random 30] [--seeds 3] [--no-ompl] [--ablation]
          [--only scene:seed,...] [--rows runs.jsonl]

Scenes: the bundled scenarios (``data/*.json``, static obstacles) and ``--random``
seeded random scenes of 10-40 obstacles (``bench/scenes.py`` with the obstacle count
cycling 10, 15, ..., 40). On every scene, ``--seeds`` runs (seeds 0, 1, ...) of

* the toolkit's default pipeline, ``plan(scene, "hgamcpso", seed=s, refine=True)``
  (HGAMCPSO 50 x 100, then ``toolkit.pipeline``), its wall time measured round the
  whole call;
* OMPL's RRT*, InformedRRT*, BIT* and PRM* (``pip install ompl``, the ``peers``
  extra; skipped with a message when ``import ompl`` fails), each given the
  toolkit's **median** wall time of this run, path-length objective, the same
  exact motion validator (``bench/_ompl.py``), OMPL's raw solution path.

Every planner's path is checked by the same exact segment test,
``toolkit.geometry.certify``; lengths are divided by the exact optimum
(``toolkit.exact.exact_shortest_path``, used only for scoring). One process, one
run at a time (the machine is shared: the load average is printed).

``--ablation`` runs, instead, the toolkit alone with the pipeline's stages switched
on and off (``toolkit.pipeline.PipelineSettings``) and prints one row per variant.
``--only`` reruns single toolkit runs (``scene:seed``); ``--rows`` appends every
toolkit run (ratio, source, refinements, wall times) as JSON lines.

Targets (issue 12): the toolkit 100 % certified valid, median length/exact <= 1.0005,
worst <= 1.01, median wall time <= 0.3 s; every OMPL planner at that wall time has a
higher median or a lower valid %.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _ompl import PLANNERS, ompl_available, ompl_plan  # noqa: E402
from scenes import random_scenes  # noqa: E402

from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.geometry import certify, path_length  # noqa: E402
from toolkit.planning import plan  # noqa: E402
from toolkit.scenario import load_scenario  # noqa: E402

OBSTACLE_CYCLE = (10, 15, 20, 25, 30, 35, 40)
MEDIAN_TARGET, WORST_TARGET, WALL_TARGET_S = 1.0005, 1.01, 0.3


def bench_scenes(n_random: int):
    """[(group, scenario)]: bundled files with static obstacles, then the random scenes."""
    out = [("bundled", sc) for sc in (load_scenario(p) for p in sorted((ROOT / "data").glob("*.json")))
           if sc.polygon_set is None]  # the planners here plan among circles; maps come with issue 13
    out += [("random", s.scenario) for s in random_scenes(n_random, obstacle_cycle=OBSTACLE_CYCLE)]
    return out


def score(path, sc, exact_len):
    """(valid, length / exact) by the one exact segment check; NaN ratio when invalid."""
    ok = path is not None and bool(certify(path, sc).valid)
    return ok, (float(path_length(path)) / exact_len if ok else math.nan)


def run_toolkit(sc, seed, exact_len, pipeline=None):
    t0 = time.perf_counter()
    r = plan(sc, "hgamcpso", seed=seed, refine=True, pipeline=pipeline)
    wall = time.perf_counter() - t0
    ok, ratio = score(r.best_path_m, sc, exact_len)
    meta_ok, meta_ratio = score(r.path_m, sc, exact_len)
    return {"valid": ok, "ratio": ratio, "wall_s": wall, "meta_s": r.wall_time_s, "meta_valid": meta_ok,
            "meta_ratio": meta_ratio,
            "source": r.pipeline.source, "refinements": r.pipeline.refinements, "scene": sc.name, "seed": seed}


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else math.nan


def summary(label, rows, key="ratio", valid="valid"):
    ratios = [r[key] for r in rows if r[valid]]
    n = len(rows)
    walls = [r["wall_s"] for r in rows]
    return (f"{label:<32}{n:>5}{100 * len(ratios) / n:>8.1f}%{pct(ratios, 50):>10.5f}{pct(ratios, 90):>9.4f}"
            f"{max(ratios, default=math.nan):>9.4f}{statistics.median(walls):>9.3f}")


ABLATION = [
    ("refine the answer only", dict(screen=False, n_classes=1, max_flip_refines=0, grow_points=(), detours=())),
    ("previous default (6 restarts)", dict(screen=False, n_classes=3, restarts=6, detours=())),
    ("screened, no detours", dict(detours=())),
    ("screened, early_calls 12", dict(early_calls=12)),
    ("screened, 1 class refined", dict(n_classes=1)),
    ("screened, no flips", dict(max_flip_refines=0)),
    ("screened, 40 band steps", dict(band_iterations=40)),
    ("screened + 6 restarts x 12 it", dict(restarts=6)),
    ("default (screened)", {}),
]


def ablation(scenes, exact, seeds, rows_out=None) -> None:
    from toolkit.pipeline import PipelineSettings

    print(f"\nablation: the toolkit alone, {len(scenes)} scenes x {seeds} seeds per variant; 'x meta' is the "
          f"median wall time over the metaheuristic's own median, same process")
    print(HEADER + f"{'refines':>9}{'>1.01':>7}{'x meta':>8}")
    for label, kw in ABLATION:
        st = PipelineSettings(**kw)
        rows = [run_toolkit(sc, seed, exact[sc.name], st) for _, sc in scenes for seed in range(seeds)]
        above = sum(not (r["valid"] and r["ratio"] <= WORST_TARGET) for r in rows)
        ratio = statistics.median(r["wall_s"] for r in rows) / statistics.median(r["meta_s"] for r in rows)
        print(summary(label, rows) + f"{statistics.median(r['refinements'] for r in rows):>9.0f}{above:>7}"
              f"{ratio:>8.2f}", flush=True)
        save_rows(rows_out, rows, variant=label)


def save_rows(path, rows, **extra) -> None:
    """Append the per-run rows to ``path`` as JSON lines (nothing when path is None)."""
    if path is None:
        return
    with open(path, "a") as fh:
        for r in rows:
            fh.write(json.dumps({**extra, **{k: (None if isinstance(v, float) and math.isnan(v) else v)
                                             for k, v in r.items()}}) + "\n")


HEADER = f"{'planner':<32}{'runs':>5}{'valid':>9}{'median':>10}{'p90':>9}{'worst':>9}{'wall s':>9}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=30, help="random scenes (default 30)")
    ap.add_argument("--seeds", type=int, default=3, help="runs per scene and planner (default 3)")
    ap.add_argument("--no-ompl", action="store_true", help="skip the OMPL planners")
    ap.add_argument("--ablation", action="store_true", help="the pipeline's stages one by one (toolkit only)")
    ap.add_argument("--only", default=None,
                    help="comma-separated scene:seed runs (e.g. cluttered-28:2,random-40-seed27:0), toolkit only")
    ap.add_argument("--rows", type=Path, default=None, help="append every toolkit run as a JSON line to this file")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    load0 = os.getloadavg()[0]
    scenes = bench_scenes(args.random)
    exact = {sc.name: exact_shortest_path(sc).length_m for _, sc in scenes}
    print(f"bench/peers.py: {len(scenes)} scenes ({sum(g == 'bundled' for g, _ in scenes)} bundled, "
          f"{args.random} random of {OBSTACLE_CYCLE[0]}-{OBSTACLE_CYCLE[-1]} obstacles), {args.seeds} seeds each, "
          f"one process; load average at start {load0:.2f} on {os.cpu_count()} cores (shared machine)")

    plan(scenes[0][1], "hgamcpso", seed=99, max_iter=3, refine=True)  # warm-up: casadi import, first solve
    if args.only:
        wanted = [(n, int(k)) for n, k in (item.rsplit(":", 1) for item in args.only.split(","))]
        by_name = {sc.name: sc for _, sc in scenes}
        rows = [run_toolkit(by_name[n], k, exact[n]) for n, k in wanted]
        for r in rows:
            print(f"  {r['scene']} seed {r['seed']}: " + (f"{r['ratio']:.5f}" if r["valid"] else "no certified path")
                  + f", source {r['source']}, {r['refinements']} refinements, wall {r['wall_s']:.3f} s "
                  f"(metaheuristic {r['meta_s']:.3f} s)")
        save_rows(args.rows, rows)
        return 0
    if args.ablation:
        ablation(scenes, exact, args.seeds, args.rows)
        print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s, load average now {os.getloadavg()[0]:.2f}")
        return 0
    rows = [dict(run_toolkit(sc, seed, exact[sc.name]), group=g) for g, sc in scenes for seed in range(args.seeds)]
    save_rows(args.rows, rows)
    budget = statistics.median(r["wall_s"] for r in rows)
    meta_s = statistics.median(r["meta_s"] for r in rows)
    print(f"toolkit median wall time {budget:.3f} s (the OMPL planners' time per run); the metaheuristic alone "
          f"{meta_s:.3f} s, so the whole pipeline takes {budget / meta_s:.2f}x the metaheuristic's time")

    ok, msg = ompl_available() if not args.no_ompl else (False, "--no-ompl")
    peers = {}
    if ok:
        for name in PLANNERS:
            prow = []
            for g, sc in scenes:
                for seed in range(args.seeds):
                    o = ompl_plan(sc, name, budget, seed=seed)
                    v, ratio = score(o["path"], sc, exact[sc.name])
                    prow.append({"valid": v, "ratio": ratio, "wall_s": o["wall_s"], "group": g})
            peers[name] = prow
    else:
        print(f"OMPL planners skipped ({msg}); `pip install 'diffdrive-path-toolkit[peers]'` (the ompl wheel) to run them")

    print()
    print("length / exact optimum over valid runs; valid = certified by toolkit.geometry.certify (exact segments)")
    for group in ("bundled", "random", "all"):
        sel = (lambda r: True) if group == "all" else (lambda r, g=group: r["group"] == g)
        print(f"\n{group} scenes")
        print(HEADER)
        tk = [r for r in rows if sel(r)]
        print(summary("hgamcpso alone", tk, "meta_ratio", "meta_valid"))
        print(summary("hgamcpso + pipeline", tk))
        for name, prow in peers.items():
            print(summary(f"OMPL {name} ({budget:.2f} s)", [r for r in prow if sel(r)]))
    src = [r["source"] for r in rows]
    print(f"\npipeline answer came from: " + ", ".join(f"{s} {src.count(s)}" for s in sorted(set(src)))
          + f"; refinements per run: median {statistics.median(r['refinements'] for r in rows):.0f}, "
          f"max {max(r['refinements'] for r in rows)}")
    bad = [r for r in rows if not r["valid"] or r["ratio"] > WORST_TARGET]
    for r in bad:
        print(f"  {r['scene']} seed {r['seed']}: " + (f"{r['ratio']:.4f}" if r["valid"] else "no certified path"))

    ratios = [r["ratio"] for r in rows if r["valid"]]
    n_valid = sum(r["valid"] for r in rows)
    med, worst = pct(ratios, 50), max(ratios, default=math.nan)
    verdict = lambda c: "MET" if c else "NOT MET"  # noqa: E731
    print("\ntargets (toolkit default pipeline, all scenes):")
    print(f"  100 % certified valid: {verdict(n_valid == len(rows))} ({n_valid}/{len(rows)})")
    print(f"  median length/exact <= {MEDIAN_TARGET}: {verdict(med <= MEDIAN_TARGET)} ({med:.5f})")
    print(f"  worst length/exact <= {WORST_TARGET}: {verdict(worst <= WORST_TARGET)} ({worst:.4f})")
    print(f"  median wall time <= {WALL_TARGET_S} s: {verdict(budget <= WALL_TARGET_S)} ({budget:.3f} s, "
          f"load average now {os.getloadavg()[0]:.2f})")
    for name, prow in peers.items():
        pr = [r["ratio"] for r in prow if r["valid"]]
        pv = sum(r["valid"] for r in prow)
        beaten = pct(pr, 50) > med or pv < n_valid
        print(f"  OMPL {name} at {budget:.2f} s has a higher median or a lower valid %: {verdict(beaten)} "
              f"(median {pct(pr, 50):.5f}, valid {pv}/{len(prow)})")
    print(f"\ntotal wall time {time.perf_counter() - t_start:.1f} s, load average now {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
