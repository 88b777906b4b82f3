"""Cycle-free solver imports: every solver module imports alone in a fresh interpreter, without
the package ``__init__`` importing everything first (an import cycle then fails as a partially
initialised module), and no solver-side module imports another module's private
(underscore) names (checked on the source with ``ast``; tests/project/test_import_rules.py applies
the same rule to the whole package)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "flexride_ros"
SOLVER_MODULES = sorted(p.stem for p in (PKG / "solver").glob("*.py") if p.stem != "__init__")


def _module(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _target(node: ast.ImportFrom, current: str, is_pkg: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = current.split(".") if is_pkg else current.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


#: The solver and the modules built directly on it (the CLI's analysis side, studies, report).
SOLVER_SIDE = [PKG / "solver", PKG / "studies", PKG / "cli"]


def private_imports(roots=None) -> list[str]:
    """``file:line: from X import _y`` for every import of an underscore name from our package."""
    bad = []
    roots = SOLVER_SIDE if roots is None else roots
    paths = [q for r in roots for q in (sorted(r.rglob("*.py")) if r.is_dir() else [r])]
    for path in paths:
        name = _module(path)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                target = _target(node, name, path.name == "__init__.py")
                if target.split(".")[0] != "flexride_ros":
                    continue
                for alias in node.names:
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        bad.append(
                            f"{path.relative_to(REPO)}:{node.lineno}: "
                            f"from {target} import {alias.name}"
                        )
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("flexride_ros") and any(
                        part.startswith("_") and not part.startswith("__")
                        for part in alias.name.split(".")
                    ):
                        bad.append(f"{path.relative_to(REPO)}:{node.lineno}: import {alias.name}")
    return bad


def test_the_checker_sees_a_private_import(tmp_path):
    """The ast check itself: a module importing a private name is reported (relative and
    absolute)."""
    pkg = tmp_path / "flexride_ros" / "solver"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def _hidden():\n    pass\n")
    (pkg / "b.py").write_text(
        "def f():\n    from .a import _hidden\n"
        "    from flexride_ros.solver.a import _hidden as h\n"
    )
    global REPO
    saved, REPO = REPO, tmp_path
    try:
        found = private_imports([tmp_path / "flexride_ros"])
    finally:
        REPO = saved
    assert len(found) == 2 and all("import _hidden" in f for f in found), found


def test_no_module_imports_private_names_of_another():
    assert private_imports() == []


# The package is stubbed so that its __init__ (which imports every module) does not run:
# only the module and what it imports itself are loaded.
ALONE = """
import importlib, sys, types
pkg = types.ModuleType("flexride_ros.solver")
pkg.__path__ = [{path!r}]
sys.modules["flexride_ros.solver"] = pkg
importlib.import_module("flexride_ros.solver.{name}")
loaded = sorted(m for m in sys.modules if m.startswith("flexride_ros.solver."))
print(" ".join(loaded))
"""


@pytest.mark.parametrize("name", SOLVER_MODULES)
def test_each_solver_module_imports_alone(name):
    code = ALONE.format(path=str(PKG / "solver"), name=name)
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 0, res.stderr[-2000:]
    loaded = res.stdout.split()
    assert f"flexride_ros.solver.{name}" in loaded
    if name in ("names", "params", "beam", "system"):  # the bottom layers pull in nothing above
        assert not {"flexride_ros.solver.model", "flexride_ros.solver.analysis"} & set(loaded), (
            loaded
        )
