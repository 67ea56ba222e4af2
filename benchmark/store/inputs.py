"""Reading the files a run is given or finds (suite TOML, ``plan.json``, ``metadata.json``) within
limits: at most :data:`MAX_FILE_BYTES` read, or a plan's own limit (``--config /dev/zero`` ends
at once), at most :data:`MAX_NESTING` levels of tables and arrays (a file nested 5000 deep is refused, not a
RecursionError), and every stored name that becomes a file name checked by :func:`check_file_name`.
Each failure is an :class:`InputError` with one line naming the file and the limit.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any

from formulations.errors import MiocpBenchError

from .folder_files import CorruptResults, opened

MAX_FILE_BYTES = 4_000_000
"""Largest suite or metadata file read (plans: ``benchmark.plan.MAX_PLAN_BYTES``)."""
MAX_NESTING = 16
"""Deepest nesting of tables / arrays / objects (the harness's own files use 5)."""
MAX_NAME_CHARS = 200
"""Longest stored name that becomes part of a file name (suite, run id)."""
_FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=\-]*")


class InputError(MiocpBenchError, ValueError):
    """An input file too large, too deep, unreadable or not of the expected form."""


def read_text(
    path: str | Path,
    what: str,
    folder: str | Path | None = None,
    limit: int = MAX_FILE_BYTES,
    limit_name: str = "benchmark.store.inputs.MAX_FILE_BYTES",
) -> str:
    """The file's text, refusing more than ``limit`` bytes (read no further than that), the
    message naming the constant ``limit_name`` (plans have their own, sized from their case
    limit). A file of a results ``folder`` is opened by :func:`benchmark.store.folder_files.open_file`
    (inside it, no link: CorruptResults otherwise); a file the user named (``--config``) may be a
    link, but a FIFO or device is refused there too, not read."""
    path = Path(path)
    try:
        with opened(path if folder is not None else path.resolve(), folder=folder, what=what) as handle:
            data = handle.read(limit + 1)
    except CorruptResults as exc:
        if folder is not None:
            raise
        raise InputError(f"{path}: cannot read {what}: {str(exc).split(': ', 1)[-1]}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise InputError(f"{path}: {what} larger than {limit:,} bytes ({limit_name}); not read")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: {what} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None


def nesting(value: Any) -> int:
    """Depth of nested dicts and lists (a scalar is 0), without recursion."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is None:
            continue
        deepest = max(deepest, depth + 1)
        if deepest > MAX_NESTING:
            return deepest
        stack.extend((child, depth + 1) for child in children)
    return deepest


def _too_deep(source: str) -> InputError:
    return InputError(f"{source}: nested deeper than {MAX_NESTING} levels (benchmark.store.inputs.MAX_NESTING)")


def _check_nesting(value: Any, source: str) -> Any:
    if nesting(value) > MAX_NESTING:
        raise _too_deep(source)
    return value


def loads_json(text: str, source: str) -> Any:
    """JSON within the nesting limit (a document too deep for the parser is refused the same way)."""
    try:
        return _check_nesting(json.loads(text), source)
    except RecursionError:
        raise _too_deep(source) from None
    except ValueError as exc:
        raise InputError(f"{source}: not valid JSON: {exc}") from None


def loads_toml(text: str, source: str) -> dict:
    """TOML within the nesting limit; a syntax error names the line."""
    try:
        return _check_nesting(tomllib.loads(text), source)
    except RecursionError:
        raise _too_deep(source) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not valid TOML: {exc}") from None


def check_file_name(name: Any, what: str) -> str:
    """``name`` if it can be a file name inside a folder: letters, digits and ``_ . + = -``, not
    starting with a dot, at most :data:`MAX_NAME_CHARS` characters (so no separators, no ``..``)."""
    if not isinstance(name, str) or len(name) > MAX_NAME_CHARS or not _FILE_NAME.fullmatch(name):
        raise InputError(
            f"{what}: {str(name)[:80]!r} cannot be a file name (letters, digits and _ . + = -, "
            f"not starting with '.', at most {MAX_NAME_CHARS} characters)"
        )
    return name


def inside(directory: Path, path: Path, what: str) -> Path:
    """``path`` if it resolves inside ``directory`` (a symlink out of the folder is refused)."""
    root = directory.resolve()
    resolved = path.resolve()
    if resolved != root and root not in resolved.parents:
        raise InputError(f"{what}: {path} resolves outside {directory}; refused")
    return path
