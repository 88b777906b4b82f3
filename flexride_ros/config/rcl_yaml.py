"""A YAML loader that types scalars the way ROS 2 types parameter values.

ROS 2 reads parameter files with ``rcl_yaml_param_parser`` (``get_value`` in its
``parse.c``), not with YAML 1.1's resolver, so the same file means different values to
PyYAML and to a node.  Examples (PyYAML, then ROS 2):

* ``4e-06``: a string / a double (``strtod``);
* ``6_00.0``, ``1_000``, ``1:30``: 600.0, 1000, 90 / strings;
* ``"600"``, ``'true'``: strings in both (quoted scalars are never numbers or booleans);
* ``y``, ``N``: strings / booleans;
* ``null``, ``~``: None / strings;
* ``!!float 5``: 5.0 / the integer 5 (ROS 2 honours only the ``!!str`` tag);
* a block scalar (``|-`` then ``5``): the string '5' / the integer 5.

:class:`RclLoader` gives Python the values ROS 2 gives a node.  A plain scalar without a
tag (or with ``!!bool``, ``!!int``, ``!!float``, ``!!null``) is typed in rcl's order:

1. a boolean word (``Y y yes Yes YES true True TRUE on On ON`` and the false ones);
2. an integer as ``strtol(value, base 0)`` reads the whole of it (``0x1f``, ``017``
   octal), within int64;
3. a double as ``strtod`` reads the whole of it without over- or underflow (``1e5``,
   ``.5``, ``inf``, ``nan``, hex floats), or one of YAML's ``.inf``/``.nan`` spellings
   that rcl lists;
4. else a string.

The numbers are :func:`flexride_ros.solver.number_text.c_number`'s (C's spellings and ranges).

Block scalars (``|``, ``>``) and any other tag are typed by content the same way (a
Python tag is refused); leading white space, which only those can hold, is skipped before a
number as strtol and strtod skip it (``|2-`` then ``  1200`` is 1200; ``  true`` a string).
An empty plain scalar is None (rcl: "No value"; the callers refuse it).  Quoted scalars and
``!!str`` are strings, and so are mapping keys.  Merge keys (``<<``) keep PyYAML's meaning
(rcl has none; our callers flatten them before ROS sees the values).
"""

from __future__ import annotations

import math

import yaml

from flexride_ros.solver.number_text import c_number

_TRUE = frozenset("Y y yes Yes YES true True TRUE on On ON".split())
_FALSE = frozenset("N n no No NO false False FALSE off Off OFF".split())
#: YAML's spellings that rcl_yaml_param_parser reads as doubles too
_YAML_SPECIAL = {
    f"{s}.{w}": float(f"{s}{w.lower()}") for s in ("", "+", "-") for w in ("inf", "Inf", "INF")
}
_YAML_SPECIAL.update({f".{w}": math.nan for w in ("nan", "NaN", "NAN")})
#: C's isspace in the "C" locale
_C_SPACE = " \t\n\v\f\r"
_PLAIN_TAG = "tag:flexride,2026:rcl-plain"


def rcl_scalar(text: str) -> bool | int | float | str | None:
    """The value ROS 2 reads from the plain (unquoted) YAML scalar ``text``."""
    if text == "":
        return None
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if text[:1] in _C_SPACE:  # strtol and strtod skip leading white space (block scalars)
        stripped = text.lstrip(_C_SPACE)
        value = rcl_scalar(stripped) if stripped and stripped not in _YAML_SPECIAL else text
        return value if isinstance(value, (int, float)) and not isinstance(value, bool) else text
    if text in _YAML_SPECIAL:
        return _YAML_SPECIAL[text]
    value = c_number(text)  # strtol, then strtod; out of range (ERANGE): a string
    return text if value is None else value


class RclLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with the scalar typing of ROS 2 parameter files (module doc)."""

    def resolve(self, kind, value, implicit):  # noqa: D102 - yaml.resolver.BaseResolver API
        if kind is yaml.ScalarNode and implicit[0]:  # plain, no tag
            if value == "<<":
                return "tag:yaml.org,2002:merge"
            return _PLAIN_TAG
        return super().resolve(kind, value, implicit)

    def compose_scalar_node(self, anchor):  # noqa: D102 - yaml.composer.Composer API
        # rcl types block scalars (| and >) and the non-specific tag ! by content, as plain
        # ones: only quotes make a string
        event = self.peek_event()
        by_content = event.tag == "!" or (event.tag is None and event.style in ("|", ">"))
        node = super().compose_scalar_node(anchor)
        if by_content:
            node.tag = _PLAIN_TAG
        return node

    def construct_mapping(self, node, deep=False):
        """As SafeLoader's, but scalar keys stay strings (``n:``, ``on:``, ``1:``), as rcl
        reads parameter names."""
        if not isinstance(node, yaml.MappingNode):
            return super().construct_mapping(node, deep)
        self.flatten_mapping(node)
        mapping = {}
        for key_node, value_node in node.value:
            if isinstance(key_node, yaml.ScalarNode):
                key = self.construct_scalar(key_node)
            else:
                key = self.construct_object(key_node, deep=deep)
                if not isinstance(key, (str, int, float, bool, tuple)) and key is not None:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping",
                        node.start_mark,
                        "found an unhashable key",
                        key_node.start_mark,
                    )
            mapping[key] = self.construct_object(value_node, deep=deep)
        return mapping


def _construct_plain(loader: yaml.SafeLoader, node: yaml.ScalarNode):
    if node.style in ("'", '"'):  # quoted with an explicit !!int etc.: rcl reads a string
        return loader.construct_scalar(node)
    return rcl_scalar(loader.construct_scalar(node))


def _construct_other(loader: yaml.SafeLoader, suffix: str, node: yaml.Node):
    """Any other tag: rcl ignores it (the value by content); Python's tags are refused."""
    if node.tag.startswith("tag:yaml.org,2002:python/"):
        raise yaml.constructor.ConstructorError(
            None, None, f"tag {node.tag!r} is not allowed", node.start_mark
        )
    if isinstance(node, yaml.ScalarNode):
        return _construct_plain(loader, node)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=True)
    return loader.construct_mapping(node, deep=True)


for _tag in (
    _PLAIN_TAG,
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:null",
    "tag:yaml.org,2002:timestamp",
    "tag:yaml.org,2002:binary",
):
    RclLoader.add_constructor(_tag, _construct_plain)
RclLoader.add_multi_constructor("", _construct_other)


class SpecLoader(RclLoader):
    """For files ROS never reads (sweep specs): numbers as :class:`RclLoader` reads them
    (``4e-06``), and what rcl leaves a plain string read as YAML 1.1 reads it: ``null``,
    ``~`` and an empty value are None, ``1_500`` is 1500, ``1:30`` is 90, ``2001-12-14`` a
    date (which no sweep key accepts); ``=`` stays a string."""


def _construct_spec_plain(loader: yaml.SafeLoader, node: yaml.ScalarNode):
    value = _construct_plain(loader, node)
    if isinstance(value, str) and node.style is None:
        tag = yaml.SafeLoader.resolve(loader, yaml.ScalarNode, value, (True, False))
        if tag != "tag:yaml.org,2002:str" and tag in yaml.SafeLoader.yaml_constructors:  # '=': no
            return yaml.SafeLoader.yaml_constructors[tag](loader, yaml.ScalarNode(tag, value))
    return value


SpecLoader.add_constructor(_PLAIN_TAG, _construct_spec_plain)
