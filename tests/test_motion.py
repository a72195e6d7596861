"""The executed-motion certificate against an independent dense sampling of the exact arcs."""
import math

import numpy as np
import pytest

from toolkit.motion import arc_point_distance, arcs_from_commands, certify_motion
from toolkit.scenario import scenario_from_dict


def _dense_poses(pose0, vr, vl, dt, D, n=4000):
    """Poses at n sub-steps of every interval, integrated in closed form here (not the toolkit's code)."""
    out = []
    x, y, th = pose0
    for a, b in zip(vr, vl):
        v, w = (a + b) / 2, (a - b) / D
        s = np.linspace(0.0, dt, n)
        if abs(w) < 1e-15:
            xs, ys, ts = x + v * s * math.cos(th), y + v * s * math.sin(th), np.full_like(s, th)
        else:
            ts = th + w * s
            xs, ys = x + v / w * (np.sin(ts) - math.sin(th)), y - v / w * (np.cos(ts) - math.cos(th))
        out.append(np.stack([xs, ys], axis=1))
        x, y, th = xs[-1], ys[-1], ts[-1]
    return np.concatenate(out)


def _scene(obstacles, clearance=0.0, goal=(5.0, 5.0)):
    return scenario_from_dict({"bounds": {"x": [-10, 10], "y": [-10, 10]}, "start": [0, 0], "goal": list(goal),
                               "clearance": clearance,
                               "obstacles": [{"center": list(c), "radius": r} for c, r in obstacles]})


@pytest.mark.parametrize("seed", range(8))
def test_arc_distance_matches_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    vr, vl = rng.uniform(-0.6, 0.6, 12), rng.uniform(-0.6, 0.6, 12)
    vr[3] = vl[3]            # one straight interval
    vr[5], vl[5] = 0.4, -0.4  # one turn in place
    pose0, D, dt = (0.3, -0.2, 0.7), 0.39, 0.9
    arcs = arcs_from_commands(pose0, vr, vl, dt, D)
    pts = rng.uniform(-3, 3, (40, 2))
    exact = arc_point_distance(arcs, pts).min(axis=0)
    dense = _dense_poses(pose0, vr, vl, dt, D)
    sampled = np.sqrt(((dense[:, None, :] - pts[None]) ** 2).sum(-1)).min(axis=0)
    step = 0.6 * dt / 4000
    assert np.all(exact <= sampled + 1e-9)          # never more optimistic than the motion
    assert np.all(sampled - exact <= step + 1e-9)   # and tight up to the sampling step


def test_motion_between_samples_is_caught():
    # A quarter circle of radius 1 about (0, 1): both sample ends are far from an obstacle
    # that sits on the arc's bulge, which the chord between them misses.
    D, v = 0.4, 0.5
    w = v / 1.0
    vr, vl = v + w * D / 2, v - w * D / 2
    dt = (math.pi / 2) / w
    bulge = (math.sin(math.pi / 4), 1 - math.cos(math.pi / 4))
    scen = _scene([(bulge, 0.05)], goal=(1.0, 1.0))
    arcs = arcs_from_commands((0.0, 0.0, 0.0), [vr], [vl], dt, D)
    assert np.allclose(arcs.poses[-1, :2], (1.0, 1.0))
    cert = certify_motion(arcs, scen)
    assert not cert.valid and cert.min_clearance_m < 0 and cert.worst_obstacle == 0
    # the chord from (0, 0) to (1, 1) clears the same obstacle
    chord_gap = abs(bulge[0] - bulge[1]) / math.sqrt(2) - 0.05
    assert chord_gap > 0


def test_bounds_between_samples_and_goal():
    # From heading -pi/4, a counter-clockwise quarter circle of radius R ends at y = 0
    # again, bulging down to y = -R (1 - 1/sqrt 2) between the samples.
    D, v, R = 0.4, 0.5, 1.2
    w = v / R
    vr, vl = v + w * D / 2, v - w * D / 2
    dt = (math.pi / 2) / w
    scen = scenario_from_dict({"bounds": {"x": [-1, 5], "y": [-0.2, 5]}, "start": [0, 0], "goal": [3, 3],
                               "obstacles": []})
    arcs = arcs_from_commands((0.0, 0.0, -math.pi / 4), [vr], [vl], dt, D)
    assert arcs.poses[-1, 1] == pytest.approx(0.0, abs=1e-12)
    cert = certify_motion(arcs, scen, check_goal=False)
    assert not cert.valid
    assert cert.bounds_margin_m == pytest.approx(-(R * (1 - 1 / math.sqrt(2)) - 0.2), abs=1e-9)
    far = certify_motion(arcs, scen)
    assert "from the goal" in far.reason


def test_nan_never_passes():
    scen = _scene([((3.0, 3.0), 0.5)])
    arcs = arcs_from_commands((0.0, 0.0, 0.0), [0.5, 0.5], [0.5, 0.5], 1.0, 0.4)
    bad = type(arcs)(arcs.poses.copy(), arcs.v_mps, arcs.omega_radps, arcs.dt_s)
    bad.poses[1, 0] = np.nan
    assert not certify_motion(bad, scen, check_goal=False).valid


def test_motion_between_samples_is_caught_against_polygons():
    # The quarter circle of test_motion_between_samples_is_caught, with a small square
    # centred on its bulge: both samples and the chord are far from it, the arc goes through it.
    D, v = 0.4, 0.5
    w = v / 1.0
    vr, vl = v + w * D / 2, v - w * D / 2
    dt = (math.pi / 2) / w
    bx, by, h = math.sin(math.pi / 4), 1 - math.cos(math.pi / 4), 0.03
    scen = scenario_from_dict({"bounds": {"x": [-10, 10], "y": [-10, 10]}, "start": [0, 0], "goal": [1, 1],
                               "obstacles": [], "polygons": [{"vertices": [[bx - h, by - h], [bx + h, by - h],
                                                                          [bx + h, by + h], [bx - h, by + h]]}]})
    arcs = arcs_from_commands((0.0, 0.0, 0.0), [vr], [vl], dt, D)
    cert = certify_motion(arcs, scen)
    assert not cert.valid and "polygon 0" in cert.reason
    # the deepest point of the arc inside the square is its centre, 0.03 m from every edge
    assert cert.polygon_clearance_m == pytest.approx(-h, abs=2e-5)
    assert cert.min_clearance_m == cert.polygon_clearance_m


def test_near_straight_long_arc_is_not_over_reported():
    # R = v/omega ~ 3e11 m: the circle formula would cancel catastrophically (review finding).
    v, omega, dt = 1.0, 3.52e-12, 50.0
    arcs = type(arcs_from_commands((0, 0, 0), [1.0], [1.0], 1.0, 0.4))(
        np.array([[0.0, 0.0, 0.3], [0.0, 0.0, 0.0]]), np.array([v]), np.array([omega]), np.array([dt]))
    # the end pose, in closed form
    th1 = 0.3 + omega * dt
    end = (v / omega * (math.sin(th1) - math.sin(0.3)), -v / omega * (math.cos(th1) - math.cos(0.3)), th1)
    arcs.poses[1] = end
    q = np.array([[25.0, 0.3]])
    # dense points by the chord form p0 + v s sinc(w s / 2) (cos, sin)(th + w s / 2): no cancellation
    s = np.linspace(0.0, dt, 200001)
    half = omega * s / 2
    chord = v * s * np.sinc(half / np.pi)
    dense = np.stack([chord * np.cos(0.3 + half), chord * np.sin(0.3 + half)], axis=1)
    true = np.sqrt(((dense - q) ** 2).sum(-1)).min()
    assert arc_point_distance(arcs, q)[0, 0] <= true + 1e-9
