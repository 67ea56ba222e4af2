"""miocp-bench, the application: the ``miocp-bench`` command line on top of the four packages
(:mod:`formulations` <- :mod:`solvers` <- :mod:`benchmark` <- :mod:`reports`).

``python -m miocp_bench`` is the ``miocp-bench`` command (:func:`miocp_bench.cli.main`).
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

__all__ = ["__version__"]

SOURCE_VERSION = "0.3.0"
"""The version in pyproject.toml, for a source tree that is not installed (tests/test_cli.py keeps them equal)."""

try:
    __version__ = version("miocp-bench")
except PackageNotFoundError:
    __version__ = SOURCE_VERSION
