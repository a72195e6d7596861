"""Safe output writes (DESIGN.md, "Outputs") and strict JSON in and out.

* :func:`check_output` is called on every output argument *before* the work starts: a
  path that cannot be written is an :class:`OutputError` (exit 2) up front, not after a
  long computation.
* :func:`write_bytes` / :func:`write_text`: ``-`` is stdout; a regular file (or a path
  that does not exist yet) is written atomically (temporary file in the same directory,
  fsync, rename; the mode a plain ``open()`` would give); a symlink writes its target
  (atomically when the target is a regular file) and stays a symlink; anything else
  (``/dev/null``, ``/dev/full``, a FIFO, a terminal) is written directly, never replaced.
  Error messages name the user's path, never the temporary file.
* :func:`dumps_json` writes strict JSON (non-finite floats become ``null``);
  :func:`loads_json` reads strict JSON: duplicate keys, ``NaN``/``Infinity``, integers
  too large for a float and nesting too deep are :class:`InputError` naming the place.
"""
from __future__ import annotations

import json
import math
import os
import stat
import sys
import tempfile
from pathlib import Path
from typing import Any

from .errors import InputError

__all__ = ["OutputError", "check_output", "check_output_dir", "write_bytes", "write_text", "write_json", "dumps_json",
           "loads_json", "read_json", "MAX_JSON_DEPTH"]

#: JSON nesting deeper than this is refused (a scenario needs 4 levels).
MAX_JSON_DEPTH = 64
#: Longest integer literal accepted (digits); longer ones overflow a float anyway.
_MAX_INT_DIGITS = 308


class OutputError(InputError):
    """An output path that cannot be written; the message names the user's path."""


def _why(exc: OSError) -> str:
    return exc.strerror or exc.__class__.__name__


def _existing_ancestor(p: Path) -> Path:
    """The nearest ancestor of ``p`` that exists (``p``'s parent first)."""
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def _resolve(text: str, where: str) -> tuple[Path, os.stat_result | None]:
    """The real path behind ``text`` (a symlink writes its target) and its stat (None when
    it does not exist yet); a directory or an unreadable path is an :class:`OutputError`."""
    real = Path(os.path.realpath(text))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        return real, None
    except OSError as exc:
        raise OutputError(f"{where}: {_why(exc)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{where}: is a directory")
    return real, st


def check_output(path: str | os.PathLike | None, option: str = "--out") -> None:
    """Refuse, before any work, an output ``path`` that cannot be written.

    ``None`` (option not given) and ``-`` (stdout) pass. The path must not be empty or a
    directory; an existing non-regular file (device, FIFO) must be writable; otherwise its
    directory must exist and be writable (a typo in a folder name is an error, not a new
    folder). Raises :class:`OutputError` naming ``option`` and the path.
    """
    if path is None:
        return
    text = os.fspath(path)
    if text == "":
        raise OutputError(f"{option}: empty path")
    if text == "-":
        return
    real, st = _resolve(text, f"{option}: {text}")
    if st is not None and not stat.S_ISREG(st.st_mode):
        if not os.access(real, os.W_OK):
            raise OutputError(f"{option}: {text}: not writable")
        return
    if st is not None and not os.access(real, os.W_OK):
        raise OutputError(f"{option}: {text}: not writable (permission denied)")
    folder = real.parent
    if not folder.exists():
        raise OutputError(f"{option}: {text}: directory {folder} does not exist")
    if not folder.is_dir():
        raise OutputError(f"{option}: {text}: {folder} is not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: {text}: directory {folder} is not writable")


def check_output_dir(path: str | os.PathLike | None, option: str = "--out") -> None:
    """Refuse, before any work, an output folder that is not a writable directory (or
    cannot be created under its nearest existing ancestor)."""
    if path is None:
        return
    text = os.fspath(path)
    if text == "":
        raise OutputError(f"{option}: empty path")
    real = Path(os.path.realpath(text))
    folder = real if real.exists() else _existing_ancestor(real)
    if not folder.is_dir():
        raise OutputError(f"{option}: {text}: {'is' if folder == real else str(folder) + ' is'} not a directory")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: {text}: directory {folder} is not writable")


def _open_mode() -> int:
    """The mode a plain ``open()`` gives a new file: 0666 & ~umask."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def _write_atomic(real: Path, data: bytes, shown: str) -> None:
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=real.parent)
    except OSError as exc:
        raise OutputError(f"{shown}: cannot write ({_why(exc)})") from None
    try:
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            try:  # an existing file keeps its mode; a new one gets open()'s
                mode = stat.S_IMODE(os.stat(real).st_mode)
            except FileNotFoundError:
                mode = _open_mode()
            os.chmod(tmp, mode)
            os.replace(tmp, real)
        except OSError as exc:
            raise OutputError(f"{shown}: cannot write ({_why(exc)})") from None
    except BaseException:  # also KeyboardInterrupt / SIGTERM: never leave the temp file
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _write_direct(real: Path, data: bytes, shown: str) -> None:
    try:
        with open(real, "wb") as fh:  # devices and FIFOs: no truncate-and-replace dance
            fh.write(data)
            fh.flush()
    except OSError as exc:
        raise OutputError(f"{shown}: cannot write ({_why(exc)})") from None


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` safely (see the module docstring)."""
    shown = os.fspath(path)
    if shown == "":
        raise OutputError("output: empty path")
    if shown == "-":
        try:
            sys.stdout.flush()
            stream = getattr(sys.stdout, "data", sys.stdout)  # the CLI's messages may be diverted
            out = getattr(stream, "buffer", None)
            if out is not None:
                stream.flush()
                out.write(data)
                out.flush()
            else:  # a text-only stream (pytest's capture)
                stream.write(data.decode("utf-8"))
                stream.flush()
        except OSError as exc:
            raise OutputError(f"-: cannot write to stdout ({_why(exc)})") from None
        return
    real, st = _resolve(shown, shown)
    if st is not None and not stat.S_ISREG(st.st_mode):
        _write_direct(real, data, shown)
    else:
        _write_atomic(real, data, shown)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` safely."""
    write_bytes(path, text.encode("utf-8"))


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by ``None`` (JSON ``null``)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    try:  # numpy scalars and arrays, without importing numpy here
        import numpy as np

        if isinstance(value, np.ndarray):
            return _finite(value.tolist())
        if isinstance(value, np.generic):
            return _finite(value.item())
    except ImportError:  # pragma: no cover
        pass
    return value


def dumps_json(data: Any, indent: int | None = 2) -> str:
    """Strict JSON text of ``data``: non-finite numbers become ``null``, never NaN/Infinity."""
    return json.dumps(_finite(data), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, data: Any) -> None:
    """Write ``data`` as strict, indented JSON, safely."""
    write_text(path, dumps_json(data))


# ----------------------------------------------------------------------------- strict reading


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        if key in out:
            raise InputError(f"{key}: duplicate key (each key may appear once)")
        out[key] = value
    return out


def _reject_constant(name: str):
    raise InputError(f"{name}: not a finite number (strict JSON has no NaN or Infinity)")


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > _MAX_INT_DIGITS:
        raise InputError(f"a {len(text.lstrip('-'))}-digit integer is too large (at most {_MAX_INT_DIGITS} digits)")
    return int(text)


def _parse_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise InputError(f"{text[:40]}: number out of range (overflows a float)")
    return v


def _depth_ok(text: str) -> None:
    """Refuse nesting deeper than MAX_JSON_DEPTH before the recursive parser sees it."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:  # a plain scan; strings are skipped so brackets inside them do not count
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_JSON_DEPTH:
                    raise InputError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels")
        elif ch in "]}":
            depth -= 1


def loads_json(text: str) -> Any:
    """Parse strict JSON; raises :class:`InputError` (one line) on anything else."""
    if text.count("[") + text.count("{") > MAX_JSON_DEPTH:
        _depth_ok(text)
    try:
        return json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_reject_constant,
                          parse_int=_parse_int, parse_float=_parse_float)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:  # belt and braces: _depth_ok should have caught it
        raise InputError(f"JSON nested deeper than {MAX_JSON_DEPTH} levels") from None


def read_json(path: str | os.PathLike, what: str = "file") -> Any:
    """Read and parse a strict JSON file; :class:`InputError` names the path."""
    p = os.fspath(path)
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a directory, expected a JSON {what}") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not UTF-8 text") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read ({_why(exc)})") from None
    except MemoryError:
        raise InputError(f"{p}: too large to read") from None
    try:
        return loads_json(text)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None
