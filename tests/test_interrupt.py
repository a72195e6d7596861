"""Ctrl-C during an IPOPT solve stops the command: exit 130, no output written (issue 10, H2)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from toolkit.generate import random_scenario
from toolkit.interrupt import INTERRUPT_STATUSES, solve_boundary
from toolkit.scenario import save_scenario

ROOT = Path(__file__).resolve().parent.parent


def test_solve_boundary_reraises_a_swallowed_interrupt():
    """A SIGINT whose KeyboardInterrupt the solver catches is raised again at the boundary."""
    def swallowing_solver():
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)  # the handler runs here and raises
        except KeyboardInterrupt:
            return "NonIpopt_Exception_Thrown"  # what CasADi makes of it
        return "Solve_Succeeded"

    with pytest.raises(KeyboardInterrupt):
        with solve_boundary():
            swallowing_solver()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_solve_boundary_is_transparent_without_interrupt():
    with solve_boundary():
        x = 1 + 1
    assert x == 2 and signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.fixture(scope="module")
def big_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("int")
    sc = random_scenario(3, 500, bounds_m=(0, 40, 0, 40), start_m=(0.5, 0.5), goal_m=(39.5, 39.5),
                         radius_range_m=(0.2, 0.6))
    save_scenario(sc, d / "big.json")
    return d / "big.json"


def test_ctrl_c_during_refine_exits_130_and_writes_nothing(big_scene, tmp_path):
    """SIGINT inside a refinement's IPOPT solve, timed on the solve's own debug log line (not
    on a fixed delay, which a loaded machine shifts): exit 130 and no output. A signal that
    arrives after the run ended is a miss (a normal IPOPT status); a swallowed one would
    show as an interrupt status and exit 0."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    landed = 0
    for delay in (0.0, 0.02, 0.05, 0.1):
        out = tmp_path / f"r{delay}.json"
        p = subprocess.Popen([sys.executable, "-m", "toolkit.cli", "-v", "plan", str(big_scene), "--refine",
                              "--iters", "5", "--pop", "10", "--out", str(out)], cwd=tmp_path, env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        err_lines = []
        for line in p.stderr:  # wait for the first IPOPT solve to begin
            err_lines.append(line)
            if "refinement: IPOPT solve" in line:
                break
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        stdout, rest = p.communicate(timeout=120)
        err = "".join(err_lines) + rest
        assert "Traceback" not in err
        assert not list(tmp_path.glob(".*.tmp"))
        if p.returncode != 130:  # finished before the signal: never with an interrupt status
            assert not any(s in stdout for s in (*INTERRUPT_STATUSES, "NonIpopt_Exception_Thrown")), stdout
            continue
        assert not out.exists()
        landed += 1
    assert landed >= 1  # at least one signal, sent while a solve was under way, stopped the command


def test_ctrl_c_anywhere_in_the_demo_is_never_swallowed(tmp_path):
    """SIGINT at several moments of the demo (planning, refinement, profiles, the avoidance
    runs' NLPs): exit 130 each time it lands; a run that ends first must show no interrupt
    that a solver swallowed (CasADi's KeyboardInterruptException warning)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    landed = 0
    for delay in (1.5, 2.5, 3.5, 4.5):
        out = tmp_path / f"demo{delay}"
        p = subprocess.Popen([sys.executable, "-m", "toolkit", "demo", "--out", str(out)], cwd=tmp_path, env=env,
                             text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=180)
        assert "Traceback" not in err
        assert not list(out.glob(".*.tmp")) if out.exists() else True
        if p.returncode == 130:
            landed += 1
        else:
            assert "KeyboardInterrupt" not in err, err[-500:]
    assert landed >= 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_an_interrupt_lost_in_a_gc_callback_is_delivered_again():
    """Ctrl-C landing in a ``__del__`` (or a weakref callback during garbage collection) is
    an exception Python cannot propagate: it prints "Exception ignored" and runs on. Inside
    ``interrupts_not_lost`` the interrupt is sent again and raised in the code after it."""
    from toolkit.interrupt import interrupts_not_lost

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        obj = _loses(KeyboardInterrupt)
        del obj  # outside the context: lost (pytest's hook reports it), and nothing arrives
        assert not _late_interrupt()
        with pytest.raises(KeyboardInterrupt):
            with interrupts_not_lost():
                obj = _loses(KeyboardInterrupt)
                del obj
                for _ in range(1000):  # the re-sent signal is handled between bytecodes
                    time.sleep(0.001)
    finally:
        signal.signal(signal.SIGINT, old)


def _loses(exc_type):
    """An object whose finalizer raises ``exc_type`` (what a signal handler does if its signal
    lands there): the exception is lost."""
    class LosesIt:
        def __del__(self):
            raise exc_type()

    return LosesIt()


def _late_interrupt(wait_s: float = 0.05) -> bool:
    """Whether a KeyboardInterrupt arrives within ``wait_s`` (a timer thread firing late)."""
    try:
        for _ in range(int(wait_s / 0.001)):
            time.sleep(0.001)
    except KeyboardInterrupt:
        return True
    return False


def test_an_interrupt_lost_at_the_end_of_the_context_is_raised_there_not_later():
    """Lost just before the context ends (no time for the re-send): raised at its end, and
    nothing arrives after it (a notebook calling cli.main goes on)."""
    from toolkit.interrupt import interrupts_not_lost

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with interrupts_not_lost():
                obj = _loses(KeyboardInterrupt)
                del obj
        assert not _late_interrupt()
    finally:
        signal.signal(signal.SIGINT, old)


def test_an_interrupt_solve_boundary_recorded_is_delivered_once():
    """SIGINT handled inside a finalizer during a solve: solve_boundary has recorded it and
    raises it after the solve; it is not sent a second time."""
    from toolkit.interrupt import interrupts_not_lost, solve_boundary

    class LandsHere:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)  # the handler runs inside this finalizer
            for _ in range(100):
                pass

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with interrupts_not_lost():
            with pytest.raises(KeyboardInterrupt):
                with solve_boundary():
                    obj = LandsHere()
                    del obj
            assert not _late_interrupt()
    finally:
        signal.signal(signal.SIGINT, old)


def test_a_sigterm_lost_at_the_end_of_a_command_exits_143(monkeypatch):
    import toolkit.cli as cli

    def run(parser, argv):
        obj = _loses(cli._Terminated)
        del obj
        return 0

    monkeypatch.setattr(cli, "_run", run)
    assert cli.main(["plan", "x"]) == 143
    assert not _late_interrupt()
