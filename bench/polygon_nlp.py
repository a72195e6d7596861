"""Bench: the window NLP among polygons: how often its answers pass the certificate, and the runs.

Run:  python bench/polygon_nlp.py [--n 24] [--seed 0] [--polygon-seeds 1,2,3,4]
      [--slots 12,24,36] [--circles] [--office] [--review] [--timing 6,12,24,36,48] [--no-runs]

The encounters of ``bench/encounters.py`` (:func:`toolkit.avoid.study.run_encounters`:
one to three constant-velocity obstacles placed to breach N on the nominal run, seeded
``(seed, i)``), strategy ``auto``, iteration caps only (no decision budget: the rows repeat
exactly), one process. Scenes: ``random_polygon_scenario(s, n_polygons=16)`` (16 random
star-shaped polygons and 2 circles, 10 x 8 m) for each ``s`` of ``--polygon-seeds``,
encounter ``i`` on scene ``i mod len``; with ``--circles`` also the bundled circle scenes
of ``bench/encounters.py`` for comparison. ``--slots``: the window NLP's static slots on
polygon scenes (``nlp_polygon_slots``; circle scenes keep 6), one pass per value
(``default`` for the toolkit's default; on a toolkit without the setting only
``default`` runs).

Columns: NLP answers certified (every window answer of the NLP, re-optimisation, evasive
manoeuvre or return, checked by :func:`toolkit.geometry.certify` in
:func:`toolkit.avoid.replan.checked_option`: counted by wrapping that call, which decides
nothing here), the share refused, the share refused for a polygon or map cell; then the
runs: goal reached, safety kept (N and no contact), static clearance kept (the executed
motion, continuous), the least static clearance, and the NLP's time per IPOPT iteration
(ms, every start's time over its iterations: the cost that grows with the slots;
wall clock, one process, so a ratio between passes of one invocation is the figure to
quote, the absolute values depend on the machine's load). ``--office``: the same encounters
on the bundled office map (its occupied cells' edges are the chains). ``--review``: the
encounter a review found (the obstacles and path of ``tests/polygon_encounter.py``), with
the returns from a refuge attempted and refused. ``--timing``: the time per IPOPT
iteration for each slot count, every encounter run once per count, interleaved encounter by
encounter (wall clock in one process), with its ratio to the first count.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import toolkit.avoid.replan as replan  # noqa: E402
from toolkit.avoid.study import run_encounters  # noqa: E402
from toolkit.avoid.types import AvoidanceSettings  # noqa: E402
from toolkit.generate import random_polygon_scenario  # noqa: E402
from toolkit.scenario import save_scenario  # noqa: E402

from _common import fmt_num, print_table  # noqa: E402

CIRCLE_SCENES = tuple(str(ROOT / "data" / n) for n in ("paper_experiment1.json", "sparse_3.json", "cluttered_28.json"))


class Counts:
    """Certificates of NLP windows and IPOPT starts, counted by wrapping the calls."""

    def __init__(self):
        self.certified = self.refused = self.refused_polygon = 0
        self.iterations = 0
        self.solve_s = 0.0

    def install(self):
        certify, solve = replan.certify, replan.ReplanNLP.solve

        def counted_certify(path, scenario, *a, **k):
            cert = certify(path, scenario, *a, **k)
            self.certified += 1
            if not cert.valid:
                self.refused += 1
                self.refused_polygon += ("polygon" in cert.reason) or ("map cell" in cert.reason)
            return cert

        def counted_solve(nlp, *a, **k):
            res = solve(nlp, *a, **k)
            for st in res.get("starts") or ():
                if st["iterations"] > 0:
                    self.iterations += st["iterations"]
                    self.solve_s += st["time_s"]
            return res

        replan.certify, replan.ReplanNLP.solve = counted_certify, counted_solve
        return lambda: (setattr(replan, "certify", certify), setattr(replan.ReplanNLP, "solve", solve))


def polygon_scenes(seeds, folder: Path) -> tuple[str, ...]:
    out = []
    for s in seeds:
        path = folder / f"polygons16_seed{s}.json"
        save_scenario(random_polygon_scenario(s, 16, name=f"polygons16_seed{s}"), path)
        out.append(str(path))
    return tuple(out)


def one_pass(label: str, slots: str, scenes, n: int, seed: int) -> list:
    settings = {} if slots == "default" else {"nlp_polygon_slots": int(slots)}
    counts = Counts()
    restore = counts.install()
    t0 = time.perf_counter()
    try:
        rows = run_encounters(n, scenes, seed=seed, strategies=("none", "auto"), workers=1, **settings)
    finally:
        restore()
    auto = [r for r in rows if r["strategy"] == "auto"]
    pct = lambda k: fmt_num(100.0 * np.mean([bool(r[k]) for r in auto]), 1) + " %"  # noqa: E731
    ms_it = 1e3 * counts.solve_s / counts.iterations if counts.iterations else float("nan")
    return [label, slots, len(auto), counts.certified,
            fmt_num(100.0 * counts.refused / max(counts.certified, 1), 1) + " %",
            fmt_num(100.0 * counts.refused_polygon / max(counts.certified, 1), 1) + " %",
            pct("goal_reached"), pct("safety_kept"), pct("static_clearance_kept"),
            fmt_num(min(r["min_static_clearance_m"] for r in auto), 4), fmt_num(ms_it, 2),
            fmt_num(time.perf_counter() - t0, 0)]


def review_encounter(folder: Path) -> dict:
    """The encounter of the review (strategy auto, default settings): the returns from a
    refuge attempted and refused (counted by wrapping the controller's call), the outcome."""
    import toolkit.avoid.controller as controller
    from toolkit.avoid.simulator import run_avoidance
    from toolkit.scenario import load_scenario, scenario_from_dict, scenario_to_dict

    sys.path.insert(0, str(ROOT / "tests"))
    from polygon_encounter import MOVING_OBSTACLES, PATH_M

    d = scenario_to_dict(random_polygon_scenario(3, 16))
    d["moving_obstacles"] = MOVING_OBSTACLES
    save_scenario(scenario_from_dict(d), folder / "review.json")
    sc = load_scenario(folder / "review.json")
    tried = {"returns": 0, "refused": 0}
    resume = controller.resume_option

    def counted(*args, **kw):
        opt = resume(*args, **kw)
        tried["returns"] += 1
        tried["refused"] += "not certified" in opt.reason
        return opt

    controller.resume_option = counted
    try:
        s = run_avoidance(sc, np.array(PATH_M), strategy="auto").summary
    finally:
        controller.resume_option = resume
    return {"returns": tried["returns"], "refused": tried["refused"], "evasive": s["evasive_manoeuvres"],
            "goal reached": s["goal_reached"], "duration s": fmt_num(s["duration_s"], 1),
            "safety kept": s["safety_kept"], "min distance m": fmt_num(s["min_distance_m"], 3),
            "min static clearance m": fmt_num(s["min_static_clearance_m"], 4),
            "static kept": s["static_clearance_kept"]}


def timing(scenes, slots, n: int, seed: int) -> list:
    """Time per IPOPT iteration of the window NLP with each number of static slots: each
    encounter run once per slot count, the counts interleaved encounter by encounter so that
    the machine's load falls on all of them alike."""
    counts = {s: Counts() for s in slots}
    for i in range(n):
        for s in slots:
            restore = counts[s].install()
            try:
                run_encounters(1, scenes, seed=seed, strategies=("auto",), workers=1, indices=[i],
                               nlp_polygon_slots=s)
            finally:
                restore()
    base = counts[slots[0]].solve_s / max(counts[slots[0]].iterations, 1)
    return [[s, c.iterations, fmt_num(1e3 * c.solve_s / max(c.iterations, 1), 3),
             fmt_num(c.solve_s / max(c.iterations, 1) / base, 2)] for s, c in counts.items()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=24, help="encounters per pass (default 24)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--polygon-seeds", default="1,2,3,4", help="seeds of the polygon scenes (default 1,2,3,4)")
    ap.add_argument("--slots", default="default",
                    help="comma-separated nlp_polygon_slots values, or default (default: default)")
    ap.add_argument("--circles", action="store_true", help="also the bundled circle scenes (default off)")
    ap.add_argument("--timing", default="",
                    help="comma-separated slot counts: time one IPOPT iteration with each, on the same "
                         "encounters of the polygon scenes (default: not measured)")
    ap.add_argument("--office", action="store_true",
                    help="also the bundled office map (data/office.json), with the first --slots value (default off)")
    ap.add_argument("--review", action="store_true",
                    help="also the polygon encounter of the review (tests/polygon_encounter.py) (default off)")
    ap.add_argument("--no-runs", action="store_true", help="only the timing and the review (default off)")
    a = ap.parse_args(argv)
    slots = [s.strip() for s in a.slots.split(",") if s.strip()]
    if "nlp_polygon_slots" not in AvoidanceSettings.__dataclass_fields__:
        slots = ["default"]  # a toolkit from before the setting
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        scenes = polygon_scenes([int(s) for s in a.polygon_seeds.split(",")], Path(tmp))
        for s in ([] if a.no_runs else slots):
            out.append(one_pass("polygons", s, scenes, a.n, a.seed))
        if a.office and not a.no_runs:
            out.append(one_pass("office map", slots[0], (str(ROOT / "data" / "office.json"),), a.n, a.seed))
        if a.circles and not a.no_runs:
            out.append(one_pass("circles", "default", CIRCLE_SCENES, a.n, a.seed))
        review = review_encounter(Path(tmp)) if a.review else None
        timed = timing(scenes, [int(s) for s in a.timing.split(",")], a.n, a.seed) if a.timing else []
    load1 = os.getloadavg()
    print(f"bench/polygon_nlp.py {' '.join(sys.argv[1:] if argv is None else argv)}: "
          f"{time.perf_counter() - t0:.0f} s wall, one process (load average 1/5/15 min before "
          f"{load0[0]:.1f}/{load0[1]:.1f}/{load0[2]:.1f}, after {load1[0]:.1f}/{load1[1]:.1f}/{load1[2]:.1f})\n")
    if out:
        print_table(["scenes", "slots", "runs", "NLP windows", "refused", "for polygons", "goal", "safe",
                     "static kept", "min static m", "ms/iter", "wall s"], out,
                    note="strategy auto, iteration caps only; refused: the certificate of the NLP's window path "
                         "(continuous segments) failed; ms/iter: wall clock under the load above")
    if review:
        print()
        print_table(list(review), [list(review.values())],
                    title="the review's encounter (random_polygon_scenario(3, 16), 3 moving obstacles, its refined path)",
                    note="returns: attempts to return to the path from a refuge (each a window NLP solve), and those "
                         "refused by the certificate")
    if timed:
        print()
        print_table(["slots", "IPOPT iterations", "ms/iter", "ratio"], timed,
                    title="time per IPOPT iteration by static slots (the same encounters, interleaved)",
                    note="ratio: to the first slot count, in the same process")
    return 0


if __name__ == "__main__":
    sys.exit(main())
