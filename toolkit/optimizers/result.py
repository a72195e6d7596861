"""The optimizers' result: a :class:`scipy.optimize.OptimizeResult` with this toolkit's extras.

Kept apart from :mod:`.base` so that importing the algorithm table
(:data:`toolkit.optimizers.ALGORITHMS`, used by the CLI at start-up) does not load
``scipy.optimize`` (about 0.5 s); the algorithms import it when they run.
"""
from __future__ import annotations

from scipy.optimize import OptimizeResult as _ScipyResult

__all__ = ["OptimizeResult", "STATUS_MESSAGES"]

#: status -> message. 0 and 1 are the normal ends of a population run (its budget);
#: 99 mirrors scipy.optimize.minimize's "stopped by the callback".
STATUS_MESSAGES = {
    0: "maximum number of iterations reached",
    1: "evaluation budget spent",
    2: "no finite cost was found",
    99: "stopped by callback",
}


class OptimizeResult(_ScipyResult):
    """Outcome of one optimizer run, a ``scipy.optimize.OptimizeResult`` (a dict with
    attribute access).

    scipy's fields: ``x`` best point found, (d,); ``fun`` its cost; ``nfev`` cost
    evaluations spent (rows passed to the cost); ``nit`` iterations completed;
    ``success`` True when the run ended by its budget (iterations or evaluations)
    with a finite best cost; ``status`` (see :data:`STATUS_MESSAGES`); ``message``.

    Extras: ``cost`` (= ``fun``) and ``evaluations`` (= ``nfev``), kept from the
    earlier result class; ``history`` best cost after each iteration (index 0 is
    the initial population), (nit + 1,); ``iterations_to_best`` first iteration
    whose best equals the final best; ``algorithm``; ``seed``; ``wall_time_s``
    wall-clock seconds.
    """
