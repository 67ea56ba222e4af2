"""What the library's builders share: the options of a builder that forwards to another, and the
keywords every library problem sets the same way."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Mapping
from typing import Any, TypeVar

Builder = TypeVar("Builder", bound=Callable[..., Any])


def options_of(
    base: Callable[..., Any], without: Iterable[str] = (), defaults: Mapping[str, Any] | None = None
) -> Callable[[Builder], Builder]:
    """Give a builder that forwards ``**options`` to ``base`` the signature of its own parameters
    followed by base's (minus ``without``, ``defaults`` replacing base's defaults), so that the
    registry checks and converts its options (``lotka_volterra_dwell[substeps=10]``) like any builder's."""
    skipped, changed = set(without), dict(defaults or {})

    def mark(fn: Builder) -> Builder:
        own = [p for p in inspect.signature(fn).parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
        forwarded = [
            p.replace(default=changed.get(p.name, p.default))
            for p in inspect.signature(base).parameters.values()
            if p.name not in skipped and p.name not in {q.name for q in own}
        ]
        marked: Any = fn  # a function takes attributes; the Callable type declares none
        marked.__signature__ = inspect.signature(fn).replace(parameters=[*own, *forwarded])
        return fn

    return mark
