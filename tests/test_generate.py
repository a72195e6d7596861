"""generate.random_scenario: seeded, the asked obstacle count, free endpoints, in bounds."""
import numpy as np
import pytest

from toolkit.generate import random_scenario


@pytest.mark.parametrize("seed,n", [(0, 0), (1, 5), (7, 25)])
def test_random_scenario_is_seeded_counted_free_and_inside(seed, n):
    a, b = random_scenario(seed, n), random_scenario(seed, n)
    assert a == b  # same seed, same scene (frozen dataclasses compare by value)
    assert len(a.obstacles) == n
    c = np.array([o.center_m for o in a.obstacles]).reshape(-1, 2)
    r = np.array([o.radius_m for o in a.obstacles])
    xmin, xmax, ymin, ymax = a.bounds_m
    # every circle lies inside the bounds
    assert np.all(c[:, 0] - r >= xmin) and np.all(c[:, 0] + r <= xmax)
    assert np.all(c[:, 1] - r >= ymin) and np.all(c[:, 1] + r <= ymax)
    # start and goal are free: outside every circle inflated by the clearance
    for p in (a.start_m, a.goal_m):
        assert np.all(np.hypot(*(c - np.asarray(p)).T) >= r + a.clearance_m + 0.2)  # documented margin
        assert xmin <= p[0] <= xmax and ymin <= p[1] <= ymax
    if n > 1:  # circles do not overlap one another
        d = np.hypot(*(c[:, None, :] - c[None, :, :]).transpose(2, 0, 1))
        gap = d - r[:, None] - r[None, :]
        assert np.all(gap[~np.eye(n, dtype=bool)] >= 0.05)  # min_gap_m


def test_random_scenario_differs_across_seeds():
    a, b = random_scenario(1, 10), random_scenario(2, 10)
    assert a.obstacles != b.obstacles
