"""The type check of pyproject.toml's [tool.mypy] files: formulations/, solvers/, benchmark/, reports/, miocp_bench/."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_mypy_is_clean():
    if importlib.util.find_spec("mypy") is None:
        pytest.fail(
            "mypy is not installed: it is a test dependency, install the test extras (pip install -e '.[test]')",
            pytrace=False,
        )
    done = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"mypy exited with {done.returncode}:\n{done.stdout}{done.stderr}"
