"""Reading parameters files: the ROS 2 layout and rcl's section rules, the node name, key
line numbers, and :class:`~flexride_ros.solver.params.RideParams` from a file or a preset.

One YAML file serves the node and the CLI: it is either a ROS 2 parameters file
(``flexride_sim: {ros__parameters: {...}}`` or ``/**: ...``) or a plain mapping of the same
keys.  Keys are dotted (``vehicle.mass``) or nested (``vehicle: {mass: ..}``).  Scalars are
typed as ROS 2 types them (:mod:`.rcl_yaml`), so that a file means the same to the CLI and to
a node; the keys are then validated by
:func:`~flexride_ros.solver.params.params_from_mapping`.  The presets (``config/*.yaml``) are
such files, read by :func:`load_preset`.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Iterable, Mapping

import yaml

from flexride_ros.solver.params import (
    MAX_DEPTH,
    MAX_KEYS,
    ParamsError,
    RideParams,
    flatten_params,
    params_from_mapping,
    preset_path,
)

from .rcl_yaml import RclLoader, SpecLoader


def _where(source: str, line: int | None) -> str:
    return f"{source}:{line}" if line else source


def _key_lines(
    node: yaml.Node,
    prefix: str = "",
    source: str = "<parameters>",
    _out: dict[str, int] | None = None,
    _depth: int = 0,
) -> dict[str, int]:
    """Map each dotted key of a composed YAML mapping to its 1-based line."""
    out: dict[str, int] = {} if _out is None else _out
    if _depth > MAX_DEPTH:
        raise ParamsError(
            f"{source}: parameters nested deeper than {MAX_DEPTH} levels "
            f"(at {prefix.rstrip('.')!r})"
        )
    if isinstance(node, yaml.MappingNode):
        seen: dict[object, int] = {}
        for knode, vnode in node.value:
            if isinstance(knode, yaml.ScalarNode) and knode.tag != "tag:yaml.org,2002:merge":
                if (
                    knode.value in seen
                ):  # PyYAML keeps the last silently; ROS and the CLI refuse it
                    raise ParamsError(
                        f"{source}:{knode.start_mark.line + 1}: duplicate key "
                        f"{prefix}{knode.value!s} (first at line {seen[knode.value]})"
                    )
                seen[knode.value] = knode.start_mark.line + 1
            if len(out) >= MAX_KEYS:
                raise ParamsError(
                    f"{source}: more than {MAX_KEYS} parameters (YAML alias expansion?)"
                )
            name = f"{prefix}{knode.value}"
            out[name] = knode.start_mark.line + 1
            _key_lines(vnode, name + ".", source, out, _depth + 1)
    return out


#: the node whose section of a ROS 2 params file the CLI reads (the sim node's name)
DEFAULT_NODE_NAME = "flexride_sim"


def section_applies(section: str, node: str) -> bool:
    """Whether rcl gives the node ``node`` (its name, or fully qualified ``/ns/name``; a bare
    name is in the root namespace) the parameters of the params-file section ``section``:
    both read with a leading '/', compared segment by segment, where ``*`` is any one segment
    and ``**`` any number of them (``/**``: every node; ``/*``: a node in the root namespace;
    ``/car/*``, ``/**/flexride_sim``).  A node in a namespace does not read a section
    ``flexride_sim:`` (checked against rclpy)."""
    fqn = node if node.startswith("/") else "/" + node
    parts = [p for p in (section if section.startswith("/") else "/" + section).split("/")[1:]]
    pattern = "".join(
        "(?:/[^/]+)*" if p == "**" else "/[^/]+" if p == "*" else "/" + re.escape(p) for p in parts
    )
    return re.fullmatch(pattern, fqn) is not None


def _ros_section(doc: Mapping, source: str, node_name: str | None) -> tuple[Mapping, list[str]]:
    """Return (parameters, key prefixes of the sections read) of a ROS 2 params file, or
    (doc, ['']) for a plain mapping.  Several sections that apply are merged as rcl merges
    them: parameter by parameter, a later section's value replacing an earlier one's."""
    ros_nodes = {k: v for k, v in doc.items() if isinstance(v, Mapping) and "ros__parameters" in v}
    if not ros_nodes:
        return doc, [""]
    if len(ros_nodes) != len(doc):
        odd = sorted(set(doc) - set(ros_nodes))
        raise ParamsError(f"{source}: mixes ROS node sections with plain keys {odd}")
    # the sections rcl applies to the node (section_applies): a file with none of them is
    # refused, as the node would ignore it
    node = node_name or DEFAULT_NODE_NAME
    matching = [n for n in ros_nodes if section_applies(str(n), node)]
    if not matching:
        raise ParamsError(
            f"{source}: no section for node {node!r} "
            f"(sections: {', '.join(map(str, ros_nodes))}); "
            f"name it '/**' or '{node}'"
        )
    sections = []
    for name in matching:
        params = ros_nodes[name]["ros__parameters"]
        if params is None:
            params = {}
        if not isinstance(params, Mapping):
            raise ParamsError(f"{source}: {name}.ros__parameters must be a mapping")
        sections.append(params)
    if len(sections) == 1:
        return sections[0], [f"{matching[0]}.ros__parameters."]
    merged: dict[str, object] = {}
    for params in sections:  # in file order: the later value of a parameter wins
        merged.update(flatten_params(params, source=source))
    return merged, [f"{name}.ros__parameters." for name in matching]


def parse_yaml(
    text: str, source: str, error: type[Exception] = ParamsError, spec: bool = False
) -> tuple[object, object]:
    """``(data, node tree)`` of a YAML text (the tree gives line numbers), or ``error`` with
    one line: ``SOURCE[:LINE]: invalid YAML: ...`` (params files, sweep specs).  Scalars are
    typed as ROS 2 types parameter values (:class:`~flexride_ros.config.rcl_yaml.RclLoader`,
    a safe loader), so that a file means the same to the CLI and to a node; ``spec``: a file
    ROS never reads (a sweep spec: :class:`~flexride_ros.config.rcl_yaml.SpecLoader`)."""
    try:
        if spec:
            return yaml.load(text, Loader=SpecLoader), yaml.compose(text, Loader=SpecLoader)
        return yaml.load(text, Loader=RclLoader), yaml.compose(text, Loader=RclLoader)
    except RecursionError:
        raise error(f"{source}: invalid YAML: nested too deeply") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}{line}: invalid YAML: {problem}") from None
    except Exception as exc:  # noqa: BLE001 - PyYAML's constructors leak e.g. IndexError for '!!float '
        raise error(
            f"{source}: invalid YAML: cannot construct a value ({type(exc).__name__}: {exc})"
        ) from None


def load_params(
    path: str | os.PathLike,
    allowed_extra: Iterable[str] = (),
    node_name: str | None = None,
) -> RideParams:
    """Load :class:`RideParams` from a YAML file.

    The file is either a ROS 2 parameters file (``<node>: {ros__parameters: {...}}``;
    the sections that apply to ``node_name`` (default ``flexride_sim``; ``/ns/name``
    for a node in a namespace), as rcl matches sections (:func:`section_applies`: ``/**``,
    ``/*``, the name, ``/ns/*``, ``/**/name``...; several are merged in file order, a later
    value replacing an earlier one, as rcl does; none is an error) or a plain mapping of the
    same keys, nested or dotted. Duplicate keys are an error. Errors raise
    :class:`ParamsError` naming the file, the line and the key.
    """
    section, lines, source = read_params_file(path, node_name)
    return params_from_mapping(section, source=source, allowed_extra=allowed_extra, lines=lines)


def read_params_file(
    path: str | os.PathLike, node_name: str | None = None
) -> tuple[Mapping, dict[str, int], str]:
    """``(parameters, key -> line, source)`` of a params file, as :func:`load_params` reads it
    (the same checks and errors; nothing validated against the schema yet).

    The node calls this before ``rclpy.init`` on its ``--params-file`` so that the CLI and
    the node accept and refuse the same files with the same messages; ``parameters`` holds
    the node's own keys too (nested; flatten with dotted names).
    """
    source = os.fspath(path)
    try:
        mode = os.stat(source).st_mode
        if stat.S_ISDIR(mode):
            raise ParamsError(f"{source}: cannot read parameters file: is a directory")
        if not stat.S_ISREG(mode):  # a fifo or a device would block or never end
            raise ParamsError(f"{source}: cannot read parameters file: not a regular file")
        with open(source, encoding="utf-8") as fh:
            text = fh.read()
    except ParamsError:
        raise
    except OSError as exc:
        raise ParamsError(
            f"{source}: cannot read parameters file: {exc.strerror or exc}"
        ) from None
    except ValueError as exc:  # UnicodeDecodeError, or a NUL byte in the path
        if isinstance(exc, UnicodeDecodeError):
            raise ParamsError(
                f"{source}: cannot read parameters file: not UTF-8 text ({exc.reason} at byte "
                f"{exc.start})"
            ) from None
        raise ParamsError(f"{source!r}: cannot read parameters file: {exc}") from None
    doc, root = parse_yaml(text, source)
    if doc is None:
        doc = {}
    if not isinstance(doc, Mapping):
        raise ParamsError(f"{source}: expected a mapping of parameters at the top level")
    section, prefixes = _ros_section(doc, source, node_name)
    all_lines = _key_lines(root, source=source)
    lines: dict[str, int] = {}
    for prefix in prefixes:  # a key's line: where the value read was given
        lines.update({k[len(prefix) :]: v for k, v in all_lines.items() if k.startswith(prefix)})
    _refuse_empty(section, lines, source)
    return section, lines, source


def _refuse_empty(
    section: Mapping, lines: Mapping[str, int], source: str, prefix: str = "", _depth: int = 0
) -> None:
    """A key without a value (``record.path:``) is an error, as rcl has it ("No value"): it
    must not reach a node as the string 'null' or a parameter as None."""
    if _depth > MAX_DEPTH:
        return
    for k, v in section.items():
        name = f"{prefix}{k}"
        if v is None:
            raise ParamsError(
                f"{_where(source, lines.get(name))}: {name}: no value "
                "(give one, or leave the key out)"
            )
        if isinstance(v, Mapping):
            _refuse_empty(v, lines, source, name + ".", _depth + 1)
        elif isinstance(v, list) and any(x is None for x in v):  # '-' with nothing after it
            i = next(i for i, x in enumerate(v) if x is None)
            raise ParamsError(
                f"{_where(source, lines.get(name))}: {name}: item {i + 1} has no value "
                "(give one, or leave the item out)"
            )


def load_preset(name: str, allowed_extra: Iterable[str] = ()) -> RideParams:
    """Load the built-in preset ``name`` (:data:`~flexride_ros.solver.params.PRESETS`): a
    ROS 2 params file, read as :func:`load_params` reads it."""
    return load_params(preset_path(name), allowed_extra=allowed_extra)
