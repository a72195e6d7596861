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
