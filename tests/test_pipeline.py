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
