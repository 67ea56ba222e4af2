"""Results storage: one row per run (the results contract) plus one trajectory file per run.

Rows are appended as runs finish and every file is written atomically (temporary file in the
same folder, then ``os.replace``), so a killed run loses nothing that had finished.
Layout of a results folder::

    results.parquet, results.csv     all rows, columns in RESULT_COLUMNS order
    trajectories/<run_id>.parquet    per-sample trajectory of each run
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import pandas as pd

RESULT_COLUMNS = [
    "problem", "scenario", "scenario_options", "solver", "options", "mode", "status", "cost", "relaxed_cost", "gap",
    "switches", "switches_per_agent", "max_violation", "worst_constraint", "integral_violation", "min_distance", "eta",
    "mean_step_ms", "max_step_ms", "solve_s", "compile_s", "n_steps", "seed", "version", "started_at", "error",
]
"""The results contract: these names are public API (design.md); readers rely on them."""
EXTRA_COLUMNS = ["run_id"]
"""Columns beyond the contract that the harness writes (``run_id`` identifies a case for --resume)."""


class CorruptResults(ValueError):
    """A results folder that cannot be read back as it was written; nothing in it is changed."""


def _atomic_write(path: Path, write: Callable[[str], None]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file atomically (temporary file, then rename)."""
    def write(tmp: str) -> None:
        Path(tmp).write_text(text, encoding="utf-8")

    _atomic_write(Path(path), write)


def write_parquet_atomic(path: str | os.PathLike, frame: pd.DataFrame) -> None:
    """Write a DataFrame as Parquet atomically (temporary file, then rename)."""
    _atomic_write(Path(path), lambda p: frame.to_parquet(p, index=False))


def normalise(rows: pd.DataFrame) -> pd.DataFrame:
    """Rows with every contract column present, in contract order (missing values NaN)."""
    out = rows.reindex(columns=RESULT_COLUMNS + EXTRA_COLUMNS + [c for c in rows.columns
                                                                 if c not in RESULT_COLUMNS + EXTRA_COLUMNS])
    for col in ("options", "scenario_options", "switches_per_agent", "worst_constraint", "error", "version",
                "started_at", "status", "run_id"):
        out[col] = out[col].astype(object).where(out[col].notna(), "")
    return out


def _read_rows(path: Path) -> pd.DataFrame:
    try:
        return pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path, keep_default_na=True)
    except Exception as exc:  # noqa: BLE001 - pyarrow/pandas raise many types for a damaged file
        raise CorruptResults(f"{path}: unreadable ({type(exc).__name__}: {exc}); truncated or not a results file? "
                             "Nothing was changed: move it away or restore it") from None


def check_folder(directory: str | os.PathLike) -> pd.DataFrame:
    """The stored rows of a results folder, after checking it is intact (empty if it has none).

    Raises :class:`CorruptResults` naming the problem: an unreadable (e.g. truncated)
    results.parquet or results.csv, columns outside the contract, duplicate or missing run ids,
    an unreadable trajectory file. It only reads. (results.csv is a copy of results.parquet, which
    is written first: a run killed between the two leaves the CSV one row short, and the store
    rewrites it on open.)
    """
    directory = Path(directory)
    parquet, csv = directory / "results.parquet", directory / "results.csv"
    if not parquet.exists():
        if csv.exists():
            raise CorruptResults(f"{csv}: present without results.parquet (this harness writes both); "
                                 "nothing was changed: restore results.parquet or start a new folder")
        return pd.DataFrame(columns=RESULT_COLUMNS + EXTRA_COLUMNS)
    rows = _read_rows(parquet)
    unknown = [c for c in rows.columns if c not in RESULT_COLUMNS + EXTRA_COLUMNS]
    if unknown:
        raise CorruptResults(f"{parquet}: unknown columns {unknown} (not in the results contract); "
                             "nothing was changed")
    ids = rows["run_id"] if "run_id" in rows else pd.Series([""] * len(rows))
    if (ids.isna() | (ids.astype(str) == "")).any():
        raise CorruptResults(f"{parquet}: {int((ids.isna() | (ids.astype(str) == '')).sum())} rows without a run_id; "
                             "nothing was changed")
    dup = sorted(set(ids[ids.duplicated()]))
    if dup:
        raise CorruptResults(f"{parquet}: run_id {dup[0]!r} stored more than once; nothing was changed")
    import pyarrow.parquet as pq

    for run_id in ids:
        path = directory / "trajectories" / f"{run_id}.parquet"
        if path.exists():
            try:
                pq.read_metadata(path)
            except Exception as exc:  # noqa: BLE001
                raise CorruptResults(f"{path}: unreadable trajectory ({type(exc).__name__}: {exc}); "
                                     "nothing was changed") from None
    return rows


class ResultsStore:
    """A results folder that rows are appended to, one finished run at a time.

    Opening checks the folder (:func:`check_folder`): a damaged folder raises CorruptResults
    before anything is written. Temporary files left by a killed run are removed.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self._rows = check_folder(self.directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.trajectory_dir = self.directory / "trajectories"
        for stale in [*self.directory.glob(".*.tmp"), *self.trajectory_dir.glob(".*.tmp")]:
            stale.unlink(missing_ok=True)  # a rename that never happened: the file it was for is intact
        if len(self._rows) and not self._csv_matches():
            rows = self.rows
            _atomic_write(self.directory / "results.csv", lambda p: rows.to_csv(p, index=False))

    def _csv_matches(self) -> bool:
        try:
            return len(_read_rows(self.directory / "results.csv")) == len(self._rows)
        except (CorruptResults, FileNotFoundError):
            return False

    @property
    def run_ids(self) -> set[str]:
        """Run ids of the stored rows (what ``--resume`` skips)."""
        return set(self._rows["run_id"]) if "run_id" in self._rows else set()

    @property
    def rows(self) -> pd.DataFrame:
        return normalise(self._rows)

    def append(self, row: dict, trajectory: pd.DataFrame | None = None) -> None:
        """Store one finished run: its trajectory first, then the rows files.

        A run with the ``run_id`` of a stored one replaces it (row and trajectory): running the
        same case again into the same folder updates it instead of leaving a stale duplicate.
        """
        run_id = row.get("run_id") or ""
        path = self.trajectory_dir / f"{run_id}.parquet"
        if trajectory is not None and run_id:
            _atomic_write(path, lambda p: trajectory.to_parquet(p, index=False))
        elif run_id and path.exists():
            path.unlink()  # the new run of this case has no trajectory: do not leave the old one
        new = pd.DataFrame([row])
        if run_id and "run_id" in self._rows:
            self._rows = self._rows[self._rows["run_id"] != run_id]
        self._rows = new if self._rows.empty else pd.concat([self._rows, new], ignore_index=True)
        rows = self.rows
        _atomic_write(self.directory / "results.parquet", lambda p: rows.to_parquet(p, index=False))
        _atomic_write(self.directory / "results.csv", lambda p: rows.to_csv(p, index=False))
        self._rows = rows

    def trajectory(self, run_id: str) -> pd.DataFrame:
        """The stored trajectory of one run."""
        return pd.read_parquet(self.trajectory_dir / f"{run_id}.parquet")


def load_results(directory: str | os.PathLike) -> pd.DataFrame:
    """All rows of a results folder (Parquet, else CSV)."""
    directory = Path(directory)
    if (directory / "results.parquet").exists():
        return normalise(pd.read_parquet(directory / "results.parquet"))
    if (directory / "results.csv").exists():
        return normalise(pd.read_csv(directory / "results.csv"))
    raise FileNotFoundError(f"no results.parquet or results.csv in {directory}")
