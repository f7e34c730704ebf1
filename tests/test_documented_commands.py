"""Every shell command shown in README.md and docs/*.md runs as shown.

Commands are the lines of the documents' code blocks: every line of a ```sh block, and in
other blocks (```text, unlabelled, indented) the lines that start with a command
(`.venv/bin/...`, `screwrail`, `python -m`, `make`, `rerun`, `openssl`, `pytest`, with
optional `VAR=value` assignments before it). Python and JSON blocks are code, not commands.
`.venv/bin/X` is this test's own interpreter folder (`sys.executable`'s), so the test checks
the installation it runs in.

How each command is checked (`plan`):

- **run**: executed as shown, in a fresh folder that links every top-level entry of the
  repository (so `examples/...` resolves and outputs such as `out/` stay out of the
  checkout); it must exit 0, and `EXPECTED_OUTPUT` names text its output must contain.
  Absolute system folders in a command (`/etc/screwrail/`) are redirected into that folder.
- **help**: a command that runs for minutes, serves until stopped, needs a running stack,
  a display or a second machine (`LONG`, each with its reason), and every synopsis (a line
  with `[optional]`, `<placeholder>`, `a|b` or an upper-case placeholder such as `DIR`) runs
  its sub-command with `--help` instead. The help must exit 0 and mention every `--flag`
  the document shows; for a flag whose help lists its choices (`{a,b}`), the value shown
  must be one of them; for `a|b` sub-commands, the parent's help must list each.
- **make**: `make -n TARGET` (the recipe exists), then the `--help` of every `screwrail`
  command in the recipe.
- **collect**: `pytest ... --collect-only` (the suite a document names exists and collects).

The subprocess-running cases are marked `slow`; the extraction and the plan are checked by
fast tests.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DOCUMENTS = ("README.md", *sorted(p.relative_to(REPO).as_posix()
                                  for p in (REPO / "docs").glob("*.md")))

RUN_TIMEOUT_S = 600.0
HELP_TIMEOUT_S = 300.0

# Command paths (program + sub-command words) that are checked through --help, and why.
LONG: dict[tuple[str, ...], str] = {
    ("screwrail", "up"): "runs the whole stack until stopped (minutes)",
    ("screwrail", "demo"): "three stack runs, minutes",
    ("python", "-m", "screwrail.demo"): "the demo as a module, minutes",
    ("screwrail", "experiment"): "the paper's experiments, minutes of CPU",
    ("python", "-m", "experiments.cli"): "the experiments as a module, minutes of CPU",
    ("screwrail", "operator", "serve"): "serves a VR device until it disconnects",
    ("screwrail", "operator", "emulate"): "streams to a running operator bridge",
    ("screwrail", "run"): "a service runs until stopped and needs a router",
    ("screwrail", "enable"): "talks to a running stack",
    ("rerun",): "opens the viewer, which needs a display",
    ("docker",): "needs a Docker engine",
    ("python", "-m", "bench"): "benchmarks run for seconds to minutes and print timings",
}
# Commands whose output must contain a text (the claim the document makes next to them).
EXPECTED_OUTPUT: dict[str, str] = {
    "screwrail identify examples/door_demonstration.csv": "revolute",
}
# System folders a documented command writes to, redirected into the test's folder.
REDIRECTED = ("/etc/screwrail/",)
# The value of a sub-command placeholder when only its --help is run.
PLACEHOLDER_WORDS = {"<service>": "controller", "<svc>": "controller"}

FENCE = re.compile(r"^(\s*)```\s*([\w+-]*)\s*$")
SHELL_BLOCKS = frozenset({"sh", "bash", "shell", "console"})
CODE_BLOCKS = frozenset({"python", "py", "json", "json5", "yaml", "yml", "toml", "jsonl"})
COMMAND_START = re.compile(
    r"^(?:[A-Z_][A-Z0-9_]*=\S*\s+)*(?:\.venv/bin/\S+|screwrail|python3?|make|rerun|docker|"
    r"openssl|pytest)(?:\s|$)")
ENV_ASSIGNMENT = re.compile(r"^[A-Z_][A-Z0-9_]*=")
WORD = re.compile(r"^[a-z][a-z0-9_]*(?:-[a-z0-9_]+)*$")
MODULE = re.compile(r"^[a-z_][\w.]*$")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]*")
UPPER_PLACEHOLDER = re.compile(r"^(?:[A-Z]|[A-Z][A-Z_]+[A-Z])(?:\.\w+)?$")


@dataclass(frozen=True)
class Command:
    """One documented command: where it is shown and its text (continuations joined)."""

    doc: str
    line: int
    text: str
    block: int  # index of its code block in the document (commands of a block run in order)

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"


@dataclass(frozen=True)
class Plan:
    """How a command is checked."""

    command: Command
    mode: str  # "run", "help", "make", "collect"
    path: tuple[str, ...]  # program + sub-command words (help, make)
    argv: tuple[str, ...]  # as shown, with the program mapped (run, collect)
    env: dict[str, str] = field(default_factory=dict)
    reason: str = ""
    flags: tuple[str, ...] = ()
    values: tuple[tuple[str, str], ...] = ()  # (flag, value shown), for choice checks
    alternatives: tuple[str, ...] = ()  # `a|b` sub-commands the parent's help must list


def _code_lines(doc: str) -> Iterator[tuple[int, int, str, str]]:
    """(line number, block index, block language or 'indented', line) of every code line."""
    lines = (REPO / doc).read_text(encoding="utf-8").splitlines()
    language: str | None = None
    block = -1
    for number, line in enumerate(lines, 1):
        m = FENCE.match(line)
        if m:
            if language is None:
                language, block = m.group(2).lower(), block + 1
            else:
                language = None
            continue
        if language is not None:
            yield number, block, language, line
        elif line.startswith("    ") and line.strip():
            block += 1  # an indented line is its own block (continuations stay together)
            yield number, block, "indented", line


def extract(doc: str) -> list[Command]:
    """The commands shown in one document, continuation lines joined."""
    out: list[Command] = []
    pending: tuple[int, int, str] | None = None
    for number, block, language, raw in _code_lines(doc):
        if language in CODE_BLOCKS:
            continue
        line = raw.strip()
        if pending is not None:
            start, pblock, text = pending
            text = text + " " + line.removesuffix("\\").strip()
            if line.endswith("\\"):
                pending = (start, pblock, text)
            else:
                out.append(Command(doc, start, text, pblock))
                pending = None
            continue
        if not line or line.startswith("#"):
            continue
        if language in SHELL_BLOCKS or COMMAND_START.match(line):
            if line.endswith("\\"):
                pending = (number, block, line.removesuffix("\\").strip())
            else:
                out.append(Command(doc, number, line, block))
    return out


def documented_commands() -> list[Command]:
    return [c for doc in DOCUMENTS for c in extract(doc)]


def _is_placeholder(token: str) -> bool:
    return (any(ch in token for ch in "[]<>|") or "..." in token
            or bool(UPPER_PLACEHOLDER.match(token)))


def _program(token: str) -> str:
    """The executable of a documented program name, in this test's installation."""
    if token.startswith(".venv/bin/"):
        name = token.removeprefix(".venv/bin/")
        return sys.executable if name in ("python", "python3") else str(BIN / name)
    if token in ("python", "python3"):
        return sys.executable
    if token in ("screwrail", "pytest", "rerun"):
        return str(BIN / token)
    return token


def _canonical(token: str) -> str:
    """The documented program name without `.venv/bin/` (for the LONG table)."""
    name = token.removeprefix(".venv/bin/")
    return "python" if name == "python3" else name


def plan(command: Command) -> Plan:
    tokens = shlex.split(command.text, comments=True)
    env: dict[str, str] = {}
    while tokens and ENV_ASSIGNMENT.match(tokens[0]):
        key, _, value = tokens.pop(0).partition("=")
        env[key] = value
    assert tokens, f"{command.where}: no program in {command.text!r}"
    name = _canonical(tokens[0])
    rest = tokens[1:]
    path: list[str] = [name]
    alternatives: tuple[str, ...] = ()
    i = 0
    if name == "python" and rest[:1] == ["-m"] and len(rest) > 1:
        path += ["-m", rest[1]]
        i = 2
    while i < len(rest):
        token = rest[i]
        if token in PLACEHOLDER_WORDS:
            path.append(PLACEHOLDER_WORDS[token])
        elif "|" in token and all(WORD.match(a) for a in token.split("|")):
            alternatives = tuple(token.split("|"))
            path.append(alternatives[0])
        elif WORD.match(token):
            path.append(token)
        else:
            break
        i += 1
    shown = " ".join(rest)  # without the comment
    synopsis = any(_is_placeholder(t) for t in rest)
    flags = tuple(dict.fromkeys(FLAG.findall(shown)))
    values = tuple((t, rest[j + 1]) for j, t in enumerate(rest[:-1])
                   if FLAG.fullmatch(t) and not rest[j + 1].startswith("-")
                   and not _is_placeholder(rest[j + 1]))
    argv = (_program(tokens[0]), *rest)
    if name == "make":
        return Plan(command, "make", tuple(path), argv, env, "builds the venv, runs for minutes")
    if name == "pytest" or path[:3] == ["python", "-m", "pytest"]:
        return Plan(command, "collect", tuple(path), argv, env, "a test suite runs for minutes")
    long_reason = next((reason for prefix, reason in LONG.items()
                        if tuple(path[:len(prefix)]) == prefix
                        or (prefix[:2] == ("python", "-m") and len(path) > 2
                            and path[2].split(".")[0] == prefix[2])), None)
    if synopsis or long_reason:
        return Plan(command, "help", tuple(path), argv, env,
                    long_reason or "a synopsis (placeholders), not a concrete command",
                    flags, () if synopsis else values, alternatives)
    return Plan(command, "run", tuple(path), argv, env)


def _run(argv: list[str], cwd: Path, env: dict[str, str], timeout: float,
         where: str) -> subprocess.CompletedProcess[str]:
    full_env = {**os.environ, **env, "PYTHONUNBUFFERED": "1"}
    full_env["PATH"] = f"{BIN}{os.pathsep}{full_env.get('PATH', '')}"
    try:
        result = subprocess.run(argv, cwd=cwd, env=full_env, capture_output=True, text=True,
                                timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{where}: `{shlex.join(argv)}` did not finish in {timeout:.0f} s")
    except FileNotFoundError as exc:
        pytest.fail(f"{where}: `{shlex.join(argv)}`: {exc}")
    if result.returncode != 0:
        pytest.fail(f"{where}: `{shlex.join(argv)}` exited {result.returncode}\n"
                    f"stdout:\n{result.stdout[-3000:]}\nstderr:\n{result.stderr[-3000:]}")
    return result


def _help_argv(path: tuple[str, ...]) -> list[str]:
    return [_program(path[0]), *path[1:], "--help"]


def check_help(p: Plan, cwd: Path) -> None:
    result = _run(_help_argv(p.path), cwd, p.env, HELP_TIMEOUT_S, p.command.where)
    text = result.stdout + result.stderr
    missing = [f for f in p.flags if not re.search(rf"(?<![\w-]){re.escape(f)}(?![\w-])", text)]
    assert not missing, (f"{p.command.where}: `{p.command.text}` shows {missing}, which "
                         f"`{shlex.join(p.path)} --help` does not know:\n{text[-3000:]}")
    for flag, value in p.values:
        m = re.search(rf"{re.escape(flag)} \{{([^}}]+)\}}", text)
        if m:
            choices = m.group(1).split(",")
            assert value in choices, (f"{p.command.where}: {flag} {value!r} is not one of "
                                      f"{choices}")
    if p.alternatives:
        parent = _run(_help_argv(p.path[:-1]), cwd, p.env, HELP_TIMEOUT_S, p.command.where)
        absent = [a for a in p.alternatives if a not in parent.stdout]
        assert not absent, f"{p.command.where}: {absent} not in `{shlex.join(p.path[:-1])} --help`"


def check_make(p: Plan) -> None:
    dry = _run(["make", "-n", *p.argv[1:]], REPO, p.env, HELP_TIMEOUT_S, p.command.where)
    recipe = [line for line in dry.stdout.splitlines() if line.strip()]
    assert recipe, f"{p.command.where}: `make -n {shlex.join(p.argv[1:])}` prints no recipe"
    for line in recipe:
        tokens = shlex.split(line)
        if tokens and tokens[0].endswith("/screwrail"):
            sub = plan(Command(p.command.doc, p.command.line,
                               shlex.join(["screwrail", *tokens[1:]]), -1))
            check_help(Plan(sub.command, "help", sub.path, (), {}, "the make recipe",
                            sub.flags, sub.values), REPO)


def check_collect(p: Plan) -> None:
    argv = [*p.argv, "--collect-only", "-q", "-p", "no:cacheprovider"]
    result = _run(argv, REPO, p.env, HELP_TIMEOUT_S, p.command.where)
    # `-q` prints "N tests collected", `-qq` one "file.py: N" line per file
    total = sum(int(n) for n in re.findall(r"^\S+\.py: (\d+)$", result.stdout, re.M))
    total += sum(int(n) for n in re.findall(r"\b(\d+) tests? collected", result.stdout))
    assert total > 0, f"{p.command.where}: nothing collected:\n{result.stdout[-2000:]}"


def user_folder(tmp: Path) -> Path:
    """A folder that looks like the checkout (top-level entries linked) but is writable."""
    for entry in REPO.iterdir():
        if entry.name not in (".git", ".venv", "out"):
            (tmp / entry.name).symlink_to(entry)
    return tmp


def check_run(p: Plan, cwd: Path) -> None:
    argv = list(p.argv)
    for root in REDIRECTED:
        argv = [a.replace(root, f"{cwd}{root}") for a in argv]
    result = _run(argv, cwd, p.env, RUN_TIMEOUT_S, p.command.where)
    for shown, text in EXPECTED_OUTPUT.items():
        if shown in p.command.text:
            assert text in result.stdout, (f"{p.command.where}: expected {text!r} in the "
                                           f"output of `{p.command.text}`:\n{result.stdout}")


# ---- fast checks: what is extracted and how it is planned --------------------------------

def test_the_readme_shows_its_two_commands() -> None:
    readme = [c.text.split("#")[0].strip() for c in extract("README.md")]
    assert readme[:2] == ["make demo", "make test"], readme


def test_every_document_command_has_a_plan() -> None:
    commands = documented_commands()
    assert len(commands) > 20, [c.where for c in commands]
    plans = [plan(c) for c in commands]
    modes = {p.mode for p in plans}
    assert modes == {"run", "help", "make", "collect"}, modes
    for p in plans:
        assert p.mode != "help" or p.reason, p
        assert not any(_is_placeholder(a) for a in p.argv[1:]) or p.mode != "run", p


def test_every_long_entry_is_about_a_real_command() -> None:
    """No stale entry: each LONG prefix matches a documented command or a README promise."""
    paths = [plan(c).path for c in documented_commands()]
    unused = [prefix for prefix in LONG
              if not any(path[:len(prefix)] == prefix
                         or (prefix[:2] == ("python", "-m") and len(path) > 2
                             and path[2].split(".")[0] == prefix[2]) for path in paths)
              and prefix not in {("docker",), ("screwrail", "operator", "emulate")}]
    assert not unused, unused


def test_the_plan_of_known_lines() -> None:
    def p(text: str) -> Plan:
        return plan(Command("x.md", 1, text, 0))

    up = p(".venv/bin/screwrail up --scenario door_short --record out/stack.rrd")
    assert (up.mode, up.path, up.values) == ("help", ("screwrail", "up"),
                                             (("--scenario", "door_short"),
                                              ("--record", "out/stack.rrd")))
    exp = p("screwrail experiment table1|free-motion|interaction|all [--out DIR] [--seed N]")
    assert exp.path == ("screwrail", "experiment", "table1") and exp.flags == ("--out", "--seed")
    assert exp.alternatives == ("table1", "free-motion", "interaction", "all")
    run = p("ZENOH_CONFIG=/etc/x.json5 screwrail run <service> [--connect tcp/127.0.0.1:7447]")
    assert run.path == ("screwrail", "run", "controller") and run.env == {
        "ZENOH_CONFIG": "/etc/x.json5"}
    assert p("python -m services.telemetry.synthetic --duration 60 --decimation N").mode == "help"
    assert p("python -m bench.loop --seconds 10").mode == "help"
    assert p(".venv/bin/screwrail identify examples/door_demonstration.csv --json").mode == "run"
    assert p("make demo").mode == "make" and p(".venv/bin/pytest -q tests/contract").mode == (
        "collect")


# ---- slow checks: run them ----------------------------------------------------------------

def _blocks() -> list[list[Command]]:
    blocks: dict[tuple[str, int], list[Command]] = {}
    for c in documented_commands():
        blocks.setdefault((c.doc, c.block), []).append(c)
    return list(blocks.values())


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a block runs up to ~8 subprocesses, each a CLI start-up
@pytest.mark.parametrize("block", _blocks(), ids=lambda b: b[0].where)
def test_documented_commands_run(block: list[Command], tmp_path: Path) -> None:
    """The commands of one code block, in order, in one user folder."""
    cwd = user_folder(tmp_path)
    for command in block:
        p = plan(command)
        if p.mode == "run":
            check_run(p, cwd)
        elif p.mode == "help":
            check_help(p, cwd)
        elif p.mode == "make":
            check_make(p)
        else:
            check_collect(p)
