"""The avoidance decision at a trigger: evaluate the options of a strategy (re-timing,
re-optimisation, evasive manoeuvres) and choose one."""
from __future__ import annotations

import math
from dataclasses import replace

from .evade import evade_options
from .replan import BUDGET_SPENT, BUDGET_STOP, replan_option
from .rescale import rescale_options
from .types import ACTIONS, DecisionContext, Observation, Option, RobotState, Trajectory

__all__ = ["decide", "choose", "loss_key", "why_not", "choice_reason"]


def decide(strategy: str, plan: Trajectory, obs: Observation, t_start: float, state: RobotState,
           ctx: DecisionContext, current_min_m: float = -math.inf) -> tuple[Option | None, list[Option]]:
    """Evaluate the options of ``strategy`` for a plan predicted to breach ``N``.

    ``t_start`` is the time from which a new plan applies (the next sample), ``state``
    the robot's state there (``pose`` (3,), ``wheels`` the last wheel command, ``history``
    the positions driven so far), ``current_min_m`` the current plan's predicted closest
    approach. With ``auto`` and ``replan``, when neither re-timing nor the window NLP keeps
    N, evasive manoeuvres are tried (:func:`toolkit.avoid.evade.evade_options`).
    Returns ``(chosen, options)``: the feasible option with the smallest time loss; if none
    is feasible, the usable option predicted closest to N if it beats the current plan by
    ``ctx.best_effort_gain_m`` (a best effort: ``chosen.feasible`` is False); else None. ``options``: every
    option evaluated.

    Real time: the options are evaluated cheap first (re-timing, then the window NLP, then
    evasive manoeuvres). Without a decision budget (``ctx.deadline_s`` inf) evasive
    manoeuvres join the decision only if the window NLP used at most
    ``ctx.evade_inline_iterations`` iterations (and, with a budget, time is left), else they
    are tried at the next sample (``ctx.pending_evade``). With a budget, a decision without a
    feasible option that the budget cut sets ``ctx.continue_next`` (decide again at the next
    sample): if the window NLP was cut before any start converged, it continues from its
    iterate then (once: :func:`unfinished`), the evasive manoeuvres after it; evasive
    manoeuvres the budget cut are tried first at the next sample. With a budget and
    ``ctx.evade_early`` the window NLP gets one start; if that start ends without an answer
    (converged short of N, or at its iteration cap) the evasive manoeuvres follow in the
    same step if time is left (else first at the next sample); if the budget cut it, it
    continues at the next sample as above. With ``ctx.retime_first`` and ``auto``, a
    feasible re-timing ends the decision (``ctx.improve_next``: the window NLP tries to
    improve on it from the next sample).
    """
    options: list[Option] = []
    retimed: list[Option] = []
    ctx.continue_next = ctx.improve_next = False
    budget = math.isfinite(ctx.deadline_s)
    if strategy in ("auto", "rescale", "replan"):
        retimed = rescale_options(plan, obs, t_start, ctx)
        if strategy != "replan":
            options.extend(retimed)
    cheap = strategy == "auto" and ctx.retime_first and any(o.feasible for o in retimed)
    ctx.improve_next = cheap
    if strategy in ("auto", "replan") and not cheap:
        # a feasible re-timed plan is a feasible start for the NLP (with strategy replan it
        # is only that: the plan adopted is the NLP's)
        hints = [o.plan for o in retimed if o.feasible]
        if ctx.evade and ctx.pending_evade:
            # the window NLP failed at the last sample: evasive manoeuvres now
            ctx.pending_evade = False
            options.extend(evade_options(plan, obs, t_start, state, ctx))
        else:
            options.append(replan_option(plan, obs, t_start, replace(state, hints=tuple(hints)), ctx))
            starts = options[-1].detail.get("starts") or ()
            if ctx.evade and not any(o.feasible for o in options):
                used = sum(st["iterations"] for st in starts)
                early = ctx.evades_early  # the budget left goes to the evasive manoeuvres
                if budget and unfinished(starts):
                    ctx.continue_next = True  # the NLP continues at the next sample, evasion after it
                elif (early or used <= ctx.evade_inline_iterations) and ctx.clock() < ctx.deadline_s:
                    evasions = evade_options(plan, obs, t_start, state, ctx)
                    options.extend(evasions)
                    ctx.pending_evade = budget and not any(o.feasible for o in evasions) and any(
                        o.detail.get("cut") for o in evasions)  # the budget cut them: again, first, next sample
                else:  # keep the decision within the sample time: evade at the next one
                    ctx.pending_evade = True
            elif budget and unfinished(starts):
                ctx.continue_next = True
    if budget and not any(o.feasible for o in options) and (ctx.pending_evade or any(o.detail.get("cut") for o in options)):
        ctx.continue_next = True
    return choose(options, current_min_m, ctx), options


def choose(options: list[Option], current_min_m: float, ctx: DecisionContext) -> Option | None:
    """The option :func:`decide` takes among ``options`` (see there); None: keep the plan.
    Called again at adoption when the chosen option's executed motion fails its certificate."""
    feasible = [o for o in options if o.feasible]
    if feasible:
        return min(feasible, key=lambda o: (loss_key(o), ACTIONS.index(o.action)))
    usable = [o for o in options if o.usable and o.plan is not None]
    if usable:
        best = max(usable, key=lambda o: o.predicted_min_distance_m)
        if best.predicted_min_distance_m > current_min_m + ctx.best_effort_gain_m:
            return best
    return None


def unfinished(starts) -> bool:
    """Whether the window NLP is worth continuing at the next sample: the budget cut it before
    any start converged, and it was not itself a continuation (one sample of it, then the
    evasive manoeuvres)."""
    converged = any(s["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level") for s in starts)
    cut = any(s["status"] in (BUDGET_STOP, BUDGET_SPENT) for s in starts)
    return cut and not converged and not (starts and starts[0]["start"] == "continued")


def loss_key(o: Option) -> float:
    # both plans hold at a refuge (infinite arrival): no time is lost between them
    return 0.0 if math.isnan(o.time_loss_s) else round(o.time_loss_s, 9)


def why_not(options: list[Option]) -> list[str]:
    """One line per distinct reason an option is infeasible (repeats counted)."""
    seen: dict = {}
    for o in options:
        if not o.feasible:
            key = f"{o.action}: {o.reason}"
            seen[key] = seen.get(key, 0) + 1
    return [k + (f" (x{n})" if n > 1 else "") for k, n in seen.items()]


def choice_reason(strategy: str, chosen: Option, options: list[Option]) -> str:
    feas = [o for o in options if o.feasible]
    parts = [f"{o.action} loses {o.time_loss_s:+.2f} s" if math.isfinite(o.time_loss_s) else
             f"{o.action} ({o.detail.get('mode', '')}) holds at a refuge until the path is clear" for o in feas]
    infeas = [f"infeasible {w}" for w in why_not(options)]
    head = (f"{chosen.action}: smallest time loss among the feasible options" if len(feas) > 1 else
            f"{chosen.action}: the only feasible option" if strategy == "auto" else
            f"{chosen.action} (strategy {strategy})")
    extra = ", ".join(parts + infeas)
    return f"{head} ({extra}); predicted min distance {chosen.predicted_min_distance_m:.3f} m"
