"""docs/scenario.schema.json: the bundled scenarios conform, malformed files do not, and the loader agrees."""
import copy
import json
from pathlib import Path

import pytest

from toolkit import InputError, scenario_from_dict

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parent.parent
SCHEMA = json.loads((ROOT / "docs" / "scenario.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
BUNDLED = sorted((ROOT / "data").glob("*.json"))
BASE = {"bounds": {"x": [0, 10], "y": [0, 10]}, "start": [1, 5], "goal": [9, 5],
        "obstacles": [{"center": [5, 5], "radius": 1.0}]}


def test_schema_is_a_valid_draft_2020_12_schema():
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


@pytest.mark.parametrize("path", BUNDLED, ids=[p.name for p in BUNDLED])
def test_bundled_scenarios_conform(path):
    VALIDATOR.validate(json.loads(path.read_text()))


def _with(change):
    d = copy.deepcopy(BASE)
    change(d)
    return d


VALID = {
    "minimal": BASE,
    "all keys, cm": _with(lambda d: d.update(
        name="x", description="y", units="cm", clearance=0.1, safety_distance=0.5,
        moving_obstacles=[{"center": [2, 2], "radius": 0.2, "speed": 0.5, "heading": 1.0}],
        robot={"wheel_radius": 0.1, "wheel_base": 0.4, "max_wheel_speed": 1, "max_wheel_accel": 2,
               "max_wheel_jerk": 9, "sample_time": 0.1})),
    "track": _with(lambda d: d.update(moving_obstacles=[{"radius": 0.2, "track": [[0, 1, 1], [2, 3, 3]]}])),
}

MALFORMED = {
    "unknown top-level key": _with(lambda d: d.update(colour="red")),
    "unknown obstacle key": _with(lambda d: d["obstacles"][0].update(height=2)),
    "unknown robot key": _with(lambda d: d.update(robot={"max_speed": 1})),
    "radius is a string": _with(lambda d: d["obstacles"][0].update(radius="1")),
    "radius is zero": _with(lambda d: d["obstacles"][0].update(radius=0)),
    "start has three numbers": _with(lambda d: d.update(start=[1, 5, 0])),
    "boolean as a number": _with(lambda d: d.update(clearance=True)),
    "unknown units": _with(lambda d: d.update(units="ft")),
    "goal missing": _with(lambda d: d.pop("goal")),
    "obstacles not a list": _with(lambda d: d.update(obstacles={"center": [5, 5], "radius": 1})),
    "track and speed": _with(lambda d: d.update(
        moving_obstacles=[{"radius": 0.2, "speed": 1, "track": [[0, 1, 1]]}])),
    "moving without heading": _with(lambda d: d.update(
        moving_obstacles=[{"radius": 0.2, "center": [1, 1], "speed": 1}])),
    "negative speed": _with(lambda d: d.update(
        moving_obstacles=[{"radius": 0.2, "center": [1, 1], "speed": -1, "heading": 0}])),
}


@pytest.mark.parametrize("name", VALID)
def test_valid_files_pass_schema_and_loader(name):
    VALIDATOR.validate(VALID[name])
    scenario_from_dict(VALID[name])


@pytest.mark.parametrize("name", MALFORMED)
def test_malformed_files_fail_schema_and_loader(name):
    assert not VALIDATOR.is_valid(MALFORMED[name]), name
    with pytest.raises(InputError):
        scenario_from_dict(MALFORMED[name])


def test_schema_leaves_room_for_polygons_and_maps():
    VALIDATOR.validate(_with(lambda d: d.update(polygons=[{"vertices": [[1, 1], [2, 1], [2, 2]]}])))
    no_bounds = _with(lambda d: d.update(map="office.yaml"))
    del no_bounds["bounds"]
    VALIDATOR.validate(no_bounds)  # a map may give the bounds
    assert not VALIDATOR.is_valid(_with(lambda d: d.update(polygons=[{"vertices": [[1, 1], [2, 1]]}])))
    bare = copy.deepcopy(BASE)
    del bare["bounds"]
    assert not VALIDATOR.is_valid(bare)  # neither bounds nor a map
