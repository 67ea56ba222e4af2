"""Every file the harness opens in a folder it writes goes through benchmark.store.folder_files: no link
followed, no FIFO waited for, no path leaving the folder, no write before the checks, and renders
that clean every file they started. Each test hashes every file under tmp_path (the folder and
what lies beside it) before and after, so a write through a link or outside the folder fails it."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

import reports
from benchmark.store.folder_files import CorruptResults, check_file, open_file, remove_file, write_atomic
from benchmark.store.inputs import InputError, read_text
from benchmark.store.lock import FolderLock
from reports.exports import JOURNAL, MANIFEST
from tests_helpers import QUICK_RUN_ARGS as QUICK
from tests_helpers import run_cli

TIMEOUT_S = 60
"""A command that waits on a FIFO fails the test instead of hanging it."""


def _hashes(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file's sha256, a link's target, a FIFO or folder as such (never opened)."""
    found = {}
    for where, folders, files in os.walk(root):
        for name in [*folders, *files]:
            path = Path(where) / name
            mode = os.lstat(path).st_mode
            if stat.S_ISLNK(mode):
                found[str(path)] = f"link to {os.readlink(path)}"
            elif stat.S_ISREG(mode):
                found[str(path)] = hashlib.sha256(path.read_bytes()).hexdigest()
            else:
                found[str(path)] = f"mode {stat.S_IFMT(mode):o}"
    return found


def _without_lock(hashes: dict[str, str]) -> dict[str, str]:
    return {p: h for p, h in hashes.items() if Path(p).name != ".lock"}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return run_cli(*args, timeout=TIMEOUT_S)


def _cli_process(*args: str) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("miocp-bench")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "miocp_bench"]
    path = os.pathsep.join(filter(None, [str(Path(__file__).parent), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONPATH": path}
    return subprocess.Popen([*cmd, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def _outside(tmp_path: Path, folder: Path) -> dict[str, str]:
    """The hashes of everything under tmp_path but ``folder``."""
    return {p: h for p, h in _hashes(tmp_path).items() if not Path(p).is_relative_to(folder)}


def _refused(proc: subprocess.CompletedProcess, *words: str) -> None:
    """Exit 2 with one line naming ``words``, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    for word in words:
        assert word in proc.stderr, (word, proc.stderr)


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished results folder of the QUICK runs, rendered once (copied by the tests that attack it)."""
    out = tmp_path_factory.mktemp("finished") / "out"
    proc = run_cli("run", *QUICK, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    reports.render(out)
    return out


def _copy(folder: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(folder, target, symlinks=True)
    (target / ".lock").unlink(missing_ok=True)
    return target


def _written(folder: Path) -> list[str]:
    return json.loads((folder / MANIFEST).read_text())


# ----------------------------------------------------------------------------- the one function
def test_open_file_refuses_paths_leaving_the_folder_links_and_fifos(tmp_path):
    folder, outside = tmp_path / "folder", tmp_path / "outside"
    (folder / "sub").mkdir(parents=True)
    outside.mkdir()
    (outside / "secret").write_text("keep")
    (folder / "link").symlink_to(outside / "secret")
    (folder / "dangling").symlink_to(outside / "created")
    (folder / "linked_dir").symlink_to(outside)
    os.mkfifo(folder / "fifo")
    before = _hashes(tmp_path)
    for path, words in [
        (folder / ".." / "outside" / "secret", "an absolute path or"),
        (outside / "secret", "an absolute path or"),
        (folder / "link", "a symbolic link"),
        (folder / "linked_dir" / "secret", "a symbolic link where a folder"),
        (folder / "fifo", "a FIFO, not a regular file"),
        (folder / "sub", "a folder, not a regular file"),
    ]:
        for flags in (os.O_RDONLY, os.O_WRONLY | os.O_TRUNC, os.O_RDWR | os.O_CREAT):
            with pytest.raises(CorruptResults, match=words):
                open_file(path, flags, folder=folder)
    with pytest.raises(CorruptResults, match="a symbolic link"):
        open_file(folder / "dangling", os.O_WRONLY | os.O_CREAT, folder=folder)  # creates nothing through it
    for path in (folder / "link", folder / "dangling", folder / "fifo", folder / "linked_dir" / "x"):
        with pytest.raises(CorruptResults):
            write_atomic(path, lambda tmp: Path(tmp).write_text("written"), folder=folder)
        with pytest.raises(CorruptResults):
            remove_file(path, folder=folder)
    assert _hashes(tmp_path) == before
    write_atomic(folder / "sub" / "new" / "file.txt", lambda tmp: Path(tmp).write_text("ok"), folder=folder)
    assert check_file(folder / "sub" / "new" / "file.txt", folder=folder)
    assert not check_file(folder / "missing", folder=folder)
    assert [p.name for p in (folder / "sub" / "new").iterdir()] == ["file.txt"]  # no temporary file left


def test_a_suite_file_may_be_a_link_but_a_fifo_is_not_read(tmp_path):
    real = tmp_path / "real.toml"
    real.write_text("a = 1\n")
    (tmp_path / "linked.toml").symlink_to(real)
    assert read_text(tmp_path / "linked.toml", "suite file") == "a = 1\n"  # the user named it
    os.mkfifo(tmp_path / "fifo.toml")
    with pytest.raises(InputError, match="a FIFO"):
        read_text(tmp_path / "fifo.toml", "suite file")
    with pytest.raises(CorruptResults, match="a symbolic link"):
        read_text(tmp_path / "linked.toml", "plan", folder=tmp_path)  # a file of a results folder


# ----------------------------------------------------------------------------- the lock
@pytest.mark.parametrize("dangling", [False, True], ids=["existing-target", "dangling"])
def test_a_linked_lock_is_refused_and_its_target_untouched(finished, tmp_path, dangling):
    folder = _copy(finished, tmp_path)
    target = tmp_path / "elsewhere.txt"
    if not dangling:
        target.write_text("keep me")
    (folder / ".lock").symlink_to(target)
    before = _hashes(tmp_path)
    for args in (["run", "--resume", str(folder)], ["report", str(folder)], ["run", *QUICK, "--out", str(folder)]):
        _refused(_cli(*args), ".lock", "a symbolic link")
    with pytest.raises(CorruptResults, match="a symbolic link"):
        FolderLock(folder, "test").acquire()
    assert _hashes(tmp_path) == before  # the target neither truncated nor created, the folder unchanged


# ----------------------------------------------------------------------------- the report's files
def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim.svg"
    victim.write_text("<svg>mine</svg>")
    return victim


@pytest.mark.parametrize(
    "entry",
    [
        "../victim.svg",
        "figures/../../victim.svg",
        "figures/../../victim",
        "ABSOLUTE",
        "tables/../../victim.svg",
        "figures/sub/x.svg",
    ],
)
def test_a_manifest_entry_leaving_the_folder_is_refused_and_nothing_deleted(finished, tmp_path, entry):
    folder = _copy(finished, tmp_path)
    victim = _victim(tmp_path)
    entry = str(victim) if entry == "ABSOLUTE" else entry
    (folder / MANIFEST).write_text(json.dumps([*_written(folder), entry]))
    before = _hashes(tmp_path)
    for args in (["report", str(folder)], ["run", "--resume", str(folder)]):
        _refused(_cli(*args), MANIFEST, entry[:40])
    assert _hashes(tmp_path) == before  # neither the victim nor any file the manifest lists was deleted


def test_a_manifest_entry_that_is_a_link_is_refused_and_its_target_kept(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    victim = _victim(tmp_path)
    (folder / "figures" / "mine.svg").symlink_to(victim)
    (folder / MANIFEST).write_text(json.dumps([*_written(folder), "figures/mine.svg"]))
    before = _hashes(tmp_path)
    _refused(_cli("report", str(folder)), "mine.svg", "a symbolic link")
    assert _hashes(tmp_path) == before


@pytest.mark.parametrize("where", ["figures", "tables"])
@pytest.mark.parametrize("dangling", [False, True], ids=["existing-target", "dangling"])
def test_a_link_among_figures_or_tables_is_not_written_through(finished, tmp_path, where, dangling):
    folder = _copy(finished, tmp_path)
    name = next(e for e in _written(folder) if e.startswith(f"{where}/"))  # a file the render writes again
    target = tmp_path / f"target{Path(name).suffix}"
    if not dangling:
        target.write_text("keep me")
    (folder / name).unlink()
    (folder / name).symlink_to(target)
    before = _hashes(tmp_path)
    _refused(_cli("report", str(folder)), Path(name).name, "a symbolic link")
    assert _hashes(tmp_path) == before
    with pytest.raises(CorruptResults, match="a symbolic link"):
        reports.render(folder)
    assert _hashes(tmp_path) == before


def test_linked_export_folders_beside_a_page_elsewhere_are_refused(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    page, outside = tmp_path / "page", tmp_path / "outside"
    page.mkdir()
    outside.mkdir()
    (page / "figures").symlink_to(outside)
    before = _hashes(tmp_path)
    _refused(_cli("report", str(folder), "-o", str(page / "report.html")), "figures", "a symbolic link")
    assert _hashes(tmp_path) == before and not list(outside.iterdir())
    (page / "figures").unlink()
    (page / "report.html").symlink_to(outside / "report.html")  # the page itself a dangling link
    before = _hashes(tmp_path)
    _refused(_cli("report", str(folder), "-o", str(page / "report.html")), "report.html", "a symbolic link")
    assert _hashes(tmp_path) == before and not list(outside.iterdir())


@pytest.mark.parametrize(
    "output",
    ["results.parquet", "results.csv", "metadata.json", "plan.json", ".lock", "selection.log", "TRAJECTORY", "."],
)
def test_a_report_onto_one_of_the_folders_own_files_is_refused(finished, tmp_path, output):
    folder = _copy(finished, tmp_path)
    if output == "TRAJECTORY":
        output = str(next((folder / "trajectories").iterdir()).relative_to(folder))
    _victim(tmp_path)
    before = _hashes(tmp_path)
    _refused(_cli("report", str(folder), "-o", str(folder / output)), "own files")
    assert _hashes(tmp_path) == before  # nothing written: not the lock, not a figure


# ----------------------------------------------------------------------------- FIFOs
def _fifo(folder: Path, which: str) -> Path:
    path = next((folder / "trajectories").iterdir()) if which == "trajectory" else folder / which
    path.unlink()
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("which", ["plan.json", "metadata.json", "results.csv", "trajectory"])
@pytest.mark.parametrize("command", ["resume", "report"])
def test_a_fifo_in_the_folder_is_refused_not_waited_for(finished, tmp_path, which, command):
    folder = _copy(finished, tmp_path)
    fifo = _fifo(folder, which)
    _victim(tmp_path)
    before = _hashes(tmp_path)
    args = ["run", "--resume", str(folder)] if command == "resume" else ["report", str(folder)]
    _refused(_cli(*args), fifo.name, "FIFO")  # a TimeoutExpired here: it waited on the FIFO
    assert _without_lock(_hashes(tmp_path)) == _without_lock(before)


# ----------------------------------------------------------------------------- checks before writes
def test_a_refused_resume_writes_nothing_first(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    (folder / "selection.log").unlink()
    (folder / "selection.log").mkdir()  # the log's name taken by a folder
    _victim(tmp_path)
    metadata = (folder / "metadata.json").read_bytes()
    before = _hashes(tmp_path)
    _refused(_cli("run", "--resume", str(folder)), "selection.log", "a folder")
    assert (folder / "metadata.json").read_bytes() == metadata
    assert _hashes(tmp_path) == before


# ----------------------------------------------------------------------------- renders that clean up
def _exported(folder: Path) -> list[Path]:
    return sorted(p for where in ("figures", "tables") for p in (folder / where).iterdir())


def test_a_render_removes_every_file_a_killed_render_started(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    written = _written(folder)
    pdf = next(e for e in written if e.endswith(".pdf"))
    (folder / pdf).write_bytes(b"")  # what a render killed while drawing it would have left ...
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = folder / "figures" / f".{Path(pdf).name}.{dead.pid}.abcd1234.tmp"
    stale.write_bytes(b"%PDF partial")
    (folder / MANIFEST).unlink()  # ... before it wrote its manifest; its journal names what it started
    (folder / JOURNAL).write_text("".join(f"{e}\n" for e in written) + "figures/cut-sh")  # last line cut by the kill
    (folder / "figures" / "my_plot.pdf").write_bytes(b"%PDF-1.4 mine")  # a file of the user's
    _victim(tmp_path)
    outside = _outside(tmp_path, folder)
    reports.render(folder)
    names = [p.relative_to(folder).as_posix() for p in _exported(folder)]
    assert sorted(names) == sorted([*written, "figures/my_plot.pdf"])  # no -2 copy, no leftover
    assert _written(folder) == sorted(written) and not (folder / JOURNAL).exists()
    assert all(p.stat().st_size > 0 for p in _exported(folder)) and not stale.exists()
    assert (folder / "figures" / "my_plot.pdf").read_bytes() == b"%PDF-1.4 mine"
    assert _outside(tmp_path, folder) == outside


def test_a_render_killed_mid_way_leaves_nothing_the_next_one_keeps(finished, tmp_path):
    folder = _copy(finished, tmp_path)
    written = _written(folder)
    for name in written:  # as if no render had run yet: the killed one is the first
        (folder / name).unlink()
    (folder / MANIFEST).unlink()
    _victim(tmp_path)
    outside = _outside(tmp_path, folder)
    proc = _cli_process("report", str(folder))
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline and proc.poll() is None:
        if (folder / JOURNAL).exists() and (folder / JOURNAL).read_text().count("\n") >= 3:
            break
        time.sleep(0.005)
    assert proc.poll() is None, "the render finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=TIMEOUT_S)
    assert not (folder / MANIFEST).exists() and (folder / JOURNAL).exists()  # killed mid-way
    reports.render(folder)
    names = sorted(p.relative_to(folder).as_posix() for p in _exported(folder))
    assert names == sorted(written) == _written(folder)  # every file once, none kept from the killed render
    assert all(p.stat().st_size > 0 for p in _exported(folder)) and not (folder / JOURNAL).exists()
    assert _outside(tmp_path, folder) == outside


def test_every_parquet_read_goes_through_the_one_reader_without_arrows_thread_pool(tmp_path):
    """Arrow's thread pool, used by a read through a Python file object, can abort the process at
    exit: every read of the harness, the report and the command line is ``storage.read_parquet``."""
    import pandas as pd

    from benchmark.store.storage import read_parquet

    root = Path(__file__).resolve().parents[1]
    direct = [
        f"{path.relative_to(root)}:{number}"
        for package in ("benchmark", "reports", "miocp_bench")
        for path in sorted((root / package).rglob("*.py"))
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if ("pd.read_parquet(" in line or "read_table(" in line) and "use_threads=False" not in line
    ]
    assert direct == []
    frame = pd.DataFrame({"a": [1.0, 2.0], "b": ["x", "y"]})
    frame.to_parquet(tmp_path / "f.parquet", index=False)
    with open(tmp_path / "f.parquet", "rb") as handle:
        pd.testing.assert_frame_equal(read_parquet(handle), frame)
    pd.testing.assert_frame_equal(read_parquet(tmp_path / "f.parquet", columns=["b"]), frame[["b"]])
