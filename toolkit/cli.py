"""The ``path-toolkit`` command line (DESIGN.md, "Command line").

Exit status: 0 done and valid; 1 done but the result is not valid (reason on
stderr, result still written); 2 bad input or usage (one line, no traceback).
Heavy packages (casadi, toppra, cvxpy) are imported by the commands that use them.
"""
from __future__ import annotations

import argparse
import logging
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


def _keyword_settings(func, **given) -> dict:
    """Every keyword setting ``func`` will run with: its defaults, updated by ``given``."""
    from .provenance import keyword_defaults

    return keyword_defaults(func, ("nominal",), **given)


def _with_provenance(data: dict, scen, options: dict) -> dict:
    """``data`` with the provenance fields (toolkit_version, scenario_sha256, options)."""
    from .provenance import provenance

    return {**data, **provenance(scen, **options)}


def _path_source(args) -> str:
    """Where the driven path came from, for the provenance record."""
    return f"file {args.from_result}" if args.from_result else "plan hgamcpso seed 0, refined"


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
    settings = _keyword_settings(exact_shortest_path)
    try:
        ex = exact_shortest_path(scen, **settings)
    except UnreachableError as exc:
        if args.out:
            write_json_atomic(args.out, _with_provenance({"scenario": scen.name, "length_m": None, "valid": False,
                                                          "reason": str(exc), "path_m": []}, scen, settings))
        print(f"path-toolkit exact: {exc}", file=sys.stderr)
        return 1
    print(f"{scen.name}: exact shortest path {ex.length_m:.6f} m "
          f"({len(ex.path_m)} points, {ex.wall_time_s * 1e3:.1f} ms)")
    if args.out:
        write_json_atomic(args.out, _with_provenance({
                                     "scenario": scen.name, "length_m": float(ex.length_m), "valid": True,
                                     "min_clearance_m": float(ex.certificate.min_clearance_m)
                                     if ex.certificate.min_clearance_m != float("inf") else None,
                                     "polyline_length_m": float(ex.polyline_length_m),
                                     "path_m": [[float(x), float(y)] for x, y in ex.path_m]}, scen, settings))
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
    from .dynamic import run_avoidance
    from .export import write_json_atomic
    from .profile import write_profile_csv

    scen = _load(args.scenario)
    if not 0 < args.cruise <= 1:
        raise UsageError(f"path-toolkit avoid: --cruise: must be in (0, 1], got {args.cruise}")
    path = _nominal_path(args, scen, "avoid")
    if path is None:
        return 1
    settings = _keyword_settings(run_avoidance, strategy=args.strategy, cruise_fraction=args.cruise,
                                 evade=not args.no_evade)
    run = run_avoidance(scen, path, **settings)
    s = run.summary
    if args.csv:
        write_profile_csv(run.profile, args.csv)
    if args.out:
        write_json_atomic(args.out, _with_provenance(s, scen, dict(settings, path=_path_source(args))))
    if args.plot:
        from .plot_dynamic import plot_avoidance

        plot_avoidance(run, scen, path=args.plot)
    actions = [e["action"] + (f" ({e['mode']})" if e.get("mode") else "") + (" (best effort)" if e.get("best_effort") else "")
               for e in s["events"]]
    print(f"{scen.name}: strategy {s['strategy']}: {len(scen.moving_obstacles)} moving obstacle(s), "
          f"{len(actions)} trigger(s) {actions if actions else ''}, min distance {s['min_distance_m']:.3f} m "
          f"(N = {scen.safety_distance_m:g} m), safety {'kept' if s['safety_kept'] else 'BREACHED'}, "
          f"duration {s['duration_s']:.2f} s vs nominal {s['nominal_duration_s']:.2f} s")
    problems = []
    if not s["safety_kept"]:
        breach = s.get("breach_m")
        problems.append("the safety distance was breached" + (f" by {breach:.3f} m" if breach else "")
                        + (": " + "; ".join(s.get("reasons", [])) if s.get("reasons") else ""))
    if not run.check.ok:
        problems.append("the executed profile breaks the wheel limits: " + "; ".join(run.check.reasons))
    if problems:
        print("path-toolkit avoid: " + " ".join(problems), file=sys.stderr)
        return 1
    return 0


def cmd_study(args) -> int:
    from .study import StudyInterrupted, WorkerDied, format_summary, study, summarize

    scenarios = [_load(p) for p in args.scenarios]
    algorithms = args.algorithms or list(ALGORITHM_NAMES)
    seeds = range(args.seed_start, args.seed_start + args.seeds)
    terminated: list[int] = []
    restore = _sigterm_as_interrupt(terminated)
    try:
        rows = study(scenarios, algorithms, seeds, workers=args.workers, pop_size=args.pop, max_iter=args.iters,
                     n_points=args.points, refine=args.refine, exact=args.exact, out=args.out, resume=args.resume)
    except KeyboardInterrupt as exc:  # a StudyInterrupted once the runs have started
        how = "terminated (SIGTERM)" if terminated else "interrupted"
        kept = (f"{exc.rows_kept} finished rows of {exc.total} kept in {args.out} (run again with --resume to "
                f"finish)") if isinstance(exc, StudyInterrupted) else "before the first run"
        print(f"path-toolkit study: {how}; {kept}", file=sys.stderr)
        return 143 if terminated else 130
    except WorkerDied as exc:
        print(f"path-toolkit study: {exc}", file=sys.stderr)
        return 1
    finally:
        restore()
    n_valid = sum(bool(r["valid"]) for r in rows)
    report = sys.stderr if args.out == "-" else sys.stdout  # stdout may be the CSV itself
    print(format_summary(summarize(rows)), file=report)
    print(f"study: {len(rows)} runs, {n_valid} valid; wrote {args.out}", file=report)
    if n_valid < len(rows):
        print(f"path-toolkit study: {len(rows) - n_valid} runs found no collision-free path", file=sys.stderr)
        return 1
    return 0


def _sigterm_as_interrupt(received: list[int]):
    """Make SIGTERM stop the command like Ctrl-C (finished work kept); returns the undo."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def handler(signum, frame):
        received.append(signum)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    return lambda: signal.signal(signal.SIGTERM, previous)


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
    q.set_defaults(func=cmd_avoid)

    q = sub.add_parser("study", help="batch comparison, one CSV row per run")
    q.add_argument("scenarios", metavar="SCENARIO", nargs="+")
    q.add_argument("--algorithms", nargs="+", choices=ALGORITHM_NAMES, metavar="ALG",
                   help=f"algorithms (default all: {' '.join(ALGORITHM_NAMES)})")
    q.add_argument("--seeds", type=_positive_int, default=5, help="seeds per algorithm (default 5)")
    q.add_argument("--seed-start", type=_seed, default=0,
                   help="first seed: the runs use seeds S..S+N-1 (default 0)")
    q.add_argument("--resume", action="store_true",
                   help="keep the rows already in --out and run only the missing ones")
    q.add_argument("--workers", type=_positive_int, default=None,
                   help="processes (default: CPU count; capped at the CPU count and the number of runs)")
    q.add_argument("--pop", type=_positive_int, default=50)
    q.add_argument("--iters", type=_positive_int, default=100)
    q.add_argument("--points", type=_positive_int, default=4)
    q.add_argument("--refine", action="store_true", help="also refine every path")
    q.add_argument("--exact", action="store_true", help="report the ratio to the exact optimum")
    q.add_argument("--out", metavar="FILE.csv", required=True,
                   help="the CSV, one row per run, written as each run finishes ('-': stdout)")
    q.set_defaults(func=cmd_study)

    q = sub.add_parser("demo", help="the whole pipeline on the bundled paper scenario")
    q.add_argument("--out", metavar="DIR", default="out", help="output folder (default ./out)")
    q.set_defaults(func=cmd_demo)
    _add_verbosity(p, sub)
    return p


def _add_verbosity(parser: argparse.ArgumentParser, sub) -> None:
    """-v / -q on the top-level parser and after every subcommand (given after it, they replace the ones before)."""
    for q, default in [(parser, 0)] + [(c, argparse.SUPPRESS) for c in sub.choices.values()]:
        q.add_argument("-v", "--verbose", action="count", default=default,
                       help="more log output (-v: debug)")
        q.add_argument("-q", "--quiet", action="count", default=default,
                       help="less log output (-q: warnings only, -qq: errors only)")


class _LogFormat(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        return text if record.levelno < logging.WARNING else f"path-toolkit: {record.levelname.lower()}: {text}"


def _configure_logging(args) -> logging.Handler:
    """The toolkit's log (logger ``toolkit``) on stderr at the level -v / -q ask for (default INFO)."""
    level = {1: logging.DEBUG, 0: logging.INFO, -1: logging.WARNING}.get(
        max(-2, min(1, getattr(args, "verbose", 0) - getattr(args, "quiet", 0))), logging.ERROR)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_LogFormat())
    log = logging.getLogger("toolkit")
    handler.previous_level = log.level  # restored by main() on the way out
    log.addHandler(handler)
    log.setLevel(level)
    return handler


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = None
    handler = None
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return 2
        handler = _configure_logging(args)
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
    finally:
        if handler is not None:
            logging.getLogger("toolkit").removeHandler(handler)
            logging.getLogger("toolkit").setLevel(handler.previous_level)


if __name__ == "__main__":
    sys.exit(main())
