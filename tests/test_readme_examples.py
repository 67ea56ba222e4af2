"""The README's problem example is the example package's code, and it builds the same problem."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

import formulations
from benchmark.problem_check import fingerprint

ROOT = Path(__file__).resolve().parents[1]


def _block_after(marker: str) -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(re.escape(marker) + r"\s*```python\n(.*?)```", text, re.DOTALL)
    assert match, f"no python block after {marker} in README.md"
    return match.group(1)


def test_the_readme_problem_example_is_the_example_package_and_builds_its_problem():
    block = _block_after("<!-- problem-example -->")
    source = (ROOT / "examples" / "problem_switched" / "miocp_switched" / "__init__.py").read_text(encoding="utf-8")
    assert block.strip() in source, "the README's example differs from examples/problem_switched"
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - the documented example, run as written
    mine = namespace["build"](v_max_mps=0.5)
    installed = formulations.build("switched_double_integrator", v_max_mps=0.5)
    for a, b in zip(fingerprint(mine), fingerprint(installed), strict=True):
        np.testing.assert_array_equal(a, b)
