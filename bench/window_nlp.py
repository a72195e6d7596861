"""Solve time of the avoidance controller's window NLP (issue: the avoidance controller,
"median decision < 20 ms"), per solver, on the NLP instances the controller really solves.

1. Runs ``--encounters`` seeded encounters of the study (strategy auto, no decision budget:
   deterministic) and records every window-NLP solve's arguments (initial point, parameters,
   initial multipliers): triggers, evasive manoeuvres, returns and improvements.
2. Solves each recorded instance, round robin, ``--repeat`` times with:
   - ``opti``: IPOPT through :class:`casadi.Opti` (set_value / set_initial / solve_limited),
     the controller's path before it called the solver directly;
   - ``direct``: the same IPOPT solver Function called directly (``DirectNLP``, the
     controller's path now);
   - ``fatrop``: the same problem written stage by stage (state x, y, theta, the rejoin
     index and the two last commands; control the two wheel commands and the slacks) for
     CasADi's structure-exploiting solver fatrop (``structure_detection="auto"``,
     default options: fatrop has neither IPOPT's warm-start options nor an iteration
     callback, so it could not stop at a decision deadline).
   Prints the median time per solve, the iterations, the time per iteration, the ratio to
   ``direct``, and how many instances end with every obstacle slack at zero (the
   controller's "keeps N" test) and an objective no worse than ``direct``'s.
   Also, the converse check: the Opti form's constraints at fatrop's converged answers
   (the objective and constraints of the stage-wise form at IPOPT's answers alone cannot
   reveal a constraint that is missing or looser there).
3. IPOPT's time per iteration against the window's length (8, 4, 2 s; one obstacle), on
   the throw-away problem each NLP solves when prepared (measured before the recording, which
   would leave its last instance in the cached 8 s NLP): its iterations and fastest solve
   too, since with a few iterations the per-solve costs weigh in the ratio.

``--nlp-window``: the controller's NLP window in the recorded runs (default its own, 8 s):
the solves it really makes with a shorter window (other instances: the runs differ).

Run: python bench/window_nlp.py [--encounters 10] [--repeat 3] [--nlp-window 4]
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from toolkit import DirectNLP, ReplanNLP, bspline2, load_scenario, run_encounters  # noqa: E402

SCENES = tuple(str(ROOT / "data" / n) for n in ("paper_experiment1.json", "sparse_3.json", "cluttered_28.json"))
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def record(n_encounters: int, nlp_window_s: float | None = None) -> list[tuple]:
    """(ReplanNLP, x0, p, lam_g0) of every window-NLP solve in the first encounters, the
    controller's NLP window ``nlp_window_s`` (s; None: its default)."""
    seen, owner = [], []
    solve_nlp, solve_direct = ReplanNLP.solve, DirectNLP.solve

    def outer(self, *args, **kw):
        owner.append(self)
        try:
            return solve_nlp(self, *args, **kw)
        finally:
            owner.pop()

    def inner(self):
        if owner:  # not the throw-away solve of prepare()
            seen.append((owner[-1], self.x0.copy(), self.p.copy(), self.lam_g0.copy()))
        return solve_direct(self)

    ReplanNLP.solve, DirectNLP.solve = outer, inner
    try:  # in this process (workers=1), so that the solves are seen
        window = {} if nlp_window_s is None else {"nlp_window_s": nlp_window_s}
        run_encounters(n_encounters, SCENES, seed=0, strategies=("auto",), workers=1, **window)
    finally:
        ReplanNLP.solve, DirectNLP.solve = solve_nlp, solve_direct
    return seen


def split(nlp, vec, index):
    """The named arrays of a stacked vector (column-major, in each symbol's shape)."""
    out = {}
    for name, sym in {**nlp.variables, **nlp.parameters}.items():
        if name in index:
            idx = index[name] if name in nlp.parameters else index[name][0]
            out[name] = vec[idx].reshape(sym.shape, order="F")
    return out


class OptiPath:
    """The instance solved through Opti (the same problem and options)."""

    def __init__(self, nlp):
        opts = dict(nlp.options)
        ipopt = opts.pop("ipopt")
        self.nlp = nlp
        nlp.opti.solver("ipopt", opts, ipopt)

    def solve(self, x0, p, lam_g0):
        nlp, opti = self.nlp, self.nlp.opti
        for name, value in split(nlp, p, nlp.p_index).items():
            opti.set_value(nlp.parameters[name], value)
        for name, value in split(nlp, x0, nlp.x_index).items():
            opti.set_initial(nlp.variables[name], value)
        opti.set_initial(opti.lam_g, lam_g0)
        try:
            opti.solve_limited()
        except RuntimeError:
            pass
        st = opti.stats()
        slack = max(float(np.max(opti.debug.value(nlp.variables[n]))) for n in ("slack", "slack_t"))
        return st["iter_count"], st["return_status"] in SOLVED and slack < 1e-6, float(opti.debug.value(opti.f))


class DirectPath:
    def __init__(self, nlp):
        self.nlp = nlp

    def solve(self, x0, p, lam_g0):
        nlp = self.nlp
        nlp.x0[:], nlp.p[:], nlp.lam_g0 = x0, p, lam_g0
        st = nlp.solve()
        slack = max(float(np.max(nlp.value(n))) for n in ("slack", "slack_t"))
        return st["iter_count"], st["return_status"] in SOLVED and slack < 1e-6, float(nlp.result["f"])


class FatropPath:
    """The window NLP stage by stage for fatrop (same constraints and objective as
    ReplanNLP._build; the obstacle rows of node j+1 written at stage j through the dynamics)."""

    def __init__(self, nlp, rnlp):
        import casadi as ca

        self.nlp, self.r = nlp, rnlp
        r = rnlp.robot
        M, K, S, P, NT = rnlp.M, rnlp.K, rnlp.S, rnlp.P, rnlp.n_tail
        Ts, D = rnlp.Ts, r.wheel_base_m
        vlim, dlim = 0.98 * r.max_wheel_speed_mps, 0.97 * r.max_wheel_accel_mps2 * Ts
        par = {n: ca.SX.sym(n, *sym.shape) for n, sym in nlp.parameters.items()}
        self.par_order = list(par)
        q = par
        xs, lbx, ubx, g, lbg, ubg, eq = [], [], [], [], [], [], []
        states, ctrls = [], []
        for k in range(M + 1):
            states.append(ca.SX.sym(f"s{k}", 8))
            xs.append(states[-1])
            lbx += [-np.inf] * 8
            ubx += [np.inf] * 8
            if k < M:
                nu = 2 + K + (K * NT if k == M - 1 else 0)
                ctrls.append(ca.SX.sym(f"c{k}", nu))
                xs.append(ctrls[-1])
                lbx += [-vlim, -vlim] + [0.0] * (nu - 2)
                ubx += [vlim, vlim] + [np.inf] * (nu - 2)

        def add(expr, lo, hi, equality=False):
            expr = ca.vec(expr)
            n = expr.numel()
            g.append(expr)
            lbg.append(lo * ca.SX.ones(n))
            ubg.append(hi * ca.SX.ones(n))
            eq.extend([equality] * n)

        def step(s, c):
            u = c[:2]
            v, om = 0.5 * (u[0] + u[1]), (u[0] - u[1]) / D
            a = 0.5 * om * Ts
            a2 = a * a
            chord = v * Ts * (1 - a2 / 6 + a2 * a2 / 120 - a2 * a2 * a2 / 5040)
            return ca.vertcat(s[0] + chord * ca.cos(s[2] + a), s[1] + chord * ca.sin(s[2] + a), s[2] + 2 * a, s[3], u,
                              s[4:6])

        def spline(row, z):
            return ca.mtimes(q["plan"][row, :], ca.vertcat(*[bspline2(z - i, ca) for i in range(P)]))

        def static_rows(s):
            for j in range(S):
                add((s[0] - q["st"][0, j]) ** 2 + (s[1] - q["st"][1, j]) ** 2, q["st"][2, j] ** 2, np.inf)
            add(s[0], q["box"][0], q["box"][1])
            add(s[1], q["box"][2], q["box"][3])

        f = 0
        for k in range(M):
            s, c = states[k], ctrls[k]
            u, up, upp, sl = c[:2], s[4:6], s[6:8], c[2:2 + K]
            nxt = step(s, c)
            add(states[k + 1] - nxt, 0.0, 0.0, True)
            if k == 0:
                add(ca.vertcat(s[:3] - q["p0"], up - q["u_prev"], upp - q["u_prev2"]), 0.0, 0.0, True)
                add(s[3], q["z_lo"], q["z_hi"])
                f += -10.0 * q["loss_per_z"] * s[3]
            else:
                static_rows(s)
                f += 0.05 * ca.sumsqr(u - up) / (r.max_wheel_accel_mps2 * Ts) ** 2
            add(u[0] + u[1], q["fwd_lo"], np.inf)
            add(u - up, -dlim, dlim)
            add(u - 2 * up + upp, -q["jlim"], q["jlim"])
            for o in range(K):
                d2 = (nxt[0] - q["obs"][2 * o, k + 1]) ** 2 + (nxt[1] - q["obs"][2 * o + 1, k + 1]) ** 2
                add(d2 + sl[o], q["need2"][o], np.inf)
            f += q["w_ref"] * ca.sumsqr(s[:2] - q["ref"][:, k]) + 1e4 * ca.sum1(sl)
            if k == M - 1:
                z, tail = s[3], c[2 + K:]
                add(u - ca.vertcat(spline(3, z + q["z_half"]), spline(4, z + q["z_half"])), -dlim, dlim)
                for j in range(1, NT + 1):
                    zj = z + j * q["z_step"]
                    for o in range(K):
                        d2 = (spline(0, zj) - q["obs"][2 * o, M + j]) ** 2 + (spline(1, zj) - q["obs"][2 * o + 1, M + j]) ** 2
                        add(d2 + tail[(j - 1) * K + o], q["need2"][o], np.inf)
                f += 1e4 * ca.sum1(tail)
        s = states[M]
        add(s[:3] - ca.vertcat(spline(0, s[3]), spline(1, s[3]), spline(2, s[3])), 0.0, 0.0, True)
        static_rows(s)
        f += q["w_ref"] * ca.sumsqr(s[:2] - q["ref"][:, M])
        pvec = ca.vertcat(*[ca.vec(par[n]) for n in self.par_order])
        self.solver = ca.nlpsol("window_fatrop", "fatrop", {"x": ca.vertcat(*xs), "p": pvec, "f": f, "g": ca.vertcat(*g)},
                                {"expand": True, "print_time": False, "structure_detection": "auto", "equality": eq,
                                 "fatrop": {"print_level": 0, "max_iter": rnlp.max_iter}})
        self.bounds = ca.Function("bounds", [pvec], [ca.vertcat(*lbg), ca.vertcat(*ubg)])
        self.fg = ca.Function("fg", [ca.vertcat(*xs), pvec], [f, ca.vertcat(*g)])
        self.g_opti = ca.Function("g_opti", [nlp.opti.x, nlp.opti.p], [nlp.opti.g])
        self.lbx, self.ubx = np.array(lbx), np.array(ubx)
        self.M, self.K, self.NT = M, K, NT

    def staged(self, x_vec, p):
        """The stage-wise vector of an Opti-ordered point, and the parameter vector."""
        nlp, M = self.nlp, self.M
        v = split(nlp, x_vec, nlp.x_index)
        pv = split(nlp, p, nlp.p_index)
        X, U, z, SL, ST = v["X"], v["U"], float(v["z"][0, 0]), v["slack"], v["slack_t"]
        cmds = np.hstack([pv["u_prev2"].reshape(2, 1), pv["u_prev"].reshape(2, 1), U])  # command k at column k + 2
        out = []
        for k in range(M + 1):
            out += [X[0, k], X[1, k], X[2, k], z, *cmds[:, k + 1], *cmds[:, k]]
            if k < M:
                out += [*U[:, k], *SL[:, k]] + (list(ST.T.reshape(-1)) if k == M - 1 else [])
        return np.array(out), np.concatenate([pv[n].reshape(-1, order="F") for n in self.par_order])

    def opti_point(self, x) -> np.ndarray:
        """A stage-wise point as a point of the Opti form (the inverse of :meth:`staged`)."""
        nlp, M, K, NT = self.nlp, self.M, self.K, self.NT
        X, U, SL, ST = np.zeros((3, M + 1)), np.zeros((2, M)), np.zeros((K, M)), np.zeros((K, NT))
        i = 0
        for k in range(M + 1):
            X[:, k] = x[i:i + 3]
            i += 8
            if k < M:
                nu = 2 + K + (K * NT if k == M - 1 else 0)
                U[:, k], SL[:, k] = x[i:i + 2], x[i + 2:i + 2 + K]
                if k == M - 1:
                    ST = x[i + 2 + K:i + nu].reshape(NT, K).T
                i += nu
        out = np.zeros(nlp.x0.size)
        for name, value in {"X": X, "U": U, "z": x[3], "slack": SL, "slack_t": ST}.items():
            out[nlp.x_index[name][0]] = np.ravel(value, order="F")
        return out

    def opti_violation(self, x, p) -> float:
        """The largest violation of the Opti form's constraints at a stage-wise point: the
        converse of :meth:`check` (a constraint missing or looser in the stage-wise form never
        shows as a violation at IPOPT's answers, but shows here, at fatrop's)."""
        g = np.asarray(self.g_opti(self.opti_point(x), p)).reshape(-1)
        lbg, ubg = (np.asarray(a).reshape(-1) for a in self.nlp.bounds(p))
        return float(np.max(np.maximum(lbg - g, g - ubg), initial=0.0))

    def check(self, x_vec, p, f_ref):
        """The stage-wise problem at another solver's answer: |f - f_ref| and the largest
        constraint violation (both ~0 if the two forms are the same problem)."""
        xs, pvec = self.staged(x_vec, p)
        f, g = self.fg(xs, pvec)
        lbg, ubg = self.bounds(pvec)
        g, lbg, ubg = (np.asarray(a).reshape(-1) for a in (g, lbg, ubg))
        viol = float(np.max(np.maximum(lbg - g, g - ubg), initial=0.0))
        return abs(float(f) - f_ref), viol

    def solve(self, x0, p, lam_g0):
        K, NT, M = self.K, self.NT, self.M
        guess, pvec = self.staged(x0, p)
        lbg, ubg = self.bounds(pvec)
        res = self.solver(x0=guess, p=pvec, lbx=self.lbx, ubx=self.ubx, lbg=lbg, ubg=ubg)
        st = self.solver.stats()
        x = np.asarray(res["x"]).reshape(-1)
        self.last_x, self.last_success = x, bool(st["success"])
        slack, i = [], 0
        for k in range(M):
            nu = 2 + K + (K * NT if k == M - 1 else 0)
            slack.extend(x[i + 8 + 2:i + 8 + nu])
            i += 8 + nu
        return st["iter_count"], bool(st["success"]) and max(slack) < 1e-6, float(res["f"])


def compare(instances, repeat: int):
    """Each instance solved ``repeat`` times by each path, round robin: times (s) and results."""
    owners = {}
    for rnlp, *_ in instances:
        owners.setdefault(id(rnlp.problem), rnlp)
    paths = {"opti": {}, "direct": {}, "fatrop": {}}
    for key, rnlp in owners.items():
        paths["direct"][key] = DirectPath(rnlp.problem)
        paths["opti"][key] = OptiPath(rnlp.problem)
        paths["fatrop"][key] = FatropPath(rnlp.problem, rnlp)
    times = {m: [[] for _ in instances] for m in paths}
    out = {m: [None] * len(instances) for m in paths}
    gaps = []  # the fatrop form evaluated at IPOPT's answers: same objective, IPOPT's feasibility
    converse = []  # the Opti form's constraints at fatrop's converged answers
    for rnlp, x0, p, lam in instances:
        key = id(rnlp.problem)
        f_ref = paths["direct"][key].solve(x0, p, lam)[2]
        converged = rnlp.problem.solver.stats()["return_status"] in SOLVED
        d_f, viol = paths["fatrop"][key].check(np.asarray(rnlp.problem.result["x"]).reshape(-1), p, f_ref)
        gaps.append((d_f, viol if converged else 0.0))
    for _ in range(repeat):
        for j, (rnlp, x0, p, lam) in enumerate(instances):
            for m in paths:
                t0 = time.perf_counter()
                out[m][j] = paths[m][id(rnlp.problem)].solve(x0, p, lam)
                times[m][j].append(time.perf_counter() - t0)
                fp = paths[m][id(rnlp.problem)]
                if m == "fatrop" and _ == repeat - 1 and fp.last_success:
                    converse.append(fp.opti_violation(fp.last_x, p))
    return times, out, np.array(gaps), np.array(converse)


def window_iterations(repeat: int = 5) -> list[str]:
    """IPOPT on the throw-away problem of prepare() for windows of 8, 4 and 2 s (one obstacle):
    iterations, fastest solve (ms) and that time per iteration, one line per window."""
    robot = load_scenario(SCENES[0]).robot
    lines = []
    for window_s in (8.0, 4.0, 2.0):
        r = ReplanNLP(robot, n_obstacles=1, window_s=window_s).prepare()
        nlp = r.problem
        best, its = math.inf, 0
        for _ in range(repeat):
            t0 = time.perf_counter()
            its = nlp.solve()["iter_count"]
            best = min(best, time.perf_counter() - t0)
        lines.append(f"  window {window_s:3.0f} s ({r.M} nodes, {nlp.x0.size} variables, {nlp.lam_g0.size} constraints): "
                     f"{its} iterations, {1e3 * best:.2f} ms per solve, {1e3 * best / max(its, 1):.3f} ms per iteration")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--encounters", type=int, default=10, help="encounters whose NLP solves are recorded")
    ap.add_argument("--repeat", type=int, default=3, help="solves of each instance per solver (median)")
    ap.add_argument("--nlp-window", type=float, default=None,
                    help="the controller's NLP window (s) in the recorded runs (default: its own, 8 s)")
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    # before the recording: the 8 s, 1-obstacle NLP is the controller's cached one, whose
    # vectors would afterwards hold the last recorded instance instead of the throw-away problem
    per_window = window_iterations()
    instances = record(a.encounters, a.nlp_window)
    times, out, gaps, converse = compare(instances, a.repeat)
    direct_med = statistics.median(min(t) for t in times["direct"])
    window = "" if a.nlp_window is None else f" --nlp-window {a.nlp_window:g}"
    print(f"bench/window_nlp.py --encounters {a.encounters} --repeat {a.repeat}{window}: {len(instances)} window-NLP solves "
          f"recorded (strategy auto, no budget); load average before {load0[0]:.1f}, after {os.getloadavg()[0]:.1f}")
    print(f"{'solver':8s} {'median ms':>9s} {'iterations':>10s} {'ms/iter':>8s} {'vs direct':>9s} {'keeps N':>8s} "
          f"{'f <= direct':>11s}")
    for m in times:
        best = [min(t) for t in times[m]]
        its = sum(o[0] for o in out[m])
        med = statistics.median(best)
        ok = sum(o[1] for o in out[m])
        no_worse = sum(o[2] <= d[2] + 1e-3 for o, d in zip(out[m], out["direct"]))
        print(f"{m:8s} {1e3 * med:9.2f} {its:10d} {1e3 * sum(best) / max(its, 1):8.3f} {med / direct_med:9.2f} "
              f"{ok:4d}/{len(best):<3d} {no_worse:6d}/{len(best)}")
    print(f"the stage-wise form at direct's answers: objective differs by at most {gaps[:, 0].max():.1e}, "
          f"constraints violated by at most {gaps[:, 1].max():.1e} where IPOPT converged (its tolerances: 1e-7, or 1e-2 at an acceptable level)")
    print(f"the Opti form at fatrop's {len(converse)} converged answers: constraints violated by at most "
          f"{converse.max(initial=0.0):.1e} (a constraint missing or looser in the stage-wise form would show here)")
    print("\nIPOPT time per iteration against the window length (1 obstacle, the throw-away problem of prepare(), "
          "fastest of 5; its few iterations carry the per-solve costs too)")
    for line in per_window:
        print(line)
    print(f"({time.perf_counter() - t_start:.0f} s)")


if __name__ == "__main__":
    main()
