"""Specs: ``NAME`` or ``NAME[key=value,...]``, the one syntax of scenarios and solvers.

``parse_spec("egerstedt[n_intervals=20]")`` gives ``("egerstedt", {"n_intervals": "20"})``; the
values stay strings until :func:`convert` turns them into the type of the option they set (a
builder's parameter annotation, a solver's Options field). A value may hold brackets and commas
inside parentheses or brackets, e.g. ``starts_m=((0, 0), (1, 1))``: the split is at top-level
commas only. :func:`spec_label` writes the canonical form (keys sorted), which names a
configuration in tables, :func:`canonical_text` an option value as the run's identity holds it and
:func:`options_json` options as the results columns store them: the one writer of each.

A spec is read once, where it enters (a command-line argument, a suite's TOML table, a stored
plan's or run's case), into a :class:`Spec` (its name and options, its label and JSON), and carried
from there: :class:`ScenarioSpec` (options checked against the builder) here, ``SolverSpec`` (the
solver's typed options) in :mod:`solvers.spec`.

Every source of options (a spec on the command line, a suite's TOML table, a stored plan) goes
through the same checks here: option keys are identifiers (:func:`check_option_key`), values are
finite numbers unless the option is annotated :class:`FloatOrInf` (:func:`convert`), and a name
with a ``:`` is an absolute ``module:attribute`` path (:func:`is_module_path`).
"""

from __future__ import annotations

import ast
import json
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from .errors import MiocpBenchError

_SPEC = re.compile(r"^\s*(?P<name>[A-Za-z0-9_.:\-]+)\s*(\[(?P<opts>.*)\])?\s*$", re.DOTALL)
MAX_SPEC_CHARS = 10_000
"""Longer specs are refused before they are parsed."""
MAX_KEY_CHARS = 100
"""Longest option key."""
_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_MODULE_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")


class SpecError(MiocpBenchError, ValueError):
    """A malformed spec or option value; the message names it."""


class FloatOrInf(float):
    """The annotation of a number option that may be ``inf`` or ``-inf`` (no bound, no limit):
    ``x_max: FloatOrInf = math.inf``. Options annotated ``float`` take finite numbers only; NaN is
    refused for both."""


def check_option_key(key: object, what: str) -> str:
    """``key`` if it is an identifier (ASCII letters, digits and ``_``, not starting with a digit,
    at most :data:`MAX_KEY_CHARS` characters): what a builder's parameter or an Options field is
    called. A key holding ``=`` or ``,`` would read back as other options; a SpecError names it."""
    if not isinstance(key, str) or len(key) > MAX_KEY_CHARS or not _KEY.fullmatch(key):
        raise SpecError(
            f"{what}: option key {str(key)[:80]!r} is not an identifier (letters, digits and _, "
            "not starting with a digit)"
        )
    return key


def is_module_path(path: str) -> bool:
    """Whether ``path`` is an absolute ``module:attribute`` path (dotted identifiers, one ``:``,
    one attribute): a relative ``..x:y`` is not, and cannot be imported."""
    return bool(_MODULE_PATH.fullmatch(path))


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside (), [] and {}."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(text):
        if char in "([{":
            depth += 1
        elif char in ")]}":
            depth -= 1
            if depth < 0:
                raise SpecError(f"unbalanced {char!r} in {text!r}")
        elif char == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if depth:
        raise SpecError(f"unbalanced brackets in {text!r}")
    parts.append(text[start:])
    return parts


def parse_spec(spec: str, kind: str = "spec") -> tuple[str, dict[str, str]]:
    """``"sur[integrator=rk4,substeps=2]"`` -> ``("sur", {"integrator": "rk4", "substeps": "2"})``.

    ``kind`` (``solver``, ``scenario``) starts the message of a SpecError.
    """
    if not isinstance(spec, str) or len(spec) > MAX_SPEC_CHARS:
        raise SpecError(f"{kind} spec must be a string of at most {MAX_SPEC_CHARS} characters")
    match = _SPEC.match(spec)
    if not match:
        raise SpecError(f"{kind} spec {spec!r} is not NAME or NAME[key=value,...]")
    options: dict[str, str] = {}
    try:
        items = split_top_level(match["opts"] or "")
    except SpecError as exc:
        raise SpecError(f"{kind} spec {spec!r}: {exc}") from None
    for item in filter(None, (s.strip() for s in items)):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SpecError(f"{kind} spec {spec!r}: option {item!r} is not key=value")
        check_option_key(key, f"{kind} spec {spec!r}")
        if key in options:
            raise SpecError(f"{kind} spec {spec!r}: option {key!r} given twice")
        options[key] = value.strip()
    return match["name"], options


def option_text(value: Any) -> str:
    """How an option value is written in a spec (booleans lower case, tuples as Python literals)."""
    if isinstance(value, bool):
        return str(value).lower()
    return str(value) if not isinstance(value, (list, tuple)) else repr(_tuples(value))


def spec_label(name: str, options: Mapping[str, Any] | None = None) -> str:
    """The canonical ``name[k=v,...]`` (keys sorted; plain ``name`` without options)."""
    if not options:
        return name
    return f"{name}[{','.join(f'{k}={option_text(options[k])}' for k in sorted(options))}]"


def options_json(options: Mapping[str, Any]) -> str:
    """Options as canonical JSON (keys sorted), as the results columns store them."""
    return json.dumps(dict(options), sort_keys=True, default=str)


def canonical_text(value: Any) -> str:
    """An option value as a run's identity holds it: booleans ``true``/``false``, a whole float
    as an integer (``30``), another float in its shortest form without exponent padding
    (``1e-6``), anything else as :func:`option_text` writes it; so ``30``, ``30.0`` and ``3e1``
    are one value."""
    if isinstance(value, float) and math.isfinite(value):
        if value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", repr(value))
    return option_text(value)


@dataclass(frozen=True)
class Spec:
    """``NAME`` or ``NAME[key=value,...]`` read: a name and its options. It unpacks as
    ``(name, options)``, as the pairs it replaces did; ``label`` and ``options_json`` write it."""

    name: str
    options: Mapping[str, Any] = field(default_factory=dict, hash=False)

    @classmethod
    def parse(cls, text: str, kind: str = "spec") -> Spec:
        """The spec of ``text`` with its options as strings (a SpecError naming ``kind`` if malformed)."""
        return cls(*parse_spec(text, kind))

    @property
    def label(self) -> str:
        """``name[k=v,...]`` (keys sorted; plain ``name`` without options): :func:`spec_label`."""
        return spec_label(self.name, self.options)

    @property
    def options_json(self) -> str:
        """The options as canonical JSON: :func:`options_json`."""
        return options_json(self.options)

    def __iter__(self) -> Iterator[Any]:
        return iter((self.name, self.options))


class ScenarioSpec(Spec):
    """A scenario with its options checked against its builder and converted to the parameter types
    (:meth:`formulations.registry.Scenario.check_options`); ``options_json`` is the results'
    ``scenario_options`` column and ``label`` (``scenario[k=v,...]``) names it in tables."""


# --------------------------------------------------------------------------- typed values
_SCALARS = {
    "bool": bool,
    "int": int,
    "float": float,
    "FloatOrInf": FloatOrInf,
    "str": str,
    "None": type(None),
    "NoneType": type(None),
}
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _split_union(annotation: str) -> list[str]:
    parts, depth, start = [], 0, 0
    for i, char in enumerate(annotation):
        depth += char == "["
        depth -= char == "]"
        if char == "|" and depth == 0:
            parts.append(annotation[start:i].strip())
            start = i + 1
    parts.append(annotation[start:].strip())
    return parts


def kinds(annotation: Any) -> tuple[type | Literal["literal"], ...]:
    """The alternatives of an annotation: scalar types (bool, int, float, FloatOrInf, str, NoneType), and
    ``"literal"`` for anything else (tuples, sequences, other classes), which a string spells as
    a Python literal. Unannotated parameters take strings."""
    if annotation is None or annotation is Any or annotation == "Any":
        return (str,)
    if isinstance(annotation, type):
        return (annotation,) if annotation in _SCALARS.values() else ("literal",)
    text = str(annotation).replace("typing.", "").replace("Optional[", "None | ").strip()
    out: list[type | Literal["literal"]] = []
    for part in _split_union(text.rstrip("]") if text.startswith("None | ") else text):
        part = "FloatOrInf" if part.endswith(".FloatOrInf") else part  # spec.FloatOrInf
        found: type | Literal["literal"] = _SCALARS.get(part, "literal")
        if found not in out:
            out.append(found)
    return tuple(out)


def _tuples(value: Any) -> Any:
    """Lists (JSON, TOML arrays) as tuples, recursively: option values are immutable."""
    if isinstance(value, (list, tuple)):
        return tuple(_tuples(v) for v in value)
    return value


def non_finite(value: Any) -> float | None:
    """A NaN or infinite number in ``value`` (a number, or lists / tuples of them at any depth), else None."""
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(item)
        elif isinstance(item, float) and not math.isfinite(item):
            return item
    return None


def check_finite(value: Any, what: str, allow_inf: bool = False) -> Any:
    """``value`` if every number in it is finite (``allow_inf``: or infinite, never NaN); a
    ValueError naming ``what`` otherwise."""
    bad = non_finite(value)
    if bad is None or (allow_inf and not math.isnan(bad)):
        return value
    shown = repr(bad) if isinstance(value, float) else f"{value!r:.80} holds {bad!r}, which"
    refused = "NaN is refused" if allow_inf else "NaN and inf are refused"
    raise ValueError(f"{what}: {shown} is not a finite number ({refused})")


def _from_string(text: str, alternatives: tuple[type | Literal["literal"], ...]) -> Any:
    word = text.strip()
    if type(None) in alternatives and word.lower() in ("none", "null"):
        return None
    for kind in alternatives:
        if kind is bool and word.lower() in _TRUE + _FALSE:
            return word.lower() in _TRUE
        if kind is int and re.fullmatch(r"[+-]?\d+", word):
            return int(word)
        if kind is float or kind is FloatOrInf:
            try:
                number = float(word)
            except ValueError:
                continue
            if math.isfinite(number) or (kind is FloatOrInf and not math.isnan(number)):
                return number
        if kind == "literal":
            try:
                value = _tuples(ast.literal_eval(word))
            except (ValueError, SyntaxError, MemoryError, RecursionError):
                continue
            if non_finite(value) is None:  # 1e999 is a literal too
                return value
    if str in alternatives:
        return text
    raise ValueError


def _matches(value: Any, kind: type | Literal["literal"]) -> bool:
    if kind == "literal":
        return not isinstance(value, str)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float or kind is FloatOrInf:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, kind)


def convert(value: Any, annotation: Any, what: str) -> Any:
    """``value`` (a string from a spec, or a TOML / JSON / Python value) as the annotated type.

    A string is parsed as the first alternative it spells (bool words, an integer, a finite
    number, a Python literal for non-scalar types) or kept as a string where ``str`` is allowed;
    another value must already be one of the alternatives (an int is a valid float). Lists become
    tuples. Numbers, also inside tuples and lists, must be finite: NaN is refused from every source,
    and so is inf unless the option is annotated :class:`FloatOrInf`. ``what`` names the option in
    the ValueError of a value that fits no alternative.
    """
    alternatives = kinds(annotation)
    names = " or ".join(k if isinstance(k, str) else k.__name__ for k in alternatives)
    if isinstance(value, str):
        try:
            return _from_string(value, alternatives)
        except ValueError:
            raise ValueError(f"{what}: {value!r} is not a valid {names}") from None
    for kind in alternatives:
        if _matches(value, kind):
            out = float(value) if kind is float or kind is FloatOrInf else _tuples(value)
            return check_finite(out, what, allow_inf=kind is FloatOrInf)
    raise ValueError(f"{what}: {value!r} is not a valid {names}")


# --------------------------------------------------------------------------- documentation of fields
def field_help(cls: type) -> dict[str, str]:
    """One line of help per field of a (dataclass) class, from its source: the attribute
    docstring under the field (its first paragraph), else the comment at the end of its line. Fields
    inherited from base classes are documented where they are defined; fields without either are
    missing from the result."""
    import inspect
    import io
    import tokenize

    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):
            continue
        source = inspect.cleandoc("\n" + source) if source.startswith((" ", "\t")) else source
        try:
            tree = ast.parse(source)
        except SyntaxError:
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        comments = {
            tok.start[0]: tok.string.lstrip("#").strip()
            for tok in tokenize.generate_tokens(io.StringIO(source).readline)
            if tok.type == tokenize.COMMENT
        }
        for i, node in enumerate(body):
            if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
                continue
            following = body[i + 1] if i + 1 < len(body) else None
            text = ""
            if (
                isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
            ):
                text = " ".join(following.value.value.strip().split("\n\n")[0].split()).rstrip(".")
            assert node.end_lineno is not None  # ast.parse sets it on every node
            text = text or comments.get(node.end_lineno, "")
            if text:
                out[node.target.id] = text
    return out
