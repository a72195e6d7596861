import json
from pathlib import Path

import numpy as np
import pytest

from toolkit.geometry import certify, path_length
from toolkit.planning import PathCost, plan
from toolkit.scenario import load_scenario, scenario_from_dict

ONE = scenario_from_dict({"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5],
                          "clearance": 0.1, "obstacles": [{"center": [5, 5], "radius": 1.0}]})


def test_population_cost_equals_per_candidate_loop(paper_file):
    s = load_scenario(paper_file)
    cost = PathCost(s, n_points=4)
    X = np.random.default_rng(0).uniform(np.array(cost.bounds)[:, 0], np.array(cost.bounds)[:, 1], (40, 8))
    batch = cost(X)
    single = np.array([cost(x[None])[0] for x in X])
    assert np.allclose(batch, single, rtol=1e-12, atol=0)  # BLAS may round in another order
    for f in ("paper", "deb"):
        c2 = PathCost(s, n_points=4, formulation=f)
        assert np.allclose(c2(X), [c2(x[None])[0] for x in X], rtol=0, atol=1e-12)


@pytest.mark.parametrize("n_points, n_samples", [(4, 200), (2, 101), (5, 333)])
def test_penalty_depths_equal_a_brute_force_over_every_segment(n_points, n_samples):
    # The cost filters segments before its exact distances; the test's own distance of every
    # segment to every obstacle must give the same penetration (a dropped nearest segment
    # would give a shallower one) and the same feasibility. 101 and 333 samples leave a
    # short last block of the filter.
    from independent_clearance import _segment_point_distance

    rng = np.random.default_rng(n_samples)
    centers, radii, clearance = rng.uniform(1.0, 9.0, (8, 2)), rng.uniform(0.15, 0.5, 8), 0.1
    s = scenario_from_dict({"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.5, 0.5], "goal": [9.5, 9.5],
                            "clearance": clearance, "obstacles": [{"center": c.tolist(), "radius": float(r)}
                                                                  for c, r in zip(centers, radii)]})
    cost = PathCost(s, n_points=n_points, n_samples=n_samples)
    X = rng.uniform(0.5, 9.5, (200, 2 * n_points))
    X[:40, :2] = centers[rng.integers(0, 8, 40)] + rng.normal(0, 0.3, (40, 2))  # into and near obstacles
    f, length, feasible = cost.evaluate(X)
    penetration = (f - length) / cost.beta
    expected = []
    for path in cost.paths(X):
        a, b = path[:-1], path[1:]
        depth = [max(r + clearance - _segment_point_distance(a, b, np.broadcast_to(c, a.shape)).min(), 0.0)
                 for c, r in zip(centers, radii)]
        outside = max(0.0, (-path).max(), (path - 10.0).max())
        expected.append(sum(depth) + outside)
    expected = np.array(expected)
    assert (expected > 0).any() and (expected == 0).any()
    assert np.allclose(penetration, expected, rtol=0, atol=1e-9)
    assert np.array_equal(feasible, expected == 0)


@pytest.mark.parametrize("formulation", ["penalty", "deb", "paper"])
def test_feasible_flag_agrees_with_certify(paper_file, formulation):
    s = load_scenario(paper_file)
    cost = PathCost(s, n_points=3, formulation=formulation)
    lo, hi = np.array(cost.bounds).T
    X = np.random.default_rng(1).uniform(lo, hi, (400, 6))
    f, length, feasible = cost.evaluate(X)
    paths = cost.paths(X)
    valid = np.array([certify(p, s).valid for p in paths])
    assert valid.any() and (~valid).any()
    assert np.array_equal(feasible, valid)  # same polyline, same exact distances
    assert np.allclose(length, path_length(paths))
    assert np.allclose(f[valid], length[valid])  # no penalty on a feasible path
    if formulation == "deb":  # every feasible candidate ranks before every infeasible one
        assert f[valid].max() < f[~valid].min()


def test_paper_formulation_returns_colliding_paths_the_default_ranks_last(paper_file):
    # The MATLAB-heritage cost (mean violation, beta = 100) lets short paths that cut
    # obstacles win; the default ranks every feasible candidate before them.
    s = load_scenario(paper_file)
    runs = [plan(s, "pso", seed=k, formulation="paper") for k in range(6)]
    bad = [r for r in runs if not r.valid]
    assert bad, "expected the paper formulation to return at least one colliding path"
    feas = PathCost(s, n_points=4, formulation="deb")
    good = plan(s, "pso", seed=0)
    assert good.valid
    X_bad = np.stack([r.control_points_m.ravel() for r in bad])
    assert np.all(feas(X_bad) > feas(good.control_points_m.ravel()[None])[0])


def test_spline_passes_through_control_points():
    cost = PathCost(ONE, n_points=2, n_samples=2001)
    x = np.array([[3.0, 7.0, 7.0, 7.0]])
    p = cost.paths(x)[0]
    for cp in ([3.0, 7.0], [7.0, 7.0]):
        assert np.min(np.hypot(*(p - cp).T)) < 1e-2
    assert np.array_equal(p[0], ONE.start_m) and np.array_equal(p[-1], ONE.goal_m)


@pytest.mark.parametrize("formulation", ["penalty", "deb", "paper"])
def test_plan_returns_certified_path(formulation):
    r = plan(ONE, "pso", seed=3, pop_size=30, max_iter=60, formulation=formulation)
    cert = certify(r.path_m, ONE)
    assert r.valid == cert.valid and r.certificate == cert
    assert r.path_m.shape == (201, 2)
    assert r.length_m == pytest.approx(path_length(r.path_m))
    if formulation != "paper":
        assert r.valid
        # around a circle of radius 1.1 with d = 4: optimum 2 sqrt(d^2 - r^2) + r (pi - 2 acos(r/d))
        d, R = 4.0, 1.1
        opt = 2 * np.sqrt(d * d - R * R) + R * (np.pi - 2 * np.arccos(R / d))
        assert opt <= r.length_m < 1.03 * opt


def test_plan_result_dict_follows_contract():
    r = plan(ONE, "pso", seed=0, pop_size=20, max_iter=20)
    d = r.to_dict()
    for key in ("scenario", "algorithm", "seed", "pop_size", "max_iter", "length_m", "valid", "min_clearance_m",
                "path_m", "control_points_m", "history", "iterations_to_best", "evaluations", "wall_time_s"):
        assert key in d
    assert len(d["path_m"]) >= 200 and d["evaluations"] == 20 * 21
    assert len(d["history"]) == 21 and "refined" not in d


def test_plan_is_repeatable():
    a = plan(ONE, "pso", seed=5, pop_size=20, max_iter=30)
    b = plan(ONE, "pso", seed=5, pop_size=20, max_iter=30)
    assert np.array_equal(a.path_m, b.path_m) and np.array_equal(a.optimizer.history, b.optimizer.history)


def test_bad_options():
    with pytest.raises(ValueError, match="algorithm"):
        plan(ONE, "nope")
    with pytest.raises(ValueError, match="formulation"):
        plan(ONE, "pso", formulation="other")


DATA = Path(__file__).resolve().parent.parent / "data"
BUNDLED = sorted(DATA.glob("*.json"))


def has_polygons(path: Path) -> bool:
    return bool({"polygons", "map"} & set(json.loads(path.read_text())))


@pytest.mark.parametrize("scenario_file", BUNDLED, ids=[p.stem for p in BUNDLED])
@pytest.mark.parametrize("algorithm", ["fa", "ga", "pso", "mcpso", "hfamcpso", "hgamcpso"])
def test_every_algorithm_plans_a_valid_path_on_every_bundled_scenario(scenario_file, algorithm):
    from independent_clearance import min_distance_to_obstacles

    s = load_scenario(scenario_file)
    from toolkit.exact import exact_shortest_path

    optimum = exact_shortest_path(s).length_m
    if not has_polygons(scenario_file):
        r = plan(s, algorithm, seed=0)  # the command line's defaults
        assert r.valid, r.certificate.reason
        assert certify(r.path_m, s).valid  # independently of the result's own certificate
        assert r.length_m >= optimum - 1e-9  # never below the true optimum
        return
    # polygons and maps: the command line's --refine (thin walls can leave the swarm with no
    # collision-free candidate; the refinement pipeline then starts from a grid route)
    r = plan(s, algorithm, seed=0, refine=True)
    assert r.best_valid and r.refined.refined
    path = r.best_path_m
    assert np.array_equal(path[0], s.start_m) and np.array_equal(path[-1], s.goal_m)
    # the test's own check (shapely on the scene's own polygons / the map image read here)
    assert min_distance_to_obstacles(scenario_file, path) >= s.clearance_m - 1e-9
    assert path_length(path) >= optimum - 1e-9
