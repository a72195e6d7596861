"""Run the property-based suite (tests/test_properties.py) with a bigger hypothesis
profile and print, per CLI command, the cases run and their exit codes.

    PYTHONPATH=$PWD python bench/properties.py            # the nightly profile (20,000 per test, random)
    PYTHONPATH=$PWD python bench/properties.py --profile ci

The ``ci`` profile is what ``pytest`` runs by default (derandomized, repeatable).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="nightly", choices=("quick", "ci", "nightly"))
    ap.add_argument("-k", default=None, help="pytest -k expression (one command, say)")
    args = ap.parse_args()
    # test this checkout (an editable install elsewhere must not shadow it)
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    env = dict(os.environ, HYPOTHESIS_PROFILE=args.profile, PYTHONPATH=path)
    cmd = [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "tests/test_properties.py"]
    if args.k:
        cmd += ["-k", args.k]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rows = [ln for ln in r.stdout.splitlines() if " cases, exit codes " in ln]
    print(f"profile {args.profile}: {wall:.0f} s wall, pytest exit {r.returncode}")
    print("command | cases, exit codes")
    for ln in rows:
        print(ln)
    if r.returncode:
        print(r.stdout[-4000:], r.stderr[-2000:], sep="\n")
    return r.returncode


if __name__ == "__main__":
    sys.exit(main())
