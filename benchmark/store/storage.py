"""Results storage: one row per run (the results contract) plus one trajectory file per run.

Rows are appended as runs finish and every file is written atomically (a temporary file of the
writer's own in the same folder, then ``os.replace``), so a killed run loses nothing that had
finished. One writer at a time holds the folder's lock (:mod:`benchmark.store.lock`). Layout of a
results folder::

    results.parquet, results.csv     all rows, columns in RESULT_COLUMNS order, dtypes COLUMN_DTYPES
                                     (the results contract: :mod:`benchmark.contract`)
    trajectories/<run_id>.parquet    per-sample trajectory of each run (TRAJECTORY_COLUMNS at least)
    plan.json, metadata.json         what the run was to do, and every invocation into the folder
    .lock                            held by the writer (benchmark.store.lock)

:func:`check_folder` is the one check of a folder that ``--resume``, ``report`` and a
:class:`ResultsStore` apply before they read or write anything.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pandas as pd

from ..contract import (
    COLUMN_DTYPES,
    EXTRA_COLUMNS,
    FLOAT_COLUMNS,
    INTEGER_COLUMNS,
    LATER_COLUMNS,
    RESULT_COLUMNS,
    TEXT_COLUMNS,
    TRAJECTORY_COLUMNS,
)
from .folder_files import TEMP_SUFFIX, CorruptResults, odd_entry, open_file, opened, remove_file, write_atomic
from .inputs import InputError, check_file_name, inside, loads_json, read_text
from .lock import FolderLock
from .steady_read import read_steady

__all__ = [
    "read_parquet",
    "RESULT_COLUMNS",
    "COLUMN_DTYPES",
    "TRAJECTORY_COLUMNS",
    "CorruptResults",
    "ResultsStore",
    "FolderCheck",
    "load_results",
    "check_folder",
    "inspect_folder",
    "normalise",
]


def json_default(value):
    """``json.dumps(..., default=json_default)``: numpy scalars and arrays as Python numbers and
    lists, anything else that JSON lacks (paths, timestamps) as its string."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    return str(value)


def _atomic_write(path: Path, write: Callable[[str], None], folder: str | os.PathLike | None = None) -> None:
    """Write through a temporary file named after this process (``.NAME.<pid>.XXXX.tmp``), then
    rename (:func:`benchmark.store.folder_files.write_atomic`: no link written through or replaced)."""
    write_atomic(path, write, folder=folder)


def atomic_write_text(path: str | os.PathLike, text: str, folder: str | os.PathLike | None = None) -> None:
    """Write a text file atomically (temporary file, then rename), inside ``folder`` (default: its parent)."""

    def write(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    _atomic_write(Path(path), write, folder)


def write_parquet_atomic(path: str | os.PathLike, frame: pd.DataFrame) -> None:
    """Write a DataFrame as Parquet atomically (temporary file, then rename)."""
    _atomic_write(Path(path), lambda p: frame.to_parquet(p, index=False))


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def sweep_temporary_files(directory: Path, folders: tuple[str, ...] = ("trajectories",)) -> list[Path]:
    """Remove the temporary files of writers that are gone (a rename that never happened: the file
    it was for is intact) in ``directory`` and its ``folders``; another live process's file is left
    alone. Returns what was removed."""
    removed = []
    found = [p for where in (directory, *(directory / f for f in folders)) for p in where.glob(f".*{TEMP_SUFFIX}")]
    for stale in found:
        parts = stale.name.split(".")
        pid = next((int(p) for p in parts[2:-1] if p.isdigit()), None)
        if pid is None or (pid != os.getpid() and not _pid_alive(pid)):
            remove_file(stale)
            removed.append(stale)
    return removed


def normalise(rows: pd.DataFrame) -> pd.DataFrame:
    """Rows with every contract column present, in contract order, of the contract's dtype
    (:data:`COLUMN_DTYPES`: integers stay integers when a row without a value is added)."""
    known = RESULT_COLUMNS + EXTRA_COLUMNS
    out = rows.reindex(columns=known + [c for c in rows.columns if c not in known])
    for col in INTEGER_COLUMNS:
        out[col] = pd.to_numeric(out[col], errors="coerce").round().astype("Int64")
    for col in FLOAT_COLUMNS:
        out[col] = pd.to_numeric(out[col], errors="coerce").astype("float64")
    for col in TEXT_COLUMNS:
        out[col] = out[col].astype(object).where(out[col].notna(), "").map(str).astype(object)
    return out


MAX_ROWS = 1_000_000
"""Most rows a results.parquet may hold, counted in its footer first: ten plans at the case limit,
about 1 GB once normalised (1.1 kB a row, measured); a few MB of Parquet can declare 40 M rows."""


def read_parquet(source: Any, columns: list[str] | None = None) -> pd.DataFrame:
    """A Parquet file (a path or an open binary file) as a frame, read on the calling thread.

    Arrow's CPU thread pool, once a read through a Python file object has used it, can abort the
    process at interpreter exit ("terminate called without an active exception", SIGABRT) after
    everything else finished; the files here are small, so nothing is lost by not using it."""
    return pd.read_parquet(source, columns=columns, use_threads=False)


def _read_rows(path: Path) -> pd.DataFrame:
    """The rows of results.parquet, after its footer said how many (at most :data:`MAX_ROWS`)."""
    import pyarrow.parquet as pq

    try:
        with opened(path) as handle:
            n_rows = pq.read_metadata(handle).num_rows
            if n_rows <= MAX_ROWS:
                handle.seek(0)
                return read_parquet(handle)
    except CorruptResults:
        raise
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many types for a damaged file
        raise CorruptResults(
            f"{path}: unreadable ({type(exc).__name__}: {exc}); truncated or not a results file? "
            "Nothing was changed: move it away or restore it"
        ) from None
    raise CorruptResults(
        f"{path}: declares {n_rows:,} rows, more than {MAX_ROWS:,} (benchmark.storage.MAX_ROWS); not read, "
        "nothing was changed: split the folder or move the file away"
    )


def _check_columns(rows: pd.DataFrame, path: Path) -> None:
    """Exactly the contract's columns, each of a dtype its contract type can come from."""
    unknown = [c for c in rows.columns if c not in RESULT_COLUMNS + EXTRA_COLUMNS]
    if unknown:
        raise CorruptResults(f"{path}: unknown columns {unknown} (not in the results contract); nothing was changed")
    missing = [c for c in RESULT_COLUMNS + EXTRA_COLUMNS if c not in rows.columns and c not in LATER_COLUMNS]
    if missing:
        raise CorruptResults(
            f"{path}: missing columns {missing} of the results contract (written by another "
            "version, or edited?); nothing was changed: start a new folder"
        )
    for col in [c for c in INTEGER_COLUMNS + FLOAT_COLUMNS if c in rows.columns]:
        values = rows[col]
        if (
            not (pd.api.types.is_numeric_dtype(values) and not pd.api.types.is_bool_dtype(values))
            and values.notna().any()
        ):
            raise CorruptResults(
                f"{path}: column {col!r} holds {values.dtype} values, the contract says numbers; nothing was changed"
            )
    for col in [c for c in TEXT_COLUMNS if c in rows.columns]:
        text = rows[col].dropna()
        if len(text) and not all(isinstance(v, str) for v in text):
            raise CorruptResults(
                f"{path}: column {col!r} holds non-text values, the contract says text; nothing was changed"
            )


def _check_run_ids(rows: pd.DataFrame, path: Path) -> None:
    ids = rows["run_id"]
    empty = ids.isna() | (ids.astype(str) == "")
    if empty.any():
        raise CorruptResults(f"{path}: {int(empty.sum())} rows without a run_id; nothing was changed")
    for run_id in ids:
        try:
            check_file_name(run_id, "run_id")
        except InputError as exc:
            raise CorruptResults(f"{path}: {exc}; nothing was changed") from None
    dup = sorted(set(ids[ids.duplicated()]))
    if dup:
        raise CorruptResults(f"{path}: run_id {dup[0]!r} stored more than once; nothing was changed")


def _same_values(a: pd.DataFrame, b: pd.DataFrame) -> tuple[int, str] | None:
    """The first (row, column) where two normalised row sets differ, None if they agree (numbers
    to 1e-12 relative, text exactly)."""
    for col in RESULT_COLUMNS + EXTRA_COLUMNS:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        if col in INTEGER_COLUMNS + FLOAT_COLUMNS:
            xf, yf = (
                pd.to_numeric(a[col]).to_numpy("float64", na_value=np.nan),
                pd.to_numeric(b[col]).to_numpy("float64", na_value=np.nan),
            )
            same = np.isclose(xf, yf, rtol=1e-12, atol=0.0, equal_nan=True)
        else:
            same = x.astype(str) == y.astype(str)
        if not same.all():
            return int(np.argmin(same)), col
    return None


def _published_next(stored: pd.DataFrame, csv: pd.DataFrame) -> bool:
    """Whether ``csv`` is ``stored`` and one more run (between the store's CSV write and its Parquet
    rename): a row of a new run id, or one that replaces the row of its run id, started at another
    time (an edited last row is not taken for one), moved to the end."""
    if len(csv) == 0 or len(csv) not in (len(stored), len(stored) + 1):
        return False
    last = csv.iloc[-1]
    old = stored[stored["run_id"] == last["run_id"]]
    replacing = len(csv) == len(stored)
    if len(old) != int(replacing) or (replacing and old["started_at"].iloc[0] == last["started_at"]):
        return False
    kept = stored[stored["run_id"] != last["run_id"]].reset_index(drop=True)
    return _same_values(kept, csv.iloc[:-1].reset_index(drop=True)) is None


def csv_state(directory: Path, rows: pd.DataFrame) -> str:
    """``"same"`` if results.csv holds exactly ``rows``; ``"ahead"`` if one more run (a writer
    between its two writes, or killed there: :func:`_published_next`); ``"behind"`` if all but the
    last (an earlier version killed between them); the store rewrites both. Otherwise a
    CorruptResults naming the first row and column that differ. Reads ``len(rows) + 2`` rows at most."""
    path = directory / "results.csv"
    if not path.exists():
        return "behind"  # a copy: written again on open
    try:  # text as written (an error message "None" stays a string), empty numbers as NaN
        with opened(path) as handle:
            csv = pd.read_csv(
                handle,
                keep_default_na=False,
                dtype={c: str for c in TEXT_COLUMNS},
                na_values={c: [""] for c in INTEGER_COLUMNS + FLOAT_COLUMNS},
                nrows=len(rows) + 2,
            )
    except CorruptResults:
        raise
    except Exception as exc:  # noqa: BLE001 - pandas raises many types for a damaged file
        raise CorruptResults(f"{path}: unreadable ({type(exc).__name__}: {exc}); nothing was changed") from None
    missing = [c for c in RESULT_COLUMNS + EXTRA_COLUMNS if c not in csv.columns and c not in LATER_COLUMNS]
    if missing or [c for c in csv.columns if c not in RESULT_COLUMNS + EXTRA_COLUMNS]:
        _differs(path, f"has other columns than results.parquet ({missing[:3] or 'extra ones'})")
    stored, csv = normalise(rows), normalise(csv)
    difference = _same_values(stored, csv) if len(csv) == len(stored) else None
    if len(csv) == len(stored) and difference is None:
        return "same"
    if _published_next(stored, csv):
        return "ahead"
    if len(csv) == len(stored) - 1 and _same_values(stored.iloc[:-1].reset_index(drop=True), csv) is None:
        return "behind"
    if len(csv) > len(stored) + 1:
        _differs(path, f"holds more than {len(stored) + 1} rows, results.parquet {len(stored)}")
    if len(csv) != len(stored):
        _differs(path, f"holds {len(csv)} rows, results.parquet {len(stored)}")
    assert difference is not None  # as many rows, and not the same ones
    row, col = difference
    _differs(
        path,
        f"row {row + 1}, column {col!r}: {csv[col].iloc[row]!r} where results.parquet has "
        f"{stored[col].iloc[row]!r} (edited?)",
    )
    return "differs"


def _differs(path: Path, why: str) -> NoReturn:
    raise CorruptResults(
        f"{path} {why}; it is a copy of results.parquet. Nothing was changed: restore it, "
        "or delete it and the next run into the folder writes it again"
    )


def _check_trajectory(path: Path) -> None:
    import pyarrow.parquet as pq

    try:
        with opened(path) as handle:
            names = set(pq.read_schema(handle).names)
    except CorruptResults:
        raise
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many types for a damaged file
        raise CorruptResults(
            f"{path}: unreadable trajectory ({type(exc).__name__}: {exc}); nothing was changed"
        ) from None
    missing = [c for c in TRAJECTORY_COLUMNS if c not in names]
    if missing:
        raise CorruptResults(f"{path}: not a trajectory of this harness (no columns {missing}); nothing was changed")


def _check_metadata(directory: Path) -> None:
    path = directory / "metadata.json"
    if not path.exists():
        return
    try:
        data = loads_json(read_text(path, "metadata", folder=directory), str(path))
    except InputError as exc:
        raise CorruptResults(f"{exc}; nothing was changed") from None
    invocations = data.get("invocations", []) if isinstance(data, dict) else None
    if not isinstance(invocations, list) or not all(isinstance(i, dict) for i in invocations):
        raise CorruptResults(
            f"{path}: not the metadata this harness writes (an object with a list of invocations); nothing was changed"
        )


def _read_pair(directory: Path) -> tuple[pd.DataFrame, str] | None:
    """The rows of results.parquet, checked, and the state of results.csv against them
    (:func:`csv_state`); None when the folder has no rows yet."""
    parquet = directory / "results.parquet"
    if not parquet.exists():
        if (directory / "results.csv").exists():
            raise CorruptResults(
                f"{directory / 'results.csv'}: present without results.parquet (this harness writes "
                "both); nothing was changed: restore results.parquet or start a new folder"
            )
        return None
    rows = _read_rows(parquet)
    _check_columns(rows, parquet)
    _check_run_ids(rows, parquet)
    return rows, csv_state(directory, rows)


@dataclass
class FolderCheck:
    """What :func:`check_folder` found: the stored rows, and the run ids of rows whose run had a
    trajectory (``n_steps`` > 0) that is no longer there."""

    rows: pd.DataFrame
    missing_trajectories: list[str] = field(default_factory=list)
    csv: str = "same"


def inspect_folder(directory: str | os.PathLike, metadata: bool = True) -> FolderCheck:
    """Check a results folder, reading only. Raises :class:`CorruptResults` naming the problem: an
    unreadable (e.g. truncated) results.parquet or results.csv, columns outside or missing from
    the contract or of the wrong type, a results.csv whose values differ from results.parquet,
    duplicate, missing or unsafe run ids, a trajectory that is unreadable or of another schema, a
    ``trajectories`` that is not a folder, a damaged metadata.json (unless ``metadata`` is False:
    the report shows such a file as a note)."""
    directory = Path(directory)
    trajectories = directory / "trajectories"
    entries = (
        [
            *directory.iterdir(),
            *(trajectories.iterdir() if trajectories.is_dir() and not trajectories.is_symlink() else ()),
        ]
        if directory.is_dir()
        else []
    )
    odd = next(((p, kind) for p in entries if (kind := odd_entry(p))), None)
    if odd is not None:  # a log or trajectory written through a link would land outside the folder; a FIFO blocks
        raise CorruptResults(f"{odd[0]}: {odd[1]}; this harness writes none. Nothing was changed")
    if trajectories.exists() and not trajectories.is_dir():
        raise CorruptResults(f"{trajectories}: a file where the folder of trajectories belongs; nothing was changed")
    if metadata:
        _check_metadata(directory)
    pair = read_steady(  # read again if a writer published while this read
        [directory / "results.parquet", directory / "results.csv"], lambda: _read_pair(directory), CorruptResults
    )
    if pair is None:
        return FolderCheck(pd.DataFrame(columns=RESULT_COLUMNS + EXTRA_COLUMNS))
    rows, csv = pair
    missing = []
    for run_id, n_steps in zip(rows["run_id"], pd.to_numeric(rows["n_steps"], errors="coerce")):
        path = trajectories / f"{run_id}.parquet"
        if path.exists():
            _check_trajectory(path)
        elif pd.notna(n_steps) and n_steps > 0:
            missing.append(run_id)
    return FolderCheck(rows, missing, csv)


def check_folder(directory: str | os.PathLike) -> pd.DataFrame:
    """The stored rows of an intact results folder (empty if it has none); see :func:`inspect_folder`.
    A row whose trajectory is missing is damage too (``--resume`` runs such cases again)."""
    found = inspect_folder(directory)
    if found.missing_trajectories:
        n = len(found.missing_trajectories)
        raise CorruptResults(
            f"{Path(directory) / 'trajectories'}: {n} run{'s' if n > 1 else ''} without "
            f"{'their' if n > 1 else 'its'} trajectory file (first: {found.missing_trajectories[0]}); "
            "nothing was changed: `miocp-bench run --resume DIR` runs them again"
        )
    return found.rows


def _csv_header(path: Path) -> list[str] | None:
    """The column names in the first line of a CSV file (None if there is none)."""
    import csv

    try:
        with opened(path) as raw, io.TextIOWrapper(raw, encoding="utf-8", newline="") as f:
            return next(csv.reader(f), None)
    except OSError:
        return None


def _append_csv_line(path: Path, row: pd.DataFrame, header: list[str] | None) -> bool:
    """Append one normalised row to results.csv as one write() on an append-only file (whole or
    not at all for a killed writer), if the file's ``header`` has the row's columns; False (nothing
    appended) when it has not, or when the write came out short (its file is then cut back)."""
    if header != list(row.columns):
        return False
    line = row.to_csv(index=False, header=False).encode("utf-8")
    fd = open_file(path, os.O_WRONLY | os.O_APPEND)
    try:
        size = os.fstat(fd).st_size
        if os.write(fd, line) == len(line):
            return True
        os.ftruncate(fd, size)
        return False
    except OSError:
        return False
    finally:
        os.close(fd)


class ResultsStore:
    """A results folder that rows are appended to, one finished run at a time, by one writer.

    Opening takes the folder's lock (:class:`benchmark.store.lock.FolderLock`: FolderBusy naming the
    live holder) and checks the folder (:func:`inspect_folder`): a damaged folder raises
    CorruptResults before anything is written. Rows whose trajectory is missing are dropped from
    :attr:`run_ids` (``missing_trajectories``), so that ``--resume`` runs them again. Temporary files
    of writers that are gone are removed. Close it (or use ``with``) to release the lock.
    """

    def __init__(self, directory: str | os.PathLike, command: str = ""):
        self.directory = Path(directory)
        self.lock = FolderLock(self.directory, command).acquire()
        try:
            found = inspect_folder(self.directory)
        except BaseException:
            self.lock.release()
            raise
        self._rows = found.rows
        self._normalised = False
        """Whether ``_rows`` is already :func:`normalise`'d (after the first append)."""
        self.missing_trajectories = found.missing_trajectories
        self.trajectory_dir = self.directory / "trajectories"
        self._csv_columns: list[str] | None = None
        """The header of results.csv as this store last wrote it (None: read it from the file)."""
        sweep_temporary_files(self.directory)
        if len(self._rows) and found.csv != "same":
            rows = self.rows
            _atomic_write(self.directory / "results.csv", lambda p: rows.to_csv(p, index=False))

    def close(self) -> None:
        """Release the folder's lock."""
        self.lock.release()

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def run_ids(self) -> set[str]:
        """Run ids of the stored rows that are complete (what ``--resume`` skips)."""
        return set(self._rows["run_id"]) - set(self.missing_trajectories) if "run_id" in self._rows else set()

    @property
    def rows(self) -> pd.DataFrame:
        return normalise(self._rows)

    def _trajectory_path(self, run_id: str) -> Path:
        check_file_name(run_id, "run_id")
        return inside(self.directory, self.trajectory_dir / f"{run_id}.parquet", "trajectory")

    def append(self, row: dict, trajectory: pd.DataFrame | None = None) -> None:
        """Store one finished run: its trajectory first, then results.csv, then results.parquet,
        whose rename publishes it (a reader sees the CSV one run ahead at most: :func:`csv_state`;
        the first row goes to the Parquet file first, as a CSV alone would be damage).

        A run with the ``run_id`` of a stored one replaces it (row and trajectory): running the
        same case again into the same folder updates it instead of leaving a stale duplicate.
        A row's ``run_id`` must be a safe file name (InputError otherwise, nothing written).
        """
        if not self.lock.held:
            raise RuntimeError(f"{self.directory}: the results store is closed")
        run_id = row.get("run_id")
        if not run_id:
            raise InputError(f"{self.directory}: a row without a run_id is not stored (every row needs one)")
        path = self._trajectory_path(run_id)
        if trajectory is not None:
            _atomic_write(path, lambda p: trajectory.to_parquet(p, index=False))
        elif path.is_file():
            remove_file(path)  # the new run of this case has no trajectory: do not leave the old one
        new = normalise(pd.DataFrame([row]))
        kept = self._rows if self._normalised else normalise(self._rows)
        replaced = "run_id" in kept and (kept["run_id"] == run_id).any()
        if replaced:
            kept = kept[kept["run_id"] != run_id]
        self.missing_trajectories = [r for r in self.missing_trajectories if r != run_id]
        rows = new if kept.empty else pd.concat([kept, new], ignore_index=True)  # two normalised: normalised
        parquet = self.directory / "results.parquet"
        first = not parquet.exists()
        if first:
            _atomic_write(parquet, lambda p: rows.to_parquet(p, index=False))
        self._write_csv(rows, new, rewrite=replaced or kept.empty)
        if not first:
            _atomic_write(parquet, lambda p: rows.to_parquet(p, index=False))
        self._rows, self._normalised = rows, True

    def _write_csv(self, rows: pd.DataFrame, new: pd.DataFrame, rewrite: bool) -> None:
        """results.csv as ``rows``: ``new`` appended as one line where it can be, else written again."""
        csv = self.directory / "results.csv"
        header = self._csv_columns if self._csv_columns is not None else _csv_header(csv)
        if rewrite or not _append_csv_line(csv, new, header):
            _atomic_write(csv, lambda p: rows.to_csv(p, index=False))
        self._csv_columns = list(rows.columns)

    def trajectory(self, run_id: str) -> pd.DataFrame:
        """The stored trajectory of one run."""
        with opened(self._trajectory_path(run_id)) as handle:
            return read_parquet(handle)


def load_results(directory: str | os.PathLike) -> pd.DataFrame:
    """All rows of a results folder, after the folder check (:func:`inspect_folder`: CorruptResults
    for a damaged folder; rows whose trajectory is missing are kept, without their figures, and a
    damaged metadata.json is the reader's to report). A
    folder without results.parquet is a FileNotFoundError."""
    directory = Path(directory)
    if not (directory / "results.parquet").exists():
        raise FileNotFoundError(f"no results.parquet in {directory}")
    return normalise(inspect_folder(directory, metadata=False).rows)
