"""The scenarios bundled with the toolkit (``data/`` in the repository, ``toolkit.data`` when installed).

The build maps the repository's top-level ``data/`` folder to the package ``toolkit.data``, so an
installed toolkit reads its scenarios with :mod:`importlib.resources` from wherever it is installed.
Run from a source checkout without installing (``PYTHONPATH=.``), ``toolkit.data`` is not a
package, and the checkout's own ``data/`` beside ``toolkit/`` is used instead.

``bundled_path("paper_experiment1")`` is the file to load; ``resolve_scenario(arg)`` is what the
command line does with a SCENARIO argument: an existing path wins, otherwise a bundled name.
"""
from __future__ import annotations

import json
import os
import shutil
from importlib import resources
from pathlib import Path

from .errors import InputError

__all__ = ["BundledScenarioError", "bundled_dir", "bundled_names", "bundled_path", "resolve_scenario",
           "scenario_summary", "copy_bundled"]

_SUFFIX = ".json"


class BundledScenarioError(InputError):
    """A name that is neither an existing file nor a bundled scenario."""


def _root():
    """The bundled-data folder as an importlib.resources Traversable (or a Path in a checkout)."""
    try:
        return resources.files("toolkit.data")
    except ModuleNotFoundError:  # a source checkout on PYTHONPATH: data/ beside the package
        return Path(__file__).resolve().parent.parent / "data"


def _files() -> dict[str, Path]:
    """Bundled scenario name -> its file. Wheels install unzipped, so each file is on disk."""
    root = _root()
    if not root.is_dir():
        return {}
    return {e.name[: -len(_SUFFIX)]: Path(os.fspath(e)) for e in root.iterdir()
            if e.name.endswith(_SUFFIX) and e.is_file()}


def bundled_dir() -> Path:
    """The folder holding the bundled scenario files."""
    files = _files()
    return next(iter(files.values())).parent if files else Path(os.fspath(_root()))


def bundled_names() -> list[str]:
    """Names of the bundled scenarios (file stems), sorted."""
    return sorted(_files())


def bundled_path(name: str) -> Path:
    """The file of bundled scenario ``name`` (with or without ``.json``).

    Raises :class:`BundledScenarioError` listing the bundled names when there is none.
    """
    stem = name[: -len(_SUFFIX)] if name.endswith(_SUFFIX) else name
    files = _files()
    if stem not in files:
        listed = ", ".join(sorted(files)) if files else "none found"
        raise BundledScenarioError(f"{name}: no such file and no bundled scenario of that name "
                                   f"(bundled: {listed})")
    return files[stem]


def resolve_scenario(arg: str | os.PathLike) -> Path:
    """An existing path as given, else the bundled scenario named ``arg``."""
    p = Path(arg)
    if p.exists():
        return p
    return bundled_path(os.fspath(arg))


def scenario_summary(name: str) -> str:
    """One line about bundled scenario ``name``: its description's first sentence (or its name)."""
    try:
        data = json.loads(bundled_path(name).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "(unreadable)"
    text = data.get("description") or data.get("name") or ""
    first = text.strip().splitlines()[0] if text.strip() else ""
    cut = first.find(". ")
    return first[: cut + 1] if cut >= 0 else first


def copy_bundled(dest: str | os.PathLike, *, force: bool = False) -> list[Path]:
    """Copy every bundled scenario into folder ``dest`` (created); returns the files written.

    Refuses (``InputError``, nothing written) when a file of the same name exists, unless ``force``.
    """
    out = Path(dest)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    sources = [f for _, f in sorted(_files().items())]
    clashes = [out / s.name for s in sources if (out / s.name).exists()]
    if clashes and not force:
        raise InputError(f"{clashes[0]}: already exists ({len(clashes)} of the {len(sources)} files would be "
                         "overwritten; pass --force to overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for s in sources:
        shutil.copyfile(s, out / s.name)
        written.append(out / s.name)
    return written
