"""The safety study of the avoidance stage: seeded random encounters with moving obstacles.

:func:`run_encounters` runs encounters ``0..n-1`` (encounter ``i`` on scene ``i mod len(scenes)``,
obstacles drawn by :func:`random_encounter` from ``numpy.random.default_rng((seed, i))``), each
with every strategy, on any :class:`concurrent.futures.Executor` (a process pool by default;
``dask.distributed``'s ``Client.get_executor()`` too). Rows are streamed to a CSV in encounter
order as they finish, and are identical whatever the executor (bar the wall-time columns
``wall_s``, ``max_solve_ms`` and the decision times): every encounter depends only on its
seed and index. :func:`table` prints the summary. Sensing may be imperfect
(:class:`toolkit.avoid.simulator.Sensing`: noise, latency, dropout).

Nominal path per scene: the certified exact shortest path (:func:`toolkit.exact.exact_shortest_path`),
driven by the nominal profile at 0.7 of the wheel limits.
"""
from __future__ import annotations

import csv
import math
import os
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..exact import exact_shortest_path
from ..profile import check_profile
from ..scenario import MovingObstacle, Scenario, load_scenario
from .nominal import nominal_trajectory
from .simulator import Sensing, run_avoidance
from .types import STRATEGIES, AvoidanceSettings, Trajectory

__all__ = ["random_encounter", "EncounterTask", "run_encounter", "run_encounters", "encounter_table", "write_rows_csv",
           "STUDY_STRATEGIES", "rows_from_csv"]

STUDY_STRATEGIES = ("none", "rescale", "replan", "auto")
#: the first 3 s of each encounter leave the monitor a look at the threat
T_STAR_MIN_S = 3.0

_CACHE: dict = {}


@dataclass(frozen=True)
class EncounterTask:
    """One encounter: its index and seed, the scene files, strategies, settings overrides
    (``(name, value)`` pairs of :class:`~toolkit.avoid.types.AvoidanceSettings`) and sensing
    (noise m, latency samples, dropout probability)."""

    index: int
    seed: int
    scenes: tuple
    strategies: tuple = STUDY_STRATEGIES
    settings: tuple = ()
    noise_m: float = 0.0
    latency_samples: int = 0
    dropout: float = 0.0


def hash_seed(seed: int, i: int) -> int:
    """The sensing seed of encounter ``i`` (independent of the obstacle draw)."""
    return int(np.random.default_rng((seed, i, 7)).integers(2**31))


def scene(name: str):
    """(scenario, nominal) for a scene file, cached per process."""
    if name not in _CACHE:
        sc = load_scenario(name)
        path = exact_shortest_path(sc).path_m
        _CACHE[name] = (sc, nominal_trajectory(path, sc, 0.7))
    return _CACHE[name]


def make_encounter(scenes, i: int, seed: int = 0):
    """Encounter ``i``: ``(scene file, tuple of MovingObstacle)``."""
    rng = np.random.default_rng((seed, i))
    name = scenes[i % len(scenes)]
    sc, (nom, _, _) = scene(name)
    return name, random_encounter(sc, nom, rng, t_min_s=T_STAR_MIN_S)


def run_decisions(summary: dict):
    """Every solve time in the run's events (triggers, resumes, improvements) (s)."""
    return (e["solve_time_s"] for e in summary["events"] if e.get("options") is not None)


def random_encounter(scenario: Scenario, nominal: Trajectory, rng: np.random.Generator, *,
                     n_obstacles: int | None = None, speed_range=(0.1, 1.0), radius_range=(0.1, 0.3),
                     t_min_s: float = 3.0) -> tuple[MovingObstacle, ...]:
    """Random constant-velocity obstacles that each breach N on the nominal run.

    Each obstacle: a time ``t*`` uniform in ``[t_min_s, T_nominal - 2 s]`` and a point within
    ``N / 2`` of the robot's nominal position at ``t*``; speed and radius uniform in the
    ranges, heading uniform in ``[0, 2 pi)``; its start is back-propagated from the point
    (constant velocity), and it is redrawn if it would start within ``N + 0.5 m`` of the
    robot's start or inside a static obstacle. ``n_obstacles`` None: 1, 2 or 3 with
    probabilities 0.5, 0.3, 0.2.
    """
    N = scenario.safety_distance_m
    start = np.asarray(scenario.start_m)
    n = int(rng.choice([1, 2, 3], p=[0.5, 0.3, 0.2])) if n_obstacles is None else int(n_obstacles)
    radii = np.array([o.radius_m for o in scenario.obstacles])
    out = []
    while len(out) < n:
        speed = rng.uniform(*speed_range)
        heading = rng.uniform(0.0, 2 * math.pi)
        radius = rng.uniform(*radius_range)
        t_star = rng.uniform(t_min_s, max(nominal.t_end - 2.0, t_min_s + 0.1))
        r, a = 0.5 * N * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
        p_star = nominal.sample(t_star)[0, :2] + r * np.array([math.cos(a), math.sin(a)])
        p0 = p_star - speed * t_star * np.array([math.cos(heading), math.sin(heading)])
        if np.hypot(*(p0 - start)) < N + 0.5:
            continue
        if len(radii) and np.any(np.hypot(*(scenario.centers_m - p0).T) < radii + radius):
            continue
        out.append(MovingObstacle(radius_m=float(radius), center_m=(float(p0[0]), float(p0[1])),
                                  speed_mps=float(speed), heading_rad=float(heading)))
    return tuple(out)


def run_encounter(task: EncounterTask) -> list[dict]:
    """Run one encounter with every strategy of ``task``: a list of result rows (dicts)."""
    i, seed, strategies, opts = task.index, task.seed, task.strategies, dict(task.settings)
    name, obstacles = make_encounter(task.scenes, i, seed)
    sc, nominal = scene(name)
    sc = sc.with_changes(moving_obstacles=obstacles)
    sensing = Sensing(task.noise_m, task.latency_samples, task.dropout, seed=hash_seed(seed, i))
    vmax = max(m.max_speed_mps for m in obstacles)
    nom = nominal[0]
    rows = []
    geometry = ""
    known = set(AvoidanceSettings.__dataclass_fields__)
    st = AvoidanceSettings.from_keywords(opts.get("settings"), **{k: v for k, v in opts.items() if k in known})
    gap = episode_gap_s(st, sc.robot.sample_time_s)  # the retry back-off of these settings
    for strat in strategies:
        t0 = time.perf_counter()
        run = run_avoidance(sc, nominal=nominal, strategy=strat, sensing=sensing, **opts)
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
            "encounter": i, "scene": Path(name).name, "n_obstacles": len(obstacles), "max_obstacle_speed_mps": vmax,
            "slower": vmax <= sc.robot.max_wheel_speed_mps, "strategy": strat,
            "safety_kept": s["safety_kept"], "contact": s["contact"], "min_distance_m": s["min_distance_m"],
            "breach_m": s["breach_m"], "time_loss_s": s["time_loss_s"], "duration_s": s["duration_s"],
            "goal_reached": s["goal_reached"], "profile_ok": s["profile_check"]["ok"],
            "jerk_ok": jerk_chk.jerk_violations == 0, "max_jerk_mps3": jerk_chk.max_wheel_jerk_mps3,
            "filtered_commands": s.get("filtered_commands", 0),
            "min_static_clearance_m": s["min_static_clearance_m"], "static_clearance_kept": s["static_clearance_kept"],
            "final_position_error_m": s["final_position_error_m"], "guarded_commands": s["static_guard_commands"],
            "goal_reversal_mps": s["goal_reversal_mps"], "executed_plans_rejected": s["executed_plans_rejected"],
            "executed_plans_within_n": s["executed_plans_within_n"],
            "decision_times_s": list(run_decisions(s)),
            **step_timing(run, s["events"], sc.robot.sample_time_s, gap),
            "actions": "+".join(f"{a}{n}" for a, n in s["actions"].items() if n),
            "solve_times_s": solves, "rescale_times_s": rescale_t, "replan_times_s": replan_t, "nlp_times_s": nlp_t,
            "geometry": geometry,
            "reason": last_reason[:200], "wall_s": time.perf_counter() - t0,
            "load_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan,
        })
    return rows


def episode_gap_s(settings: AvoidanceSettings, Ts: float) -> float:
    """The longest gap (s) between two trigger decisions of one episode: the longest retry
    back-off (``retry_backoff_max`` x ``retry_s``) plus a sample ``Ts``."""
    return settings.retry_backoff_max * settings.retry_s + Ts


def trigger_episodes(events, Ts: float, gap_s: float | None = None) -> list[tuple[list[int], bool]]:
    """The run's trigger episodes: consecutive trigger decisions (events with options, not a
    return or an improvement) up to the first that adopts a feasible plan (one that keeps N;
    a best effort or no action continues the episode). Decisions more than ``gap_s`` apart
    (None: :func:`episode_gap_s` of the default settings) start a new episode, the earlier
    one unresolved; so does the run's end. Returns ``[(samples of the episode's trigger
    decisions, resolved)]``."""
    if gap_s is None:
        gap_s = episode_gap_s(AvoidanceSettings(), Ts)
    out: list[tuple[list[int], bool]] = []
    cur: list[int] = []
    for e in events:
        if e.get("options") is None or e.get("trigger") is not None:
            continue
        k = int(round(e["t_s"] / Ts))
        if cur and (k - cur[-1]) * Ts > gap_s + 1e-9:
            out.append((cur, False))
            cur = []
        cur.append(k)
        if e.get("action", "none") != "none" and not e.get("best_effort"):
            out.append((cur, True))
            cur = []
    if cur:
        out.append((cur, False))
    return out


def step_timing(run, events, Ts: float, gap_s: float | None = None) -> dict:
    """The run's step times (s): every step's wall clock and CPU time (``step_times_s``,
    ``step_cpu_s``), those of the steps that took a decision at a trigger
    (``trigger_times_s``, ``trigger_cpu_times_s``: the whole step, not just the solve), and
    per resolved trigger episode (:func:`trigger_episodes`) the samples from its first
    decision to the one that adopts the plan, both counted (``episode_samples``), and the
    CPU time of its decision steps (``episode_cpu_s``); ``episodes_unresolved``: the others."""
    wall, cpu = list(run.step_time_s), list(run.step_cpu_s)
    ks = sorted({int(round(e["t_s"] / Ts)) for e in events
                 if e.get("options") is not None and e.get("trigger") is None})
    ks = [k for k in ks if k < len(wall)]
    episodes = trigger_episodes(events, Ts, gap_s)
    done = [ep for ep, resolved in episodes if resolved]
    return {"step_times_s": wall, "step_cpu_s": cpu, "trigger_times_s": [wall[k] for k in ks],
            "trigger_cpu_times_s": [cpu[k] for k in ks],
            "episode_samples": [ep[-1] - ep[0] + 1 for ep in done],
            "episode_cpu_s": [sum(cpu[k] for k in sorted(set(ep)) if k < len(cpu)) for ep in done],
            "episodes_unresolved": len(episodes) - len(done)}


def timing_table(rows, Ts: float = 0.2, out=None) -> None:
    """The real-time figures per strategy: the wall-clock time of the steps that took a
    decision at a trigger and of all steps (median, p99, max, share over ``Ts``), the CPU time
    of the same steps (less load-dependent), and the load average seen by the workers."""
    out = sys.stdout if out is None else out
    load = [r["load_1min"] for r in rows if isinstance(r.get("load_1min"), (int, float)) and math.isfinite(r["load_1min"])]
    print(f"\nstep times (ms; wall clock, and CPU time per step, process_time; load average (1 min) seen by the "
          f"workers: median {_q(load, 0.5, 1.0, '{:.1f}').strip()}, max {max(load, default=math.nan):.1f})", file=out)
    _header(f"{'strategy':9s} {'':>5s} {'n':>7s} {'med':>7s} {'p99':>7s} {'max':>7s} {'> Ts':>7s} "
            f"{'cpu med':>7s} {'cpu p99':>7s} {'cpu max':>7s} {'cpu>Ts':>7s}", out)
    for s in STUDY_STRATEGIES:
        rs = [r for r in rows if r["strategy"] == s]
        if not rs or s == "none":
            continue
        for label, wk, ck in (("trig", "trigger_times_s", "trigger_cpu_times_s"), ("all", "step_times_s", "step_cpu_s")):
            w = np.array([t for r in rs for t in r.get(wk) or ()])
            c = np.array([t for r in rs for t in r.get(ck) or ()])
            if not len(w):
                continue
            print(f"{s:9s} {label:>5s} {len(w):7d} {_q(w, 0.5, 1e3, '{:7.1f}')} {_q(w, 0.99, 1e3, '{:7.1f}')} "
                  f"{1e3 * w.max():7.1f} {_over(w, Ts)} {_q(c, 0.5, 1e3, '{:7.1f}')} {_q(c, 0.99, 1e3, '{:7.1f}')} "
                  f"{1e3 * c.max() if len(c) else math.nan:7.1f} {_over(c, Ts)}", file=out)
    for s in STUDY_STRATEGIES:
        rs = [r for r in rows if r["strategy"] == s and "episode_samples" in r]
        n_ep = np.array([k for r in rs for k in r.get("episode_samples") or ()])
        if s == "none" or not len(n_ep):
            continue
        c_ep = np.array([t for r in rs for t in r.get("episode_cpu_s") or ()])
        print(f"{s} trigger episodes (first trigger decision to the one adopting a plan that keeps N): "
              f"{len(n_ep)}, samples median {_q(n_ep, 0.5, 1.0, '{:.0f}')} p90 {_q(n_ep, 0.9, 1.0, '{:.0f}')} "
              f"max {int(n_ep.max())}, CPU of their decision steps (ms) median {_q(c_ep, 0.5, 1e3, '{:.1f}')} "
              f"p90 {_q(c_ep, 0.9, 1e3, '{:.1f}')}; unresolved {sum(r.get('episodes_unresolved', 0) for r in rs)}",
              file=out)


def _over(x, limit) -> str:
    return f"{100.0 * np.mean(x > limit):6.2f}%" if len(x) else "      -"


def _header(hdr: str, out) -> None:
    print(hdr, file=out)
    print("-" * len(hdr), file=out)


def _pct(x):
    return f"{100.0 * np.mean(x):5.1f} %" if len(x) else "    - "


def _q(x, q, scale=1.0, fmt="{:7.2f}"):
    return fmt.format(scale * float(np.quantile(x, q))) if len(x) else "      -"


def encounter_table(rows, out=None):
    """Print the per-strategy table, the slower/faster split and the unsolved encounters."""
    out = sys.stdout if out is None else out
    present = {r["strategy"] for r in rows}
    by = {s: [r for r in rows if r["strategy"] == s] for s in STUDY_STRATEGIES if s in present}
    n = len(by["none"])
    solved_any = {r["encounter"] for r in rows if r["strategy"] != "none" and r["safety_kept"]}
    print(f"\n{n} encounters ({sum(r['slower'] for r in by['none'])} with every obstacle no faster than the "
          f"robot's top speed)\n", file=out)
    _header(f"{'strategy':9s} {'safe':>8s} {'contact':>8s} {'contact|solvable':>17s} {'loss med':>8s} "
            f"{'loss p99':>8s} {'trig/run':>8s} {'dec med ms':>10s} {'dec p99 ms':>10s} {'profile ok':>10s}", out)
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
    print("static clearance of the executed motion (continuous, certify_motion): intrusions "
          + ", ".join(f"{s} {sum(not r['static_clearance_kept'] for r in rs)}/{len(rs)} (min "
                      f"{min((r['min_static_clearance_m'] for r in rs if r['min_static_clearance_m'] is not None), default=math.inf):.4f} m)"
                      for s, rs in by.items() if rs), file=out)
    print("final position within 1 cm of the goal: "
          + ", ".join(f"{s} {_pct([r['final_position_error_m'] <= 0.01 for r in rs]).strip()} (max "
                      f"{1e3 * max(r['final_position_error_m'] for r in rs):.1f} mm)" for s, rs in by.items() if rs),
          file=out)
    print("clean stop (within 1 cm, no backing up on the final approach: within 0.5 m of the goal, and the last 2 s): "
          + ", ".join(f"{s} {_pct([r['final_position_error_m'] <= 0.01 and r.get('goal_reversal_mps', 0.0) == 0.0 for r in rs]).strip()} "
                      f"(worst backing {max(r.get('goal_reversal_mps', 0.0) for r in rs):.4f} m/s)"
                      for s, rs in by.items() if rs), file=out)
    rej = [r.get("executed_plans_rejected", 0) for r in rows if r["strategy"] != "none"]
    near = [r.get("executed_plans_within_n", 0) for r in rows if r["strategy"] != "none"]
    print(f"plans not adopted because their predicted executed motion entered a static clearance: {sum(rej)} "
          f"(in {sum(1 for x in rej if x)} runs); options demoted to a best effort because it came within N: "
          f"{sum(near)} (in {sum(1 for x in near if x)} runs)", file=out)
    steps = [t for r in rows if r["strategy"] != "none" for t in r["decision_times_s"]]
    if steps:
        print(f"controller decisions (every solve in a step: triggers, resumes, improvements): {len(steps)}, "
              f"median {1e3 * float(np.median(steps)):.1f} ms, p99 {1e3 * float(np.quantile(steps, 0.99)):.1f} ms, "
              f"max {1e3 * max(steps):.1f} ms, over the sample time (0.2 s): {100 * np.mean(np.array(steps) > 0.2):.2f} %",
              file=out)
    timing_table(rows, out=out)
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


CSV_SKIP = ("solve_times_s", "rescale_times_s", "replan_times_s", "nlp_times_s", "decision_times_s",
            "trigger_times_s", "trigger_cpu_times_s", "geometry")
#: every step's times: summarised in the CSV (median, p99, max ms), not listed
CSV_STEPS = ("step_times_s", "step_cpu_s")


def _csv_row(r: dict) -> dict:
    row = {k: (repr(v) if isinstance(v, float) else v) for k, v in r.items() if k not in CSV_SKIP + CSV_STEPS}
    for k in CSV_STEPS:
        x = r.get(k) or [0.0]
        base = k.replace("_s", "_ms", 1) if k.endswith("_s") else k
        for q, name in ((0.5, "med"), (0.99, "p99"), (1.0, "max")):
            row[f"{base}_{name}"] = f"{1e3 * float(np.quantile(x, q)):.3f}"
    row["n_triggers"] = len(r["solve_times_s"])
    row["max_solve_ms"] = repr(1e3 * max(r["solve_times_s"], default=0.0))
    for k in CSV_SKIP[:-1]:  # the timing lists, for a table from a (partial) CSV
        row[k.replace("_s", "_ms", 1) if k.endswith("_s") else k] = ";".join(f"{1e3 * t:.3f}" for t in r[k])
    return row


def rows_from_csv(path: str | os.PathLike) -> list[dict]:
    """Rows read back from a study CSV (complete or partial), in the form :func:`table` takes."""
    def val(v):
        if v in ("True", "False"):
            return v == "True"
        if v == "":
            return None
        try:
            return float(v) if any(c in v for c in ".eEn") else int(v)
        except ValueError:
            return v

    out = []
    with open(path, newline="") as fh:
        for raw in csv.DictReader(fh):
            r = {k: val(v) for k, v in raw.items()}
            for k in CSV_SKIP[:-1]:
                txt = raw.get(k.replace("_s", "_ms", 1), "")
                r[k] = [float(x) / 1e3 for x in txt.split(";") if x]
            r["geometry"] = ""
            r["scene"], r["strategy"], r["actions"], r["reason"] = raw["scene"], raw["strategy"], raw["actions"], raw["reason"]
            out.append(r)
    n = len({r["strategy"] for r in out}) or 1
    return out[:len(out) // n * n]


def write_rows_csv(rows, path: str | os.PathLike) -> None:
    """Write result rows as CSV (lists dropped; ``n_triggers``, ``max_solve_ms`` added)."""
    rows = list(rows)
    with open(path, "w", newline="") as fh:
        w = None
        for r in rows:
            row = _csv_row(r)
            if w is None:
                w = csv.DictWriter(fh, fieldnames=list(row))
                w.writeheader()
            w.writerow(row)


def run_encounters(n: int, scenes, *, seed: int = 0, strategies=STUDY_STRATEGIES, executor: Executor | None = None,
                   workers: int = 1, csv_path: str | os.PathLike | None = None, noise_m: float = 0.0,
                   latency_samples: int = 0, dropout: float = 0.0, indices=None, **settings) -> list[dict]:
    """Run encounters ``0..n-1`` (see the module docstring); rows in encounter order.
    ``indices``: run just these encounter ids instead (seeded as in the full study, rows in
    the order given; ``n`` is then ignored).

    ``scenes``: scenario files; ``executor``: any Executor (default: a process pool of
    ``workers``, or in-process for 1; a given executor is not shut down); ``csv_path``: rows
    streamed there in encounter order as they finish; ``settings``: avoidance settings for
    every run. Strategies must include ``none`` and ``auto`` for :func:`table`.
    """
    n = int(n)
    if n < 1:
        raise InputError(f"n must be >= 1, got {n}")
    bad = [s for s in strategies if s not in STRATEGIES]
    if bad:
        raise InputError(f"strategies: unknown {', '.join(bad)} (choose from {', '.join(STRATEGIES)})")
    Sensing(noise_m, latency_samples, dropout)  # validates
    scenes = tuple(str(Path(s)) for s in scenes)
    if not scenes:
        raise InputError("scenes: give at least one scenario file")
    ids = list(range(n)) if indices is None else [int(i) for i in indices]
    if not ids or min(ids) < 0:
        raise InputError(f"indices: give encounter ids >= 0, got {indices!r}")
    n = len(ids)
    tasks = [EncounterTask(i, int(seed), scenes, tuple(strategies), tuple(sorted(settings.items())),
                           float(noise_m), int(latency_samples), float(dropout)) for i in ids]
    fh = open(csv_path, "w", newline="") if csv_path else None
    writer = None
    rows: list[dict] = []
    done: dict = {}

    def emit(pos, rs):  # pos: the task's place in ``tasks``; rows written in that order
        nonlocal writer
        done[pos] = rs
        while len(rows) // max(len(strategies), 1) in done:
            k = len(rows) // max(len(strategies), 1)
            for r in done.pop(k):
                rows.append(r)
                if fh is not None:
                    row = _csv_row(r)
                    if writer is None:
                        writer = csv.DictWriter(fh, fieldnames=list(row))
                        writer.writeheader()
                    writer.writerow(row)
            if fh is not None:
                fh.flush()

    own = executor is None and workers > 1
    try:
        if executor is None and workers <= 1:
            for pos, t in enumerate(tasks):
                emit(pos, run_encounter(t))
        else:
            ex = ProcessPoolExecutor(min(int(workers), n, os.cpu_count() or 1)) if own else executor
            try:
                futures = {ex.submit(run_encounter, t): pos for pos, t in enumerate(tasks)}
                for f in as_completed(futures):
                    emit(futures[f], f.result())
            finally:
                if own:
                    ex.shutdown(cancel_futures=True)
    finally:
        if fh is not None:
            fh.close()
    return rows
