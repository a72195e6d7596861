"""Bench: the paper's hybrid claim with power, split into class and within-class effects.

Run:  /work/venv/bin/python bench/power.py [--n 300] [--out FILE] [--resume]
      [--scheduler ADDRESS] [--workers 2] [--chunk 25] [--resamples 2000]
      /work/venv/bin/python bench/power.py --analyse-only --out FILE [--n N]

The paper claims the hybrids (HFAMCPSO, HGAMCPSO) shorten the path by 0.14-0.82 %
against their parents. A path's length over the exact optimum mixes two things:
whether the run reached the optimal homotopy class (its winding signature,
``toolkit.homotopy.winding_signatures``, equals the exact path's) and, if it did, how
far it stopped above the optimum (the within-class gap, length / exact - 1). For each
algorithm (paper scene, 50 x 100, default settings, seeds 1 .. n: the first 20 are
Table I's runs), this bench prints P(optimal class) and the median within-class gap
with 95 % bootstrap intervals (``scipy.stats.bootstrap``, BCa for one sample,
percentile for differences), and for each hybrid-parent pair the differences with
intervals, at Table I's n = 20 and at the n analysed.

Power. For a two-sided test at alpha = 0.05 and power 0.8 of a difference delta
between two means with standard deviations s1, s2 (normal approximation),
n per group = (z_0.975 + z_0.8)^2 (s1^2 + s2^2) / delta^2. The bench prints it, with
the standard deviations of its own runs, for delta = 0.5 % of the exact length on
(a) the whole length ratio, (b) the within-class gap, counted inside the class and in
runs per algorithm through the observed class rates p1, p2
(n = z^2 (s1^2 / p1 + s2^2 / p2) / delta^2), and (c) P(optimal class) with the delta
that moves the mean length by 0.5 % (0.005 / mean excess of the wrong-class runs);
the power the n analysed achieves for each; and the study's n: the largest n needed
over the pairs for P(class) and for the gap.

Long runs. Every finished chunk's rows are appended to ``--out`` (JSON lines, flushed;
the first line holds the settings). ``--resume`` skips the (algorithm, seed) pairs the
file already holds and refuses a file made with other settings. Chunks are submitted
in seed order, interleaved across the five algorithms, at most a few in flight, so a
run stopped early leaves a balanced prefix: the analysis uses seeds 1 .. n_done, the
seeds every algorithm finished. ``--analyse-only`` prints the tables from the file (or
its gzipped copy).

Runs go to Dask: a ``distributed.LocalCluster`` of ``--workers`` processes here, or
the scheduler at ``--scheduler`` (a real cluster runs the same code; the workers need
this repository on their PYTHONPATH).
"""
from __future__ import annotations

import argparse
import json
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
IN_FLIGHT_PER_WORKER = 2  # chunks queued per worker: keeps the finished prefix balanced
PROGRESS_EVERY_S = 60.0


def run_chunk(scenario_path: str, algorithm: str, seeds: list[int], pop_size: int = 50,
              max_iter: int = 100) -> list[dict]:
    """Runs of one algorithm (a Dask task): ratio to the exact optimum (None when invalid)
    and class membership."""
    from toolkit.exact import exact_shortest_path
    from toolkit.homotopy import winding_signatures
    from toolkit.planning import plan
    from toolkit.scenario import load_scenario

    sc = load_scenario(scenario_path)
    ex = exact_shortest_path(sc)
    ex_sig = winding_signatures(ex.path_m[None], sc.start_m, sc.goal_m, sc.centers_m)[0]
    out = []
    for seed in seeds:
        r = plan(sc, algorithm, seed=seed, pop_size=pop_size, max_iter=max_iter)
        sig = winding_signatures(r.path_m[None], sc.start_m, sc.goal_m, sc.centers_m)[0]
        out.append({"algorithm": algorithm, "seed": seed, "valid": bool(r.valid),
                    "ratio": float(r.length_m / ex.length_m) if r.valid else None,
                    "optimal_class": bool(r.valid and np.array_equal(sig, ex_sig))})
    return out


# ----------------------------------------------------------------------------- rows file


def settings_header(scenario_path: str, pop_size: int, max_iter: int) -> dict:
    """What a rows file's runs depend on (resume refuses a file with other settings)."""
    return {"settings": {"scenario": Path(scenario_path).name, "pop_size": pop_size,
                         "max_iter": max_iter, "algorithms": list(ALGORITHMS)}}


def read_rows(path: Path) -> tuple[dict | None, list[dict]]:
    """(settings header, rows) of a rows file; an unterminated last line (a run killed
    mid-write) is ignored, a repeated (algorithm, seed) keeps its first row. A ``.gz`` file
    (an archived copy) is read the same way."""
    if not path.exists():
        return None, []
    if path.suffix == ".gz":
        import gzip

        lines = gzip.decompress(path.read_bytes()).decode().split("\n")
    else:
        lines = path.read_text().split("\n")
    complete = lines[:-1]  # text after the last newline is unfinished
    header, rows, seen = None, [], set()
    for i, line in enumerate(complete):
        if not line.strip():
            continue
        item = json.loads(line)
        if i == 0 and "settings" in item:
            header = item
            continue
        key = (item["algorithm"], item["seed"])
        if key not in seen:
            seen.add(key)
            item["ratio"] = math.inf if item["ratio"] is None else float(item["ratio"])
            rows.append(item)
    return header, rows


def open_rows(path: Path, header: dict, resume: bool):
    """The rows file opened for appending, after checking (resume) or writing its header."""
    if path.exists() and path.stat().st_size > 0:
        if not resume:
            raise SystemExit(f"bench/power.py: {path} exists; pass --resume to continue it")
        old, _ = read_rows(path)
        if old != header:
            raise SystemExit(f"bench/power.py: {path} was made with {old}, not {header}")
        text = path.read_bytes()
        if not text.endswith(b"\n"):  # drop an unfinished last line before appending
            with open(path, "r+b") as f:
                f.truncate(text.rfind(b"\n") + 1)
        return open(path, "a")
    path.parent.mkdir(parents=True, exist_ok=True)
    f = open(path, "w")
    f.write(json.dumps(header) + "\n")
    f.flush()
    return f


def chunk_plan(n: int, chunk: int, done: set) -> list[tuple[str, list[int]]]:
    """(algorithm, seeds) tasks for seeds 1 .. n not in ``done``, in seed order, the five
    algorithms interleaved within each block of ``chunk`` seeds."""
    tasks = []
    for start in range(1, n + 1, chunk):
        block = range(start, min(start + chunk, n + 1))
        for a in ALGORITHMS:
            seeds = [s for s in block if (a, s) not in done]
            if seeds:
                tasks.append((a, seeds))
    return tasks


def balanced_prefix(rows: list[dict], n_max: int | None = None) -> tuple[int, dict]:
    """(n_done, rows per algorithm for seeds 1 .. n_done): n_done is the largest n such
    that every algorithm finished every seed 1 .. n (capped at ``n_max``)."""
    seeds = {a: {r["seed"] for r in rows if r["algorithm"] == a} for a in ALGORITHMS}
    n_done = 0
    while all(n_done + 1 in s for s in seeds.values()) and (n_max is None or n_done < n_max):
        n_done += 1
    by_alg = {a: sorted((r for r in rows if r["algorithm"] == a and r["seed"] <= n_done),
                        key=lambda r: r["seed"]) for a in ALGORITHMS}
    return n_done, by_alg


def _progress(done_now, total, n_before, t0):
    elapsed = time.perf_counter() - t0
    rate = (done_now - n_before) / elapsed if elapsed > 0 else 0.0
    eta = (total - done_now) / rate if rate > 0 else math.inf
    print(f"  {done_now}/{total} runs done ({done_now - n_before} this session), {rate:.2f} runs/s, "
          f"ETA {eta / 3600:.1f} h, load average {os.getloadavg()[0]:.2f}", flush=True)


def run_study(client, scenario_path: str, n: int, out: Path, *, chunk: int, pop_size: int,
              max_iter: int, resume: bool, in_flight: int) -> None:
    """Run the missing (algorithm, seed) pairs on ``client``, appending rows to ``out``."""
    from distributed import wait

    header = settings_header(scenario_path, pop_size, max_iter)
    f = open_rows(out, header, resume)
    _, old = read_rows(out)
    done = {(r["algorithm"], r["seed"]) for r in old}
    tasks = chunk_plan(n, chunk, done)
    total = len(ALGORITHMS) * n
    n_before = sum(1 for a, s in done if s <= n)
    done_now, t0, last = n_before, time.perf_counter(), time.perf_counter()
    print(f"{n_before} of {total} runs already in {out}; {sum(len(s) for _, s in tasks)} to run "
          f"in {len(tasks)} chunks", flush=True)
    pending, queue = set(), list(reversed(tasks))
    try:
        while queue or pending:
            while queue and len(pending) < in_flight:
                a, seeds = queue.pop()
                pending.add(client.submit(run_chunk, scenario_path, a, seeds, pop_size, max_iter,
                                          pure=False))
            finished, pending = wait(pending, return_when="FIRST_COMPLETED")
            for fut in finished:
                rows = fut.result()
                f.write("".join(json.dumps(r) + "\n" for r in rows))
                done_now += len(rows)
            f.flush()
            os.fsync(f.fileno())
            if time.perf_counter() - last >= PROGRESS_EVERY_S or not (queue or pending):
                _progress(done_now, total, n_before, t0)
                last = time.perf_counter()
    finally:
        f.close()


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
    return math.inf if not delta > 0 else z * z * (s1 * s1 + s2 * s2) / (delta * delta)


def power_at(n1, n2, s1, s2, delta):
    from scipy.stats import norm

    se = math.sqrt(s1 * s1 / max(n1, 1) + s2 * s2 / max(n2, 1))
    if not (se > 0 and math.isfinite(se) and delta > 0):
        return math.nan  # degenerate spread or effect: no power figure, not a perfect one
    return float(norm.cdf(delta / se - norm.ppf(1 - ALPHA / 2)))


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


def algorithm_table(by_alg, n, resamples):
    print(f"\nper algorithm, n = {n} (95 % BCa bootstrap intervals)")
    print(f"{'algorithm':<10}{'valid':>7}{'P(optimal class)':>28}{'median within-class gap %':>34}"
          f"{'median length/exact':>22}{'wrong-class excess %':>22}")
    for a in ALGORITHMS:
        cls, gaps, ratio = split(by_alg[a])
        P = fmt_ci(cls.mean(), *_ci((cls,), np.mean, resamples, 4), 3)
        G = fmt_ci(med(gaps), *_ci((gaps,), np.median, resamples, 5), 4) if len(gaps) >= 2 else "-"
        wrong = [100 * (r["ratio"] - 1) for r in by_alg[a] if r["valid"] and not r["optimal_class"]]
        print(f"{a:<10}{sum(r['valid'] for r in by_alg[a]):>7}{P:>28}{G:>34}{med(ratio):>22.4f}"
              f"{(med(wrong) if wrong else math.nan):>22.2f}")


def _sd(x):
    return float(np.std(x, ddof=1)) if len(x) >= 2 else math.nan


def pair_power(rows_h, rows_p, n):
    """Power figures of one pair at n runs per algorithm (see the module docstring)."""
    ch, gh, rh = split(rows_h)
    cp, gp, rp = split(rows_p)
    rhf, rpf = rh[np.isfinite(rh)], rp[np.isfinite(rp)]
    s1, s2 = _sd(rhf), _sd(rpf)
    g1, g2 = _sd(gh / 100), _sd(gp / 100)
    p1, p2 = float(ch.mean()), float(cp.mean())
    excess = np.concatenate([rh[np.isfinite(rh) & (ch == 0)], rp[np.isfinite(rp) & (cp == 0)]]) - 1.0
    d_cls = EFFECT / float(np.mean(excess)) if len(excess) else math.nan
    if not p1 + p2 > 0:
        d_cls = math.nan  # no run in the class: P's spread is unknown
    sp = math.sqrt(0.5 * (p1 + p2) * (1 - 0.5 * (p1 + p2)))
    runs_gap = n_needed(g1 / math.sqrt(p1), g2 / math.sqrt(p2), EFFECT) if p1 > 0 and p2 > 0 else math.inf
    return {"n_len": n_needed(s1, s2, EFFECT), "pw_len": power_at(len(rhf), len(rpf), s1, s2, EFFECT),
            "n_gap_in_class": n_needed(g1, g2, EFFECT), "n_gap_runs": runs_gap,
            "pw_gap": power_at(len(gh), len(gp), g1, g2, EFFECT),
            "d_cls": d_cls, "n_cls": n_needed(sp, sp, d_cls), "pw_cls": power_at(n, n, sp, sp, d_cls)}


def power_table(by_alg, n):
    print(f"\npower for a {100 * EFFECT:.1f} % effect at n = {n} (two-sided alpha {ALPHA}, power {POWER}; "
          f"normal approximation, n = (z_{1 - ALPHA / 2:.3f} + z_{POWER}) ^ 2 (s1^2 + s2^2) / delta^2, "
          "s from these runs)")
    print(f"{'pair':<20}{'length ratio: n needed':>24}{'power at n':>12}{'gap: n in class':>18}"
          f"{'n runs':>8}{'power':>8}{'P(class): delta':>17}{'n needed':>10}{'power':>8}")
    study_n = 0.0
    for h, p in PAIRS:
        f = pair_power(by_alg[h], by_alg[p], n)
        for need in (f["n_cls"], f["n_gap_runs"]):  # NaN propagates: an unknown need is no bound
            study_n = need if math.isnan(need) or need > study_n else study_n
        print(f"{h + ' vs ' + p:<20}{f['n_len']:>24.0f}{f['pw_len']:>12.2f}{f['n_gap_in_class']:>18.0f}"
              f"{f['n_gap_runs']:>8.0f}{f['pw_gap']:>8.2f}{f['d_cls']:>17.3f}{f['n_cls']:>10.0f}{f['pw_cls']:>8.2f}")
    print("(length ratio: the whole result; gap: the within-class gap, n counted in the class and in runs "
          "per algorithm via the class rates; P(class): the change in P(optimal class) that moves the mean "
          "length by 0.5 %)")
    print(f"study n (largest n needed over the pairs for P(class) and for the gap, in runs per algorithm): "
          f"{study_n:.0f}")


def analyse(rows: list[dict], n_max: int | None, resamples: int) -> int:
    """Print the tables for the balanced prefix of ``rows``; returns n analysed."""
    n, by_alg = balanced_prefix(rows, n_max)
    print(f"balanced prefix: seeds 1-{n} finished by all {len(ALGORITHMS)} algorithms "
          f"({len(rows)} rows in the file)")
    if n < 2:
        print("too few runs to analyse")
        return n
    algorithm_table(by_alg, n, resamples)
    pair_table(by_alg, min(TABLE1_N, n), resamples)
    if n > TABLE1_N:
        pair_table(by_alg, n, resamples)
    power_table(by_alg, n)
    return n


def _client(args):
    from distributed import Client, LocalCluster

    if args.scheduler:
        return Client(args.scheduler), f"scheduler {args.scheduler}", None
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster), f"LocalCluster, {args.workers} workers", cluster


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=None, help="runs per algorithm (seeds 1 .. n; default 300); "
                    "with --analyse-only, the most seeds analysed (default: all balanced)")
    ap.add_argument("--out", default=None, help="rows file, JSON lines (default: a temporary file)")
    ap.add_argument("--resume", action="store_true", help="continue --out, skipping its finished runs")
    ap.add_argument("--analyse-only", action="store_true", help="print the tables from --out, run nothing")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (default: a LocalCluster)")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes (default 2)")
    ap.add_argument("--chunk", type=int, default=25, help="runs per Dask task (default 25)")
    ap.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    ap.add_argument("--pop-size", type=int, default=50, help="population (default 50, the paper's)")
    ap.add_argument("--max-iter", type=int, default=100, help="iterations (default 100, the paper's)")
    ap.add_argument("--scenario", default=str(ROOT / "data" / "paper_experiment1.json"))
    args = ap.parse_args(argv)
    if args.analyse_only:
        if not args.out:
            ap.error("--analyse-only needs --out")
        header, rows = read_rows(Path(args.out))
        print(f"bench/power.py --analyse-only {args.out}: {header}")
        analyse(rows, args.n, args.resamples)
        return 0

    args.n = 300 if args.n is None else args.n
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    if args.out is None:
        import tempfile

        args.out = os.path.join(tempfile.mkdtemp(prefix="power-"), "rows.jsonl")
    out = Path(args.out)
    t0 = time.perf_counter()
    client, where, cluster = _client(args)
    n_workers = max(1, len(client.scheduler_info()["workers"]))
    print(f"bench/power.py: {len(ALGORITHMS)} algorithms x {args.n} runs on {Path(args.scenario).name} "
          f"({args.pop_size} x {args.max_iter}, defaults, seeds 1-{args.n}), Dask {where}; rows in {out}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine)", flush=True)
    try:
        run_study(client, args.scenario, args.n, out, chunk=args.chunk, pop_size=args.pop_size,
                  max_iter=args.max_iter, resume=args.resume, in_flight=IN_FLIGHT_PER_WORKER * n_workers)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    _, rows = read_rows(out)
    print(f"run finished in {time.perf_counter() - t0:.0f} s")
    analyse(rows, args.n, args.resamples)
    print(f"\ntotal wall time {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
