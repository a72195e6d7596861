"""The refinement pipeline behind ``plan(..., refine=True)``: from a metaheuristic run
to the shortest certified path it can reach, without the exact solver.

The metaheuristic itself is untouched (its own answer stays in ``PlanResult``).
Around it, these stages, each switchable in :class:`PipelineSettings`:

0. **Short restarts** (opt-in, ``restarts``): more runs of the same algorithm with
   other seeds and ``restart_iter`` iterations each; their evaluated populations
   join the run's archive. Off by default: screening (stage 1) finds the classes
   they found, in the run's own archive, for a fraction of their time.
1. **Screened classes from the archive** (``screen``, circle scenes). Every
   population the optimizer evaluated is kept. The pool is every candidate of the
   first ``early_calls`` cost calls (the initial population and the first, still
   diverse generations) and the best ``per_call`` of each later call, *colliding
   candidates included*: in every run of ``bench/peers.py`` that the previous
   pipeline left above 1.01 x the optimum, the run had visited the optimal class
   only with colliding candidates. The pool's paths get a homotopy signature
   (:func:`toolkit.homotopy.crossing_signatures`); the best candidate of each of the
   ``screen_classes`` best classes (by cost), and the ``detours`` (the straight line
   and two sideways bends), are pulled taut by :func:`toolkit.screening.taut_bands`,
   which is vectorised over the batch and repairs collisions on the side each path
   was on. The up to ``n_classes`` shortest distinct clear bands within
   ``refine_slack`` of the shortest are refined (:func:`toolkit.refinement.refine`,
   from the band; from the band's own candidate if that does not certify).
   Without screening (or on polygon scenes): the best collision-free candidate of
   each of the ``n_classes`` classes with the lowest cost is refined.
   A swarm converges into one class and refinement is local, so refining only the
   optimizer's answer stays round the wrong side of an obstacle whenever the swarm
   settled there.
2. **Side flips.** From the shortest refined path, for each obstacle it touches the
   contact arc is replaced by the arc round the obstacle's other side. With
   screening the flipped paths are banded and only those whose band is shorter
   than the current best's own band are refined, shortest first; a shorter
   certified path is adopted and the flips start again from it (at most
   ``max_flip_refines`` refinements).
3. **More control points** when no candidate of the run is collision-free and no
   refinement certifies: the metaheuristic is run again with ``grow_points`` control
   points, 6, 8, then 12 (a 4-point spline cannot thread narrow gaps), and stages 1-2
   repeat.

The answer is the shortest refined path that passed :func:`toolkit.geometry.certify`;
a band is never an answer.

Measured and dropped (``bench/peers.py --ablation`` prints the variants' table; the
README has it):

* ranking the archive's classes by their best candidate's cost alone: on the 7
  runs the previous pipeline left above 1.01, the optimal class ranked 2nd to 37th
  of 78-295 classes, i.e. up to 38 IPOPT refinements (25-80 ms each) to reach it;
* a coarse band pre-screen (10 waypoints, 30 steps) over every class, then fine
  bands on its best 16: it ranked the optimal class 41st and 52nd on 2 of those 7
  runs (long segments pushed out of circles distort the ranking);
* 32 screened classes instead of 64: the same on the bench's 102 runs, but on the
  30 further random scenes of ``bench/peers.py --random 60 --seeds 2``
  random-35-seed47 seed 0 stayed at 1.2486 (the class that refines to 1.0012 ranks
  between the 33rd and 64th by cost);
* a pool of only the first 12 cost calls (and the best 2 of each later one):
  random-35-seed26 seed 0 stayed at 1.089 (its optimal class appears in calls 13-24);
* (measured, not adopted) IPOPT started gently from the band (``mu_init=1e-5``,
  ``bound_push = bound_frac = 1e-6``): 14 instead of 20 iterations, 23.5 instead of
  28.2 ms CPU per refinement on 13 band guesses, the same lengths; 40 band steps
  instead of 60: the same results on the bench's 102 runs;
* (previous pipeline) a pool of the run's 300 best candidates by cost: all of them
  in one class; 5 classes x 3 per call and flips from colliding guesses without
  bands: no fewer runs above 1.01 for more time; the straight line refined by IPOPT
  directly: no certified result on 9 of 34 scenes at 0.18 s a refinement (as a band
  it is cheap and a colliding band is simply not refined); IPOPT with 25-30
  waypoints: no faster (its set-up dominates); relaxation moves: none of 14 runs
  above 1.01 came below it.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import certify, segment_point_distance
from .homotopy import crossing_signatures, signature_points_m, winding_signatures
from .paths import spline_paths
from .refinement import RefineResult, refine, resample_polyline
from .scenario import Scenario
from .screening import taut_bands

__all__ = ["PipelineSettings", "PipelineReport", "class_candidates", "screened_candidates", "flipped_guesses",
           "refine_best"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineSettings:
    """Settings of the refinement pipeline (defaults measured by ``bench/peers.py``).

    n_classes : homotopy classes refined: the shortest screened bands, or without
        screening the archive's best classes (0 or 1 without screening: refine only
        the metaheuristic's answer, the oldest behaviour).
    per_call : best candidates kept from each cost call of the run for the pool.
    signature_stride : every how many path samples the signature uses (1 = all).
    max_flip_refines : refinements spent on side flips (0: no flips).
    touch_m : an obstacle counts as touched when the refined path is within this
        distance (m) of its inflated circle.
    flip_gap_m : radius margin (m) of the replacement arc round the other side.
    grow_points : control-point counts tried in turn when no candidate is
        collision-free and no refinement certifies (empty: no re-run).
    feasible_only : without screening, archive classes from collision-free
        candidates only (when any); screening always includes colliding ones.
    flip_feasible_only : refine only flipped guesses that are collision-free.
    restarts : extra short runs of the same algorithm (other seeds, ``restart_iter``
        iterations) whose archives join the class pool (0: none).
    screen : rank the archive's classes by taut bands (:mod:`toolkit.screening`)
        before refining (circle scenes only); False: the cost ranking of stage 1.
    early_calls : cost calls at the start of the run (the initial population and
        the first, still diverse, generations) kept whole in the screened pool.
    screen_classes : classes of the pool (best by cost) whose best candidate is banded.
    band_points, band_iterations : waypoints and shortening steps of each band.
    band_margin_m : clearance (m) a band keeps; one deeper than ``band_tol_m`` is
        ranked after every clear band.
    detours : also band the two-segment paths start -> the start-goal midpoint moved
        sideways by each of these fractions of |goal - start| -> goal (0: the
        straight line); they compete with the archive's classes.
    refine_slack : a screened class is refined only when its band is at most this
        fraction longer than the shortest band (bands rank classes to ~0.2 %).
    """

    n_classes: int = 2
    per_call: int = 2
    signature_stride: int = 4
    max_flip_refines: int = 3
    touch_m: float = 1e-3
    flip_gap_m: float = 0.02
    grow_points: tuple[int, ...] = (6, 8, 12)
    feasible_only: bool = True
    flip_feasible_only: bool = True
    restarts: int = 0
    restart_iter: int = 12
    screen: bool = True
    early_calls: int = 24
    screen_classes: int = 64
    band_points: int = 24
    band_iterations: int = 60
    band_margin_m: float = 1e-3
    band_tol_m: float = 1e-3
    detours: tuple[float, ...] = (0.0, -0.25, 0.25)
    refine_slack: float = 0.005

    def __post_init__(self):
        for name in ("n_classes", "per_call", "signature_stride", "max_flip_refines", "early_calls",
                     "screen_classes", "band_iterations"):
            v = getattr(self, name)
            if int(v) != v or v < (1 if name in ("per_call", "signature_stride") else 0):
                raise ValueError(f"{name}: must be a non-negative integer (per_call, signature_stride >= 1), got {v}")
        if not (self.touch_m >= 0 and self.flip_gap_m > 0):
            raise ValueError("touch_m must be >= 0 and flip_gap_m > 0")
        if int(self.band_points) != self.band_points or self.band_points < 3:
            raise ValueError(f"band_points: must be an integer >= 3, got {self.band_points}")
        if not (self.band_margin_m >= 0 and self.band_tol_m >= 0 and self.refine_slack >= 0):
            raise ValueError("band_margin_m, band_tol_m and refine_slack must be >= 0")
        object.__setattr__(self, "grow_points", tuple(int(n) for n in self.grow_points))
        object.__setattr__(self, "detours", tuple(float(d) for d in self.detours))


@dataclass(frozen=True)
class PipelineReport:
    """What the pipeline did: refinements run, classes seen, where the answer came from.

    source: ``"answer"`` (the metaheuristic's own path), ``"class"`` (another archive
    class), ``"flip"`` (a side flip) or ``"none"`` (nothing certified).
    """

    refinements: int
    classes_seen: int
    flips_adopted: int
    source: str
    n_points: int
    lengths_m: tuple[float, ...] = field(default_factory=tuple)


def class_candidates(cost, evaluated, settings: PipelineSettings, first_x: np.ndarray) -> tuple[list, int]:
    """The best candidate of each of the best ``n_classes`` homotopy classes of a run.

    ``evaluated``: the (X, cost, feasible) triples of every cost call; ``first_x``:
    the metaheuristic's answer, always first. With ``feasible_only`` (and any
    feasible candidate in the run) only collision-free candidates compete, ranked by
    cost (= length for them); infeasible ones refine slowly and often fail.
    Returns (candidate vectors, classes seen).
    """
    sc = cost.scenario
    xs, fs = [first_x[None]], [np.array([-np.inf])]
    only = settings.feasible_only and any(ok.any() for _, _, ok in evaluated)
    for X, f, ok in evaluated:
        if only:
            X, f = X[ok], f[ok]
            if not len(f):
                continue
        k = min(settings.per_call, len(f))
        idx = np.argpartition(f, k - 1)[:k] if k < len(f) else np.arange(len(f))
        xs.append(X[idx])
        fs.append(f[idx])
    X, f = np.concatenate(xs), np.concatenate(fs)
    order = np.argsort(f, kind="stable")
    X = X[order]
    paths = cost.paths(X)[:, ::settings.signature_stride]
    sig = winding_signatures(paths, sc.start_m, sc.goal_m, signature_points_m(sc))
    _, first = np.unique(sig, axis=0, return_index=True)
    first = np.sort(first)  # classes in the order of their best candidate
    return [X[i] for i in first[:max(settings.n_classes, 1)]], len(first)


def _screen_pool(evaluated, settings: PipelineSettings, first_x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X, cost) of the screened pool: the answer (cost -inf, so it leads its class), every
    candidate of the first ``early_calls`` cost calls, the best ``per_call`` of each later one."""
    xs, fs = [first_x[None]], [np.array([-np.inf])]
    for j, (X, f, _) in enumerate(evaluated):
        if j >= settings.early_calls and len(f) > settings.per_call:
            idx = np.argpartition(f, settings.per_call - 1)[:settings.per_call]
            X, f = X[idx], f[idx]
        xs.append(X)
        fs.append(f)
    return np.concatenate(xs), np.concatenate(fs)


def _distinct_bands(order: np.ndarray, length_m: np.ndarray, count: int) -> list[int]:
    """The first ``count`` of ``order`` whose band lengths differ (relative 1e-4): classes
    whose bands are equally long went taut onto the same path."""
    picked: list[int] = []
    for i in order:
        if all(abs(length_m[i] - length_m[j]) > 1e-4 * length_m[j] for j in picked):
            picked.append(int(i))
        if len(picked) == count:
            break
    return picked


def screened_candidates(cost, evaluated, settings: PipelineSettings, first_x: np.ndarray):
    """Initial guesses of the classes whose taut bands are shortest.

    The pool's classes (crossing signatures of its paths sampled at
    ``n_samples / signature_stride`` points) are ranked by their best candidate's
    cost; the best candidate of each of the first ``screen_classes``, and the
    ``detours``, are banded (:func:`toolkit.screening.taut_bands`) and the clear
    bands ranked by length. Kept: up to ``n_classes`` distinct bands no longer than
    (1 + ``refine_slack``) times the shortest. Returns ([(band waypoints (M, 2),
    the path it came from (S, 2), is the answer's class)], classes seen); an empty
    list when no band got clear.
    """
    sc = cost.scenario
    X, f = _screen_pool(evaluated, settings, first_x)
    X = X[np.argsort(f, kind="stable")]
    paths = spline_paths(sc.start_m, sc.goal_m, X.reshape(len(X), cost.n_points, 2),
                         max(cost.n_samples // settings.signature_stride, 2))
    sig = crossing_signatures(paths, sc.start_m, sc.goal_m, sc.centers_m)
    _, first = np.unique(sig, axis=0, return_index=True)
    reps = np.sort(first)[:max(settings.screen_classes, 1)]  # classes by their best cost
    batch = np.concatenate([paths[reps], detour_paths(sc, settings.detours, paths.shape[1])])
    bands = taut_bands(batch, sc, n_points=settings.band_points, iterations=settings.band_iterations,
                       margin_m=settings.band_margin_m)
    L = bands.length_m
    clear = bands.penetration_m <= settings.band_tol_m
    ranked = np.flatnonzero(clear)[np.argsort(L[clear], kind="stable")]
    picked = _distinct_bands(ranked, L, max(settings.n_classes, 1))
    picked = [i for i in picked if L[i] <= L[picked[0]] * (1.0 + settings.refine_slack)]
    full = lambda i: cost.paths(X[reps[i]][None])[0] if i < len(reps) else batch[i]  # noqa: E731
    return [(bands.waypoints_m[i], full(i), i == 0) for i in picked], len(first)


def detour_paths(scenario: Scenario, offsets, n_samples: int) -> np.ndarray:
    """(len(offsets), n_samples, 2) two-segment paths start -> midpoint + offset * |goal -
    start| along the left normal -> goal."""
    s, g = np.asarray(scenario.start_m, float), np.asarray(scenario.goal_m, float)
    normal = np.array([s[1] - g[1], g[0] - s[0]])  # left normal, |normal| = |goal - start|
    out = np.empty((len(offsets), n_samples, 2))
    for j, d in enumerate(offsets):
        out[j] = resample_polyline(np.array([s, 0.5 * (s + g) + d * normal, g]), n_samples)
    return out


def _screened_flips(best: RefineResult, scenario: Scenario, settings: PipelineSettings) -> list[np.ndarray]:
    """Side flips of ``best`` whose taut band is shorter than the band of ``best`` itself,
    shortest first (as band waypoints)."""
    guesses = flipped_guesses(best.waypoints_m, scenario, settings)
    if not guesses:
        return []
    n = 4 * settings.band_points
    batch = np.stack([resample_polyline(g, n) for g in [best.path_m, *guesses]])
    bands = taut_bands(batch, scenario, n_points=settings.band_points, iterations=settings.band_iterations,
                       margin_m=settings.band_margin_m)
    L, ok = bands.length_m, bands.penetration_m <= settings.band_tol_m
    shorter = np.flatnonzero(ok & (L < L[0] * (1.0 - 1e-4)))
    shorter = shorter[shorter > 0]
    return [bands.waypoints_m[i] for i in shorter[np.argsort(L[shorter], kind="stable")]]


def flipped_guesses(waypoints_m: np.ndarray, scenario: Scenario, settings: PipelineSettings) -> list[np.ndarray]:
    """Paths that go round the other side of each obstacle ``waypoints_m`` touches.

    The waypoints within reach of the obstacle are replaced by an arc of radius
    inflated radius + ``flip_gap_m`` sweeping the other way round; the guesses may
    cross other obstacles (refinement repairs or rejects them).
    """
    wp = np.asarray(waypoints_m, dtype=float)
    if not len(scenario.obstacles) or len(wp) < 3:
        return []
    c, R = scenario.centers_m, scenario.inflated_radii_m
    gaps = segment_point_distance(wp[:-1], wp[1:], c).min(axis=0) - R  # (K,)
    h = float(np.median(np.hypot(*np.diff(wp, axis=0).T)))
    out = []
    for k in np.flatnonzero(gaps < settings.touch_m)[np.argsort(gaps[gaps < settings.touch_m])]:
        near = np.flatnonzero(np.hypot(*(wp - c[k]).T) < R[k] + 1.5 * h + settings.touch_m)
        i0, i1 = max(int(near[0]) - 1, 0), min(int(near[-1]) + 1, len(wp) - 1)
        if i1 - i0 < 2:
            continue
        u = wp[i0:i1 + 1] - c[k]
        cross = u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0]
        dot = np.sum(u[:-1] * u[1:], axis=1)
        sweep = float(np.arctan2(cross, dot).sum())
        other = sweep - math.copysign(2.0 * math.pi, sweep)
        n_arc = max(8, int(abs(other) / 0.2))
        th = math.atan2(u[0, 1], u[0, 0]) + other * np.linspace(0.0, 1.0, n_arc)[1:-1]
        arc = c[k] + (R[k] + settings.flip_gap_m) * np.column_stack([np.cos(th), np.sin(th)])
        out.append(np.vstack([wp[:i0 + 1], arc, wp[i1:]]))
    return out


def _better(r: RefineResult, best: RefineResult | None) -> bool:
    return r.refined and r.valid and (best is None or r.length_m < best.length_m - 1e-9)


def _screen_applies(scenario: Scenario, settings: PipelineSettings) -> bool:
    return settings.screen and scenario.polygon_set is None and len(scenario.obstacles) > 0


def refine_best(cost, evaluated, answer_x: np.ndarray, scenario: Scenario, settings: PipelineSettings,
                refine_options: dict | None = None) -> tuple[RefineResult, PipelineReport]:
    """Stages 1-2 of the module docstring for one metaheuristic run.

    Returns the shortest certified refinement (or the refinement of the
    metaheuristic's answer when none certifies) and a :class:`PipelineReport`.
    """
    opts = dict(refine_options or {})
    best, first, source, n_ref, lengths = None, None, "none", 0, []

    def attempt(path, label):
        nonlocal best, first, source, n_ref
        r = refine(path, scenario, **opts)
        n_ref += 1
        first = first or r
        lengths.append(r.length_m if r.refined and r.valid else math.nan)
        if _better(r, best):
            best, source = r, label
        return r

    screened = _screen_applies(scenario, settings)
    guesses, n_seen = screened_candidates(cost, evaluated, settings, answer_x) if screened else ([], 0)
    if guesses:
        for band_m, path_m, own in guesses:
            label = "answer" if own else "class"
            if not attempt(band_m, label).valid:  # a band IPOPT cannot certify: its candidate
                attempt(path_m, label)
    else:
        cands, n_seen = class_candidates(cost, evaluated, settings, answer_x)
        for j, x in enumerate(cands):
            attempt(cost.paths(x[None])[0], "answer" if j == 0 else "class")
    if best is None and guesses:  # no band refined: the metaheuristic's own answer at least
        attempt(cost.paths(answer_x[None])[0], "answer")
    flips = 0
    budget = settings.max_flip_refines
    while best is not None and budget > 0:
        improved = False
        options = _screened_flips(best, scenario, settings) if screened else \
            flipped_guesses(best.waypoints_m, scenario, settings)
        for guess in options:
            if budget <= 0:
                break
            if not screened and settings.flip_feasible_only and not certify(guess, scenario).valid:
                continue
            before = best
            attempt(guess, "flip")
            budget -= 1
            if best is not before:
                improved = True
                flips += 1
                break
        if not improved:
            break
    report = PipelineReport(refinements=n_ref, classes_seen=n_seen, flips_adopted=flips, source=source,
                            n_points=cost.n_points, lengths_m=tuple(lengths))
    log.debug("pipeline: %s", report)
    return (best if best is not None else first), report
