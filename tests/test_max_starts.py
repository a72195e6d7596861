"""``ReplanNLP.solve(max_starts=...)`` (evade_early's one start): it caps the starts tried, a
stored continuation counts as one, and a start's disc retries do not count."""
import time

import numpy as np
import pytest

from toolkit.avoid.replan import BUDGET_SPENT, DISC_RETRY, ReplanNLP
from toolkit.avoid.types import Observation

NEED_M = 0.78


@pytest.fixture(scope="module")
def capped(lane_scene):
    """The lane with an obstacle head-on, and an NLP capped at 3 iterations: no start answers."""
    sc, traj = lane_scene
    obs = Observation(5.8, np.array([[5.6, 2.05]]), np.array([[-0.2, 0.0]]), np.array([0.2]))
    return sc, traj, obs, ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0, max_iter=3).prepare()


def _solve(capped, t, **kw):
    sc, traj, obs, nlp = capped
    s = traj.sample(t)[0]
    return nlp.solve(traj, obs, t, s[:3], (s[3], s[3]), NEED_M, sc, hints=(traj, traj), **kw)


@pytest.mark.parametrize("max_starts, names", [(None, ["plan", "hint0", "hint1"]), (1, ["plan"]),
                                               (2, ["plan", "hint0"])])
def test_max_starts_caps_the_starts(capped, max_starts, names):
    res = _solve(capped, 6.0, max_starts=max_starts)
    assert not res["ok"] and all(s["status"] == "Maximum_Iterations_Exceeded" for s in res["starts"])
    assert [s["start"] for s in res["starts"]] == names


def test_a_stored_continuation_is_the_one_start(capped):
    # a budget spent before the call: the start is kept for the next call, continued there first
    first = _solve(capped, 6.0, max_starts=1, deadline_s=time.perf_counter() - 1.0)
    assert [s["status"] for s in first["starts"]] == [BUDGET_SPENT] and capped[3].cont is not None
    res = _solve(capped, 6.2, max_starts=1, deadline_s=time.perf_counter() + 1e6)
    assert [s["start"] for s in res["starts"]] == ["continued"]
    capped[3].cont = None


def test_disc_retries_are_not_counted_as_starts(polygon_corner):
    """Three static slots for a polygon with dozens of chain discs: the first answer enters
    discs it was not given and is solved again with them, also with max_starts=1 (the retry
    is part of its start); the answer keeps the band from the polygon (shapely)."""
    import shapely

    sc, nom, square, t, pose, wheels, obs = polygon_corner
    nlp = ReplanNLP(sc.robot, n_obstacles=1, window_s=8.0, n_static=3).prepare()
    res = nlp.solve(nom, obs, t, pose, wheels, NEED_M, sc, static_margin_m=0.02, use_previous=False,
                    hints=(nom,), max_starts=1)
    names = [s["start"] for s in res["starts"]]
    assert names[0] == "plan" and len(names) >= 2 and all(n.startswith("plan" + DISC_RETRY) for n in names[1:])
    assert res["ok"]
    d = shapely.distance(shapely.Polygon(square), shapely.points(res["X"][:, :2]))
    assert float(d.min()) >= 0.1 + 0.02 - 1e-6
