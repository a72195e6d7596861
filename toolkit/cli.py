"""The ``path-toolkit`` command line (DESIGN.md, "Command line").

Exit status: 0 done and valid; 1 done but the result is not valid (reason on
stderr, result still written); 2 bad input or usage (one line, no traceback).
Heavy packages (casadi, toppra, cvxpy) are imported by the commands that use them.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .optimizers import ALGORITHMS  # a name table: imports no algorithm module

__all__ = ["main", "UsageError"]

ALGORITHM_NAMES = tuple(ALGORITHMS)
DATA_DIR = Path(__file__).resolve().parent.parent / "data"


class UsageError(Exception):
    """Bad input or usage: exit 2 with this one-line message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        raise UsageError(f"{self.prog}: {message}")


def _load(path: str):
    from .scenario import load_scenario

    return load_scenario(path)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def _seed(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {v}")
    return v


# ----------------------------------------------------------------------------- commands


def cmd_plan(args) -> int:
    from .export import write_json_atomic
    from .planning import plan

    scen = _load(args.scenario)
    res = plan(scen, args.algorithm, seed=args.seed, pop_size=args.pop, max_iter=args.iters,
               n_points=args.points, formulation=args.formulation, refine=args.refine)
    line = (f"{scen.name}: {res.algorithm} seed {args.seed}: length {res.length_m:.4f} m, "
            f"{'valid' if res.valid else 'NOT valid'}, min clearance {res.certificate.min_clearance_m:.4f} m, "
            f"best at iteration {res.iterations_to_best}, {res.optimizer.evaluations} evaluations, "
            f"{res.wall_time_s:.3f} s")
    print(line)
    if res.refined is not None:
        r = res.refined
        print(f"refined: length {r.length_m:.4f} m, {'valid' if r.valid else 'NOT valid'}, "
              f"status {r.status}{'' if r.refined else ' (kept the input path: ' + r.reason + ')'}, "
              f"{r.wall_time_s:.3f} s")
    if args.out:
        write_json_atomic(args.out, res.to_dict())
    if args.plot:
        from .plot import plot_paths

        paths = {f"{res.algorithm} ({res.length_m:.3f} m)": res.path_m}
        if res.refined is not None and res.refined.refined:
            paths[f"refined ({res.refined.length_m:.3f} m)"] = res.refined.path_m
        plot_paths(scen, paths, title=scen.name, path=args.plot)
    if not res.best_valid:
        print(f"path-toolkit plan: no collision-free path found: {res.certificate.reason}", file=sys.stderr)
        return 1
    return 0


def cmd_exact(args) -> int:
    from .exact import UnreachableError, exact_shortest_path
    from .export import write_json_atomic

    scen = _load(args.scenario)
    try:
        ex = exact_shortest_path(scen)
    except UnreachableError as exc:
        if args.out:
            write_json_atomic(args.out, {"scenario": scen.name, "length_m": None, "valid": False,
                                         "reason": str(exc), "path_m": []})
        print(f"path-toolkit exact: {exc}", file=sys.stderr)
        return 1
    print(f"{scen.name}: exact shortest path {ex.length_m:.6f} m "
          f"({len(ex.path_m)} points, {ex.wall_time_s * 1e3:.1f} ms)")
    if args.out:
        write_json_atomic(args.out, {"scenario": scen.name, "length_m": float(ex.length_m), "valid": True,
                                     "min_clearance_m": float(ex.certificate.min_clearance_m)
                                     if ex.certificate.min_clearance_m != float("inf") else None,
                                     "polyline_length_m": float(ex.polyline_length_m),
                                     "path_m": [[float(x), float(y)] for x, y in ex.path_m]})
    return 0


def _path_from_result(path: str, scen):
    """The path to time from a plan or exact result JSON: the refined path when valid."""
    import json

    import numpy as np

    from .geometry import certify

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"path-toolkit profile: {path}: no such file") from None
    except (OSError, ValueError) as exc:
        raise UsageError(f"path-toolkit profile: {path}: not a readable JSON result ({exc.__class__.__name__})") \
            from None
    if not isinstance(data, dict) or "path_m" not in data:
        raise UsageError(f"path-toolkit profile: {path}: path_m: missing (expected a plan or exact result)")
    ref = data.get("refined")
    key, raw = ("refined.path_m", ref["path_m"]) if isinstance(ref, dict) and ref.get("refined") \
        and ref.get("valid") else ("path_m", data["path_m"])
    try:
        p = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f"path-toolkit profile: {path}: {key}: expected a list of [x, y] points") from None
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise UsageError(f"path-toolkit profile: {path}: {key}: expected a list of at least two [x, y] points")
    cert = certify(p, scen)
    if not cert.valid:
        raise UsageError(f"path-toolkit profile: {path}: {key} is not a valid path of {scen.name}: {cert.reason}")
    return p


def cmd_profile(args) -> int:
    from .plot import plot_wheel_profile
    from .profile import make_profile, write_profile_csv
    from .reference import NotMonotoneError

    scen = _load(args.scenario)
    path = _nominal_path(args, scen, "profile")
    if path is None:
        return 1
    opts = {}
    if args.method == "polyfit":
        opts["form"] = "y(x)" if args.form in ("auto", "yx") else "parametric"
    try:
        prof, check, info = make_profile(path, scen, args.method, **opts)
    except NotMonotoneError as exc:
        if args.form != "auto":
            raise UsageError(f"path-toolkit profile: {exc}") from None
        print(f"path-toolkit profile: note: {exc}; using the parametric fit x(s), y(s)", file=sys.stderr)
        prof, check, info = make_profile(path, scen, args.method, form="parametric")
    write_profile_csv(prof, args.csv)
    if args.plot:
        plot_wheel_profile(prof, title=f"{scen.name}: {args.method} wheel profile", path=args.plot)
    print(f"{scen.name}: {args.method}: {len(prof)} rows at Ts = {scen.robot.sample_time_s:g} s, duration "
          f"{prof.duration_s:.2f} s, peak wheel speed {check.max_wheel_speed_mps:.3f} m/s "
          f"(limit {check.wheel_speed_limit_mps:g}), peak wheel accel {check.max_wheel_accel_mps2:.3f} m/s^2 "
          f"(limit {check.wheel_accel_limit_mps2:g}), re-integration error {check.reintegration_error_m:.2e} m; "
          f"wrote {args.csv}")
    problems = list(check.reasons)
    if args.method == "polyfit" and not info.get("fit_collision_free", True):
        problems.append(f"the fitted reference path is not collision-free ({info.get('fit_message', '')})")
    if args.method != "polyfit" and not info.get("timed_path_valid", True):
        problems.append("the timed (smoothed) path is not collision-free")
    if problems:
        print("path-toolkit profile: the profile is not valid: " + "; ".join(problems), file=sys.stderr)
        return 1
    return 0


def _nominal_path(args, scen, command: str):
    """The path to drive: from ``--from`` (certified), else a refined HGAMCPSO plan."""
    if args.from_result:
        return _path_from_result(args.from_result, scen)
    from .planning import plan

    res = plan(scen, "hgamcpso", seed=0, refine=True)
    if not res.best_valid:
        print(f"path-toolkit {command}: planning found no collision-free path: {res.certificate.reason}",
              file=sys.stderr)
        return None
    return res.best_path_m


def cmd_avoid(args) -> int:
    from .avoid.replay import read_observations_csv
    from .avoid.simulator import run_avoidance
    from .export import write_json_atomic
    from .profile import write_profile_csv

    scen = _load(args.scenario)
    if not 0 < args.cruise <= 1:
        raise UsageError(f"path-toolkit avoid: --cruise: must be in (0, 1], got {args.cruise}")
    observations = read_observations_csv(args.observations) if args.observations else None
    path = _nominal_path(args, scen, "avoid")
    if path is None:
        return 1
    run = run_avoidance(scen, path, strategy=args.strategy, cruise_fraction=args.cruise, evade=not args.no_evade,
                        observations=observations)
    s = run.summary
    if args.csv:
        write_profile_csv(run.profile, args.csv)
    if args.out:
        write_json_atomic(args.out, s)
    if args.plot:
        from .avoid.plot import plot_avoidance

        plot_avoidance(run, scen, path=args.plot)
    if args.animate:
        from .avoid.animate import write_animation

        write_animation(run, scen, args.animate)
    print(avoid_line(scen, s, n_obstacles=len(run.obstacle_tracks)))
    problems = avoid_problems(s, run.check)
    if problems:
        print("path-toolkit avoid: " + " ".join(problems), file=sys.stderr)
        return 1
    return 0


def avoid_line(scen, s: dict, n_obstacles: int) -> str:
    """One line on an avoidance run (no moving obstacle: no distance to report)."""
    actions = [e["action"] + (f" ({e['mode']})" if e.get("mode") else "") + (" (best effort)" if e.get("best_effort") else "")
               for e in s["events"]]
    dist = ("no moving obstacle" if s["min_distance_m"] is None else
            f"min distance {s['min_distance_m']:.3f} m (N = {scen.safety_distance_m:g} m), safety "
            f"{'kept' if s['safety_kept'] else 'BREACHED'}")
    static = ("n/a" if s["min_static_clearance_m"] is None else f"{s['min_static_clearance_m']:.4f} m")
    return (f"{scen.name}: strategy {s['strategy']}: {n_obstacles} moving obstacle(s), "
            f"{len(actions)} trigger(s) {actions if actions else ''}, {dist}, static clearance {static} "
            f"({'kept' if s['static_clearance_kept'] else 'ENTERED'}), "
            f"duration {s['duration_s']:.2f} s vs nominal {s['nominal_duration_s']:.2f} s")


def avoid_problems(s: dict, check) -> list[str]:
    """Why an avoidance run is exit 1 (empty: it is not)."""
    problems = []
    if not s["safety_kept"]:
        breach = s.get("breach_m")
        problems.append("the safety distance was breached or the robot touched an obstacle"
                        + (f" (N short by {breach:.3f} m)" if breach else "")
                        + (": " + "; ".join(s.get("reasons", [])) if s.get("reasons") else ""))
    if not s["static_clearance_kept"]:
        problems.append("the executed motion enters a static obstacle's clearance or leaves the bounds "
                        f"(min static clearance {s['min_static_clearance_m']} m)")
    if not check.ok:
        problems.append("the executed profile breaks the wheel limits: " + "; ".join(check.reasons))
    return problems


def cmd_encounters(args) -> int:
    from .avoid.study import STUDY_STRATEGIES, run_encounters, table

    strategies = tuple(args.strategies.split(",")) if args.strategies else STUDY_STRATEGIES
    if "none" not in strategies or "auto" not in strategies:
        raise UsageError("path-toolkit encounters: --strategies must include none and auto (the table compares them)")
    rows = run_encounters(args.n, args.scenarios, seed=args.seed, strategies=strategies, workers=args.workers,
                          csv_path=args.out, noise_m=args.noise, latency_samples=args.latency, dropout=args.dropout)
    table(rows)
    return 0


def cmd_study(args) -> int:
    from .study import study, write_study_csv

    scenarios = [_load(p) for p in args.scenarios]
    names = [s.name for s in scenarios]
    if len(set(names)) != len(names):
        raise UsageError("path-toolkit study: two scenarios share a name; give each file a distinct name")
    algorithms = args.algorithms or list(ALGORITHM_NAMES)
    rows = study(scenarios, algorithms, range(args.seeds), workers=args.workers, pop_size=args.pop,
                 max_iter=args.iters, n_points=args.points, refine=args.refine, exact=args.exact)
    write_study_csv(rows, args.out)
    n_valid = sum(bool(r["valid"]) for r in rows)
    print(f"study: {len(rows)} runs, {n_valid} valid; wrote {args.out}")
    if n_valid < len(rows):
        print(f"path-toolkit study: {len(rows) - n_valid} runs found no collision-free path", file=sys.stderr)
        return 1
    return 0


def cmd_demo(args) -> int:
    from .demo import run_demo

    return run_demo(Path(args.out), data_dir=DATA_DIR)


# ----------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="path-toolkit", description="Path planning, refinement, wheel profiles and moving-"
                "obstacle avoidance for differential-drive robots. SI units throughout.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    q = sub.add_parser("plan", help="global plan with a metaheuristic, optional CasADi refinement")
    q.add_argument("scenario", metavar="SCENARIO")
    q.add_argument("--algorithm", choices=ALGORITHM_NAMES, default="hgamcpso")
    q.add_argument("--seed", type=_seed, default=0, help="random seed (default 0: runs are repeatable)")
    q.add_argument("--pop", type=_positive_int, default=50, help="population size (default 50)")
    q.add_argument("--iters", type=_positive_int, default=100, help="iterations (default 100)")
    q.add_argument("--points", type=_positive_int, default=4, help="spline control points (default 4)")
    q.add_argument("--formulation", choices=("penalty", "deb", "paper"), default="penalty",
                   help="path cost and answer rule (default penalty; see toolkit.planning)")
    q.add_argument("--refine", action="store_true", help="refine with CasADi/IPOPT")
    q.add_argument("--out", metavar="FILE", help="plan-result JSON")
    q.add_argument("--plot", metavar="FILE", help="PNG of the path on the map")
    q.set_defaults(func=cmd_plan)

    q = sub.add_parser("exact", help="the certified shortest path (tangent visibility graph)")
    q.add_argument("scenario", metavar="SCENARIO")
    q.add_argument("--out", metavar="FILE", help="JSON with length_m and path_m")
    q.set_defaults(func=cmd_exact)

    q = sub.add_parser("profile", help="wheel profiles (CSV) of a planned path")
    q.add_argument("scenario", metavar="SCENARIO")
    q.add_argument("--from", dest="from_result", metavar="RESULT.json",
                   help="plan or exact result to time (default: plan with hgamcpso and refine first)")
    q.add_argument("--method", choices=("toppra", "ruckig", "polyfit"), default="toppra")
    q.add_argument("--form", choices=("auto", "yx", "parametric"), default="auto",
                   help="polyfit only: the paper's y(x), the parametric x(s), y(s), or y(x) when possible")
    q.add_argument("--csv", metavar="FILE", required=True, help="wheel-profile CSV (DESIGN.md columns)")
    q.add_argument("--plot", metavar="FILE", help="PNG of the wheel velocities")
    q.set_defaults(func=cmd_profile)

    q = sub.add_parser("avoid", help="drive the planned path among moving obstacles")
    q.add_argument("scenario", metavar="SCENARIO")
    q.add_argument("--strategy", choices=("auto", "rescale", "replan"), default="auto",
                   help="change speed (QP), re-optimise locally (CasADi), or the cheaper feasible one")
    q.add_argument("--from", dest="from_result", metavar="RESULT.json",
                   help="plan or exact result to drive (default: plan with hgamcpso and refine first)")
    q.add_argument("--cruise", type=float, default=0.7,
                   help="nominal speed as a fraction of the wheel limits (default 0.7: headroom to speed up)")
    q.add_argument("--no-evade", action="store_true",
                   help="the paper's two methods only: no evasive manoeuvre to a refuge off the path")
    q.add_argument("--csv", metavar="FILE", help="the executed run (wheel-profile CSV)")
    q.add_argument("--out", metavar="FILE", help="JSON summary with the event log")
    q.add_argument("--plot", metavar="FILE", help="PNG: paths, distance to the obstacles, wheel velocities")
    q.add_argument("--observations", metavar="FILE.csv",
                   help="replay recorded obstacle observations (columns t_s,id,x_m,y_m,radius_m); the "
                        "scenario's moving obstacles are then ignored")
    q.add_argument("--animate", metavar="FILE",
                   help="animation of the run: .gif, .mp4 (needs ffmpeg) or .html (self-contained player)")
    q.set_defaults(func=cmd_avoid)

    q = sub.add_parser("encounters", help="safety study: seeded random moving-obstacle encounters, every strategy")
    q.add_argument("scenarios", metavar="SCENARIO", nargs="+", help="scenes (encounter i on scene i mod count)")
    q.add_argument("--n", type=int, default=100, help="number of encounters (default 100)")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    q.add_argument("--strategies", default=None, help="comma-separated (default none,rescale,replan,auto)")
    q.add_argument("--noise", type=float, default=0.0, help="observation noise sigma (m)")
    q.add_argument("--latency", type=int, default=0, help="observation latency (samples)")
    q.add_argument("--dropout", type=float, default=0.0, help="probability that an observation is lost")
    q.add_argument("--out", metavar="FILE.csv", help="rows streamed here, one per encounter and strategy")
    q.set_defaults(func=cmd_encounters)

    q = sub.add_parser("study", help="batch comparison, one CSV row per run")
    q.add_argument("scenarios", metavar="SCENARIO", nargs="+")
    q.add_argument("--algorithms", nargs="+", choices=ALGORITHM_NAMES, metavar="ALG",
                   help=f"algorithms (default all: {' '.join(ALGORITHM_NAMES)})")
    q.add_argument("--seeds", type=_positive_int, default=5, help="seeds 0..N-1 per algorithm (default 5)")
    q.add_argument("--workers", type=_positive_int, default=None, help="processes (default: CPU count)")
    q.add_argument("--pop", type=_positive_int, default=50)
    q.add_argument("--iters", type=_positive_int, default=100)
    q.add_argument("--points", type=_positive_int, default=4)
    q.add_argument("--refine", action="store_true", help="also refine every path")
    q.add_argument("--exact", action="store_true", help="report the ratio to the exact optimum")
    q.add_argument("--out", metavar="FILE.csv", required=True)
    q.set_defaults(func=cmd_study)

    q = sub.add_parser("demo", help="the whole pipeline on the bundled paper scenario")
    q.add_argument("--out", metavar="DIR", default="out", help="output folder (default ./out)")
    q.set_defaults(func=cmd_demo)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        return int(args.func(args))
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except ValueError as exc:  # ScenarioError and bad option values
        command = getattr(args, "command", None)
        print(f"path-toolkit{' ' + command if command else ''}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"path-toolkit: {exc.strerror or exc}: {exc.filename or ''}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("path-toolkit: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
