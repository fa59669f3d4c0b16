"""The layers of docs/architecture.md hold: the import-linter contracts of pyproject.toml, and no import cycle.

The contracts (a layers contract from the command line down to the exceptions, independence contracts between
rooms that must not see each other) are read from pyproject.toml, so that the test and ``lint-imports`` check the
same thing. Reading the imports takes well under a second: nothing of the package is run.
"""

import logging
from pathlib import Path

import pytest

importlinter_cli = pytest.importorskip("importlinter.cli", reason="import-linter is a test extra (pip install .[test])")
grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter")

ROOT = Path(__file__).resolve().parent.parent

#: Import cycles that stand today, each with why; any other cycle fails. None is left.
KNOWN_CYCLES: set = set()


def test_contracts_are_kept(capsys):
    """Every contract of pyproject.toml is kept: no import runs up a layer, no room sees one it must not."""
    # import-linter configures logging with disable_existing_loggers: the package's logger (and every other)
    # would stay disabled for the tests run after this one in the same process
    loggers = [lg for lg in logging.root.manager.loggerDict.values() if isinstance(lg, logging.Logger)]
    disabled = [lg.disabled for lg in loggers]
    try:
        code = importlinter_cli.lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True)
    finally:
        for lg, flag in zip(loggers, disabled):
            lg.disabled = flag
    assert not logging.getLogger("hipslip_casadi").disabled
    out = capsys.readouterr().out
    assert code == 0, out
    assert "0 broken" in out and "3 kept" in out, out  # the three contracts were all read and checked


def _cycles(graph):
    """The strongly connected components (two modules or more) of ``graph``'s direct imports (Tarjan)."""
    adjacency = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in graph.modules}
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    for start in sorted(adjacency):
        if start in index:
            continue
        work = [(start, iter(adjacency[start]))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(adjacency[child])))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    component.add(m)
                    if m == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return set(found)


def test_cycle_finder_finds_a_cycle():
    """The cycle search itself sees a loop (so that an empty answer below means something)."""

    class Graph:
        modules = {"a", "b", "c", "d"}
        imports = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}

        def find_modules_directly_imported_by(self, m):
            return self.imports[m]

    assert _cycles(Graph()) == {frozenset({"a", "b", "c"})}


def test_no_new_import_cycle():
    """No modules of the package and the studies import each other in a loop, but the known ones listed above."""
    graph = grimp.build_graph("hipslip_casadi", "hipslip_studies", exclude_type_checking_imports=True)
    assert _cycles(graph) <= KNOWN_CYCLES
