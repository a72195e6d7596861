"""Provenance records: what produced a result (toolkit version, scenario, options).

Every JSON output of the CLI and every study CSV row carries :func:`provenance`'s
fields, so a number in a paper can be traced to the scenario content and the
settings that gave it. The scenario hash covers the scenario's canonical SI
content (what :func:`toolkit.scenario.scenario_to_dict` writes) without its
``name`` and ``description``: the same geometry and robot give the same hash
whatever the file's units or name.
"""
from __future__ import annotations

import hashlib
import json
import math
from typing import Any

__all__ = ["provenance", "scenario_sha256", "jsonable", "keyword_defaults"]


def scenario_sha256(scenario) -> str:
    """SHA-256 (hex) of the canonical JSON of ``scenario``'s SI content (name and description excluded)."""
    from .scenario import scenario_to_dict

    content = {k: v for k, v in scenario_to_dict(scenario).items() if k not in ("name", "description")}
    text = json.dumps(jsonable(content), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def provenance(scenario, **options: Any) -> dict:
    """``{"toolkit_version", "scenario", "scenario_sha256", "options"}`` for a result.

    ``options``: every setting that shaped the result (keyword name -> value),
    stored under ``"options"`` in strict-JSON form (see :func:`jsonable`), keys sorted.
    """
    from . import __version__

    return {"toolkit_version": __version__, "scenario": scenario.name,
            "scenario_sha256": scenario_sha256(scenario),
            "options": jsonable(dict(sorted(options.items())))}


def keyword_defaults(func, skip: tuple[str, ...] = (), **overrides: Any) -> dict:
    """The keyword-only parameters of ``func`` with their defaults (minus ``skip``),
    updated by ``overrides``: the settings a call used, for a provenance record."""
    import inspect

    params = inspect.signature(func).parameters
    out = {k: p.default for k, p in params.items()
           if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in skip}
    out.update(overrides)
    return out


def jsonable(value: Any) -> Any:
    """``value`` as strict JSON data: numpy scalars and arrays to Python, tuples to
    lists, non-finite floats to their names ("inf", "-inf", "nan"), callables and
    other objects to their qualified name or repr."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy scalar or array
        return jsonable(value.tolist())
    if callable(value):
        return getattr(value, "__qualname__", None) or repr(value)
    return repr(value)
