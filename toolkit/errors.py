"""One error model for the whole toolkit (DESIGN.md, "Errors from Python").

Every error the toolkit raises on purpose derives from :class:`ToolkitError`:

* :class:`InputError` (a ``ValueError``): bad input, named by its field in one line
  (``obstacles[0].radius: must be > 0``). Raised by constructors and entry points,
  and for resource limits (a request that would need more memory than the machine
  has is refused up front with the number). The CLI maps it to exit 2.
* :class:`SolveError` (a ``RuntimeError``): a solve that cannot finish (a time law
  that toppra cannot find, a certificate that fails). The CLI maps it to exit 1.

Anything else escaping the toolkit is a bug (CLI exit 3).
"""
from __future__ import annotations

__all__ = ["ToolkitError", "InputError", "SolveError"]


class ToolkitError(Exception):
    """Root of every error the toolkit raises on purpose."""


class InputError(ToolkitError, ValueError):
    """Bad input or a resource limit; the message names the field in one line."""


class SolveError(ToolkitError, RuntimeError):
    """A solve that cannot finish; the message says why in one line."""
