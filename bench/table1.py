"""Bench: the paper's Table I (Experiment 1, static obstacles), over many seeds.

Run:  /work/venv/bin/python bench/table1.py [--seeds 20] [--workers 2] [--budget 5000] [--csv FILE]

Scene: ``data/paper_experiment1.json``, a *reconstruction* (the paper gives the start,
the goal and the workspace, erratum 8, but not the ten obstacles), so absolute lengths
differ from the paper's 737.x cm; what can be compared is the *relative* ordering and
improvement of the hybrids over their parents.

Prints (stdout; progress goes to stderr):

1. Table I at the paper's setting (50 particles x 100 iterations), every algorithm:
   best / median / worst length (m and cm), valid runs, median iterations to best,
   evaluations (HGAMCPSO and GA spend more per iteration), median wall time per run,
   median ratio to the exact optimum (:func:`toolkit.exact.exact_shortest_path`), with
   the paper's Table I values beside.
2. The same at an equal budget of cost evaluations (``--budget``, default 5000) for
   every algorithm. ``max_iter`` is set per algorithm to the smallest count whose
   evaluations reach the budget (ceil((budget - pop) / evaluations per iteration)), so
   the budget binds *and* the iteration-dependent schedules (inertia W, Eq 10's C,
   FA's alpha) run their whole course. ``--budget-iters large`` instead uses 100 x
   that, the naive "max_iter large enough" (the schedules then barely move).
3. Mann-Whitney U rank tests (two-sided) of each hybrid against each parent
   (HFAMCPSO vs FA, MCPSO; HGAMCPSO vs GA, MCPSO) at both budgets, with the
   difference of the medians and of the bests in %.
4. Ablation: the chaotic sequence of Eq 9 replaced by iid draws from its invariant
   (arcsine) density (``chaos="random"``) for every algorithm that has the option,
   and, as an extra, r1, r2 ~ U(0, 1) instead of the paper's constant 0.9
   (``r_mode="random"``, erratum 7) where available; rank test against the default.
5. A verdict line on the paper's claim (the hybrids shorten the path by 0.14-0.82 %).

Conventions: an invalid run (path not certified collision-free) counts as +inf length
in every statistic and test; the cost formulation is the toolkit's default
("penalty"). Wall times are per run, measured inside the worker processes; the
machine may be shared, so compare them within one bench run only.
"""
from __future__ import annotations

import argparse
import csv
import inspect
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.stats import mannwhitneyu

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import fmt_num, fmt_p, print_table  # noqa: E402

from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.optimizers import ALGORITHMS, get_optimizer  # noqa: E402
from toolkit.planning import plan  # noqa: E402
from toolkit.scenario import load_scenario  # noqa: E402
from toolkit.studies import STUDY_COLUMNS, study  # noqa: E402

#: Table I of the paper: best path length (cm) and best number of iterations.
PAPER_TABLE1 = {"ga": (742.131, 72), "fa": (743.555, 65), "mcpso": (738.992, 60),
                "hfamcpso": (737.399, 50), "hgamcpso": (737.094, 48)}
#: (hybrid, parent) pairs and the improvement the paper's *text* claims, in %.
PAIRS = [("hfamcpso", "fa"), ("hfamcpso", "mcpso"), ("hgamcpso", "ga"), ("hgamcpso", "mcpso")]
PAPER_TEXT_PCT = {("hfamcpso", "fa"): 0.82, ("hfamcpso", "mcpso"): 0.21,
                  ("hgamcpso", "ga"): 0.67, ("hgamcpso", "mcpso"): 0.14}
ALPHA = 0.05


def paper_table_pct(hybrid: str, parent: str) -> float:
    """Improvement of ``hybrid`` over ``parent`` computed from Table I, in %."""
    h, p = PAPER_TABLE1[hybrid][0], PAPER_TABLE1[parent][0]
    return 100.0 * (p - h) / p


# ----------------------------------------------------------------------------- stats
def lengths(rows) -> np.ndarray:
    """Lengths (m) of the rows, +inf for an invalid run."""
    return np.array([r["length_m"] if r["valid"] else np.inf for r in rows], dtype=float)


def pct_diff(h: float, p: float) -> float:
    """(h - p) / p in %; negative: the hybrid is shorter."""
    if not (math.isfinite(h) and math.isfinite(p)):
        return math.nan
    return 100.0 * (h - p) / p


def rank_test(h_rows, p_rows) -> dict:
    """Two-sided Mann-Whitney U of hybrid vs parent lengths (invalid = +inf)."""
    a, b = lengths(h_rows), lengths(p_rows)
    res = mannwhitneyu(a, b, alternative="two-sided")
    n = len(a) * len(b)
    return {
        "p": float(res.pvalue),
        # U counts pairs with hybrid > parent (ties 1/2): P(hybrid shorter) = 1 - U / (n1 n2)
        "p_shorter": 1.0 - float(res.statistic) / n,
        "median_pct": pct_diff(float(np.median(a)), float(np.median(b))),
        "best_pct": pct_diff(float(np.min(a)), float(np.min(b))),
    }


def summary(rows, exact_m: float) -> dict:
    L = lengths(rows)
    valid = [r for r in rows if r["valid"]]
    ev = sorted({int(r["evaluations"]) for r in rows})
    return {
        "best": float(np.min(L)), "median": float(np.median(L)), "worst": float(np.max(L)),
        "valid": f"{len(valid)}/{len(rows)}",
        "it_best": float(np.median([r["iterations_to_best"] for r in valid])) if valid else math.nan,
        "evals": str(ev[0]) if len(ev) == 1 else f"{ev[0]}-{ev[-1]}",
        "wall_ms": 1e3 * float(np.median([r["wall_time_s"] for r in rows])),
        "ratio": float(np.median(L)) / exact_m,
    }


# ----------------------------------------------------------------------------- runs
class Progress:
    """Progress to stderr across several study() calls: 'table1: 37/440 runs (label), 12 s'."""

    def __init__(self, total: int, t0: float):
        self.total, self.done, self.t0, self.label = total, 0, t0, ""
        self.step = max(1, total // 25)

    def __call__(self, done: int, total: int, row: dict) -> None:
        self.done += 1
        if self.done % self.step == 0 or self.done == self.total:
            print(f"table1: {self.done}/{self.total} runs ({self.label}), {time.perf_counter() - self.t0:.0f} s",
                  file=sys.stderr, flush=True)


def evaluations_per_iteration(scenario, algorithm: str, pop_size: int) -> int:
    """Cost evaluations one iteration of ``algorithm`` spends (measured by a 2-iteration run)."""
    r = plan(scenario, algorithm, seed=0, pop_size=pop_size, max_iter=2)
    per = (r.optimizer.evaluations - pop_size) / 2
    if per != int(per) or per <= 0:
        raise RuntimeError(f"{algorithm}: {r.optimizer.evaluations} evaluations in 2 iterations, not a fixed count")
    return int(per)


def has_option(algorithm: str, name: str) -> bool:
    return name in inspect.signature(get_optimizer(algorithm)).parameters


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="runs per algorithm and setting (default 20)")
    ap.add_argument("--first-seed", type=int, default=1, help="seeds are first-seed .. first-seed + seeds - 1")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--pop", type=int, default=50, help="population size (paper: 50)")
    ap.add_argument("--iters", type=int, default=100, help="iterations at the paper's setting (paper: 100)")
    ap.add_argument("--budget", type=int, default=5000, help="cost evaluations for the equal-budget table")
    ap.add_argument("--budget-iters", choices=("fit", "large"), default="fit",
                    help="max_iter at the equal budget: just enough to spend it (fit), or 100 x that (large)")
    ap.add_argument("--scenario", default=str(ROOT / "data" / "paper_experiment1.json"))
    ap.add_argument("--csv", metavar="FILE", help="also write every run's row (STUDY_COLUMNS + setting, variant)")
    args = ap.parse_args(argv)
    if args.seeds < 2 or args.workers < 1 or args.pop < 2 or args.iters < 1:
        ap.error("need --seeds >= 2, --workers >= 1, --pop >= 2, --iters >= 1")
    if args.budget <= args.pop:
        ap.error("--budget must exceed --pop (the initial population alone spends pop evaluations)")
    return args


def write_rows_csv(path: str, tagged_rows) -> None:
    """Rows with two leading columns, setting and variant (the study CSV has no options column)."""
    cols = ["setting", "variant"] + STUDY_COLUMNS
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for setting, variant, row in tagged_rows:
            w.writerow({"setting": setting, "variant": variant,
                        **{k: repr(v) if isinstance(v, float) else v for k, v in row.items() if k in STUDY_COLUMNS}})
    os.replace(tmp, p)


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    args = parse_args(argv)
    t_start = time.perf_counter()
    sc = load_scenario(args.scenario)
    exact_m = exact_shortest_path(sc).length_m
    algorithms = list(ALGORITHMS)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    per_iter = {a: evaluations_per_iteration(sc, a, args.pop) for a in algorithms}
    fit_iters = {a: math.ceil((args.budget - args.pop) / per_iter[a]) for a in algorithms}
    budget_iters = {a: fit_iters[a] * (100 if args.budget_iters == "large" else 1) for a in algorithms}

    # variants: (label, options, algorithms that accept them)
    variants = [("default", {}, algorithms)]
    for label, opts, opt_name in (("chaos=random", {"chaos": "random"}, "chaos"),
                                  ("r_mode=random", {"r_mode": "random"}, "r_mode")):
        algs = [a for a in algorithms if has_option(a, opt_name)]
        if algs:
            variants.append((label, opts, algs))
    settings = {"paper": lambda a: {"pop_size": args.pop, "max_iter": args.iters},
                "budget": lambda a: {"pop_size": args.pop, "max_iter": budget_iters[a],
                                     "max_evaluations": args.budget}}
    # one study() call per (setting, variant, max_iter group), all on one process pool
    jobs = []
    for setting, opts_of in settings.items():
        for vlabel, vopts, algs in variants:
            groups: dict[tuple, list[str]] = {}
            for a in algs:
                groups.setdefault(tuple(sorted(opts_of(a).items())), []).append(a)
            for key, group in groups.items():
                jobs.append((setting, vlabel, group, {**dict(key), **vopts}))
    total = sum(len(g) * len(seeds) for _, _, g, _ in jobs)
    print(f"table1: {total} runs on {args.workers} worker process(es), scenario {sc.name}", file=sys.stderr)
    progress = Progress(total, t_start)
    results: dict[tuple[str, str, str], list[dict]] = {}
    tagged = []
    with ProcessPoolExecutor(max_workers=args.workers) as ex:
        for setting, vlabel, group, opts in jobs:
            progress.label = f"{setting}, {vlabel}"
            rows = study([sc], group, seeds, executor=ex, progress=progress, exact=True, **opts)
            for r in rows:
                results.setdefault((setting, vlabel, r["algorithm"]), []).append(r)
                tagged.append((setting, vlabel, r))
    t_runs = time.perf_counter() - t_start

    # ------------------------------------------------------------------ report
    N = len(seeds)
    print(f"Table I bench -- scenario '{sc.name}' ({Path(args.scenario).name}), {N} seeds "
          f"({seeds.start}..{seeds.stop - 1}) per algorithm and setting, formulation 'penalty'")
    print("NOTE: the scene is a RECONSTRUCTION (the paper gives start, goal and workspace but not the ten "
          "obstacles,\n      erratum 8): absolute lengths cannot match the paper's 737.x cm; compare the "
          "relative improvements.")
    print(f"Exact optimum (tangent visibility graph): {exact_m:.4f} m = {100 * exact_m:.3f} cm. "
          f"Invalid runs count as +inf length everywhere.\n")

    headers = ["algorithm", "best m", "best cm", "median cm", "worst cm", "valid", "it->best", "evals",
               "evals/it", "wall ms", "med/exact", "paper cm", "paper it"]

    def table(setting: str, title: str, note: str) -> None:
        out = []
        for a in algorithms:
            s = summary(results[(setting, "default", a)], exact_m)
            pc, pi = PAPER_TABLE1.get(a, ("", ""))
            out.append([a, fmt_num(s["best"], 4), fmt_num(100 * s["best"]), fmt_num(100 * s["median"]),
                        fmt_num(100 * s["worst"]), s["valid"], fmt_num(s["it_best"], 1), s["evals"],
                        per_iter[a], fmt_num(s["wall_ms"], 0), fmt_num(s["ratio"], 4),
                        fmt_num(pc) if pc != "" else "-", pi if pi != "" else "-"])
        print_table(headers, out, title=title, note=note)

    table("paper", f"1. TABLE I at the paper's setting: {args.pop} particles x {args.iters} iterations",
          "   it->best: median iteration at which the returned path was first evaluated (valid runs);\n"
          "   evals: cost evaluations per run (the initial population counts); wall ms: median per run "
          "(worker process, shared machine);\n"
          "   med/exact: median length / exact optimum. paper cm / paper it: the paper's Table I "
          "(best of its runs, its own scene; PSO not in it).")
    iters_txt = ", ".join(f"{a} {budget_iters[a]}" for a in algorithms)
    table("budget", f"2. EQUAL BUDGET: {args.budget} cost evaluations for every algorithm "
                    f"({args.pop} particles; max_iter: {iters_txt})",
          f"   max_iter = ceil(({args.budget} - {args.pop}) / evals per iteration)"
          + (" x 100 (--budget-iters large)" if args.budget_iters == "large" else
             ": the budget binds and the schedules (W, Eq 10's C, alpha) complete"))
    short = [a for a in algorithms if any(int(r["evaluations"]) != args.budget
                                          for r in results[("budget", "default", a)])]
    if short:
        print(f"   WARNING: budget not spent exactly by: {', '.join(short)}\n")

    # rank tests
    print("3. RANK TESTS: hybrid vs parent, Mann-Whitney U two-sided on lengths (invalid = +inf), "
          f"{N} vs {N} runs")
    rt_rows, tests = [], {}
    for setting, slabel in (("paper", f"{args.pop}x{args.iters}"), ("budget", f"{args.budget} evals")):
        for h, p in PAIRS:
            t = rank_test(results[(setting, "default", h)], results[(setting, "default", p)])
            tests[(setting, h, p)] = t
            rt_rows.append([slabel, f"{h} vs {p}", fmt_num(t["median_pct"], 2, signed=True),
                            fmt_num(t["best_pct"], 2, signed=True), fmt_num(t["p_shorter"], 2), fmt_p(t["p"]),
                            f"-{PAPER_TEXT_PCT[(h, p)]:.2f}", f"-{paper_table_pct(h, p):.2f}"])
    print_table(["budget", "comparison", "median diff %", "best diff %", "P(H<P)", "p (MWU)",
                 "paper text %", "paper Table I %"], rt_rows,
                note="   diff % = (hybrid - parent) / parent: negative = the hybrid is shorter. P(H<P): "
                     "probability that a hybrid run is shorter than a parent run (U / n1 n2, ties 1/2).\n"
                     "   paper Table I %: from the Table I lengths; erratum 10: for HGAMCPSO vs MCPSO the "
                     "text says 0.14 %, Table I gives 0.26 %.\n"
                     "   p-values unadjusted (8 tests: Bonferroni threshold 0.05 / 8 = 0.00625).")

    # ablation
    ab_rows = []
    for vlabel, _, algs in variants[1:]:
        for setting, slabel in (("paper", f"{args.pop}x{args.iters}"), ("budget", f"{args.budget} evals")):
            for a in algs:
                base, var = results[(setting, "default", a)], results[(setting, vlabel, a)]
                t = rank_test(var, base)
                sb, sv = summary(base, exact_m), summary(var, exact_m)
                ab_rows.append([slabel, a, vlabel, fmt_num(100 * sb["median"]), fmt_num(100 * sv["median"]),
                                sb["valid"], sv["valid"], fmt_num(t["median_pct"], 2, signed=True),
                                fmt_num(t["p_shorter"], 2), fmt_p(t["p"])])
    print_table(["budget", "algorithm", "variant", "default med cm", "variant med cm", "valid def",
                 "valid var", "median diff %", "P(V<D)", "p (MWU)"], ab_rows,
                title="4. ABLATION: variant vs default (chaotic logistic Z, r1 = r2 = 0.9), Mann-Whitney U "
                      "two-sided",
                note="   chaos=random: Z iid from the logistic map's invariant arcsine density "
                     "(same distribution, no chaotic sequence);\n"
                     "   r_mode=random: r1, r2 ~ U(0, 1) per particle and dimension instead of 0.9 "
                     "(erratum 7; not in HFAMCPSO, whose Eq 16 has no r1, r2).\n"
                     "   diff % = (variant - default) / default; P(V<D): probability that a variant run "
                     "is shorter.")

    # verdict
    parts, holds_at, n_sig_short, n_sig_long = [], [], 0, 0
    for setting, slabel in (("paper", f"{args.pop}x{args.iters} (paper's setting)"),
                            ("budget", f"equal budget of {args.budget} evaluations")):
        items, ok = [], True
        for h, p in PAIRS:
            t = tests[(setting, h, p)]
            shorter = t["median_pct"] < 0 if math.isfinite(t["median_pct"]) else t["p_shorter"] > 0.5
            sig = t["p"] < ALPHA
            word = ("shorter" if shorter else "LONGER") + ("" if sig else " (n.s.)")
            ok &= shorter and sig
            n_sig_short += shorter and sig
            n_sig_long += (not shorter) and sig
            items.append(f"{h} vs {p} {fmt_num(t['median_pct'], 2, signed=True)} % {word}, p={fmt_p(t['p'])}")
        parts.append(f"  at {slabel}: " + "; ".join(items))
        bests = [f"{h} vs {p} {fmt_num(tests[(setting, h, p)]['best_pct'], 2, signed=True)} %" for h, p in PAIRS]
        n_short = sum(tests[(setting, h, p)]["best_pct"] < 0 for h, p in PAIRS)
        parts.append(f"    best of {N} (Table I's statistic; one extreme value per algorithm, no test possible): "
                     + "; ".join(bests) + f" -- hybrid shorter in {n_short}/4")
        if ok:
            holds_at.append(slabel)
    print("5. VERDICT on the paper's claim (the hybrids shorten the path by 0.14-0.82 % vs their parents), "
          f"median over {N} seeds, significance p < {ALPHA} (two-sided MWU):")
    print("\n".join(parts))
    if holds_at:
        print("  => the claim HOLDS (every hybrid significantly shorter than both parents) at: "
              + "; ".join(holds_at) + ". Magnitudes: see the median diff % above vs 0.14-0.82 %.")
    else:
        print("  => the claim does NOT hold here as stated: at no budget are both hybrids significantly shorter "
              "than both of their parents.")
    print(f"     Of the {2 * len(PAIRS)} hybrid-vs-parent tests, {n_sig_short} find the hybrid significantly "
          f"shorter, {n_sig_long} significantly longer, {2 * len(PAIRS) - n_sig_short - n_sig_long} no "
          f"significant difference (p >= {ALPHA}).")
    if args.csv:
        write_rows_csv(args.csv, tagged)
        print(f"\nrows written to {args.csv} ({len(tagged)} runs)")
    t_total = time.perf_counter() - t_start
    print(f"\nbench runtime: {t_total:.1f} s wall ({t_runs:.1f} s in the runs; {total} runs on "
          f"{args.workers} worker process(es), {os.cpu_count()} CPUs, machine possibly shared)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
