"""The README and the guide pages in docs/, tested against the code they describe.

- Every ```python block runs, in a temporary working directory holding an empty
  `recordings/`. A block that would run long is run at a small size through an HTML
  comment on the line before it (blank lines between allowed), invisible on the page:
  `<!-- test: 3000 => 200 -->` replaces the text `3000` by `200` in the block before it
  runs; several replacements are separated by `;`, and each left-hand text must occur in
  the block, so a marker cannot outlive what it replaces.
- Every line of a fenced shell block that starts with `robotmaze ` (or
  `.venv/bin/robotmaze `) is parsed by the real parser (`robotmaze.cli.build_parser`),
  never run; a trailing backslash joins the next line, `# ...` is a comment and a shell
  substitution `$(...)` stands for one word. A synopsis line (one holding `[`, `|` or
  `...`, like `robotmaze check-robot NAME|PATH [--json]`) and an inline `robotmaze ...`
  code span (usually a part of a command) are checked only for their sub-command and the
  names of their `--options`; an all-capitals sub-command is a placeholder
  (`robotmaze COMMAND --help`), and one ending in ":" is the start of a message a command
  prints (`robotmaze rollout: interrupted`).
- Every repository path the pages name (in code spans, code blocks and links) exists:
  paths under `results/`, `scripts/`, `robotmaze/`, `models/`, `docs/`, `tests/`,
  `notebooks/` and `.ci/` from the repository's root, `world/x.py` and its like from
  `robotmaze/`, links from the page's folder; `{a,b}` and `*` expand, and a path with a
  placeholder word (`PLACEHOLDERS`, e.g. `results/NAME.json`) is not checked. Outputs
  (`recordings/`) are not repository paths.
- Every `robotmaze.x.y` name at the start of an inline code span imports (a module, then
  its attributes), but for `WHEEL_ONLY`.
- No `robotmaze/<path>.py` named in the pages, in any sub-command's `--help` or in a
  docstring of the package is stale. `KNOWN_STALE` lists the mentions that are stale in
  code the docs do not own (expected to fail until mended there).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import functools
import importlib
import io
import itertools
import re
import shlex
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
ROOT_FOLDERS = ("results", "scripts", "robotmaze", "models", "docs", "tests", "notebooks", ".ci")
# Subpackage-relative paths (`world/itinerary.py`) are read from robotmaze/.
SUBPACKAGES = tuple(sorted(p.parent.name for p in (ROOT / "robotmaze").glob("*/__init__.py")))
PLACEHOLDERS = {"NAME", "PATH", "FILE", "CONTROLLER", "SEQ", "SPEC", "ADDRESS", "HOST", "X", "N"}
SHELL_LANGUAGES = {"", "bash", "sh", "shell", "console"}
SYNOPSIS_MARKS = ("[", "|", "...")
SUBSTITUTED = "SUBSTITUTED"  # The word a shell substitution $(...) stands for.

# Stale mentions in code the docs do not own: (where, stale path) -> the real path.
KNOWN_STALE: dict[tuple[str, str], str] = {}

_FENCE = re.compile(r"^(\s*)```\s*([\w+-]*)\s*$")
_MARKER = re.compile(r"^<!--\s*test:(.*)-->$")
_INLINE_CODE = re.compile(r"`([^`]+)`")
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_FOLDERS = "|".join(re.escape(name) for name in (*ROOT_FOLDERS, *SUBPACKAGES))
_PATH = re.compile(rf"(?<![\w./-])((?:\.\./)*(?:{_FOLDERS})/[\w./*{{}},-]*)")
_STALE = re.compile(r"robotmaze/[\w/]+\.py")


@dataclass(frozen=True)
class Block:
    """A fenced code block: its page, first line (of the fence), language, text and the
    replacements of its `<!-- test: ... -->` marker."""

    page: Path
    line: int
    language: str
    text: str
    replacements: tuple[tuple[str, str], ...]

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def _replacements(marker: str) -> tuple[tuple[str, str], ...]:
    pairs = []
    for part in marker.split(";"):
        old, arrow, new = part.partition("=>")
        assert arrow, f"a test marker needs 'old => new' pairs, got {marker!r}"
        pairs.append((old.strip(), new.strip()))
    return tuple(pairs)


def blocks(page: Path) -> list[Block]:
    """The fenced code blocks of a markdown page."""
    lines = page.read_text(encoding="utf-8").splitlines()
    found, index = [], 0
    while index < len(lines):
        opening = _FENCE.match(lines[index])
        if not opening:
            index += 1
            continue
        indent, language = opening.groups()
        before = next((text.strip() for text in reversed(lines[:index]) if text.strip()), "")
        marker = _MARKER.match(before)
        end = next(i for i in range(index + 1, len(lines)) if lines[i].strip() == "```")
        body = "".join(f"{text.removeprefix(indent)}\n" for text in lines[index + 1 : end])
        replacements = _replacements(marker.group(1)) if marker else ()
        found.append(Block(page, index + 1, language.lower(), body, replacements))
        index = end + 1
    return found


def _all_blocks() -> list[Block]:
    return [block for page in PAGES for block in blocks(page)]


def _prose(page: Path) -> str:
    """The page without its fenced blocks."""
    text = page.read_text(encoding="utf-8")
    return re.sub(r"^\s*```.*?^\s*```\s*$", "", text, flags=re.S | re.M)


# Python blocks.

PYTHON_BLOCKS = [b for b in _all_blocks() if b.language == "python"]


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=[b.where for b in PYTHON_BLOCKS])
def test_python_block_runs(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    code = block.text
    for old, new in block.replacements:
        assert old in code, f"{block.where}: the test marker replaces {old!r}, not in the block"
        code = code.replace(old, new)
    (tmp_path / "recordings").mkdir()
    monkeypatch.chdir(tmp_path)
    exec(compile(code, block.where, "exec"), {"__name__": "__docs__"})


# Command lines.


@functools.cache
def _parser() -> argparse.ArgumentParser:
    from robotmaze.cli import build_parser

    return build_parser()


@pytest.fixture
def parser() -> argparse.ArgumentParser:
    return _parser()


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def command_lines() -> list[tuple[str, str]]:
    """(where, line) of every `robotmaze ...` line of the pages' shell blocks."""
    found = []
    for block in _all_blocks():
        if block.language not in SHELL_LANGUAGES:
            continue
        lines = block.text.splitlines()
        index = 0
        while index < len(lines):
            start, text = index, lines[index].strip()
            while text.endswith("\\") and index + 1 < len(lines):
                index += 1
                text = text[:-1] + " " + lines[index].strip()
            index += 1
            text = text.removeprefix(".venv/bin/")
            if text.startswith("robotmaze "):
                found.append((f"{block.where}+{start + 1}", text))
    return found


def inline_commands() -> list[tuple[str, str]]:
    """(where, span) of every inline code span that starts with `robotmaze `."""
    found = []
    for page in PAGES:
        for match in _INLINE_CODE.finditer(_prose(page)):
            span = " ".join(match.group(1).split()).removeprefix(".venv/bin/")
            if span.startswith("robotmaze "):
                found.append((str(page.relative_to(ROOT)), span))
    return found


def _substituted(line: str) -> str:
    """The line with each shell substitution `$(...)` (parentheses nest) as one word."""
    while (start := line.find("$(")) >= 0:
        depth, end = 0, start + 1
        for end in range(start + 1, len(line)):
            depth += {"(": 1, ")": -1}.get(line[end], 0)
            if depth == 0:
                break
        line = line[:start] + SUBSTITUTED + line[end + 1 :]
    return line


def _words(line: str) -> list[str]:
    return shlex.split(_substituted(line), comments=True)[1:]


def _check_names(parser: argparse.ArgumentParser, where: str, words: list[str]) -> None:
    """The sub-command exists and every --option named is one of its options."""
    commands = _subcommands(parser)
    command = words[0]
    if command.isupper() or command.endswith(":"):
        return  # `robotmaze COMMAND --help` (a placeholder); `robotmaze rollout: ...` (output).
    if command.startswith("-"):  # `robotmaze --help`: the top-level parser's own options.
        unknown = [word for word in words if word not in parser._option_string_actions]
        assert not unknown, f"{where}: robotmaze has no option {unknown[0]}"
        return
    assert command in commands, f"{where}: no sub-command {command!r} in {' '.join(words)!r}"
    options = commands[command]._option_string_actions
    for word in words[1:]:
        for name in re.findall(r"(?<![\w-])--[\w-]+", word):
            if name not in options:
                pytest.fail(f"{where}: robotmaze {command} has no option {name}")


COMMAND_LINES = command_lines()


@pytest.mark.parametrize(("where", "line"), COMMAND_LINES, ids=[w for w, _ in COMMAND_LINES])
def test_command_line_parses(parser: argparse.ArgumentParser, where: str, line: str):
    if any(mark in line for mark in SYNOPSIS_MARKS):
        _check_names(parser, where, line.split()[1:])
        return
    words = _words(line)
    errors = io.StringIO()
    try:
        with contextlib.redirect_stderr(errors):
            args = parser.parse_args(words)
    except SystemExit as stop:
        assert stop.code == 0, f"{where}: {line!r} does not parse: {errors.getvalue().strip()}"
        return
    assert args.command == words[0]


INLINE_COMMANDS = inline_commands()


@pytest.mark.parametrize(("where", "span"), INLINE_COMMANDS, ids=[s for _, s in INLINE_COMMANDS])
def test_inline_command_names_real_options(parser: argparse.ArgumentParser, where: str, span: str):
    _check_names(parser, where, span.split()[1:])


# Repository paths.


def _expand(pattern: str) -> Iterator[str]:
    """`{a,b}` alternatives, expanded (several braces multiply)."""
    parts = re.split(r"\{([^{}]*)\}", pattern)
    choices = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    for combination in itertools.product(*choices):
        yield "".join(combination)


def _exists(base: Path, path: str) -> bool:
    if "*" in path:
        return any(base.glob(path))
    return (base / path).exists()


def _has_placeholder(path: str) -> bool:
    return any(word in PLACEHOLDERS for word in re.split(r"[^A-Za-z0-9]+", path))


def named_paths() -> list[tuple[str, Path, str]]:
    """(page, base folder, path) of every repository path the pages name."""
    found: dict[tuple[str, Path, str], None] = {}
    for page in PAGES:
        name = str(page.relative_to(ROOT))
        prose = _prose(page)
        code = [m.group(1) for m in _INLINE_CODE.finditer(prose)]
        code += [block.text for block in blocks(page)]
        for text in code:
            for match in _PATH.finditer(text):
                path = match.group(1).rstrip(".,")
                base = ROOT / "robotmaze" if path.split("/")[0] in SUBPACKAGES else ROOT
                if (path.endswith("/") or "." in path.rsplit("/", 1)[-1]) and not (
                    _has_placeholder(path)
                ):
                    found[(name, base, path)] = None
        for target in _LINK.findall(prose):
            path = target.split("#")[0]
            if path and not re.match(r"\w+:", path):
                found[(name, page.parent, path)] = None
    return list(found)


NAMED_PATHS = named_paths()


@pytest.mark.parametrize(
    ("page", "base", "path"), NAMED_PATHS, ids=[f"{p}:{path}" for p, _, path in NAMED_PATHS]
)
def test_named_path_exists(page: str, base: Path, path: str):
    missing = [p for p in _expand(path) if not _exists(base, p)]
    assert not missing, f"{page} names {missing}, which do not exist in the repository"


# Dotted names.

# In the wheel only: the MJCF models ship inside it as `robotmaze.models` (tests/test_packaging.py).
WHEEL_ONLY = {"robotmaze.models"}


def dotted_names() -> list[tuple[str, str]]:
    """(page, name) of every inline code span that starts with a `robotmaze.x.y` name."""
    found: dict[tuple[str, str], None] = {}
    for page in PAGES:
        for match in _INLINE_CODE.finditer(_prose(page)):
            name = re.match(r"robotmaze(?:\.\w+)+", match.group(1))
            if name and name.group(0) not in WHEEL_ONLY:
                found[(str(page.relative_to(ROOT)), name.group(0))] = None
    return list(found)


DOTTED_NAMES = dotted_names()


@pytest.mark.parametrize(("page", "name"), DOTTED_NAMES, ids=[n for _, n in DOTTED_NAMES])
def test_dotted_name_resolves(page: str, name: str):
    parts = name.split(".")
    for split in range(len(parts), 0, -1):
        try:
            value = importlib.import_module(".".join(parts[:split]))
        except ModuleNotFoundError:
            continue
        for attribute in parts[split:]:
            assert hasattr(value, attribute), f"{page} names {name}: no {attribute!r} there"
            value = getattr(value, attribute)
        return
    pytest.fail(f"{page} names {name}, which does not import")


# Stale module paths.


def _docstring_mentions() -> Iterator[tuple[str, str]]:
    for module in sorted((ROOT / "robotmaze").rglob("*.py")):
        tree = ast.parse(module.read_text(encoding="utf-8"))
        kinds = ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef
        nodes = [tree, *(node for node in ast.walk(tree) if isinstance(node, kinds))]
        for node in nodes:
            docstring = ast.get_docstring(node, clean=False)
            if not docstring:
                continue
            first = node.body[0].lineno if not isinstance(node, ast.Module) else 1
            for offset, text in enumerate(docstring.splitlines()):
                for path in _STALE.findall(text):
                    yield f"{module.relative_to(ROOT)}:{first + offset}", path


def _help_mentions() -> Iterator[tuple[str, str]]:
    parser = _parser()
    texts = {"robotmaze --help": parser.format_help()}
    for name, sub in _subcommands(parser).items():
        texts[f"robotmaze {name} --help"] = sub.format_help()
    for where, text in texts.items():
        for path in _STALE.findall(" ".join(text.split())):
            yield where, path


def _page_mentions() -> Iterator[tuple[str, str]]:
    for page in PAGES:
        for number, text in enumerate(page.read_text(encoding="utf-8").splitlines(), 1):
            for path in _STALE.findall(text):
                yield f"{page.relative_to(ROOT)}:{number}", path


def module_mentions() -> list:
    """Every `robotmaze/<path>.py` mention, the known stale ones expected to fail."""
    mentions = dict.fromkeys([*_page_mentions(), *_help_mentions(), *_docstring_mentions()])
    params = []
    for where, path in mentions:
        real = KNOWN_STALE.get((where, path))
        marks = [pytest.mark.xfail(strict=False, reason=f"stale: now {real}")] if real else []
        params.append(pytest.param(where, path, marks=marks, id=f"{where}:{path}"))
    return params


@pytest.mark.parametrize(("where", "path"), module_mentions())
def test_module_path_is_current(where: str, path: str):
    assert (ROOT / path).is_file(), f"{where} names {path}, which no longer exists"


def test_readme_names_the_set_up_commands_ci_runs():
    readme = {block.text.strip() for block in blocks(ROOT / "README.md")}
    main = ".venv/bin/pip install -e . && .venv/bin/robotmaze study --quick"
    main = f"python3 -m venv .venv && {main}"
    ci = [line for line in (ROOT / ".ci/run").read_text().splitlines() if "pytest" in line]
    assert main in readme
    assert ci and ci[0].strip() in readme, "the README's test command is not the one CI runs"
