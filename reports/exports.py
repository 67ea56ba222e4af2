"""The files a render writes beside its page: figures (SVG, PDF) in ``figures/`` and tables (CSV,
LaTeX) in ``tables/``.

A render replaces what the renders before it wrote there, and only that: the manifest
(``.report-files.json``) lists the files the last render wrote, and the journal
(``.report-files.pending``) names each file before it is written, so a render killed mid-way is
cleaned up by the next one (every file it had started is removed, none is kept and worked around
with a ``-2`` copy). Files are written atomically (a temporary file, then rename), through
:func:`benchmark.store.folder_files.write_atomic`.

Before a render removes or writes anything, :func:`check_exports` checks what is there: every
manifest and journal entry must be ``figures/NAME.svg|pdf`` or ``tables/NAME.csv|tex`` (no
``..``, not absolute), and ``figures/``, ``tables/`` and the files in them must be real folders and
regular files (no link to write through, no FIFO). Otherwise one line names the entry or file
(CorruptResults) and nothing is removed or written.
"""

from __future__ import annotations

import contextvars
import json
import os
from collections.abc import Callable
from pathlib import Path, PurePosixPath

from benchmark.store.folder_files import (
    CorruptResults,
    check_file,
    odd_entry,
    open_file,
    opened,
    remove_file,
    write_atomic,
)
from benchmark.store.inputs import MAX_FILE_BYTES
from benchmark.store.storage import atomic_write_text, sweep_temporary_files

__all__ = ["EXPORT_FOLDERS", "JOURNAL", "MANIFEST", "Exports", "check_exports", "write_export", "write_export_text"]

EXPORT_FOLDERS = {"figures": (".svg", ".pdf"), "tables": (".csv", ".tex")}
"""The folders a render writes beside the page, and the kinds of file it writes there."""
MANIFEST = ".report-files.json"
"""The list of figure and table files the last render wrote beside its page (relative paths)."""
JOURNAL = ".report-files.pending"
"""The files a render has started, one relative path a line, each written before its file: what a
render killed mid-way had written (removed by the next render)."""


def _entry(directory: Path, entry: object, source: Path) -> Path:
    """The file of one manifest or journal entry, if it is a figure or table file beside the page."""
    name = PurePosixPath(entry) if isinstance(entry, str) and "\\" not in entry and "\x00" not in entry else None
    if (
        name is None
        or name.is_absolute()
        or len(name.parts) != 2
        or name.parts[0] not in EXPORT_FOLDERS
        or name.suffix not in EXPORT_FOLDERS[name.parts[0]]
    ):
        raise CorruptResults(
            f"{source}: entry {str(entry)[:80]!r} is not a figure or table file of this render "
            "(figures/NAME.svg|pdf, tables/NAME.csv|tex); nothing was removed: delete the entry or the file"
        )
    path = directory / name.parts[0] / name.parts[1]
    check_file(path, folder=directory, what="figure or table")  # a link or FIFO there: refused
    return path


def _listed(directory: Path, name: str) -> list[object]:
    """The entries of the manifest (a JSON list) or of the journal (lines; a last line cut short by a
    kill is left out), [] if there is none."""
    source = directory / name
    try:
        with opened(source, folder=directory) as handle:
            text = handle.read(MAX_FILE_BYTES + 1).decode("utf-8")
    except FileNotFoundError:
        return []
    except (OSError, UnicodeDecodeError) as exc:
        raise CorruptResults(f"{source}: unreadable ({exc}); nothing was removed: delete it") from None
    if len(text) > MAX_FILE_BYTES:
        raise CorruptResults(f"{source}: larger than {MAX_FILE_BYTES:,} bytes; nothing was removed: delete it")
    if name == JOURNAL:
        return [line for line in text.split("\n")[:-1] if line]
    try:
        entries = json.loads(text)
    except ValueError:
        entries = None
    if not isinstance(entries, list):
        raise CorruptResults(
            f"{source}: not the list of files a render wrote; nothing was removed: delete it "
            "(the files it listed are then yours to remove)"
        )
    return entries


def check_exports(directory: str | os.PathLike) -> list[Path]:
    """The files the last render beside a page in ``directory`` wrote or started (manifest and
    journal), after every check (see the module): CorruptResults naming the first entry or file
    that fails, before anything is removed or written."""
    directory = Path(directory)
    for folder in EXPORT_FOLDERS:
        path = directory / folder
        kind = odd_entry(path) or (None if not path.exists() or path.is_dir() else "a file")
        if kind:
            raise CorruptResults(f"{path}: {kind} where the folder of {folder} belongs; nothing was written: move it")
        found = path.iterdir() if path.is_dir() else ()
        odd = next(((p, kind) for p in found if (kind := odd_entry(p))), None)
        if odd is not None:
            raise CorruptResults(
                f"{odd[0]}: {odd[1]}; a render writes none and follows none. Nothing was written: remove it"
            )
    listed = [(entry, directory / name) for name in (MANIFEST, JOURNAL) for entry in _listed(directory, name)]
    checked = [_entry(directory, entry, source) for entry, source in listed]
    return sorted({path for path in checked if path.exists()})


_CURRENT: contextvars.ContextVar[Exports | None] = contextvars.ContextVar("exports", default=None)


class Exports:
    """The export files of one render beside a page in ``directory`` (``with Exports(dir):``).

    Entering checks (:func:`check_exports`), then removes what the last render wrote or started and
    the temporary files of writers that are gone; :func:`write_export` inside records each file in
    the journal, then writes it atomically; leaving writes the manifest (the files this render
    wrote) and removes the journal.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.written: list[str] = []
        self._journal: int | None = None
        self._token: contextvars.Token | None = None

    def __enter__(self) -> Exports:
        for path in check_exports(self.directory):
            remove_file(path, folder=self.directory)
        if self.directory.is_dir():
            sweep_temporary_files(self.directory, tuple(EXPORT_FOLDERS))
        self._token = _CURRENT.set(self)
        return self

    def write(self, path: Path, write: Callable[[str], None]) -> None:
        """Name ``path`` in the journal, then write it (``write(tmp)`` fills a temporary file)."""
        relative = path.relative_to(self.directory).as_posix()
        _entry(self.directory, relative, self.directory / JOURNAL)
        if self._journal is None:
            self.directory.mkdir(parents=True, exist_ok=True)
            flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND
            self._journal = open_file(self.directory / JOURNAL, flags, folder=self.directory, what="journal")
        os.write(self._journal, f"{relative}\n".encode())
        write_atomic(path, write, folder=self.directory, what="figure or table")
        self.written.append(relative)

    def __exit__(self, *exc) -> None:
        if self._token is not None:
            _CURRENT.reset(self._token)
        if self._journal is not None:
            os.close(self._journal)
        if self.directory.is_dir():
            atomic_write_text(self.directory / MANIFEST, json.dumps(sorted(set(self.written))) + "\n")
            remove_file(self.directory / JOURNAL, folder=self.directory)


def write_export(path: Path, write: Callable[[str], None]) -> None:
    """Write a figure or table file: through the render's :class:`Exports` when ``path`` is one of its
    files, else atomically on its own."""
    session = _CURRENT.get()
    if session is not None and session.directory in path.parents:
        session.write(path, write)
    else:
        write_atomic(path, write)


def write_export_text(path: Path, text: str) -> None:
    """Write a text file (an SVG, a table) as :func:`write_export` does, UTF-8 encoded."""

    def write(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    write_export(path, write)
