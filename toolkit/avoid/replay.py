"""Recorded obstacle observations: the CSV that ``avoid --observations`` replays.

Columns ``t_s,id,x_m,y_m,radius_m`` (header required, any order, extra columns ignored), one
row per observation; ids are strings (stable over time); an obstacle may appear and
disappear (rows only while it is seen).
"""
from __future__ import annotations

import csv
import math
import os

from ..errors import InputError

__all__ = ["OBSERVATION_COLUMNS", "read_observations_csv", "write_observations_csv"]

OBSERVATION_COLUMNS = ("t_s", "id", "x_m", "y_m", "radius_m")


def read_observations_csv(path: str | os.PathLike) -> list[dict]:
    """The observations of a CSV file, sorted by time; a missing column or a non-finite
    number is an :class:`~toolkit.errors.InputError` naming the file, row and column."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        missing = [c for c in OBSERVATION_COLUMNS if c not in (reader.fieldnames or ())]
        if missing:
            raise InputError(f"{path}: missing column(s) {', '.join(missing)} (need {','.join(OBSERVATION_COLUMNS)})")
        out = []
        for row_no, row in enumerate(reader, start=2):
            rec: dict = {"id": (row["id"] or "").strip()}
            if not rec["id"]:
                raise InputError(f"{path}: row {row_no}: id is empty")
            for c in ("t_s", "x_m", "y_m", "radius_m"):
                try:
                    v = float(row[c])
                except (TypeError, ValueError):
                    raise InputError(f"{path}: row {row_no}: {c} is not a number: {row[c]!r}") from None
                if not math.isfinite(v) or (c == "radius_m" and v < 0) or (c == "t_s" and v < 0):
                    raise InputError(f"{path}: row {row_no}: {c} must be finite" + (" and >= 0" if c != "x_m" and c != "y_m" else ""))
                rec[c] = v
            out.append(rec)
    out.sort(key=lambda o: o["t_s"])
    return out


def write_observations_csv(observations, path: str | os.PathLike) -> None:
    """Write observations (dicts with the five columns) as a replayable CSV."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(OBSERVATION_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for o in observations:
            w.writerow({c: o[c] for c in OBSERVATION_COLUMNS})
