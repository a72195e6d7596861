"""Tests of toolkit.exact: closed forms, a brute force, overlaps, the bounds, failures."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from toolkit.exact import Arc, ExactPath, Segment, UnreachableError, exact_shortest_path
from toolkit.geometry import certify, path_length, segment_point_distance
from toolkit.scenario import ScenarioError, scenario_from_dict


def scene(obstacles, start, goal, bounds=((-5, 5), (-5, 5)), clearance=0.0):
    return scenario_from_dict({
        "bounds": {"x": list(bounds[0]), "y": list(bounds[1])},
        "start": list(start), "goal": list(goal), "clearance": clearance,
        "obstacles": [{"center": list(c), "radius": r} for c, r in obstacles],
    })


def check_output(res: ExactPath, scen, rel=1e-3):
    """Every result: certified polyline, lengths consistent, pieces continuous."""
    assert isinstance(res, ExactPath)
    assert res.path_m.shape[1] == 2 and len(res.path_m) >= 200
    cert = certify(res.path_m, scen)
    assert cert.valid, cert.reason
    assert res.certificate.valid
    if len(scen.obstacles):
        assert cert.min_clearance_m >= -1e-9
    assert res.polyline_length_m == pytest.approx(path_length(res.path_m), rel=1e-12)
    assert res.length_m <= res.polyline_length_m + 1e-12
    assert res.polyline_length_m <= res.length_m * (1 + rel) + 1e-12
    # pieces join up from start to goal and sum to length_m
    pos = np.array(scen.start_m)
    for p in res.pieces:
        assert np.allclose(p.start_m, pos, atol=1e-9)
        pos = np.array(p.end_m)
    assert np.allclose(pos, scen.goal_m, atol=1e-9)
    assert sum(p.length_m for p in res.pieces) == pytest.approx(res.length_m, rel=1e-12)
    # arcs lie on their (inflated) obstacle
    for p in res.pieces:
        if isinstance(p, Arc):
            o = scen.obstacles[p.obstacle]
            assert p.radius_m == pytest.approx(o.radius_m + scen.clearance_m, rel=1e-12)
            assert np.allclose(p.center_m, o.center_m)


# --------------------------------------------------------------------- brute force


def brute_force(scen, n_circle=120, n_wall=30):
    """Independent upper bound: Dijkstra over a dense visibility graph.

    Nodes: start, goal, box corners, points sampled along the box sides, and points
    on each inflated circle at radius r / cos(pi / n) (a circumscribed polygon, so
    chords between neighbours stay outside). Edges: every pair whose segment is at
    exact distance >= r from every centre (nodes are all inside the box, which is
    convex). No tangent construction is used. Returns (length, polyline) or
    (inf, None).
    """
    lo, hi = scen.lower_m, scen.upper_m
    c, r = scen.centers_m, scen.inflated_radii_m
    pts = [np.array([scen.start_m, scen.goal_m])]
    pts.append(np.array([[lo[0], lo[1]], [hi[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]]]))
    f = (np.arange(n_wall) + 0.5) / n_wall
    for x in (lo[0], hi[0]):
        pts.append(np.stack([np.full(n_wall, x), lo[1] + f * (hi[1] - lo[1])], 1))
    for y in (lo[1], hi[1]):
        pts.append(np.stack([lo[0] + f * (hi[0] - lo[0]), np.full(n_wall, y)], 1))
    th = np.arange(n_circle) * 2 * np.pi / n_circle
    for ci, ri in zip(c, r):
        rr = ri / math.cos(math.pi / n_circle) * (1 + 1e-12)
        pts.append(ci + rr * np.stack([np.cos(th), np.sin(th)], 1))
    p = np.concatenate(pts)
    ok = np.all((p >= lo) & (p <= hi), axis=1)
    if len(r):
        ok &= np.all(np.hypot(*(p[:, None, :] - c[None]).transpose(2, 0, 1)) >= r, axis=1)
    assert ok[0] and ok[1]
    p = p[ok]
    i, j = np.triu_indices(len(p), 1)
    if len(r):
        good = np.ones(len(i), bool)
        for k0 in range(0, len(i), 100_000):
            sl = slice(k0, k0 + 100_000)
            good[sl] = np.all(segment_point_distance(p[i[sl]], p[j[sl]], c) >= r - 1e-12, axis=1)
        i, j = i[good], j[good]
    w = np.hypot(*(p[j] - p[i]).T) + 1e-300
    g = csr_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(len(p), len(p)))
    dist, pred = dijkstra(g, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return math.inf, None
    nodes = [1]
    while nodes[-1] != 0:
        nodes.append(pred[nodes[-1]])
    poly = p[nodes[::-1]]
    return float(path_length(poly)), poly


N_RANDOM = 48


def random_scene(rng, n_obs):
    """2-5 circles in a 4 x 3 box, scattered about the start-goal line (so that they
    block it), some crossing the sides, some overlapping."""
    while True:
        start = rng.uniform([0, 0], [0.8, 3])
        goal = rng.uniform([3.2, 0], [4, 3])
        normal = np.array([start[1] - goal[1], goal[0] - start[0]]) / np.hypot(*(goal - start))
        obs = []
        for _ in range(n_obs):
            cen = start + rng.uniform(0.15, 0.85) * (goal - start) + rng.normal(0, 0.5) * normal
            obs.append((tuple(cen), float(rng.uniform(0.25, 0.8))))
        try:
            return scene(obs, start, goal, bounds=((0, 4), (0, 3)), clearance=float(rng.uniform(0, 0.1)))
        except ScenarioError:
            continue


# --------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("d,r", [(2.0, 0.8), (1.0, 0.999), (3.0, 0.3), (1.5, 1.4)])
def test_one_circle_closed_form(d, r):
    scen = scene([((0.0, 0.0), r)], (-d, 0.0), (d, 0.0))
    res = exact_shortest_path(scen)
    expect = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    assert abs(res.length_m / expect - 1) <= 1e-9
    assert res.obstacles_touched == (0,)
    check_output(res, scen)


def test_one_circle_closed_form_with_clearance_and_offset_centre():
    # radius 0.5 + clearance 0.25, centred on the midpoint of an oblique start-goal line
    s, g = np.array([0.3, -1.1]), np.array([2.9, 1.7])
    mid = (s + g) / 2
    d, r = np.hypot(*(g - s)) / 2, 0.75
    scen = scene([(tuple(mid), 0.5)], s, g, clearance=0.25)
    res = exact_shortest_path(scen)
    expect = 2 * math.sqrt(d * d - r * r) + r * (math.pi - 2 * math.acos(r / d))
    assert abs(res.length_m / expect - 1) <= 1e-9
    check_output(res, scen)


def test_no_obstacle_is_straight_line():
    scen = scene([], (-4, -3), (3.5, 4.2))
    res = exact_shortest_path(scen)
    assert res.length_m == pytest.approx(math.hypot(7.5, 7.2), rel=1e-12)
    assert res.pieces == (Segment((-4.0, -3.0), (3.5, 4.2)),)
    assert res.polyline_length_m == pytest.approx(res.length_m, rel=1e-12)
    check_output(res, scen)


def test_circle_not_blocking_is_straight_line():
    scen = scene([((0.0, 2.0), 1.0), ((1.0, -1.5), 0.5)], (-3, 0), (3, 0))
    res = exact_shortest_path(scen)
    assert res.length_m == pytest.approx(6.0, rel=1e-12)
    assert len(res.pieces) == 1 and isinstance(res.pieces[0], Segment)
    check_output(res, scen)


def test_start_equals_goal_is_refused():
    # nothing to plan: an input error naming the goal, not a zero-length "valid" path
    with pytest.raises(ScenarioError, match="goal: 0 m from the start"):
        scene([((0.0, 2.0), 1.0)], (1, 0), (1, 0))  # the loader refuses
    scen = scene([((0.0, 2.0), 1.0)], (1, 0), (2, 0)).with_changes(goal_m=(1.0, 0.0))
    with pytest.raises(ScenarioError, match="goal: 0 m from the start"):
        exact_shortest_path(scen)  # and so does the solver, for a scenario built in Python


def test_start_on_circle_boundary():
    # start exactly on the inflated circle: the tangent from it has zero length
    scen = scene([((0.0, 0.0), 1.0)], (-1.0, 0.0), (2.0, 0.0))
    res = exact_shortest_path(scen)
    a = math.acos(1 / 2)  # goal tangent half-angle
    expect = math.sqrt(3) + (math.pi - a)
    assert res.length_m == pytest.approx(expect, rel=1e-9)
    check_output(res, scen)


# --------------------------------------------------------------------- brute force


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_random_scenes_against_brute_force(seed):
    rng = np.random.default_rng(1000 + seed)
    scen = random_scene(rng, n_obs=2 + seed % 4)
    bf_len, bf_path = brute_force(scen)
    try:
        res = exact_shortest_path(scen)
    except UnreachableError:
        # a valid path found by the brute force would contradict it
        assert bf_path is None
        return
    check_output(res, scen)
    assert bf_path is not None, "exact found a path the brute force could not (narrow gap?)"
    assert certify(bf_path, scen).valid
    # the exact optimum is a lower bound of every valid path, and the brute force
    # (which also has box corners and wall points as nodes) converges to it from above
    assert res.length_m <= bf_len + 1e-9
    assert bf_len <= res.length_m * (1 + 1e-3)


def test_brute_force_scene_set_is_not_trivial():
    """The random set covers wrapped circles, boundary-crossing circles and unreachable."""
    touched = crossing = unreachable = 0
    for seed in range(N_RANDOM):
        scen = random_scene(np.random.default_rng(1000 + seed), n_obs=2 + seed % 4)
        lo, hi = scen.lower_m, scen.upper_m
        c, r = scen.centers_m, scen.inflated_radii_m
        crossing += bool(np.any((c - r[:, None] < lo) | (c + r[:, None] > hi)))
        try:
            touched += len(exact_shortest_path(scen).obstacles_touched) > 0
        except UnreachableError:
            unreachable += 1
    assert touched >= 30 and crossing >= 10 and unreachable >= 1


# --------------------------------------------------------------------- overlaps, blocking


def test_two_overlapping_circles_closed_form():
    # union of two discs on the start-goal line: tangent, arc, top bitangent, arc, tangent
    L, e, r = 6.0, 0.6, 1.0
    scen = scene([((L / 2 - e, 0.0), r), ((L / 2 + e, 0.0), r)], (0, 0), (L, 0), bounds=((-1, 7), (-3, 3)))
    res = exact_shortest_path(scen)
    d = L / 2 - e
    expect = 2 * math.sqrt(d * d - r * r) + 2 * r * (math.pi / 2 - math.acos(r / d)) + 2 * e
    assert res.length_m == pytest.approx(expect, rel=1e-9)
    assert set(res.obstacles_touched) == {0, 1}
    check_output(res, scen)


def test_overlapping_cluster_against_brute_force():
    scen = scene([((2.0, 1.5), 0.7), ((2.6, 1.2), 0.6), ((1.5, 1.0), 0.5), ((2.3, 2.1), 0.4)],
                 (0.2, 1.4), (3.8, 1.6), bounds=((0, 4), (0, 3)), clearance=0.05)
    res = exact_shortest_path(scen)
    check_output(res, scen)
    bf, _ = brute_force(scen, n_circle=160)
    assert res.length_m <= bf + 1e-9 and bf <= res.length_m * (1 + 2e-3)


def test_contained_and_duplicate_circles_are_harmless():
    base = [((0.0, 0.0), 1.0)]
    extra = [((0.0, 0.0), 1.0), ((0.2, 0.1), 0.5), ((0.0, 0.0), 1.0)]
    a = exact_shortest_path(scene(base, (-2, 0.1), (2, -0.2)))
    scen = scene(base + extra, (-2, 0.1), (2, -0.2))
    b = exact_shortest_path(scen)
    assert b.length_m == pytest.approx(a.length_m, rel=1e-12)
    check_output(b, scen)


def test_tangent_blocked_by_another_circle():
    big = ((0.0, 0.0), 1.0)
    # the small circle sits on the start's upper tangent to the big one
    s, g = (-3.0, 0.0), (3.0, 0.0)
    alone = exact_shortest_path(scene([big], s, g))
    # put the blocker on the upper tangent segment, and a twin below so both sides are blocked
    seg = [p for p in alone.pieces if isinstance(p, Segment)][0]
    mid = (np.array(seg.start_m) + np.array(seg.end_m)) / 2
    blockers = [(tuple(mid), 0.2), ((mid[0], -mid[1]), 0.2)]
    scen = scene([big] + blockers, s, g)
    res = exact_shortest_path(scen)
    check_output(res, scen)
    assert res.length_m > alone.length_m + 1e-3
    # the path now has to use the blocker: it touches it
    assert 1 in res.obstacles_touched or 2 in res.obstacles_touched
    bf, _ = brute_force(scen, n_circle=160)
    assert res.length_m <= bf + 1e-9 and bf <= res.length_m * (1 + 2e-3)


# --------------------------------------------------------------------- the bounds


def _around_one_circle(s, g, c, r, below):
    """Length from s to g wrapping over (below=False) or under a circle; s left, g right."""
    def tangent(p, sign):
        v = np.array(p) - c
        d = np.hypot(*v)
        return math.sqrt(d * d - r * r), math.atan2(v[1], v[0]) + sign * math.acos(r / d)
    # the start (left) leaves ccw-going tangent on the lower side, etc.
    if below:
        ls, a_s = tangent(s, +1)
        lg, a_g = tangent(g, -1)
        sweep = np.mod(a_g - a_s, 2 * np.pi)  # ccw under the circle
    else:
        ls, a_s = tangent(s, -1)
        lg, a_g = tangent(g, +1)
        sweep = np.mod(a_s - a_g, 2 * np.pi)  # cw over the circle
    return ls + lg + r * sweep


def test_circle_crossing_top_forces_path_below():
    # the circle sticks out of the top side: the shorter way over it is cut off
    c, r = np.array([2.0, 1.6]), 0.7
    s, g = (0.5, 1.9), (3.5, 1.9)
    scen = scene([(tuple(c), r)], s, g, bounds=((0, 4), (0, 2)))
    res = exact_shortest_path(scen)
    over, under = _around_one_circle(s, g, c, r, False), _around_one_circle(s, g, c, r, True)
    assert over < under
    assert res.length_m == pytest.approx(under, rel=1e-9)
    assert np.min(res.path_m[:, 1]) == pytest.approx(c[1] - r, abs=1e-9)
    # without the top wall the path goes over
    free = exact_shortest_path(scene([(tuple(c), r)], s, g, bounds=((0, 4), (0, 3))))
    assert free.length_m == pytest.approx(over, rel=1e-9)
    check_output(res, scen)


def test_unconstrained_optimum_would_leave_the_box():
    # start and goal are below the centre; the short way under the circle runs below
    # y = 0 (the circle bottom is at -0.3): the box forces the way over
    c, r = np.array([2.0, 0.3]), 0.6
    s, g = (0.3, 0.1), (3.7, 0.1)
    scen = scene([(tuple(c), r)], s, g, bounds=((0, 4), (0, 3)))
    res = exact_shortest_path(scen)
    over, under = _around_one_circle(s, g, c, r, False), _around_one_circle(s, g, c, r, True)
    assert under < over
    assert res.length_m == pytest.approx(over, rel=1e-9)
    unbounded = exact_shortest_path(scene([(tuple(c), r)], s, g, bounds=((0, 4), (-3, 3))))
    assert unbounded.length_m == pytest.approx(under, rel=1e-9)
    assert np.min(unbounded.path_m[:, 1]) < 0
    check_output(res, scen)


def test_arc_grazing_a_wall_stays_in_the_box():
    # circle exactly touching the bottom side: the passage there has zero width, so
    # the path goes over; a circle 1e-6 m above the side: the path may pass under it,
    # and its polygon must not poke out of the box at the bottom point
    s, g = (0.2, 0.3), (3.8, 0.3)
    for cy in (0.6 + 1e-6, 0.6 + 1e-3):
        scen = scene([((2.0, cy), 0.6)], s, g, bounds=((0, 4), (0, 3)))
        res = exact_shortest_path(scen)
        check_output(res, scen)
        assert np.min(res.path_m[:, 1]) >= -1e-9
        assert np.min(res.path_m[:, 1]) < 0.01  # it does go under


def test_path_along_a_wall():
    # start and goal on the bottom side with a circle crossing it in between
    scen = scene([((2.0, -0.2), 0.6)], (0.0, 0.0), (4.0, 0.0), bounds=((0, 4), (0, 3)))
    res = exact_shortest_path(scen)
    check_output(res, scen)
    bf, _ = brute_force(scen, n_circle=200)
    assert res.length_m <= bf + 1e-9 and bf <= res.length_m * (1 + 2e-3)
    # a clear wall: the straight segment along the side is the answer
    scen2 = scene([((2.0, 1.5), 0.6)], (0.0, 0.0), (4.0, 0.0), bounds=((0, 4), (0, 3)))
    assert exact_shortest_path(scen2).length_m == pytest.approx(4.0, rel=1e-12)


def test_passage_between_circle_and_wall():
    # a circle crossing the left side and one crossing the right leave a gap in between
    scen = scene([((0.0, 1.5), 1.5), ((4.0, 1.5), 2.0)], (2.0, 0.1), (1.4, 2.9), bounds=((0, 4), (0, 3)))
    res = exact_shortest_path(scen)
    check_output(res, scen)
    bf, _ = brute_force(scen, n_circle=200)
    assert res.length_m <= bf + 1e-9 and bf <= res.length_m * (1 + 2e-3)


# --------------------------------------------------------------------- failures


def test_goal_enclosed_by_ring_is_unreachable():
    ring = [((2 + 1.0 * math.cos(a), 2 + 1.0 * math.sin(a)), 0.35) for a in np.linspace(0, 2 * np.pi, 12, endpoint=False)]
    scen = scene(ring, (0.2, 0.2), (2.0, 2.0), bounds=((0, 4), (0, 4)))
    with pytest.raises(UnreachableError, match="unreachable"):
        exact_shortest_path(scen)
    # one circle fewer opens the ring
    scen2 = scene(ring[1:], (0.2, 0.2), (2.0, 2.0), bounds=((0, 4), (0, 4)))
    check_output(exact_shortest_path(scen2), scen2)


def test_wall_of_circles_across_the_box_is_unreachable():
    wall = [((x, 1.5), 0.3) for x in np.arange(0.0, 4.01, 0.5)]
    scen = scene(wall, (2.0, 0.2), (2.0, 2.8), bounds=((0, 4), (0, 3)))
    with pytest.raises(UnreachableError):
        exact_shortest_path(scen)
    # the same wall, but with a gap at one end
    scen2 = scene(wall[:-1], (2.0, 0.2), (2.0, 2.8), bounds=((0, 4), (0, 3)))
    check_output(exact_shortest_path(scen2), scen2)


def test_one_circle_spanning_the_box_is_unreachable():
    scen = scene([((1.0, 1.5), 1.2)], (1.0, 0.1), (1.0, 2.9), bounds=((0, 2), (0, 3)))
    with pytest.raises(UnreachableError):
        exact_shortest_path(scen)


def test_unreachable_error_is_a_value_error_with_one_line():
    scen = scene([((1.0, 1.5), 1.2)], (1.0, 0.1), (1.0, 2.9), bounds=((0, 2), (0, 3)))
    with pytest.raises(ValueError) as info:
        exact_shortest_path(scen)
    assert "\n" not in str(info.value)


def test_bad_arguments():
    scen = scene([], (0, 0), (1, 1))
    with pytest.raises(ValueError):
        exact_shortest_path(scen, arc_step_rad=0.0)
    with pytest.raises(ValueError):
        exact_shortest_path(scen, min_points=1)
    inside = scen.with_changes(start_m=(9.0, 0.0))
    with pytest.raises(ScenarioError, match="start"):
        exact_shortest_path(inside)


# --------------------------------------------------------------------- polyline accuracy


def test_polyline_length_excess_is_quadratic_in_the_step():
    d, r = 2.0, 0.8
    scen = scene([((0.0, 0.0), r)], (-d, 0.0), (d, 0.0))
    excess = {}
    for step in (0.04, 0.01, 0.0025):
        res = exact_shortest_path(scen, arc_step_rad=step)
        check_output(res, scen)
        excess[step] = res.polyline_length_m - res.length_m
        arc = sum(p.length_m for p in res.pieces if isinstance(p, Arc))
        h = step / 2
        assert 0 <= excess[step] <= arc * (math.tan(h) / h - 1) * 1.0001
    assert excess[0.01] < 1e-5 * res.length_m
    assert excess[0.04] / excess[0.01] == pytest.approx(16, rel=0.3)
    assert excess[0.01] / excess[0.0025] == pytest.approx(16, rel=0.3)


def test_output_is_immutable_and_serialisable():
    scen = scene([((0.0, 0.0), 1.0)], (-2, 0.3), (2, 0))
    res = exact_shortest_path(scen)
    with pytest.raises(ValueError):
        res.path_m[0, 0] = 1.0
    d = res.to_dict()
    assert d["length_m"] == res.length_m and len(d["path_m"]) == len(res.path_m)
    assert d["valid"] is True


def test_thirty_obstacles_certifies():
    """The 30-obstacle case runs and certifies (its timing is in bench/scale.py)."""
    rng = np.random.default_rng(7)
    obs = []
    while len(obs) < 30:
        cen, rad = rng.uniform([0.3, 0.3], [5.7, 7.7]), rng.uniform(0.15, 0.35)
        if all(np.hypot(*(cen - np.array(c))) > rad + r2 - 0.05 for c, r2 in obs):
            obs.append((tuple(cen), float(rad)))
    scen = scene(obs, (0.2, 7.8), (5.8, 0.2), bounds=((0, 6), (0, 8)), clearance=0.1)
    res = exact_shortest_path(scen)
    check_output(res, scen)


# ----------------------------------------------------------------------------- scale (issue 10)


def _dense_segments_clear(P, Q, c, r, lo, hi):
    """The previous dense test: every segment against every centre, (S, K) at once."""
    from toolkit.exact import TOL_M

    return np.all(segment_point_distance(P, Q, c) >= r - TOL_M, axis=1)


def _dense_arcs_blocked(ci, start, sweep, owner, centre_angle, k):
    fc = np.full((k, k + 4), np.nan)
    slot = np.zeros(k, int)
    for o, a in zip(owner, centre_angle):
        fc[o, slot[o]] = a
        slot[o] += 1
    with np.errstate(invalid="ignore"):
        t = np.mod(fc[ci] - start[:, None], 2 * np.pi)
        return np.any((t > 0.0) & (t < sweep[:, None]), axis=1)


@pytest.mark.parametrize("seed, n", [(1, 20), (2, 60), (3, 120)])
def test_indexed_graph_gives_the_dense_results(monkeypatch, seed, n):
    """Same lengths, same graph as the dense (cubic-memory) visibility tests."""
    import toolkit.exact as ex
    from toolkit.generate import random_scenario

    L = math.sqrt(n * 1.7)
    sc = random_scenario(seed, n, bounds_m=(0, L, 0, L), start_m=(0.5, 0.5), goal_m=(L - 0.5, L - 0.5),
                         radius_range_m=(0.15, 0.45), max_tries=100_000)
    fast = exact_shortest_path(sc)
    monkeypatch.setattr(ex, "_segments_clear", _dense_segments_clear)
    monkeypatch.setattr(ex, "_arcs_blocked", _dense_arcs_blocked)
    dense = exact_shortest_path(sc)
    assert fast.length_m == dense.length_m
    assert (fast.graph_nodes, fast.graph_edges) == (dense.graph_nodes, dense.graph_edges)
    np.testing.assert_array_equal(fast.path_m, dense.path_m)


def test_segment_test_matches_dense_on_random_segments():
    """Random segments through a random field: the two-stage test equals the dense one."""
    import toolkit.exact as ex

    rng = np.random.default_rng(5)
    c = rng.uniform(0, 10, (80, 2))
    r = rng.uniform(0.1, 0.5, 80)
    P, Q = rng.uniform(0, 10, (30_000, 2)), rng.uniform(0, 10, (30_000, 2))
    Q[:5000] = P[:5000] + rng.normal(0, 0.3, (5000, 2))  # short ones too
    lo, hi = np.zeros(2), np.full(2, 10.0)
    got = ex._segments_clear(P, Q, c, r, lo, hi)
    want = _dense_segments_clear(P, Q, c, r, lo, hi)
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < len(got)  # both outcomes occur
