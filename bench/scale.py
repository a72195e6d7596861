"""Scale of the exact planner and of profiling (issue 10, "Scale").

Prints two tables, each row measured in a fresh interpreter (so memory figures do not
carry over between rows):
1. `exact_shortest_path` on random scenes of 100, 300 and 1000 circles (radii 0.15-0.45 m,
   clearance 0.1 m, one circle per 1.7 m^2 of a square workspace, corner to corner);
2. `make_profile(..., "toppra")` of the exact path across a 300 m x W m strip with 2000
   circles (the exact path is computed first, in another process, and not counted).

Columns: wall time, CPU time of the process (the fair figure on a loaded machine),
tracemalloc peak (numpy and Python allocations during the call) and the process's
peak resident set (interpreter, imports and everything else included).

Run: python bench/scale.py [--exact 100 300 1000] [--profile-obstacles 2000] [--width 16]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import numpy as np  # noqa: E402
from _common import fmt_num, print_table  # noqa: E402

#: Workspace area per obstacle (m^2), as in data/cluttered_28.json (48 m^2, 28 circles).
AREA_PER_OBSTACLE_M2 = 1.7


def _square_scene(n: int, seed: int):
    from toolkit.generate import random_scenario

    side = math.sqrt(n * AREA_PER_OBSTACLE_M2)
    return random_scenario(seed, n, bounds_m=(0, side, 0, side), start_m=(0.5, 0.5), goal_m=(side - 0.5, side - 0.5),
                           radius_range_m=(0.15, 0.45), max_tries=1_000_000)


def _strip_scene(n: int, length_m: float, width_m: float, seed: int):
    from toolkit.generate import random_scenario

    return random_scenario(seed, n, bounds_m=(0, length_m, 0, width_m), start_m=(0.5, width_m / 2),
                           goal_m=(length_m - 0.5, width_m / 2), radius_range_m=(0.15, 0.45), max_tries=1_000_000)


def _measure(fn):
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        out, error = fn(), ""
    except Exception as exc:  # the row reports the refusal
        out, error = None, f"{type(exc).__name__}: {exc}"
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, {"wall_s": wall, "cpu_s": cpu, "traced_peak_mb": peak / 1e6, "error": error}


def _one(kind: str, n: int, seed: int, width_m: float, path_file: str) -> dict:
    from toolkit.exact import exact_shortest_path

    if kind == "exact":
        sc = _square_scene(n, seed)
        ex, row = _measure(lambda: exact_shortest_path(sc))
        if ex is not None:
            row.update(length_m=ex.length_m, nodes=ex.graph_nodes, edges=ex.graph_edges)
    elif kind == "path":  # the exact path of the strip, saved for the profiling row
        np.save(path_file, exact_shortest_path(_strip_scene(n, 300.0, width_m, seed)).path_m)
        return {}
    else:
        from toolkit.profile import make_profile

        sc = _strip_scene(n, 300.0, width_m, seed)
        path = np.load(path_file)
        res, row = _measure(lambda: make_profile(path, sc, "toppra"))
        row["length_m"] = float(sum(math.hypot(*(b - a)) for a, b in zip(path[:-1], path[1:])))
        if res is not None:
            prof, chk, info = res
            row.update(rows=len(prof), ok=chk.ok, reason="; ".join(chk.reasons),
                       executed_clearance_m=info["executed"]["min_clearance_m"])
    row["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def _child(kind: str, n: int, seed: int, width_m: float, path_file: str = "") -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, __file__, "--one", kind, str(n), str(seed), str(width_m), path_file]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        return {"error": (r.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--exact", type=int, nargs="*", default=[100, 300, 1000])
    ap.add_argument("--profile-obstacles", type=int, nargs="*", default=[2000])
    ap.add_argument("--width", type=float, default=16.0, help="strip width (m) of the profiling scene")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        kind, n, seed, width, path_file = args.one
        print(json.dumps(_one(kind, int(n), int(seed), float(width), path_file)))
        return
    rows = []
    for n in args.exact:
        r = _child("exact", n, args.seed, args.width)
        rows.append([n, fmt_num(r.get("length_m"), 4), r.get("nodes", ""), r.get("edges", ""),
                     fmt_num(r.get("wall_s"), 2), fmt_num(r.get("cpu_s"), 2), fmt_num(r.get("traced_peak_mb"), 0),
                     fmt_num(r.get("max_rss_mb"), 0), r.get("error", "")])
    print_table(["obstacles", "length_m", "nodes", "edges", "wall_s", "cpu_s", "traced_MB", "max_rss_MB", "error"],
                rows, title=f"exact_shortest_path, random square scenes (seed {args.seed})")
    print()
    rows = []
    for n in args.profile_obstacles:
        with tempfile.TemporaryDirectory() as tmp:  # the exact path in its own process: not counted
            path_file = str(Path(tmp) / "path.npy")
            r = _child("path", n, args.seed, args.width, path_file)
            r = r if r.get("error") else _child("profile", n, args.seed, args.width, path_file)
        rows.append([n, fmt_num(r.get("length_m"), 1), r.get("rows", ""), r.get("ok", ""),
                     fmt_num(r.get("executed_clearance_m"), 4), fmt_num(r.get("wall_s"), 2), fmt_num(r.get("cpu_s"), 2),
                     fmt_num(r.get("traced_peak_mb"), 0), fmt_num(r.get("max_rss_mb"), 0),
                     (r.get("error") or r.get("reason") or "")[:90]])
    print_table(["obstacles", "path_m", "rows", "ok", "exec_clear_m", "wall_s", "cpu_s", "traced_MB", "max_rss_MB",
                 "error / reason"], rows,
                title=f"make_profile toppra, exact path across a 300 x {args.width:g} m strip (seed {args.seed})")
    print(f"\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times inflate under load; "
          "CPU time does not)")


if __name__ == "__main__":
    main()
