"""The report's Jinja templates (``reports/templates/*.j2``), for the results page and the
pytest-benchmark page alike."""

from __future__ import annotations

import jinja2


def environment() -> jinja2.Environment:
    """The templates, with autoescaping on for every template (.j2 files are HTML here)."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader("reports", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
