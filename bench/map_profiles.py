"""Bench: wheel profiles on the polygon and map scenes, certified on what they execute.

Run:  /work/venv/bin/python bench/map_profiles.py

For ``data/office.json`` (the office occupancy grid), ``data/polygon_room.json`` and ten
seeded random polygon scenes (``toolkit.generate.random_polygon_scenario(seed)``, seeds
0-9, toppra and ruckig only), the exact optimum (``exact_shortest_path``) is timed with
toppra, ruckig and the paper's polyfit at Ts = 0.2 s and 0.5 s. Reported per run: whether the toolkit certifies the profile
(``check.ok``: wheel limits, re-integration, and the executed motion - exact arcs of the
sampled wheel speeds - against every polygon, map cell and circle), the toolkit's executed
clearance, the same clearance measured independently (``tests/executed_check.py``: the
CSV read back, arcs integrated in closed form, sampled every 1 mm, shapely distances to
the polygons and to map cells read from the PGM; the bound subtracts half the step, and
a margin below the 1 mm step's resolution is measured again every 20 um), the
duration, the number of re-timing attempts, and the wall time (one process; on a shared
machine the times are indicative). For a profile that is not certified the reason is
printed under the table.
"""
from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from _common import fmt_num, print_table  # noqa: E402
from executed_check import STEP_M, executed_samples, independent_clearance, read_csv  # noqa: E402

from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.generate import random_polygon_scenario  # noqa: E402
from toolkit.profile import make_profile, write_profile_csv  # noqa: E402
from toolkit.reference import NotMonotoneError  # noqa: E402
from toolkit.scenario import load_scenario, save_scenario  # noqa: E402

SCENES = ("office", "polygon_room")
RANDOM_SEEDS = range(10)
SAMPLE_TIMES_S = (0.2, 0.5)
METHODS = ("toppra", "ruckig", "polyfit")
FINE_STEP_M = 2e-5  # the independent re-measure of a margin thinner than STEP_M / 2


def run_one(path_m, scen, method):
    try:
        return make_profile(path_m, scen, method)
    except NotMonotoneError:  # the paper's y(x) needs a path monotone in x
        return make_profile(path_m, scen, method, form="parametric")


def independent_bound(prof, scen, file) -> float:
    """Independent lower bound on the executed clearance (m), finer where the margin is thin."""
    with tempfile.TemporaryDirectory() as tmp:
        write_profile_csv(prof, Path(tmp) / "p.csv")
        cols = read_csv(Path(tmp) / "p.csv")
    bound = independent_clearance(executed_samples(cols, scen.robot.wheel_base_m), file) - STEP_M / 2
    if -STEP_M / 2 < bound < 0:
        fine = executed_samples(cols, scen.robot.wheel_base_m, step_m=FINE_STEP_M)
        bound = independent_clearance(fine, file) - FINE_STEP_M / 2
    return bound


def scenes(tmp: Path):
    """(label, scenario file, methods) of the bench's scenes; random scenes saved under ``tmp``."""
    for name in SCENES:
        yield name, ROOT / "data" / f"{name}.json", METHODS
    for seed in RANDOM_SEEDS:
        file = tmp / f"random_{seed}.json"
        save_scenario(random_polygon_scenario(seed), file)
        yield f"random {seed}", file, METHODS[:2]


def main() -> int:
    rows, notes = [], []
    tmp_dir = tempfile.TemporaryDirectory()
    for name, file, methods in scenes(Path(tmp_dir.name)):
        base = load_scenario(file)
        path_m = exact_shortest_path(base).path_m
        for ts in SAMPLE_TIMES_S:
            scen = base.with_changes(robot=dataclasses.replace(base.robot, sample_time_s=ts))
            for method in methods:
                t0 = time.perf_counter()
                prof, check, info = run_one(path_m, scen, method)
                wall = time.perf_counter() - t0
                indep = independent_bound(prof, scen, file)
                ok = check.ok and (method == "polyfit" or info.get("timed_path_valid", True)) and \
                    info.get("fit_collision_free", True)
                rows.append([name, fmt_num(ts, 1), method, "yes" if ok else "NO",
                             fmt_num(info["executed"]["min_clearance_m"], 5), fmt_num(indep, 5),
                             "yes" if indep >= -1e-9 else "NO", fmt_num(prof.duration_s, 1),
                             str(len(info.get("retiming", []))) if method != "polyfit" else "-", fmt_num(wall, 2)])
                if not ok:
                    why = list(check.reasons)
                    if not info.get("fit_collision_free", True):
                        why.append(info["fit_message"])
                    notes.append(f"{name} Ts {ts} {method}: " + "; ".join(why))
    print_table(["scene", "Ts_s", "method", "certified", "exec_clear_m", "indep_clear_m", "indep_ok", "duration_s",
                 "attempts", "wall_s"], rows,
                title="Wheel profiles of the exact optimum on polygon and map scenes (clearance beyond the scene's)")
    tmp_dir.cleanup()
    for n in notes:
        print("  not certified: " + n)
    certified = [r for r in rows if r[3] == "yes"]
    print(f"\n{len(certified)} of {len(rows)} profiles certified; smallest executed margin among them "
          f"{min(float(r[4]) for r in certified):.5f} m (toolkit), independent bound {min(float(r[5]) for r in certified):.5f} m")
    # a run labelled certified whose independent check fails would be the worst bug: say so loudly
    bad = [r for r in rows if r[3] == "yes" and r[6] != "yes"]
    if bad:
        print(f"ERROR: {len(bad)} certified profile(s) fail the independent check")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
