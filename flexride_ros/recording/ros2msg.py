"""``ros2msg`` schema text of a ROS 2 message type, as rosbag2 stores it in MCAP schemas.

:func:`ros2msg_definition` reads the installed ``.msg`` files (``share/<pkg>/msg``, see
:mod:`.ament_share`) and concatenates the dependencies the way rosbag2's local message
definition source does; field-only fallbacks cover the recorder's types when no ROS
interface files are installed. No ROS import.
"""

from __future__ import annotations

import re
from pathlib import Path

from .ament_share import share_dirs

__all__ = ["ros2msg_definition"]

# ---------------------------------------------------------------------------
# ros2msg schema text
# ---------------------------------------------------------------------------

# Field-only fallbacks used when the installed .msg files cannot be found (no ROS
# install and no ament share directory). They define the same wire format as the
# standard interfaces; the installed files, when present, are preferred because they
# are what `ros2 bag record` stores (comments included).
_FALLBACK_MSG: dict[str, str] = {
    "std_msgs/msg/Float64": "float64 data\n",
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\n\nstring[] name\nfloat64[] position\n"
        "float64[] velocity\nfloat64[] effort\n"
    ),
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/msg/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data\n",
}

_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)
# a field line starts with its type (optionally an array); comments start with '#'
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_DELIMITER = "=" * 80 + "\n"


def _split_type(type_name: str) -> tuple[str, str]:
    """``pkg/Type`` or ``pkg/msg/Type`` -> (pkg, Type)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return parts[0], parts[1]
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    raise ValueError(f"not a ROS 2 message type name: {type_name!r}")


def _share_dirs() -> list[Path]:
    """Where the installed ``.msg`` files are looked for (:func:`.ament_share.share_dirs`)."""
    return share_dirs()


_MSG_TEXT_CACHE: dict[str, str] = {}


def _load_msg_text(type_name: str) -> str:
    pkg, name = _split_type(type_name)
    key = f"{pkg}/msg/{name}"
    if key not in _MSG_TEXT_CACHE:
        text = None
        for share in _share_dirs():
            f = share / pkg / "msg" / f"{name}.msg"
            if f.is_file():
                text = f.read_text()
                break
        if text is None:
            if key not in _FALLBACK_MSG:
                raise ValueError(f"no .msg definition found for {type_name!r}")
            text = _FALLBACK_MSG[key]
        _MSG_TEXT_CACHE[key] = text
    return _MSG_TEXT_CACHE[key]


def ros2msg_definition(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` (e.g. ``sensor_msgs/msg/JointState``).

    Same construction as rosbag2's local message definition source: the root .msg text,
    then each dependency (sorted, depth first, each once) preceded by a line of 80 ``=``
    and a ``MSG: pkg/Type`` line.
    """
    seen: set[str] = set()

    def deps_of(text: str, pkg: str) -> list[str]:
        out = set()
        for m in _FIELD_TYPE_RE.finditer(text):
            t = m.group(1)
            if t in _PRIMITIVES:
                continue
            out.add(t if "/" in t else f"{pkg}/{t}")
        return sorted(out)

    def expand(t: str) -> str:
        pkg, _ = _split_type(t)
        text = _load_msg_text(t)
        result = text
        for dep in deps_of(text, pkg):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + _DELIMITER + "MSG: " + dep + "\n" + expand(dep)
        return result

    return expand(type_name)
