"""The import layers (docs/architecture.md, "Layers"): no module imports a module of a higher
layer, and no set of modules imports itself in a cycle.

The import graph is built by grimp (the graph library of import-linter) from the source: an
import inside a function counts as much as one at the top of a module; one under
``if TYPE_CHECKING:`` (annotations only) does not. A module's layer
follows from its name (`layer_of`): one rule per layer, no per-module list, so a new module
is placed by where it lives.
"""

from __future__ import annotations

from collections.abc import Iterator
from functools import lru_cache

import grimp
import pytest

PACKAGES = ("se3", "robots", "schemas", "services", "screwrail", "experiments", "bench",
            "drivers")
LAYERS = ("base", "se3", "robots", "schemas", "cores", "stages", "runtime", "nodes",
          "applications")
"""Bottom to top: a module may import its own layer and the layers below it."""

NODE_ADAPTERS = ("node", "__main__", "cli", "server", "inbox", "rtclock", "inprocess")
"""Modules of a service at the node layer: the node and what it alone does I/O with (the
TCP server and its command line, the bus inbox, the wall clock, the in-process device)."""

KNOWN_UPWARD = {
    ("screwrail.runtime.inprocess", "experiments.lockstep"):
        "the in-process stack runs the lock-step loop of the experiments until one composer "
        "runs every stage",
}
"""The imports that still go up, each with the reason; nothing else may."""


def layer_of(module: str) -> str:
    """The layer of a project module (module docstring)."""
    parts = module.split(".")
    top = parts[0]
    if module in ("screwrail", "screwrail.reference"):
        return "base"  # the version and the package data: they import nothing of the project
    if top in ("se3", "robots", "schemas"):
        return top
    if top == "services":
        if module == "services.stages":
            return "nodes"  # the registry of stages by name, above the runtime
        if len(parts) >= 2 and parts[1] == "summary":
            return "applications"  # the demo's verdict as a service: built on the demo
        if len(parts) >= 3 and parts[2] in NODE_ADAPTERS:
            return "nodes"
        if len(parts) >= 3 and parts[2] == "stage":
            return "stages"
        return "cores"
    if module == "screwrail.bus" or module.startswith("screwrail.runtime"):
        return "runtime"
    if top == "drivers":
        return "nodes"
    return "applications"  # experiments, bench, the demo, the command line


@lru_cache(maxsize=1)
def graph() -> grimp.ImportGraph:
    return grimp.build_graph(*PACKAGES, exclude_type_checking_imports=True)


def imports() -> Iterator[tuple[str, str]]:
    g = graph()
    for module in sorted(g.modules):
        for imported in sorted(g.find_modules_directly_imported_by(module)):
            yield module, imported


def test_every_module_has_a_layer() -> None:
    assert {layer_of(m) for m in graph().modules} <= set(LAYERS)
    assert layer_of("services.controller.law") == "cores"
    assert layer_of("services.controller.stage") == "stages"
    assert layer_of("services.controller.node") == "nodes"
    assert layer_of("screwrail.runtime.node") == "runtime"
    assert layer_of("screwrail.cli") == "applications"


def test_no_module_imports_a_higher_layer() -> None:
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = {(m, i) for m, i in imports() if rank[layer_of(i)] > rank[layer_of(m)]}
    unexpected = sorted(upward - KNOWN_UPWARD.keys())
    assert not unexpected, "imports of a higher layer:\n" + "\n".join(
        f"  {m} ({layer_of(m)}) -> {i} ({layer_of(i)})" for m, i in unexpected)
    gone = sorted(KNOWN_UPWARD.keys() - upward)
    assert not gone, f"listed as known but no longer imported (remove them): {gone}"


def _cycles() -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    g = graph()
    succ = {m: sorted(g.find_modules_directly_imported_by(m)) for m in g.modules}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(succ):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            if i < len(succ[v]):
                work.append((v, i + 1))
                w = succ[v][i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return out


def test_the_cycle_finder_finds_a_cycle(monkeypatch: pytest.MonkeyPatch) -> None:
    """The check below can fail: a graph with a 3-cycle and a tail gives that cycle."""
    g = grimp.ImportGraph()
    for a, b in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")):
        g.add_import(importer=a, imported=b)
    monkeypatch.setattr(__import__(__name__, fromlist=["graph"]), "graph", lambda: g)
    assert _cycles() == [["p.a", "p.b", "p.c"]]


def test_no_import_cycle() -> None:
    assert _cycles() == []
