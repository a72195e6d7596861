import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data"


@pytest.fixture
def paper_file() -> Path:
    return DATA / "paper_experiment1.json"


@pytest.fixture
def paper_dict(paper_file) -> dict:
    return json.loads(paper_file.read_text())


@pytest.fixture
def write_json(tmp_path):
    def write(data, name="scenario.json"):
        p = tmp_path / name
        p.write_text(json.dumps(data) if not isinstance(data, str) else data)
        return p

    return write


@pytest.fixture(scope="session")
def lane_scene():
    """A straight 7 m lane with one circle beside it, and its nominal trajectory at 0.7 of
    the wheel limits (the avoidance decision tests' scene)."""
    import numpy as np

    from toolkit.avoid.nominal import nominal_trajectory
    from toolkit.scenario import scenario_from_dict

    sc = scenario_from_dict({"name": "lane", "bounds": {"x": [0, 8], "y": [0, 4]}, "start": [0.5, 2.0],
                             "goal": [7.5, 2.0], "obstacles": [{"center": [5.0, 3.1], "radius": 0.4}]})
    path = np.column_stack([np.linspace(0.5, 7.5, 200), np.full(200, 2.0)])
    return sc, nominal_trajectory(path, sc, 0.7)[0]


@pytest.fixture(scope="session")
def polygon_corner():
    """A square polygon whose chain has dozens of discs, a path around its corner, and the
    robot's state 3 s in with a far, parked moving obstacle (the window NLP's disc-retry
    scene): ``(scenario, nominal trajectory, square vertices, t_s, pose, wheels, observation)``."""
    import numpy as np

    from toolkit.avoid.monitor import observe
    from toolkit.avoid.nominal import nominal_trajectory
    from toolkit.scenario import MovingObstacle, scenario_from_dict

    square = [[1.2, 0.95], [2.75, 0.95], [2.75, 3.5], [1.2, 3.5]]
    sc = scenario_from_dict({"name": "corner", "bounds": {"x": [0, 4.5], "y": [0, 4.5]}, "start": [0.3, 0.5],
                             "goal": [3.2, 4.0], "clearance": 0.1, "obstacles": [], "polygons": [{"vertices": square}]})
    nom = nominal_trajectory(np.array([[0.3, 0.5], [3.2, 0.5], [3.2, 4.0]]), sc, 0.7)[0]
    far = MovingObstacle(radius_m=0.1, center_m=(0.2, 4.2), speed_mps=0.0, heading_rad=0.0)
    t = 3.0
    s0 = nom.sample(t)[0]
    wheels = (s0[3] + 0.5 * s0[4] * 0.39, s0[3] - 0.5 * s0[4] * 0.39)
    return sc, nom, square, t, s0[:3], wheels, observe((far,), t, None)
