"""Every code example of the README and the docs site runs, so that an API change that breaks one
fails the tests.

- ``python`` blocks are executed, the blocks of one page in order in one namespace (like a
  notebook), in a fresh working folder, NLP functions interpreted (``MIOCP_BENCH_JIT=off``);
- in ``bash`` blocks every ``miocp-bench`` command is parsed by the command line's own parser
  (a renamed or removed flag, subcommand or choice fails);
- ``toml`` blocks are parsed, and a block with ``[[matrix]]`` is checked as a suite file
  (scenario and solver names, options, modes), as ``miocp-bench run --config`` checks it;
- ``text``, ``console`` and ``pycon`` blocks show output or a session on a machine this one is
  not (a SLURM login node), and are not run; any other language fails the check.

The problem tutorial's example is also the example plugin's code, character for character, and
builds the same problem as the installed plugin; every relative link of the pages leads to a file.
"""

from __future__ import annotations

import functools
import re
import shlex
import sys
import textwrap
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import formulations
from benchmark.checks.problem_check import fingerprint
from benchmark.planning.suite import parse_suite
from miocp_bench.cli import _parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)]
FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[^\s`]*)[^\n]*$")


@dataclass(frozen=True)
class Block:
    """One fenced code block of a page: its language, its code (dedented) and its first line."""

    page: Path
    lang: str
    code: str
    line: int

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


CODE_DIRECTIVES = ("{code-block}", "{code-cell}", "{sourcecode}", "{code}")
"""MyST directives whose argument is the language of the code they hold."""


@functools.cache
def code_blocks(page: Path) -> tuple[Block, ...]:
    """The fenced blocks of a Markdown page, in order: ```lang blocks and the code directives
    (```{code-block} python); other MyST directives (``{toctree}``, ``{include}``) are not code."""
    blocks, lines, i = [], page.read_text(encoding="utf-8").splitlines(), 0
    while i < len(lines):
        match = FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        start, body = i, []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i])
            i += 1
        lang = match.group("lang")
        if lang in CODE_DIRECTIVES:
            words = lines[start].split()
            lang = words[1] if len(words) > 1 else ""
            body = [line for line in body if not line.lstrip().startswith(":")]  # the directive's options
        if not lang.startswith("{"):
            blocks.append(Block(page, lang, textwrap.dedent("\n".join(body)) + "\n", start + 2))
        i += 1
    return tuple(blocks)


def _shell_lines(block: Block) -> list[tuple[int, str]]:
    """(offset, line) of a shell block, lines continued with a backslash joined; in a ``console``
    block only the commands (after a ``$`` prompt), not their output."""
    lines, pending, first = [], "", 0
    for offset, line in enumerate(block.code.splitlines()):
        if block.lang == "console":
            if not pending and not line.startswith("$ "):
                continue
            line = line[2:] if not pending else line
        if not pending:
            first = offset
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        lines.append((first, pending + line))
        pending = ""
    return lines


def _pages_with(lang: str) -> list[Path]:
    return [page for page in PAGES if any(b.lang == lang for b in code_blocks(page))]


def _id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def cli_commands(block: Block) -> list[tuple[int, list[str]]]:
    """The ``miocp-bench`` commands of a shell block, also those after ``&&``, ``;`` or ``|``:
    (line, arguments after the program name)."""
    commands = []
    for offset, raw in _shell_lines(block):
        lexer = shlex.shlex(raw, posix=True, punctuation_chars=True)
        lexer.whitespace_split, lexer.commenters = True, "#"
        command: list[str] = []
        for word in [*lexer, ";"]:
            if word not in ("&&", "||", ";", "|", "&"):
                command.append(word)
                continue
            while command and "=" in command[0] and not command[0].startswith("-"):  # VAR=value miocp-bench
                command = command[1:]
            if command and Path(command[0]).name == "miocp-bench":
                commands.append((block.line + offset, command[1:]))
            command = []
    return commands


@pytest.mark.parametrize("page", _pages_with("python"), ids=_id)
def test_python_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MIOCP_BENCH_JIT", "off")
    namespace: dict = {"__name__": "__docs_example__"}
    for block in code_blocks(page):
        if block.lang != "python":
            continue
        try:
            exec(compile(block.code, block.where, "exec"), namespace)  # noqa: S102 - the documented example, as written
        except Exception as exc:  # noqa: BLE001 - re-raised with the block's place
            raise AssertionError(f"the example at {block.where} fails: {type(exc).__name__}: {exc}") from exc


@pytest.mark.parametrize("page", sorted(set(_pages_with("bash") + _pages_with("console"))), ids=_id)
def test_cli_examples_parse(page):
    parser = _parser()
    shell = ("bash", "console")
    commands = [(line, args) for b in code_blocks(page) if b.lang in shell for line, args in cli_commands(b)]
    for line, args in commands:
        try:
            parser.parse_args(args)
        except Exception as exc:  # noqa: BLE001 - the usage error, with the command's place
            raise AssertionError(f"{page.relative_to(ROOT)}:{line}: miocp-bench {shlex.join(args)}: {exc}") from exc


@pytest.mark.parametrize("page", _pages_with("toml"), ids=_id)
def test_toml_examples_are_valid_and_suites_check(page):
    for block in code_blocks(page):
        if block.lang != "toml":
            continue
        try:
            tomllib.loads(block.code)
            if "[[matrix]]" in block.code:
                parse_suite(block.code, "example", block.where)
        except Exception as exc:  # noqa: BLE001 - re-raised with the block's place
            raise AssertionError(f"the TOML example at {block.where} is invalid: {exc}") from exc


def test_every_page_with_code_is_checked():
    """Each fenced language is either run or checked above, or is output shown as text."""
    checked, shown = {"python", "bash", "toml"}, {"text", "console", "pycon"}
    for page in PAGES:
        for block in code_blocks(page):
            assert block.lang in checked | shown, f"{block.where}: a ```{block.lang} block is neither run nor checked"


def test_a_broken_example_fails_the_runner(tmp_path, monkeypatch):
    """The runner itself: a page whose example calls a renamed function, a removed flag or an
    unknown solver in a suite fails, naming the place."""
    page = tmp_path / "broken.md"
    page.write_text(
        "# Broken\n\n```python\nimport formulations\nformulations.build_problem('egerstedt')\n```\n\n"
        "```bash\nmiocp-bench run --no-such-flag\n```\n\n"
        '```toml\n[[matrix]]\nscenarios = ["egerstedt"]\nsolvers = ["no_such_solver"]\n```\n',
        encoding="utf-8",
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    with pytest.raises(AssertionError, match=r"broken\.md:4.*AttributeError.*build_problem"):
        test_python_examples_run(page, tmp_path, monkeypatch)
    with pytest.raises(AssertionError, match=r"broken\.md:9: miocp-bench run --no-such-flag"):
        test_cli_examples_parse(page)
    with pytest.raises(AssertionError, match=r"broken\.md:13.*no_such_solver"):
        test_toml_examples_are_valid_and_suites_check(page)


def test_the_problem_example_is_the_example_package_and_builds_its_problem():
    page = ROOT / "docs" / "tutorials" / "own_problem.md"
    text = page.read_text(encoding="utf-8")
    match = re.search(re.escape("<!-- problem-example -->") + r"\s*```python\n(.*?)```", text, re.DOTALL)
    assert match, f"no python block after <!-- problem-example --> in {page}"
    block = match.group(1)
    source = (ROOT / "examples" / "problem_switched" / "miocp_switched" / "__init__.py").read_text(encoding="utf-8")
    assert block.strip() in source, "the tutorial's example differs from examples/problem_switched"
    namespace: dict = {}
    exec(compile(block, str(page), "exec"), namespace)  # noqa: S102 - the documented example, run as written
    mine = namespace["build"](v_max_mps=0.5)
    installed = formulations.build("switched_double_integrator", v_max_mps=0.5)
    for a, b in zip(fingerprint(mine), fingerprint(installed), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("page", PAGES, ids=_id)
def test_relative_links_lead_to_files(page):
    text = page.read_text(encoding="utf-8")
    targets = [m.group(1) for m in re.finditer(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)]
    missing = [t for t in targets if "://" not in t and not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


def test_shell_commands_are_read_across_continuations_and_prompts(tmp_path):
    """A command continued with a backslash is one command; in a console block only the lines
    after a ``$`` prompt are commands, and a code-block directive's language is its argument."""
    page = tmp_path / "shell.md"
    page.write_text(
        "```bash\nmiocp-bench run --scenario nsb_static \\\n  --no-such-flag\n```\n\n"
        "```console\n$ miocp-bench show sur\nsolver sur: relaxed NLP ...\n```\n\n"
        "```{code-block} python\n:caption: a directive\nx = 1\n```\n",
        encoding="utf-8",
    )
    bash, console, directive = code_blocks(page)
    assert cli_commands(bash) == [(2, ["run", "--scenario", "nsb_static", "--no-such-flag"])]
    assert cli_commands(console) == [(7, ["show", "sur"])]
    assert (directive.lang, directive.code) == ("python", "x = 1\n")
