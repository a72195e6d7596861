"""Writing results: atomic file writes, the plan-result JSON, the wheel-profile CSV."""
from __future__ import annotations

import math
import os
from pathlib import Path

from ._io import check_output, write_json, write_text
from .errors import InputError, SolveError

__all__ = ["write_text_atomic", "write_json_atomic", "check_output"]


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` safely: a regular file atomically (temp file + fsync +
    rename, never half a file), a symlink's target, a device or FIFO directly, ``-`` to
    stdout. See :mod:`toolkit._io`; raises :class:`toolkit._io.OutputError` (an
    ``InputError``) naming ``path``.
    """
    write_text(path, text)


def write_json_atomic(path: str | os.PathLike, data) -> None:
    """Write ``data`` as indented strict JSON (non-finite numbers become null), safely."""
    write_json(path, data)


# ----------------------------------------------------------------------------- wheel-profile CSV
# (DESIGN.md "Wheel profile": one row per sample time, this exact header)

PROFILE_CSV_HEADER = "t_s,x_m,y_m,theta_rad,v_mps,omega_radps,v_right_mps,v_left_mps,w_right_radps,w_left_radps"


class ProfileCSVError(InputError):
    """A wheel-profile CSV that cannot be read: the message names the file and line."""


def profile_csv_text(profile) -> str:
    """The CSV text of a :class:`toolkit.profile.WheelProfile` (header + one row per sample)."""
    import numpy as np

    from .profile import PROFILE_COLUMNS, WheelProfile

    if not isinstance(profile, WheelProfile):
        raise InputError(f"profile: expected a WheelProfile, got {type(profile).__name__}")
    assert ",".join(PROFILE_COLUMNS) == PROFILE_CSV_HEADER
    rows = profile.as_array()
    if not np.all(np.isfinite(rows)):
        raise SolveError("the wheel profile has non-finite values: nothing written")
    lines = [PROFILE_CSV_HEADER]
    lines.extend(",".join(f"{v:.12g}" for v in row) for row in rows)
    return "\n".join(lines) + "\n"


def write_profile_csv(profile, path: str | os.PathLike) -> None:
    """Write ``profile`` as the wheel-profile CSV, atomically (no partial file on failure)."""
    write_text_atomic(path, profile_csv_text(profile))


def read_profile_csv(path: str | os.PathLike):
    """Read a wheel-profile CSV into a :class:`toolkit.profile.WheelProfile`.

    The header must be exactly :data:`PROFILE_CSV_HEADER`; raises :class:`ProfileCSVError`
    naming the file and line otherwise.
    """
    import numpy as np

    from .profile import WheelProfile

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProfileCSVError(f"{p}: cannot read ({exc.__class__.__name__})") from None
    lines = text.splitlines()
    if not lines or lines[0].strip() != PROFILE_CSV_HEADER:
        raise ProfileCSVError(f"{p}: line 1: expected the header {PROFILE_CSV_HEADER!r}")
    n_col = PROFILE_CSV_HEADER.count(",") + 1
    rows = []
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        if len(parts) != n_col:
            raise ProfileCSVError(f"{p}: line {i}: expected {n_col} values, got {len(parts)}")
        try:
            values = [float(x) for x in parts]
        except ValueError:
            raise ProfileCSVError(f"{p}: line {i}: not a number") from None
        if not all(math.isfinite(v) for v in values):
            raise ProfileCSVError(f"{p}: line {i}: not a finite number")
        rows.append(values)
    if not rows:
        raise ProfileCSVError(f"{p}: no data rows")
    try:
        return WheelProfile.from_array(np.array(rows))
    except ValueError as exc:
        raise ProfileCSVError(f"{p}: {exc}") from None


__all__ += ["PROFILE_CSV_HEADER", "ProfileCSVError", "profile_csv_text", "write_profile_csv", "read_profile_csv"]
