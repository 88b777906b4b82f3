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
  except those named in :data:`LONG_DEFINITIONS_ALLOWED`;
- imports sit at the top of the module: a function imports only a module of
  :data:`LAZY_MODULES` (costly to import), one of ours that loads such a module, or one of
  :data:`LAZY_CYCLES` (package, ``bench/`` and ``tools/``).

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


# ---------------------------------------------------------------------- function-level imports

#: Third-party modules that a function may import instead of its module's top: each adds 5 ms
#: or more to a process that has already imported numpy (figures: docs/measurements.md,
#: "Import cost of modules and of the CLI's start"), so it is imported where it is used.  An
#: entry covers its submodules (``mcap`` covers ``mcap.reader``) unless they have an entry of
#: their own; rclpy and the ROS message packages (:data:`ROS_TOP`) count as entries too (as
#: costly, and what the ROS-free tools start without).  The same list is in
#: docs/architecture.md ("Layers and import rules"); a test below keeps the two the same.
LAZY_MODULES = (
    "dask",
    "distributed",
    "foxglove",
    "matplotlib",
    "matplotlib.pyplot",
    "mcap",
    "mcap_ros2",
    "pandas",
    "psutil",
    "pyarrow",
    "rerun",
    "rosbags",
    "scipy",
    "scipy.linalg",
    "scipy.signal",
    "scipy.stats",
    "tqdm",
    "yaml",
)

#: ``(importer, imported)``: a function-level import kept because the two modules import each
#: other (a cycle at the top would fail on a partly initialised module); each is named in
#: docs/architecture.md.
LAZY_CYCLES: set[tuple[str, str]] = set()

PENDING: set[str] = set()

#: the modules the rule covers: the package and the tools beside it (tests are not covered)
RULED = {
    _module_name(p): p
    for root in (PKG, REPO / "bench", REPO / "tools")
    for p in sorted(root.rglob("*.py"))
    if "tests" not in p.relative_to(REPO).parts
}


def _entry(module: str) -> str | None:
    """The :data:`LAZY_MODULES` entry that covers ``module`` (the longest), its ROS package,
    or None."""
    top = module.split(".")[0]
    if top in ROS_TOP:
        return top
    covering = [m for m in LAZY_MODULES if module == m or module.startswith(m + ".")]
    return max(covering, key=len) if covering else None


def _exports(package: str) -> dict[str, str]:
    """``name -> submodule`` of a package whose ``__init__`` resolves names lazily
    (``_EXPORTS`` of solver/lazy_names.py)."""
    path = RULED.get(package)
    if path is None or path.name != "__init__.py":
        return {}
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets
        ):
            return {k: f"{package}.{v}" for k, v in ast.literal_eval(node.value).items()}
    return {}


def _targets(node: ast.Import | ast.ImportFrom, current: str) -> list[str]:
    """The modules an import statement in ``current`` loads: ``from pkg import sub`` is
    ``pkg.sub``, a lazily exported name is the module that defines it."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = current.split(".")
    if RULED[current].name != "__init__.py":
        base = base[:-1]
    if node.level:
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    exported = _exports(target)
    out = []
    for a in node.names:
        if f"{target}.{a.name}" in RULED:
            out.append(f"{target}.{a.name}")
        elif a.name in exported:
            out.append(exported[a.name])
        elif target not in out:
            out.append(target)
    return out


def _split_imports(name: str) -> tuple[list[str], list[tuple[int, str, str]]]:
    """(modules imported at import time, ``(line, function, module)`` of the imports inside
    functions) of module ``name``."""
    top: list[str] = []
    inner: list[tuple[int, str, str]] = []

    def walk(node: ast.AST, function: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                walk(child, f"{function}.{child.name}" if function else child.name)
            elif isinstance(child, (ast.Import, ast.ImportFrom)):
                for t in _targets(child, name):
                    if function:
                        inner.append((child.lineno, function, t))
                    else:
                        top.append(t)
            else:
                walk(child, function)

    walk(ast.parse(RULED[name].read_text(), str(RULED[name])), "")
    return top, inner


SPLIT = {m: _split_imports(m) for m in RULED}


def _with_parents(module: str) -> list[str]:
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts) + 1)]


def _listed_at_import(module: str) -> set[str]:
    """The :data:`LAZY_MODULES` entries (:func:`_entry`) that importing ``module`` loads: what
    its top-level imports load, and theirs, through our modules and their packages."""
    seen: set[str] = set()
    listed: set[str] = set()
    todo = [module]
    while todo:
        m = todo.pop()
        for p in _with_parents(m):
            if p in seen:
                continue
            seen.add(p)
            if p in RULED:
                todo += SPLIT[p][0]
            elif _entry(p):
                listed.add(_entry(p))
    return listed


def _is_ours(module: str) -> bool:
    return module.split(".")[0] in ("flexride_ros", "bench", "tools")


def function_level_imports_not_allowed() -> list[str]:
    """``file:line function() imports X: why not`` for every import inside a function that
    the rule does not allow (docs/architecture.md, "Layers and import rules")."""
    bad = []
    for name, path in RULED.items():
        rel = path.relative_to(REPO).as_posix()
        if rel in PENDING:
            continue
        loaded = _listed_at_import(name)
        for line, function, target in SPLIT[name][1]:
            where = f"{rel}:{line} {function}() imports {target}"
            if (name, target) in LAZY_CYCLES:
                continue
            if _is_ours(target):
                if not _listed_at_import(target) - loaded:
                    bad.append(f"{where}: it loads no listed module that {name} lacks")
            elif _entry(target) is None:
                bad.append(f"{where}: not on the list (LAZY_MODULES)")
            elif _entry(target) in loaded:
                bad.append(f"{where}: {name} loads {_entry(target)} at import already")
    return bad


def test_function_level_imports_only_of_costly_modules_or_cycles():
    """Imports sit at the top of the module, except one of :data:`LAZY_MODULES` (or ROS) that
    the importer does not load at import yet, one of ours that loads such a module, or one of
    :data:`LAZY_CYCLES`."""
    bad = function_level_imports_not_allowed()
    assert not bad, "move these imports to the top of the module:\n" + "\n".join(bad)


def test_the_architecture_page_lists_the_lazy_modules_and_cycles():
    page = (REPO / "docs" / "architecture.md").read_text()
    section = page.split("## Layers and import rules", 1)[1].split("\n## ", 1)[0]
    listed = section.split("<!-- lazy imports -->", 1)[1].split("<!-- end of lazy imports -->")[0]
    named = set(re.findall(r"^\| `([^`]+)` \|", listed, re.M))
    expected = set(LAZY_MODULES) | {"ROS"} | {f"cycle: {a} <-> {b}" for a, b in LAZY_CYCLES}
    assert named == expected, named ^ expected


def test_the_lazy_import_check_refuses_a_cheap_or_needless_one(monkeypatch):
    """The check itself: a standard-library module and one of ours that loads nothing of the
    list are refused inside a function, a listed module and one of ours that loads it are
    not."""
    fake = "flexride_ros.cli.fake_module"
    inner = [
        (3, "a", "os"),
        (4, "b", "scipy.signal"),
        (5, "c", "flexride_ros.solver.checks"),
        (6, "d", "flexride_ros.solver.model"),
    ]
    monkeypatch.setitem(RULED, fake, PKG / "cli" / "fake_module.py")
    monkeypatch.setitem(SPLIT, fake, (["numpy"], inner))
    bad = [b for b in function_level_imports_not_allowed() if "fake_module" in b]
    assert len(bad) == 2, bad
    assert "a() imports os: not on the list" in bad[0]
    assert "c() imports flexride_ros.solver.checks: it loads no listed module" in bad[1]
    assert _entry("scipy.signal.windows") == "scipy.signal" and _entry("rclpy.node") == "rclpy"
    assert "scipy.linalg" in _listed_at_import("flexride_ros.solver.model")


def test_our_modules_are_imported_under_their_own_names():
    """No one- or two-letter alias of one of our modules (``from . import health as H``): the
    plain name (``health.InputHealth``) says what it is."""
    bad = []
    for name, path in RULED.items():
        rel = path.relative_to(REPO).as_posix()
        if rel in PENDING:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for alias in node.names:
                if alias.asname is None or len(alias.asname) > 2:
                    continue
                if isinstance(node, ast.Import):
                    module = alias.name
                else:  # a module only when it names a submodule, not a function or class
                    (target,) = _targets(ast.ImportFrom(node.module, [alias], node.level), name)
                    module = target if target.endswith("." + alias.name) else ""
                if module in RULED:
                    bad.append(f"{rel}:{node.lineno} {module} as {alias.asname}")
    assert not bad, "\n".join(bad)
