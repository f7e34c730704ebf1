"""The repository speaks only of the product, and depends on nothing outside itself.

Every tracked text file (docs, code, docstrings, comments, help texts, tests, build files)
is searched for the vocabulary of how the work was organised instead of what the product
does: numbered work items ("issue 9"), work periods ("session 2"), roles in the team ("the
lead wires ...", "another helper's"), commit hashes cited in prose, and internal documents
that are not part of the repository. A second test checks that no file refers to a folder
beside the checkout or to an absolute path of the machine it was written on.

The patterns are precise on purpose: a Zenoh *session*, a screw's *lead* (2πh per
revolution) or a helper *function* are product words and do not match.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
THIS_FILE = Path(__file__).resolve().relative_to(REPO).as_posix()

BINARY_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".gif", ".rrd", ".npz", ".npy", ".whl",
                             ".gz", ".zip", ".pdf"})
# Reference data: JSON documents (robot data, the paper's table, the vendored compose
# specification) are searched only by the outside-path test, not for prose vocabulary.
DATA_SUFFIXES = frozenset({".json", ".csv"})
WALK_EXCLUDES = frozenset({".git", ".venv", "__pycache__", ".pytest_cache", ".mypy_cache",
                           ".ruff_cache", "out", "build"})

I = re.IGNORECASE
HEX = r"(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}"

# (rule, pattern): rule names say what kind of reference it is.
PROCESS_VOCABULARY: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("work item number", re.compile(r"\bissues?[ -]?#?\d+\b|\bissue-\d+\b", I)),
    ("work item", re.compile(r"\b(?:the|this|that) issue(?:'s)?\b|\bas the issue asks\b", I)),
    ("work period", re.compile(r"\bsessions?[ -]?\d+\b", I)),
    ("work period", re.compile(r"\bother sessions\b|\brest of the session\b|\bsession's end\b",
                               I)),
    ("team role", re.compile(r"\bhelper's\b|\w's helpers?\b"
                             r"|\b(?:the|a|another|other|each|every)\s+(?:[\w-]+\s+)?helpers?\b"
                             r"(?!\s+(?:function|functions|method|methods|class|module|script"
                             r"|for|that|which|to)\b)", I)),
    ("team role", re.compile(r"\b(?:ask|for|by|tell|to) the lead\b"
                             r"|\bthe lead (?:wires|merges|runs|owns|will|decides|fixes)\b", I)),
    ("team role", re.compile(r"\bfor the owner of\b|\bwho wires\b|\bnot in (?:this|my) area\b",
                             I)),
    ("commit hash", re.compile(r"\b(?:commit|commits|HEAD|fixed in|closed in|since|after|"
                               r"before|at its own commit)\s+" + HEX + r"\b")),
    ("commit hash", re.compile(r"\(" + HEX + r"[,)]")),
    ("internal document", re.compile(r"TEAM-BRIEF|\bARCHITECTURE\b(?:\.md|'s)?|\bSTYLE\.md\b")),
    ("internal document", re.compile(r"admittance-structure|stages-and-layers|why-c1-is-stable")),
)

OUTSIDE_PATHS: tuple[tuple[str, re.Pattern[str]], ...] = (
    ("sibling folder", re.compile(r"\.\./shared\b|(?<![\w./-])shared/(?:data|notes|paper)\b")),
    ("absolute machine path", re.compile(r"(?<![\w.-])/work/")),
)


@dataclass(frozen=True)
class Hit:
    path: str
    line: int
    rule: str
    text: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: [{self.rule}] {self.text.strip()[:160]}"


def repository_files() -> list[str]:
    """Tracked files (git ls-files), or every file under the root when there is no git."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True,
                             check=True, timeout=60).stdout
        files = [f for f in out.decode().split("\0") if f]
    except (OSError, subprocess.CalledProcessError, subprocess.TimeoutExpired):
        files = []
    if not files:  # an exported tree (sdist, archive) has no git metadata
        files = [p.relative_to(REPO).as_posix() for p in REPO.rglob("*")
                 if p.is_file() and not WALK_EXCLUDES.intersection(p.relative_to(REPO).parts)]
    return sorted(f for f in files if (REPO / f).is_file())


def text_lines(path: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of a text file; nothing for binaries."""
    if Path(path).suffix.lower() in BINARY_SUFFIXES:
        return
    data = (REPO / path).read_bytes()
    if b"\0" in data[:8192]:
        return
    yield from enumerate(data.decode("utf-8", errors="replace").splitlines(), 1)


def search(files: Iterable[str], rules: tuple[tuple[str, re.Pattern[str]], ...],
           skip_suffixes: frozenset[str] = frozenset()) -> list[Hit]:
    hits = []
    for path in files:
        if path == THIS_FILE or Path(path).suffix.lower() in skip_suffixes:
            continue
        for number, line in text_lines(path):
            for rule, pattern in rules:
                if pattern.search(line):
                    hits.append(Hit(path, number, rule, line))
                    break
    return hits


def report(hits: list[Hit], what: str) -> str:
    """One line per hit, grouped by file, with a count per file first."""
    by_file: dict[str, list[Hit]] = {}
    for h in hits:
        by_file.setdefault(h.path, []).append(h)
    summary = ", ".join(f"{p} ({len(v)})" for p, v in sorted(by_file.items()))
    lines = [f"{len(hits)} line(s) in {len(by_file)} file(s) {what}: {summary}", ""]
    lines += [str(h) for p in sorted(by_file) for h in by_file[p]]
    return "\n".join(lines)


def find_forbidden(files: Iterable[str]) -> list[Hit]:
    return search(files, PROCESS_VOCABULARY, skip_suffixes=DATA_SUFFIXES)


def test_the_search_sees_the_tree() -> None:
    files = repository_files()
    assert "README.md" in files and "docs/architecture.md" in files
    assert sum(f.endswith(".py") for f in files) > 50, files[:20]


def test_no_text_speaks_of_how_the_work_was_organised() -> None:
    hits = find_forbidden(repository_files())
    if hits:
        pytest.fail(report(hits, "speak of work items, work periods, team roles, commit hashes "
                                 "or internal documents instead of the product"), pytrace=False)


def test_no_file_refers_outside_the_repository() -> None:
    hits = search(repository_files(), OUTSIDE_PATHS)
    if hits:
        pytest.fail(report(hits, "refer to a folder beside the checkout or an absolute machine "
                                 "path"), pytrace=False)


# The patterns must catch what they are for and let the product's own words through.
CAUGHT = (
    "Aims (issue 9): round trip", "the issue-7 demo", "as the issue asks", "session 2, 14:22 UTC",
    "Session 1's figures", "while other sessions ran", "for the rest of the session",
    "the operator-bridge helper's client", "fixed by the runtime helper", "another helper's",
    "services/identifier's helper runs", "(ask the lead)", "The lead wires `register` into",
    "README material (for the lead)", "Before (commit e8f3341)", "closed in 8d1d145:",
    "HEAD after 2a01568", "re-published (895ae12)", "see ARCHITECTURE.md", "the ARCHITECTURE's",
    "docs/TEAM-BRIEF.md", "notes/admittance-structure.md",
)
PASSED = (
    "a Zenoh session in router mode", "the session closes", "sessions authenticated as",
    "lead 3 cm/rev", "the lead per revolution (3 cm/rev)", "our lead 2πh", "a 1.9 mm lead",
    "# ---- helpers ----", "Shared helpers for operator-bridge tests", "helper = np.array(...)",
    "a helper function for the test", "the lead-in of 1 s", "sha256 0123456789",
    "seed 20240101", "docs/architecture.md", "this is an issue of the simulator",
)


def test_the_patterns_catch_process_talk_and_pass_product_words() -> None:
    missed = [s for s in CAUGHT if not any(p.search(s) for _, p in PROCESS_VOCABULARY)]
    wrong = [s for s in PASSED if any(p.search(s) for _, p in PROCESS_VOCABULARY)]
    assert not missed, f"not caught: {missed}"
    assert not wrong, f"product words flagged: {wrong}"
    outside = [s for s in ("../shared/data/x.json", "/work/main/docs", "from shared/notes/a.md")
               if not any(p.search(s) for _, p in OUTSIDE_PATHS)]
    assert not outside, outside
    assert not any(p.search("docs/shared_memory.md and tests/work/") for _, p in OUTSIDE_PATHS)
