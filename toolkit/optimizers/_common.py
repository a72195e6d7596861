"""Pieces shared by several optimizers: the logistic-map chaos of MCPSO, the MCPSO
coefficient schedule and velocity update, the GA operators, distances on normalised
coordinates. Everything is vectorised over the whole population and draws its
randomness from the caller's ``numpy.random.Generator``.
"""
from __future__ import annotations

import math

import numpy as np

from .pso import move_swarm

__all__ = [
    "LogisticMap", "ChaoticSchedule", "linear_schedule", "mcpso_r", "mcpso_velocity",
    "selection_probabilities", "roulette", "arithmetic_crossover", "gaussian_mutation",
    "ga_offspring", "share_count", "normalised_sq_dist",
]

#: points of [0, 1] the logistic map with mu = 4 sends onto a fixed point or out of
#: the open interval: 0 and 0.75 are fixed, 0.25 -> 0.75, 0.5 -> 1 -> 0, 1 -> 0.
_BAD_SEEDS = (0.0, 0.25, 0.5, 0.75, 1.0)


class LogisticMap:
    """The chaotic sequence of Eq 9, ``Z <- mu Z (1 - Z)``, with a guard.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the initial value (when ``z0`` is None) and of every re-seed.
    z0 : float or None
        Initial value Z0 (the paper leaves it free). None draws it from ``rng``.
        A value outside (eps, 1 - eps) or on one of the bad points {0, 0.25, 0.5,
        0.75, 1} (fixed points 0 and 0.75 and their preimages) is replaced by a draw.
    mu : float
        Control parameter; the paper's mu = 4 (fully chaotic).
    mode : {"logistic", "random"}
        "logistic" iterates Eq 9. "random" is an ablation: each value is an iid draw
        from the map's invariant (arcsine) density, Z = sin^2(pi U / 2), U ~ U(0, 1),
        so a benchmark can tell the chaotic sequence from its distribution.
    eps : float
        Z must stay in (eps, 1 - eps).
    window : int
        Length of the memory used to detect short cycles.

    Guard: in floating point the map can land exactly on 0.5 / 1 / 0 (then it is
    stuck at 0), on the fixed point 0.75, or (rarely) in a short periodic orbit. After
    each step, a value outside (eps, 1 - eps), equal to the previous one, or equal to
    any of the last ``window`` values is replaced by a fresh draw from ``rng``
    (uniform on (eps, 1 - eps)); ``reseeds`` counts these events.
    """

    def __init__(self, rng: np.random.Generator, z0: float | None = None, *, mu: float = 4.0,
                 mode: str = "logistic", eps: float = 1e-6, window: int = 16):
        if mode not in ("logistic", "random"):
            raise ValueError(f"chaos: expected 'logistic' or 'random', got {mode!r}")
        if not 0.0 < eps < 0.1:
            raise ValueError("eps: must be in (0, 0.1)")
        self.rng, self.mu, self.mode, self.eps, self.window = rng, float(mu), mode, float(eps), int(window)
        self.reseeds = 0
        if mode == "logistic":
            if z0 is None or not self._usable(float(z0)):
                z0 = self._draw()
            self.z = float(z0)
        else:
            self.z = self._arcsine()
        self._recent: list[float] = [self.z]

    def _usable(self, z: float) -> bool:
        return self.eps < z < 1.0 - self.eps and all(abs(z - b) > self.eps for b in _BAD_SEEDS)

    def _draw(self) -> float:
        while True:
            z = float(self.rng.uniform(self.eps, 1.0 - self.eps))
            if self._usable(z):
                return z

    def _arcsine(self) -> float:
        return float(np.sin(0.5 * np.pi * self.rng.random()) ** 2)

    def next(self) -> float:
        """Advance one step and return the new Z (a float in (0, 1))."""
        if self.mode == "random":
            self.z = self._arcsine()
            return self.z
        z = self.mu * self.z * (1.0 - self.z)
        if not (self.eps < z < 1.0 - self.eps) or z == self.z or z in self._recent:
            z = self._draw()
            self.reseeds += 1
        self.z = z
        self._recent.append(z)
        if len(self._recent) > self.window:
            del self._recent[0]
        return z


class ChaoticSchedule:
    """The MCPSO acceleration coefficients, Eqs 9-12.

    At iteration ``itr`` (1 .. max_iter): Z advances once (Eq 9; one scalar Z per
    iteration, shared by every particle and dimension, as in the paper),
    C = C_max - (C_max - C_min) itr / MaxIt (Eq 10), C1new = C Z (Eq 11) and
    C2new = C1new (Eq 12). Calling the schedule returns C1new (= C2new).
    """

    def __init__(self, rng: np.random.Generator, c_max: float, c_min: float, max_iter: int, *,
                 z0: float | None = None, chaos: str = "logistic"):
        if not (np.isfinite(c_max) and np.isfinite(c_min)) or c_min < 0 or c_max < c_min:
            raise ValueError("c_max, c_min: need 0 <= c_min <= c_max")
        self.c_max, self.c_min, self.max_iter = float(c_max), float(c_min), max(int(max_iter), 1)
        self.map = LogisticMap(rng, z0, mode=chaos)

    def __call__(self, itr: int) -> float:
        z = self.map.next()
        c = self.c_max - (self.c_max - self.c_min) * itr / self.max_iter
        return c * z


def linear_schedule(start: float, end: float, it: int, max_iter: int) -> float:
    """``start`` at iteration 1, ``end`` at ``max_iter``, linear in between (pso.py's rule)."""
    return start - (start - end) * (it - 1) / max(max_iter - 1, 1)


def mcpso_r(rng: np.random.Generator, r_mode: str, shape: tuple[int, ...], r_const: float):
    """r1, r2 of Eq 22: the paper's constant (erratum 7) or U(0, 1) per particle and dimension."""
    if r_mode == "paper":
        return r_const, r_const
    if r_mode == "random":
        return rng.random(shape), rng.random(shape)
    raise ValueError(f"r_mode: expected 'paper' or 'random', got {r_mode!r}")


def check_r_mode(r_mode: str) -> None:
    if r_mode not in ("paper", "random"):
        raise ValueError(f"r_mode: expected 'paper' or 'random', got {r_mode!r}")


def mcpso_velocity(v, x, pbest, g, w, c1, c2, r1, r2, v_max):
    """Eq 22, then the velocity clamp: W v + C1new r1 (pbest - x) + C2new r2 (gbest - x)."""
    v = w * v + c1 * r1 * (pbest - x) + c2 * r2 * (g - x)
    np.clip(v, -v_max, v_max, out=v)
    return v


def mcpso_step(t, rng, x, v, pbest, pbest_f, it: int, *, sched, w_max: float, w_min: float, max_iter: int,
               r_mode: str, r_const: float, v_max, lo, hi):
    """One MCPSO iteration on the whole swarm: Eqs 9-12 coefficients, Eq 22 velocity,
    Eq 23 move (clamped to the bounds), evaluation through the tracker ``t``, and the
    personal-best update (in place). Returns the new (x, v, f)."""
    w = linear_schedule(w_max, w_min, it, max_iter)
    c = sched(it)
    g = pbest[np.argmin(pbest_f)]
    r1, r2 = mcpso_r(rng, r_mode, x.shape, r_const)
    v = mcpso_velocity(v, x, pbest, g, w, c, c, r1, r2, v_max)
    x, f = move_swarm(t, x, v, pbest, pbest_f, lo, hi)
    return x, v, f


def normalised_sq_dist(a: np.ndarray, b: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Squared Euclidean distance of (a - b) / span over the last axis (erratum 6)."""
    return np.sum(((a - b) / span) ** 2, axis=-1)


# ----------------------------------------------------------------------------- GA
def share_count(share: float, n: int, *, even: bool = False) -> int:
    """round(share * n) (half up), or 2 round(share * n / 2) when ``even`` (pairs)."""
    if even:
        return 2 * int(np.floor(share * n / 2 + 0.5))
    return int(np.floor(share * n + 0.5))


def selection_probabilities(costs: np.ndarray, pressure: float) -> np.ndarray:
    """Roulette-wheel probabilities from costs: Eq 17 with the erratum-3 normalisation.

    Eq 17 is cost_rel = exp(-B cost / worst_cost); Eq 18 as printed divides by
    sum(cost), which is no probability; we divide by sum(cost_rel) (erratum 3). For
    robustness the costs are shifted by the best finite cost first:
    cost_rel = exp(-B (cost - min) / (worst - min)), worst the largest finite cost,
    which is exactly Eq 17 when min = 0 and otherwise keeps the paper's intent (best
    to worst weight ratio e^-B) for negative or offset costs. Infinite costs get
    weight 0; if all costs are equal, or none is finite, selection is uniform.
    """
    c = np.asarray(costs, dtype=float)
    finite = np.isfinite(c)
    if finite.all():  # the common case, without the masks (same values)
        lo, hi = np.minimum.reduce(c), np.maximum.reduce(c)
        span = hi - lo
        p = np.exp(-pressure * ((c - lo) / span)) if span > 0 else np.ones(c.shape)
        return p / p.sum()
    if not finite.any():
        return np.full(c.shape, 1.0 / c.size)
    lo, hi = c[finite].min(), c[finite].max()
    span = hi - lo
    if span <= 0:
        p = finite.astype(float)
    else:
        rel = np.where(finite, (c - lo) / span, np.inf)
        p = np.exp(-pressure * rel)
    return p / p.sum()


def roulette(rng: np.random.Generator, probs: np.ndarray, n: int) -> np.ndarray:
    """``n`` indices drawn with replacement with probabilities ``probs`` (inverse CDF)."""
    cdf = np.add.accumulate(probs)  # np.cumsum's values, less overhead
    idx = cdf.searchsorted(rng.random(n) * cdf[-1], side="right")
    return np.minimum(idx, len(probs) - 1)


def arithmetic_crossover(rng: np.random.Generator, p1: np.ndarray, p2: np.ndarray, *,
                         per_gene: bool = True, extension: float = 0.0):
    """Eqs 19-20 for all pairs at once: o1 = a p1 + (1 - a) p2, o2 = a p2 + (1 - a) p1.

    ``a`` ~ U(-extension, 1 + extension), one per gene (``per_gene``) or one per pair;
    the paper's alpha is U(0, 1), i.e. ``extension = 0``.
    """
    shape = p1.shape if per_gene else (p1.shape[0], 1)
    a = rng.uniform(-extension, 1.0 + extension, size=shape)
    b = 1.0 - a
    return a * p1 + b * p2, a * p2 + b * p1


def gaussian_mutation(rng: np.random.Generator, x: np.ndarray, sigma: np.ndarray, rate: float) -> np.ndarray:
    """Eq 21 for all mutants at once: p + sigma randn on ceil(rate d) genes of each row.

    The mutated genes of each row are a uniformly random subset of that exact size
    (at least one gene), chosen by ranking a uniform random matrix.
    """
    n, d = x.shape
    k = min(max(math.ceil(rate * d), 1), d)
    ranks = np.argsort(rng.random((n, d)), axis=1)
    # gene j is mutated when it is among its row's k first: its place in the row's
    # permutation (the inverse permutation, one more argsort) is below k
    mask = ranks.argsort(axis=1) < k
    return x + mask * (sigma * rng.standard_normal((n, d)))


def ga_offspring(rng: np.random.Generator, x: np.ndarray, f: np.ndarray, n_cross: int, n_mut: int,
                 lo: np.ndarray, hi: np.ndarray, *, pressure: float, per_gene: bool,
                 extension: float, sigma: np.ndarray, mutation_rate: float) -> np.ndarray:
    """One GA generation's new individuals (not yet evaluated), clipped to the bounds.

    ``n_cross`` (even) offspring from ``n_cross / 2`` roulette-selected parent pairs
    (Eqs 17-20) followed by ``n_mut`` mutants of uniformly chosen members (Eq 21),
    as in the Yarpiz real-coded GA. Returns an (n_cross + n_mut, d) array.
    """
    probs = selection_probabilities(f, pressure)
    idx = roulette(rng, probs, n_cross)
    o1, o2 = arithmetic_crossover(rng, x[idx[0::2]], x[idx[1::2]], per_gene=per_gene, extension=extension)
    mut_idx = rng.integers(0, len(x), size=n_mut)
    mutants = gaussian_mutation(rng, x[mut_idx], sigma, mutation_rate)
    children = np.concatenate([o1, o2, mutants]) if n_cross else mutants
    return np.clip(children, lo, hi)
