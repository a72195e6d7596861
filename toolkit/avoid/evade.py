"""Evasive manoeuvres and the return to the path (beyond the paper).

Evasive manoeuvres and the return (beyond the paper, :func:`evade_options`,
:func:`resume_option`): the same NLP, with reversing allowed (``V_R + V_L >= -2 v_wheel``
instead of ``>= 0``), rejoins a plan that *holds* at a refuge off the path
(:func:`refuge_candidates`: to the sides, diagonally back, straight back, or back along the
way driven; inside the bounds with the static clearance; scored by the predicted closest
approach; nearest roomy refuge first), verified over a longer span (the hold), and later
rejoins the plan held before the manoeuvre, delayed, from the refuge (starts: the way back
retraced, or a straight blend; each attempt capped at the iteration limit and continued
from its iterate at the next sample). A static obstacle that a certificate found entered is
constrained in every later solve of the run (the six nearest can miss one in clutter).
Polygons and map cells count like circles: the refuges' routes keep their exact clearance,
and the NLP keeps its nodes outside their chains of discs (:mod:`toolkit.avoid.cover`).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..geometry import polyline_point_distance
from ..polygons import certify_polygons, point_signed_distance
from .monitor import verify_plan
from .replan import ReplanNLP, checked_option, jerk_args
from .types import DecisionContext, Observation, Option, RobotState, Trajectory

__all__ = ["evade_options", "resume_option", "refuge_candidates", "hold_trajectory"]


def hold_trajectory(pose, t0: float, h: float, duration_s: float, wheel_base_m: float,
                    kind: str = "hold") -> Trajectory:
    """At rest at ``pose`` from ``t0`` on (``t_end`` infinite: the plan does not reach the goal)."""
    n = int(math.ceil(duration_s / h)) + 1
    z = np.zeros(n)
    return Trajectory(t0, h, z + pose[0], z + pose[1], z + pose[2], z, z, math.inf, wheel_base_m, kind)


def refuge_candidates(pose, obs: Observation, t_start: float, ctx: DecisionContext, history_xy=None, hold_s: float = 18.0,
                      need_m: float | None = None):
    """Candidate refuges for an evasive manoeuvre, best first: ``[(pose (3,), score_m, backing,
    route (n, 2))]``.

    Candidates: points 0.8-3 m from the robot to its sides, diagonally back and straight
    back, and points 1-4 m back along the path it has driven (``history_xy``, oldest first).
    Kept if inside the bounds and if the straight route (or the driven path) to them keeps
    the static clearance (circles, polygons and map cells). Score: the predicted closest
    approach (constant velocity) of the
    moving obstacles to a robot that moves along the route at 0.3 m/s after 0.4 s and then
    holds there for ``hold_s`` (sampled every 0.2 s). Refuges that score at least
    ``need_m + 0.25`` (default ``N + margin``) come first, nearest first (the way back must
    fit in one window), then the others, best score first. The refuge heading is the
    route's last direction (``backing``: reached in reverse, facing the way it came)."""
    sc = ctx.scenario
    need_m = ctx.safety_m + ctx.margin_m if need_m is None else float(need_m)
    p = np.asarray(pose[:2], dtype=float)
    th = float(pose[2])
    routes = []
    for deg in (90, -90, 135, -135, 180, 60, -60):
        a = th + math.radians(deg)
        for d in (0.8, 1.3, 2.0, 3.0):
            routes.append((np.array([p, p + d * np.array([math.cos(a), math.sin(a)])]), abs(deg) > 90))
    if history_xy is not None and len(history_xy) > 2:
        back = np.asarray(history_xy, dtype=float)[::-1]
        back = np.vstack([p, back[np.hypot(*(back - p).T) > 1e-6]]) if len(back) else p[None]
        seg = np.hypot(*np.diff(back, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        for d in (1.0, 2.0, 3.0, 4.0):
            if s[-1] >= d - 1e-9:
                m = int(np.searchsorted(s, d))
                r = back[m - 1] + (back[m] - back[m - 1]) * ((d - s[m - 1]) / max(seg[m - 1], 1e-12))
                routes.append((np.vstack([back[:m], r]), True))
    b = sc.bounds_m
    edge_m = 0.05  # refuges keep this far inside the bounds
    gap_now = (float(np.min(np.hypot(*(sc.centers_m - p).T) - sc.inflated_radii_m)) - 1e-6
               if len(sc.obstacles) else math.inf)
    obst = sc.polygon_set  # polygons and map cells: their exact clearance, like the circles'
    if obst is not None:
        gap_now = min(gap_now, float(np.min(point_signed_distance(p[None], obst))) - sc.clearance_m - 1e-6)
    out = []
    t = t_start + 0.2 * np.arange(int(hold_s / 0.2) + 1)
    pred = obs.predict(t)  # (K, M, 2)
    for route, backing in routes:
        end = route[-1]
        if not (b[0] + edge_m <= end[0] <= b[1] - edge_m and b[2] + edge_m <= end[1] <= b[3] - edge_m):
            continue
        if len(sc.obstacles) or obst is not None:
            # 3 cm of static clearance, or what the robot has now if less (the shortest path
            # hugs the obstacles)
            gap = (float(np.min(polyline_point_distance(route, sc.centers_m) - sc.inflated_radii_m))
                   if len(sc.obstacles) else math.inf)
            if obst is not None:
                gap = min(gap, certify_polygons(route, obst, sc.clearance_m).min_clearance_m)
            if gap < min(0.03, gap_now):
                continue
        seg = np.hypot(*np.diff(route, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        along = np.clip(0.3 * (t - t_start - 0.4), 0.0, s[-1])
        xy = np.column_stack([np.interp(along, s, route[:, 0]), np.interp(along, s, route[:, 1])])
        score = float(np.min(np.hypot(*(xy[None] - pred).transpose(2, 0, 1)))) if len(pred) else math.inf
        last = route[-1] - route[-2]
        head = math.atan2(last[1], last[0]) + (math.pi if backing else 0.0)
        out.append((np.array([end[0], end[1], head]), score, backing, route))
    # refuges with room to spare (score >= need + 0.25 m) nearest first: the way back must fit in
    # one window; then the others, safest first
    safe = need_m + 0.25
    out.sort(key=lambda c: (0, _route_length(c[3])) if c[1] >= safe else (1, -c[1]))
    return out


def _route_length(route: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(route, axis=0).T)))


def _route_guess(route: np.ndarray, pose0, backing: bool, M: int, Ts: float, v_mps: float = 0.3):
    """Nodes ``(3, M + 1)`` moving along ``route`` at ``v_mps`` from ``pose0`` and then holding."""
    seg = np.hypot(*np.diff(route, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    along = np.clip(v_mps * Ts * np.arange(M + 1), 0.0, s[-1])
    x = np.interp(along, s, route[:, 0])
    y = np.interp(along, s, route[:, 1])
    hd = np.arctan2(np.gradient(y), np.gradient(x)) + (math.pi if backing else 0.0)
    still = np.hypot(np.gradient(x), np.gradient(y)) < 1e-9
    hd = np.where(still, np.nan, hd)
    # hold the last heading where the guess is at rest, start from the robot's heading
    last = hd[~np.isnan(hd)][-1] if np.any(~np.isnan(hd)) else pose0[2]
    hd = np.where(np.isnan(hd), last, hd)
    hd[0] = pose0[2]
    hd = pose0[2] + np.unwrap(hd - pose0[2])
    return np.vstack([x, y, hd])


def evade_options(plan: Trajectory, obs: Observation, t_start: float, state: RobotState, ctx: DecisionContext,
                  max_starts: int = 3) -> list[Option]:
    """Evasive manoeuvres (beyond the paper): when neither re-timing nor re-optimising the
    window keeps N, move to a *refuge* off the path (to a side, or back, reversing if need
    be: the NLP with ``reverse=True``), hold there, and return to the path once the obstacle
    has passed (:func:`resume_option`). The NLP rejoins a plan that holds at the refuge; the
    refuges are tried best first (:func:`refuge_candidates`) until one keeps N on the
    prediction over the window and a long hold after it (``ctx.verify_s + 6 s``); every
    answer is checked as in :func:`checked_option`. Action ``replan``, mode ``evade``."""
    t0 = time.perf_counter()
    nlp: ReplanNLP = ctx.nlp
    if len(obs.positions) > nlp.K:
        return [Option("replan", False, reason="more moving obstacles than the NLP handles", detail={"mode": "evade"})]
    need = ctx.safety_m + 0.6 * ctx.margin_m
    pose0 = np.asarray(state.pose, dtype=float)
    cands = refuge_candidates(pose0, obs, t_start, ctx, state.history, hold_s=ctx.verify_s + 6.0,
                              need_m=need)
    M, Ts = nlp.M, nlp.Ts
    span = 1.6 * M * Ts + nlp.n_tail * Ts + 2.0
    out = []
    used = 0
    for pose_r, score, backing, route in cands[:max_starts]:
        if used >= nlp.budget_iterations:
            break
        t1 = time.perf_counter()
        hold = hold_trajectory(pose_r, t_start, plan.h, span, plan.wheel_base_m, "evade")
        X_g = _route_guess(route, pose0, backing, M, Ts)
        X_g[2, -1] = X_g[2, -2]  # the one-sided gradient at the end: hold the heading
        U_g = nlp.commands_guess(X_g)
        res = nlp.solve(None, obs, t_start, pose0, state.wheels, need, ctx.scenario, reverse=True,
                        use_previous=False, budget_iterations=0,
                        starts=[("refuge", hold, (X_g, U_g, t_start + M * Ts))], **jerk_args(state, ctx))
        used += res["iterations"]
        opt = checked_option(res, hold, obs, t_start, state, ctx, t1, mode="evade", verify_s=ctx.verify_s + 6.0)
        opt.detail["refuge_m"] = [round(float(pose_r[0]), 3), round(float(pose_r[1]), 3)]
        opt.detail["refuge_score_m"] = round(score, 3)
        out.append(opt)
        if opt.feasible:
            break
    if not out:
        out.append(Option("replan", False, reason="no refuge within reach keeps the static clearance",
                          solve_time_s=time.perf_counter() - t0, detail={"mode": "evade"}))
    return out


def resume_option(stash: Trajectory, tau_dep: float, obs: Observation, t_start: float, state: RobotState,
                  ctx: DecisionContext) -> Option:
    """Return from a refuge to the path: the NLP (reversing allowed) from the robot's state
    to the plan held before the evasive manoeuvre (``stash``, left at its time ``tau_dep``),
    delayed so that its departure point is due now, rejoined 0.1-1.45 windows later and
    driven to the goal; checked as in :func:`checked_option`. Action ``replan``, mode
    ``resume``; ``time_loss_s`` is the delay against ``stash``. Meant to be called at every
    sample while holding: each attempt is capped at the NLP's iteration limit and the next
    continues from its iterate (an anytime solve spread over samples, so each stays
    within the sample time)."""
    t0 = time.perf_counter()
    nlp: ReplanNLP = ctx.nlp
    need = ctx.safety_m + 0.6 * ctx.margin_m
    shift = round((t_start - tau_dep) / stash.h) * stash.h
    base = replace(stash, t0=stash.t0 + shift, t_end=stash.t_end + shift, kind="resume")
    if base.t_end - t_start < 2 * ctx.robot.sample_time_s:
        return Option("replan", False, reason="the stashed plan is over", detail={"mode": "resume"})
    pose0 = np.asarray(state.pose, dtype=float)
    M, Ts = nlp.M, nlp.Ts
    dep = stash.sample(tau_dep)[0, :2]
    # the way back: the poses driven since the departure, reversed (standstills dropped);
    # driving them backwards is feasible (the exact-arc model is time-reversible)
    retrace = None
    if state.retrace is not None and len(state.retrace) > 1:
        r = np.asarray(state.retrace, dtype=float)[::-1]
        moved = np.concatenate([[True], np.hypot(*np.diff(r[:, :2], axis=0).T) > 1e-4])
        r = r[moved]
        if 2 <= len(r) <= M - 4:
            retrace = r
    last = getattr(nlp, "last_resume", None)
    if last is not None and (last["stash"] is not stash or not 0 <= round((t_start - last["t"]) / Ts) < M // 2):
        last = None
    fresh_no = 0 if last is None else last["fresh_no"]
    if last is not None and last["tries"] < 4:
        back_s = last["back_s"]
    elif retrace is not None and fresh_no % 2 == 0:
        back_s = (len(retrace) - 1) * Ts
    else:  # a straight drive back to the departure point at 0.45 m/s
        back_s = round((float(np.hypot(*(dep - pose0[:2]))) / 0.45 + 0.5) / stash.h) * stash.h
    # the stashed plan, due back at its departure point after the way back
    late = replace(stash, t0=stash.t0 + shift + back_s, t_end=stash.t_end + shift + back_s)
    # not before the path looks clear: that plan must keep N + margin on the prediction
    clear, d_clear = verify_plan(late, obs, t_start + back_s, ctx.verify_s, need)
    if not clear:
        return Option("replan", False, reason=f"the path is not clear yet (predicted {d_clear:.3f} m)",
                      predicted_min_distance_m=d_clear, detail={"mode": "resume"})
    if last is not None and last["tries"] < 4:
        # anytime: continue from the last attempt's iterate (converged or not), shifted to now;
        # the rejoin stays at the same point of the path
        n_sh = int(round((t_start - last["t"]) / Ts))
        X_g = np.concatenate([last["X"][:, n_sh:], np.repeat(last["X"][:, -1:], n_sh, axis=1)], axis=1)
        U_g = np.concatenate([last["U"][:, n_sh:], np.repeat(last["U"][:, -1:], n_sh, axis=1)], axis=1)
        X_g[:, 0] = pose0
        guess = (X_g, U_g, last["tau_e_stash"] + shift + back_s)
        tries, fresh_no = last["tries"] + 1, last["fresh_no"]
    else:
        # a fresh start, alternately the way back then the plan, and a straight blend from
        # the robot to the plan
        Sb = late.sample(t_start + Ts * np.arange(M + 1))[:, :3].T
        if retrace is not None and fresh_no % 2 == 0:
            n_r = len(retrace)
            X_g = Sb.copy()
            X_g[:, :n_r] = retrace.T
        else:
            blend = np.clip(np.arange(M + 1) / (0.5 * M), 0.0, 1.0)[None]
            X_g = (1 - blend) * pose0[:, None] + blend * Sb
        X_g[:, 0] = pose0
        X_g[2] = pose0[2] + np.unwrap(X_g[2] - pose0[2])
        guess = (X_g, nlp.commands_guess(X_g), t_start + M * Ts)
        tries, fresh_no = 0, fresh_no + 1
    res = nlp.solve(late, obs, t_start, pose0, state.wheels, need, ctx.scenario, reverse=True,
                    use_previous=False, budget_iterations=0, starts=[("resume", late, guess)],
                    **jerk_args(state, ctx))
    nlp.last_resume = {"stash": stash, "t": t_start, "X": res["X"].T, "U": res["U"].T, "back_s": back_s,
                       "tau_e_stash": res["tau_e"] - shift - back_s, "tries": 4 if res["converged"] else tries,
                       "fresh_no": fresh_no}
    return checked_option(res, late, obs, t_start, state, ctx, t0, mode="resume", loss_ref_s=stash.t_end)
