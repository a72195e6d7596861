"""Checks that wait on work in progress on another branch; each goes when that work lands.

``plan(..., refine=True)`` on map scenes is being made valid on the branch ``mapplan``.
Until then the demo reports its office-map plan NOT valid and exits 1; the demo's tests
accept that exit only when it is the sole problem reported, and then xfail. Notebook 05's
last check (the refined plan is valid) fails for the same reason: only that assertion
failing is an xfail (it is the last check before the marker, so every other one ran).
"""
from __future__ import annotations

MAP_PLAN_PROBLEM = "path-toolkit demo: office: the refined plan is not valid"


def demo_fails_only_on_the_map_plan(returncode: int, stderr: str) -> bool:
    """True when the demo exited 1 and every line on stderr is the office map plan's problem."""
    lines = stderr.strip().splitlines()
    return returncode == 1 and bool(lines) and all(line.startswith(MAP_PLAN_PROBLEM) for line in lines)


#: notebook -> the message of its one pending assertion
NOTEBOOK_PENDING = {"05_maps.ipynb": "the refined plan is certified valid for every seed"}
