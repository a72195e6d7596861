"""The ``path-toolkit`` command line (docs/formats.md, "Command line"); ``python -m toolkit`` too.

Exit status: 0 done and valid; 1 done but the result is not valid (reason on
stderr, result still written); 2 bad input or usage (one line, no traceback);
3 internal error; 130 interrupted.
A SCENARIO argument that is not an existing file names a bundled scenario (``toolkit.bundled``).
Heavy packages (casadi, toppra, cvxpy) are imported by the commands that use them.
"""
from __future__ import annotations

import argparse
import logging
import math
import os
import sys
from pathlib import Path

from .errors import InputError
from .export import write_json_atomic
from .optimizers import ALGORITHMS  # a name table: imports no algorithm module

__all__ = ["main", "UsageError"]

ALGORITHM_NAMES = tuple(ALGORITHMS)
DOCS = "docs/formats.md in the source repository"

EXIT_CODES = """exit status:
  0    done and valid
  1    done but the result is not valid (no collision-free path, a profile over the
       wheel limits, the safety distance breached): reason on stderr, result still written
  2    bad input or usage: one line naming the argument or field, no traceback
  3    internal error (a bug): one line; --debug shows the traceback
  130  interrupted (Ctrl-C)
  143  terminated (SIGTERM)"""
_COMMANDS = ("plan", "exact", "profile", "avoid", "encounters", "study", "demo", "scenarios")


class UsageError(InputError):
    """Bad input or usage: exit 2 with this one-line message (which names the program)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too)
        raise UsageError(f"{self.prog}: {message}")


def _load(arg: str):
    """Load SCENARIO: an existing file, else the bundled scenario of that name."""
    from .bundled import resolve_scenario
    from .scenario import load_scenario

    return load_scenario(resolve_scenario(arg))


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


#: the range of ``run_avoidance(cruise_fraction=...)``, checked when the line is parsed
CRUISE_RANGE = (0.05, 1.0)


def _cruise_fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    lo, hi = CRUISE_RANGE
    if not lo <= v <= hi:  # also refuses nan
        raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text}")
    return v


def decision_budget_arg(text: str):
    """A decision budget (s, > 0), or ``none`` (iteration caps only)."""
    if text.strip().lower() == "none":
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds or none, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be > 0 (or none), got {text}")
    return v


# ----------------------------------------------------------------------------- commands


def cmd_plan(args) -> int:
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


def _path_from_result(path: str, scen, command: str = "profile"):
    """The path to time from a plan or exact result JSON: the refined path when valid
    (``command`` names the command in the error messages)."""
    import numpy as np

    from ._checks import FieldError, point
    from ._io import read_json
    from .geometry import certify

    data = read_json(path, "plan or exact result")
    if not isinstance(data, dict) or "path_m" not in data:
        raise UsageError(f"path-toolkit {command}: {path}: path_m: missing (expected a plan or exact result)")
    ref = data.get("refined")
    if ref is not None and not isinstance(ref, dict):
        raise UsageError(f"path-toolkit {command}: {path}: refined: expected an object")
    use_refined = isinstance(ref, dict) and ref.get("refined") is True and ref.get("valid") is True
    if use_refined and "path_m" not in ref:
        raise UsageError(f"path-toolkit {command}: {path}: refined.path_m: missing")
    key, raw = ("refined.path_m", ref["path_m"]) if use_refined else ("path_m", data["path_m"])
    if not isinstance(raw, list) or len(raw) < 2:
        raise UsageError(f"path-toolkit {command}: {path}: {key}: expected a list of at least two [x, y] points")
    try:
        p = np.array([point(q, f"{key}[{i}]") for i, q in enumerate(raw)], dtype=float)
    except FieldError as exc:
        raise UsageError(f"path-toolkit {command}: {path}: {exc}") from None
    cert = certify(p, scen)
    if not cert.valid:
        raise UsageError(f"path-toolkit {command}: {path}: {key} is not a valid path of {scen.name}: {cert.reason}")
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
        plot_wheel_profile(prof, robot=scen.robot, title=f"{scen.name}: {args.method} wheel profile, "
                           f"{prof.duration_s:.1f} s", path=args.plot)
    print(f"{scen.name}: {args.method}: {len(prof)} rows at Ts = {scen.robot.sample_time_s:g} s, duration "
          f"{prof.duration_s:.2f} s, peak wheel speed {check.max_wheel_speed_mps:.3f} m/s "
          f"(limit {check.wheel_speed_limit_mps:g}), peak wheel accel {check.max_wheel_accel_mps2:.3f} m/s^2 "
          f"(limit {check.wheel_accel_limit_mps2:g}), re-integration error {check.reintegration_error_m:.2e} m; "
          f"wrote {args.csv}")
    ex = info.get("executed") or {}
    clear = ex.get("min_clearance_m")
    print(f"executed motion (exact arcs of the CSV's wheel speeds): min clearance "
          f"{'n/a (no obstacles)' if clear is None else f'{clear:.4f} m'}, goal error {ex.get('goal_error_m', float('nan')):.4f} m, "
          f"{'safe' if ex.get('valid') else 'NOT safe'}")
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
        return _path_from_result(args.from_result, scen, command)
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
    from .profile import write_profile_csv

    scen = _load(args.scenario)
    if not 0 < args.cruise <= 1:
        raise UsageError(f"path-toolkit avoid: --cruise: must be in (0, 1], got {args.cruise}")
    observations = read_observations_csv(args.observations) if args.observations else None
    path = _nominal_path(args, scen, "avoid")
    if path is None:
        return 1
    run = run_avoidance(scen, path, strategy=args.strategy, cruise_fraction=args.cruise, evade=not args.no_evade,
                        observations=observations, decision_budget_s=args.decision_budget)
    settings = dict(run.summary.get("settings", {}), strategy=args.strategy, observations=args.observations,
                    decision_budget_s=args.decision_budget)
    s = run.summary
    if args.csv:
        write_profile_csv(run.profile, args.csv)
    if args.out:
        write_json_atomic(args.out, _with_provenance(s, scen, dict(settings, path=_path_source(args))))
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
    stopped = not s.get("breach_m") and not s.get("contact") and s.get("goal_reached") is False
    if not s["safety_kept"] and stopped:  # nothing breached, but the run ended before the goal
        problems.append("the run stopped before reaching the goal, so safety is not established for the "
                        "whole run" + (": " + "; ".join(s.get("reasons", [])) if s.get("reasons") else ""))
    elif not s["safety_kept"]:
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
    from .avoid.study import STUDY_STRATEGIES, encounter_table, run_encounters

    strategies = tuple(args.strategies.split(",")) if args.strategies else STUDY_STRATEGIES
    if "none" not in strategies or "auto" not in strategies:
        raise UsageError("path-toolkit encounters: --strategies must include none and auto (the table compares them)")
    from .bundled import resolve_scenario

    scenes = [str(resolve_scenario(p)) for p in args.scenarios]
    rows = run_encounters(args.n, scenes, seed=args.seed, strategies=strategies, workers=args.workers,
                          csv_path=args.out, noise_m=args.noise, latency_samples=args.latency, dropout=args.dropout,
                          decision_budget_s=args.decision_budget)
    encounter_table(rows)
    return 0


def cmd_study(args) -> int:
    from .studies import StudyInterrupted, WorkerDied, format_summary, study, summarize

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

    return run_demo(Path(args.out))


def cmd_scenarios(args) -> int:
    from .bundled import bundled_names, copy_bundled, scenario_summary

    if args.copy is None:
        names = bundled_names()
        width = max(map(len, names), default=0)
        for name in names:
            print(f"{name:<{width}}  {scenario_summary(name)}")
        return 0
    written = copy_bundled(args.copy, force=args.force)
    for f in written:
        print(f"wrote {f}")
    return 0


# ----------------------------------------------------------------------------- parser


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the epilogs' line breaks and appends each option's default to its help."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "%(default)" in text or action.default is argparse.SUPPRESS or not action.option_strings:
            return text
        if action.default is None:
            return text  # the help says what happens without the option
        shown = "off" if action.default is False else "%(default)s"
        return f"{text} (default: {shown})"


def _command(sub, name: str, help: str, example: str, description: str = ""):
    """A subcommand whose help ends with an example."""
    return sub.add_parser(name, help=help, description=description or help, formatter_class=_HelpFormatter,
                          epilog=f"example:\n  {example}\n\nFormats: {DOCS}.")


def _scenario_arg(q, nargs=None) -> None:
    q.add_argument("scenario" if nargs is None else "scenarios", metavar="SCENARIO", nargs=nargs,
                   help="scenario JSON file, or the name of a bundled scenario (see `path-toolkit scenarios`)")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _Parser(prog="path-toolkit", formatter_class=_HelpFormatter,
                description="Path planning, refinement, wheel profiles and moving-obstacle avoidance for "
                "differential-drive robots. SI units throughout (m, s, rad).",
                epilog=f"{EXIT_CODES}\n\nScenario schema, result JSON, CSV columns and exit codes: {DOCS}.\n"
                "Run `path-toolkit COMMAND --help` for a command's options and an example.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the traceback of an internal error (also accepted after the command)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    q = _command(sub, "plan", "global plan with a metaheuristic, optional CasADi refinement",
                 "path-toolkit plan paper_experiment1 --algorithm hgamcpso --seed 1 --refine --out plan.json "
                 "--plot plan.png")
    _scenario_arg(q)
    q.add_argument("--algorithm", choices=ALGORITHM_NAMES, default="hgamcpso", help="metaheuristic")
    q.add_argument("--seed", type=_seed, default=0, help="random seed (runs are repeatable)")
    q.add_argument("--pop", type=_positive_int, default=50, help="population size")
    q.add_argument("--iters", type=_positive_int, default=100, help="iterations")
    q.add_argument("--points", type=_positive_int, default=4, help="spline control points")
    q.add_argument("--formulation", choices=("penalty", "deb", "paper"), default="penalty",
                   help="path cost and answer rule (see toolkit.planning)")
    q.add_argument("--refine", action="store_true", help="refine with CasADi/IPOPT")
    q.add_argument("--out", metavar="FILE", help="plan-result JSON ('-' for stdout; default: not written)")
    q.add_argument("--plot", metavar="FILE", help="PNG of the path on the map (default: not drawn)")
    q.set_defaults(func=cmd_plan)

    q = _command(sub, "exact", "the certified shortest path (tangent visibility graph)",
                 "path-toolkit exact paper_experiment1 --out exact.json")
    _scenario_arg(q)
    q.add_argument("--out", metavar="FILE", help="JSON with length_m and path_m ('-' for stdout; default: not written)")
    q.set_defaults(func=cmd_exact)

    q = _command(sub, "profile", "wheel profiles (CSV) of a planned path",
                 "path-toolkit profile paper_experiment1 --from plan.json --method toppra --csv wheels.csv "
                 "--plot wheels.png")
    _scenario_arg(q)
    q.add_argument("--from", dest="from_result", metavar="RESULT.json",
                   help="plan or exact result to time (default: plan with hgamcpso and refine first)")
    q.add_argument("--method", choices=("toppra", "ruckig", "polyfit"), default="toppra",
                   help="time parameterisation: speed+accel limits, +jerk, or the paper's polynomial fit")
    q.add_argument("--form", choices=("auto", "yx", "parametric"), default="auto",
                   help="polyfit only: the paper's y(x), the parametric x(s), y(s), or y(x) when possible")
    q.add_argument("--csv", metavar="FILE", required=True, help="wheel-profile CSV (required; '-' for stdout)")
    q.add_argument("--plot", metavar="FILE", help="PNG of the wheel velocities (default: not drawn)")
    q.set_defaults(func=cmd_profile)

    q = _command(sub, "avoid", "drive the planned path among moving obstacles",
                 "path-toolkit avoid paper_experiment2 --strategy auto --csv run.csv --out run.json --plot run.png")
    _scenario_arg(q)
    q.add_argument("--strategy", choices=("auto", "rescale", "replan"), default="auto",
                   help="change speed (QP), re-optimise locally (CasADi), or the cheaper feasible one")
    q.add_argument("--from", dest="from_result", metavar="RESULT.json",
                   help="plan or exact result to drive (default: plan with hgamcpso and refine first)")
    q.add_argument("--cruise", type=_cruise_fraction, default=0.7,
                   help="nominal speed as a fraction of the wheel limits (headroom to speed up)")
    q.add_argument("--no-evade", action="store_true",
                   help="the paper's two methods only: no evasive manoeuvre to a refuge off the path")
    q.add_argument("--csv", metavar="FILE", help="the executed run (wheel-profile CSV; default: not written)")
    q.add_argument("--out", metavar="FILE", help="JSON summary with the event log (default: not written)")
    q.add_argument("--plot", metavar="FILE",
                   help="PNG: paths, distance to the obstacles, wheel velocities (default: not drawn)")
    q.add_argument("--decision-budget", type=decision_budget_arg, default=None, metavar="S",
                   help="wall-clock budget of each step's decisions (s), as a robot would run; none: iteration "
                        "caps only, the same run on every machine (default none: a result to cite must repeat)")
    q.add_argument("--observations", metavar="FILE.csv",
                   help="replay recorded obstacle observations (columns t_s,id,x_m,y_m,radius_m); the "
                        "scenario's moving obstacles are then ignored (default: simulate them)")
    q.add_argument("--animate", metavar="FILE",
                   help="animation of the run: .gif, .mp4 (needs ffmpeg) or .html (self-contained player) "
                        "(default: none)")
    q.set_defaults(func=cmd_avoid)

    q = _command(sub, "encounters", "safety study: seeded random moving-obstacle encounters, every strategy",
                 "path-toolkit encounters paper_experiment1 cluttered_28 --n 100 --workers 2 --out enc.csv")
    _scenario_arg(q, nargs="+")
    q.add_argument("--n", type=_positive_int, default=100, help="number of encounters (encounter i on scene i mod count)")
    q.add_argument("--seed", type=_seed, default=0, help="random seed of the encounters")
    q.add_argument("--workers", type=_positive_int, default=1, help="worker processes")
    q.add_argument("--strategies", default="none,rescale,replan,auto", help="comma-separated strategies")
    q.add_argument("--noise", type=float, default=0.0, help="observation noise sigma (m)")
    q.add_argument("--latency", type=int, default=0, help="observation latency (samples)")
    q.add_argument("--dropout", type=float, default=0.0, help="probability that an observation is lost")
    q.add_argument("--decision-budget", type=decision_budget_arg, default=None, metavar="S",
                   help="wall-clock budget of each step's decisions (s); none: iteration caps only, rows identical "
                        "on every machine (default none)")
    q.add_argument("--out", metavar="FILE.csv", help="rows streamed here, one per encounter and strategy "
                   "(default: not written)")
    q.set_defaults(func=cmd_encounters)

    q = _command(sub, "study", "batch comparison, one CSV row per run",
                 "path-toolkit study paper_experiment1 sparse_3 cluttered_28 --seeds 20 --workers 2 --refine "
                 "--exact --out study.csv")
    _scenario_arg(q, nargs="+")
    q.add_argument("--algorithms", nargs="+", choices=ALGORITHM_NAMES, metavar="ALG",
                   help=f"algorithms (default: all, {' '.join(ALGORITHM_NAMES)})")
    q.add_argument("--seeds", type=_positive_int, default=5, help="seeds per algorithm")
    q.add_argument("--seed-start", type=_seed, default=0, help="first seed: the runs use seeds S..S+N-1")
    q.add_argument("--resume", action="store_true",
                   help="keep the rows already in --out and run only the missing ones")
    q.add_argument("--workers", type=_positive_int, default=None,
                   help="processes (default: the CPU count; capped at the CPU count and the number of runs)")
    q.add_argument("--pop", type=_positive_int, default=50, help="population size")
    q.add_argument("--iters", type=_positive_int, default=100, help="iterations")
    q.add_argument("--points", type=_positive_int, default=4, help="spline control points")
    q.add_argument("--refine", action="store_true", help="also refine every path")
    q.add_argument("--exact", action="store_true", help="report the ratio to the exact optimum")
    q.add_argument("--out", metavar="FILE.csv", required=True,
                   help="the CSV, one row per run, written as each run finishes ('-': stdout) (required)")
    q.set_defaults(func=cmd_study)

    q = _command(sub, "demo", "the whole pipeline on the bundled paper scenario", "path-toolkit demo --out out")
    q.add_argument("--out", metavar="DIR", default="out", help="output folder")
    q.set_defaults(func=cmd_demo)

    q = _command(sub, "scenarios", "list the bundled scenarios, or copy them out",
                 "path-toolkit scenarios --copy my_scenarios",
                 description="List the bundled scenarios (name and first line of the description); any "
                 "command's SCENARIO argument accepts these names. --copy DIR writes them as files to edit.")
    q.add_argument("--copy", metavar="DIR", help="copy every bundled scenario file into DIR (default: only list)")
    q.add_argument("--force", action="store_true", help="with --copy: overwrite files that already exist")
    q.set_defaults(func=cmd_scenarios)
    _add_verbosity(p, sub)
    return p


def _add_verbosity(parser: argparse.ArgumentParser, sub) -> None:
    """-v / -q on the top-level parser and after every subcommand (given after it, they replace the ones before)."""
    for q, default in [(parser, 0)] + [(c, argparse.SUPPRESS) for c in sub.choices.values()]:
        q.add_argument("-v", "--verbose", action="count", default=default,
                       help="more log output (-v: debug; default: info)")
        q.add_argument("-q", "--quiet", action="count", default=default,
                       help="less log output (-q: warnings only, -qq: errors only; default: info)")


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


def _remove_logging() -> None:
    """Undo :func:`_configure_logging` (main() may run several times in one process)."""
    log = logging.getLogger("toolkit")
    for handler in list(log.handlers):
        if hasattr(handler, "previous_level"):
            log.removeHandler(handler)
            log.setLevel(handler.previous_level)


#: options holding an output file (checked before any work starts)
_OUTPUT_OPTIONS = ("out", "csv", "plot", "animate")


def _check_outputs(args) -> None:
    """Refuse, before the work, every output argument that cannot be written."""
    from ._io import check_output, check_output_dir

    if args.command == "demo":
        check_output_dir(args.out, "--out")
        return
    seen = {}
    for name in _OUTPUT_OPTIONS:
        value = getattr(args, name, None)
        check_output(value, f"--{name}")
        if value == "-" and getattr(sys.stdout, "unfiltered", sys.stdout) is None:
            raise UsageError(f"path-toolkit {args.command}: --{name} -: standard output is closed; give a file")
        if value == "-" and "-" in seen:
            raise UsageError(f"path-toolkit {args.command}: --{name} and --{seen['-']} both write to stdout (-); give one of them a file")
        if value == "-":
            seen["-"] = name
        elif value is not None:
            real = os.path.realpath(value)
            if real in seen:
                raise UsageError(f"path-toolkit {args.command}: --{name} and --{seen[real]} name the same file: {value}")
            seen[real] = name
    inputs = [getattr(args, "scenario", None), *(getattr(args, "scenarios", None) or []),
              getattr(args, "from_result", None), getattr(args, "observations", None)]
    for value in filter(None, inputs):  # an output must never replace what the command reads
        real = os.path.realpath(value)
        if real in seen and os.path.isfile(real):
            raise UsageError(f"path-toolkit {args.command}: --{seen[real]} would overwrite the input file {value}")


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread so that cleanups (temporary files) run."""


def _on_sigterm(signum, frame):
    raise _Terminated()


class _SafeText:
    """A text stream that escapes control characters (a scenario name with ESC or CR
    must not drive the terminal); newlines pass, tabs become spaces. Binary writes to
    ``.buffer`` (``--out -``) are untouched and go to ``data`` when given: with an output
    on stdout, the messages go to stderr and stdout holds the data alone."""

    def __init__(self, stream, data=None):
        self._stream = stream
        self.unfiltered = stream  # for progress bars, whose carriage returns must reach the terminal
        if data is not None:
            self.buffer = getattr(data, "buffer", None)
            self.data = data

    def write(self, text: str) -> int:
        from ._checks import safe_text

        if self._stream is None:  # the stream was closed by the caller (`>&-`): messages go nowhere
            return len(text)
        lines = text.split("\n")
        return self._stream.write("\n".join(safe_text(ln.replace("\t", " "), limit=1 << 30) for ln in lines))

    def flush(self) -> None:
        if self._stream is not None:
            self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _split_debug(argv: list[str]) -> tuple[list[str], bool]:
    """``--debug`` is accepted anywhere on the line (before or after the command)."""
    rest = [a for a in argv if a != "--debug"]
    return rest, len(rest) != len(argv)


def _run(parser, argv: list[str]) -> int:
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    _check_outputs(args)
    _configure_logging(args)
    if any(getattr(args, name, None) == "-" for name in _OUTPUT_OPTIONS):
        sys.stdout = _SafeText(sys.stderr, data=sys.stdout)  # restored by main()
    return int(args.func(args))


def main(argv: list[str] | None = None) -> int:
    """The console script. Exit status (DESIGN.md, "Command line"): 0 done and valid;
    1 not valid or a solve that cannot finish (:class:`toolkit.SolveError`); 2 bad input
    or usage (:class:`toolkit.InputError`, one line); 3 internal error (one line, the
    traceback with ``--debug``); 130 Ctrl-C; 143 SIGTERM."""
    import signal
    import threading
    import traceback

    from ._checks import safe_text
    from .errors import InputError, SolveError

    argv, debug = _split_debug(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    command = next((a for a in argv if a in _COMMANDS), None)
    prog = f"path-toolkit{' ' + command if command else ''}"
    old_out, old_err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _SafeText(old_out), _SafeText(old_err)
    in_main_thread = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _on_sigterm) if in_main_thread else None

    def fail(code: int, message: str) -> int:
        if debug:
            traceback.print_exc()
        print(safe_text(message, limit=2000), file=sys.stderr)
        return code

    from .interrupt import interrupts_not_lost

    try:
        # an interrupt landing in a garbage-collection callback would be lost: sent again
        with interrupts_not_lost({KeyboardInterrupt: signal.SIGINT, _Terminated: signal.SIGTERM}):
            return _run(parser, argv)
    except UsageError as exc:
        return fail(2, str(exc))
    except InputError as exc:  # bad input, also an output path that cannot be written
        return fail(2, f"{prog}: {exc}")
    except SolveError as exc:
        return fail(1, f"{prog}: {exc}")
    except KeyboardInterrupt:
        return fail(130, f"{prog}: interrupted")
    except _Terminated:
        return fail(143, f"{prog}: terminated")
    except SystemExit as exc:  # argparse --help / --version
        return exc.code if isinstance(exc.code, int) else 0
    except Exception as exc:  # a bug (MemoryError and RecursionError included): one line
        return fail(3, f"{prog}: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback)")
    finally:
        sys.stdout, sys.stderr = old_out, old_err
        _remove_logging()
        if in_main_thread:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":
    sys.exit(main())
