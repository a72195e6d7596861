"""``path-toolkit demo``: the whole pipeline on the bundled paper scenario, then on the office map.

Plans with every algorithm (seed 0, the paper's 50 particles x 100 iterations),
refines each path with CasADi, solves the exact optimum, prints a table and
writes under the output folder: ``paths.png``, ``convergence.png``, ``runs.csv``,
``plan_<algorithm>.json``, ``exact.json``, and the wheel profiles of the best refined
path (toppra, ruckig and the paper's polyfit compared; ``profile_toppra.csv`` and
``wheels_toppra.png`` written), and Experiment 2 (the paper's moving obstacle) with the
three avoidance strategies: ``avoid_<strategy>.csv``, ``.json`` and ``.png``. Then the
bundled office map (:func:`_map_section`): the exact optimum, the default refined plan and
a toppra wheel profile, each with its certificate (``map_*`` files).
"""
from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["run_demo"]


def _table(headers: list[str], rows: list[list]) -> str:
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run_demo(out_dir: Path) -> int:
    """Run the demo on the bundled scenarios (:mod:`toolkit.bundled`), writing under ``out_dir``."""
    from .bundled import bundled_path
    from .exact import exact_shortest_path
    from .export import write_json_atomic
    from .optimizers import ALGORITHMS
    from .planning import plan
    from .provenance import provenance
    from .plot import plot_convergence, plot_paths
    from .scenario import load_scenario
    from .studies import result_row, write_study_csv

    out_dir = Path(out_dir)
    scen = load_scenario(bundled_path("paper_experiment1"))
    out_dir.mkdir(parents=True, exist_ok=True)
    print(f"scenario {scen.name}: {len(scen.obstacles)} obstacles, start {scen.start_m} m, goal {scen.goal_m} m")
    print("(a reconstruction: the paper does not give the obstacles' positions)\n")

    exact = exact_shortest_path(scen)
    write_json_atomic(out_dir / "exact.json", {"scenario": scen.name, "length_m": exact.length_m,
                                               "path_m": exact.path_m.tolist(), **provenance(scen)})
    results, rows, all_valid = {}, [], True
    for alg in ALGORITHMS:
        r = plan(scen, alg, seed=0, pop_size=50, max_iter=100, refine=True)
        results[alg] = r
        write_json_atomic(out_dir / f"plan_{alg}.json", r.to_dict())
        all_valid &= r.best_valid
        rows.append(result_row(r, exact_length_m=exact.length_m))
    write_study_csv(rows, out_dir / "runs.csv")

    table = [[r["algorithm"], f"{r['length_m']:.4f}", "yes" if r["valid"] else "NO",
              r["iterations_to_best"], r["evaluations"], f"{r['wall_time_s']:.3f}",
              f"{r['refined_length_m']:.4f}", f"{r['refined_ratio_to_exact']:.5f}" if r["refined_valid"] else "-",
              f"{r['refine_time_s']:.3f}"] for r in rows]
    print(_table(["algorithm", "length_m", "valid", "iter_best", "evals", "time_s", "refined_m",
                  "refined/exact", "refine_s"], table))
    print(f"\nexact optimum (tangent graph): {exact.length_m:.4f} m in {exact.wall_time_s * 1e3:.1f} ms")

    paths = {f"{a} {r.length_m:.3f} m": r.path_m for a, r in results.items()}
    best = min(results.values(), key=lambda r: r.refined.length_m if r.refined.valid else float("inf"))
    if best.refined.refined:
        paths[f"refined ({best.algorithm}) {best.refined.length_m:.3f} m"] = best.refined.path_m
    paths[f"exact {exact.length_m:.3f} m"] = exact.path_m
    plot_paths(scen, paths, title=f"{scen.name}: metaheuristics, refined, exact", path=out_dir / "paths.png")
    # the feasible length by iteration: its last value is the length_m each plan reports
    plot_convergence({f"{a} ({r.length_m:.3f} m)": r.feasible_history_m for a, r in results.items()},
                          reference_m=exact.length_m, path=out_dir / "convergence.png")

    # wheel profiles of the best refined path: the three methods side by side
    from .plot import plot_wheel_profile
    from .profile import make_profile, write_profile_csv
    from .reference import NotMonotoneError

    timed = best.best_path_m
    prof_rows = []
    for method in ("toppra", "ruckig", "polyfit"):
        try:
            prof, check, info = make_profile(timed, scen, method)
        except NotMonotoneError:  # the paper's y(x) needs a path monotone in x
            prof, check, info = make_profile(timed, scen, method, form="parametric")
        problems = list(check.reasons)
        if method == "polyfit" and not info.get("fit_collision_free", True):
            problems.append("fitted curve cuts an obstacle (erratum 9)")
        if method == "toppra":
            write_profile_csv(prof, out_dir / "profile_toppra.csv")
            plot_wheel_profile(prof, robot=scen.robot, title=f"{scen.name}: toppra wheel profile, "
                               f"{prof.duration_s:.1f} s", path=out_dir / "wheels_toppra.png")
            all_valid &= not problems
        prof_rows.append([method + (" (" + info["form"] + ")" if method == "polyfit" else ""),
                          f"{prof.duration_s:.2f}", f"{check.max_wheel_speed_mps:.3f}",
                          f"{check.max_wheel_accel_mps2:.3f}", f"{check.reintegration_error_m:.1e}",
                          "; ".join(problems) or "ok"])
    print(f"\nwheel profiles of the refined {best.algorithm} path "
          f"(limits {scen.robot.max_wheel_speed_mps:g} m/s, {scen.robot.max_wheel_accel_mps2:g} m/s^2):")
    print(_table(["method", "duration_s", "peak_wheel_mps", "peak_wheel_mps2", "reint_err_m", "check"], prof_rows))

    # Experiment 2: the same static scene with the paper's moving obstacle
    from .avoid.plot import plot_avoidance
    from .avoid.simulator import run_avoidance

    exp2 = load_scenario(bundled_path("paper_experiment2"))
    av_rows = []
    for strategy in ("auto", "rescale", "replan"):
        run = run_avoidance(exp2, timed, strategy=strategy)
        s = run.summary
        write_profile_csv(run.profile, out_dir / f"avoid_{strategy}.csv")
        write_json_atomic(out_dir / f"avoid_{strategy}.json",
                          {**s, **provenance(exp2, strategy=strategy, path="the demo's refined plan")})
        plot_avoidance(run, exp2, path=out_dir / f"avoid_{strategy}.png")
        all_valid &= bool(s["safety_kept"]) and bool(s["static_clearance_kept"]) and run.check.ok
        av_rows.append([strategy, ", ".join(e["action"] for e in s["events"]) or "-",
                        f"{s['min_distance_m']:.3f}", "yes" if s["safety_kept"] else "NO",
                        "-" if s["min_static_clearance_m"] is None else f"{s['min_static_clearance_m']:.4f}",
                        f"{s['duration_s']:.1f}", f"{s['nominal_duration_s']:.1f}"])
    print(f"\nExperiment 2 ({exp2.name}): moving obstacle, safety distance N = {exp2.safety_distance_m:g} m")
    print(_table(["strategy", "actions", "min_dist_m", "N_kept", "static_clear_m", "duration_s", "nominal_s"],
                 av_rows))
    map_problems = _map_section(out_dir)
    print(f"\nwrote {out_dir}/paths.png, convergence.png, runs.csv, plan_*.json, exact.json, "
          f"profile_toppra.csv, wheels_toppra.png, avoid_*.csv|json|png, map_*.json|png|csv")
    if not all_valid:
        print("path-toolkit demo: some algorithm found no collision-free path", file=sys.stderr)
    for problem in map_problems:
        print(f"path-toolkit demo: {problem}", file=sys.stderr)
    return 0 if all_valid and not map_problems else 1


def _map_section(out_dir: Path, scenario_name: str = "office") -> list[str]:
    """The bundled office map: exact optimum, default refined plan, a toppra wheel profile.

    Prints a table with each result's certificate and writes ``map_exact.json``,
    ``map_plan.json``, ``map_paths.png`` (the grid under the paths) and
    ``map_profile_toppra.csv``. The profile times the refined plan when it is
    certified valid, else the exact optimum (and says which). Returns the problems
    found (empty when every result is valid).
    """
    from .bundled import bundled_path
    from .exact import exact_shortest_path
    from .export import write_json_atomic
    from .planning import plan
    from .plot import plot_paths
    from .profile import make_profile, write_profile_csv
    from .provenance import provenance
    from .scenario import load_scenario

    scen = load_scenario(bundled_path(scenario_name))
    grid = scen.occupancy_grid
    print(f"\nmap scene {scen.name}: {grid.shape[1]} x {grid.shape[0]} cells of {grid.resolution_m:g} m, "
          f"clearance {scen.clearance_m:g} m, start {scen.start_m} m, goal {scen.goal_m} m")
    exact = exact_shortest_path(scen)
    write_json_atomic(out_dir / "map_exact.json", {"scenario": scen.name, "length_m": exact.length_m,
                                                   "path_m": exact.path_m.tolist(), **provenance(scen)})
    res = plan(scen, "hgamcpso", seed=0, refine=True)
    write_json_atomic(out_dir / "map_plan.json", res.to_dict())
    problems = []
    rows = [["exact optimum", f"{exact.length_m:.4f}", "1.00000", "yes" if exact.certificate.valid else "NO",
             f"{exact.certificate.min_clearance_m:.2e}"]]
    paths = {f"exact {exact.length_m:.3f} m": exact.path_m}
    stages = [("hgamcpso", res.valid, res.length_m, res.path_m, res.certificate.min_clearance_m)]
    reason = res.certificate.reason
    if res.refined is not None:
        stages.append(("hgamcpso refined" if res.refined.refined else "refine kept the plan", res.refined.valid, res.refined.length_m, res.refined.path_m,
                       res.refined.min_clearance_m))
        reason = res.refined.reason or reason
    for label, valid, length, path_m, clearance in stages:
        rows.append([label, f"{length:.4f}", f"{length / exact.length_m:.5f}" if valid else "-",
                     "yes" if valid else "NO", f"{clearance:.2e}"])
        paths[f"{label} {length:.3f} m{'' if valid else ' (NOT valid)'}"] = path_m
    if not res.best_valid:
        problems.append(f"{scen.name}: the refined plan is not valid ({reason})")
    print(_table(["path", "length_m", "length/exact", "valid", "min_clear_m"], rows))
    plot_paths(scen, paths, title=f"{scen.name}: plan, refined, exact", path=out_dir / "map_paths.png")

    timed, which = (res.best_path_m, "the refined plan") if res.best_valid else (exact.path_m, "the exact optimum")
    prof, check, info = make_profile(timed, scen, "toppra")
    write_profile_csv(prof, out_dir / "map_profile_toppra.csv")
    ex = info["executed"]
    print(f"toppra wheel profile of {which}: {len(prof)} rows at Ts = {scen.robot.sample_time_s:g} s, "
          f"{prof.duration_s:.1f} s, peak wheel {check.max_wheel_speed_mps:.3f} m/s, "
          f"{check.max_wheel_accel_mps2:.3f} m/s^2; executed motion (exact arcs of the wheel speeds) "
          f"min clearance {ex['min_clearance_m']:.4f} m, goal error {ex['goal_error_m']:.4f} m: "
          f"{'certified' if check.ok else 'NOT valid: ' + '; '.join(check.reasons)}")
    if not check.ok:
        problems.append(f"{scen.name}: the wheel profile is not valid ({'; '.join(check.reasons)})")
    return problems
