"""Bench: Monte-Carlo study of moving-obstacle encounters (velocity rescaling vs re-optimisation).

Run:  /work/venv/bin/python bench/encounters.py [--n 500] [--workers 2] [--seed 0] [--csv FILE]
      [--jerk-limited | --no-jerk-limited]   (ruckig jerk-limited wheel commands; default: run_avoidance's)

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
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from toolkit.avoid.nominal import nominal_trajectory  # noqa: E402
from toolkit.avoid.simulator import run_avoidance  # noqa: E402
from toolkit.avoid.study import random_encounter  # noqa: E402
from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.profile import check_profile  # noqa: E402
from toolkit.scenario import load_scenario  # noqa: E402

SCENES = ("paper_experiment1.json", "sparse_3.json", "cluttered_28.json")
STRATEGIES = ("none", "rescale", "replan", "auto")
T_STAR_MIN_S = 3.0

_CACHE: dict = {}


def scene(name: str):
    """(scenario, nominal) for a bundled scene, cached per process."""
    if name not in _CACHE:
        sc = load_scenario(ROOT / "data" / name)
        path = exact_shortest_path(sc).path_m
        _CACHE[name] = (sc, nominal_trajectory(path, sc, 0.7))
    return _CACHE[name]


def make_encounter(i: int, seed: int = 0):
    """Encounter ``i``: ``(scene name, tuple of MovingObstacle)`` (``toolkit.avoid.study.random_encounter``)."""
    rng = np.random.default_rng((seed, i))
    name = SCENES[i % len(SCENES)]
    sc, (nom, _, _) = scene(name)
    return name, random_encounter(sc, nom, rng, t_min_s=T_STAR_MIN_S)


def run_encounter(args):
    """Run one encounter with every strategy: a list of result rows (dicts)."""
    i, seed, strategies, opts = args
    name, obstacles = make_encounter(i, seed)
    sc, nominal = scene(name)
    sc = sc.with_changes(moving_obstacles=obstacles)
    vmax = max(m.max_speed_mps for m in obstacles)
    nom = nominal[0]
    rows = []
    geometry = ""
    for strat in strategies:
        t0 = time.perf_counter()
        run = run_avoidance(sc, nominal=nominal, strategy=strat, **opts)
        s = run.summary
        # the jerk check whether or not the run was jerk-limited (the summary's check has it only then)
        jerk_chk = check_profile(run.profile, sc.robot, jerk=True, initial_wheel_speeds=(0.0, 0.0))
        solves = [e["solve_time_s"] for e in s["events"] if e.get("options") is not None]
        rescale_t = [o["solve_time_s"] for e in s["events"] for o in e.get("options", [])
                     if o["action"] in ("speed_up", "slow_down")]
        replan_t = [o["solve_time_s"] for e in s["events"] for o in e.get("options", []) if o["action"] == "replan"]
        nlp_t = [st["time_s"] for e in s["events"] for o in e.get("options", []) for st in o.get("nlp_starts", [])]
        if strat == "none" and s["min_distance_t_s"] is not None:
            # the encounter's geometry at the unavoided closest approach: angle between the
            # robot's and the obstacle's velocities, and the room left by static obstacles
            tc, k = s["min_distance_t_s"], s["min_distance_obstacle"]
            rs = nom.sample(tc)[0]
            vo = obstacles[k].velocity(tc)
            ang = math.degrees(abs((math.atan2(vo[1], vo[0]) - rs[2] + math.pi) % (2 * math.pi) - math.pi))
            kind = "head-on" if ang > 135 else "from behind" if ang < 45 else "crossing"
            room = (float(np.min(np.hypot(*(sc.centers_m - rs[:2]).T) - sc.inflated_radii_m))
                    if len(sc.obstacles) else math.inf)
            geometry = f"{kind} ({ang:.0f} deg), static clearance {room:.2f} m at the conflict"
        last_reason = next((e["reason"] for e in reversed(s["events"]) if e["action"] == "none"), "")
        rows.append({
            "encounter": i, "scene": name, "n_obstacles": len(obstacles), "max_obstacle_speed_mps": vmax,
            "slower": vmax <= sc.robot.max_wheel_speed_mps, "strategy": strat,
            "safety_kept": s["safety_kept"], "contact": s["contact"], "min_distance_m": s["min_distance_m"],
            "breach_m": s["breach_m"], "time_loss_s": s["time_loss_s"], "duration_s": s["duration_s"],
            "goal_reached": s["goal_reached"], "profile_ok": s["profile_check"]["ok"],
            "jerk_ok": jerk_chk.jerk_violations == 0, "max_jerk_mps3": jerk_chk.max_wheel_jerk_mps3,
            "filtered_commands": s.get("filtered_commands", 0),
            "actions": "+".join(f"{a}{n}" for a, n in s["actions"].items() if n),
            "solve_times_s": solves, "rescale_times_s": rescale_t, "replan_times_s": replan_t, "nlp_times_s": nlp_t,
            "geometry": geometry,
            "reason": last_reason[:200], "wall_s": time.perf_counter() - t0,
        })
    return rows


def _pct(x):
    return f"{100.0 * np.mean(x):5.1f} %" if len(x) else "    - "


def _q(x, q, scale=1.0, fmt="{:7.2f}"):
    return fmt.format(scale * float(np.quantile(x, q))) if len(x) else "      -"


def table(rows, out=sys.stdout):
    """Print the per-strategy table, the slower/faster split and the unsolved encounters."""
    present = {r["strategy"] for r in rows}
    by = {s: [r for r in rows if r["strategy"] == s] for s in STRATEGIES if s in present}
    n = len(by["none"])
    solved_any = {r["encounter"] for r in rows if r["strategy"] != "none" and r["safety_kept"]}
    print(f"\n{n} encounters ({sum(r['slower'] for r in by['none'])} with every obstacle no faster than the "
          f"robot's top speed)\n", file=out)
    hdr = (f"{'strategy':9s} {'safe':>8s} {'contact':>8s} {'contact|solvable':>17s} {'loss med':>8s} "
           f"{'loss p99':>8s} {'trig/run':>8s} {'dec med ms':>10s} {'dec p99 ms':>10s} {'profile ok':>10s}")
    print(hdr, file=out)
    print("-" * len(hdr), file=out)
    for s, rs in by.items():
        loss = [r["time_loss_s"] for r in rs if r["goal_reached"]]
        solves = [t for r in rs for t in r["solve_times_s"]]
        cont_solvable = [r["contact"] for r in rs if r["encounter"] in solved_any]
        print(f"{s:9s} {_pct([r['safety_kept'] for r in rs]):>8s} {_pct([r['contact'] for r in rs]):>8s} "
              f"{_pct(cont_solvable):>17s} {_q(loss, 0.5):>8s} {_q(loss, 0.99):>8s} "
              f"{np.mean([len(r['solve_times_s']) for r in rs]):8.2f} {_q(solves, 0.5, 1e3, '{:10.1f}'):>10s} "
              f"{_q(solves, 0.99, 1e3, '{:10.1f}'):>10s} {_pct([r['profile_ok'] for r in rs]):>10s}", file=out)
    resc = [t for r in rows for t in r["rescale_times_s"]]
    repl = [t for r in rows for t in r["replan_times_s"]]
    nlp = [t for r in rows for t in r["nlp_times_s"]]
    print(f"\nsolve times (ms): rescale option (QP solves + checks) median {_q(resc, 0.5, 1e3, '{:.2f}')} "
          f"p99 {_q(resc, 0.99, 1e3, '{:.2f}')}; replan option (all NLP starts + checks) median "
          f"{_q(repl, 0.5, 1e3, '{:.1f}')} p99 {_q(repl, 0.99, 1e3, '{:.1f}')}; one IPOPT solve (warm "
          f"start) median {_q(nlp, 0.5, 1e3, '{:.1f}')} p99 {_q(nlp, 0.99, 1e3, '{:.1f}')}", file=out)
    dec = [t for r in rows if r["strategy"] != "none" for t in r["solve_times_s"]]
    if dec:
        print(f"decisions over the sample time (0.2 s): {100 * np.mean(np.array(dec) > 0.2):.2f} % of {len(dec)}",
              file=out)
    print("wheel jerk within the limit (second differences, whether or not jerk-limited): "
          + ", ".join(f"{s} {_pct([r['jerk_ok'] for r in rs]).strip()} (max {max(r['max_jerk_mps3'] for r in rs):.1f} "
                      f"m/s^3)" for s, rs in by.items() if rs), file=out)
    print("\nsafety kept, split by obstacle speed:", file=out)
    print(f"{'strategy':9s} {'<= robot top speed':>20s} {'faster':>10s}", file=out)
    for s, rs in by.items():
        slow = [r["safety_kept"] for r in rs if r["slower"]]
        fast = [r["safety_kept"] for r in rs if not r["slower"]]
        print(f"{s:9s} {_pct(slow):>20s} {_pct(fast):>10s}", file=out)
    loss_auto = {r["encounter"]: r["time_loss_s"] for r in by["auto"] if r["safety_kept"]}
    for s in ("rescale", "replan"):
        both = [(loss_auto[r["encounter"]], r["time_loss_s"]) for r in by.get(s, [])
                if r["safety_kept"] and r["encounter"] in loss_auto]
        if both:
            a, b = np.array(both).T
            print(f"auto vs {s} where both keep N ({len(both)}): mean time loss {a.mean():+.2f} s vs "
                  f"{b.mean():+.2f} s, median {np.median(a):+.2f} s vs {np.median(b):+.2f} s; auto lower in "
                  f"{int(np.sum(a < b - 1e-6))}, higher in {int(np.sum(a > b + 1e-6))}", file=out)
    geo = {r["encounter"]: r["geometry"] for r in by["none"]}
    unsolved = [r for r in by["auto"] if r["encounter"] not in solved_any]
    print(f"\nencounters no strategy could solve: {len(unsolved)}", file=out)
    groups: dict = {}
    for r in unsolved:
        key = ("obstacle faster than the robot's top speed" if not r["slower"] else
               "obstacle no faster than the robot")
        groups.setdefault(key, []).append(r)
    for key, rs in groups.items():
        print(f"  {len(rs):4d}  {key}", file=out)
        kinds: dict = {}
        for r in rs:
            g = geo.get(r["encounter"], "").split(" (")[0] or "?"
            kinds[g] = kinds.get(g, 0) + 1
        print("        by geometry: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())), file=out)
        for r in rs[:8]:
            print(f"        #{r['encounter']} {r['scene']} k={r['n_obstacles']} v={r['max_obstacle_speed_mps']:.2f} "
                  f"breach {r['breach_m']:.3f} m; {geo.get(r['encounter'], '')}", file=out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=500, help="number of encounters (default 500)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--csv", default=None, help="write one row per encounter and strategy")
    ap.add_argument("--strategies", default=",".join(STRATEGIES), help="comma-separated; none and auto are needed")
    ap.add_argument("--horizon", type=float, default=6.0, help="monitor horizon (s)")
    ap.add_argument("--nlp-window", type=float, default=None, help="re-optimisation window (s)")
    ap.add_argument("--jerk-limited", action=argparse.BooleanOptionalAction, default=None,
                    help="jerk-limited wheel commands (ruckig filter; default: run_avoidance's default)")
    a = ap.parse_args(argv)
    strategies = tuple(a.strategies.split(","))
    t0 = time.perf_counter()
    opts = {"horizon_s": a.horizon, "nlp_window_s": a.nlp_window}
    if a.jerk_limited is not None:
        opts["jerk_limited"] = a.jerk_limited
    jobs = [(i, a.seed, strategies, opts) for i in range(a.n)]
    rows = []
    if a.workers > 1:
        with ProcessPoolExecutor(a.workers) as ex:
            for rs in ex.map(run_encounter, jobs, chunksize=4):
                rows.extend(rs)
    else:
        for j in jobs:
            rows.extend(run_encounter(j))
    wall = time.perf_counter() - t0
    jl = {True: " --jerk-limited", False: " --no-jerk-limited", None: ""}[a.jerk_limited]
    print(f"bench/encounters.py --n {a.n} --workers {a.workers} --seed {a.seed}{jl}: {wall:.0f} s wall "
          f"({os.cpu_count()} cores)")
    table(rows)
    if a.csv:
        keys = [k for k in rows[0] if not k.endswith("_times_s") and k != "geometry"]
        with open(a.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys + ["n_triggers", "max_solve_ms"])
            w.writeheader()
            for r in rows:
                w.writerow({**{k: r[k] for k in keys}, "n_triggers": len(r["solve_times_s"]),
                            "max_solve_ms": 1e3 * max(r["solve_times_s"], default=0.0)})
    return rows


if __name__ == "__main__":
    main()
