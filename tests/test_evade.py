"""Evasive manoeuvres: head-on encounters that neither re-timing nor the window NLP solves."""
import math
from pathlib import Path

import numpy as np
import pytest

from toolkit.avoid.monitor import observe
from toolkit.avoid.nominal import nominal_trajectory
from toolkit.avoid.simulator import run_avoidance
from toolkit.avoid.types import DecisionContext
from toolkit.exact import exact_shortest_path
from toolkit.geometry import certify, polyline_point_distance
from toolkit.kinematics import integrate_arcs
from toolkit.avoid.evade import refuge_candidates
from toolkit.scenario import MovingObstacle, load_scenario

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario(DATA / "paper_experiment1.json")
    return sc, nominal_trajectory(exact_shortest_path(sc).path_m, sc, 0.7)


# a slow obstacle (0.24 m/s, half the robot's top speed) coming head-on where the shortest path
# hugs a static obstacle (bench/encounters.py encounter 24)
HEAD_ON = MovingObstacle(radius_m=0.1249, center_m=(7.9647, 1.5856), speed_mps=0.2374, heading_rad=2.4835)


def independent_min_distance(run, obstacle, sub=20):
    """Closest approach over the executed commands, re-integrated here at ``sub`` points per
    sample, to the obstacle's true motion."""
    p = run.profile
    Ts = float(p.t_s[1] - p.t_s[0])
    D = 0.39
    vr = np.repeat(p.v_right_mps[:-1], sub)
    vl = np.repeat(p.v_left_mps[:-1], sub)
    poses = integrate_arcs(np.array([p.x_m[0], p.y_m[0], p.theta_rad[0]]), vr, vl, Ts / sub, D)
    t = Ts / sub * np.arange(len(poses))
    return float(np.min(np.hypot(*(poses[:, :2] - obstacle.position(t)).T)))


def test_head_on_needs_and_gets_an_evasive_manoeuvre(paper):
    sc0, nom = paper
    sc = sc0.with_changes(moving_obstacles=(HEAD_ON,))
    N = sc.safety_distance_m
    # the paper's two methods alone (and the window NLP) cannot keep N here
    plain = run_avoidance(sc, nominal=nom, strategy="auto", evade=False)
    assert not plain.summary["safety_kept"]
    run = run_avoidance(sc, nominal=nom, strategy="auto")
    s = run.summary
    assert s["safety_kept"] and s["goal_reached"] and not s["contact"]
    modes = [e.get("mode") for e in s["events"]]
    assert "evade" in modes and "resume" in modes
    assert any(e.get("trigger") == "resume" for e in s["events"])
    assert independent_min_distance(run, HEAD_ON) >= N - 1e-3
    assert run.check.ok and run.profile.v_right_mps[-1] == 0.0
    # the executed path keeps the static clearance (certified up to its end point)
    end = (float(run.executed_path_m[-1, 0]), float(run.executed_path_m[-1, 1]))
    assert certify(run.executed_path_m, sc0.with_changes(goal_m=end)).valid
    assert np.hypot(*(np.asarray(end) - sc.goal_m)) < 0.05
    # the time lost is reported against the nominal run
    assert s["time_loss_s"] == pytest.approx(s["duration_s"] - s["nominal_duration_s"], abs=1e-6)
    assert s["time_loss_s"] > 0


def test_evade_is_deterministic(paper):
    sc0, nom = paper
    sc = sc0.with_changes(moving_obstacles=(HEAD_ON,))
    a = run_avoidance(sc, nominal=nom, strategy="replan").summary
    b = run_avoidance(sc, nominal=nom, strategy="replan").summary
    assert a["safety_kept"] and a["min_distance_m"] == b["min_distance_m"] and a["duration_s"] == b["duration_s"]


def test_rescale_strategy_does_not_evade(paper):
    sc0, nom = paper
    sc = sc0.with_changes(moving_obstacles=(HEAD_ON,))
    s = run_avoidance(sc, nominal=nom, strategy="rescale").summary
    assert not any(e.get("mode") for e in s["events"])
    assert not s["safety_kept"] and s["breach_m"] > 0


def test_refuge_candidates_keep_static_clearance_and_bounds(paper):
    sc0, nom = paper
    sc = sc0.with_changes(moving_obstacles=(HEAD_ON,))
    ctx = DecisionContext(scenario=sc, robot=sc.robot, safety_m=sc.safety_distance_m, margin_m=0.05, horizon_s=6.0,
                   window_s=8.0, rescale_direction="any")
    t = 9.0
    pose = nom[0].sample(t)[0, :3]
    obs = observe(sc.moving_obstacles, t, None)
    hist = np.column_stack([nom[0].x, nom[0].y])[: int(t / nom[0].h)]
    cands = refuge_candidates(pose, obs, t, ctx, hist)
    assert cands
    lo, hi = sc.lower_m, sc.upper_m
    need = sc.safety_distance_m + 0.05
    gap_now = np.min(np.hypot(*(sc.centers_m - pose[:2]).T) - sc.inflated_radii_m)
    for refuge, score, backing, route in cands:
        assert np.all(refuge[:2] >= lo) and np.all(refuge[:2] <= hi)
        gap = np.min(polyline_point_distance(route, sc.centers_m) - sc.inflated_radii_m)
        assert gap >= min(0.03, gap_now) - 1e-6 and gap >= 0
    # refuges with room to spare first, nearest first
    roomy = [bool(c[1] >= need + 0.25) for c in cands]
    assert roomy[0] and roomy == sorted(roomy, reverse=True)
    lengths = [float(np.sum(np.hypot(*np.diff(c[3], axis=0).T))) for c, r in zip(cands, roomy) if r]
    assert lengths == sorted(lengths)
    # the score is what it says: no closer approach once the robot holds at the refuge
    refuge, score, _, route = cands[0]
    arrive = t + 0.4 + lengths[0] / 0.3
    tt = np.linspace(arrive, t + 18.0, 200)
    assert np.min(np.hypot(*(refuge[:2] - HEAD_ON.position(tt)).T)) >= score - 0.01  # sampled every 0.2 s


def _first_failed_nlp(events):
    """The first trigger event whose window-NLP option is infeasible."""
    for e in events:
        nlp = [o for o in e.get("options") or () if o["action"] == "replan" and not o.get("mode")]
        if e.get("trigger") is None and nlp and not nlp[0]["feasible"]:
            return e, nlp[0]
    return None, None


def test_evade_early_tries_the_evasion_in_the_same_step(paper):
    """With a budget (one that never runs out here, and improvements unsliced: the iteration
    caps decide, so the run repeats whatever the machine's load) and ``evade_early``, the
    window NLP that fails gets one start and the evasive manoeuvre is evaluated in the same
    step; without it, the NLP also tries its deflected start and the evasion waits for a
    later sample."""
    sc0, nom = paper
    sc = sc0.with_changes(moving_obstacles=(HEAD_ON,))
    N = sc.safety_distance_m
    runs = {early: run_avoidance(sc, nominal=nom, strategy="auto", decision_budget_s=1e6, evade_early=early,
                                 improve_slice_s=None) for early in (True, False)}
    ev, nlp = _first_failed_nlp(runs[True].summary["events"])
    assert ev is not None
    assert [s["start"] for s in nlp["nlp_starts"]] == ["plan"]
    assert any(o.get("mode") == "evade" for o in ev["options"])  # in the same step
    ev_late, nlp_late = _first_failed_nlp(runs[False].summary["events"])
    assert [s["start"] for s in nlp_late["nlp_starts"]] == ["plan", "hint0"]
    assert not any(o.get("mode") == "evade" for o in ev_late["options"])
    # the evasion comes at least a sample sooner, and the motion executed keeps N
    first_evade = {k: min(e["t_s"] for e in r.summary["events"] if e.get("mode") == "evade") for k, r in runs.items()}
    assert first_evade[True] < first_evade[False]
    run = runs[True]
    assert run.summary["safety_kept"] and run.summary["goal_reached"]
    assert independent_min_distance(run, HEAD_ON) >= N - 1e-3
