"""What the wheel profiles execute (issue 10, W1): exact arcs of the CSV's wheel speeds.

For the exact path of `data/cluttered_28.json` and of a 30-circle random scene (the one of
tests/test_exact.py), at several sample times, prints per method: whether the profile is
labelled ok, the executed motion's smallest clearance and final distance to the goal
(toolkit.motion.certify_motion of the commands, continuous between samples), the
duration, and how many re-timings it took.

Run: python bench/executed.py [--ts 0.2 0.5 1 5]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _common import fmt_num, print_table  # noqa: E402

from toolkit.exact import exact_shortest_path  # noqa: E402
from toolkit.profile import certify_executed, make_profile  # noqa: E402
from toolkit.scenario import Robot, load_scenario, scenario_from_dict  # noqa: E402


def thirty_circles():
    rng = np.random.default_rng(7)
    obs = []
    while len(obs) < 30:
        cen, rad = rng.uniform([0.3, 0.3], [5.7, 7.7]), rng.uniform(0.15, 0.35)
        if all(np.hypot(*(cen - np.array(c))) > rad + r2 - 0.05 for c, r2 in obs):
            obs.append((tuple(cen), float(rad)))
    return scenario_from_dict({"name": "random-30-rng7", "bounds": {"x": [0, 6], "y": [0, 8]}, "start": [0.2, 7.8],
                               "goal": [5.8, 0.2], "clearance": 0.1,
                               "obstacles": [{"center": list(c), "radius": r} for c, r in obs]})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ts", type=float, nargs="*", default=[0.2, 0.5, 1.0, 5.0])
    args = ap.parse_args()
    rows = []
    for base in (load_scenario(ROOT / "data" / "cluttered_28.json"), thirty_circles()):
        path = exact_shortest_path(base).path_m
        for ts in args.ts:
            sc = base.with_changes(robot=Robot(**{**base.robot.__dict__, "sample_time_s": ts}))
            for method in ("toppra", "ruckig", "polyfit"):
                try:
                    prof, chk, info = make_profile(path, sc, method, **({"form": "parametric"} if method == "polyfit"
                                                                        else {}))
                except Exception as exc:  # a refusal is a row too
                    rows.append([base.name, ts, method, "error", "", "", "", "", f"{type(exc).__name__}: {exc}"[:60]])
                    continue
                mc = certify_executed(prof, sc)
                rows.append([base.name, ts, method, "ok" if chk.ok else "NOT ok", fmt_num(mc.min_clearance_m * 1e3, 2),
                             fmt_num(mc.goal_error_m * 1e3, 1), fmt_num(prof.duration_s, 1),
                             max(0, len(info.get("retiming", [1])) - 1), "; ".join(chk.reasons)[:60]])
    print_table(["scene", "Ts_s", "method", "label", "exec_clear_mm", "goal_err_mm", "duration_s", "retimes", "reason"],
                rows, title="executed motion of each wheel profile (exact arcs of the commands)",
                note="exec_clear_mm < 0: the robot enters a clearance; 'ok' requires >= 0 and goal error <= 10 mm")


if __name__ == "__main__":
    main()
