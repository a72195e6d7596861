"""Population optimizers with one shared signature (see :mod:`.base`).

``minimize(cost, bounds, method="hgamcpso", ...)`` dispatches by name, like
``scipy.optimize.minimize``; each algorithm is also importable on its own. The
result is a :class:`scipy.optimize.OptimizeResult` (see :mod:`.result`).
"""
from __future__ import annotations

from importlib import import_module

from ..errors import InputError

__all__ = ["ALGORITHMS", "OptimizeResult", "get_optimizer", "minimize", "algorithm_settings"]

#: algorithm name -> (module, function). Import is lazy so a CLI run loads one.
ALGORITHMS = {
    "fa": ("fa", "minimize_fa"),
    "ga": ("ga", "minimize_ga"),
    "pso": ("pso", "minimize_pso"),
    "mcpso": ("mcpso", "minimize_mcpso"),
    "hfamcpso": ("hfamcpso", "minimize_hfamcpso"),
    "hgamcpso": ("hgamcpso", "minimize_hgamcpso"),
}

#: parameters of the shared signature; the rest of an algorithm's keywords are its settings
SHARED_PARAMETERS = ("cost", "bounds", "pop_size", "max_iter", "seed", "callback", "max_evaluations", "init")


def __getattr__(name: str):
    if name == "OptimizeResult":  # lazy: scipy.optimize costs ~0.5 s at CLI start-up
        from .result import OptimizeResult

        return OptimizeResult
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def get_optimizer(method: str, *, argument: str = "algorithm"):
    """The ``minimize_xxx`` function of algorithm ``method`` (case-insensitive);
    an unknown name raises :class:`InputError` naming ``argument``."""
    key = method.lower() if isinstance(method, str) else None
    if key not in ALGORITHMS:
        raise InputError(f"{argument}: unknown {method!r} (choose from {', '.join(ALGORITHMS)})")
    module, func = ALGORITHMS[key]
    return getattr(import_module(f"{__name__}.{module}"), func)


def algorithm_settings(method: str, **overrides) -> dict:
    """Every setting of algorithm ``method`` that the shared signature does not name:
    its defaults, updated by ``overrides`` (for provenance records).

    Raises :class:`InputError` naming an override the algorithm does not take.
    """
    from ..provenance import keyword_defaults

    settings = keyword_defaults(get_optimizer(method), SHARED_PARAMETERS)
    for k in overrides:
        if k not in settings:
            raise InputError(f"{k}: not a setting of {method.lower()} (settings: {', '.join(settings)})")
    settings.update(overrides)
    return settings


def minimize(cost, bounds, *, method: str = "hgamcpso", args: tuple = (), pop_size: int = 50,
             max_iter: int = 100, seed=None, callback=None, max_evaluations: int | None = None,
             init=None, **options):
    """Minimise ``cost`` (population -> costs) over ``bounds`` with ``method``.

    Parameters
    ----------
    cost : callable ``cost(X, *args) -> (P,)`` for a population X of shape (P, d).
    bounds : d (low, high) pairs or a ``scipy.optimize.Bounds``; finite, low < high.
    method : one of :data:`ALGORITHMS` (case-insensitive); default "hgamcpso".
    args : extra positional arguments passed to ``cost`` after X (as scipy's ``args``).
    pop_size : population size, an integer >= 2 (default 50).
    max_iter : iterations, an integer >= 1 (default 100).
    seed : None (fresh entropy), an integer >= 0 or a ``numpy.random.Generator``;
        the same integer gives the same run, bit for bit. Default None.
    callback : scipy's ``callback(intermediate_result)`` or the toolkit's
        ``callback(iteration, best_x, best_cost)``; True or StopIteration stops the run.
    max_evaluations : cap on cost evaluations (rows), None for no cap (default).
    init : initial population (None, an array or a callable), see :mod:`.base`.
    options : the algorithm's own settings (see each ``minimize_xxx``).

    Raises :class:`toolkit.InputError` naming the first bad argument.
    """
    from .base import as_bounds, check_common, check_seed

    opt = get_optimizer(method, argument="method")
    check_common(pop_size, max_iter)
    check_seed(seed)
    lo, hi = as_bounds(bounds)
    if not callable(cost):
        raise InputError("cost: must be callable, cost(X, *args) -> costs")
    if callback is not None and not callable(callback):
        raise InputError("callback: must be callable or None")
    if not isinstance(args, tuple):
        args = (args,)  # scipy's rule: a lone extra argument
    algorithm_settings(method, **options)  # names an unknown setting
    f = (lambda X: cost(X, *args)) if args else cost
    return opt(f, list(zip(lo.tolist(), hi.tolist())), pop_size=pop_size, max_iter=max_iter, seed=seed,
               callback=callback, max_evaluations=max_evaluations, init=init, **options)
