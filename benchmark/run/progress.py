"""Progress of a suite: a tqdm bar on a terminal (runs done / total, failures, ETA), one line per
finished run otherwise, nothing with ``--quiet``; every run is also written to the suite's log."""

from __future__ import annotations

import logging
import sys
import time

from tqdm import tqdm

FAILED = ("error", "timeout")


class Progress:
    """Called once per finished run (:class:`benchmark.executor.RunResult`)."""

    def __init__(self, total: int, quiet: bool = False, log: logging.Logger | None = None):
        self.total, self.done, self.failed = total, 0, 0
        self.quiet, self.log = quiet, log
        self.start = time.perf_counter()
        interactive = sys.stderr.isatty() and not quiet
        self.bar = tqdm(total=total, unit="run", dynamic_ncols=True, disable=not interactive, file=sys.stderr)

    def eta_s(self) -> float:
        elapsed = time.perf_counter() - self.start
        return elapsed / self.done * (self.total - self.done) if self.done else float("nan")

    def update(self, result) -> None:
        row = result.row
        self.done += 1
        self.failed += row.get("status") in FAILED
        options = row.get("options") if row.get("options") not in ("", "{}") else ""
        line = (
            f"[{self.done}/{self.total}] {result.case.scenario_label} {row['solver']} {options} "
            f"seed {row.get('seed', 0)}: "
            f"{row.get('status')} in {result.wall_s:.1f} s ({self.failed} failed so far, "
            f"ETA {self.eta_s():.0f} s)"
        ).replace("  ", " ")
        if self.log is not None:
            self.log.info("%s%s", line, f"\n    error: {row['error']}" if row.get("error") else "")
            if result.output.strip():
                self.log.info("    worker output:\n%s", "\n".join("      " + ln for ln in result.output.splitlines()))
        if self.bar.disable:
            if not self.quiet:
                print(line, file=sys.stderr, flush=True)
        else:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            self.bar.write(line, file=sys.stderr)

    def note(self, case, message: str) -> None:
        """A running worker's notice (e.g. that it compiles C, and for how long): shown at once."""
        line = f"  {case.scenario_label} {case.solver}: {message}"
        if self.log is not None:
            self.log.info("%s", line.strip())
        if self.quiet:
            return
        if self.bar.disable:
            print(line, file=sys.stderr, flush=True)
        else:
            self.bar.write(line, file=sys.stderr)

    def close(self) -> None:
        self.bar.close()
