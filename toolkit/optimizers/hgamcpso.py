"""Hybrid genetic algorithm / modified chaotic PSO (HGAMCPSO), Eqs 9-12 and 17-23.

Section III.C and Fig. 6: the population is a PSO swarm (position, velocity, personal
best) whose worst part is renewed by a GA step before the swarm moves. Our reading of
the flow, per iteration itr = 1 .. MaxIt:

1. Rank the swarm by the cost of the current positions and split it into the best
   half (``pop_size // 2`` elites, kept unchanged by the GA) and the worst half.
2. GA step on the whole ranked swarm: roulette selection on Eq 17's relative fitness
   normalised by sum(cost_rel) (erratum 3; shifted by the best cost for robustness,
   see :func:`._common.selection_probabilities`), arithmetic crossover (Eqs 19-20,
   alpha ~ U(0, 1) per gene) and Gaussian mutation (Eq 21, sigma a fraction of the
   range, on ceil(mutation_rate d) genes of each mutant). The number of offspring
   and mutants is a share of the worst half's size h = pop_size - pop_size // 2:
   2 round(crossover_share h / 2) offspring, round(mutation_share h) mutants.
   **Evaluated**: all offspring and mutants (one call).
3. Merge: the worst half, the offspring and the mutants are pooled and sorted; the
   best h form the new worst half. The children that enter (best first) take the
   slots of the displaced members (in rank order); in such a slot the position
   becomes the child, the velocity is reset to 0, and the personal best is the
   better of the slot's old personal best and the child (the slot keeps its
   memory). The global best follows (it is the best personal best).
4. MCPSO step on the whole swarm: Eqs 9-12 (guarded logistic map, one scalar Z per
   iteration), Eq 22 velocity with r1 = r2 = 0.9 (erratum 7; ``r_mode="random"``
   for U(0, 1)), inertia W linearly 0.9 -> 0.4, velocity clamp, Eq 23 position,
   bound handling as pso.py. **Evaluated**: the whole swarm (pop_size).
5. Personal and global bests are updated; the next iteration re-ranks (step 1).

Two cost calls per iteration (default, ``sequential=True``): steps 2 and 4 each need
one, and the second depends on the first (the merge replaces positions the swarm
then moves). ``sequential=False`` runs one call per iteration instead: rank, breed
the children (step 2, same operators and draws), move the whole swarm (step 4, same
draws), score the moved swarm and the children together, then merge the children
into the *moved* swarm's worst half (step 3, same rule), so a child enters the swarm
one move later than in Fig. 6. Measured (paper scene, 50 x 100, both orders
interleaved in one process): 0.84-0.90x the wall time of the two-call order; over 20 seeds
its median path there was shorter (7.08 vs 7.48 m) but on 4-D Rosenbrock its median
cost was 4x higher and 2 of 20 seeds stayed above the d = 4 local minimum (0 of 20
two-call), so the paper's order stays the default.

Evaluations per iteration: offspring + mutants + pop_size, i.e. at the defaults
and pop_size = 50 (h = 25): 20 + 8 + 50 = 78, more than either parent (GA 55, MCPSO
50); all counted. Compare algorithms at an equal budget with ``max_evaluations``.
"""
from __future__ import annotations

import numpy as np

from ._common import ChaoticSchedule, check_r_mode, ga_offspring, mcpso_step, share_count
from .base import OptimizeResult, Tracker, as_bounds, check_common, initial_swarm, run_optimizer

__all__ = ["minimize_hgamcpso"]


class _FusedCost:
    """Tracker stand-in for one MCPSO step: scores the moved swarm together with the
    GA's children in one tracker call; the children's costs are kept in ``children_f``."""

    def __init__(self, tracker: Tracker, children: np.ndarray):
        self.tracker, self.children = tracker, children
        self.children_f = np.zeros(0)

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        f = self.tracker.evaluate(np.concatenate([X, self.children]) if len(self.children) else X)
        self.children_f = f[len(X):]
        return f[:len(X)]


def minimize_hgamcpso(cost, bounds, *, pop_size: int = 50, max_iter: int = 100, seed: int | None = None,
                      callback=None, max_evaluations: int | None = None, init=None,
                      c_max: float = 2.5, c_min: float = 1.5, w_max: float = 0.9, w_min: float = 0.4,
                      r_mode: str = "paper", r_const: float = 0.9, z0: float | None = None,
                      chaos: str = "logistic", v_max_frac: float = 0.2,
                      crossover_share: float = 0.8, mutation_share: float = 0.3, mutation_rate: float = 0.1,
                      selection_pressure: float = 8.0, sigma_frac: float = 0.1, per_gene: bool = True,
                      crossover_extension: float = 0.0, sequential: bool = True) -> OptimizeResult:
    """Minimise ``cost`` over the box ``bounds`` with HGAMCPSO.

    Parameters follow the shared signature (see :mod:`toolkit.optimizers.base`).
    MCPSO part (see :func:`toolkit.optimizers.mcpso.minimize_mcpso`): ``c_max``,
    ``c_min`` (Eq 10; 2.5, 1.5), ``w_max``, ``w_min`` (W; 0.9 -> 0.4), ``r_mode``,
    ``r_const`` (Eq 22; "paper", 0.9), ``z0``, ``chaos`` (Eq 9), ``v_max_frac``.
    GA part (see :func:`toolkit.optimizers.ga.minimize_ga`): ``crossover_share``
    (0.8) and ``mutation_share`` (0.3), here shares of the worst half;
    ``mutation_rate`` (0.1), ``selection_pressure`` (B of Eq 17, 8), ``sigma_frac``
    (Eq 21's sigma / range, 0.1), ``per_gene`` (crossover alpha per gene),
    ``crossover_extension`` (0: alpha ~ U(0, 1) as the paper). ``sequential``:
    the GA's children and the moved swarm in two cost calls, merge before the move
    (the order of Fig. 6, default); False: one call, see the module docstring.

    Evaluations per iteration: offspring + mutants + pop_size (78 at the defaults
    and pop_size = 50).
    """
    check_common(pop_size, max_iter)
    check_r_mode(r_mode)
    lo, hi = as_bounds(bounds)
    n_elite = pop_size // 2
    h = pop_size - n_elite
    n_cross = share_count(crossover_share, h, even=True)
    n_mut = share_count(mutation_share, h)
    if crossover_share < 0 or mutation_share < 0:
        raise ValueError("crossover_share, mutation_share: must be >= 0")
    if not 0 <= mutation_rate <= 1 or sigma_frac < 0 or selection_pressure < 0 or crossover_extension < 0:
        raise ValueError("mutation_rate in [0, 1]; sigma_frac, selection_pressure, crossover_extension >= 0")
    rng = np.random.default_rng(seed)
    sched = ChaoticSchedule(rng, c_max, c_min, max_iter, z0=z0, chaos=chaos)
    v_max = v_max_frac * (hi - lo)
    sigma = sigma_frac * (hi - lo)

    def merge(x, v, f, pbest, pbest_f, children, fc):
        """Step 3: the worst half (x ranked by f) and the children pooled, the best h kept.

        The worst half is sorted (``rank``) and the sort is stable, so the members it
        keeps are its first ones: the children that enter (best first) take its last
        slots, in rank order (the same slots as testing which members were displaced)."""
        pool_f = np.concatenate([f[n_elite:], fc])
        keep = np.argsort(pool_f, kind="stable")[:h]
        entering = keep[keep >= h] - h                   # indices into children
        if entering.size:
            slots = slice(pop_size - entering.size, pop_size)
            x[slots], f[slots] = children[entering], fc[entering]
            v[slots] = 0.0
            x_in, f_in, pb, pb_f = x[slots], f[slots], pbest[slots], pbest_f[slots]  # views
            better = f_in < pb_f
            pb[better], pb_f[better] = x_in[better], f_in[better]

    def rank(x, v, f, pbest, pbest_f):
        order = np.argsort(f, kind="stable")
        return x[order], v[order], f[order], pbest[order], pbest_f[order]

    def offspring(x, f):
        return ga_offspring(rng, x, f, n_cross, n_mut, lo, hi, pressure=selection_pressure, per_gene=per_gene,
                            extension=crossover_extension, sigma=sigma, mutation_rate=mutation_rate)

    def body(t: Tracker) -> None:
        x, v, f, pbest, pbest_f = initial_swarm(t, init, rng, lo, hi, pop_size)
        if t.end_iteration():
            return
        move = dict(sched=sched, w_max=w_max, w_min=w_min, max_iter=max_iter, r_mode=r_mode,
                    r_const=r_const, v_max=v_max, lo=lo, hi=hi)
        for it in range(1, max_iter + 1):
            # 1. rank; the first n_elite are the best half
            x, v, f, pbest, pbest_f = rank(x, v, f, pbest, pbest_f)
            children = offspring(x, f) if n_cross + n_mut else x[:0]
            if sequential:
                # 2. GA step evaluated, 3. merge, 4. MCPSO step evaluated, 5. bests
                if len(children):
                    merge(x, v, f, pbest, pbest_f, children, t.evaluate(children))
                x, v, f = mcpso_step(t, rng, x, v, pbest, pbest_f, it, **move)
            else:
                # the swarm moves (step 4) and the children of step 2 are scored in one call,
                # then merged into the moved swarm's worst half (step 3, module docstring)
                fused = _FusedCost(t, children)
                x, v, f = mcpso_step(fused, rng, x, v, pbest, pbest_f, it, **move)
                if len(children):
                    x, v, f, pbest, pbest_f = rank(x, v, f, pbest, pbest_f)
                    merge(x, v, f, pbest, pbest_f, children, fused.children_f)
            if t.end_iteration():
                return

    return run_optimizer("hgamcpso", body, cost, seed=seed, max_evaluations=max_evaluations, callback=callback)
