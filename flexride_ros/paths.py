"""File paths given as parameters: checks shared by the nodes (ROS-free).

Both functions expand ``~`` and raise :class:`ValueError` with a message naming the
parameter (``what``), so that a node can report it as invalid configuration.
"""
from __future__ import annotations

import os


def output_path(value: str, what: str) -> str:
    """Path of an output file from a parameter: ``~`` expanded, a directory refused.

    Missing parent directories are created by the writers (McapRecorder, rerun save); a
    parent that exists but is not a directory is refused here.
    """
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    if "\x00" in value:
        raise ValueError(f"{what}: NUL character in the path")
    path = os.path.expanduser(value)
    if path.endswith(os.sep) or os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    parent = os.path.dirname(os.path.abspath(path))
    probe = parent
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if probe and not os.path.isdir(probe):
        raise ValueError(f"{what} = {value!r}: {probe!r} is not a directory")
    return path


def input_path(value: str, what: str) -> str:
    """Path of an input file from a parameter: ``~`` expanded; must be an existing file."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what}: empty path")
    path = os.path.expanduser(value)
    if os.path.isdir(path):
        raise ValueError(f"{what} = {value!r} is a directory; give a file name")
    if not os.path.exists(path):
        raise ValueError(f"{what} = {value!r}: no such file")
    return path
