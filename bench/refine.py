"""Bench: HGAMCPSO + CasADi refinement against the exact optimum (and an OMPL RRT* baseline).

Run:  /work/venv/bin/python bench/refine.py [--random 20] [--seeds 3] [--workers 2]
                                            [--ompl-time 0.5] [--no-ompl] [--timing-runs 5]

Targets (issue "Gradient refinement with CasADi, and the exact optimum as certificate"):

* On the bundled scenarios (``data/*.json``) and ``--random`` seeded random scenes of 10-30
  obstacles (``bench/scenes.py``), HGAMCPSO with the planner's default settings
  (pop 50, 100 iterations, 4 control points, penalty cost) and ``--seeds`` seeds per scene,
  followed by ``toolkit.refinement.refine`` (default options): refined length / exact optimum
  <= 1.001 in the median and <= 1.02 in the worst case, every refined path certified
  valid (``toolkit.geometry.certify``, done by ``refine`` and re-checked here).
* Refinement time on the paper scenario < 0.3 s (median over runs); the exact solver on
  30 obstacles < 0.1 s; the metaheuristic's own time is printed beside them.
* Baseline: OMPL RRT* (``pip install ompl``; optional, skipped with a note when
  ``import ompl`` fails), ``--ompl-time`` seconds per run, path-length objective, a state
  validity checker on the inflated circles and the bounds and an exact segment-circle
  motion validator; its path is certified with ``toolkit.geometry.certify``.

Homotopy class. A run is "in the optimal class" when its refined length is within 0.1 %
of the exact optimum (``toolkit.studies.OPTIMAL_CLASS_TOL``). For the others the bench also
says *why*: it closes the refined path with the exact path reversed and counts the
loop's winding number round every obstacle centre. All zero: the refined path goes the
same way round every obstacle as the optimum, so the gap is the refinement's own
shortfall. Any non-zero: the metaheuristic's path went round some obstacle on the
other side (another homotopy class), which a local refinement cannot change.

Timing: wall-clock on a 2-core machine shared with other engineers' jobs; the planning
runs go through a process pool of ``--workers`` processes (times measured there are under
that load), the timing section re-runs serially in this process after the pool is done.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _ompl import ompl_available, ompl_plan  # noqa: E402
from scenes import random_scenes  # noqa: E402

from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.geometry import certify, path_length  # noqa: E402
from toolkit.planning import plan  # noqa: E402
from toolkit.scenario import Scenario, load_scenario  # noqa: E402
from toolkit.studies import OPTIMAL_CLASS_TOL  # noqa: E402

BUNDLED = ("paper_experiment1", "sparse_3", "cluttered_28")
MEDIAN_TARGET, WORST_TARGET = 1.001, 1.02
REFINE_TIME_TARGET_S, EXACT_TIME_TARGET_S = 0.3, 0.1


# ----------------------------------------------------------------------------- helpers


def winding_numbers(loop: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Winding number of the closed polyline ``loop`` (N, 2) round each centre (K, 2): (K,) ints."""
    if not len(centers):
        return np.zeros(0, dtype=int)
    p = np.vstack([loop, loop[:1]])
    ang = np.arctan2(p[None, :, 1] - centers[:, 1, None], p[None, :, 0] - centers[:, 0, None])  # (K, N+1)
    d = np.diff(ang, axis=1)
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return np.rint(d.sum(axis=1) / (2 * np.pi)).astype(int)


def same_class(path: np.ndarray, exact_path: np.ndarray, scenario: Scenario) -> bool:
    """True when ``path`` goes round every obstacle on the same side as ``exact_path``."""
    loop = np.vstack([path, exact_path[::-1][1:-1]])
    return bool(np.all(winding_numbers(loop, scenario.centers_m) == 0))


def pct(values, q):
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan


# ----------------------------------------------------------------------------- workers (pool)


def run_plan(task):
    """One HGAMCPSO + refinement run; classifies the result against the exact path."""
    group, sc, seed, exact_len, exact_path = task
    r = plan(sc, "hgamcpso", seed=seed, refine=True)
    ref = r.refined
    cert = certify(ref.path_m, sc)  # re-check what refine() returns
    ratio_ref = ref.length_m / exact_len
    return {
        "group": group, "scene": sc.name, "n_obs": len(sc.obstacles), "seed": seed,
        "meta_valid": bool(r.valid), "meta_ratio": r.length_m / exact_len if r.valid else math.nan,
        "refined": bool(ref.refined), "valid": bool(ref.valid and cert.valid), "ratio": ratio_ref,
        "status": ref.status, "reason": ref.reason, "iterations": ref.iterations,
        "optimal": bool(ref.valid and cert.valid and ratio_ref <= 1.0 + OPTIMAL_CLASS_TOL),
        "meta_same_class": same_class(r.path_m, exact_path, sc),
        "same_class": same_class(ref.path_m, exact_path, sc),
        "plan_s": r.wall_time_s, "refine_s": ref.wall_time_s,
    }


def run_rrtstar(task):
    """One OMPL RRT* run (time-bounded, so not repeatable); certified with toolkit.certify."""
    group, sc, seed, exact_len, time_s = task
    run = ompl_plan(sc, "RRTstar", time_s, simplify=True)
    out = {"group": group, "scene": sc.name, "seed": seed, "wall_s": run["wall_s"],
           "iterations": run["iterations"]}
    for key, path in (("raw", run["path"]), ("simplified", run["simplified"])):
        ok = path is not None and certify(path, sc).valid
        out[f"{key}_valid"] = ok
        out[f"{key}_ratio"] = float(path_length(path)) / exact_len if ok else math.nan
    # the same refinement as the metaheuristic's paths get, from RRT*'s raw path
    out["refined_valid"], out["refined_ratio"] = False, math.nan
    if out["raw_valid"]:
        from toolkit.refinement import refine

        rr = refine(run["path"], sc)
        if rr.valid and certify(rr.path_m, sc).valid:
            out["refined_valid"], out["refined_ratio"] = True, rr.length_m / exact_len
    return out


# ----------------------------------------------------------------------------- report


def summary_row(label, rows):
    meta = [r["meta_ratio"] for r in rows if r["meta_valid"]]
    ref = [r["ratio"] for r in rows if r["valid"]]
    n = len(rows)
    return (f"{label:<9}{n:>5}  {pct(meta, 50):>8.4f}{pct(meta, 90):>8.4f}{max(meta, default=math.nan):>8.4f}"
            f"{100 * len(meta) / n:>7.0f}%   {pct(ref, 50):>8.4f}{pct(ref, 90):>8.4f}{max(ref, default=math.nan):>8.4f}"
            f"{100 * len(ref) / n:>7.0f}%{100 * sum(r['optimal'] for r in rows) / n:>9.0f}%"
            f"{sum(not r['refined'] for r in rows):>9}")


def class_code(r):
    if not r["valid"]:
        return "!"
    if r["optimal"]:
        return "=" if r["same_class"] else "~"
    return "c" if r["same_class"] else "x"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="HGAMCPSO + refinement vs the exact optimum")
    ap.add_argument("--random", type=int, default=20, help="number of random scenes (default 20)")
    ap.add_argument("--seeds", type=int, default=3, help="HGAMCPSO seeds per scene (default 3: 0, 1, 2)")
    ap.add_argument("--workers", type=int, default=2, help="process-pool size (default 2)")
    ap.add_argument("--ompl-time", type=float, default=0.5, help="RRT* time per run, s (default 0.5)")
    ap.add_argument("--no-ompl", action="store_true", help="skip the OMPL baseline")
    ap.add_argument("--timing-runs", type=int, default=5, help="serial runs for the timing section (default 5)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    print(f"bench/refine.py: HGAMCPSO (defaults) + refine() vs exact optimum; {args.seeds} seeds per scene, "
          f"{args.workers} workers; load average at start {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
          "(shared machine)")

    # ---- scenes and their exact optima
    scenes = [("bundled", load_scenario(ROOT / "data" / f"{n}.json")) for n in BUNDLED]
    rnd = random_scenes(args.random)
    scenes += [("random", s.scenario) for s in rnd]
    replaced = [s for s in rnd if s.note]
    print(f"random scenes: bench/scenes.py, seeds 0-{args.random - 1}, n_obstacles cycling 10/15/20/25/30, "
          f"radii 0.15-0.45 m, clearance 0.1 m, 6 x 8 m box, start (0.75, 7.5), goal (4.7, 3.0); "
          + (f"{len(replaced)} replaced: " + "; ".join(f"scene {s.index}: {s.note} -> seed {s.seed_used}"
                                                       for s in replaced)
             if replaced else "none unreachable, none replaced"))
    exact = {}
    for _, sc in scenes:
        ex = exact_shortest_path(sc)
        exact[sc.name] = ex
    straight = sum(abs(exact[sc.name].length_m - float(np.hypot(*np.subtract(sc.goal_m, sc.start_m)))) < 1e-9
                   for g, sc in scenes if g == "random")
    if straight:
        print(f"note: in {straight} random scene(s) the straight start-goal line is free (exact = 5.9877 m)")

    # ---- planning runs
    tasks = [(g, sc, seed, exact[sc.name].length_m, exact[sc.name].path_m) for g, sc in scenes
             for seed in range(args.seeds)]
    ompl_ok, ompl_msg = ompl_available() if not args.no_ompl else (True, "")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_plan, tasks))
        t_plan = time.perf_counter() - t0
        orows = []
        if not args.no_ompl and ompl_ok:
            t1 = time.perf_counter()
            otasks = [(g, sc, seed, exact[sc.name].length_m, args.ompl_time) for g, sc in scenes
                      for seed in range(args.seeds)]
            orows = list(pool.map(run_rrtstar, otasks))
            t_ompl = time.perf_counter() - t1

    # ---- per-scene table
    print()
    print(f"per scene (ratio = length / exact; class per seed: '=' optimal class (within 0.1 % of exact), "
          f"'~' within 0.1 % but round another side, 'c' exact's class but > 0.1 %, 'x' another homotopy class, "
          f"'!' invalid)")
    print(f"{'scene':<22}{'K':>3}{'exact m':>9}{'exact ms':>9}   {'HGAMCPSO / exact':<24}{'refined / exact':<24}class")
    by_scene = {}
    for r in rows:
        by_scene.setdefault(r["scene"], []).append(r)
    for g, sc in scenes:
        rs = by_scene[sc.name]
        meta = " ".join(f"{r['meta_ratio']:.4f}" if r["meta_valid"] else "invalid" for r in rs)
        ref = " ".join(f"{r['ratio']:.4f}" if r["valid"] else "invalid" for r in rs)
        print(f"{sc.name:<22}{len(sc.obstacles):>3}{exact[sc.name].length_m:>9.4f}"
              f"{exact[sc.name].wall_time_s * 1e3:>9.1f}   {meta:<24}{ref:<24}{' '.join(class_code(r) for r in rs)}")

    # ---- summary
    print()
    print(f"summary over runs ({args.seeds} seeds per scene)    HGAMCPSO alone                    "
          f"HGAMCPSO + refine")
    print(f"{'group':<9}{'runs':>5}  {'median':>8}{'p90':>8}{'worst':>8}{'valid':>8}   {'median':>8}{'p90':>8}"
          f"{'worst':>8}{'valid':>8}{'optimal':>10}{'fallback':>9}")
    for label in ("bundled", "random"):
        print(summary_row(label, [r for r in rows if r["group"] == label]))
    print(summary_row("overall", rows))
    best = []
    for rs in by_scene.values():  # per scene, the shortest valid path of its seeds (each column on its own)
        mv = [r["meta_ratio"] for r in rs if r["meta_valid"]]
        rv = [r for r in rs if r["valid"]]
        pick = min(rv, key=lambda r: r["ratio"]) if rv else rs[0]
        best.append({"meta_valid": bool(mv), "meta_ratio": min(mv, default=math.nan), "valid": bool(rv),
                     "ratio": pick["ratio"], "optimal": pick["optimal"], "refined": pick["refined"]})
    print(summary_row(f"best of {args.seeds}", best)
          + f"   <- per scene, the shortest valid path of its {args.seeds} seeds")
    print("(valid: certified collision-free; optimal: refined within 0.1 % of exact = the optimal homotopy class; "
          "fallback: refine() returned its input unchanged)")
    fallbacks = [r for r in rows if not r["refined"]]
    for r in fallbacks:
        print(f"  fallback: {r['scene']} seed {r['seed']}: {r['status']}: {r['reason']}")
    done = [r for r in rows if r["refined"]]
    kept = sum(r["meta_same_class"] == r["same_class"] for r in done)
    print(f"refinement kept the metaheuristic's homotopy class (relative to the exact path) in {kept}/{len(done)} "
          "refined runs")

    # ---- verdict
    ref = [r["ratio"] for r in rows if r["valid"]]
    med, worst = pct(ref, 50), max(ref)
    n_valid = sum(r["valid"] for r in rows)
    worst_row = max(rows, key=lambda r: r["ratio"])
    in_cls = [r["ratio"] for r in rows if r["valid"] and r["same_class"]]
    other = [r for r in rows if r["valid"] and not r["same_class"] and not r["optimal"]]
    short = [r for r in rows if r["valid"] and r["same_class"] and not r["optimal"]]
    print()
    print("targets:")
    print(f"  median refined / exact <= {MEDIAN_TARGET}: {'MET' if med <= MEDIAN_TARGET else 'NOT MET'} ({med:.5f})")
    if worst <= WORST_TARGET:
        print(f"  worst refined / exact <= {WORST_TARGET}: MET ({worst:.4f})")
    else:
        why = ("HGAMCPSO's path went round another homotopy class (refinement is local and keeps the class)"
               if not worst_row["same_class"] else "the refinement stopped short within the optimum's class")
        print(f"  worst refined / exact <= {WORST_TARGET}: NOT MET ({worst:.4f}, {worst_row['scene']} seed "
              f"{worst_row['seed']}: {why})")
        n_over = sum(x > WORST_TARGET for x in ref)
        n_over_other = sum(r["ratio"] > WORST_TARGET and not r["same_class"] for r in rows if r["valid"])
        print(f"    {n_over} of {len(rows)} runs above {WORST_TARGET}, {n_over_other} of them in another homotopy class")
    print(f"  100 % certified valid: {'MET' if n_valid == len(rows) else 'NOT MET'} ({n_valid}/{len(rows)})")
    bad = [r for r in rows if not r["valid"]]
    if bad:
        n_meta_bad = sum(not r["meta_valid"] for r in rows)
        print(f"    HGAMCPSO returned no collision-free path in {n_meta_bad} runs; refine() repaired "
              f"{sum(not r['meta_valid'] and r['valid'] for r in rows)} of them, not "
              + ", ".join(f"{r['scene']} seed {r['seed']} ({r['status']})" for r in bad))
    print(f"  {len(other)} runs in another homotopy class, {len(short)} in the optimum's class but > 0.1 % "
          f"above it; within the optimum's class ({len(in_cls)} runs) refined / exact: median "
          f"{pct(in_cls, 50):.5f}, worst {max(in_cls, default=math.nan):.5f}")

    # ---- timing (serial, after the pool)
    print()
    print(f"timing (serial in this process; shared 2-core machine, load average now {os.getloadavg()[0]:.2f}):")
    paper = scenes[0][1]
    plan(paper, "hgamcpso", seed=99, refine=True, max_iter=5)  # warm-up: casadi import, first solve
    rt, pt = [], []
    for seed in range(args.timing_runs):
        r = plan(paper, "hgamcpso", seed=seed, refine=True)
        rt.append(r.refined.wall_time_s)
        pt.append(r.wall_time_s)
    pool_rt = [r["refine_s"] for r in rows if r["scene"] == paper.name]
    print(f"  refine() on {paper.name}: median {statistics.median(rt):.3f} s, max {max(rt):.3f} s over "
          f"{len(rt)} runs (target < {REFINE_TIME_TARGET_S} s: "
          f"{'MET' if statistics.median(rt) < REFINE_TIME_TARGET_S else 'NOT MET'}); in the pool: median "
          f"{statistics.median(pool_rt):.3f} s; HGAMCPSO itself: median {statistics.median(pt):.3f} s")
    ex_times = {}
    for g, sc in scenes:
        if len(sc.obstacles) >= 28:
            ts = []
            for _ in range(5):
                ts.append(exact_shortest_path(sc).wall_time_s)
            ex_times[sc.name] = (len(sc.obstacles), statistics.median(ts))
    t30 = [t for k, t in ex_times.values() if k == 30]
    meta30 = [r["plan_s"] for r in rows if r["n_obs"] == 30]
    ref30 = [r["refine_s"] for r in rows if r["n_obs"] == 30]
    if t30:
        print(f"  exact_shortest_path on 30 obstacles: median {statistics.median(t30) * 1e3:.1f} ms, worst "
              f"{max(t30) * 1e3:.1f} ms over {len(t30)} scenes (median of 5 calls each; target < "
              f"{EXACT_TIME_TARGET_S * 1e3:.0f} ms: {'MET' if max(t30) < EXACT_TIME_TARGET_S else 'NOT MET'}); "
              f"HGAMCPSO on them: median {statistics.median(meta30):.3f} s, refine() median "
              f"{statistics.median(ref30):.3f} s (in the pool)")
    for name, (k, t) in ex_times.items():
        if k != 30:
            print(f"  exact_shortest_path on {name} ({k} obstacles): {t * 1e3:.1f} ms")
    print(f"  planning runs: {len(rows)} in {t_plan:.1f} s wall ({args.workers} workers)")

    # ---- OMPL baseline
    print()
    if args.no_ompl:
        print("OMPL baseline: skipped (--no-ompl)")
    elif not ompl_ok:
        print(f"OMPL baseline: skipped, `import ompl` failed ({ompl_msg}); `pip install ompl` (PyPI wheels of "
              "OMPL's Python bindings) into the venv to run it")
    else:
        ver = ompl_msg
        print(f"OMPL baseline: RRT* (ompl {ver} from PyPI), {args.ompl_time} s per run, path-length objective, "
              "Python validity checker on the inflated circles and bounds + exact segment motion validator, "
              f"{args.seeds} runs per scene ({args.workers} workers; time-bounded, so not repeatable); "
              f"{len(orows)} runs in {t_ompl:.1f} s")
        print(f"{'group':<9}{'runs':>5}  {'RRT* median':>12}{'p90':>8}{'worst':>8}{'valid':>8}   "
              f"{'+simplify median':>17}{'p90':>8}{'worst':>8}   {'+refine median':>15}{'worst':>8}"
              f"{'optimal':>9}{'iters':>8}")
        for label, rs in (("bundled", [r for r in orows if r["group"] == "bundled"]),
                          ("random", [r for r in orows if r["group"] == "random"]), ("overall", orows)):
            raw = [r["raw_ratio"] for r in rs if r["raw_valid"]]
            sim = [r["simplified_ratio"] for r in rs if r["simplified_valid"]]
            rf = [r["refined_ratio"] for r in rs if r["refined_valid"]]
            opt = sum(x <= 1.0 + OPTIMAL_CLASS_TOL for x in rf)
            print(f"{label:<9}{len(rs):>5}  {pct(raw, 50):>12.4f}{pct(raw, 90):>8.4f}{max(raw, default=math.nan):>8.4f}"
                  f"{100 * len(raw) / len(rs):>7.0f}%   {pct(sim, 50):>17.4f}{pct(sim, 90):>8.4f}"
                  f"{max(sim, default=math.nan):>8.4f}   {pct(rf, 50):>15.5f}{max(rf, default=math.nan):>8.4f}"
                  f"{100 * opt / len(rs):>8.0f}%{statistics.median(r['iterations'] for r in rs):>8.0f}")
        print("(valid: an exact solution found in time and certified by toolkit.geometry.certify; +simplify: "
              "OMPL's simplifySolution() on it, all valid when RRT* is; +refine: toolkit.refinement.refine on the raw "
              "RRT* path, optimal = within 0.1 % of exact; iters: RRT* iterations, median)")
    print()
    print(f"total wall time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
