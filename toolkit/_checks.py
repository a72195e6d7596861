"""Shared validators: finite numbers, positive numbers, points, memory estimates.

Each raises :class:`FieldError` (an :class:`~toolkit.errors.InputError`) whose
``field`` names the argument and ``problem`` says what is wrong, so that a loader can
re-word the field in its own terms (``robot.sample_time`` for ``sample_time_s``).
"""
from __future__ import annotations

import math
import numbers
import os
from typing import Any

from .errors import InputError

__all__ = ["FieldError", "MAX_COORD_M", "MAX_EXTENT_M", "real", "positive", "non_negative", "point",
           "integer", "physical_memory_bytes", "check_memory", "safe_text"]

#: Largest coordinate magnitude (m) accepted: beyond it squared distances lose all
#: precision long before they overflow (1e9 m is 25 times the Earth's circumference).
MAX_COORD_M = 1e9
#: Largest extent (m) of the bounds: 1000 km, far beyond any robot's workspace; a
#: larger extent makes the planners' sampling and the certificate's tolerances absurd.
MAX_EXTENT_M = 1e6


class FieldError(InputError):
    """An invalid value: ``field`` (the argument's name) and ``problem`` (what is wrong)."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


def safe_text(text: Any, limit: int = 80) -> str:
    """``text`` for a one-line message: control characters escaped, length capped."""
    s = str(text)
    out = "".join(ch if ch.isprintable() else ch.encode("unicode_escape").decode("ascii") for ch in s)
    return out if len(out) <= limit else out[: limit - 3] + "..."


def _shown(value: Any) -> str:
    return safe_text(repr(value), 40)


def real(value: Any, field: str, *, limit: float | None = None) -> float:
    """A finite real number (not a bool) as float; ``|value| <= limit`` when given."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise FieldError(field, f"expected a number, got {_shown(value)}")
    try:
        v = float(value)
    except (OverflowError, ValueError):
        raise FieldError(field, "number out of range") from None
    if not math.isfinite(v):
        raise FieldError(field, f"must be finite, got {v}")
    if limit is not None and abs(v) > limit:
        raise FieldError(field, f"magnitude must be <= {limit:g}, got {v:g}")
    return v


def positive(value: Any, field: str, *, limit: float | None = None) -> float:
    v = real(value, field, limit=limit)
    if v <= 0:
        raise FieldError(field, f"must be > 0, got {v:g}")
    return v


def non_negative(value: Any, field: str, *, limit: float | None = None) -> float:
    v = real(value, field, limit=limit)
    if v < 0:
        raise FieldError(field, f"must be >= 0, got {v:g}")
    return v


def point(value: Any, field: str, *, limit: float | None = MAX_COORD_M) -> tuple[float, float]:
    """An (x, y) pair of finite numbers, as a tuple of floats."""
    try:
        n = len(value)
    except TypeError:
        n = -1
    if isinstance(value, (str, bytes, dict)) or n != 2:
        raise FieldError(field, f"expected [x, y], got {_shown(value)}")
    return (real(value[0], f"{field}[0]", limit=limit), real(value[1], f"{field}[1]", limit=limit))


def integer(value: Any, field: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (not a bool, not a float) within [minimum, maximum]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise FieldError(field, f"expected an integer, got {_shown(value)}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise FieldError(field, f"must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise FieldError(field, f"must be <= {maximum}, got {v}")
    return v


def physical_memory_bytes() -> int:
    """The machine's physical memory (bytes); 8 GiB when the OS does not say."""
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):  # pragma: no cover - non-POSIX
        return 8 << 30


def check_memory(field: str, n_bytes: float, what: str) -> None:
    """Refuse, up front, a request whose estimated memory ``n_bytes`` exceeds the machine's."""
    have = physical_memory_bytes()
    if not math.isfinite(n_bytes) or n_bytes > have:
        need = f"{n_bytes / 2**30:.3g} GiB" if math.isfinite(n_bytes) else "unbounded memory"
        raise FieldError(field, f"{what} would need at least {need}; this machine has {have / 2**30:.3g} GiB")
