"""The house as docs/architecture.md describes it, measured from the source text alone: rooms a person
reads whole, no import circle, and no package importing one above it."""
import ast
from collections import defaultdict
from pathlib import Path

import pytest

from .conftest import ROOT

pytestmark = pytest.mark.quick

# each package and the packages under it that it may import (docs/architecture.md)
MAY_IMPORT = {
    "core": set(),
    "synthesis": {"core"},
    "stimuli": {"core", "synthesis"},
    "observers": {"core", "synthesis", "stimuli"},
    "experiment": {"core", "synthesis", "stimuli", "observers"},
    "analysis": {"core"},
    "simulation": {"core", "synthesis", "stimuli", "observers", "experiment", "analysis"},
}
MAX_FILE, MAX_FUNCTION, MAX_CLASS, MAX_POSITIONAL = 500, 60, 300, 4


def _modules() -> dict[str, Path]:
    found = {}
    for package in MAY_IMPORT:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(encoding="utf-8")) for name, path in MODULES.items()}


def _imported(name: str, tree: ast.Module) -> set[str]:
    """The project's modules `name` imports anywhere in it (a lazy import inside a function counts too)."""
    out = set()
    is_package = MODULES[name].name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            wanted = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                here = name.split(".") if is_package else name.split(".")[:-1]
                here = here[:len(here) - node.level + 1]
                base = ".".join(here + ([node.module] if node.module else []))
            wanted = [base] + [f"{base}.{alias.name}" for alias in node.names]
        else:
            continue
        out |= {w for w in wanted if w in MODULES and w != name}
    return out


GRAPH = {name: _imported(name, tree) for name, tree in TREES.items()}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan, iteratively)."""
    index, low, on_stack, stack, found, counter = {}, {}, set(), [], [], [0]

    def visit(start):
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, edges = work[-1]
            for nxt in edges:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    part = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        part.append(top)
                        if top == node:
                            break
                    if len(part) > 1:
                        found.append(sorted(part))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_circle_finder_finds_a_circle():
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_no_production_file_function_or_class_is_too_large_to_read_whole():
    too_long = []
    for name, tree in TREES.items():
        lines = len(MODULES[name].read_text(encoding="utf-8").splitlines())
        if lines > MAX_FILE:
            too_long.append(f"{MODULES[name].relative_to(ROOT)}: {lines} lines")
        for node in ast.walk(tree):
            size = node.end_lineno - node.lineno + 1 if hasattr(node, "end_lineno") else 0
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and size > MAX_FUNCTION:
                too_long.append(f"{name}.{node.name}: a function of {size} lines")
            elif isinstance(node, ast.ClassDef) and size > MAX_CLASS:
                too_long.append(f"{name}.{node.name}: a class of {size} lines")
    assert len(TREES) > 50 and not too_long, too_long


def test_no_function_takes_more_than_four_parameters_by_position():
    many = []
    for name, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                positional = [a.arg for a in node.args.posonlyargs + node.args.args if a.arg not in ("self", "cls")]
                if len(positional) > MAX_POSITIONAL:
                    many.append(f"{name}.{node.name}({', '.join(positional)})")
    assert not many, many


def test_no_import_circle_between_modules_or_packages():
    assert not _circles(GRAPH)
    packages = defaultdict(set)
    for name, imported in GRAPH.items():
        packages[name.split(".")[0]] |= {other.split(".")[0] for other in imported} - {name.split(".")[0]}
    assert not _circles({p: packages[p] for p in MAY_IMPORT})


def test_no_package_imports_one_above_it():
    climbing = [f"{name} imports {other}" for name, imported in GRAPH.items() for other in sorted(imported)
                if other.split(".")[0] != name.split(".")[0]
                and other.split(".")[0] not in MAY_IMPORT[name.split(".")[0]]]
    assert not climbing, climbing
    # the records' contract, a command's error and the whole-or-nothing write live on the ground floor
    assert {"core.trial_schema", "core.commands", "core.atomic"} <= set(MODULES)


def test_the_architecture_page_lists_each_package_with_what_it_may_import():
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    rows = {line.split("|")[1].strip(" `/"): line.split("|")[3] for line in page.splitlines()
            if line.startswith("| `")}
    assert set(rows) == set(MAY_IMPORT)
    for package, allowed in MAY_IMPORT.items():
        said = rows[package]
        if package == "simulation":
            assert "every package above" in said
            continue
        named = {p for p in MAY_IMPORT if f"`{p}`" in said}
        assert named == allowed, (package, named, allowed)
