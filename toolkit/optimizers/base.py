"""The shared optimizer signature and result, like ``scipy.optimize``.

Every algorithm is a function::

    minimize_xxx(cost, bounds, *, pop_size=50, max_iter=100, seed=None,
                 callback=None, max_evaluations=None, init=None, **options) -> OptimizeResult

``cost`` takes a whole population, an array of shape (P, d), and returns (P,)
costs: algorithms never call it per particle. ``bounds`` is a sequence of d
(low, high) pairs or a :class:`scipy.optimize.Bounds`. pop_size >= 2 and
max_iter >= 1 are integers. Runs are repeatable: the same seed gives the same
result, bit for bit (all randomness comes from one ``numpy.random.Generator``).
:func:`toolkit.optimizers.minimize` adds scipy's ``args=`` and checks every
argument up front.

``init`` sets the initial population, as ``scipy.optimize.differential_evolution``
does: None (uniform in the bounds), an array (pop_size, d), or a callable
``init(rng, pop_size) -> (pop_size, d)`` drawing from the run's own generator (so
the seed still fixes the run). Points are clipped to the bounds.

``callback`` is called after the initial population (iteration 0) and after every
iteration, in one of two forms, told apart by its signature as scipy does: a
callable whose only parameter is named ``intermediate_result`` gets an
:class:`OptimizeResult` with ``x``, ``fun``, ``nit`` and ``nfev`` (scipy's form);
any other gets ``callback(iteration, best_x, best_cost)`` (the toolkit's original
form). Returning True, or raising ``StopIteration``, stops the run (``status`` 99).

The result is a :class:`scipy.optimize.OptimizeResult` (see :mod:`.result`).

``max_evaluations`` caps the number of cost evaluations (rows passed to ``cost``)
so that algorithms that evaluate more per iteration can be compared at an equal
budget; the run stops as soon as it is spent, mid-iteration if need be.
"""
from __future__ import annotations

import inspect
import time
from typing import Callable

import numpy as np

from ..errors import InputError
from .result import STATUS_MESSAGES, OptimizeResult

__all__ = ["OptimizeResult", "Tracker", "BudgetExhausted", "as_bounds", "initial_population", "initial_swarm",
           "run_optimizer", "check_common", "check_seed", "is_scipy_callback"]

CostFunction = Callable[[np.ndarray], np.ndarray]
Callback = Callable[[int, np.ndarray, float], bool | None]


class BudgetExhausted(Exception):
    """Raised inside a run when ``max_evaluations`` is spent."""


def as_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) arrays of shape (d,) from (low, high) pairs or a ``scipy.optimize.Bounds``.

    A ``Bounds`` (anything with ``lb`` and ``ub``) may give scalars, broadcast to
    the other's length as scipy does. Raises :class:`InputError` unless every pair
    is finite with low < high.
    """
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):
        try:
            lo, hi = np.broadcast_arrays(np.asarray(bounds.lb, dtype=float), np.asarray(bounds.ub, dtype=float))
        except (TypeError, ValueError):
            raise InputError("bounds: lb and ub must be numbers or arrays of one length") from None
        b = np.stack([np.atleast_1d(lo), np.atleast_1d(hi)], axis=1)
    else:
        try:
            b = np.asarray(bounds, dtype=float)
        except (TypeError, ValueError):
            raise InputError("bounds: expected a sequence of (low, high) pairs or a scipy.optimize.Bounds") from None
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
        raise InputError("bounds: expected a sequence of (low, high) pairs or a scipy.optimize.Bounds")
    if not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise InputError("bounds: every pair must be finite with low < high")
    return b[:, 0].copy(), b[:, 1].copy()


def is_scipy_callback(callback) -> bool:
    """True when ``callback`` takes scipy's form: one parameter named ``intermediate_result``
    (the test ``scipy.optimize.minimize`` applies)."""
    try:
        return set(inspect.signature(callback).parameters) == {"intermediate_result"}
    except (TypeError, ValueError):  # builtins without a signature: the old form
        return False


def initial_population(init, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray,
                       pop_size: int) -> np.ndarray:
    """The first population (pop_size, d): see ``init`` in the module docstring."""
    if init is None:
        return rng.uniform(lo, hi, size=(pop_size, lo.size))
    x = np.array(init(rng, pop_size) if callable(init) else init, dtype=float)
    if x.shape != (pop_size, lo.size):
        raise InputError(f"init: expected shape ({pop_size}, {lo.size}), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InputError("init: must be finite")
    return np.clip(x, lo, hi)


def initial_swarm(t: "Tracker", init, rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, pop_size: int):
    """The first swarm, evaluated: (x, v = 0, f, pbest, pbest_f)."""
    x = initial_population(init, rng, lo, hi, pop_size)
    f = t.evaluate(x)
    return x, np.zeros_like(x), f, x.copy(), f.copy()


class Tracker:
    """Counts evaluations, keeps the best point and the per-iteration history.

    Algorithms call :meth:`evaluate` for every population they score and
    :meth:`end_iteration` once per iteration.
    """

    def __init__(self, cost: CostFunction, max_evaluations: int | None, callback: Callback | None):
        self._cost = cost
        self.max_evaluations = max_evaluations
        self.callback = callback
        self.evaluations = 0
        self.best_x: np.ndarray | None = None
        self.best_cost = np.inf
        self.history: list[float] = []
        self.iteration = 0
        self.iterations_to_best = 0
        self.stopped_by_callback = False
        self._scipy_form = callback is not None and is_scipy_callback(callback)

    def evaluate(self, X: np.ndarray) -> np.ndarray:
        """Costs of the population X (P, d); updates the best. May raise BudgetExhausted."""
        X = np.asarray(X, dtype=float)
        n = len(X)
        truncated = False
        if self.max_evaluations is not None:
            room = self.max_evaluations - self.evaluations
            if room <= 0:
                raise BudgetExhausted
            if n > room:
                X, n, truncated = X[:room], room, True
        f = np.asarray(self._cost(X), dtype=float).reshape(n)
        f = np.where(np.isnan(f), np.inf, f)  # a NaN must never win a comparison
        self.evaluations += n
        k = int(f.argmin())
        if f[k] < self.best_cost or self.best_x is None:
            self.best_cost = float(f[k])
            self.best_x = X[k].copy()
            self.iterations_to_best = self.iteration
        if truncated or (self.max_evaluations is not None and self.evaluations >= self.max_evaluations):
            raise BudgetExhausted
        return f

    def end_iteration(self) -> bool:
        """Record the history; returns True if the callback asks to stop (True or StopIteration)."""
        self.history.append(self.best_cost)
        stop = False
        if self.callback is not None:
            try:
                stop = bool(self._call_back())
            except StopIteration:
                stop = True
            self.stopped_by_callback = stop
        self.iteration += 1
        return stop

    def _call_back(self):
        if self._scipy_form:
            return self.callback(intermediate_result=OptimizeResult(
                x=self.best_x.copy(), fun=self.best_cost, nit=self.iteration, nfev=self.evaluations))
        return self.callback(self.iteration, self.best_x.copy(), self.best_cost)


def run_optimizer(name: str, body: Callable[[Tracker], None], cost: CostFunction, *,
                  seed: int | None, max_evaluations: int | None, callback: Callback | None) -> OptimizeResult:
    """Run ``body(tracker)`` and package the result; handles the evaluation budget.

    ``body`` evaluates the initial population, calls ``tracker.end_iteration()``
    (iteration 0), then loops over iterations calling it again after each.
    """
    if max_evaluations is not None and (not _is_int(max_evaluations) or max_evaluations < 1):
        raise InputError(f"max_evaluations: must be None or an integer >= 1, got {max_evaluations!r}")
    tracker = Tracker(cost, max_evaluations, callback)
    t0 = time.perf_counter()
    status = 0
    try:
        body(tracker)
    except BudgetExhausted:
        status = 1
        if len(tracker.history) <= tracker.iteration:
            tracker.history.append(tracker.best_cost)
    if tracker.stopped_by_callback:
        status = 99
    elif not np.isfinite(tracker.best_cost):
        status = 2
    wall = time.perf_counter() - t0
    nit = len(tracker.history) - 1
    return OptimizeResult(
        x=tracker.best_x, fun=tracker.best_cost, nfev=tracker.evaluations, nit=nit,
        success=status in (0, 1), status=status, message=STATUS_MESSAGES[status],
        cost=tracker.best_cost, evaluations=tracker.evaluations, history=np.asarray(tracker.history),
        iterations_to_best=tracker.iterations_to_best, algorithm=name, seed=seed, wall_time_s=wall,
    )


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def check_common(pop_size: int, max_iter: int) -> None:
    """pop_size >= 2 and max_iter >= 1, integers; raises :class:`InputError` naming the argument."""
    if not _is_int(pop_size) or pop_size < 2:
        raise InputError(f"pop_size: must be an integer >= 2, got {pop_size!r}")
    if not _is_int(max_iter) or max_iter < 1:
        raise InputError(f"max_iter: must be an integer >= 1, got {max_iter!r}")


def check_seed(seed) -> None:
    """seed: None, a non-negative integer or a ``numpy.random.Generator``."""
    if seed is None or isinstance(seed, np.random.Generator):
        return
    if not _is_int(seed) or seed < 0:
        raise InputError(f"seed: must be None, an integer >= 0 or a numpy.random.Generator, got {seed!r}")
