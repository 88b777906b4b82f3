"""The params-file loader types scalars as ROS 2 does: checked against rcl itself (a node's
parameters from ``--params-file``, parsed by rcl_yaml_param_parser)."""

from __future__ import annotations

import math
import os
import random

import pytest
import yaml
from rosutil import domain_id, have_rclpy

from flexride_ros.config.rcl_yaml import RclLoader, rcl_scalar

#: spellings where YAML 1.1 (PyYAML) and ROS 2 disagree, and their neighbours
HAND = [
    "4e-06",
    "1e5",
    "1E+3",
    "1.e5",
    ".5",
    "6_00.0",
    "1_000",
    "1:30",
    "2001-12-14",
    "y",
    "Y",
    "n",
    "N",
    "yes",
    "Off",
    "ON",
    "null",
    "~",
    "0x1f",
    "-0x10",
    "017",
    "08",
    "00",
    "0x",
    "0x1p3",
    "0x.8p1",
    ".inf",
    "-.inf",
    "+.INF",
    ".NaN",
    "inf",
    "-Infinity",
    "nan",
    "NaN",
    "1e400",
    "-1e400",
    "1e-400",
    "1e-310",
    "0e5",
    "0.000",
    "99999999999999999999",
    "9223372036854775807",
    "9223372036854775808",
    "-9223372036854775808",
    "-9223372036854775809",
    "+5",
    "-0",
    "1e",
    "e5",
    "--1",
    "0b101",
    "0o17",
    "1.5.2",
    "abc",
    "True",
    "tRUE",
    "1,5",
    # exact subnormals are numbers, inexact ones and overflows strings (strtod's ERANGE)
    "0x1p-1074",
    "0x1p-1030",
    "0x1p1024",
    "0x1.fffffffffffff8p1023",
    "4.9406564584124654e-324",
    "2.2250738585072014e-308",
    "0x0p0",
    "-0x1.8p3",
]


def _generated(n: int, seed: int = 7) -> list[str]:
    """Random plain scalars over the characters numbers are made of, kept when PyYAML sees
    one plain scalar of that text (so the file is valid YAML either way)."""
    rng = random.Random(seed)
    alphabet = "0123456789+-.eExXpP_:infaINFyYon"
    out: list[str] = []
    while len(out) < n:
        s = "".join(rng.choice(alphabet) for _ in range(rng.randint(1, 7)))
        try:
            node = yaml.compose(f"k: {s}\n", Loader=yaml.SafeLoader)
        except yaml.YAMLError:
            continue
        v = node.value[0][1]
        if isinstance(v, yaml.ScalarNode) and v.style is None and v.value == s and s != "<<":
            out.append(s)
    return out


def _rcl_parameters(text: str) -> dict:
    """The parameters rcl gives a node from the params file ``text``."""
    import tempfile

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as fh:
        fh.write(text)
        fh.flush()
        ctx = Context()
        rclpy.init(
            context=ctx, args=["--ros-args", "--params-file", fh.name], domain_id=domain_id()
        )
        try:
            node = Node(
                "rcl_yaml_probe",
                context=ctx,
                allow_undeclared_parameters=True,
                automatically_declare_parameters_from_overrides=True,
            )
            got = {name: p.value for name, p in node._parameters.items()}
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    return got


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return (
        type(a) is type(b)
        and a == b
        and (not isinstance(a, float) or math.copysign(1, a) == math.copysign(1, b))
    )


@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy not installed")
def test_scalars_are_typed_as_rcl_types_them():
    values = list(dict.fromkeys(HAND + _generated(600)))
    body = "".join(f"    p{i}: {v}\n" for i, v in enumerate(values))
    quoted = "".join(f"    q{i}: '{v}'\n" for i, v in enumerate(values[:40]))
    tagged = (
        "    t0: !!str 5\n    t1: !!float 5\n    t2: !!int 0x10\n    t3: !!str 1e5\n"
        "    t4: !foo 5\n    t5: !!timestamp 2001-12-14\n    t6: !!binary aGVsbG8=\n    t7: ! 5\n"
        "    t8: !bar [1, 2]\n    t9: '1_0'\n"
        # block scalars: typed by content (|- strips the newline; | keeps it: a string)
        "    b0: |-\n      5\n    b1: >-\n      true\n    b2: |\n      5\n"
        "    b3: |-\n      4e-06\n"
        # ... with leading spaces kept by an indentation indicator (strtol/strtod skip
        # them; a boolean word is compared whole)
        "    b4: |2-\n        1200\n    b5: |2-\n        4e-06\n    b6: |2-\n        true\n"
        "    b7: >2-\n        0x10\n    b8: |2-\n        \n    b9: |2-\n        .inf\n"
    )
    text = "/**:\n  ros__parameters:\n" + body + quoted + tagged
    rcl = _rcl_parameters(text)
    ours = yaml.load(text, Loader=RclLoader)["/**"]["ros__parameters"]
    wrong = [(k, ours[k], rcl[k]) for k in ours if not _same(ours[k], rcl[k])]
    assert not wrong, wrong[:20]
    # the disagreements with PyYAML that made the CLI accept what a node refuses
    assert (
        rcl_scalar("4e-06") == 4e-06 and rcl_scalar("6_00.0") == "6_00.0" and ours["q0"] == HAND[0]
    )


def test_keys_stay_strings_and_merges_work():
    doc = yaml.load("n: 1\non: 2\n1: 3\nb: {<<: {x: 1}, y: 2}\n", Loader=RclLoader)
    assert doc == {"n": 1, "on": 2, "1": 3, "b": {"x": 1, "y": 2}}
    assert yaml.load("k:\n", Loader=RclLoader) == {"k": None}


def test_spec_loader_reads_what_rcl_leaves_a_string_as_yaml_1_1():
    """Sweep specs: numbers as rcl reads them, the rest as YAML 1.1 (null, 1_500), and a
    plain '=' (YAML 1.1's value key, which PyYAML cannot construct) a string, not a KeyError."""
    from flexride_ros.config.rcl_yaml import SpecLoader

    got = yaml.load("a: =\nb: null\nc: 1_500\nd: 4e-06\ne: '5'\nf:\n", Loader=SpecLoader)
    assert got == {"a": "=", "b": None, "c": 1500, "d": 4e-06, "e": "5", "f": None}, got


def _rcl_applies(section: str, namespace: str, name: str = "flexride_sim") -> bool:
    """Whether rcl gives a node ``namespace/name`` the section ``section`` of a params file."""
    import tempfile

    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.NamedTemporaryFile("w", suffix=".yaml") as fh:
        fh.write(f"{section}:\n  ros__parameters:\n    probe_value: 5\n")
        fh.flush()
        ctx = Context()
        rclpy.init(
            context=ctx,
            args=["--ros-args", "-r", f"__ns:={namespace}", "--params-file", fh.name],
            domain_id=domain_id(),
        )
        try:
            node = Node(
                name,
                context=ctx,
                allow_undeclared_parameters=True,
                automatically_declare_parameters_from_overrides=True,
            )
            got = "probe_value" in node._parameters
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    return got


@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy not installed")
def test_params_file_sections_apply_to_a_node_as_rcl_applies_them():
    """config.params_file.section_applies (which section of a ROS 2 params file the CLI and the
    node's pre-check read) against rcl's own choice, in the root namespace and in /car."""
    from flexride_ros.config.params_file import section_applies

    sections = [
        "flexride_sim",
        "/flexride_sim",
        "/**",
        "/*",
        "/car/flexride_sim",
        "car/flexride_sim",
        "/**/flexride_sim",
        "/*/flexride_sim",
        "/car/*",
        "/car/**",
        "/**/car/flexride_sim",
        "/other/flexride_sim",
        "/car/other",
        "/a/car/flexride_sim",
    ]
    wrong = []
    for ns in ("/", "/car"):
        fqn = "/flexride_sim" if ns == "/" else f"{ns}/flexride_sim"
        for sec in sections:
            if section_applies(sec, fqn) != _rcl_applies(sec, ns):
                wrong.append((ns, sec, section_applies(sec, fqn)))
    assert not wrong, wrong


@pytest.mark.ros
@pytest.mark.skipif(not have_rclpy(), reason="rclpy not installed")
def test_several_sections_that_apply_are_merged_as_rcl_merges_them(tmp_path):
    """A launch-style file (/** for every node, then the node's own section, or the other way
    round): the values read equal rcl's, parameter by parameter, the later section winning."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from flexride_ros.config import read_params_file
    from flexride_ros.solver.params import flatten_params as _flatten

    wild = "/**:\n  ros__parameters:\n    pa: 1\n    pb: 1\n    grp:\n      pc: 1\n"
    own = "/car/flexride_sim:\n  ros__parameters:\n    pa: 2\n    grp:\n      pd: 2\n"
    for text in (wild + own, own + wild):
        path = tmp_path / "merge.yaml"
        path.write_text(text)
        section, _, _ = read_params_file(path, "/car/flexride_sim")
        ctx = Context()
        rclpy.init(
            context=ctx,
            args=["--ros-args", "-r", "__ns:=/car", "--params-file", str(path)],
            domain_id=domain_id(),
        )
        try:
            node = Node(
                "flexride_sim",
                context=ctx,
                allow_undeclared_parameters=True,
                automatically_declare_parameters_from_overrides=True,
            )
            rcl = {k: p.value for k, p in node._parameters.items() if k.startswith(("p", "grp"))}
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        assert _flatten(section) == rcl, (text, section, rcl)
