"""Property-based suite (issue 10): generated scenarios and mutations of valid ones
through every CLI command (in process, via ``main()``) and the Python entry points.

Property: a clean exit 0/1/2 (in Python: a result, an ``InputError`` or a
``SolveError``) with a one-line message and never a traceback, and every output
labelled valid passes the independent check below (numpy segment-circle distances and
a bounds check written here, not ``toolkit.geometry``).

Profiles (``HYPOTHESIS_PROFILE``): ``ci`` (the default: derandomized, so CI is
repeatable) and ``nightly`` (10x the cases, random; ``bench/properties.py`` runs it).
"""
from __future__ import annotations

import collections
import contextlib
import copy
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from toolkit import _io  # noqa: F401 - the safe writer: without it, "--out /dev/null" would replace the device
from toolkit.cli import build_parser, main
from toolkit.errors import InputError, SolveError

_COMMON = dict(deadline=None, derandomize=True, database=None, print_blob=True,
               suppress_health_check=list(HealthCheck))
#: generated cases per CLI command (plan, exact, profile, avoid, study) and per Python entry point
settings.register_profile("ci", max_examples=2000, **_COMMON)
settings.register_profile("nightly", **dict(_COMMON, max_examples=20000, derandomize=False))
settings.register_profile("quick", max_examples=100, **_COMMON)
_PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
N_CASES = settings.get_profile(_PROFILE).max_examples
N_PYTHON = max(N_CASES // 4, 50)
#: share (%) of profile / avoid cases given their scenario's exact path (a full run,
#: 0.1-0.3 s for profile, ~1 s for avoid); the others get a broken or foreign path
PROFILE_EXACT_PCT = 15
#: share (%) of study cases left runnable (a study run costs ~0.1 s)
STUDY_RUNNABLE_PCT = 25
AVOID_EXACT_PCT = 5


def cli_settings(n):
    return settings(settings.get_profile(_PROFILE), max_examples=n)


# ----------------------------------------------------------------------------- independent checks

TOL_M = 1e-6


def clearance_m(path: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> float:
    """Smallest (segment-to-centre distance - radius) over a polyline; +inf without obstacles."""
    if len(centers) == 0:
        return math.inf
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    best = math.inf
    for c, r in zip(centers, radii):
        w = c - a
        t = np.clip(np.einsum("ij,ij->i", w, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        gap = np.hypot(*(a + t[:, None] * d - c).T) - r
        best = min(best, float(gap.min()))
    return best


def scene_arrays(scen: dict):
    """Bounds, centres, inflated radii and endpoints of a scenario dict, in metres."""
    s = {"m": 1.0, "cm": 0.01, "mm": 0.001}[scen.get("units", "m")]
    b = scen["bounds"]
    lo = np.array([b["x"][0], b["y"][0]], float) * s
    hi = np.array([b["x"][1], b["y"][1]], float) * s
    centers = np.array([o["center"] for o in scen["obstacles"]], float).reshape(-1, 2) * s
    radii = (np.array([o["radius"] for o in scen["obstacles"]], float) + scen.get("clearance", 0)) * s
    return lo, hi, centers, radii, np.array(scen["start"], float) * s, np.array(scen["goal"], float) * s


def assert_valid_path(path, scen: dict, *, tol_m: float = TOL_M, check_goal: bool = True):
    p = np.asarray(path, float)
    lo, hi, centers, radii, start, goal = scene_arrays(scen)
    assert p.ndim == 2 and p.shape[1] == 2 and len(p) >= 2 and np.all(np.isfinite(p))
    assert np.hypot(*(p[0] - start)) <= 1e-3
    if check_goal:
        assert np.hypot(*(p[-1] - goal)) <= 1e-3
    assert np.all(p >= lo - tol_m) and np.all(p <= hi + tol_m), "leaves the bounds"
    assert clearance_m(p, centers, radii) >= -tol_m, "enters an obstacle"


def executed_positions(csv_text: str, substeps: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions of the motion the CSV's wheel commands produce: exact arcs,
    each sample's (v, omega) held over its sample time, sampled ``substeps`` per sample."""
    rows = np.array([[float(v) for v in ln.split(",")] for ln in csv_text.splitlines()[1:] if ln.strip()])
    t, x, y, th, v, w = (rows[:, i] for i in range(6))
    ts, xs = [t[:1]], [rows[:1, 1:3]]
    for k in range(len(rows) - 1):
        dt = t[k + 1] - t[k]
        tau = np.linspace(0, dt, substeps + 1)[1:]
        if abs(w[k]) > 1e-12:
            px = x[k] + v[k] / w[k] * (np.sin(th[k] + w[k] * tau) - np.sin(th[k]))
            py = y[k] - v[k] / w[k] * (np.cos(th[k] + w[k] * tau) - np.cos(th[k]))
        else:
            px, py = x[k] + v[k] * tau * np.cos(th[k]), y[k] + v[k] * tau * np.sin(th[k])
        ts.append(t[k] + tau)
        xs.append(np.column_stack([px, py]))
    return np.concatenate(ts), np.concatenate(xs)


# ----------------------------------------------------------------------------- running the CLI

WORK = Path(tempfile.mkdtemp(prefix="props-"))


#: exit codes seen per command (printed at the end with ``-s``: how many cases were valid runs)
STATS: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)


def run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    STATS[str(argv[0])][code] += 1
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module", autouse=True)
def _report_stats():
    yield
    for cmd, counts in sorted(STATS.items()):
        print(f"\n{cmd}: {sum(counts.values())} cases, exit codes {dict(sorted(counts.items()))}")


def assert_clean(code: int, err: str):
    assert "Traceback" not in err, err
    assert code in (0, 1, 2), f"exit {code}: {err}"
    lines = [ln for ln in err.splitlines() if ln.strip() and ": note: " not in ln and "runs done" not in ln]
    if code == 2:  # refused before any work: the one line alone
        assert len(lines) == 1 and lines[0].startswith("path-toolkit"), err
    if code == 1:  # one reason line (with --out -, the summary line comes to stderr as well)
        assert sum(ln.startswith("path-toolkit") for ln in lines) == 1, err


def write(name: str, text: str) -> Path:
    p = WORK / name
    p.write_text(text)
    return p


def clean(*names):
    for n in names:
        with contextlib.suppress(FileNotFoundError):
            (WORK / n).unlink()


# ----------------------------------------------------------------------------- strategies

coord = st.floats(0.0, 10.0, allow_nan=False)


@st.composite
def scenarios(draw, moving: bool = False) -> dict:
    """A small scenario dict in a 10 x 10 m room (often valid, sometimes not)."""
    n = draw(st.integers(0, 3))
    d = {
        "name": draw(st.sampled_from(["gen", "gen\x1b[31m", "g\u00e9n", "g\r\n"])),
        "bounds": {"x": [0, 10], "y": [0, 10]},
        "start": [draw(coord), draw(coord)], "goal": [draw(coord), draw(coord)],
        "clearance": draw(st.sampled_from([0, 0.05, 0.1])),
        "obstacles": [{"center": [draw(st.floats(1, 9)), draw(st.floats(1, 9))],
                       "radius": draw(st.floats(0.2, 1.2))} for _ in range(n)],
    }
    if moving:
        d["moving_obstacles"] = [{"center": [draw(coord), draw(coord)], "radius": draw(st.floats(0.1, 0.4)),
                                  "speed": draw(st.floats(0, 0.6)), "heading": draw(st.floats(-3.2, 3.2))}
                                 for _ in range(draw(st.integers(1, 2)))]
    if draw(st.booleans()):
        d["robot"] = {"sample_time": draw(st.sampled_from([0.1, 0.2, 0.5]))}
    return d


BASE = {"name": "base", "units": "m", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5],
        "clearance": 0.1, "obstacles": [{"center": [5, 5], "radius": 1.0}, {"center": [7, 8], "radius": 0.5}],
        "moving_obstacles": [{"center": [9, 9], "radius": 0.2, "speed": 0.3, "heading": -2.0}],
        "safety_distance": 0.75, "robot": {"wheel_radius": 0.075, "sample_time": 0.2}}

EXTREMES = [0, -1, -0.0, 1e308, -1e308, 1e-300, 5e-324, 10**400, 1e9, 2.5, "1", "", None, True, False,
            [], {}, [1], [1, 2, 3], "m", float("nan"), float("inf")]


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _get(node, path):
    for k in path:
        node = node[k]
    return node


@st.composite
def mutated(draw, base: dict | None = None) -> str:
    """JSON text: ``base`` (or a generated scenario) after 1-3 mutations."""
    d = copy.deepcopy(base) if base is not None else draw(scenarios(moving=True))
    dup = None
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(d) if p]
        path = draw(st.sampled_from(paths))
        parent, key = _get(d, path[:-1]), path[-1]
        action = draw(st.sampled_from(["delete", "retype", "perturb", "empty", "unknown", "duplicate", "scale"]))
        if action == "delete":
            del parent[key]
        elif action == "retype":
            parent[key] = copy.deepcopy(draw(st.sampled_from(EXTREMES)))  # later mutations must not edit EXTREMES
        elif action == "perturb" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] + draw(st.floats(-3, 3))
        elif action == "scale" and isinstance(parent[key], (int, float)) and not isinstance(parent[key], bool):
            parent[key] = parent[key] * draw(st.sampled_from([0, -1, 1e-9, 1e9, 1e300]))
        elif action == "empty" and isinstance(parent[key], (list, dict)):
            parent[key] = type(parent[key])()
        elif action == "unknown" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["colour", "Name", "\x00", "obstacle"]))] = 1
        elif action == "duplicate" and isinstance(parent, dict):
            dup = key
        if not isinstance(d, dict) or not d:
            break
    text = json.dumps(d)
    if dup is not None and isinstance(dup, str) and text.startswith("{") and len(text) > 2:
        text = text[:-1] + f', {json.dumps(dup)}: 0}}'  # the key again, at the top level
    cut = draw(st.sampled_from([None] * 12 + ["truncate", "deep", "garbage"]))
    if cut == "truncate":
        text = text[: len(text) // 2]
    elif cut == "deep":
        text = "[" * 5000 + "]" * 5000
    elif cut == "garbage":
        text = "\ufeff" + text
    return text


FATAL = [("bounds", "x"), ("start", None), ("obstacles", {}), ("robot", {"sample_time": 0}),
         ("clearance", "0.1"), ("units", ["m"]), ("goal", [1e308, 0]), ("name", "")]


@st.composite
def scenario_text(draw, moving: bool = False, runnable_pct: int = 100) -> str:
    """One of: a generated scenario, a mutation of the base, a mutation of a generated one.

    Outside a ``runnable_pct`` % band one fatal change is added on top, so that a command
    whose valid runs are slow runs few of them (the other mutations still precede it).
    """
    kind = draw(st.integers(0, 9))
    if kind < 3:
        text = json.dumps(draw(scenarios(moving=moving)))
    elif kind < 8:
        text = draw(mutated(BASE))
    else:
        text = draw(mutated())
    band = draw(st.integers(0, 99))
    if 40 <= band < 40 + runnable_pct or runnable_pct >= 100:
        return text
    d = parsed(text)
    if d is None:
        return text
    key, value = draw(st.sampled_from(FATAL))
    d[key] = value
    return json.dumps(d)


def parsed(text: str):
    try:
        d = json.loads(text)
    except (ValueError, RecursionError):
        return None
    return d if isinstance(d, dict) else None


# ----------------------------------------------------------------------------- CLI properties

@cli_settings(N_CASES)
@given(text=scenario_text(), alg=st.sampled_from(["pso", "ga", "fa", "hgamcpso", "sa"]),
       seed=st.sampled_from(["0", "1", "-1", "x"]), pop=st.sampled_from(["4", "1", "0"]))
def test_plan_is_clean_and_valid_means_valid(text, alg, seed, pop):
    f = write("plan.json", text)
    clean("plan_out.json")
    code, _, err = run("plan", f, "--algorithm", alg, "--seed", seed, "--pop", pop, "--iters", "2",
                       "--out", WORK / "plan_out.json")
    assert_clean(code, err)
    if code in (0, 1):
        res = json.loads((WORK / "plan_out.json").read_text())  # strict JSON written
        if res["valid"]:
            assert_valid_path(res["path_m"], json.loads(text))
        assert (code == 0) == res["valid"]


@cli_settings(N_CASES)
@given(text=scenario_text())
def test_exact_is_clean_and_valid_means_valid(text):
    f = write("exact.json", text)
    clean("exact_out.json")
    code, _, err = run("exact", f, "--out", WORK / "exact_out.json")
    assert_clean(code, err)
    if code in (0, 1):
        res = json.loads((WORK / "exact_out.json").read_text())
        assert res["valid"] is (code == 0)
        if res["valid"]:
            assert_valid_path(res["path_m"], json.loads(text))


def _exact_path(text: str):
    """The exact path of a loadable scenario (the input of profile/avoid), else None."""
    from toolkit.exact import exact_shortest_path
    from toolkit.scenario import scenario_from_dict

    d = parsed(text)
    if d is None:
        return None
    try:
        return exact_shortest_path(scenario_from_dict(d)).path_m.tolist()
    except (InputError, SolveError):
        return None


@st.composite
def result_text(draw, scen_text: str, exact_pct: int) -> str:
    """A ``--from`` file: in ``exact_pct`` % of the cases the scenario's exact path (the
    expensive runs), else a broken or foreign one (a fast exit 2)."""
    kind = draw(st.integers(0, 99))
    # a middle band: hypothesis favours the ends of a range (0, 99) when it generates
    path = _exact_path(scen_text) if 40 <= kind < 40 + exact_pct else None
    if path is not None:
        res = {"path_m": path}
        if kind % 5 == 4:  # the audit's case: a refined block without path_m
            res["refined"] = {"refined": True, "valid": True}
        return json.dumps(res)
    if kind % 3:
        return json.dumps({"path_m": draw(st.sampled_from([[[1, 5], [9, 5]], [], [[1, 5]], "x", [[1, "5"], [9, 5]],
                                                            [[1, 5], [None, 5]], [[1, 5], [1e308, 5]]]))})
    return draw(st.sampled_from(["[]", "{}", '{"path_m": 1, "path_m": 2}', "{", '{"refined": 3, "path_m": []}']))


def check_profile_csv(csv_text: str, scen: dict):
    """The executed motion of an exit-0 profile keeps the bounds and the clearance."""
    lo, hi, centers, radii, _, goal = scene_arrays(scen)
    _, xy = executed_positions(csv_text)
    assert np.all(np.isfinite(xy))
    assert np.all(xy >= lo - 1e-3) and np.all(xy <= hi + 1e-3)
    assert clearance_m(xy, centers, radii) >= -1e-4, "the executed motion enters an obstacle"
    assert np.hypot(*(xy[-1] - goal)) < 0.05


@cli_settings(N_CASES)
@given(data=st.data(), method=st.sampled_from(["toppra", "ruckig", "polyfit"]))
def test_profile_is_clean_and_valid_means_valid(data, method):
    text = data.draw(scenario_text())
    f = write("prof.json", text)
    r = write("prof_from.json", data.draw(result_text(text, exact_pct=PROFILE_EXACT_PCT)))
    clean("prof.csv")
    code, _, err = run("profile", f, "--from", r, "--method", method, "--csv", WORK / "prof.csv")
    assert_clean(code, err)
    if code == 0:
        check_profile_csv((WORK / "prof.csv").read_text(), json.loads(text))


@cli_settings(N_CASES)
@given(data=st.data(), strategy=st.sampled_from(["auto", "rescale", "replan"]),
       cruise=st.sampled_from(["0.7", "1e-9", "nan", "1"]))
def test_avoid_is_clean_and_safe_means_safe(data, strategy, cruise):
    text = data.draw(scenario_text(moving=True))
    d = parsed(text)
    f = write("avoid.json", text)
    r = write("avoid_from.json", data.draw(result_text(text, exact_pct=AVOID_EXACT_PCT)))
    clean("avoid.csv", "avoid_out.json")
    code, _, err = run("avoid", f, "--from", r, "--strategy", strategy, "--cruise", cruise,
                       "--csv", WORK / "avoid.csv", "--out", WORK / "avoid_out.json")
    assert_clean(code, err)
    if code == 0:
        s = json.loads((WORK / "avoid_out.json").read_text())
        assert s["safety_kept"] is True
        t, xy = executed_positions((WORK / "avoid.csv").read_text(), substeps=1)
        n = d.get("safety_distance", 0.75)
        lo, hi, centers, radii, _, _ = scene_arrays(d)
        _, dense = executed_positions((WORK / "avoid.csv").read_text())
        assert s["static_clearance_kept"] is True
        assert np.all(dense >= lo - 1e-3) and np.all(dense <= hi + 1e-3)
        assert clearance_m(dense, centers, radii) >= -1e-4, "a static obstacle entered while exit 0"
        for m in d.get("moving_obstacles", []):
            c = np.array(m["center"]) + t[:, None] * m["speed"] * np.array([math.cos(m["heading"]),
                                                                              math.sin(m["heading"])])
            assert np.hypot(*(xy - c).T).min() >= n - 1e-2, "N breached while safety_kept"


@cli_settings(N_CASES)
@given(text=scenario_text(runnable_pct=STUDY_RUNNABLE_PCT), seeds=st.sampled_from(["1", "0"]),
       workers=st.sampled_from(["1", "0"]))
def test_study_is_clean(text, seeds, workers):
    f = write("study.json", text)
    clean("study.csv")
    code, _, err = run("study", f, "--algorithms", "pso", "--seeds", seeds, "--pop", "4", "--iters", "2",
                       "--workers", workers, "--out", WORK / "study.csv")
    assert_clean(code, err)
    if code == 0:
        import csv

        with open(WORK / "study.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == 1 and rows[0]["valid"] == "True"


_HAS_SCENARIOS = "scenarios" in build_parser()._subparsers._group_actions[0].choices


@pytest.mark.skipif(not _HAS_SCENARIOS, reason="no `scenarios` command on this branch")
@cli_settings(max(N_CASES // 10, 20))
@given(args=st.lists(st.sampled_from(["--copy", "", "-", "/dev/null", "x", "--force"]), max_size=3))  # --debug shows tracebacks by design
def test_scenarios_listing_is_clean(args):
    # `--copy x` copies into the working directory: keep it out of the checkout
    here = os.getcwd()
    os.chdir(WORK)
    try:
        code, _, err = run("scenarios", *args)
    finally:
        os.chdir(here)
    assert_clean(code, err)


@cli_settings(N_CASES)
@given(out=st.sampled_from(["", "-", "/dev/null", "/dev/full", "dir", "missing/x.json", "f.json", "link.json"]),
       cmd=st.sampled_from(["plan", "exact"]))
def test_outputs_are_clean(out, cmd):
    (WORK / "dir").mkdir(exist_ok=True)
    if out == "link.json" and not (WORK / "link.json").is_symlink():
        (WORK / "target.json").write_text("{}")
        (WORK / "link.json").symlink_to(WORK / "target.json")
    target = out if out in ("", "-") or out.startswith("/") else WORK / out
    code, _, err = run(cmd, "data/sparse_3.json", "--out", target, *(["--pop", "4", "--iters", "2"]
                                                                      if cmd == "plan" else []))
    assert_clean(code, err)
    assert (code == 2) == (out in ("", "dir", "missing/x.json", "/dev/full"))


# ----------------------------------------------------------------------------- Python entry points

@cli_settings(N_PYTHON)
@given(text=scenario_text())
def test_load_scenario_raises_only_input_error(text):
    from toolkit.scenario import load_scenario

    try:
        load_scenario(write("py.json", text))
    except InputError as exc:
        assert "\n" not in str(exc)


plan_kwargs = st.fixed_dictionaries({}, optional={
    "seed": st.sampled_from([0, 3, -1, 1.5, "1", None, True]),
    "pop_size": st.sampled_from([4, 1, 0, -3, 2.0, "4"]),
    "max_iter": st.sampled_from([2, 0, -1, 1.5]),
    "n_points": st.sampled_from([1, 3, 0, -2, 10**6]),
    "formulation": st.sampled_from(["penalty", "deb", "paper", "x", None]),
    "beta": st.sampled_from([None, 0.0, 5.0, -1.0, float("nan"), float("inf")]),
    "init": st.sampled_from(["free", "uniform", "bogus"]),
})


@cli_settings(N_PYTHON)
@given(text=scenario_text(), alg=st.sampled_from(["pso", "ga", "HGAMCPSO", "sa", None, 3]), kwargs=plan_kwargs)
def test_plan_raises_only_toolkit_errors(text, alg, kwargs):
    from toolkit.planning import plan
    from toolkit.scenario import scenario_from_dict

    d = parsed(text)
    try:
        scen = scenario_from_dict(d) if d is not None else None
    except InputError:
        scen = None
    kwargs.setdefault("pop_size", 4)
    kwargs.setdefault("max_iter", 2)
    try:
        res = plan(scen, alg, **kwargs)
    except (InputError, SolveError) as exc:
        assert "\n" not in str(exc)
        return
    assert scen is not None
    if res.valid:
        assert_valid_path(res.path_m, d)


@cli_settings(N_PYTHON)
@given(text=scenario_text(), step=st.sampled_from([0.01, 0.1, 0.0, -1.0, float("nan")]),
       pts=st.sampled_from([200, 2, 1]))
def test_exact_raises_only_toolkit_errors(text, step, pts):
    from toolkit.exact import exact_shortest_path
    from toolkit.scenario import scenario_from_dict

    d = parsed(text)
    try:
        res = exact_shortest_path(scenario_from_dict(d), arc_step_rad=step, min_points=pts)
    except (InputError, SolveError) as exc:
        assert "\n" not in str(exc)
        return
    assert_valid_path(res.path_m, d)


def _profile_case(data, method):
    """(scenario dict, make_profile result or None): None when an InputError/SolveError was raised."""
    from toolkit.profile import make_profile
    from toolkit.scenario import scenario_from_dict

    text = data.draw(scenario_text())
    d = parsed(text)
    try:
        scen = scenario_from_dict(d)
    except InputError:
        return d, None  # not a scenario: the loader's property is tested above
    path = _exact_path(text)
    path = data.draw(st.sampled_from([path, [[1, 5]], [[1, 5], [float("nan"), 5]]])) if path else [[1, 5]]
    try:
        return d, make_profile(np.array(path, float), scen, method)
    except (InputError, SolveError) as exc:
        assert "\n" not in str(exc)
        return d, None


@cli_settings(max(N_PYTHON // 2, 25))
@given(data=st.data(), method=st.sampled_from(["toppra", "ruckig", "polyfit", "bezier"]))
def test_make_profile_raises_only_toolkit_errors(data, method):
    _profile_case(data, method)


@cli_settings(max(N_PYTHON // 2, 25))
@given(data=st.data(), method=st.sampled_from(["toppra", "ruckig"]))
def test_make_profile_valid_means_the_executed_motion_is_valid(data, method):
    from toolkit.export import profile_csv_text

    d, result = _profile_case(data, method)
    if result is None:
        return
    prof, check, info = result
    if check.ok and info.get("timed_path_valid", True):
        check_profile_csv(profile_csv_text(prof), d)


W1_CASES = [  # found by the property above (ci profile); toppra, the exact path as input
    {"name": "gen", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.0, 4.0], "goal": [0.0, 1.0], "clearance": 0,
     "obstacles": [{"center": [1.0, 3.0], "radius": 1.125}], "robot": {"sample_time": 0.5}},
    {"name": "gen", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.0, 3.0], "goal": [0.0, 0.0], "clearance": 0,
     "obstacles": [{"center": [1.0, 2.0], "radius": 1.125}]},
]


@pytest.mark.parametrize("case", range(len(W1_CASES)))
def test_w1_cases_found_by_the_property_suite(case):
    from toolkit.export import profile_csv_text
    from toolkit.profile import make_profile
    from toolkit.scenario import scenario_from_dict

    d = W1_CASES[case]
    try:
        prof, check, info = make_profile(np.array(_exact_path(json.dumps(d))), scenario_from_dict(d), "toppra")
    except SolveError:
        return  # refusing the profile is a correct answer too
    if check.ok and info.get("timed_path_valid", True):
        check_profile_csv(profile_csv_text(prof), d)
