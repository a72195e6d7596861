"""The path cost over a whole population, and :func:`plan`.

A candidate is ``n_points`` interior control points, flattened as
``[x1, y1, x2, y2, ...]`` (m); :mod:`toolkit.paths` turns it into a sampled spline.
The path length is Eq 13 summed over the sampled polyline.

Three cost formulations (``formulation=``):

``"paper"``
    The paper's MATLAB heritage: cost = L (1 + beta V), V = mean over samples and
    obstacles of max(1 - d / R, 0), d the distance of a *sample point* to the
    centre, R the inflated radius, beta = 100. The optimizer's best is the answer.
    The mean lets a short path that cuts an obstacle win, so that answer is often
    not collision-free (it is certified, and reported invalid when it is not).

``"penalty"`` (default)
    An exact penalty: cost = L + beta P, with P the total penetration in m (sum
    over obstacles of the deepest max(R - d, 0) along the polyline, exact
    segment-circle distances, plus any distance outside the bounds) and beta = 10.
    A path that wraps an obstacle through an angle theta gets about theta m
    shorter per m it cuts in (theta <= pi on a shortest path), so with beta above
    that the penalised optimum is the feasible one, while the
    penalty stays graded enough for the swarm to cross obstacles between homotopy
    classes. The *answer* is chosen by Deb's feasibility rule over every candidate
    the run evaluated: the shortest exactly collision-free one (the same test as
    :func:`toolkit.geometry.certify`), and only if there is none, the optimizer's
    best (then reported invalid).

``"deb"``
    Deb's rule folded into the cost itself: a feasible candidate costs L, an
    infeasible one ``offset + L (1 + beta V_max)`` with V_max the worst relative
    violation (exact distances) and ``offset`` = 1000 x the bounds' diagonal, so
    every feasible candidate ranks before every infeasible one. It finds a valid
    path reliably but, once one is found, holds the swarm in its homotopy class:
    measured here, its paths are 10-40 % longer than the penalty's.

Polygons and map cells (scenario keys ``polygons``, ``map``) enter every formulation
through their segments' exact clearance violations
(:func:`toolkit.polygons.segment_violations`): the penalty adds the deepest violation of
each crossing (a run of violating segments; a map is one obstacle, so each wall crossed
counts), the feasibility rule counts them exactly, "deb" takes the worst over the
clearance, "paper" averages them in. Circle-only scenes take exactly the old code path.

By default the first population is drawn from free space: control points are
sampled uniformly outside the inflated obstacles and ordered along the start-goal
direction, so initial splines do not loop (``init="uniform"`` gives the plain
uniform draw of the paper's heritage).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

import numpy as np

from .geometry import CERT_TOL_M, Certificate, certify, path_length
from .optimizers import OptimizeResult, get_optimizer
from .paths import spline_paths
from .errors import InputError
from .pipeline import PipelineSettings
from .polygons import (EdgeGrid, certify_polygons, crossing_depths, edge_grid, point_signed_distance,
                       segment_violations)
from .scenario import Scenario

__all__ = ["PathCost", "PlanResult", "plan", "FORMULATIONS", "free_space_init"]

FORMULATIONS = ("penalty", "deb", "paper")
_DEFAULT_BETA = {"penalty": 10.0, "deb": 100.0, "paper": 100.0}
#: segments per block of the coarse distance filter (even; see PathCost.violations)
_BLOCK = 8
#: most cells of the polygons' raster index (toolkit.polygons.EdgeGrid) of the population cost
GRID_MAX_CELLS = 250_000


@dataclass(frozen=True)
class PathCost:
    """Cost of a population of candidates; call it with X of shape (P, 2 n_points).

    ``n_samples``: points per sampled path (the returned ``path_m`` has as many).
    """

    scenario: Scenario
    n_points: int = 4
    n_samples: int = 200
    formulation: str = "penalty"
    beta: float | None = None  # None: 10 for "penalty", 100 otherwise

    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise ValueError(f"formulation: expected one of {FORMULATIONS}, got {self.formulation!r}")
        if self.beta is None:
            object.__setattr__(self, "beta", _DEFAULT_BETA[self.formulation])
        if not np.isfinite(self.beta) or self.beta < 0:
            raise ValueError(f"beta: must be finite and >= 0, got {self.beta}")
        if self.n_points < 1:
            raise ValueError("n_points: must be >= 1")
        if self.n_samples < 2:
            raise ValueError("n_samples: must be >= 2")

    @property
    def bounds(self) -> list[tuple[float, float]]:
        """Box of the decision vector: each control point inside the scenario bounds."""
        xmin, xmax, ymin, ymax = self.scenario.bounds_m
        return [(xmin, xmax), (ymin, ymax)] * self.n_points

    @property
    def offset(self) -> float:
        xmin, xmax, ymin, ymax = self.scenario.bounds_m
        return 1000.0 * float(np.hypot(xmax - xmin, ymax - ymin))

    def paths(self, X: np.ndarray, coordinate_major: bool = False) -> np.ndarray:
        """Sampled paths (P, n_samples, 2) of the population X (P, 2 n_points).

        With ``coordinate_major`` the layout is (2, P, n_samples).
        """
        X = np.asarray(X, dtype=float)
        cp = X.reshape(X.shape[0], self.n_points, 2)
        return spline_paths(self._ends_m[0], self._ends_m[1], cp, self.n_samples, coordinate_major=coordinate_major)

    @cached_property
    def _ends_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Start and goal as float arrays, converted once."""
        return np.asarray(self.scenario.start_m, float), np.asarray(self.scenario.goal_m, float)

    def center_d2(self, xy: np.ndarray) -> np.ndarray:
        """Squared distances (K, P, S) from every sample to every obstacle centre, m^2."""
        c = self.scenario.centers_m
        # obstacles on the leading axis: the broadcasts run long inner loops (a
        # BLAS product |p|^2 - 2 c.p + |c|^2 measured 4x slower at this size)
        return (xy[0] - c[:, 0, None, None]) ** 2 + (xy[1] - c[:, 1, None, None]) ** 2

    def out_of_box(self, xy: np.ndarray) -> np.ndarray:
        """Largest excursion outside the bounds over the bounds' diagonal, (P,)."""
        return self._box_excess(np.minimum.reduce(xy, axis=2), np.maximum.reduce(xy, axis=2))

    def _box_excess(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`out_of_box` from the paths' extreme coordinates, lo and hi (2, P): x and y rows."""
        tab = self._circles
        out = np.maximum(tab.box_lo_m - lo, hi - tab.box_hi_m)  # (2, P): x and y excursions
        out = np.maximum(out[0], out[1])
        return np.maximum(out, 0.0) / tab.diag_m

    def violation(self, xy: np.ndarray) -> np.ndarray:
        """Worst relative violation (P,) of paths in the (2, P, S) layout; 0 when feasible.

        max over obstacles of 1 - d / R (d the exact distance from the polyline to
        the centre, R the inflated radius), :meth:`out_of_box`, and for polygons and
        map cells the worst segment violation over the clearance.
        """
        return self.violations(xy)[0]

    def violations(self, xy: np.ndarray, segments=None) -> tuple[np.ndarray, np.ndarray]:
        """(worst relative violation, total penetration in m), each (P,).

        The penetration is the sum over obstacles of max(R - d, 0) plus the distance
        outside the bounds, in m. Exact segment-circle distances are computed only
        for segments that can be the nearest to an obstacle and inside its inflated
        circle: a segment of length h whose nearer end is at distance d_a from the
        centre stays at least sqrt(d_a^2 - h^2/4) away. ``segments``: the squared
        lengths and lengths of the polylines' segments, each (P, S - 1), if the
        caller has them. Polygons and map cells add, per crossing (a run of
        segments within the clearance), the deepest violation in m
        (:func:`toolkit.polygons.segment_violations`, :func:`~toolkit.polygons.crossing_depths`).
        """
        worst, total = self._circle_violations(xy, segments)
        if self.scenario.polygon_set is None:
            return worst, total
        v = self.polygon_segment_violations(xy)
        return np.maximum(worst, v.max(axis=(0, 2)) / self._polygon_scale_m), total + crossing_depths(v)

    @property
    def polygon_index(self) -> EdgeGrid:
        """The polygons' raster index: cells of half the clearance, at most
        :data:`GRID_MAX_CELLS` of them (cached per scenario)."""
        obst = self.scenario.polygon_set
        x0, x1, y0, y1 = obst.extent_m
        cell = max(0.5 * self.scenario.clearance_m, float(np.sqrt((x1 - x0) * (y1 - y0) / GRID_MAX_CELLS)), 1e-6)
        return edge_grid(obst, self.scenario.clearance_m, cell)

    @property
    def _polygon_scale_m(self) -> float:
        """Length (m) a polygon violation is divided by to be relative: the clearance, or
        1 % of the bounds' diagonal when the clearance is smaller."""
        xmin, xmax, ymin, ymax = self.scenario.bounds_m
        return max(self.scenario.clearance_m, 0.01 * float(np.hypot(xmax - xmin, ymax - ymin)))

    def polygon_segment_violations(self, xy: np.ndarray) -> np.ndarray:
        """:func:`toolkit.polygons.segment_violations` of paths in the (2, P, S) layout: (K, P, S - 1), m.

        An entry within the certificate's tolerance counts as clear. With a clearance
        not above that tolerance a segment can cross a corner at distance 0, so the
        candidates that look clear are certified one by one (slow; such scenes are rare).
        """
        s = self.scenario
        paths = np.stack([xy[0], xy[1]], axis=-1)
        v = segment_violations(paths, s.polygon_set, s.clearance_m, grid=self.polygon_index)
        v = np.where(v > CERT_TOL_M, v, 0.0)
        if s.clearance_m <= CERT_TOL_M:
            for p in np.flatnonzero(v.max(axis=(0, 2)) == 0.0):
                cert = certify_polygons(paths[p], s.polygon_set, s.clearance_m, tol_m=CERT_TOL_M)
                if not cert.valid:
                    v[cert.closest_polygon, p, cert.closest_segment] = -cert.min_clearance_m
        return v

    @cached_property
    def _circles(self) -> "_CircleTables":
        """Per-scenario constants of :meth:`_circle_violations`, computed once."""
        return _CircleTables.of(self.scenario)

    def _circle_violations(self, xy: np.ndarray, segments=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`violations` of the circles and the bounds alone."""
        tab = self._circles
        px, py = xy[0], xy[1]
        lo, hi = np.minimum.reduce(xy, axis=2), np.maximum.reduce(xy, axis=2)  # (2, P): x, y extremes
        out = self._box_excess(lo, hi)
        out_m = out * tab.diag_m
        if not tab.n_obstacles:
            return out, out_m
        if segments is None:
            seg2 = (px[:, 1:] - px[:, :-1]) ** 2 + (py[:, 1:] - py[:, :-1]) ** 2
            segments = seg2, np.sqrt(seg2)
        R = tab.radii_m
        P, S = px.shape
        K = len(R)
        # Only the nearest segment s* of each (obstacle k, candidate p) sets its depth,
        # and only if it is nearer than R. It is no farther than any sample D, and one
        # of its ends has d^2 < min(R, D)^2 + h^2/4 (h the path's longest segment).
        # The filters below keep every segment with such an end. They run in float32
        # with margins far above float32 rounding (rel. 1e-4, abs. 1e-5 of the
        # coordinates' scale), so they never drop s*; a kept segment that is not s*
        # changes no max, so the depths are those of all segments, bit for bit. The
        # distances that decide are exact float64. (x, y) pairs go through a step as
        # one (2, ...) array where that saves numpy calls (same arithmetic).
        quarter_h2 = 0.25 * np.maximum.reduce(segments[0], axis=1)  # (P,)
        # |c|^2 + |p|^2 bounds, from the extremes (NaN propagates, as over all samples)
        reach_xy = np.maximum.reduce(np.maximum(-lo, hi), axis=1)  # (2,)
        scale2 = tab.center_abs2 + float(reach_xy[0]) ** 2 + float(reach_xy[1]) ** 2
        scale = np.sqrt(scale2)
        # 1. Blocks of B segments: every end in a block is within the block's arc length
        # on either side of its middle sample (reach), so a block whose middle sample is
        # farther than sqrt(min(R, D)^2 + h^2/4) + reach holds no end of s* (the per-end
        # test over all of (K, P, S) measured 2-3x slower).
        B = _BLOCK
        blocks = _block_layout(S)
        seg = segments[1]
        if blocks.padded:  # pad the short last block with zero-length segments
            seg = np.concatenate([seg, np.zeros((P, blocks.count * B - (S - 1)))], axis=1)
        halves = seg.reshape(P, 2 * blocks.count, B // 2)  # arc length of each half block
        arc = halves[..., 0]
        for t in range(1, B // 2):  # column adds: a sum over a short axis is 5x slower
            arc = arc + halves[..., t]
        reach = np.maximum(arc[:, 0::2], arc[:, 1::2])  # (P, blocks)
        reach = (reach * (1.0 + 1e-4) + 1e-5 * scale).astype(np.float32)
        # middle samples flat, (P blocks,), against (K, 1) centres: long inner loops
        xm = px[:, blocks.mid].astype(np.float32).reshape(-1)
        ym = py[:, blocks.mid].astype(np.float32).reshape(-1)
        dm = np.subtract(xm, tab.centers32_m[0][:, None])  # (K, P blocks)
        np.square(dm, out=dm)
        dm += np.square(np.subtract(ym, tab.centers32_m[1][:, None]))
        np.sqrt(dm, out=dm)
        # the minimum over each candidate's blocks: over the first axis of a transposed copy,
        # 2x cheaper than reduceat and 4x cheaper than a minimum over a short last axis
        dm_min = np.minimum.reduce(dm.reshape(K * P, blocks.count).T.copy(), axis=0).reshape(K, P)
        near = np.minimum(tab.radii_col_m, dm_min * (1.0 + 1e-4) + 1e-5 * scale)  # (K, P)
        wide = np.sqrt((near**2 + quarter_h2) * (1.0 + 1e-4) + 1e-5 * scale2) * (1.0 + 1e-4) + 1e-5 * scale
        kept = dm.reshape(K, P, blocks.count) < wide.astype(np.float32)[..., None] + reach
        kp, b_idx = np.divmod(kept.reshape(-1).nonzero()[0], blocks.count)  # kp = k P + p
        k_idx, p_idx = np.divmod(kp, P)
        depth_m = np.zeros(P * K)  # deepest penetration of each (candidate, obstacle)
        if p_idx.size:
            # 2. The ends of the kept blocks, (B + 1, n) (ends on the first axis: the
            # reductions over them run long inner loops), and their segments, (B, n); a
            # short last block repeats its last end and segment (harmless in a max).
            flat = xy.reshape(2, P * S)
            first = p_idx * S + b_idx * B  # flat index of each kept block's first sample
            i = first + blocks.ends
            if blocks.padded:
                i = np.minimum(i, p_idx * S + (S - 1))
            d2 = flat.take(i, axis=1).astype(np.float32)  # (2, B + 1, n)
            d2 -= tab.centers32_m.take(k_idx, axis=1)[:, None]
            np.square(d2, out=d2)
            d2 = d2[0] + d2[1]
            nearest2 = np.full(K * P, np.inf, dtype=np.float32)  # D^2 per (k, p): a minimum, any order
            np.minimum.at(nearest2, kp, np.minimum.reduce(d2, axis=0))
            thr = np.minimum(tab.radii2_m[k_idx], nearest2[kp] * (1.0 + 1e-4) + 1e-5 * scale2) + quarter_h2[p_idx]
            hit = d2 < thr * (1.0 + 1e-4) + 1e-5 * scale2
            # flat nonzero + divmod: the (column, block) pairs of np.nonzero, 3x cheaper here;
            # their order does not matter (the depth is a maximum)
            col, r = np.divmod((hit[:-1] | hit[1:]).reshape(-1).nonzero()[0], kp.size)
            if r.size:
                k_idx, p_idx = k_idx[r], p_idx[r]
                a = first[r] + col  # flat index of the segment's first end
                if blocks.padded:
                    a = np.minimum(a, p_idx * S + (S - 2))
                d = _segment_distance_stacked(flat.take(a, axis=1), flat.take(a + 1, axis=1),
                                              tab.centers_m.take(k_idx, axis=1))
                np.maximum.at(depth_m, p_idx * K + k_idx, np.maximum(R[k_idx] - d, 0.0))
        depth_m = depth_m.reshape(P, K)
        worst = np.maximum.reduce(depth_m / R, axis=1)
        return np.maximum(worst, out), depth_m.sum(axis=1) + out_m

    def mean_violation(self, xy: np.ndarray) -> np.ndarray:
        """Mean over samples and obstacles of max(1 - d / R, 0), (P,): the paper's V."""
        s = self.scenario
        if s.polygon_set is not None:  # polygons: segments' relative violations, averaged in with the circles'
            v = self.polygon_segment_violations(xy) / self._polygon_scale_m
            k_c = len(s.obstacles)
            circles = self._circle_mean_violation(xy) * k_c if k_c else 0.0
            return (circles + v.mean(axis=2).sum(axis=0)) / (k_c + len(v))
        return self._circle_mean_violation(xy)

    def _circle_mean_violation(self, xy: np.ndarray) -> np.ndarray:
        s = self.scenario
        if not len(s.obstacles):
            return np.zeros(xy.shape[1])
        d = np.sqrt(self.center_d2(xy))
        return np.maximum(1.0 - d / s.inflated_radii_m[:, None, None], 0.0).mean(axis=(0, 2))

    def evaluate(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cost, length_m, feasible) of the population X (P, 2 n_points).

        ``feasible`` is exact: the sampled polyline is inside the bounds and clear
        of every inflated obstacle, as :func:`toolkit.geometry.certify` decides.
        """
        xy = self.paths(X, coordinate_major=True)
        # np.diff without its overhead; the segments are shared with violations
        seg2 = np.subtract(xy[0, :, 1:], xy[0, :, :-1])
        np.multiply(seg2, seg2, out=seg2)
        dy = np.subtract(xy[1, :, 1:], xy[1, :, :-1])
        seg2 += np.multiply(dy, dy, out=dy)  # dx^2 + dy^2, in place
        seg = np.sqrt(seg2)
        length = seg.sum(axis=1)
        v_max, penetration_m = self.violations(xy, (seg2, seg))
        feasible = v_max == 0.0
        if self.formulation == "penalty":
            cost = length + self.beta * penetration_m
        elif self.formulation == "deb":
            cost = np.where(feasible, length, self.offset + length * (1.0 + self.beta * v_max))
        else:
            cost = length * (1.0 + self.beta * self.mean_violation(xy))
        return cost, length, feasible

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.evaluate(X)[0]


class _FeasibleArchive:
    """Wraps a PathCost: passes costs to the optimizer, remembers the shortest
    exactly-feasible candidate of the whole run and the iteration it was found."""

    def __init__(self, cost: PathCost):
        self.cost = cost
        self.best_x: np.ndarray | None = None
        self.best_length = np.inf
        self.iteration = 0
        self.found_at = 0
        self.history: list[float] = []
        self.evaluated: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (X, cost, feasible) per call

    def __call__(self, X: np.ndarray) -> np.ndarray:
        f, length, feasible = self.cost.evaluate(X)
        self.evaluated.append((np.array(X), f, feasible))  # a copy: swarms move X in place
        if feasible.any():
            k = int(np.argmin(np.where(feasible, length, np.inf)))
            if length[k] < self.best_length:
                self.best_length, self.best_x, self.found_at = float(length[k]), np.array(X[k]), self.iteration
        return f

    def end_iteration(self, iteration: int) -> None:
        """Called by the optimizer's callback after ``iteration`` (0 = initial population)."""
        self.history.append(self.best_length)
        self.iteration = iteration + 1


def free_space_init(scenario: Scenario, n_points: int):
    """An ``init`` callable: control points uniform in free space, ordered along start-goal.

    Points inside an inflated obstacle are redrawn (up to a few rounds; a point that
    stays inside is kept, the optimizer moves it). Ordering by the projection on the
    start-goal direction keeps the initial splines from looping back.
    """
    lo, hi = scenario.lower_m, scenario.upper_m
    axis = np.subtract(scenario.goal_m, scenario.start_m)

    def init(rng: np.random.Generator, pop_size: int) -> np.ndarray:
        pts = rng.uniform(lo, hi, size=(pop_size * n_points, 2))
        if len(scenario.obstacles):
            c, R = scenario.centers_m, scenario.inflated_radii_m
            for _ in range(20):
                inside = np.any(np.hypot(pts[:, 0, None] - c[:, 0], pts[:, 1, None] - c[:, 1]) < R, axis=1)
                if not inside.any():
                    break
                pts[inside] = rng.uniform(lo, hi, size=(int(inside.sum()), 2))
        if scenario.polygon_set is not None:  # then out of the inflated polygons and map cells too
            for _ in range(20):
                inside = np.any(point_signed_distance(pts, scenario.polygon_set, cap_m=scenario.clearance_m)
                                < scenario.clearance_m, axis=1)
                if len(scenario.obstacles):
                    c, R = scenario.centers_m, scenario.inflated_radii_m
                    inside |= np.any(np.hypot(pts[:, 0, None] - c[:, 0], pts[:, 1, None] - c[:, 1]) < R, axis=1)
                if not inside.any():
                    break
                pts[inside] = rng.uniform(lo, hi, size=(int(inside.sum()), 2))
        pts = pts.reshape(pop_size, n_points, 2)
        order = np.argsort((pts - scenario.start_m) @ axis, axis=1, kind="stable")
        return np.take_along_axis(pts, order[..., None], axis=1).reshape(pop_size, 2 * n_points)

    return init


@dataclass(frozen=True)
class PlanResult:
    """A planned path with its certificate and the optimizer run that produced it.

    ``path_m`` (N, 2) is the sampled spline in m; ``valid`` and ``min_clearance_m``
    come from :func:`toolkit.geometry.certify`. ``iterations_to_best``: the
    iteration at which the returned path was first evaluated. ``refined`` is the
    :class:`toolkit.refinement.RefineResult` when refinement was asked for: the shortest
    certified path of the refinement pipeline (:mod:`toolkit.pipeline`), whose
    :class:`toolkit.pipeline.PipelineReport` is ``pipeline``; ``path_m`` and
    ``length_m`` stay the metaheuristic's own answer.
    """

    scenario: Scenario
    algorithm: str
    seed: int | None
    pop_size: int
    max_iter: int
    path_m: np.ndarray
    control_points_m: np.ndarray
    length_m: float
    certificate: Certificate
    optimizer: OptimizeResult
    wall_time_s: float
    iterations_to_best: int = 0
    feasible_history_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    refined: object | None = None
    options: dict = field(default_factory=dict)
    run_options: dict = field(default_factory=dict)  # max_evaluations, refine_options: for provenance
    pipeline: object | None = None  # toolkit.pipeline.PipelineReport when refined

    @property
    def valid(self) -> bool:
        return self.certificate.valid

    @property
    def best_valid(self) -> bool:
        """Whether :attr:`best_path_m` is certified collision-free (refine only ever
        reports ``refined=True`` for a certified path)."""
        return self.valid or (self.refined is not None and self.refined.refined and self.refined.valid)

    @property
    def best_path_m(self) -> np.ndarray:
        """The refined path if refinement succeeded, else the metaheuristic's path."""
        if self.refined is not None and self.refined.refined:
            return self.refined.path_m
        return self.path_m

    def provenance_options(self) -> dict:
        """Every option that shaped this result: the optimizer's budget and seed, the
        path model (formulation, beta, init, control points, samples), every setting
        of the algorithm (defaults included) and, when refined, every refine setting."""
        from .optimizers import algorithm_settings
        from .provenance import keyword_defaults

        path_keys = ("n_points", "n_samples", "formulation", "beta", "init")
        out = {"algorithm": self.algorithm, "seed": self.seed, "pop_size": self.pop_size,
               "max_iter": self.max_iter, "max_evaluations": self.run_options.get("max_evaluations"),
               **{k: self.options.get(k) for k in path_keys},
               "algorithm_settings": algorithm_settings(
                   self.algorithm, **{k: v for k, v in self.options.items() if k not in path_keys}),
               "refine": self.refined is not None}
        if self.refined is not None:
            from .refinement import refine

            out["refine_settings"] = keyword_defaults(refine, **self.run_options.get("refine_options", {}))
        return out

    def to_dict(self) -> dict:
        """The plan-result JSON of DESIGN.md, with its provenance (:mod:`toolkit.provenance`)."""
        from .provenance import provenance

        o = self.optimizer
        out = {
            "scenario": self.scenario.name, "algorithm": self.algorithm, "seed": self.seed,
            "pop_size": self.pop_size, "max_iter": self.max_iter,
            "length_m": float(self.length_m), "valid": bool(self.valid),
            "min_clearance_m": _finite_or_none(self.certificate.min_clearance_m),
            "path_m": np.round(self.path_m, 9).tolist(),
            "control_points_m": np.round(self.control_points_m, 9).tolist(),
            "history": [float(h) for h in o.history],
            "feasible_history_m": [_finite_or_none(h) for h in self.feasible_history_m],
            "iterations_to_best": int(self.iterations_to_best), "formulation": self.options.get("formulation"),
            "evaluations": int(o.evaluations), "wall_time_s": float(self.wall_time_s),
        }
        if not self.valid:
            out["reason"] = self.certificate.reason
        out.update(provenance(self.scenario, **self.provenance_options()))
        if self.refined is not None:
            r = self.refined
            out["refined"] = {
                "length_m": float(r.length_m), "valid": bool(r.valid),
                "min_clearance_m": _finite_or_none(r.min_clearance_m),
                "path_m": np.round(r.path_m, 9).tolist(), "status": r.status,
                "refined": bool(r.refined), "reason": r.reason, "wall_time_s": float(r.wall_time_s),
            }
        return out


def _segment_distance_stacked(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from segment [a_i, b_i] to point c_i, element by element, (n,) m; each
    argument (2, n), x and y rows (one numpy call per step for both coordinates)."""
    d, w = b - a, c - a
    dd = d * d
    dd = dd[0] + dd[1]  # dx dx + dy dy
    wd = w * d
    t = (wd[0] + wd[1]) / np.where(dd > 0, dd, 1.0)
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)  # np.clip's values, less overhead
    e = w - t * d
    np.multiply(e, e, out=e)
    return np.sqrt(e[0] + e[1])


@dataclass(frozen=True)
class _CircleTables:
    """Per-scenario constants of the population cost, in the layouts
    :meth:`PathCost._circle_violations` wants; computed once per PathCost."""

    n_obstacles: int
    diag_m: float  # the bounds' diagonal
    box_lo_m: np.ndarray  # (2, 1): xmin, ymin
    box_hi_m: np.ndarray  # (2, 1): xmax, ymax
    radii_m: np.ndarray  # (K,) inflated radii
    radii_col_m: np.ndarray  # (K, 1)
    radii2_m: np.ndarray  # (K,) squared
    centers_m: np.ndarray  # (2, K): x and y rows
    centers32_m: np.ndarray  # (2, K) float32
    center_abs2: float  # largest |centre coordinate|, squared (0 without obstacles)

    @classmethod
    def of(cls, s: Scenario) -> "_CircleTables":
        xmin, xmax, ymin, ymax = s.bounds_m
        R, c = s.inflated_radii_m, s.centers_m
        c2 = np.ascontiguousarray(c.T)
        c32 = c2.astype(np.float32)
        return cls(n_obstacles=len(s.obstacles), diag_m=float(np.hypot(xmax - xmin, ymax - ymin)),
                   box_lo_m=np.array([[xmin], [ymin]]), box_hi_m=np.array([[xmax], [ymax]]),
                   radii_m=R, radii_col_m=R[:, None], radii2_m=R**2, centers_m=c2, centers32_m=c32,
                   center_abs2=float(np.abs(c).max()) ** 2 if len(s.obstacles) else 0.0)


@dataclass(frozen=True)
class _Blocks:
    """The filter's blocks of :data:`_BLOCK` segments on paths of S samples."""

    count: int
    mid: slice | np.ndarray  # middle sample of each block
    padded: bool  # the last block is short
    ends: np.ndarray  # (B + 1, 1): 0 .. B, the ends of a block's segments from its first sample


@lru_cache(maxsize=16)
def _block_layout(S: int) -> _Blocks:
    """:class:`_Blocks` for paths of S samples (cached)."""
    B = _BLOCK
    first = np.arange(0, S - 1, B)
    mid = np.minimum(first + B // 2, S - 1)
    if mid[-1] == first[-1] + B // 2:  # no middle clipped: a strided slice, cheaper than a gather
        mid = slice(B // 2, int(mid[-1]) + 1, B)
    else:
        mid.flags.writeable = False  # cached: shared by every call
    ends = np.arange(B + 1)[:, None]
    ends.flags.writeable = False
    return _Blocks(count=first.size, mid=mid, padded=first.size * B > S - 1, ends=ends)


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _check_plan_arguments(scenario, algorithm, *, seed, pop_size, max_iter, n_points, n_samples, formulation,
                          beta, init, max_evaluations, refine, refine_options, callback, pipeline=None) -> None:
    """Refuse bad arguments of :func:`plan` up front, each an :class:`InputError` naming it,
    and a population whose distance arrays would not fit in memory."""
    from . import _checks as chk
    from .optimizers import ALGORITHMS
    from .scenario import check_endpoints

    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
    check_endpoints(scenario)
    if not isinstance(algorithm, str) or algorithm.lower() not in ALGORITHMS:
        raise InputError(f"algorithm: unknown {chk.safe_text(repr(algorithm), 40)} "
                         f"(choose from {', '.join(ALGORITHMS)})")
    if seed is not None:
        chk.integer(seed, "seed", minimum=0)
    pop = chk.integer(pop_size, "pop_size", minimum=2)
    chk.integer(max_iter, "max_iter", minimum=0)
    chk.integer(n_points, "n_points", minimum=1, maximum=1000)
    samples = chk.integer(n_samples, "n_samples", minimum=2)
    if max_evaluations is not None:
        chk.integer(max_evaluations, "max_evaluations", minimum=1)
    if formulation not in FORMULATIONS:
        raise InputError(f"formulation: expected one of {FORMULATIONS}, got {chk.safe_text(repr(formulation), 40)}")
    if beta is not None:
        chk.non_negative(beta, "beta")
    if init not in ("free", "uniform"):
        raise InputError(f"init: expected 'free' or 'uniform', got {chk.safe_text(repr(init), 40)}")
    if pipeline is not None and not isinstance(pipeline, PipelineSettings):
        raise InputError(f"pipeline: expected a PipelineSettings, got {type(pipeline).__name__}")
    if not isinstance(refine, bool):
        raise InputError(f"refine: expected True or False, got {chk.safe_text(repr(refine), 40)}")
    if refine_options is not None and not isinstance(refine_options, dict):
        raise InputError(f"refine_options: expected a dict, got {type(refine_options).__name__}")
    if callback is not None and not callable(callback):
        raise InputError("callback: expected a callable")
    # the population's sample-to-centre distance arrays, (K, P, S) float64, with temporaries
    k = len(scenario.obstacles)
    chk.check_memory("pop_size", 8.0 * pop * samples * (4 + 4 * k),
                     f"a population of {pop} x {samples} samples among {k} obstacles")


def plan(scenario: Scenario, algorithm: str = "hgamcpso", *, seed: int | None = None,
         pop_size: int = 50, max_iter: int = 100, n_points: int = 4, n_samples: int = 200,
         formulation: str = "penalty", beta: float | None = None, init: str = "free",
         max_evaluations: int | None = None, refine: bool = False, refine_options: dict | None = None,
         pipeline: PipelineSettings | None = None, callback=None, **algorithm_options) -> PlanResult:
    """Plan a path for ``scenario`` with a metaheuristic, optionally refined by CasADi.

    Parameters
    ----------
    algorithm : one of ``toolkit.optimizers.ALGORITHMS`` (fa, ga, pso, mcpso, hfamcpso, hgamcpso).
    seed : makes the run repeatable, bit for bit.
    pop_size, max_iter, max_evaluations : optimizer budget.
    n_points : interior control points of the spline (decision vector has 2 n_points entries).
    n_samples : points of the sampled path (the result contract wants >= 200).
    formulation, beta : the cost and the answer rule, see the module docstring.
    init : "free" (free-space, ordered; default) or "uniform" initial population.
    refine : also run the refinement pipeline (:mod:`toolkit.pipeline`): the best
        candidates of several homotopy classes of the run, side flips, more control
        points when nothing is collision-free; ``refined`` is the shortest certified
        refinement, ``path_m`` stays the metaheuristic's own answer.
    refine_options : keyword arguments of :func:`toolkit.refinement.refine`.
    pipeline : :class:`toolkit.pipeline.PipelineSettings` (None: the defaults).
    callback : passed to the optimizer, ``callback(iteration, best_x, best_cost) -> stop``.

    Returns
    -------
    PlanResult, whose ``path_m`` has been certified by :func:`toolkit.geometry.certify`.
    ``optimizer.history`` is the optimizer's best cost per iteration;
    ``feasible_history_m`` the shortest collision-free length found by then (inf before any).
    """
    _check_plan_arguments(scenario, algorithm, seed=seed, pop_size=pop_size, max_iter=max_iter,
                          n_points=n_points, n_samples=n_samples, formulation=formulation, beta=beta, init=init,
                          max_evaluations=max_evaluations, refine=refine, refine_options=refine_options,
                          callback=callback, pipeline=pipeline)
    run = dict(algorithm=algorithm, seed=seed, pop_size=pop_size, max_iter=max_iter, n_samples=n_samples,
               formulation=formulation, beta=beta, init=init, max_evaluations=max_evaluations,
               callback=callback, algorithm_options=algorithm_options)
    t0 = time.perf_counter()
    cost, archive, res, x, found_at = _run_metaheuristic(scenario, n_points=n_points, **run)
    path = cost.paths(x[None])[0]
    wall = time.perf_counter() - t0
    cert = certify(path, scenario)
    refined = report = None
    if refine:
        refined, report = _refine_pipeline(scenario, cost, archive, x, run, pipeline or PipelineSettings(),
                                           refine_options)
    return PlanResult(
        scenario=scenario, algorithm=algorithm.lower(), seed=seed, pop_size=pop_size, max_iter=max_iter,
        path_m=path, control_points_m=x.reshape(n_points, 2), length_m=float(path_length(path)),
        certificate=cert, optimizer=res, wall_time_s=wall, iterations_to_best=int(found_at),
        feasible_history_m=np.asarray(archive.history), refined=refined, pipeline=report,
        options={"n_points": n_points, "n_samples": n_samples, "formulation": formulation, "beta": cost.beta,
                 "init": init, **algorithm_options},
        run_options={"max_evaluations": max_evaluations, "refine_options": dict(refine_options or {})},
    )


def _run_metaheuristic(scenario: Scenario, *, algorithm, seed, pop_size, max_iter, n_points, n_samples,
                       formulation, beta, init, max_evaluations, callback, algorithm_options):
    """One optimizer run through the feasibility archive: (cost, archive, result, answer x, found_at)."""
    cost = PathCost(scenario, n_points=n_points, n_samples=n_samples, formulation=formulation, beta=beta)
    archive = _FeasibleArchive(cost)

    def on_iteration(it, x, f):
        archive.end_iteration(it)
        return callback(it, x, f) if callback is not None else None

    minimize = get_optimizer(algorithm)
    res = minimize(archive, cost.bounds, pop_size=pop_size, max_iter=max_iter, seed=seed,
                   callback=on_iteration, max_evaluations=max_evaluations,
                   init=free_space_init(scenario, n_points) if init == "free" else None, **algorithm_options)
    if len(archive.history) < len(res.history):  # a budget stop ends mid-iteration, uncalled
        archive.end_iteration(len(archive.history))
    if formulation != "paper" and archive.best_x is not None:
        return cost, archive, res, archive.best_x, archive.found_at
    return cost, archive, res, res.x, res.iterations_to_best


def _polygon_stages(scenario, refined, report, none_feasible: bool, refine_options):
    """The pipeline's ending in polygon and map scenes.

    On a map, or when the run has no collision-free candidate, or no refinement
    certified, the grid route (:func:`toolkit.grid_route.grid_route`) is refined too
    and kept if shorter (thin walls leave the swarm's penalty flat, so its classes
    on a map are a poor sample: module docstring there); this replaces the re-runs
    with more control points. The answer is then solved again with finer waypoints
    (:func:`toolkit.refinement.polish`).
    """
    from dataclasses import replace

    from .grid_route import grid_route
    from .refinement import polish, refine

    if scenario.occupancy_grid is not None or none_feasible or not refined.valid:
        route = grid_route(scenario)
        if route is not None:
            r = refine(route, scenario, **dict(refine_options or {}))
            report = replace(report, refinements=report.refinements + 1)
            if r.refined and r.valid and (not refined.valid or r.length_m < refined.length_m):
                refined, report = r, replace(report, source="route")
    opts = {k: v for k, v in (refine_options or {}).items() if k in ("margin_m", "max_iter", "max_rounds")}
    if refined.refined and refined.valid and not (refine_options or {}).get("max_turn_rad"):
        refined = polish(refined, scenario, **opts)
    return refined, report


def _refine_pipeline(scenario, cost, archive, x, run, settings, refine_options):
    """:func:`toolkit.pipeline.refine_best`, re-running the optimizer with more control
    points while nothing is collision-free (``settings.grow_points``)."""
    from dataclasses import replace

    from .pipeline import refine_best

    evaluated = list(archive.evaluated)
    for j in range(settings.restarts):
        seed = None if run["seed"] is None else int(run["seed"]) + 7919 * (j + 1)
        extra = _run_metaheuristic(scenario, n_points=cost.n_points,
                                   **dict(run, seed=seed, max_iter=settings.restart_iter, callback=None))
        evaluated += extra[1].evaluated
    if scenario.polygon_set is not None:
        none_feasible = not any(ok.any() for _, _, ok in evaluated)
        # infeasible guesses across thin walls rarely refine: only the answer's, then the grid route
        narrow = replace(settings, n_classes=1) if none_feasible else settings
        refined, report = refine_best(cost, evaluated, x, scenario, narrow, refine_options)
        return _polygon_stages(scenario, refined, report, none_feasible, refine_options)
    refined, report = refine_best(cost, evaluated, x, scenario, settings, refine_options)
    for n_points in settings.grow_points:
        if refined.valid or archive.best_x is not None:
            break
        cost, archive, _, x, _ = _run_metaheuristic(scenario, n_points=n_points, **dict(run, callback=None))
        grown, report = refine_best(cost, archive.evaluated, x, scenario, settings, refine_options)
        if grown.valid:
            refined = grown
    return refined, report
