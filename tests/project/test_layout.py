"""The test suite is laid out like the package (tests/conftest.py states the rule): every test
file sits in a folder named after a layer of flexride_ros, or in tests/project/, none directly
in tests/; basenames are unique (pytest's default import mode needs that without
``__init__.py``), and the shared fixtures of tests/conftest.py are used by name, never
imported."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TESTS = REPO / "tests"
PKG = REPO / "flexride_ros"
#: the folder of the whole-tree checks (README, docs, import rules, colcon, security)
PROJECT = "project"


def _layers() -> set[str]:
    return {p.name for p in PKG.iterdir() if (p / "__init__.py").is_file()}


def _test_files() -> list[Path]:
    return sorted(p for p in TESTS.rglob("test_*.py") if "__pycache__" not in p.parts)


def _rel(p: Path) -> str:
    return p.relative_to(REPO).as_posix()


def test_every_test_file_is_in_a_layer_folder_or_the_project_folder():
    allowed = _layers() | {PROJECT}
    assert {"solver", "config", "recording", "runtime", "ros", "cli"} <= allowed
    misplaced = [
        _rel(p)
        for p in _test_files()
        if len(p.relative_to(TESTS).parts) != 2 or p.parent.name not in allowed
    ]
    assert not misplaced, f"test files outside tests/<layer>/ ({sorted(allowed)}): {misplaced}"


def test_no_test_file_is_left_directly_in_tests():
    assert sorted(p.name for p in TESTS.glob("test_*.py")) == []


def test_test_file_basenames_are_unique():
    seen: dict[str, list[str]] = {}
    for p in _test_files():
        seen.setdefault(p.name, []).append(_rel(p))
    assert {k: v for k, v in seen.items() if len(v) > 1} == {}


def test_conftest_is_never_imported():
    def imports_conftest(path: Path) -> bool:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom) and node.module == "conftest":
                return True
            if isinstance(node, ast.Import) and any(a.name == "conftest" for a in node.names):
                return True
        return False

    files = [p for p in TESTS.rglob("*.py") if "__pycache__" not in p.parts]
    assert len(files) > 60
    assert [_rel(p) for p in sorted(files) if imports_conftest(p)] == []


def test_no_test_module_imports_another():
    """Shared helpers live in tests/support.py (or rosutil, mcaputil): a test module imported
    by another works only when pytest has already imported it."""

    def imported_tests(path: Path) -> list[str]:
        found = []
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            names = (
                [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else []
            )
            found += [n for n in names if n.split(".")[-1].startswith("test_")]
        return found

    files = [p for p in TESTS.rglob("*.py") if "__pycache__" not in p.parts]
    assert {_rel(p): imported_tests(p) for p in sorted(files) if imported_tests(p)} == {}
