"""Speed of the static planner (issue: static planning, "Performance").

Prints, in one process:
1. wall time of one run of each algorithm, 50 particles x 100 iterations, on the
   bundled paper scenario (median of --repeat runs, seeds 0..repeat-1, the variants
   run round robin seed by seed) and its ratio to GA's run of the same seed;
2. the population cost evaluated on a (P, 2n) array against the same cost
   evaluated particle by particle in a Python loop, same candidates, same process;
   and against a compiled C reference of the same arithmetic (bench/cost_ref.c, gcc
   -O3, ctypes; brute force over every segment and obstacle), in us per candidate;
4. HGAMCPSO's two call orders compared on quality (20 seeds each): 4-D Rosenbrock
   (tests/test_optimizers.py's problem) and path length on the paper scenario;
3. the cold start of `path-toolkit plan --help` and of one `path-toolkit plan`
   (fresh interpreters), and which heavy packages a plan imports.

Run: python bench/speed.py [--repeat 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from toolkit.optimizers import ALGORITHMS  # noqa: E402
from toolkit.planning import PathCost, plan  # noqa: E402
from toolkit.scenario import load_scenario  # noqa: E402


def table(headers, rows):
    cells = [list(map(str, headers))] + [list(map(str, r)) for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    out = ["  ".join(c.rjust(x) for c, x in zip(r, w)) for r in cells]
    out.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(out)


def timed_cli(args, n):
    exe = str(Path(sys.executable).with_name("path-toolkit"))
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        subprocess.run([exe, *args], check=False, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def compiled_reference(cost, X, f_pop, t_pop) -> None:
    """Section 2b: the same cost compiled from C (bench/cost_ref.c), us per candidate."""
    import ctypes
    import tempfile

    from toolkit.paths import samples_per_interval

    src = Path(__file__).with_name("cost_ref.c")
    lib_path = Path(tempfile.mkdtemp()) / "cost_ref.so"
    built = subprocess.run(["gcc", "-O3", "-march=native", "-shared", "-fPIC", "-o", str(lib_path), str(src), "-lm"],
                           capture_output=True, text=True)
    if built.returncode:
        print(f"\n2b. compiled reference skipped: gcc failed ({built.stderr.strip()[:200]})")
        return
    lib = ctypes.CDLL(str(lib_path))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.path_costs.argtypes = [ctypes.c_int, ctypes.c_int, dp, dp, dp, ctypes.c_int, ctypes.c_int, dp, dp, dp, dp,
                               ctypes.c_double, dp]
    sc = cost.scenario
    arrs = [np.ascontiguousarray(a, dtype=float) for a in (
        X, sc.start_m, sc.goal_m, sc.centers_m[:, 0], sc.centers_m[:, 1], sc.inflated_radii_m, sc.bounds_m)]
    out = np.empty(len(X))
    ptr = [a.ctypes.data_as(dp) for a in arrs]
    q = samples_per_interval(cost.n_points, cost.n_samples)

    def call():
        lib.path_costs(len(X), cost.n_points, ptr[0], ptr[1], ptr[2], q, len(sc.obstacles), ptr[3], ptr[4], ptr[5],
                       ptr[6], float(cost.beta), out.ctypes.data_as(dp))

    call()
    agree = float(np.max(np.abs(out - f_pop) / np.abs(f_pop)))
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        call()
    t_c = (time.perf_counter() - t0) / reps
    n = len(X)
    print(f"\n2b. us per candidate, population of {n} (C: gcc -O3, every segment against every obstacle; "
          f"largest relative difference from the numpy cost {agree:.1e})")
    print(table(["evaluation", "us_per_candidate", "ratio_to_C"],
                [["numpy population cost", f"{t_pop / n * 1e6:.2f}", f"{t_pop / t_c:.2f}"],
                 ["compiled C reference", f"{t_c / n * 1e6:.2f}", "1.00"]]))


def call_orders(scen, n: int = 20) -> None:
    """Section 4: the paper's two-call HGAMCPSO order against the one-call order."""
    from toolkit.optimizers import get_optimizer

    def rosenbrock(X):
        return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)

    hg = get_optimizer("hgamcpso")
    rows = []
    for label, seq in (("two calls (paper, default)", True), ("one call", False)):
        ros = np.array([hg(rosenbrock, [(-5.0, 10.0)] * 4, seed=s, sequential=seq).cost for s in range(n)])
        lengths = np.array([plan(scen, "hgamcpso", seed=s, sequential=seq).length_m for s in range(n)])
        rows.append([label, f"{np.median(ros):.3f}", f"{int(np.sum(ros > 3.0))}/{n}", f"{np.median(lengths):.3f}"])
    print(f"\n4. HGAMCPSO call orders, {n} seeds each (Rosenbrock d = 4 on [-5, 10]^4, local minimum 3.70; 3.0 is the test threshold)")
    print(table(["order", "rosenbrock_median", "above_3.0", "paper_scene_median_m"], rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    scen_file = ROOT / "data" / "paper_experiment1.json"
    scen = load_scenario(scen_file)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (shared); scenario {scen.name}; 50 particles x 100 iterations; "
          f"median of {args.repeat} seeds\n")

    plan(scen, "pso", seed=0, pop_size=10, max_iter=5)  # warm-up (imports, caches)
    rows = []
    variants = [(alg, alg, {}) for alg in ALGORITHMS] + [("hgamcpso one-call", "hgamcpso", {"sequential": False})]
    # round robin over the variants, seed by seed, so that a change of the machine's load
    # falls on every variant alike (the ratio to GA compares runs of the same round)
    runs = {label: [] for label, _, _ in variants}
    for k in range(args.repeat):
        for label, alg, kw in variants:
            runs[label].append(plan(scen, alg, seed=k, pop_size=50, max_iter=100, **kw))
    for label, _, _ in variants:
        t = statistics.median(r.wall_time_s for r in runs[label])
        to_ga = statistics.median(r.wall_time_s / g.wall_time_s for r, g in zip(runs[label], runs["ga"]))
        evals = runs[label][0].optimizer.evaluations
        rows.append([label, f"{t:.3f}", f"{to_ga:.2f}", evals, f"{t / evals * 1e6:.1f}", "yes" if t < 0.1 else "no",
                     f"{sum(r.valid for r in runs[label])}/{len(runs[label])}"])
    print("1. one run, wall time (target < 0.1 s); ratio_to_ga: median over seeds of the wall time over GA's")
    print(table(["algorithm", "wall_s", "ratio_to_ga", "evaluations", "us_per_eval", "under_0.1s", "valid"], rows))

    cost = PathCost(scen, n_points=4)
    lo, hi = np.array(cost.bounds).T
    X = np.random.default_rng(0).uniform(lo, hi, (50, 8))
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        f_pop = cost(X)
    t_pop = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps // 10):
        f_loop = np.array([cost(x[None])[0] for x in X])
    t_loop = (time.perf_counter() - t0) / (reps // 10)
    assert np.allclose(f_pop, f_loop, rtol=1e-12)
    print("\n2. cost of a population of 50 (same candidates, same results; target ratio >= 20)")
    print(table(["evaluation", "ms_per_population", "ratio"],
                [["population (P, 2n) array", f"{t_pop * 1e3:.3f}", "1.0"],
                 ["particle by particle loop", f"{t_loop * 1e3:.3f}", f"{t_loop / t_pop:.1f}x slower"]]))

    compiled_reference(cost, X, f_pop, t_pop)

    call_orders(scen)

    probe = ("import sys, time; t=time.perf_counter(); import toolkit.cli, toolkit.planning, "
             "toolkit.optimizers.hgamcpso; print(sorted(m for m in ('toppra','cvxpy','casadi','ruckig','scipy') "
             "if m in sys.modules))")
    heavy = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout.strip()
    help_s = timed_cli(["plan", "--help"], 3)
    plan_s = timed_cli(["plan", str(scen_file), "--algorithm", "hgamcpso"], 3)
    print("\n3. cold start (fresh interpreter, median of 3)")
    print(table(["command", "wall_s"], [["path-toolkit plan --help", f"{help_s:.2f}"],
                                        ["path-toolkit plan data/paper_experiment1.json", f"{plan_s:.2f}"]]))
    print(f"heavy packages loaded by a plan: {heavy} (toppra, cvxpy, casadi, ruckig load only in their stages)")


if __name__ == "__main__":
    main()
