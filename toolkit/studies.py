"""Batch comparisons: algorithms x seeds x scenarios, one CSV row per run.

:func:`study` takes any :class:`concurrent.futures.Executor` (a process pool by
default), so a ``dask.distributed`` client's executor (``Client.get_executor()``)
runs the same study on a cluster. Each run depends only on its own arguments and
seed, so the rows are identical whichever executor runs them (bar the wall-time
columns), and they are returned in task order, not completion order.

Long studies can be watched, stopped and resumed (``out=``, ``resume=``): each row
is appended to the CSV and flushed as soon as its run finishes (the header
first), so an interrupt or a dead worker loses no finished row; ``resume=True``
skips the tasks whose row is already in the file (same scenario, scenario hash,
algorithm, seed and options) and appends the rest. While the study runs the
rows are in completion order; when it finishes the file is rewritten (atomically)
in task order, so an interrupted-then-resumed study ends with the same rows in
the same order as an uninterrupted one (bar the wall-time columns). Rows in a
resumed file that belong to no task of the study are kept, after the others.

The worker processes of the default pool die with their parent (Linux
``PR_SET_PDEATHSIG``, plus a watchdog thread on other systems) and ignore Ctrl-C:
the parent stops them. Progress is logged on the ``toolkit.studies`` logger, or
shown as a tqdm bar when stderr is a terminal.
"""
from __future__ import annotations

import csv
import io
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence

from .errors import InputError, SolveError
from .scenario import Scenario

__all__ = ["StudyTask", "run_task", "result_row", "study", "write_study_csv", "read_study_csv", "STUDY_COLUMNS",
           "KEY_COLUMNS", "WorkerDied", "StudyInterrupted", "summarize", "format_summary", "study_tasks"]

logger = logging.getLogger(__name__)

STUDY_COLUMNS = [
    "scenario", "algorithm", "seed", "pop_size", "max_iter", "max_evaluations", "n_points", "formulation",
    "length_m", "valid", "min_clearance_m", "iterations_to_best", "evaluations", "wall_time_s",
    "refined_length_m", "refined_valid", "refine_time_s", "exact_length_m", "ratio_to_exact",
    "refined_ratio_to_exact", "optimal_class", "options", "scenario_sha256", "toolkit_version",
]
#: the columns that identify a run (with whether it was refined and compared to the exact optimum)
KEY_COLUMNS = ("scenario", "scenario_sha256", "algorithm", "seed", "pop_size", "max_iter", "max_evaluations",
               "n_points", "formulation", "options")
#: columns that differ between two runs of the same task
TIMING_COLUMNS = ("wall_time_s", "refine_time_s")
_INT_COLUMNS = {"seed", "pop_size", "max_iter", "max_evaluations", "n_points", "iterations_to_best", "evaluations"}
_BOOL_COLUMNS = {"valid", "refined_valid", "optimal_class"}
_FLOAT_COLUMNS = {"length_m", "min_clearance_m", "wall_time_s", "refined_length_m", "refine_time_s",
                  "exact_length_m", "ratio_to_exact", "refined_ratio_to_exact"}
#: plan() keywords a study sets itself; the others may be passed through
_STUDY_OWNED = {"scenario", "algorithm", "seed", "pop_size", "max_iter", "max_evaluations", "n_points",
                "formulation", "refine", "callback"}

#: Refined length within this fraction of the exact optimum = the globally optimal homotopy class.
OPTIMAL_CLASS_TOL = 1e-3
#: seconds between the worker watchdog's checks that the parent is alive
WATCHDOG_PERIOD_S = 1.0
#: progress log lines (no terminal): every ~5 % of the runs but at most one per
#: LOG_EVERY_MIN_S, and at least one per LOG_EVERY_MAX_S while runs finish, plus the last
LOG_EVERY_MIN_S = 2.0
LOG_EVERY_MAX_S = 60.0


class WorkerDied(SolveError):
    """A worker process died mid-study (killed, out of memory); the finished rows are kept."""


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C (or a signal the caller maps to KeyboardInterrupt) stopped the study;
    ``rows_kept`` finished rows are in ``out``."""

    def __init__(self, rows_kept: int, total: int, out):
        super().__init__(f"interrupted: {rows_kept} of {total} rows kept")
        self.rows_kept, self.total, self.out = rows_kept, total, out


@dataclass(frozen=True)
class StudyTask:
    """One run: a scenario, an algorithm, a seed and the planner's options."""

    scenario: Scenario
    algorithm: str
    seed: int
    pop_size: int = 50
    max_iter: int = 100
    max_evaluations: int | None = None
    n_points: int = 4
    formulation: str = "penalty"
    refine: bool = False
    exact_length_m: float | None = None
    options: tuple = ()  # extra algorithm options as (key, value) pairs
    scenario_sha256: str = field(default="", compare=False)

    def key(self) -> tuple:
        """The identity of this run as its CSV row spells it (see :func:`_row_key`)."""
        values = {"scenario": self.scenario.name, "scenario_sha256": self.scenario_sha256 or _sha(self.scenario),
                  "algorithm": self.algorithm, "seed": self.seed, "pop_size": self.pop_size,
                  "max_iter": self.max_iter, "max_evaluations": "" if self.max_evaluations is None
                  else self.max_evaluations, "n_points": self.n_points, "formulation": self.formulation,
                  "options": _options_text(dict(self.options))}
        return tuple(str(_fmt(values[c])) for c in KEY_COLUMNS) + (self.refine, self.exact_length_m is not None)


def _row_key(row: dict) -> tuple:
    """The identity of a CSV row (strings): KEY_COLUMNS, refined or not, with the exact optimum or not."""
    return tuple(row[c] for c in KEY_COLUMNS) + (row["refined_valid"] != "", row["exact_length_m"] != "")


def _sha(scenario: Scenario) -> str:
    from .provenance import scenario_sha256

    return scenario_sha256(scenario)


def _options_text(options: dict) -> str:
    return json.dumps(options, sort_keys=True) if options else ""


def run_task(task: StudyTask) -> dict:
    """Run one task and return its CSV row (a dict keyed by STUDY_COLUMNS)."""
    from .planning import plan

    r = plan(task.scenario, task.algorithm, seed=task.seed, pop_size=task.pop_size, max_iter=task.max_iter,
             max_evaluations=task.max_evaluations, n_points=task.n_points, formulation=task.formulation,
             refine=task.refine, **dict(task.options))
    return result_row(r, exact_length_m=task.exact_length_m, max_evaluations=task.max_evaluations,
                      options=dict(task.options), scenario_sha256=task.scenario_sha256 or None)


def result_row(r, *, exact_length_m: float | None = None, max_evaluations: int | None = None,
               options: dict | None = None, scenario_sha256: str | None = None) -> dict:
    """The CSV row (keyed by STUDY_COLUMNS) of a :class:`toolkit.planning.PlanResult`."""
    from . import __version__

    row = {
        "scenario": r.scenario.name, "algorithm": r.algorithm, "seed": r.seed,
        "pop_size": r.pop_size, "max_iter": r.max_iter,
        "max_evaluations": max_evaluations if max_evaluations is not None else "",
        "n_points": r.options["n_points"], "formulation": r.options["formulation"],
        "length_m": r.length_m, "valid": r.valid, "min_clearance_m": r.certificate.min_clearance_m,
        "iterations_to_best": r.iterations_to_best, "evaluations": r.optimizer.evaluations,
        "wall_time_s": r.wall_time_s,
        "refined_length_m": "", "refined_valid": "", "refine_time_s": "",
        "exact_length_m": "", "ratio_to_exact": "", "refined_ratio_to_exact": "", "optimal_class": "",
        "options": _options_text(options or {}),
        "scenario_sha256": scenario_sha256 or _sha(r.scenario), "toolkit_version": __version__,
    }
    if r.refined is not None:
        row.update(refined_length_m=r.refined.length_m, refined_valid=r.refined.valid,
                   refine_time_s=r.refined.wall_time_s)
    if exact_length_m is not None:
        row["exact_length_m"] = exact_length_m
        if r.valid:
            row["ratio_to_exact"] = r.length_m / exact_length_m
        if r.refined is not None and r.refined.valid:
            row["refined_ratio_to_exact"] = r.refined.length_m / exact_length_m
            row["optimal_class"] = r.refined.length_m <= exact_length_m * (1.0 + OPTIMAL_CLASS_TOL)
    return row


# ----------------------------------------------------------------------------- argument checks
def _is_int(v) -> bool:
    import numpy as np

    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _check_int(name: str, value, minimum: int, *, optional: bool = False) -> None:
    if optional and value is None:
        return
    if not _is_int(value) or value < minimum:
        none = "None or " if optional else ""
        raise InputError(f"{name}: must be {none}an integer >= {minimum}, got {value!r}")


def _check_flags(**flags) -> None:
    for name, value in flags.items():
        if not isinstance(value, bool):
            raise InputError(f"{name}: must be True or False, got {value!r}")


def _check_scenarios(scenarios) -> list[Scenario]:
    if isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    scenarios = list(scenarios) if isinstance(scenarios, Iterable) else None
    if not scenarios or not all(isinstance(s, Scenario) for s in scenarios):
        raise InputError("scenarios: expected a non-empty sequence of Scenario")
    seen = set()
    for s in scenarios:
        if s.name in seen:
            raise InputError(f"scenarios: two share the name {s.name!r}; give each a distinct name")
        seen.add(s.name)
    return scenarios


def _check_algorithms(algorithms) -> list[str]:
    from .optimizers import ALGORITHMS

    if isinstance(algorithms, str):
        algorithms = [algorithms]
    algorithms = list(algorithms) if isinstance(algorithms, Iterable) else []
    if not algorithms:
        raise InputError("algorithms: expected a non-empty sequence of names")
    out = []
    for a in algorithms:
        if not isinstance(a, str) or a.lower() not in ALGORITHMS:
            raise InputError(f"algorithms: unknown {a!r} (choose from {', '.join(ALGORITHMS)})")
        if a.lower() not in out:
            out.append(a.lower())
    return out


def _check_seeds(seeds) -> list[int]:
    seeds = list(seeds) if isinstance(seeds, Iterable) and not isinstance(seeds, str) else None
    if not seeds:
        raise InputError("seeds: expected a non-empty sequence of integers >= 0")
    for s in seeds:
        if not _is_int(s) or s < 0:
            raise InputError(f"seeds: every seed must be an integer >= 0, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise InputError("seeds: a seed is repeated (each run must be distinct)")
    return [int(s) for s in seeds]


def _check_plan_options(scenario: Scenario, algorithms: list[str], task_fields: dict, extra: dict) -> None:
    """Budget and path-model fields, and the pass-through options (plan's own or every algorithm's)."""
    import inspect

    from .optimizers import algorithm_settings
    from .planning import FORMULATIONS, PathCost, plan

    _check_int("pop_size", task_fields.get("pop_size", 50), 2)
    _check_int("max_iter", task_fields.get("max_iter", 100), 1)
    _check_int("max_evaluations", task_fields.get("max_evaluations"), 1, optional=True)
    _check_int("n_points", task_fields.get("n_points", 4), 1)
    formulation = task_fields.get("formulation", "penalty")
    if formulation not in FORMULATIONS:
        raise InputError(f"formulation: expected one of {FORMULATIONS}, got {formulation!r}")
    plan_keys = set(inspect.signature(plan).parameters) - _STUDY_OWNED - {"algorithm_options"}
    for k, v in extra.items():
        if k in _STUDY_OWNED:
            raise InputError(f"{k}: set by the study itself (use its own argument)")
        if k not in plan_keys:
            for a in algorithms:
                algorithm_settings(a, **{k: v})  # names a setting some algorithm lacks
    try:
        json.dumps(extra, allow_nan=False)
    except (TypeError, ValueError):
        raise InputError(f"options: {', '.join(extra)}: values must be plain JSON data (numbers, strings, "
                         "lists)") from None
    init = extra.get("init", "free")
    if init not in ("free", "uniform"):
        raise InputError(f"init: expected 'free' or 'uniform', got {init!r}")
    try:
        PathCost(scenario, n_points=task_fields.get("n_points", 4), n_samples=extra.get("n_samples", 200),
                 formulation=formulation, beta=extra.get("beta"))
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc)) from None


def _check_run_args(executor, workers, progress, out, resume) -> None:
    if executor is not None and not callable(getattr(executor, "submit", None)):
        raise InputError(f"executor: expected a concurrent.futures.Executor, got {type(executor).__name__}")
    _check_int("workers", workers, 1, optional=True)
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise InputError("progress: expected True, False, None or a callable(done, total, row)")
    if out is not None and not isinstance(out, (str, os.PathLike)):
        raise InputError(f"out: expected a path, got {type(out).__name__}")
    if out is not None and str(out) == "":
        raise InputError("out: empty path")
    _check_flags(resume=resume)
    if resume and (out is None or str(out) == "-"):
        raise InputError("resume: needs out= a CSV file to resume (not stdout)")


def study_tasks(scenarios: Sequence[Scenario], algorithms: Iterable[str], seeds: Iterable[int], *,
                refine: bool = False, exact_lengths: dict | None = None, **plan_options) -> list[StudyTask]:
    """The tasks of a study in task order (scenario, then algorithm, then seed), validated."""
    scenarios = _check_scenarios(scenarios)
    algorithms = _check_algorithms(algorithms)
    seeds = _check_seeds(seeds)
    _check_flags(refine=refine)
    task_fields = {k: plan_options.pop(k) for k in ("pop_size", "max_iter", "max_evaluations", "n_points",
                                                   "formulation") if k in plan_options}
    _check_plan_options(scenarios[0], algorithms, task_fields, plan_options)
    hashes = {s.name: _sha(s) for s in scenarios}
    exact_lengths = exact_lengths or {}
    options = tuple(sorted(plan_options.items()))
    return [StudyTask(scenario=s, algorithm=a, seed=seed, refine=refine, exact_length_m=exact_lengths.get(s.name),
                      options=options, scenario_sha256=hashes[s.name], **task_fields)
            for s in scenarios for a in algorithms for seed in seeds]


# ----------------------------------------------------------------------------- worker processes
def _die_with_parent() -> None:
    """In a worker: be killed when the parent dies (Linux prctl), else watch getppid()."""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the watchdog below still runs
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(WATCHDOG_PERIOD_S)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="toolkit-parent-watchdog", daemon=True).start()


def _worker_init() -> None:
    """Pool initializer: Ctrl-C goes to the whole process group, but only the parent
    acts on it (it stops the workers); the parent's SIGTERM handler is not inherited."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # also blocked: a solver's own SIGINT handler
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})  # (IPOPT's) must not cut a run short
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent()


def _pool_size(workers: int | None, n_tasks: int) -> int:
    """``workers`` (default: the CPU count) capped at the number of tasks and of CPUs."""
    cpus = os.cpu_count() or 1
    return max(1, min(workers or cpus, cpus, n_tasks))


def _kill_pool(executor: ProcessPoolExecutor) -> None:
    """Kill the pool's worker processes now (shutdown() would wait for their running tasks).

    concurrent.futures has no public handle on its processes: ``_processes`` is the
    stdlib's own attribute (pid -> Process), read defensively.
    """
    for proc in list((getattr(executor, "_processes", None) or {}).values()):
        try:
            proc.kill()
        except (OSError, ValueError, AttributeError):
            pass


def _quiet_pool_manager(previous):
    """A thread excepthook that drops what the pool's manager thread raises while the
    workers we just killed go away (expected, not a bug: no traceback on Ctrl-C/SIGTERM)."""
    def hook(args):
        if type(args.thread).__name__ != "_ExecutorManagerThread":
            previous(args)
    return hook


def _execute(tasks: list[StudyTask], executor: Executor | None, workers: int | None,
             on_row: Callable[[int, dict], None]) -> None:
    """Run ``tasks``, calling ``on_row(index, row)`` as each finishes.

    Raises :class:`WorkerDied` after the other runs' rows are delivered if a pool
    worker died; any other exception or an interrupt cancels the rest at once.
    """
    if not tasks:
        return
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=_pool_size(workers, len(tasks)), initializer=_worker_init)
    futures = {}
    broken = None
    hook = threading.excepthook
    try:
        futures = {executor.submit(run_task, t): i for i, t in enumerate(tasks)}
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except BrokenProcessPool as exc:
                broken = exc
                continue
            on_row(futures[fut], row)
    except BaseException:
        for f in futures:
            f.cancel()
        if own:
            threading.excepthook = _quiet_pool_manager(hook)
            _kill_pool(executor)
        raise
    finally:
        if own:
            executor.shutdown(wait=True, cancel_futures=True)
        threading.excepthook = hook
    if broken is not None:
        raise WorkerDied("a worker process died (killed by a signal or out of memory)") from broken


# ----------------------------------------------------------------------------- progress
class _Progress:
    """A tqdm bar (rate, ETA) when stderr is a terminal, else a log line every ~5 %."""

    def __init__(self, total: int, mode, *, already: int = 0):
        self.total, self.done, self.t0 = total, 0, time.monotonic()
        self.last_log = self.t0
        self.callback = mode if callable(mode) and not isinstance(mode, bool) else None
        self.bar = None
        self.log = mode is True
        if mode is True and total and _stderr_is_terminal():
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc="study", unit="run", dynamic_ncols=True,
                                file=getattr(sys.stderr, "unfiltered", sys.stderr))  # the CLI escapes \r
                self.log = False
            except ImportError:
                pass
        if self.log and already:
            logger.info("study: %d rows already done, %d to run", already, total)

    def update(self, row: dict) -> None:
        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
        now = time.monotonic()
        since = now - self.last_log
        if self.log and (self.done == self.total or since >= LOG_EVERY_MAX_S
                         or (since >= LOG_EVERY_MIN_S and self.done % max(1, self.total // 20) == 0)):
            self.last_log = now
            elapsed = now - self.t0
            rate = self.done / elapsed if elapsed > 0 else math.inf
            eta = (self.total - self.done) / rate if rate > 0 else math.inf
            logger.info("study: %d/%d runs done (%.3g runs/s, ETA %s)", self.done, self.total, rate,
                        _duration(eta))
        if self.callback is not None:
            self.callback(self.done, self.total, row)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _stderr_is_terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s // 60:.0f} min {s % 60:.0f} s"
    return f"{s // 3600:.0f} h {s % 3600 // 60:.0f} min"


# ----------------------------------------------------------------------------- the CSV
class _CsvSink:
    """The study CSV, written a row at a time (header first, flushed after each row).

    With ``resume`` the rows already in the file are read first (a partial last
    line, from a crash mid-write, is dropped) and new rows are appended.
    """

    def __init__(self, out, resume: bool):
        self.out = out
        self.stdout = str(out) == "-"
        self.lines: list[dict] = []  # every row in the file, as strings
        if resume and not self.stdout and Path(out).exists():
            self.lines = _read_rows(Path(out))
        elif not resume and os.path.isfile(out) and os.path.getsize(out) > 0:
            # never destroy finished rows of an earlier study: the user decides
            raise InputError(f"out: {out} exists and is not empty: pass resume (--resume) to finish it, "
                             "or remove it to start again")
        if self.stdout:
            # the CLI diverts its messages from stdout when the data goes there; ``data`` is the real one
            self.fh, self.own = getattr(sys.stdout, "data", sys.stdout), False
        else:
            self.fh, self.own = open(out, "a" if self.lines else "w", encoding="utf-8", newline=""), True
        self.writer = csv.DictWriter(self.fh, fieldnames=STUDY_COLUMNS, lineterminator="\n")
        if not self.lines:
            self.writer.writeheader()
            self.fh.flush()

    def add(self, row: dict) -> dict:
        text = {k: str(_fmt(row.get(k, ""))) for k in STUDY_COLUMNS}
        self.writer.writerow(text)
        self.fh.flush()
        self.lines.append(text)
        return text

    def close(self) -> None:
        if self.own:
            self.fh.close()

    def finish(self, order: list[tuple]) -> None:
        """Rewrite the file with the rows in ``order`` (task keys), then the others, atomically."""
        self.close()
        if self.stdout or not os.path.isfile(self.out):
            return  # a device or a pipe: the stream is all there is
        by_key, others = {}, []
        for line in self.lines:
            k = _row_key(line)
            if k in by_key:
                others.append(line)
            else:
                by_key[k] = line
        rows = [by_key.pop(k) for k in order if k in by_key] + list(by_key.values()) + others
        if rows == self.lines:
            return
        if len(rows) > len(order):
            logger.warning("study: %s: %d rows belong to no task of this study; kept after the others",
                           self.out, len(rows) - len(order))
        from .export import write_text_atomic

        write_text_atomic(os.path.realpath(self.out), _csv_text(rows))


def _csv_text(rows: Sequence[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=STUDY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for row in rows:
        w.writerow({k: _fmt(row.get(k, "")) for k in STUDY_COLUMNS})
    return buf.getvalue()


def _read_rows(path: Path) -> list[dict]:
    """The rows of a study CSV as strings; drops (and truncates) a partial last line."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    if text and not text.endswith("\n"):
        keep = text.rfind("\n") + 1
        logger.warning("study: %s: dropped a partial last line (a run interrupted mid-write)", path)
        text = text[:keep]
        with open(path, "r+", encoding="utf-8", newline="") as fh:
            fh.truncate(len(text.encode("utf-8")))
    if not text:
        return []
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames != STUDY_COLUMNS:
        raise InputError(f"{path}: not a study CSV with this toolkit's columns; write to a new file or drop "
                         "resume")
    rows = list(reader)
    for i, r in enumerate(rows, start=2):
        if None in r or any(v is None for v in r.values()):
            raise InputError(f"{path}: line {i}: expected {len(STUDY_COLUMNS)} values")
    return rows


def _parse(row: dict) -> dict:
    """A CSV row (strings) back to the values :func:`result_row` gives (bit-exact floats)."""
    out = {}
    for k, v in row.items():
        if v == "" or k not in (_INT_COLUMNS | _BOOL_COLUMNS | _FLOAT_COLUMNS):
            out[k] = v
        elif k in _INT_COLUMNS:
            out[k] = int(v)
        elif k in _BOOL_COLUMNS:
            out[k] = v == "True"
        else:
            out[k] = float(v)
    return out


def read_study_csv(path: str | os.PathLike) -> list[dict]:
    """The rows of a study CSV, typed as :func:`study` returns them."""
    return [_parse(r) for r in _read_rows(Path(path))]


def write_study_csv(rows: Sequence[dict], path: str | os.PathLike) -> None:
    """Write study rows as CSV (columns STUDY_COLUMNS), atomically."""
    from .export import write_text_atomic

    write_text_atomic(path, _csv_text(rows))


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return v


# ----------------------------------------------------------------------------- the study
def study(scenarios: Sequence[Scenario], algorithms: Iterable[str], seeds: Iterable[int], *,
          executor: Executor | None = None, workers: int | None = None,
          progress: Callable[[int, int, dict], None] | bool | None = True,
          refine: bool = False, exact: bool = False, out: str | os.PathLike | None = None,
          resume: bool = False, **plan_options) -> list[dict]:
    """Run every (scenario, algorithm, seed) and return the rows in task order.

    Parameters
    ----------
    scenarios : distinct-named scenarios. algorithms : names of ``ALGORITHMS``.
    seeds : distinct integers >= 0.
    executor : any concurrent.futures.Executor; default a ProcessPoolExecutor with
        ``workers`` processes, capped at the number of tasks and of CPUs (closed at
        the end). A given executor is not shut down.
    progress : True: a tqdm bar when stderr is a terminal, else INFO lines on the
        ``toolkit.studies`` logger; a callable gets (done, total, row); False: nothing.
    refine : also refine each path (adds refined columns).
    exact : compute each scenario's exact optimum once and report ratios to it.
    out : CSV path (or "-" for stdout): rows are streamed to it as they finish and
        the file ends in task order (see the module docstring).
    resume : keep the rows already in ``out`` and run only the missing tasks.
    plan_options : pop_size, max_iter, max_evaluations, n_points, formulation, plan's
        own options (beta, init, n_samples, refine_options) and algorithm settings
        (passed to every run; every chosen algorithm must take them).

    Raises
    ------
    InputError naming the bad argument, before any run. StudyInterrupted (a
    KeyboardInterrupt) when interrupted and WorkerDied (a SolveError) when a pool
    worker died: in both cases every finished row is already in ``out``.
    """
    _check_run_args(executor, workers, progress, out, resume)
    _check_flags(exact=exact)
    tasks = study_tasks(scenarios, algorithms, seeds, refine=refine, **plan_options)
    sink = _CsvSink(out, resume) if out is not None else None  # an unwritable path fails before any work
    try:
        if exact:
            tasks = _with_exact_lengths(tasks)
        rows = _rows_in_file(tasks, sink)
        _run_missing(tasks, rows, executor, workers, progress, sink)
    finally:
        if sink is not None:
            sink.close()
    if sink is not None:
        sink.finish([t.key() for t in tasks])
    return rows  # type: ignore[return-value]


def _rows_in_file(tasks: list[StudyTask], sink: "_CsvSink | None") -> list[dict | None]:
    """Per task, its row already in the CSV (parsed), else None."""
    rows: list[dict | None] = [None] * len(tasks)
    if sink is not None:
        index = {t.key(): i for i, t in enumerate(tasks)}
        for line in sink.lines:
            i = index.get(_row_key(line))
            if i is not None and rows[i] is None:
                rows[i] = _parse(line)
    return rows


def _run_missing(tasks, rows: list, executor, workers, progress, sink) -> None:
    """Run the tasks whose row is None, filling ``rows`` and streaming each to ``sink``."""
    pending = [i for i, r in enumerate(rows) if r is None]
    bar = _Progress(len(pending), progress, already=len(tasks) - len(pending))

    def on_row(j: int, row: dict) -> None:
        i = pending[j]
        rows[i] = _parse(sink.add(row)) if sink is not None else row
        bar.update(rows[i])

    try:
        _execute([tasks[i] for i in pending], executor, workers, on_row)
    except KeyboardInterrupt:
        kept = len(sink.lines) if sink is not None else sum(r is not None for r in rows)
        raise StudyInterrupted(kept, len(tasks), sink.out if sink is not None else None) from None
    except WorkerDied as exc:
        done = sum(r is not None for r in rows)
        where = f"; the {done} finished rows are kept in {sink.out} (resume to finish)" if sink is not None else ""
        raise WorkerDied(f"{exc} after {done} of {len(tasks)} runs{where}") from exc.__cause__
    finally:
        bar.close()


def _with_exact_lengths(tasks: list[StudyTask]) -> list[StudyTask]:
    """The tasks with each scenario's exact optimum (computed once per scenario)."""
    from dataclasses import replace

    from .exact import exact_shortest_path

    lengths: dict[str, float] = {}
    for t in tasks:
        if t.scenario.name not in lengths:
            lengths[t.scenario.name] = float(exact_shortest_path(t.scenario).length_m)
    return [replace(t, exact_length_m=lengths[t.scenario.name]) for t in tasks]


# ----------------------------------------------------------------------------- summary
def summarize(rows: Sequence[dict]) -> list[dict]:
    """One line per (scenario, algorithm), in first-seen order: ``runs``, ``valid_pct``,
    ``median_length_m`` (of the valid runs), ``median_ratio_to_exact`` (None when the
    exact optimum is unknown) and, for refined runs, ``median_refined_length_m``."""
    import numpy as np

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["algorithm"]), []).append(r)

    def median(values) -> float | None:
        v = [float(x) for x in values if x != "" and x is not None]
        return float(np.median(v)) if v else None

    table = []
    for (scen, alg), rs in groups.items():
        valid = [r for r in rs if r["valid"] is True or r["valid"] == "True"]
        table.append({
            "scenario": scen, "algorithm": alg, "runs": len(rs), "valid_pct": 100.0 * len(valid) / len(rs),
            "median_length_m": median(r["length_m"] for r in valid),
            "median_ratio_to_exact": median(r["ratio_to_exact"] for r in valid),
            "median_refined_length_m": median(r["refined_length_m"] for r in rs
                                              if r["refined_valid"] is True or r["refined_valid"] == "True"),
        })
    return table


def format_summary(table: Sequence[dict]) -> str:
    """The summary as a fixed-width text table (blank where a value is unknown)."""
    cols = [("scenario", "scenario", "{}"), ("algorithm", "algorithm", "{}"), ("runs", "runs", "{}"),
            ("valid_pct", "valid %", "{:.0f}"), ("median_length_m", "median length_m", "{:.4f}"),
            ("median_ratio_to_exact", "median ratio to exact", "{:.4f}")]
    if any(t["median_refined_length_m"] is not None for t in table):
        cols.append(("median_refined_length_m", "median refined_m", "{:.4f}"))
    cells = [[h for _, h, _ in cols]] + [["" if t[k] is None else f.format(t[k]) for k, _, f in cols] for t in table]
    widths = [max(len(row[j]) for row in cells) for j in range(len(cols))]
    return "\n".join("  ".join(c.ljust(w) if j < 2 else c.rjust(w) for j, (c, w) in enumerate(zip(row, widths)))
                     for row in cells)
