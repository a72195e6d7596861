"""Tests of the refinement pipeline (toolkit.pipeline) and homotopy signatures (toolkit.homotopy)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from toolkit.homotopy import winding_signatures
from toolkit.pipeline import PipelineSettings, flipped_guesses
from toolkit.planning import plan
from toolkit.refinement import densify_polyline, refine, resample_polyline
from toolkit.scenario import load_scenario, scenario_from_dict

from conftest import DATA


def _scene(obstacles, start=(-2.0, 0.0), goal=(2.0, 0.0)):
    return scenario_from_dict({
        "bounds": {"x": [-3, 3], "y": [-3, 3]}, "start": list(start), "goal": list(goal), "clearance": 0.0,
        "obstacles": [{"center": list(c), "radius": r} for c, r in obstacles],
    })


def _dense(*corners, n=200):
    return resample_polyline(densify_polyline(np.array(corners, float), 4000), n)


def _clear(path, scen):
    """Independent check: every segment's distance to every centre >= its radius (sampled finely)."""
    p = densify_polyline(np.asarray(path, float), 20000)
    d = np.hypot(p[:, None, 0] - scen.centers_m[:, 0], p[:, None, 1] - scen.centers_m[:, 1])
    return bool(np.all(d >= scen.inflated_radii_m - 1e-7))


def test_signatures_tell_the_sides_of_an_obstacle_apart():
    scen = _scene([((0.0, 0.0), 0.5), ((0.0, 2.0), 0.3)])
    above = _dense((-2, 0), (0, 1), (2, 0))       # over the first circle, under the second
    below = _dense((-2, 0), (0, -1), (2, 0))      # under both
    top = _dense((-2, 0), (0, 2.8), (2, 0))       # over both
    sig = winding_signatures(np.stack([above, below, top]), scen.start_m, scen.goal_m, scen.centers_m)
    # the straight line (start to goal) passes through circle 0 and under circle 1: relative to it,
    # "below" winds 0 round circle 1, "top" once; circle 0 separates "above" from "below"
    assert sig[0, 0] != sig[1, 0] and sig[0, 1] == sig[1, 1] == 0
    assert sig[2, 0] == sig[0, 0] and abs(sig[2, 1]) == 1


def test_a_flip_reaches_the_shorter_side():
    # the circle sits above the start-goal line: round the top is the long way
    scen = _scene([((0.0, 0.3), 0.8)])
    over = refine(_dense((-2, 0), (-1.5, 1.9), (1.5, 1.9), (2, 0)), scen)
    assert over.refined and over.valid
    guesses = flipped_guesses(over.waypoints_m, scen, PipelineSettings())
    assert len(guesses) == 1
    under = refine(guesses[0], scen)
    assert under.refined and under.valid and _clear(under.path_m, scen)
    mid = np.interp(0.0, under.path_m[:, 0], under.path_m[:, 1])
    assert mid < 0.3 - 0.8  # it passes below the circle
    assert under.length_m < over.length_m
    # closed form below: two tangents and the arc between the tangent points
    d, r = math.hypot(2.0, 0.3), 0.8
    exact_lower = 2 * math.sqrt(d * d - r * r) + r * (2 * math.atan2(2.0, 0.3) - 2 * math.acos(r / d))
    assert exact_lower <= under.length_m <= exact_lower * 1.001


@pytest.mark.parametrize("seed", [0, 1])
def test_pipeline_never_worse_than_refining_the_answer(seed):
    scen = load_scenario(DATA / "cluttered_28.json")
    alone = plan(scen, "hgamcpso", seed=seed, pop_size=30, max_iter=40, refine=True,
                 pipeline=PipelineSettings(n_classes=1, max_flip_refines=0, grow_points=()))
    full = plan(scen, "hgamcpso", seed=seed, pop_size=30, max_iter=40, refine=True)
    # the metaheuristic's own answer is the same run, untouched by the pipeline
    assert np.array_equal(alone.path_m, full.path_m)
    if alone.refined.valid:
        assert full.refined.valid and _clear(full.refined.path_m, scen)
        assert full.refined.length_m <= alone.refined.length_m + 1e-9
    assert full.pipeline.refinements >= 1 and full.pipeline.classes_seen >= 1


def test_settings_are_checked():
    with pytest.raises(ValueError):
        PipelineSettings(n_classes=-1)
    with pytest.raises(ValueError):
        PipelineSettings(flip_gap_m=0.0)


# ----------------------------------------------------------------------------- screening

from toolkit.homotopy import crossing_signatures  # noqa: E402
from toolkit.pipeline import refine_best  # noqa: E402
from toolkit.planning import PathCost  # noqa: E402
from toolkit.screening import taut_bands  # noqa: E402


def _below_length(d_half, dy, r):
    """Closed form: start (-d, 0) to goal (d, 0) round the bottom of a circle at (0, dy), radius r."""
    d = math.hypot(d_half, dy)
    return 2 * math.sqrt(d * d - r * r) + r * (2 * math.atan2(d_half, dy) - 2 * math.acos(r / d))


def test_crossing_signatures_equal_the_swept_angle_ones():
    rng = np.random.default_rng(3)
    paths = rng.uniform(-3, 3, size=(300, 40, 2))
    paths[:, 0], paths[:, -1] = (-2.0, 0.1), (2.0, -0.2)
    centres = rng.uniform(-3, 3, size=(25, 2))
    a = winding_signatures(paths, (-2.0, 0.1), (2.0, -0.2), centres)
    b = crossing_signatures(paths, (-2.0, 0.1), (2.0, -0.2), centres)
    assert np.abs(a).max() >= 2  # the random loops wind more than once round some centres
    assert np.array_equal(a, b)


def test_a_band_goes_taut_round_the_side_its_path_was_on():
    scen = _scene([((0.0, 0.3), 0.8)])
    through = _dense((-2, 0), (2, 0))  # through the circle, below its centre
    over = _dense((-2, 0), (0, 2.5), (2, 0))
    bands = taut_bands(np.stack([through, over]), scen, n_points=40, iterations=200)
    assert np.all(bands.penetration_m <= 1e-6)
    for wp in bands.waypoints_m:  # independent check of the clearance, sampled finely
        p = densify_polyline(wp, 20000)
        assert np.hypot(p[:, 0], p[:, 1] - 0.3).min() >= 0.8 - 1e-6
    below = _below_length(2.0, 0.3, 0.8)
    above = _below_length(2.0, -0.3, 0.8)  # the same formula, mirrored
    assert below <= bands.length_m[0] <= below * 1.003
    assert above <= bands.length_m[1] <= above * 1.003
    assert np.interp(0.0, *bands.waypoints_m[0].T) < -0.5 and np.interp(0.0, *bands.waypoints_m[1].T) > 1.1


def test_screening_finds_the_optimum_among_colliding_candidates():
    """The run's only collision-free candidates go over the circle (the long way); the short
    class is held only by candidates that cut through it. Screening refines the short one."""
    scen = _scene([((0.0, 0.3), 0.8)])
    cost = PathCost(scen, n_points=2)
    over = np.array([[-1.0, 1.7, 1.0, 1.7], [-1.2, 1.8, 1.1, 1.6]])
    through = np.array([[-1.0, 0.0, 1.0, 0.0]])
    X = np.concatenate([over, through])
    f, _, ok = cost.evaluate(X)
    assert ok[:2].all() and not ok[2] and f[2] > f[:2].max()  # the colliding one costs most
    settings = PipelineSettings(max_flip_refines=0, detours=())
    best, report = refine_best(cost, [(X, f, ok)], over[0], scen, settings)
    assert best.refined and best.valid and _clear(best.path_m, scen)
    below = _below_length(2.0, 0.3, 0.8)
    assert below <= best.length_m <= below * 1.001
    assert report.source == "class"
    # without screening only the collision-free class is refined: round the top
    old, _ = refine_best(cost, [(X, f, ok)], over[0], scen, PipelineSettings(screen=False, max_flip_refines=0))
    assert old.valid and old.length_m > below * 1.1


def test_default_pipeline_leaves_the_swarms_class_for_the_optimum():
    """A random scene (bench/scenes.py's random-25-seed17) where HGAMCPSO's own answer is
    round the wrong side of two obstacles: the pipeline lands within 0.1 % of the exact optimum."""
    from toolkit.exact import exact_shortest_path
    from toolkit.generate import random_scenario

    scen = random_scenario(17, 25, radius_range_m=(0.15, 0.45))
    exact = exact_shortest_path(scen)
    r = plan(scen, "hgamcpso", seed=0, refine=True)
    sig = [winding_signatures(p[None], scen.start_m, scen.goal_m, scen.centers_m)[0] for p in (exact.path_m, r.path_m)]
    assert not np.array_equal(sig[0], sig[1])  # the metaheuristic's answer is in another class
    assert r.refined.refined and r.refined.valid and _clear(r.refined.path_m, scen)
    assert exact.length_m <= r.refined.length_m + 1e-9
    assert r.refined.length_m <= exact.length_m * 1.001
    assert r.refined.length_m < r.length_m * 0.98


def test_screen_settings_are_checked():
    for bad in (dict(band_points=2), dict(band_margin_m=-1.0), dict(early_calls=-1), dict(screen_classes=1.5),
                dict(refine_slack=-0.1)):
        with pytest.raises(ValueError):
            PipelineSettings(**bad)
