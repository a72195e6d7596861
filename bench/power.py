"""Bench: the paper's hybrid claim with power, split into class and within-class effects.

Run:  /work/venv/bin/python bench/power.py [--n 300] [--scheduler ADDRESS] [--workers 2]
      [--chunk 25] [--resamples 2000]

The paper claims the hybrids (HFAMCPSO, HGAMCPSO) shorten the path by 0.14-0.82 %
against their parents. A path's length over the exact optimum mixes two things:
whether the run reached the optimal homotopy class (its winding signature,
``toolkit.homotopy.winding_signatures``, equals the exact path's) and, if it did, how
far it stopped above the optimum (the within-class gap, length / exact - 1). For each
algorithm (paper scene, 50 x 100, default settings, seeds 1 .. n: the first 20 are
Table I's runs), this bench prints P(optimal class) and the median within-class gap
with 95 % bootstrap intervals (``scipy.stats.bootstrap``, BCa for one sample,
percentile for differences), and for each hybrid-parent pair the differences with
intervals, at Table I's n = 20 and at the full n.

Power. For a two-sided test at alpha = 0.05 and power 0.8 of a difference delta
between two means with standard deviations s1, s2 (normal approximation),
n per group = (z_0.975 + z_0.8)^2 (s1^2 + s2^2) / delta^2. The bench prints it, with
the standard deviations of its own runs, for delta = 0.5 % of the exact length on
(a) the whole length ratio, (b) the within-class gap, and (c) P(optimal class) with
the delta that moves the mean length by 0.5 % (0.005 / mean excess of the
wrong-class runs); and the power its n achieves for each.

Runs go to Dask: a ``distributed.LocalCluster`` of ``--workers`` processes here, or
the scheduler at ``--scheduler`` (a real cluster runs the same code; the workers need
this repository on their PYTHONPATH).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ALGORITHMS = ("fa", "ga", "mcpso", "hfamcpso", "hgamcpso")
PAIRS = [("hfamcpso", "fa"), ("hfamcpso", "mcpso"), ("hgamcpso", "ga"), ("hgamcpso", "mcpso")]
EFFECT = 0.005  # the effect to detect: 0.5 % of the exact length
ALPHA, POWER = 0.05, 0.8
TABLE1_N = 20


def run_chunk(scenario_path: str, algorithm: str, seeds: list[int]) -> list[dict]:
    """Runs of one algorithm (a Dask task): ratio to the exact optimum and class membership."""
    from toolkit.exact import exact_shortest_path
    from toolkit.homotopy import winding_signatures
    from toolkit.planning import plan
    from toolkit.scenario import load_scenario

    sc = load_scenario(scenario_path)
    ex = exact_shortest_path(sc)
    ex_sig = winding_signatures(ex.path_m[None], sc.start_m, sc.goal_m, sc.centers_m)[0]
    out = []
    for seed in seeds:
        r = plan(sc, algorithm, seed=seed)
        sig = winding_signatures(r.path_m[None], sc.start_m, sc.goal_m, sc.centers_m)[0]
        out.append({"algorithm": algorithm, "seed": seed, "valid": bool(r.valid),
                    "ratio": r.length_m / ex.length_m if r.valid else math.inf,
                    "optimal_class": bool(r.valid and np.array_equal(sig, ex_sig))})
    return out


# ----------------------------------------------------------------------------- statistics


def _ci(data, statistic, resamples, seed, method="BCa"):
    from scipy.stats import bootstrap

    if any(len(d) < 2 for d in data) or all(np.ptp(d) == 0 for d in data):
        v = statistic(*data)
        return v, v
    res = bootstrap(data, statistic, n_resamples=resamples, method=method, vectorized=False,
                    random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def split(rows):
    """(class indicator (n,), within-class gaps in %, finite ratios) of one algorithm's runs."""
    cls = np.array([r["optimal_class"] for r in rows], dtype=float)
    gaps = np.array([100.0 * (r["ratio"] - 1.0) for r in rows if r["optimal_class"]])
    ratio = np.array([r["ratio"] for r in rows])
    return cls, gaps, ratio


def n_needed(s1, s2, delta):
    from scipy.stats import norm

    z = norm.ppf(1 - ALPHA / 2) + norm.ppf(POWER)
    return math.inf if delta <= 0 else z * z * (s1 * s1 + s2 * s2) / (delta * delta)


def power_at(n1, n2, s1, s2, delta):
    from scipy.stats import norm

    se = math.sqrt(s1 * s1 / max(n1, 1) + s2 * s2 / max(n2, 1))
    return float(norm.cdf(delta / se - norm.ppf(1 - ALPHA / 2))) if se > 0 else 1.0


def fmt_ci(v, lo, hi, digits=3):
    return f"{v:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}]"


def med(x):
    return float(np.median(x))


def pair_table(by_alg, n, resamples):
    print(f"\nhybrid - parent at n = {n} per algorithm (95 % bootstrap intervals; negative = hybrid better)")
    print(f"{'pair':<20}{'median length diff %':>30}{'P(optimal class) diff':>32}{'within-class gap diff, pp':>34}")
    for h, p in PAIRS:
        ch, gh, rh = split(by_alg[h][:n])
        cp, gp, rp = split(by_alg[p][:n])
        rhf, rpf = np.where(np.isfinite(rh), rh, 10.0), np.where(np.isfinite(rp), rp, 10.0)
        d_len = lambda a, b: 100.0 * (med(a) - med(b)) / med(b)  # noqa: E731
        L = fmt_ci(d_len(rhf, rpf), *_ci((rhf, rpf), d_len, resamples, 1, "percentile"), 2)
        d_p = lambda a, b: float(np.mean(a) - np.mean(b))  # noqa: E731
        P = fmt_ci(d_p(ch, cp), *_ci((ch, cp), d_p, resamples, 2, "percentile"), 3)
        if len(gh) >= 2 and len(gp) >= 2:
            d_g = lambda a, b: med(a) - med(b)  # noqa: E731
            G = fmt_ci(d_g(gh, gp), *_ci((gh, gp), d_g, resamples, 3, "percentile"), 3)
        else:
            G = "too few in class"
        print(f"{h + ' vs ' + p:<20}{L:>30}{P:>32}{G:>34}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300, help="runs per algorithm (seeds 1 .. n; default 300)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (default: a LocalCluster)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    ap.add_argument("--chunk", type=int, default=25, help="runs per Dask task (default 25)")
    ap.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    ap.add_argument("--scenario", default=str(ROOT / "data" / "paper_experiment1.json"))
    args = ap.parse_args(argv)
    from distributed import Client, LocalCluster

    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    t0 = time.perf_counter()
    if args.scheduler:
        client, where = Client(args.scheduler), f"scheduler {args.scheduler}"
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client, where = Client(cluster), f"LocalCluster, {args.workers} workers"
    print(f"bench/power.py: {len(ALGORITHMS)} algorithms x {args.n} runs on {Path(args.scenario).name} "
          f"(50 x 100, defaults, seeds 1-{args.n}), Dask {where}; load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores (shared machine)")
    seeds = list(range(1, args.n + 1))
    futures = [client.submit(run_chunk, args.scenario, a, seeds[i:i + args.chunk], pure=False)
               for a in ALGORITHMS for i in range(0, args.n, args.chunk)]
    rows = [r for f in futures for r in f.result()]
    client.close()
    by_alg = {a: sorted((r for r in rows if r["algorithm"] == a), key=lambda r: r["seed"]) for a in ALGORITHMS}
    print(f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s")

    print(f"\nper algorithm, n = {args.n} (95 % BCa bootstrap intervals)")
    print(f"{'algorithm':<10}{'valid':>7}{'P(optimal class)':>28}{'median within-class gap %':>34}"
          f"{'median length/exact':>22}{'wrong-class excess %':>22}")
    for a in ALGORITHMS:
        cls, gaps, ratio = split(by_alg[a])
        P = fmt_ci(cls.mean(), *_ci((cls,), np.mean, args.resamples, 4), 3)
        G = fmt_ci(med(gaps), *_ci((gaps,), np.median, args.resamples, 5), 4) if len(gaps) >= 2 else "-"
        wrong = [100 * (r["ratio"] - 1) for r in by_alg[a] if r["valid"] and not r["optimal_class"]]
        print(f"{a:<10}{sum(r['valid'] for r in by_alg[a]):>7}{P:>28}{G:>34}{med(ratio):>22.4f}"
              f"{(med(wrong) if wrong else math.nan):>22.2f}")

    pair_table(by_alg, min(TABLE1_N, args.n), args.resamples)
    if args.n > TABLE1_N:
        pair_table(by_alg, args.n, args.resamples)

    print(f"\npower for a {100 * EFFECT:.1f} % effect (two-sided alpha {ALPHA}, power {POWER}; normal approximation, "
          f"n = (z_{1 - ALPHA / 2:.3f} + z_{POWER}) ^ 2 (s1^2 + s2^2) / delta^2, s from these runs)")
    print(f"{'pair':<20}{'length ratio: n needed':>24}{'power at n':>12}{'gap: n in class':>18}{'power':>8}"
          f"{'P(class): delta':>17}{'n needed':>10}{'power':>8}")
    for h, p in PAIRS:
        ch, gh, rh = split(by_alg[h])
        cp, gp, rp = split(by_alg[p])
        rhf, rpf = rh[np.isfinite(rh)], rp[np.isfinite(rp)]
        s1, s2 = float(np.std(rhf, ddof=1)), float(np.std(rpf, ddof=1))
        n_len = n_needed(s1, s2, EFFECT)
        pw_len = power_at(len(rhf), len(rpf), s1, s2, EFFECT)
        g1, g2 = float(np.std(gh / 100, ddof=1)), float(np.std(gp / 100, ddof=1))
        n_gap = n_needed(g1, g2, EFFECT)
        pw_gap = power_at(len(gh), len(gp), g1, g2, EFFECT)
        excess = np.concatenate([rh[np.isfinite(rh) & (ch == 0)], rp[np.isfinite(rp) & (cp == 0)]]) - 1.0
        d_cls = EFFECT / float(np.mean(excess)) if len(excess) else math.nan
        pbar = 0.5 * (ch.mean() + cp.mean())
        sp = math.sqrt(pbar * (1 - pbar))
        n_cls = n_needed(sp, sp, d_cls)
        pw_cls = power_at(len(ch), len(cp), sp, sp, d_cls)
        print(f"{h + ' vs ' + p:<20}{n_len:>24.0f}{pw_len:>12.2f}{n_gap:>18.0f}{pw_gap:>8.2f}"
              f"{d_cls:>17.3f}{n_cls:>10.0f}{pw_cls:>8.2f}")
    print("(length ratio: the whole result; gap: the within-class gap, n counted in the class; P(class): "
          "the change in P(optimal class) that moves the mean length by 0.5 %)")
    print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
