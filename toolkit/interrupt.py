"""Ctrl-C at a solve boundary: IPOPT (through CasADi) must not swallow an interrupt.

CasADi polls Python's signals during an IPOPT solve; a KeyboardInterrupt raised there is
caught by CasADi/IPOPT and turned into a return status (``NonIpopt_Exception_Thrown``,
``User_Requested_Stop``), and the caller, which accepts a failed solve and carries on
with the last iterate, would run on. Wrap every ``nlpsol`` / ``Opti.solve`` call in
:func:`solve_boundary`: a SIGINT during the solve is remembered, still aborts the solve
(the handler raises, as Python's default one does), and KeyboardInterrupt is raised
again when the solve returns, whatever the solver made of it.

Usage::

    with solve_boundary():
        try:
            opti.solve()
        except RuntimeError:
            pass  # a failed solve is reported by its status
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

__all__ = ["solve_boundary", "INTERRUPT_STATUSES"]

#: IPOPT return statuses that an interrupt can produce.
INTERRUPT_STATUSES = ("User_Requested_Stop",)


@contextmanager
def solve_boundary():
    """Run a solver call; raise KeyboardInterrupt after it if SIGINT arrived during it.

    Outside the main thread (where signal handlers cannot be set) or when SIGINT is
    ignored, it does nothing.
    """
    previous = signal.getsignal(signal.SIGINT) if threading.current_thread() is threading.main_thread() else None
    if previous is None or previous is signal.SIG_IGN:
        yield
        return
    hit = []

    def on_sigint(signum, frame):
        hit.append(signum)
        raise KeyboardInterrupt  # stops the solve at CasADi's next signal poll

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    except KeyboardInterrupt:
        hit.append(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)
    if hit:
        raise KeyboardInterrupt
