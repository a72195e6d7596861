"""Tests of the population optimizers (toolkit.optimizers), all six algorithms.

Quality thresholds are set between what every working optimizer reaches with the
default 50 x 100 run and what random search with the same number of evaluations
reaches; each quality test also checks that random search fails its threshold, so
that the test can fail.
"""
from __future__ import annotations

import numpy as np
import pytest

from toolkit.errors import InputError
from toolkit.optimizers import ALGORITHMS, get_optimizer, minimize
from toolkit.optimizers._common import (LogisticMap, gaussian_mutation, roulette,
                                        selection_probabilities)

ALGS = list(ALGORITHMS)
SEEDS = (0, 1, 2)
#: documented evaluations per iteration at pop_size = 50 and default options
EVALS_PER_ITER = {"fa": 50, "ga": 55, "pso": 50, "mcpso": 50, "hfamcpso": 50, "hgamcpso": 78}


# ----------------------------------------------------------------------------- problems
SHIFT = 1.234


def sphere(X):
    return np.sum((X - SHIFT) ** 2, axis=1)


def rosenbrock(X):
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X):
    Y = X - 0.5  # minimum 0 at (0.5, ..., 0.5): not the centre of the box
    return 10.0 * X.shape[1] + np.sum(Y ** 2 - 10.0 * np.cos(2 * np.pi * Y), axis=1)


SPHERE = (sphere, [(-5.0, 10.0)] * 8, 0.1)          # (cost, bounds, threshold)
ROSENBROCK = (rosenbrock, [(-5.0, 10.0)] * 4, 3.0)  # 3 < 3.70, the d = 4 local minimum
RASTRIGIN = (rastrigin, [(-5.12, 5.12)] * 5, 8.0)


class Counting:
    """Cost wrapper: counts rows and calls, checks every evaluated point is in bounds."""

    def __init__(self, f, bounds):
        self.f = f
        b = np.asarray(bounds, dtype=float)
        self.lo, self.hi = b[:, 0], b[:, 1]
        self.rows = 0
        self.calls = 0
        self.out_of_bounds = 0

    def __call__(self, X):
        X = np.asarray(X)
        assert X.ndim == 2 and X.shape[1] == self.lo.size
        self.rows += len(X)
        self.calls += 1
        self.out_of_bounds += int(np.sum(np.any((X < self.lo) | (X > self.hi), axis=1)))
        return self.f(X)


def random_search(f, bounds, n, seed):
    b = np.asarray(bounds, dtype=float)
    X = np.random.default_rng(1000 + seed).uniform(b[:, 0], b[:, 1], size=(n, len(b)))
    return float(f(X).min())


def run(alg, f, bounds, seed=0, **kw):
    return get_optimizer(alg)(f, bounds, seed=seed, **kw)


# ----------------------------------------------------------------------------- quality
@pytest.mark.parametrize("alg", ALGS)
def test_sphere(alg):
    f, bounds, tol = SPHERE
    for seed in SEEDS:
        res = run(alg, f, bounds, seed)
        assert res.cost < tol, (alg, seed, res.cost)
        assert random_search(f, bounds, res.evaluations, seed) > tol
        assert np.all(np.abs(res.x - SHIFT) < 0.3)


@pytest.mark.parametrize("alg", ALGS)
def test_rosenbrock(alg):
    f, bounds, tol = ROSENBROCK
    for seed in SEEDS:
        res = run(alg, f, bounds, seed)
        assert res.cost < tol, (alg, seed, res.cost)
        assert random_search(f, bounds, res.evaluations, seed) > tol


@pytest.mark.parametrize("alg", ALGS)
def test_rastrigin(alg):
    """Median of three seeds below 8: FA, MCPSO and HFAMCPSO (constant r1 = r2, or
    no r at all) land in a local minimum worth 3-10 on some seeds; random search at
    this budget reaches 11-25 (median about 19)."""
    f, bounds, tol = RASTRIGIN
    results = [run(alg, f, bounds, seed) for seed in SEEDS]
    costs = [r.cost for r in results]
    assert np.median(costs) < tol, (alg, costs)
    rs = [random_search(f, bounds, r.evaluations, s) for s, r in zip(SEEDS, results)]
    assert np.median(rs) > tol and min(rs) > tol / 2, rs


def test_random_search_baseline_fails_all_thresholds():
    """The baseline itself, at the largest budget any algorithm spends (hgamcpso)."""
    n = 50 + 100 * max(EVALS_PER_ITER.values())
    for f, bounds, tol in (SPHERE, ROSENBROCK, RASTRIGIN):
        assert all(random_search(f, bounds, n, s) > tol for s in SEEDS)


# ----------------------------------------------------------------------------- contract
@pytest.mark.parametrize("alg", ALGS)
def test_same_seed_is_bit_for_bit(alg):
    f, bounds, _ = RASTRIGIN
    a = run(alg, f, bounds, seed=7, max_iter=40)
    b = run(alg, f, bounds, seed=7, max_iter=40)
    assert np.array_equal(a.x, b.x)
    assert a.cost == b.cost
    assert np.array_equal(a.history, b.history)
    assert a.evaluations == b.evaluations and a.iterations_to_best == b.iterations_to_best


@pytest.mark.parametrize("alg", ALGS)
def test_different_seeds_differ(alg):
    f, bounds, _ = RASTRIGIN
    a = run(alg, f, bounds, seed=1, max_iter=30)
    b = run(alg, f, bounds, seed=2, max_iter=30)
    assert not np.array_equal(a.x, b.x)
    assert not np.array_equal(a.history, b.history)


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("budget", [1, 49, 777, 1000])
def test_max_evaluations_exact(alg, budget):
    f, bounds, _ = SPHERE
    cost = Counting(f, bounds)
    res = run(alg, cost, bounds, seed=3, max_evaluations=budget)
    assert res.evaluations == budget == cost.rows
    assert res.message == "evaluation budget spent"
    assert len(res.history) == res.nit + 1
    assert res.history[-1] == res.cost == pytest.approx(float(f(res.x[None])[0]))


@pytest.mark.parametrize("alg", ALGS)
def test_evaluations_per_iteration(alg):
    """Unbinding budget: pop_size + nit x (documented count); whole populations per call."""
    f, bounds, _ = SPHERE
    cost = Counting(f, bounds)
    res = run(alg, cost, bounds, seed=0, max_iter=20)
    assert res.nit == 20 and res.message == "maximum number of iterations reached"
    assert res.evaluations == cost.rows == 50 + 20 * EVALS_PER_ITER[alg]
    assert cost.calls <= 2 * 21  # vectorised: at most two cost calls per iteration


@pytest.mark.parametrize("alg", ALGS)
def test_history(alg):
    f, bounds, _ = RASTRIGIN
    res = run(alg, f, bounds, seed=4, max_iter=60)
    h = res.history
    assert len(h) == res.nit + 1 == 61
    assert np.all(np.diff(h) <= 0)
    assert h[-1] == res.cost
    assert res.iterations_to_best == int(np.flatnonzero(h == res.cost)[0])
    assert float(f(res.x[None])[0]) == res.cost


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("which", ["linear", "sphere_outside"])
def test_bounds_respected(alg, which):
    """Optimum on a corner (linear) or outside the box: every evaluated point stays in."""
    bounds = [(-1.0, 2.0), (0.5, 3.0), (-4.0, -1.0)]
    if which == "linear":
        f = lambda X: X @ np.array([1.0, -2.0, 0.5])  # noqa: E731  min at (-1, 3, -4)
        corner = np.array([-1.0, 3.0, -4.0])
    else:
        f = lambda X: np.sum((X - np.array([5.0, -3.0, 0.0])) ** 2, axis=1)  # noqa: E731
        corner = np.array([2.0, 0.5, -1.0])
    cost = Counting(f, bounds)
    res = run(alg, cost, bounds, seed=5, max_iter=60)
    assert cost.out_of_bounds == 0
    assert np.all(np.abs(res.x - corner) < 0.05), res.x


@pytest.mark.parametrize("alg", ALGS)
def test_callback_can_stop(alg):
    f, bounds, _ = SPHERE
    seen = []

    def cb(it, x, c):
        seen.append((it, c))
        assert x.shape == (8,)
        return it >= 5

    res = run(alg, f, bounds, seed=0, callback=cb)
    assert res.nit == 5 and len(res.history) == 6
    assert res.message == "stopped by callback"
    assert [s[0] for s in seen] == [0, 1, 2, 3, 4, 5]
    assert seen[-1][1] == res.cost


@pytest.mark.parametrize("alg", ALGS)
def test_zero_iterations_and_bad_input(alg):
    f, bounds, _ = SPHERE
    res = run(alg, f, bounds, seed=0, max_iter=1)
    assert res.nit == 1 and res.evaluations == 50 + EVALS_PER_ITER[alg] and len(res.history) == 2
    with pytest.raises(InputError, match="max_iter"):
        run(alg, f, bounds, seed=0, max_iter=0)
    with pytest.raises(InputError, match="bounds"):
        run(alg, f, [(1.0, 0.0)])
    with pytest.raises(InputError, match="pop_size"):
        run(alg, f, bounds, pop_size=1)


@pytest.mark.parametrize("alg", ALGS)
def test_nan_and_inf_costs_never_win(alg):
    """A cost that is NaN / inf on half the box: the result is finite and from the other half."""
    bounds = [(-2.0, 2.0)] * 3

    def f(X):
        c = np.sum(X ** 2, axis=1) - 5.0  # negative costs too
        c[X[:, 0] < 0] = np.nan
        c[X[:, 1] < -1] = np.inf
        return c

    res = run(alg, f, bounds, seed=0, max_iter=40)
    assert np.isfinite(res.cost) and res.x[0] >= 0 and res.x[1] >= -1
    assert res.cost < -4.0


def test_minimize_dispatch():
    f, bounds, _ = SPHERE
    a = minimize(f, bounds, method="HGAMCPSO", seed=0, max_iter=10)
    b = get_optimizer("hgamcpso")(f, bounds, seed=0, max_iter=10)
    assert a.algorithm == "hgamcpso" and np.array_equal(a.history, b.history)


# ----------------------------------------------------------------------------- chaos
@pytest.mark.parametrize("z0", [0.75, 0.25, 0.5, 0.0, 1.0, 0.3])
def test_logistic_map_guard(z0):
    """From a fixed point or a preimage, Z stays in (0, 1), varied, never stuck."""
    lm = LogisticMap(np.random.default_rng(0), z0)
    z = np.array([lm.next() for _ in range(2000)])
    assert np.all((z > 0) & (z < 1))
    assert len(np.unique(z)) > 1990
    assert np.all(np.diff(z) != 0)
    # the arcsine invariant density: mean 1/2, variance 1/8
    assert abs(z.mean() - 0.5) < 0.05 and abs(z.var() - 0.125) < 0.02


def test_logistic_map_reseeds_on_collapse_and_cycles():
    lm = LogisticMap(np.random.default_rng(1), 0.3)
    lm.z = 0.5                       # -> 1 -> 0 would stick at 0
    z = lm.next()
    assert 0 < z < 1 and lm.reseeds == 1
    lm.z = 0.75                      # fixed point
    z = lm.next()
    assert z != 0.75 and lm.reseeds == 2
    lm2 = LogisticMap(np.random.default_rng(2), 0.3)
    lm2.z = 0.25                     # preimage: next is 0.75, then 0.75 again: caught
    vals = [lm2.next() for _ in range(5)]
    assert len(set(vals)) == 5 and lm2.reseeds == 1
    # a short cycle: with mu = 3.2 the map has an attracting 2-cycle, which floating
    # point reaches exactly; the window detects the repeats and re-seeds
    lm4 = LogisticMap(np.random.default_rng(4), 0.3, mu=3.2)
    vals = np.array([lm4.next() for _ in range(400)])
    assert lm4.reseeds >= 3
    assert all(len(set(vals[i:i + 16])) == 16 for i in range(len(vals) - 16))
    # a long chaotic run from a fresh seed seldom needs re-seeding
    lm3 = LogisticMap(np.random.default_rng(3))
    for _ in range(10000):
        lm3.next()
    assert lm3.reseeds < 10


def test_logistic_map_random_ablation():
    lm = LogisticMap(np.random.default_rng(0), mode="random")
    z = np.array([lm.next() for _ in range(20000)])
    assert np.all((z > 0) & (z < 1))
    assert abs(z.mean() - 0.5) < 0.01 and abs(z.var() - 0.125) < 0.005
    # iid: lag-1 correlation near 0 (the logistic map's is also 0, but z_{n+1} is a
    # function of z_n there; check that here it is not)
    assert abs(np.corrcoef(z[:-1], z[1:])[0, 1]) < 0.03
    zn1 = 4 * z[:-1] * (1 - z[:-1])
    assert np.mean(np.abs(zn1 - z[1:])) > 0.1
    with pytest.raises(ValueError):
        LogisticMap(np.random.default_rng(0), mode="tent")


@pytest.mark.parametrize("alg", ["mcpso", "hfamcpso", "hgamcpso"])
def test_chaos_options(alg):
    f, bounds, tol = SPHERE
    a = run(alg, f, bounds, seed=0, chaos="random")
    assert a.cost < tol
    b = run(alg, f, bounds, seed=0, chaos="logistic")
    assert not np.array_equal(a.history, b.history)
    c = run(alg, f, bounds, seed=0, z0=0.75)          # guarded bad start
    assert c.cost < tol
    with pytest.raises(ValueError):
        run(alg, f, bounds, seed=0, chaos="tent")


@pytest.mark.parametrize("alg", ["mcpso", "hgamcpso"])
def test_random_r_mode(alg):
    f, bounds, tol = SPHERE
    res = run(alg, f, bounds, seed=0, r_mode="random")
    assert res.cost < tol
    with pytest.raises(ValueError):
        run(alg, f, bounds, r_mode="sometimes")


def test_hfamcpso_fa_attraction_option():
    f, bounds, tol = SPHERE
    res = run("hfamcpso", f, bounds, seed=0, beta0=0.5)
    assert res.cost < 10 * tol


# ----------------------------------------------------------------------------- GA parts
def test_selection_probabilities_robust():
    p = selection_probabilities(np.array([3.0, -2.0, np.inf, 10.0, np.nan]), 8.0)
    assert np.all(np.isfinite(p)) and p.sum() == pytest.approx(1.0)
    assert p[2] == 0 and p[4] == 0 and p[1] > p[0] > p[3]
    assert p[1] / p[3] == pytest.approx(np.exp(8.0))
    assert np.allclose(selection_probabilities(np.full(4, 2.0), 8.0), 0.25)
    assert np.allclose(selection_probabilities(np.full(4, np.inf), 8.0), 0.25)
    # nonnegative costs with minimum 0: exactly Eq 17 normalised by sum(cost_rel)
    c = np.array([0.0, 1.0, 2.0, 4.0])
    eq17 = np.exp(-8.0 * c / c.max())
    assert np.allclose(selection_probabilities(c, 8.0), eq17 / eq17.sum())


def test_roulette_frequencies():
    probs = np.array([0.5, 0.3, 0.2, 0.0])
    idx = roulette(np.random.default_rng(0), probs, 100000)
    freq = np.bincount(idx, minlength=4) / idx.size
    assert np.allclose(freq, probs, atol=0.01) and freq[3] == 0


def test_gaussian_mutation_gene_count():
    x = np.zeros((200, 10))
    m = gaussian_mutation(np.random.default_rng(0), x, np.ones(10), 0.25)
    assert np.all(np.count_nonzero(m, axis=1) == 3)  # ceil(0.25 * 10)


# ----------------------------------------------------------------------------- scipy compatibility
def test_result_is_a_scipy_optimize_result_with_the_old_names():
    from scipy.optimize import OptimizeResult

    f, bounds, _ = SPHERE
    res = minimize(f, bounds, method="pso", seed=0, max_iter=30)
    assert isinstance(res, OptimizeResult)
    assert res.fun == res.cost == res["fun"] == float(f(res.x[None])[0])
    assert res.nfev == res.evaluations == 50 * 31
    assert res.nit == 30 and res.success and res.status == 0
    assert res.message == "maximum number of iterations reached"
    budget = minimize(f, bounds, method="pso", seed=0, max_evaluations=120)
    assert budget.status == 1 and budget.success and budget.nfev == 120


def test_bounds_object_and_args_give_the_same_run():
    from scipy.optimize import Bounds

    lo, hi = np.full(3, -5.0), np.full(3, 10.0)
    shifted = lambda X, c, scale: scale * np.sum((X - c) ** 2, axis=1)  # noqa: E731
    a = minimize(shifted, Bounds(lo, hi), method="ga", seed=3, max_iter=20, args=(2.0, 1.0))
    b = minimize(lambda X: np.sum((X - 2.0) ** 2, axis=1), list(zip(lo, hi)), method="ga", seed=3, max_iter=20)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun
    assert np.all(np.abs(a.x - 2.0) < 0.5)  # the extra arguments reached the cost
    scalar = minimize(shifted, Bounds(-5.0, [10.0, 10.0, 10.0]), method="ga", seed=3, max_iter=20, args=(2.0, 1.0))
    assert np.array_equal(scalar.x, a.x)


@pytest.mark.parametrize("stop", ["true", "stopiteration"])
def test_scipy_callback_form(stop):
    f, bounds, _ = SPHERE
    seen = []

    def callback(intermediate_result):
        seen.append((intermediate_result.nit, intermediate_result.fun, intermediate_result.x.copy()))
        if intermediate_result.nit >= 4:
            if stop == "true":
                return True
            raise StopIteration

    res = minimize(f, bounds, method="mcpso", seed=0, callback=callback)
    assert [s[0] for s in seen] == [0, 1, 2, 3, 4]
    assert res.nit == 4 and res.status == 99 and not res.success
    assert seen[-1][1] == res.fun and np.array_equal(seen[-1][2], res.x)
    assert [s[1] for s in seen] == list(res.history)


def test_old_callback_form_still_gets_three_arguments():
    f, bounds, _ = SPHERE
    got = []
    minimize(f, bounds, method="fa", seed=0, max_iter=3, callback=lambda it, x, c: got.append((it, x.shape, c)))
    assert [g[0] for g in got] == [0, 1, 2, 3] and got[0][1] == (8,)


@pytest.mark.parametrize("kwargs, field", [
    (dict(method="sa"), "method"), (dict(pop_size=1), "pop_size"), (dict(pop_size=10.0), "pop_size"),
    (dict(max_iter=0), "max_iter"), (dict(seed=-1), "seed"), (dict(seed=1.5), "seed"),
    (dict(bounds=[(0.0, np.inf)]), "bounds"), (dict(bounds=[(1.0, 1.0)]), "bounds"),
    (dict(max_evaluations=0), "max_evaluations"), (dict(w_maxx=0.9, method="pso"), "w_maxx"),
])
def test_minimize_validates_its_arguments(kwargs, field):
    f, bounds, _ = SPHERE
    kw = {"bounds": bounds, **kwargs}
    with pytest.raises(InputError, match=field):
        minimize(f, kw.pop("bounds"), **kw)


def test_seed_may_be_a_generator():
    f, bounds, _ = SPHERE
    a = minimize(f, bounds, method="pso", seed=np.random.default_rng(7), max_iter=5)
    b = minimize(f, bounds, method="pso", seed=np.random.default_rng(7), max_iter=5)
    assert np.array_equal(a.x, b.x)


def test_readme_signature_gives_the_code_defaults():
    import ast
    import inspect
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    m = re.search(r"`minimize\((cost, bounds,.*?)\)`", readme, re.S)
    assert m, "the README shows minimize's signature"
    call = ast.parse(f"f({m.group(1).replace('**options', '**o')})").body[0].value
    documented = {k.arg: ast.literal_eval(k.value) for k in call.keywords if k.arg}
    params = inspect.signature(minimize).parameters
    code = {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}
    assert documented == code


def test_hgamcpso_one_call_order():
    """sequential=False: one cost call per iteration, the same evaluations, still optimises."""
    f, bounds, tol = SPHERE
    calls = {}
    for seq in (True, False):
        c = Counting(f, bounds)
        res = run("hgamcpso", c, bounds, seed=0, max_iter=30, sequential=seq)
        calls[seq] = c.calls
        assert res.evaluations == 50 + 30 * EVALS_PER_ITER["hgamcpso"] and c.out_of_bounds == 0
    assert calls[True] == 1 + 2 * 30 and calls[False] == 1 + 30
    assert run("hgamcpso", f, bounds, seed=0, sequential=False).cost < tol
