"""The import rules of docs/architecture.md, checked on the source with ``ast``.

- ``solver`` imports nothing of ours outside ``solver`` and no ROS module, and its text names
  no ROS node, params-file layout or rcl rule (reading params files is ``config``'s);
- ``recording``, ``runtime`` and the other ROS-free modules import no rclpy / ROS message
  package and nothing of ``flexride_ros.ros``;
- only ``flexride_ros.ros`` imports rclpy;
- no import cycle between our modules (function-level imports included);
- no module imports another module's private (underscore) names;
- nothing installed is a benchmark or soak tool (those live in the top-level ``bench/``);
- no function or method is over 100 lines, no class over 400 (``end_lineno - lineno + 1``),
  except those named in :data:`LONG_DEFINITIONS_ALLOWED`.

Every import statement is counted, also the ones inside functions: a lazy import is still a
dependency, and a cycle through one is still a cycle.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from flexride_ros.cli.checks import OPTION_RULES
from flexride_ros.config import node_params
from flexride_ros.solver.params import SOLVER_KEYS, SOLVER_SPECS
from flexride_ros.solver.schema import Param

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "flexride_ros"
ROS_TOP = {
    "rclpy",
    "rcl_interfaces",
    "rosgraph_msgs",
    "std_msgs",
    "std_srvs",
    "sensor_msgs",
    "geometry_msgs",
    "visualization_msgs",
    "diagnostic_msgs",
    "builtin_interfaces",
    "ament_index_python",
    "rosidl_runtime_py",
    "rmw",
    "launch",
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PKG.rglob("*.py"))}


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _resolve(module: str, level: int, current: str) -> str:
    if level == 0:
        return module
    base = current.split(".")
    if not _is_package(current):
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _imports(name: str) -> list[tuple[str, tuple[str, ...], int]]:
    """(imported module, names taken from it, line) for every import in module ``name``."""
    tree = ast.parse(MODULES[name].read_text(), str(MODULES[name]))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, (), node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(node.module or "", node.level, name)
            out.append((target, tuple(a.name for a in node.names), node.lineno))
    return out


def _ours(target: str, names: tuple[str, ...]) -> list[str]:
    """Our modules that an import statement depends on (``from pkg import sub`` -> pkg.sub)."""
    if not target.startswith("flexride_ros"):
        return []
    deps = []
    for n in names:
        if f"{target}.{n}" in MODULES:
            deps.append(f"{target}.{n}")
    if target in MODULES and len(deps) < max(len(names), 1):
        deps.append(target)
    return deps


def _edges() -> dict[str, set[str]]:
    return {
        m: {d for t, names, _ in _imports(m) for d in _ours(t, names) if d != m} for m in MODULES
    }


def test_solver_imports_only_solver_and_no_ros():
    bad = []
    for m in MODULES:
        if not m.startswith("flexride_ros.solver"):
            continue
        for target, names, line in _imports(m):
            top = target.split(".")[0]
            if top in ROS_TOP:
                bad.append(f"{m}:{line} imports {target}")
            for d in _ours(target, names):
                if not d.startswith("flexride_ros.solver"):
                    bad.append(f"{m}:{line} imports {d}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    "layer",
    [
        "flexride_ros.recording",
        "flexride_ros.runtime",
        "flexride_ros.config",
        "flexride_ros.cli",
        "flexride_ros.studies",
        "flexride_ros.sweep",
    ],
)
def test_ros_free_layers_import_no_rclpy(layer):
    mods = [m for m in MODULES if m == layer or m.startswith(layer + ".")]
    if not mods:
        pytest.skip(f"{layer} does not exist")
    bad = []
    for m in mods:
        for target, names, line in _imports(m):
            if target.split(".")[0] in ROS_TOP:
                bad.append(f"{m}:{line} imports {target}")
            # the CLI may start a node (lazily, in the subcommand that runs it); nothing else may
            if layer != "flexride_ros.cli":
                bad += [
                    f"{m}:{line} imports {d}"
                    for d in _ours(target, names)
                    if d.startswith("flexride_ros.ros")
                ]
    assert not bad, "\n".join(bad)


def test_no_import_cycle():
    edges = _edges()
    # Tarjan-free: depth-first search with a stack, reporting the first cycle found
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges[m]):
            # a package's own __init__ importing its submodules is how re-exports work; a
            # submodule importing its package back is a cycle and is reported
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d) :] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_no_private_names_imported_from_another_module():
    bad = []
    for m in MODULES:
        for target, names, line in _imports(m):
            if not target.startswith("flexride_ros") or target == m:
                continue
            bad += [
                f"{m}:{line} imports {target}.{n}"
                for n in names
                if n.startswith("_") and not n.startswith("__")
            ]
    assert not bad, "\n".join(bad)


def test_no_benchmark_or_soak_module_in_the_package():
    bad = [m for m in MODULES if any(part.startswith(("bench", "soak")) for part in m.split("."))]
    assert not bad, bad
    assert (REPO / "bench").is_dir()


def test_the_top_level_holds_packages_only():
    """Folders are the layers: nothing but packages (and ``__init__.py``) directly in the
    package."""
    loose = sorted(p.name for p in PKG.iterdir() if p.suffix == ".py" and p.name != "__init__.py")
    not_packages = sorted(
        p.name
        for p in PKG.iterdir()
        if p.is_dir() and p.name != "__pycache__" and not (p / "__init__.py").is_file()
    )
    assert not loose and not not_packages, (loose, not_packages)


#: what only a reader of ROS 2 params files knows: the file layout, the sim node's name, rcl's
#: section rules and YAML typing, rclpy
ROS_WORDS = (
    "ros__parameters",
    "flexride_sim",
    "rclpy",
    "rcl ",
    "rcl_",
    "/**",
    "section_applies",
    "DEFAULT_NODE_NAME",
)


def ros_words_in(solver_dir: Path) -> list[str]:
    """``file:line: word`` for every :data:`ROS_WORDS` word in the modules of ``solver_dir``."""
    bad = []
    for path in sorted(solver_dir.rglob("*.py")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            bad += [f"{path.name}:{i}: {w!r}" for w in ROS_WORDS if w in line]
    return bad


def test_the_solver_knows_no_ros_node_names_or_params_file_rules():
    """The solver is physics: no ROS node names, params-file layout or rcl rules (code,
    comments and docstrings alike); reading params files is ``flexride_ros.config``'s."""
    bad = ros_words_in(PKG / "solver")
    assert not bad, "\n".join(bad)


MAX_FUNCTION_LINES = 100
MAX_CLASS_LINES = 400
#: the node class wires (parameters, messages, a SimRuntime): at most this many lines
MAX_SIM_NODE_LINES = 300


def _long_definitions() -> list[str]:
    """``"name: N lines"`` of every function, method and class over its limit (nested ones
    included, named ``module.Class.method`` / ``module.function.inner``)."""
    found = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}.{child.name}"
                n = child.end_lineno - child.lineno + 1
                limit = MAX_CLASS_LINES if isinstance(child, ast.ClassDef) else MAX_FUNCTION_LINES
                if n > limit:
                    found.append((name, n))
                walk(child, name)
            else:
                walk(child, prefix)

    for name, path in MODULES.items():
        walk(ast.parse(path.read_text(), str(path)), name)
    return [f"{name}: {n} lines" for name, n in found]


def test_no_function_over_100_lines_and_no_class_over_400():
    long = _long_definitions()
    assert not long, (
        "over the limit (split them; functions <= 100 lines, classes <= 400):\n" + "\n".join(long)
    )


def test_the_sim_node_class_only_wires():
    tree = ast.parse(MODULES["flexride_ros.ros.sim_node"].read_text())
    (node,) = [c for c in tree.body if isinstance(c, ast.ClassDef) and c.name == "SimNode"]
    assert node.end_lineno - node.lineno + 1 <= MAX_SIM_NODE_LINES


#: the spec types the one parameter schema replaced (solver keys, node parameters, CLI
#: options, ROS declarations)
OLD_SPEC_TYPES = {"KeySpec", "NodeParam", "Rule", "Decl"}


def test_one_parameter_spec_type():
    """Every solver key, node parameter, node declaration and CLI option rule is a
    :class:`flexride_ros.solver.schema.Param`, and no other spec type is defined."""
    classes = [
        f"{name}:{node.lineno} class {node.name}"
        for name, path in MODULES.items()
        for node in ast.walk(ast.parse(path.read_text(), str(path)))
        if isinstance(node, ast.ClassDef) and node.name in OLD_SPEC_TYPES
    ]
    assert not classes, "\n".join(classes)
    specs = [*SOLVER_KEYS, *SOLVER_SPECS.values(), *node_params.NODE_PARAMS]
    specs += [p for node in ("sim", "road", "skyhook") for p in node_params.declared(node)]
    specs += [rule for rules in OPTION_RULES.values() for rule in rules]
    assert specs and all(type(p) is Param for p in specs), [
        p for p in specs if type(p) is not Param
    ]


def test_the_schema_names_no_ros_word():
    """The spec type is ROS-free in its words too: no node, ROS or rcl in its module."""
    text = (PKG / "solver" / "schema.py").read_text()
    words = sorted(set(re.findall(r"\b(?:nodes?|ros|rcl\w*)\b", text, flags=re.I)))
    assert not words, words
