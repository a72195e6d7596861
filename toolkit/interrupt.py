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

import _thread
import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["solve_boundary", "interrupts_not_lost", "INTERRUPT_STATUSES"]

#: how long after a lost interrupt it is sent again (s): sent at once it would be raised
#: inside the hook that sends it, and lost again
RESEND_DELAY_S = 0.005

#: the last KeyboardInterrupt that solve_boundary's handler raised: it raises one again after
#: the solve, so interrupts_not_lost must not send this one again if it is lost
_RECORDED: list = [None]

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
        _RECORDED[0] = exc = KeyboardInterrupt()  # raised again after the solve even if lost
        raise exc  # stops the solve at CasADi's next signal poll

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    except KeyboardInterrupt:
        hit.append(signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)
        _RECORDED[0] = None  # its traceback holds the solve's frames
    if hit:
        raise KeyboardInterrupt


@contextmanager
def interrupts_not_lost(signals=None):
    """Re-deliver an interrupt that Python would lose.

    Python's signal handler raises in whatever code the main thread runs at that moment. If
    that is a callback run during garbage collection (a weakref's or a ``__del__``), the
    exception cannot propagate: Python prints "Exception ignored in ..." and the program runs
    on. Inside this context such an exception of a class in ``signals`` (default
    ``{KeyboardInterrupt: SIGINT}``; a subclass matches) is not printed; its signal is sent
    to the main thread again (``_thread.interrupt_main``, from a timer thread
    ``RESEND_DELAY_S`` later), so that the handler raises anew, in code where the exception
    propagates. Other unraisable exceptions go to the previous hook.

    Nothing is sent after the context has ended (a process that goes on, e.g. a notebook,
    must not be interrupted later): an interrupt still waiting then is raised at the
    context's end, unless an exception of one of these classes already leaves it (the
    interrupt was delivered and is not delivered twice). An interrupt that
    :func:`solve_boundary` recorded is not sent again: it raises it after the solve.
    """
    signals = {KeyboardInterrupt: signal.SIGINT} if signals is None else dict(signals)
    previous = sys.unraisablehook
    lock = threading.Lock()
    waiting: list[type] = []  # classes lost and not yet sent again
    open_ = [True]

    def resend(cls, signum):
        with lock:
            if not open_[0] or cls not in waiting:
                return
            waiting.remove(cls)
        _thread.interrupt_main(signum)

    def hook(unraisable):
        exc_type = unraisable.exc_type
        if unraisable.exc_value is not None and unraisable.exc_value is _RECORDED[0]:
            return  # solve_boundary recorded it: raised after the solve
        for cls, signum in signals.items():
            if exc_type is not None and issubclass(exc_type, cls):
                with lock:
                    waiting.append(cls)
                _send_later(resend, cls, signum)
                return
        previous(unraisable)

    sys.unraisablehook = hook
    stopping = False
    try:
        yield
    except tuple(signals):  # the interrupt reached the code: do not send it again
        stopping = True
        raise
    finally:
        sys.unraisablehook = previous
        with lock:
            open_[0] = False
            late = None if stopping or not waiting else waiting[0]
            waiting.clear()
        if late is not None:  # not sent yet: raised here (over any other exception leaving)
            raise late()


def _send_later(resend, cls, signum: int) -> None:
    """Call ``resend(cls, signum)`` ``RESEND_DELAY_S`` from now, from a timer thread (if the
    signal lands in a garbage-collection callback again, the hook sends it once more)."""
    timer = threading.Timer(RESEND_DELAY_S, resend, args=(cls, signum))
    timer.daemon = True
    try:
        timer.start()
    except KeyboardInterrupt:  # another Ctrl-C while starting it (lost in the hook): if the
        pass  # timer did not start, the interrupt is still waiting, raised at the context's end
