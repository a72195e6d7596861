"""Provenance records (toolkit.provenance): every JSON output says what produced it."""
import json
from pathlib import Path

import pytest

from toolkit import __version__
from toolkit.cli import main
from toolkit.provenance import jsonable, provenance, scenario_sha256
from toolkit.scenario import load_scenario, save_scenario

ROOT = Path(__file__).resolve().parent.parent
SPARSE = str(ROOT / "data" / "sparse_3.json")
PLAN = ["plan", SPARSE, "--algorithm", "pso", "--pop", "12", "--iters", "10", "--seed", "3"]


def _json(path):
    return json.loads(Path(path).read_text())


def _plan(tmp_path, name, *extra):
    out = tmp_path / name
    assert main([*PLAN, *extra, "--out", str(out)]) == 0
    return _json(out)


def test_plan_records_the_same_provenance_twice_and_each_changed_option(tmp_path):
    a, b = _plan(tmp_path, "a.json"), _plan(tmp_path, "b.json")
    assert a["toolkit_version"] == __version__
    assert a["scenario_sha256"] == b["scenario_sha256"] == scenario_sha256(load_scenario(SPARSE))
    assert a["options"] == b["options"]
    o = a["options"]
    assert (o["algorithm"], o["seed"], o["pop_size"], o["max_iter"], o["n_points"]) == ("pso", 3, 12, 10, 4)
    assert o["formulation"] == "penalty" and o["init"] == "free" and o["beta"] == 10.0 and o["refine"] is False
    assert o["algorithm_settings"]["w_max"] == 0.9  # the algorithm's defaults are recorded too
    for flag, value, key in [("--pop", "13", "pop_size"), ("--seed", "4", "seed"), ("--points", "5", "n_points"),
                             ("--iters", "11", "max_iter")]:
        c = _plan(tmp_path, f"{key}.json", flag, value)
        changed = {k for k in o if o[k] != c["options"][k]}
        assert changed == {key}, (flag, changed)
        assert c["options"][key] == int(value)
    deb = _plan(tmp_path, "deb.json", "--formulation", "deb")["options"]
    assert (deb["formulation"], deb["beta"]) == ("deb", 100.0)


def test_plan_python_records_algorithm_and_refine_settings():
    from toolkit.planning import plan

    scen = load_scenario(SPARSE)
    d = plan(scen, "mcpso", seed=0, pop_size=10, max_iter=4, w_max=0.8, refine=True,
             refine_options={"n_waypoints": 30}).to_dict()
    s = d["options"]["algorithm_settings"]
    assert s["w_max"] == 0.8 and s["w_min"] == 0.4 and s["chaos"] == "logistic"
    assert d["options"]["refine"] is True
    assert d["options"]["refine_settings"]["n_waypoints"] == 30
    assert d["options"]["refine_settings"]["formulation"] == "separating"
    json.dumps(d, allow_nan=False)  # strict JSON


def test_scenario_hash_is_over_the_si_content(tmp_path):
    cm = load_scenario(ROOT / "data" / "paper_experiment1.json")  # a file in cm
    save_scenario(cm.with_changes(name="renamed", description="another name, the same problem"), tmp_path / "m.json")
    m = load_scenario(tmp_path / "m.json")  # the same problem in m, renamed
    assert m.name != cm.name and scenario_sha256(m) == scenario_sha256(cm)
    assert scenario_sha256(cm.with_changes(clearance_m=cm.clearance_m + 0.01)) != scenario_sha256(cm)
    assert scenario_sha256(cm.with_changes(start_m=(0.76, 7.5))) != scenario_sha256(cm)
    h = scenario_sha256(cm)
    assert len(h) == 64 and int(h, 16) >= 0


def test_exact_records_its_settings(tmp_path):
    out = tmp_path / "ex.json"
    assert main(["exact", SPARSE, "--out", str(out)]) == 0
    d = _json(out)
    assert d["toolkit_version"] == __version__ and d["scenario"] == "sparse-3"
    assert d["scenario_sha256"] == scenario_sha256(load_scenario(SPARSE))
    assert d["options"] == {"arc_step_rad": 0.01, "min_points": 200}


def test_avoid_records_strategy_cruise_evade_and_jerk(tmp_path):
    scen = str(ROOT / "data" / "paper_experiment2.json")
    ex = tmp_path / "ex.json"
    assert main(["exact", scen, "--out", str(ex)]) == 0
    out = tmp_path / "av.json"
    code = main(["avoid", scen, "--from", str(ex), "--strategy", "rescale", "--cruise", "0.6", "--no-evade",
                 "--out", str(out)])
    assert code in (0, 1)
    d = _json(out)
    assert d["scenario_sha256"] == scenario_sha256(load_scenario(scen))
    o = d["options"]
    assert (o["strategy"], o["cruise_fraction"], o["evade"], o["jerk_limited"]) == ("rescale", 0.6, False, True)
    assert o["path"] == f"file {ex}"
    assert "events" in d and d["strategy"] == "rescale"  # the run's own summary is all there


def test_provenance_and_jsonable():
    import numpy as np

    scen = load_scenario(SPARSE)
    p = provenance(scen, b=np.float64(0.5), a=(1, 2), c=float("inf"), d=np.array([1, 2]))
    assert list(p) == ["toolkit_version", "scenario", "scenario_sha256", "options"]
    assert list(p["options"]) == ["a", "b", "c", "d"]
    assert p["options"] == {"a": [1, 2], "b": 0.5, "c": "inf", "d": [1, 2]}
    json.dumps(p, allow_nan=False)
    assert jsonable({"f": len}) == {"f": "len"}
    with pytest.raises(TypeError):
        provenance(scen, scenario="x")  # the record's own names cannot be overridden
