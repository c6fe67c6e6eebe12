"""The faults table (docs/faults.md) names, for each row, the tests that try it (issue 30: the table is what
happens, each row tested); a row without one, or naming a test that is gone, fails here."""
import ast
import re

from .conftest import ROOT


def _tests() -> set[str]:
    names = set()
    for path in (ROOT / "tests").rglob("test_*.py"):
        names |= {node.name for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
                  if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test_")}
    return names


def _rows() -> list[list[str]]:
    section = (ROOT / "docs" / "faults.md").read_text(encoding="utf-8")
    table = [line for line in section.splitlines() if line.startswith("|")]
    assert table[0].startswith("| fault or input |") and set(table[1]) <= {"|", "-"}
    # a cell's text may hold "|" inside backticks (none does yet): split on the cell borders only
    return [[c.strip() for c in re.split(r"\s\|\s", line.strip("| "))] for line in table[2:]]


def test_every_row_of_the_faults_table_names_tests_that_exist():
    rows, tests = _rows(), _tests()
    assert len(rows) >= 60
    for fault, command, happens, tested in rows:
        named = re.findall(r"`(test_\w+)`", tested)
        assert named, f"docs/faults.md row {fault!r} names no test"
        gone = [t for t in named if t not in tests]
        assert not gone, f"docs/faults.md row {fault!r} names tests that are not in tests/: {gone}"
