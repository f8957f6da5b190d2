"""Every block of README.md and docs/*.md that a user can copy runs here, one test per block.

The rule (docs/modules.md, "Code blocks in the docs", says the same):

- A fenced block always names its language. ``python``, ``sh``, ``bash`` and ``console``
  blocks are collected and run; output samples, file formats, diagrams and synopses of other
  tools are ``text`` (or another language that is not collected). A bare fence fails
  :func:`test_every_fence_names_its_language`.
- A ``python`` block runs as a script of its own (a fresh interpreter, a temporary folder as
  its working directory, ``PYTHONPATH`` = this tree) and must exit 0. Blocks do not share a
  namespace, except a block marked ``continues``: it runs after the page's previous python
  block, in the same script (and that one after its own predecessor when it continues too).
- In a shell block every command is run for real, in order, in one temporary folder (so a
  command can read what an earlier one of the block wrote), with a cache of its own
  (``AGCCTL_CACHE``; the compiled functions come from the suite's numba cache). ``agcctl``
  and ``.venv/bin/agcctl`` run this tree's command line, ``python``/``python3``/
  ``.venv/bin/python`` this interpreter (a script path such as ``benchmarks/x.py`` is taken
  from the clone, as when the user runs it from its root); other commands (``printf … >
  file``) run in bash. ``console`` blocks: only the lines after ``$ `` are commands.
  ``#`` starts a comment; ``\\`` continues a line; ``&&`` and ``;`` separate commands.
- A command that cannot run here says so in the page, with an HTML comment on the line(s)
  right above the fence::

      <!-- doc-test: MODE — REASON -->               (the whole block)
      <!-- doc-test: MODE `START` — REASON -->       (each command that starts with START)

  ``START`` is the start of the command, its words separated by single spaces, quotes
  removed. MODE is one of :data:`MODES`: ``tiny`` (the command runs with the documented
  options that follow START set to cheaper values, ``<!-- doc-test: tiny `agcctl mpc`
  --days 0.02 — REASON -->``: each OPTION VALUE pair replaces the option's value in the
  command, or is appended where the command does not give it; in a python block, ``tiny
  `TEXT` WORD`` replaces TEXT by WORD, e.g. a number of ticks), ``parse-only`` (an
  ``agcctl`` command goes through ``agcctl.cli.app.build_parser().parse_args``, a python
  script through its own argparse parser, a python block is compiled and its imports run;
  ``[`` ``]`` around the optional parts of a synopsis are dropped, so every option in it is
  parsed), ``skip`` (nothing is run: for what cannot even be parsed here), ``real-data``
  (runs, and the test is a ``real_data`` test: skipped with one line without the PJM files),
  ``continues`` (see above) and ``file `NAME``` (on a block of any language: its text is
  written to NAME in the folder of every block of the page before it runs, for a file the
  page shows after the commands that read it). ``NAME=VALUE`` words in front of a command
  are its environment (``export NAME=VALUE`` that of the block's later commands): a
  relative path in VALUE that is not in the block's folder is the clone's, and PYTHONPATH
  keeps this tree after the user's entries. Every marker gives its
  reason; a ``START`` must match a command of its block (in a python block, a text of it).
- Never shorten a block to make it fast; mark it ``tiny`` or ``parse-only`` with the time it
  takes.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numba.core.config
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))

PYTHON = "python"
SHELLS = ("sh", "bash", "console")
COLLECTED = (PYTHON, *SHELLS)
"""Fence languages whose blocks are run."""

MODES = ("tiny", "parse-only", "skip", "real-data", "continues", "file")
"""What a ``doc-test`` marker may say (see the module docstring)."""

TIMEOUT_S = 600
"""Longest a single command or python block may take."""

_FENCE = re.compile(r"^ {0,3}(?P<fence>`{3,}|~{3,})\s*(?P<lang>[^\s`]*)")
_MARKER = re.compile(r"^\s*<!--\s*doc-test:(?P<body>.*?)-->\s*$")
_MARKER_BODY = re.compile(
    r"^\s*(?P<mode>[a-z-]+)\s*(?:`(?P<start>[^`]+)`\s*)?(?P<options>[^—]*?)\s*—\s*"
    r"(?P<reason>.*?)\s*$")
_AGCCTL = ("agcctl", ".venv/bin/agcctl")
_PYTHONS = ("python", "python3", ".venv/bin/python", ".venv/bin/python3")
_SHELL_OPERATORS = (">", ">>", "<", "|", "2>", "2>&1")
_ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")


@dataclass(frozen=True)
class Marker:
    """One ``<!-- doc-test: … -->`` comment above a block."""

    line: int
    text: str
    mode: str = ""
    start: str = ""
    reason: str = ""
    options: tuple[str, ...] = ()


@dataclass
class Block:
    """One fenced block of a page."""

    page: str
    line: int
    lang: str
    code: str
    markers: list[Marker] = field(default_factory=list)

    @property
    def id(self) -> str:
        """``page:line`` of the opening fence."""
        return f"{self.page}:{self.line}"

    def marker(self, command: Command | None = None) -> Marker | None:
        """The marker of one of its commands, else of the whole block (None: unmarked)."""
        for marker in self.markers:
            if marker.start and command is not None and command.text.startswith(marker.start):
                return marker
        return next((m for m in self.markers if not m.start), None)

    def mode(self, command: Command | None = None) -> str:
        """The mode of the block, or of one of its commands (``run`` when unmarked)."""
        marker = self.marker(command)
        return "run" if marker is None else marker.mode


@dataclass(frozen=True)
class Command:
    """One command of a shell block: its words (quotes removed) and where it runs."""

    words: tuple[str, ...]
    background: bool = False

    @property
    def text(self) -> str:
        """The words separated by single spaces (what a marker's START is matched against)."""
        return " ".join(self.words)

    @property
    def assignments(self) -> dict[str, str]:
        """The ``NAME=VALUE`` words in front of the command (its environment)."""
        out = {}
        for word in self.words:
            if not _ASSIGNMENT.match(word):
                break
            name, _, value = word.partition("=")
            out[name] = value
        return out

    @property
    def program(self) -> tuple[str, tuple[str, ...]]:
        """``("agcctl" | "python" | "other", arguments)``; ``NAME=VALUE`` words and a leading
        ``sudo`` are dropped."""
        words = self.words[len(self.assignments):]
        words = words[1:] if words[0] == "sudo" else words
        if words[0] in _AGCCTL:
            return "agcctl", words[1:]
        if words[0] in _PYTHONS:
            return "python", words[1:]
        return "other", words


def _parse_page(path: Path) -> tuple[list[Block], list[Marker], list[int]]:
    """Blocks of a page, its markers attached to no block, and the lines of bare fences."""
    return _parse_text(path.relative_to(ROOT).as_posix(), path.read_text(encoding="utf-8"))


def _parse_text(page: str, text: str) -> tuple[list[Block], list[Marker], list[int]]:
    """:func:`_parse_page` of the text of ``page``."""
    lines = text.splitlines()
    blocks, stray, bare = [], [], []
    pending: list[Marker] = []
    i = 0
    while i < len(lines):
        marker = _MARKER.match(lines[i])
        fence = _FENCE.match(lines[i])
        if marker:
            pending.append(_marker(i + 1, marker["body"]))
            i += 1
            continue
        if fence:
            close = re.compile(rf"^ {{0,3}}{fence['fence'][0]}{{{len(fence['fence'])},}}\s*$")
            end = next((j for j in range(i + 1, len(lines)) if close.match(lines[j])), len(lines))
            if not fence["lang"]:
                bare.append(i + 1)
            blocks.append(Block(page, i + 1, fence["lang"], "\n".join(lines[i + 1:end]) + "\n",
                                pending))
            pending = []
            i = end + 1
            continue
        stray.extend(pending)
        pending = []
        i += 1
    return blocks, stray + pending, bare


def _marker(line: int, body: str) -> Marker:
    match = _MARKER_BODY.match(body)
    if not match:
        return Marker(line, body.strip())
    return Marker(line, body.strip(), match["mode"], (match["start"] or "").strip(),
                  match["reason"], tuple(shlex.split(match["options"])))


PARSED = {path: _parse_page(path) for path in PAGES}
BLOCKS = [block for blocks, _, _ in PARSED.values() for block in blocks]
RUN_BLOCKS = [block for block in BLOCKS if block.lang in COLLECTED]


def _logical_lines(block: Block) -> list[str]:
    """The block's command lines: continuations joined, console output left out."""
    raw = block.code.splitlines()
    if block.lang == "console":
        kept, inside = [], False
        for line in raw:
            if line.startswith("$ "):
                kept.append(line[2:])
                inside = line.endswith("\\")
            elif inside:
                kept.append(line)
                inside = line.endswith("\\")
        raw = kept
    joined, current = [], ""
    for line in raw:
        if line.endswith("\\"):
            current += line[:-1] + " "
            continue
        joined.append(current + line)
        current = ""
    return joined + ([current] if current.strip() else [])


def commands(block: Block) -> list[Command]:
    """The commands of a shell block, in order."""
    found = []
    for line in _logical_lines(block):
        words: list[str] = []
        for word in [*shlex.split(line, comments=True), ";"]:
            if word in ("&&", ";", "&"):
                if words:
                    found.append(Command(tuple(words), background=word == "&"))
                words = []
            else:
                words.append(word)
    return found


def _selected(block: Block, marker: Marker) -> bool:
    return any(command.text.startswith(marker.start) for command in commands(block))


# --- the static checks: they make sure the tests below cannot pass by finding nothing ----


def test_collector_finds_the_blocks():
    by_page = {}
    for block in RUN_BLOCKS:
        by_page.setdefault(block.page, []).append(block)
    assert len(by_page.get("README.md", [])) >= 9, by_page.get("README.md")
    assert len(RUN_BLOCKS) >= 30 and len(by_page) >= 12, sorted(by_page)
    python = [block for block in RUN_BLOCKS if block.lang == PYTHON]
    assert len(python) >= 6
    assert sum(len(commands(block)) for block in RUN_BLOCKS if block.lang in SHELLS) >= 60
    readme = next(b for b in by_page["README.md"] if "bes_step" in b.code)
    assert readme.lang == PYTHON and readme.mode() == "run"


def test_every_fence_names_its_language():
    bare = [f"{path.relative_to(ROOT)}:{line}" for path, (_, _, lines) in PARSED.items()
            for line in lines]
    assert not bare, ("fenced blocks without a language (use text for output, file "
                      f"formats and synopses that are not run): {bare}")


def test_every_marker_has_a_mode_a_reason_and_a_block():
    problems = []
    for path, (blocks, stray, _) in PARSED.items():
        page = path.relative_to(ROOT).as_posix()
        problems += [f"{page}:{m.line}: marker above no fenced block" for m in stray]
        for block in blocks:
            for m in block.markers:
                where = f"{page}:{m.line}"
                if m.mode not in MODES:
                    problems.append(f"{where}: {m.text!r}: expected 'MODE — REASON' or "
                                    f"'MODE `START` — REASON' with MODE one of {MODES}")
                elif len(m.reason) < 10:
                    problems.append(f"{where}: {m.text!r}: the reason is missing or too short")
                elif m.mode == "file":
                    if not re.fullmatch(r"[\w.-]+", m.start):
                        problems.append(f"{where}: file needs `NAME`, a file name")
                elif block.lang not in COLLECTED:
                    problems.append(f"{where}: marker on a {block.lang or 'bare'} block, "
                                    "which is not run")
                elif block.lang == PYTHON and m.start and not (
                        m.mode == "tiny" and m.start in block.code and len(m.options) == 1):
                    problems.append(f"{where}: in a python block, `START` is for tiny: a text "
                                    "of the block, and the one word that replaces it")
                elif block.lang != PYTHON and m.start and not _selected(block, m):
                    problems.append(f"{where}: `{m.start}` starts no command of the block")
                elif m.mode == "continues" and (block.lang != PYTHON or m.start):
                    problems.append(f"{where}: continues is for a whole python block")
                elif m.mode == "real-data" and block.lang == PYTHON:
                    problems.append(f"{where}: real-data is for shell commands")
                elif (m.mode == "tiny") != bool(m.options):
                    problems.append(f"{where}: OPTION VALUE pairs go with tiny, and tiny "
                                    "needs them")
                elif m.mode == "tiny" and block.lang != PYTHON and not (
                        m.start and len(m.options) % 2 == 0
                        and all(o.startswith("--") for o in m.options[::2])):
                    problems.append(f"{where}: tiny is for commands (a `START`), with "
                                    "--OPTION VALUE pairs")
    assert not problems, "\n".join(problems)


def test_markers_parse_as_documented():
    text = "a\n<!-- doc-test: skip `sudo agcctl` — needs root and the vcan module -->\n```sh\n"
    text += "sudo agcctl vcan up\nagcctl lqr  # comment\n```\n<!-- doc-test: skip — x -->\n"
    blocks, stray, bare = _parse_text("docs/x.md", text)
    (block,) = blocks
    assert block.markers[0] == Marker(2, block.markers[0].text, "skip", "sudo agcctl",
                                      "needs root and the vcan module")
    assert [c.text for c in commands(block)] == ["sudo agcctl vcan up", "agcctl lqr"]
    assert [block.mode(c) for c in commands(block)] == ["skip", "run"]
    assert [m.line for m in stray] == [7] and bare == []


def test_tiny_sets_the_documented_options():
    text = ("<!-- doc-test: tiny `agcctl mpc` --days 0.02 --out o — a day takes minutes -->\n"
            "```sh\nagcctl mpc --config size-200mw-15min --days 1\n```\n")
    ((block,), _, _) = _parse_text("docs/x.md", text)
    (command,) = commands(block)
    marker = block.marker(command)
    assert (marker.mode, marker.start, marker.options, marker.reason) == (
        "tiny", "agcctl mpc", ("--days", "0.02", "--out", "o"), "a day takes minutes")
    assert tinier(command.program[1], marker.options) == (
        "mpc", "--config", "size-200mw-15min", "--days", "0.02", "--out", "o")


# --- running the blocks ----------------------------------------------------------------


def _env(tmp_path: Path) -> dict[str, str]:
    env = {key: value for key, value in os.environ.items()
           if key not in ("AGCCTL_PLUGINS", "VIRTUAL_ENV")}
    env.update(PYTHONPATH=str(ROOT), AGCCTL_CACHE=str(tmp_path / "cache"),
               NUMBA_CACHE_DIR=env.get("NUMBA_CACHE_DIR") or str(numba.core.config.CACHE_DIR),
               MPLBACKEND="Agg")
    return env


def _run(argv: list[str], where: str, cwd: Path, env: dict[str, str]) -> None:
    try:
        done = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True,
                              timeout=TIMEOUT_S, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{where}: still running after {TIMEOUT_S} s: mark it parse-only with the "
                    "time it takes")
    if done.returncode != 0:
        pytest.fail(f"{where}: exit code {done.returncode}\n--- stdout (end)\n"
                    f"{done.stdout[-3000:]}\n--- stderr (end)\n{done.stderr[-3000:]}")


PARSE_SCRIPT = """
import argparse, runpy, sys
class Parsed(BaseException):
    pass
original = argparse.ArgumentParser.parse_args
def parse_args(self, args=None, namespace=None):
    original(self, args, namespace)
    raise Parsed
argparse.ArgumentParser.parse_args = parse_args
sys.argv = sys.argv[1:]
sys.path.insert(0, sys.argv[0].rpartition("/")[0] or ".")
try:
    runpy.run_path(sys.argv[0], run_name="__main__")
except Parsed:
    sys.exit(0)
sys.exit(f"{sys.argv[0]} ended without parsing its arguments")
"""
"""Run a python script up to its ``parse_args()`` (argv: the script and its arguments)."""

IMPORTS_SCRIPT = """
import ast, sys
source = open(sys.argv[1], encoding="utf-8").read()
tree = ast.parse(source, sys.argv[1])
imports = [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]
exec(compile(ast.Module(body=imports, type_ignores=[]), sys.argv[1], "exec"), {})
"""
"""Compile a python file and run only its imports (a parse-only python block)."""


def _unbracket(words: tuple[str, ...]) -> list[str]:
    """A synopsis' words with the ``[`` ``]`` around its optional parts dropped."""
    return [word.removeprefix("[").removesuffix("]") for word in words]


PARSE_AGCCTL = """
import sys
from agcctl.cli.app import build_parser
from agcctl.cli.options import load_command_line_plugins
load_command_line_plugins(sys.argv[1:])
build_parser().parse_args(sys.argv[1:])
"""
"""Parse agcctl's arguments in a process of its own, its plug-ins loaded first (as ``main``)."""


def _parse_agcctl(args: list[str], where: str, cwd: Path, env: dict[str, str]) -> None:
    """Parse an agcctl command line; with plug-ins (``-p``, ``AGCCTL_PLUGINS``) in a
    process of its own, so that their laws are not registered in this one."""
    if "-p" in args or env.get("AGCCTL_PLUGINS"):
        try:
            _run([sys.executable, "-c", PARSE_AGCCTL, *args], where, cwd, env)
        except pytest.fail.Exception as failed:
            pytest.fail(f"{where}: the parser refuses it: {failed}")
        return
    from agcctl.cli.app import build_parser

    try:
        build_parser().parse_args(args)
    except SystemExit as stop:
        if stop.code not in (0, None):  # 0: --help, --version
            pytest.fail(f"{where}: agcctl {shlex.join(args)}: the parser refuses it "
                        f"(exit {stop.code}; its message is above)")


def _script(args: list[str], cwd: Path) -> list[str]:
    """Arguments of ``python``, a relative script path taken from the clone when it is one."""
    if args and not args[0].startswith("-") and not (cwd / args[0]).exists() \
            and (ROOT / args[0]).is_file():
        return [str(ROOT / args[0]), *args[1:]]
    return args


def tinier(args: tuple[str, ...], options: tuple[str, ...]) -> tuple[str, ...]:
    """``args`` with each ``OPTION VALUE`` pair of ``options`` set (replaced or appended)."""
    out = list(args)
    for option, value in zip(options[::2], options[1::2]):
        if option in out[:-1]:
            out[out.index(option) + 1] = value
        else:
            out += [option, value]
    return tuple(out)


def _run_command(block: Block, command: Command, cwd: Path, env: dict[str, str]) -> str:
    """Run (or parse, or skip) one shell command; return what was done."""
    mode = block.mode(command)
    kind, args = command.program
    where = f"{block.id}: {command.text}"
    if mode == "skip":
        return f"skipped: {command.text}"
    if mode == "parse-only":
        if kind == "agcctl":
            _parse_agcctl(_unbracket(args), where, cwd, env)
        elif kind == "python" and args and not args[0].startswith("-"):
            _run([sys.executable, "-c", PARSE_SCRIPT, *_script(_unbracket(args), cwd)],
                 where, cwd, env)
        else:
            pytest.fail(f"{where}: parse-only is for agcctl and python scripts: mark it skip")
        return f"parsed: {command.text}"
    if mode == "tiny":
        args = tinier(args, block.marker(command).options)
    if command.assignments:
        env = _assigned(env, command.assignments, cwd)
    if command.background or "sudo" in command.words[:len(command.assignments) + 1]:
        pytest.fail(f"{where}: a command run in the background or with sudo cannot be run by "
                    "the test: mark it parse-only or skip, with the reason")
    if kind == "agcctl":
        _run([sys.executable, "-m", "agcctl.cli", *args], where, cwd, env)
    elif kind == "python":
        _run([sys.executable, *_script(list(args), cwd)], where, cwd, env)
    else:
        text = " ".join(word if word in _SHELL_OPERATORS else shlex.quote(word)
                        for word in command.words)
        _run(["bash", "-c", text], where, cwd, env)
    return f"ran: {command.text}"


def _assigned(env: dict[str, str], assignments: dict[str, str], cwd: Path) -> dict[str, str]:
    """``env`` with a command's ``NAME=VALUE`` words.

    A relative path in VALUE (``:``-separated) that is not in the block's folder but is in
    the clone is the clone's (as when the user runs the command from its root); PYTHONPATH
    keeps this tree after the user's entries, so that ``agcctl`` is still this tree's.
    """
    out = dict(env)
    for name, value in assignments.items():
        parts = [str(ROOT / part) if part and not os.path.isabs(part)
                 and not (cwd / part).exists() and (ROOT / part).exists() else part
                 for part in value.split(os.pathsep)]
        if name == "PYTHONPATH":
            parts.append(env["PYTHONPATH"])
        out[name] = os.pathsep.join(parts)
    return out


def _write_files(block: Block, cwd: Path) -> list[str]:
    """Write the page's ``file`` blocks into ``cwd``; return their names."""
    written = []
    for other in BLOCKS:
        for marker in other.markers:
            if other.page == block.page and marker.mode == "file":
                (cwd / marker.start).write_text(other.code, encoding="utf-8")
                written.append(marker.start)
    return written


def _python_chain(block: Block) -> list[Block]:
    """The python blocks that ``block`` runs after (``continues``), then ``block``."""
    chain = [block]
    while chain[0].mode() == "continues":
        before = [b for b in RUN_BLOCKS if b.page == block.page and b.lang == PYTHON
                  and b.line < chain[0].line]
        if not before:
            pytest.fail(f"{block.id}: continues, but no python block is above it")
        chain.insert(0, before[-1])
    return chain


def _tiny_code(block: Block) -> str:
    """A python block's code with each ``tiny `TEXT` WORD`` marker's TEXT replaced by WORD."""
    code = block.code
    for marker in block.markers:
        if marker.mode == "tiny":
            code = code.replace(marker.start, marker.options[0])
    return code


def _run_python(block: Block, cwd: Path, env: dict[str, str]) -> str:
    mode = block.mode()
    if mode == "skip":
        pytest.skip(f"{block.id}: marked skip: {block.markers[0].reason}")
    chain = _python_chain(block)
    script = cwd / "block.py"
    script.write_text("".join(_tiny_code(b) for b in chain), encoding="utf-8")
    if mode == "parse-only":
        _run([sys.executable, "-c", IMPORTS_SCRIPT, str(script)], block.id, cwd, env)
        return "compiled, imports run"
    if any(b.mode() == "parse-only" for b in chain):
        pytest.fail(f"{block.id}: continues a parse-only block")
    _run([sys.executable, str(script)], block.id, cwd, env)
    return "ran"


def _marks(block: Block) -> list:
    if any(m.mode == "real-data" for m in block.markers):
        return [pytest.mark.real_data]
    return []


@pytest.mark.parametrize(
    "block", [pytest.param(b, id=b.id, marks=_marks(b)) for b in RUN_BLOCKS])
def test_doc_block(block: Block, tmp_path: Path):
    cwd = tmp_path / "work"
    cwd.mkdir()
    env = _env(tmp_path)
    for name in _write_files(block, cwd):
        print(f"wrote {name} (a file block of the page)")
    if block.lang == PYTHON:
        print(_run_python(block, cwd, env))
        return
    found = commands(block)
    assert found, f"{block.id}: a shell block without a command (make it text)"
    if all(block.mode(command) == "skip" for command in found):
        pytest.skip(f"{block.id}: marked skip: "
                    + "; ".join(m.reason for m in block.markers if m.mode == "skip"))
    for command in found:
        if command.words[0] == "export":  # for the block's later commands
            env = _assigned(env, Command(command.words[1:]).assignments, cwd)
            print(f"exported: {command.text}")
            continue
        print(_run_command(block, command, cwd, env))


def test_parse_only_refuses_a_removed_option():
    block = Block("x.md", 1, "sh", "agcctl simulate --no-such-option\n",
                  [Marker(0, "", "parse-only", "", "for the test")])
    with pytest.raises(pytest.fail.Exception, match="the parser refuses it"):
        _run_command(block, commands(block)[0], ROOT, dict(os.environ))


def test_parse_only_with_a_plugin_refuses_a_removed_option(tmp_path: Path):
    env = _assigned(_env(tmp_path), {"PYTHONPATH": "docs/examples"}, tmp_path)
    for text, refused in (("agcctl -p pisoc_law simulate --controller pisoc\n", False),
                          ("agcctl -p pisoc_law simulate --controller pisoc --nope\n", True)):
        block = Block("x.md", 1, "sh", text, [Marker(0, "", "parse-only", "", "for the test")])
        if refused:
            with pytest.raises(pytest.fail.Exception, match="the parser refuses it"):
                _run_command(block, commands(block)[0], tmp_path, env)
        else:
            assert _run_command(block, commands(block)[0], tmp_path, env).startswith("parsed")
