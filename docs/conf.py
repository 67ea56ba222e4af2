"""Sphinx configuration of the miocp-bench documentation site.

Build it (offline, warnings as errors) with::

    sphinx-build -W --keep-going -b html docs docs/_build/html

Pages are Markdown (MyST); the API reference is read from the installed package's docstrings.
"""

from __future__ import annotations

import os
from importlib.metadata import version as _version

project = "miocp-bench"
author = "the miocp-bench developers"
release = _version("miocp-bench")
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "fast_mpc_scaling.md"]  # the scaling table is included by fast_mpc_results.md
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_class_signature = "mixed"
napoleon_google_docstring = False
napoleon_numpy_docstring = True

html_theme = "furo"
html_title = f"miocp-bench {release}"
html_static_path: list[str] = []
html_show_sourcelink = False

os.environ.setdefault("MIOCP_BENCH_JIT", "off")  # importing the package must not start a compiler
