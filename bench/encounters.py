"""Bench: Monte-Carlo study of moving-obstacle encounters (velocity rescaling vs re-optimisation).

Run:  python bench/encounters.py [--n 500] [--workers 2] [--seed 0] [--csv FILE]
      [--noise 0.02] [--latency 1] [--dropout 0.0] [--jerk-limited | --no-jerk-limited]
      [--decision-budget 0.1 | --decision-budget none] [--decision-clock cpu | wall]
      [--retime-first | --no-retime-first] [--evade-early | --no-evade-early]

A thin caller of :func:`toolkit.avoid.study.run_encounters` (also ``path-toolkit encounters``).

Scenes: the bundled scenarios with static obstacles (``data/paper_experiment1.json``,
``data/sparse_3.json``, ``data/cluttered_28.json``), encounter ``i`` on scene ``i mod 3``.
Nominal path: the certified exact shortest path (``toolkit.exact``), driven by the nominal
profile at 0.7 of the wheel limits (``toolkit.avoid.nominal.nominal_trajectory``).

Encounters (seeded, ``numpy.random.default_rng((seed, i))``): one to three obstacles
(probabilities 0.5 / 0.3 / 0.2), each placed so that without avoidance it breaches N on
the nominal trajectory: a time ``t*`` uniform in ``[3 s, T_nominal - 2 s]`` and a point
within ``N / 2`` of the robot's nominal position at ``t*``; the obstacle's constant-velocity
start is back-propagated from that point (speed uniform 0.1-1.0 m/s, heading uniform in
``[0, 2 pi)``, radius uniform 0.1-0.3 m). An obstacle is redrawn if it would start within
``N + 0.5 m`` of the robot's start or inside a static obstacle (centre closer than the
static radius + its own radius). The first 3 s leave the monitor a look at the threat.

Each encounter is run with ``strategy`` none (the baseline), rescale, replan and auto.
Table per strategy: fraction with the safety distance kept, fraction with contact (centre
distance below robot radius + obstacle radius + clearance), median and p99 time loss
against the nominal run (s), median and p99 decision time per trigger (ms, the whole
decision: every option evaluated), and the split for encounters whose obstacles are all
no faster than the robot's top speed (the wheel speed limit, 0.5 m/s). Then the encounters
no strategy could solve, by reason.

Real time: the bench runs the controller with a decision budget per step
(``--decision-budget``, default 0.1 s of the 0.2 s sample time; see
``AvoidanceSettings.decision_budget_s``) and ``auto`` adopting a feasible re-timing at once,
the NLP improving on it from the next sample (``--retime-first``, default on), and a window
NLP whose one start fails followed by the evasive manoeuvres in the same step
(``--evade-early``, default on; ``AvoidanceSettings.evade_early``), and prints the step
times: the steps that took a decision at a trigger and all steps, wall clock (median, p99,
max, share over Ts) and CPU time (``time.process_time``, less load-dependent), with the load
average the workers saw and the machine's before and after; and the trigger episodes
(``toolkit.avoid.study.trigger_episodes``: from a trigger decision to the one that adopts a
plan keeping N), their samples and the CPU time of their decision steps.
The budget is measured on the process's CPU time by default (``--decision-clock cpu``): on
a shared, loaded machine each decision then gets what it would with a core to itself (the
target's "two bench workers" on two cores), so the safety figures do not depend on other
jobs; the wall times are still reported as measured. ``--decision-clock wall`` is what a
robot runs (the budget a real-time bound); under a load beyond the cores it cuts the solves
short and the safety figures drop. With a budget the rows depend on the machine's speed
and load (not bit-reproducible); ``--decision-budget none`` runs on iteration caps alone
and repeats exactly (the CLI's ``avoid`` and ``encounters`` default).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from toolkit import STUDY_STRATEGIES, encounter_table, run_encounters  # noqa: E402

SCENES = tuple(str(ROOT / "data" / n) for n in ("paper_experiment1.json", "sparse_3.json", "cluttered_28.json"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=500, help="number of encounters (default 500)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=None, help="stream one row per encounter and strategy")
    ap.add_argument("--strategies", default=",".join(STUDY_STRATEGIES), help="comma-separated; none and auto are needed")
    ap.add_argument("--horizon", type=float, default=6.0, help="monitor horizon (s)")
    ap.add_argument("--nlp-window", type=float, default=None, help="re-optimisation window (s)")
    ap.add_argument("--noise", type=float, default=0.0, help="observation noise sigma (m)")
    ap.add_argument("--latency", type=int, default=0, help="observation latency (samples)")
    ap.add_argument("--dropout", type=float, default=0.0, help="probability an observation is lost")
    ap.add_argument("--decision-budget", type=lambda text: None if text.lower() == "none" else float(text), default=0.1,
                    help="decision budget per step (s, > 0), or none: iteration caps only (default 0.1)")
    ap.add_argument("--decision-clock", choices=("cpu", "wall"), default="cpu",
                    help="the clock the budget is measured on (default cpu)")
    ap.add_argument("--retime-first", action=argparse.BooleanOptionalAction, default=True,
                    help="auto adopts a feasible re-timing at once, the NLP improving on it later (default on)")
    ap.add_argument("--evade-early", action=argparse.BooleanOptionalAction, default=True,
                    help="with a budget, evasive manoeuvres right after a failed window-NLP start (default on)")
    ap.add_argument("--jerk-limited", action=argparse.BooleanOptionalAction, default=None,
                    help="jerk-limited wheel commands (ruckig filter; default: run_avoidance's default)")
    ap.add_argument("--only", default=None,
                    help="comma-separated encounter ids: run just those (same seeds as in the full study)")
    a = ap.parse_args(argv)
    opts = {"horizon_s": a.horizon, "nlp_window_s": a.nlp_window, "decision_budget_s": a.decision_budget,
            "decision_clock": a.decision_clock, "retime_first": a.retime_first, "evade_early": a.evade_early}
    if a.jerk_limited is not None:
        opts["jerk_limited"] = a.jerk_limited
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    strategies = tuple(a.strategies.split(","))
    only = [int(i) for i in a.only.split(",") if i.strip()] if a.only else None
    rows = run_encounters(a.n, SCENES, seed=a.seed, strategies=strategies, workers=a.workers, indices=only,
                          csv_path=a.csv, noise_m=a.noise, latency_samples=a.latency, dropout=a.dropout, **opts)
    wall = time.perf_counter() - t0
    jl = {True: " --jerk-limited", False: " --no-jerk-limited", None: ""}[a.jerk_limited]
    sense = f" --noise {a.noise:g} --latency {a.latency} --dropout {a.dropout:g}" if (a.noise or a.latency or a.dropout) else ""
    budget = (f" --decision-budget {a.decision_budget if a.decision_budget is not None else 'none'}"
              f" --decision-clock {a.decision_clock}" + ("" if a.retime_first else " --no-retime-first")
              + ("" if a.evade_early else " --no-evade-early"))
    only = f" --only {a.only}" if a.only else ""
    print(f"bench/encounters.py --n {a.n}{only} --workers {a.workers} --seed {a.seed}{jl}{sense}{budget}: "
          f"{wall:.0f} s wall ({os.cpu_count()} cores, shared; load average 1/5/15 min before "
          f"{'/'.join(f'{x:.1f}' for x in load0)}, after {'/'.join(f'{x:.1f}' for x in os.getloadavg())})")
    encounter_table(rows)
    return rows


if __name__ == "__main__":
    main()
